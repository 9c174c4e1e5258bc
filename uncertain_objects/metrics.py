"""The paper's uncertainty metrics (Wirges et al. 2019, Sec. "Metrics").

- total variance (TV): the sum of the six parameter variances of an object, one number
  to compare objects by (the units are mixed, so it has no physical meaning);
- multiplicative standard deviation of the log-normal extents,
  ``exp(sigma_log_l)`` and ``exp(sigma_log_w)``: the median times this factor is the
  one-sigma upper extent;
- the Shannon entropy of the mean softmax over T stochastic passes (MC-integrated
  entropy), ``H = -sum_c s_c log s_c`` with ``s_c = mean_t softmax_t,c``.
"""

from __future__ import annotations

import numpy as np

from uncertain_objects._validate import check_finite
from uncertain_objects.boxes import UncertainBox, UncertainBoxes

_PARTS = ("total", "epistemic", "aleatoric")


def _variances(x: object, part: str) -> tuple[np.ndarray, bool]:
    """Variances (N, 6) of a box, a batch or an array, and whether the input was single."""
    if part not in _PARTS:
        raise ValueError(f"part must be one of {list(_PARTS)}, got {part!r}")
    if isinstance(x, (UncertainBox, UncertainBoxes)):
        attr = {"total": "var", "epistemic": "var_epistemic", "aleatoric": "var_aleatoric"}[part]
        var = getattr(x, attr)
        if var is None:
            raise ValueError(f"part={part!r} needs {attr}, which the box does not carry")
        var = np.asarray(var, dtype=np.float64)
        single = isinstance(x, UncertainBox)
    else:
        if part != "total":
            raise ValueError(f"part={part!r} needs an UncertainBox or UncertainBoxes input")
        try:
            var = np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"var must be numeric, got {x!r}") from None
        if var.ndim not in (1, 2) or var.shape[-1] != 6:
            raise ValueError(f"var must have shape (6,) or (N, 6), got shape {var.shape}")
        single = var.ndim == 1
    var = check_finite("var", np.atleast_2d(var))
    if (var < 0).any():
        idx = tuple(int(i) for i in np.argwhere(var < 0)[0])
        raise ValueError(f"var must be non-negative, got {float(var[idx])!r} at index {idx}")
    return var, single


def total_variance(x: object, part: str = "total") -> float | np.ndarray:
    """Sum of the six parameter variances per object.

    Parameters
    ----------
    x : UncertainBox, UncertainBoxes or array_like, shape (6,) or (N, 6)
        Objects, or their variance vectors over ``[x, y, log l, log w, sin 2phi,
        cos 2phi]``.
    part : {"total", "epistemic", "aleatoric"}
        Which variance of a box to sum (arrays are always taken as given).

    Returns
    -------
    float for a single object, numpy.ndarray (N,) for a batch.

    Examples
    --------
    >>> round(total_variance([0.1, 0.2, 0.01, 0.02, 0.03, 0.04]), 12)
    0.4
    """
    var, single = _variances(x, part)
    tv = var.sum(axis=1)
    return float(tv[0]) if single else tv


def multiplicative_std(x: object, part: str = "total") -> np.ndarray:
    """Multiplicative standard deviations ``(exp(sigma_log_l), exp(sigma_log_w))``.

    Parameters
    ----------
    x : UncertainBox, UncertainBoxes or array_like, shape (6,) or (N, 6)
        As for :func:`total_variance`.
    part : {"total", "epistemic", "aleatoric"}

    Returns
    -------
    numpy.ndarray, shape (2,) for one object or (N, 2); each factor >= 1.

    Examples
    --------
    >>> multiplicative_std([0, 0, 0.04, 0.01, 0, 0]).round(6).tolist()
    [1.221403, 1.105171]
    """
    var, single = _variances(x, part)
    out = np.exp(np.sqrt(var[:, 2:4]))
    return out[0] if single else out


def entropy(class_probs: object, base: float = np.e, atol: float = 1e-6) -> float | np.ndarray:
    """Shannon entropy of the mean class distribution (MC-integrated entropy).

    Parameters
    ----------
    class_probs : array_like, shape (C,), (N, C) or (T, N, C), or UncertainBox(es)
        Softmax scores: one distribution per object, or T stochastic passes per object
        (averaged over T first). A box's ``class_probs`` are used when given a box.
    base : float
        Logarithm base (e by default: nats; 2 for bits).
    atol : float
        How far each distribution's sum may stray from 1.

    Returns
    -------
    float for (C,), numpy.ndarray (N,) otherwise. Zero probabilities add nothing
    (0 log 0 = 0).

    Examples
    --------
    >>> round(entropy([0.5, 0.5], base=2), 12)
    1.0
    >>> entropy([[[1.0, 0.0]], [[0.0, 1.0]]], base=2).tolist()  # two passes that disagree
    [1.0]
    """
    if isinstance(class_probs, (UncertainBox, UncertainBoxes)):
        if class_probs.class_probs is None:
            raise ValueError("class_probs: the box carries no class probabilities")
        class_probs = class_probs.class_probs
    try:
        p = np.asarray(class_probs, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"class_probs must be numeric, got {class_probs!r}") from None
    if p.ndim not in (1, 2, 3) or p.shape[-1] < 1:
        raise ValueError(f"class_probs must have shape (C,), (N, C) or (T, N, C), got {p.shape}")
    p = check_finite("class_probs", p)
    if (p < 0).any():
        idx = tuple(int(i) for i in np.argwhere(p < 0)[0])
        raise ValueError(f"class_probs must be non-negative, got {float(p[idx])!r} at {idx}")
    sums = p.sum(axis=-1)
    if (np.abs(sums - 1.0) > atol).any():
        idx = tuple(int(i) for i in np.argwhere(np.abs(sums - 1.0) > atol)[0])
        raise ValueError(f"class_probs must sum to 1 over classes, got {float(sums[idx])!r} "
                         f"at {idx}")
    if not (np.isfinite(base) and base > 0 and base != 1):
        raise ValueError(f"base must be positive and not 1, got {base!r}")
    mean = p.mean(axis=0) if p.ndim == 3 else p
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(mean > 0, -mean * np.log(mean), 0.0)
    h = terms.sum(axis=-1) / np.log(base)
    return float(h) if h.ndim == 0 else h
