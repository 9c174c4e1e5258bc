"""The paper's ten detector configurations as a typed registry.

Each configuration is a frozen :class:`DetectorConfig`: where MC dropout acts, which
likelihood the regression head learns (none, Gaussian = Kendall L2, Laplace = L1),
whether classification logits carry learned Gaussian noise (head, RPN) and which MC
inference scheme :meth:`detector.api.Detector.detect` uses by default.

Dropout sites (Gal-style: applied to pre-activation values, kept active at inference):

- ``backbone``: every convolution of the feature extractor;
- ``rpn``: the region proposal network's convolution;
- ``roi_conv``: the per-RoI convolution block of the second stage;
- ``head_input``: the flattened RoI features right before the three FC layers;
- ``fc``: the pre-activations of the first two FC layers.

Examples
--------
>>> from detector.model.configs import get_config
>>> get_config("l1_dropout").display_name
'L1 & Dropout'
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

__all__ = ["DetectorConfig", "Likelihood", "MCMode", "REGISTRY", "get_config", "DROPOUT_SITES"]

DROPOUT_SITES = ("backbone", "rpn", "roi_conv", "head_input", "fc")


class Likelihood(str, Enum):
    """Regression likelihood of the head: plain smooth-L1, Gaussian (L2) or Laplace (L1)."""

    NONE = "none"
    GAUSSIAN = "gaussian"
    LAPLACE = "laplace"


class MCMode(str, Enum):
    """MC inference scheme (see :mod:`detector.inference`)."""

    DETERMINISTIC = "deterministic"
    FULL_PASSES = "full_passes"
    BATCHED_HEAD = "batched_head"
    ANCHORWISE = "anchorwise"

    @classmethod
    def parse(cls, value: str | MCMode) -> MCMode:
        """Parse a scheme name; the error lists the valid ones."""
        try:
            return cls(value)
        except ValueError:
            valid = ", ".join(m.value for m in cls)
            raise ValueError(f"mode must be one of {valid}; got {value!r}") from None


@dataclass(frozen=True)
class DetectorConfig:
    """One configuration of the detector.

    Parameters
    ----------
    key : registry key.
    display_name : the name in the paper's Table II.
    dropout_sites : where MC dropout acts (subset of :data:`DROPOUT_SITES`).
    p_drop : dropout probability at every site.
    likelihood : regression likelihood (aleatoric regression when not ``none``).
    cls_noise_head, cls_noise_rpn : learned Gaussian logit noise in head / RPN.
    default_mode : MC scheme ``detect`` uses when not told otherwise.
    weights : the registry key whose trained weights this configuration uses
        (``anch_dropout`` is an inference mode of ``dropout_head``).
    """

    key: str
    display_name: str
    dropout_sites: frozenset[str] = frozenset()
    p_drop: float = 0.2
    likelihood: Likelihood = Likelihood.NONE
    cls_noise_head: bool = False
    cls_noise_rpn: bool = False
    default_mode: MCMode = MCMode.DETERMINISTIC
    weights: str = ""

    def __post_init__(self):
        bad = set(self.dropout_sites) - set(DROPOUT_SITES)
        if bad:
            raise ValueError(f"dropout_sites has unknown sites {sorted(bad)}; "
                             f"valid: {DROPOUT_SITES}")
        if not 0.0 <= self.p_drop < 1.0:
            raise ValueError(f"p_drop must be in [0, 1), got {self.p_drop}")
        if not self.weights:
            object.__setattr__(self, "weights", self.key)

    @property
    def has_dropout(self) -> bool:
        """Whether any MC dropout site is active (else T is ignored)."""
        return bool(self.dropout_sites) and self.p_drop > 0

    @property
    def aleatoric_regression(self) -> bool:
        return self.likelihood is not Likelihood.NONE

    def architecture(self) -> tuple:
        """What decides the parameter shapes: equal tuples share checkpoints."""
        return (self.aleatoric_regression, self.cls_noise_head, self.cls_noise_rpn)


_L = Likelihood
_M = MCMode
REGISTRY: dict[str, DetectorConfig] = {c.key: c for c in (
    DetectorConfig("baseline", "Baseline"),
    DetectorConfig("dropout_head", "Dropout Head", frozenset({"head_input"}),
                   default_mode=_M.BATCHED_HEAD),
    DetectorConfig("conv_dropout", "Conv. Dropout", frozenset({"roi_conv", "head_input", "fc"}),
                   default_mode=_M.FULL_PASSES),
    DetectorConfig("dropout_fully", "Dropout Fully", frozenset(DROPOUT_SITES),
                   default_mode=_M.FULL_PASSES),
    DetectorConfig("anch_dropout", "Anch. Dropout", frozenset({"head_input"}),
                   default_mode=_M.ANCHORWISE, weights="dropout_head"),
    DetectorConfig("aleatoric_l1", "Aleatoric L1", likelihood=_L.LAPLACE),
    DetectorConfig("aleatoric_l2", "Aleatoric L2", likelihood=_L.GAUSSIAN),
    DetectorConfig("l1_dropout", "L1 & Dropout", frozenset({"head_input"}),
                   likelihood=_L.LAPLACE, default_mode=_M.BATCHED_HEAD),
    DetectorConfig("aleatoric_cls", "Aleatoric Cls.", cls_noise_head=True),
    DetectorConfig("aleatoric_cls_rpn", "Aleatoric Cls. + RPN Cls.", cls_noise_head=True,
                   cls_noise_rpn=True),
)}


def get_config(key: str | DetectorConfig) -> DetectorConfig:
    """Look up a configuration by registry key; the error lists the keys."""
    if isinstance(key, DetectorConfig):
        return key
    try:
        return REGISTRY[key]
    except (KeyError, TypeError):
        raise ValueError(f"config must be one of {', '.join(REGISTRY)}; got {key!r}") from None
