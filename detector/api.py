"""Public detector API: :func:`load_detector` and :class:`Detector`.

Examples
--------
>>> from detector import load_detector  # doctest: +SKIP
>>> det = load_detector()  # bundled default, L1 & Dropout  # doctest: +SKIP
>>> boxes = det.detect(points, T=15)  # uncertain_objects.UncertainBoxes  # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from detector.checkpoint import model_from_checkpoint, read_checkpoint
from detector.inference import Detections, InferenceSettings, run_inference
from detector.model.configs import REGISTRY, MCMode, get_config
from detector.model.detector import GridGeometry, TwoStageDetector

__all__ = ["load_detector", "Detector", "DEFAULT_MODEL", "DEPLOY_SCORE", "DEPLOY_FLIP",
           "WEIGHTS_DIR", "deployed_flip", "resolve_device", "check_points"]

DEFAULT_MODEL = "l1_dropout"
# Score from which a detection is handed to a planner (``detect`` itself keeps every
# detection from ``InferenceSettings.score_threshold`` up, for AP and calibration).
# The closed-loop harness's ``--min-score`` default, and the level at which confident
# false positives on real scans are counted (``benchmarks/real_false_positives.py``).
DEPLOY_SCORE = 0.5
# The mirror augmentation (:mod:`detector.flip_tta`) each bundled weights file is deployed
# with, by the file's name: the classes also detected in the mirrored grid map. For the
# default's pedestrians it is what lifts moderate BEV AP40 on fresh frames over 50 (README,
# "The detector and its data"); the other files, and checkpoints given by path, run none.
DEPLOY_FLIP = {"l1_dropout": ("Pedestrian",)}
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"


def resolve_device(device: str = "auto") -> torch.device:
    """'auto' (CUDA when available), 'cpu' or 'cuda'."""
    if device not in ("auto", "cpu", "cuda"):
        raise ValueError(f"device must be one of auto, cpu, cuda; got {device!r}")
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' asked for, but torch sees no CUDA device; use "
                         "device 'cpu' or 'auto' (on the command line: --device cpu)")
    return torch.device(device)


def check_points(points) -> np.ndarray:
    """Validate a scan: (N, 4) real numbers ``[x, y, z, intensity]``, all finite.

    Returns a float32 array; raises ValueError naming the problem.
    """
    arr = np.asarray(points)
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"points must be real numbers, got dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"points must have shape (N, 4) [x, y, z, intensity], "
                         f"got {arr.shape}")
    arr = arr.astype(np.float32, copy=False)
    bad = ~np.isfinite(arr).all(1)
    if bad.any():
        raise ValueError(f"points has {int(bad.sum())} rows with NaN or inf "
                         f"(first at row {int(np.argmax(bad))})")
    return arr


class Detector:
    """A trained detector with its grid map specification.

    Parameters
    ----------
    model : the network (its configuration decides the default MC scheme).
    spec : the GridSpec it was trained on (any spec with the same layers works: the
        network is fully convolutional).
    device : torch device.
    settings : inference settings (thresholds, NMS, RoI counts).
    calibrator : an ``uncertain_objects.Calibrator`` fitted for these weights, or None.
        ``detect`` always returns the model's own (uncalibrated) variances;
        ``det.calibrator.hull(box, p)`` applies the variance scales and the conformal
        level to a box straight from ``detect``.
    """

    def __init__(self, model: TwoStageDetector, spec, device: torch.device | str = "cpu",
                 settings: InferenceSettings | None = None, calibrator=None):
        self.calibrator = calibrator
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.spec = spec
        self.settings = settings or InferenceSettings()

    @property
    def config(self):
        return self.model.config

    def __repr__(self) -> str:
        return f"Detector({self.config.display_name!r}, mode={self.config.default_mode.value})"

    def detect_detections(self, points, T: int = 15, mode: str | None = None, spec=None
                          ) -> Detections:
        """Like :meth:`detect`, returning numpy :class:`~detector.inference.Detections`."""
        spec = spec or self.spec
        T, mode = self._passes(T, mode)
        pts = check_points(points)
        if pts.shape[0] == 0:
            return Detections.empty()
        return self.detect_grid(self._grid(pts, spec), T, mode, spec, points=pts)

    def grid(self, points, spec=None) -> torch.Tensor:
        """The grid map (1, C, H, W) of one scan on ``spec`` (default: the training
        spec), on the detector's device: the first half of :meth:`detect`."""
        return self._grid(check_points(points), spec or self.spec)

    def detect_grid(self, grid: torch.Tensor, T: int = 15, mode: str | None = None,
                    spec=None, points=None) -> Detections:
        """Detections in a grid map that :meth:`grid` built on the same ``spec``: the
        second half of :meth:`detect`. With the scan ``points`` the grid was built
        from, detections with fewer than ``settings.min_points`` returns off the ground
        are dropped (:func:`detector.evidence.keep_supported`), as :meth:`detect` does."""
        from detector.evidence import keep_supported

        spec = spec or self.spec
        T, mode = self._passes(T, mode)
        geo = GridGeometry(float(spec.x_range[0]), float(spec.y_range[0]),
                           float(spec.cell_size))
        det = run_inference(self.model, grid.to(self.device), geo, T, mode, self.settings)
        if points is None:
            return det
        return keep_supported(det, check_points(points), spec, self.settings.min_points)

    def _passes(self, T, mode) -> tuple[int, MCMode]:
        if isinstance(T, bool) or not isinstance(T, (int, np.integer)) or T < 1:
            raise ValueError(f"T must be an integer >= 1, got {T!r}")
        return int(T), self.config.default_mode if mode is None else MCMode.parse(mode)

    def _grid(self, pts: np.ndarray, spec) -> torch.Tensor:
        from detector.gridmap import build_gridmap

        if len(spec.channels) != self.model.in_channels:
            raise ValueError(f"spec has {len(spec.channels)} layers, the model "
                             f"expects {self.model.in_channels}")
        grid = torch.from_numpy(np.ascontiguousarray(build_gridmap(pts, spec)))[None]
        return grid.to(self.device)

    def detect(self, points, T: int = 15, mode: str | None = None, spec=None):
        """Detect objects in one lidar scan.

        Parameters
        ----------
        points : (N, 4) ``[x, y, z, intensity]``, sensor frame [m]. An empty scan gives
            an empty result.
        T : MC passes (ignored for configurations without dropout and for
            ``mode='deterministic'``).
        mode : 'full_passes', 'batched_head', 'anchorwise' or 'deterministic'; None
            takes the configuration's default.
        spec : grid map spec to run on (default: the training spec), e.g.
            ``GridSpec.surround()`` for 360 degrees.

        Returns
        -------
        uncertain_objects.UncertainBoxes : sensor-frame means
        ``[x, y, log l, log w, sin 2phi, cos 2phi]``, full covariances (epistemic plus
        aleatoric, the model's own, uncalibrated), scores, labels, class probabilities
        (car, pedestrian, cyclist, background) and per-part variances.
        """
        return self.detect_detections(points, T, mode, spec).to_uncertain_boxes()


def deployed_flip(model: str | Path | None = None, checkpoint: str | Path | None = None
                  ) -> tuple[str, ...]:
    """The classes :func:`load_detector` mirrors by default for these arguments: the
    bundled weights' ``DEPLOY_FLIP`` entry, none for a checkpoint file."""
    name = DEFAULT_MODEL if model is None else model
    if checkpoint is not None or not (isinstance(name, str) and name in REGISTRY):
        return ()
    return tuple(DEPLOY_FLIP.get(get_config(name).weights, ()))


def load_detector(model: str | Path | None = None, *, checkpoint: str | Path | None = None,
                  device: str = "auto", flip_tta=None) -> Detector:
    """Load a detector.

    Parameters
    ----------
    model : None (the bundled default, ``l1_dropout``), a registry key (its bundled
        weights, e.g. ``anch_dropout`` runs ``dropout_head``'s weights), or a
        checkpoint path.
    checkpoint : with a registry key, a checkpoint to use instead of bundled weights;
        it must hold that configuration or one with the same architecture.
    device : 'auto', 'cpu' or 'cuda'.
    flip_tta : class names (e.g. ``("Pedestrian",)``) also detected in the grid map
        mirrored across the sensor's x axis (:mod:`detector.flip_tta`, twice the network's
        work); None (default): what the weights are deployed with (:func:`deployed_flip`:
        pedestrians for the bundled default, none otherwise); ``()``: none.
    """
    from detector.gridmap import GridSpec
    from detector.model.anchors import CLASSES

    names = deployed_flip(model, checkpoint) if flip_tta is None else tuple(flip_tta)
    if isinstance(flip_tta, str) or any(c not in CLASSES for c in names):
        raise ValueError(f"flip_tta must be class names of {CLASSES}, got {flip_tta!r}")

    dev = resolve_device(device)
    name = DEFAULT_MODEL if model is None else model
    config = None
    if isinstance(name, str) and name in REGISTRY:
        config = get_config(name)
        path = Path(checkpoint) if checkpoint is not None else WEIGHTS_DIR / f"{config.weights}.pt"
        if checkpoint is None and not path.is_file():
            raise FileNotFoundError(f"no bundled weights for {config.key!r} ({path}); train "
                                    f"them with 'uncertain-objects train' or pass checkpoint=")
    else:
        path = Path(name)
        if not path.suffix and not path.exists():
            raise ValueError(f"model must be a configuration ({', '.join(REGISTRY)}) or a "
                             f"checkpoint path; got {name!r}")
    from detector.calibration_io import load_calibration_for

    data = read_checkpoint(path)
    net = model_from_checkpoint(data, config.key if config else None)
    settings = InferenceSettings(flip_classes=tuple(CLASSES.index(c) for c in names))
    return Detector(net, GridSpec.from_dict(data["gridspec"]), dev, settings=settings,
                    calibrator=load_calibration_for(path))
