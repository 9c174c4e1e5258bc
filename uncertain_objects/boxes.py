"""Uncertain boxes: a Gaussian over the paper's parameter vector, single and batched.

The parameter vector is ``y = [x, y, log l, log w, sin 2phi, cos 2phi]`` in the sensor
frame (x forward, y left; metres; phi counter-clockwise from +x, radians). The
footprint is the rectangle of length ``l`` along ``phi`` and width ``w`` centred at
``(x, y)``. Uncertainty is a 6x6 covariance (a variance vector is its diagonal form).

Boxes are stored in canonical form ``l >= w`` (by the mean of ``log l`` and ``log w``):
``(phi, l, w)`` and ``(phi + pi/2, w, l)`` are the same footprint, and the swap maps
``log l <-> log w`` and ``(sin 2phi, cos 2phi) -> -(sin 2phi, cos 2phi)``, a linear map
``J`` applied to the mean and as ``J C J^T`` to the covariance.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from uncertain_objects._validate import check_finite
from uncertain_objects.box_geometry import box_corners, transform_matrix, wrapped_heading_moments

__all__ = ["UncertainBox", "UncertainBoxes", "box_corners", "wrapped_heading_moments"]

FORMAT_NAME = "uncertain_objects.UncertainBoxes"
FORMAT_VERSION = 1
PARAMETERS = ("x", "y", "log_l", "log_w", "sin_2phi", "cos_2phi")
# Relative size of a negative eigenvalue accepted as round-off (times the largest |eig|).
PSD_TOLERANCE = 1e-12

# The canonical swap (phi, l, w) -> (phi + pi/2, w, l) as a linear map of y.
_SWAP = np.zeros((6, 6))
_SWAP[0, 0] = _SWAP[1, 1] = 1.0
_SWAP[2, 3] = _SWAP[3, 2] = 1.0
_SWAP[4, 4] = _SWAP[5, 5] = -1.0


def _as_batch(name: str, value, n: int | None, tail: tuple[int, ...]) -> np.ndarray:
    """A finite float64 array of shape (n, *tail); n=None takes it from the value."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {value!r}") from None
    want = ("N" if n is None else n, *tail)
    if arr.ndim != 1 + len(tail) or arr.shape[1:] != tail or (n is not None and arr.shape[0] != n):
        raise ValueError(f"{name} must have shape {want}, got shape {arr.shape}")
    return check_finite(name, arr)


def _check_nonnegative(name: str, arr: np.ndarray) -> None:
    bad = arr < 0
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be non-negative, got {float(arr[idx])!r} at index {idx}")


def _normalize(mean, var, cov, var_epistemic=None, var_aleatoric=None):
    """Validate a batch and bring it to canonical form.

    Returns ``(mean (N,6), cov (N,6,6), var_epistemic (N,6)|None, var_aleatoric|None)``.
    """
    mean = _as_batch("mean", mean, None, (6,))
    n = mean.shape[0]
    if var is not None and cov is not None:
        raise ValueError("give either var or cov, not both (var is the diagonal form of cov)")
    if cov is not None:
        cov = _as_batch("cov", cov, n, (6, 6))
        asym = np.abs(cov - np.swapaxes(cov, 1, 2))
        scale = np.maximum(np.abs(cov).max(axis=(1, 2), initial=0.0), 1e-300)
        bad = asym.max(axis=(1, 2), initial=0.0) > 1e-9 * scale
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"cov must be symmetric, got asymmetry "
                             f"{float(asym[i].max())!r} in box {i}")
        cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
        if n:
            eig = np.linalg.eigvalsh(cov)
            tol = PSD_TOLERANCE * np.abs(eig).max(axis=1)
            neg = eig[:, 0] < -tol
            if neg.any():
                i = int(np.argmax(neg))
                raise ValueError(
                    f"cov must be positive semi-definite, got eigenvalue {float(eig[i, 0])!r} "
                    f"in box {i}")
    else:
        if var is None:
            var = np.zeros((n, 6))
        var = _as_batch("var", var, n, (6,))
        _check_nonnegative("var", var)
        cov = np.zeros((n, 6, 6))
        idx = np.arange(6)
        cov[:, idx, idx] = var
    parts = []
    for name, v in (("var_epistemic", var_epistemic), ("var_aleatoric", var_aleatoric)):
        if v is not None:
            v = _as_batch(name, v, n, (6,)).copy()
            _check_nonnegative(name, v)
        parts.append(v)
    swap = mean[:, 2] < mean[:, 3]
    if swap.any():
        mean = mean.copy()
        mean[swap] = mean[swap] @ _SWAP.T
        cov = cov.copy()
        cov[swap] = _SWAP @ cov[swap] @ _SWAP.T
        for v in parts:
            if v is not None:
                v[swap] = v[swap][:, [0, 1, 3, 2, 4, 5]]
    return mean, cov, parts[0], parts[1]


def _frozen(arr: np.ndarray | None) -> np.ndarray | None:
    if arr is None:
        return None
    arr = np.array(arr, dtype=np.float64, copy=True)
    arr.setflags(write=False)
    return arr


def _parse_pose(pose) -> tuple[float, float, float]:
    arr = check_finite("pose", np.asarray(pose, dtype=np.float64))
    if arr.shape != (3,):
        raise ValueError(f"pose must be (tx, ty, theta), got shape {arr.shape}")
    return float(arr[0]), float(arr[1]), float(arr[2])


@dataclass(frozen=True, eq=False)
class UncertainBox:
    """One uncertain object: a Gaussian over ``[x, y, log l, log w, sin 2phi, cos 2phi]``.

    Parameters
    ----------
    mean : array_like (6,), sensor frame; x, y [m], log-extents of l, w [log m]. The
        ``(sin, cos)`` part need not lie on the unit circle.
    var : array_like (6,), optional: per-component variances (uncorrelated).
    cov : array_like (6,6), optional: full covariance, positive semi-definite (zero
        variance is legal; eigenvalues above ``-1e-12`` times the largest one are
        taken as round-off). Neither given: zero variance.
    label : str, class name. score : float, detection score.
    class_probs : array_like (C,), optional class probabilities.
    var_epistemic, var_aleatoric : array_like (6,), optional variance parts.

    Boxes with ``l < w`` are stored in canonical form (``w, l, phi + pi/2``).
    After construction ``var`` is always the diagonal of ``cov``; arrays are read-only.

    Examples
    --------
    >>> b = UncertainBox([0, 0, np.log(2.0), np.log(4.0), 0, 1])
    >>> round(b.length, 6), round(b.width, 6), round(b.yaw, 6)
    (4.0, 2.0, 1.570796)
    """

    mean: np.ndarray
    var: np.ndarray | None = None
    cov: np.ndarray | None = None
    label: str = "Car"
    score: float = 1.0
    class_probs: np.ndarray | None = None
    var_epistemic: np.ndarray | None = None
    var_aleatoric: np.ndarray | None = None

    def __post_init__(self):
        try:
            mean = np.asarray(self.mean, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"mean must be numeric, got {self.mean!r}") from None
        if mean.shape != (6,):
            raise ValueError(f"mean must have shape (6,), got shape {mean.shape}")
        var = None if self.var is None else np.asarray(self.var, dtype=np.float64)
        cov = None if self.cov is None else np.asarray(self.cov, dtype=np.float64)
        if var is not None and var.shape != (6,):
            raise ValueError(f"var must have shape (6,), got shape {var.shape}")
        if cov is not None and cov.shape != (6, 6):
            raise ValueError(f"cov must have shape (6, 6), got shape {cov.shape}")
        extra = [None if v is None else np.asarray(v, dtype=np.float64)[None]
                 for v in (self.var_epistemic, self.var_aleatoric)]
        m, c, ve, va = _normalize(mean[None], None if var is None else var[None],
                                  None if cov is None else cov[None], *extra)
        if not isinstance(self.label, str):
            raise ValueError(f"label must be a str, got {self.label!r}")
        score = float(check_finite("score", np.asarray(self.score, dtype=np.float64)))
        cp = None
        if self.class_probs is not None:
            cp = check_finite("class_probs", np.asarray(self.class_probs, dtype=np.float64))
            if cp.ndim != 1:
                raise ValueError(f"class_probs must have shape (C,), got shape {cp.shape}")
            _check_nonnegative("class_probs", cp)
        set_ = object.__setattr__
        set_(self, "mean", _frozen(m[0]))
        set_(self, "cov", _frozen(c[0]))
        set_(self, "var", _frozen(np.diagonal(c[0])))
        set_(self, "score", score)
        set_(self, "class_probs", _frozen(cp))
        set_(self, "var_epistemic", _frozen(None if ve is None else ve[0]))
        set_(self, "var_aleatoric", _frozen(None if va is None else va[0]))

    @classmethod
    def from_pose(cls, x, y, yaw, length, width, std_x=0.0, std_y=0.0, std_yaw=0.0,
                  std_length=0.0, std_width=0.0, **kwargs) -> UncertainBox:
        """A box from a pose, extents and standard deviations (uncorrelated groups).

        Parameters
        ----------
        x, y : centre [m]; yaw : heading [rad]; length, width : extents [m] (> 0).
        std_x, std_y : position std [m]; std_yaw : heading std [rad].
        std_length, std_width : extent std [m]. The extent is log-normal with median
            ``length`` (``mean[2] = log length``) and
            ``sigma_log = sqrt(log(1 + (std_length / length)^2))``, the log-normal whose
            std equals ``std_length`` when its mean is ``length`` (so, with the median
            kept at ``length``, the std is ``std_length`` to first order).
        kwargs : label, score, class_probs, ... passed to the constructor.

        The heading part uses the wrapped-normal moments of ``2 phi``, see
        :func:`wrapped_heading_moments`: the mean of ``(sin 2phi, cos 2phi)`` shrinks by
        ``exp(-2 std_yaw^2)`` and its covariance has full rank.
        """
        vals = {k: float(check_finite(k, np.asarray(v, dtype=np.float64))) for k, v in dict(
            x=x, y=y, yaw=yaw, length=length, width=width, std_x=std_x, std_y=std_y,
            std_yaw=std_yaw, std_length=std_length, std_width=std_width).items()}
        for k in ("length", "width"):
            if vals[k] <= 0:
                raise ValueError(f"{k} must be positive, got {vals[k]!r}")
        for k in ("std_x", "std_y", "std_yaw", "std_length", "std_width"):
            if vals[k] < 0:
                raise ValueError(f"{k} must be non-negative, got {vals[k]!r}")
        hm, hc = wrapped_heading_moments(vals["yaw"], vals["std_yaw"])
        mean = np.array([vals["x"], vals["y"], np.log(vals["length"]), np.log(vals["width"]),
                         hm[0], hm[1]])
        cov = np.zeros((6, 6))
        cov[0, 0], cov[1, 1] = vals["std_x"] ** 2, vals["std_y"] ** 2
        cov[2, 2] = np.log1p((vals["std_length"] / vals["length"]) ** 2)
        cov[3, 3] = np.log1p((vals["std_width"] / vals["width"]) ** 2)
        cov[4:, 4:] = hc
        return cls(mean, cov=cov, **kwargs)

    @property
    def x(self) -> float:
        """Centre x [m]."""
        return float(self.mean[0])

    @property
    def y(self) -> float:
        """Centre y [m]."""
        return float(self.mean[1])

    @property
    def length(self) -> float:
        """Median length exp(mean log l) [m]."""
        return float(np.exp(self.mean[2]))

    @property
    def width(self) -> float:
        """Median width exp(mean log w) [m]."""
        return float(np.exp(self.mean[3]))

    @property
    def yaw(self) -> float:
        """Heading atan2(mean sin 2phi, mean cos 2phi) / 2 [rad], in (-pi/2, pi/2]."""
        return float(0.5 * np.arctan2(self.mean[4], self.mean[5]))

    def corners(self) -> np.ndarray:
        """Corners of the median box (4, 2) [m], counter-clockwise."""
        return box_corners(self.x, self.y, self.yaw, self.length, self.width)

    def transform(self, pose) -> UncertainBox:
        """The box seen from another frame.

        Parameters
        ----------
        pose : (tx, ty, theta), the pose of this box's frame in the target frame
            [m, m, rad]: a point p maps to ``R(theta) p + t`` and the heading to
            ``phi + theta``. The covariance maps as ``J C J^T`` with J block-diagonal:
            R(theta) on (x, y), identity on the log-extents, the rotation of
            (sin 2phi, cos 2phi) by 2 theta on the heading pair. The diagonal variance
            parts (epistemic, aleatoric) become the diagonal of ``J diag(v) J^T``.
        """
        return UncertainBoxes.from_list([self]).transform(pose)[0]


@dataclass(frozen=True, eq=False)
class UncertainBoxes:
    """A batch of uncertain objects, struct-of-arrays (the hand-over from a detector).

    Parameters
    ----------
    mean : array_like (N, 6); var : (N, 6) or cov : (N, 6, 6) (neither: zero variance).
    labels : sequence of N str (default "Car"); scores : (N,) (default 1).
    class_probs : (N, C), optional; var_epistemic, var_aleatoric : (N, 6), optional.

    Attributes ``mean``, ``var``, ``cov`` are always set (``var`` the diagonal of
    ``cov``), read-only, canonical (l >= w). ``len``, iteration (UncertainBox),
    indexing (int -> UncertainBox; slice, mask or index array -> UncertainBoxes).

    Examples
    --------
    >>> bs = UncertainBoxes(np.array([[0, 0, np.log(4), np.log(2), 0, 1.0]]),
    ...                     var=np.full((1, 6), 0.01))
    >>> len(bs), bs.cov.shape
    (1, (1, 6, 6))
    """

    mean: np.ndarray
    var: np.ndarray | None = None
    cov: np.ndarray | None = None
    labels: Sequence[str] | None = None
    scores: np.ndarray | None = None
    class_probs: np.ndarray | None = None
    var_epistemic: np.ndarray | None = None
    var_aleatoric: np.ndarray | None = None

    def __post_init__(self):
        m, c, ve, va = _normalize(self.mean, self.var, self.cov, self.var_epistemic,
                                  self.var_aleatoric)
        n = m.shape[0]
        if self.labels is None:
            labels = ("Car",) * n
        else:
            if isinstance(self.labels, str):
                raise ValueError(f"labels must be a sequence of str, got {self.labels!r}")
            labels = tuple(self.labels)
            if len(labels) != n or not all(isinstance(s, str) for s in labels):
                raise ValueError(f"labels must be {n} str, got {self.labels!r}")
        scores = np.ones(n) if self.scores is None else _as_batch("scores", self.scores, n, ())
        cp = None
        if self.class_probs is not None:
            cp = np.asarray(self.class_probs, dtype=np.float64)
            if cp.ndim != 2:
                raise ValueError(f"class_probs must have shape (N, C), got shape {cp.shape}")
            cp = _as_batch("class_probs", cp, n, cp.shape[1:])
            _check_nonnegative("class_probs", cp)
        set_ = object.__setattr__
        set_(self, "mean", _frozen(m))
        set_(self, "cov", _frozen(c))
        set_(self, "var", _frozen(np.diagonal(c, axis1=1, axis2=2)))
        set_(self, "labels", labels)
        set_(self, "scores", _frozen(scores))
        set_(self, "class_probs", _frozen(cp))
        set_(self, "var_epistemic", _frozen(ve))
        set_(self, "var_aleatoric", _frozen(va))

    @classmethod
    def from_list(cls, boxes: Iterable[UncertainBox]) -> UncertainBoxes:
        """Stack single boxes (optional fields must be given for all boxes or none)."""
        boxes = list(boxes)
        if not boxes:
            return cls(np.zeros((0, 6)))
        opt = {}
        for name in ("class_probs", "var_epistemic", "var_aleatoric"):
            have = [getattr(b, name) is not None for b in boxes]
            if any(have) and not all(have):
                raise ValueError(f"{name} must be given for all boxes or none, "
                                 f"missing in box {have.index(False)}")
            if all(have):
                try:
                    opt[name] = np.stack([getattr(b, name) for b in boxes])
                except ValueError:
                    raise ValueError(f"{name} must have the same length in all boxes") from None
        return cls(np.stack([b.mean for b in boxes]), cov=np.stack([b.cov for b in boxes]),
                   labels=[b.label for b in boxes], scores=[b.score for b in boxes], **opt)

    def __len__(self) -> int:
        return int(self.mean.shape[0])

    def __iter__(self) -> Iterator[UncertainBox]:
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, key):
        if isinstance(key, (int, np.integer)):
            n = len(self)
            if not -n <= key < n:
                raise IndexError(f"box index {key} out of range for {n} boxes")
            i = int(key)
            return UncertainBox(
                self.mean[i], cov=self.cov[i], label=self.labels[i], score=float(self.scores[i]),
                class_probs=None if self.class_probs is None else self.class_probs[i],
                var_epistemic=None if self.var_epistemic is None else self.var_epistemic[i],
                var_aleatoric=None if self.var_aleatoric is None else self.var_aleatoric[i])
        idx = np.arange(len(self))[key]
        idx = np.atleast_1d(idx)
        return UncertainBoxes(
            self.mean[idx], cov=self.cov[idx], labels=[self.labels[i] for i in idx],
            scores=self.scores[idx],
            class_probs=None if self.class_probs is None else self.class_probs[idx],
            var_epistemic=None if self.var_epistemic is None else self.var_epistemic[idx],
            var_aleatoric=None if self.var_aleatoric is None else self.var_aleatoric[idx])

    @property
    def length(self) -> np.ndarray:
        """Median lengths (N,) [m]."""
        return np.exp(self.mean[:, 2])

    @property
    def width(self) -> np.ndarray:
        """Median widths (N,) [m]."""
        return np.exp(self.mean[:, 3])

    @property
    def yaw(self) -> np.ndarray:
        """Headings (N,) [rad], in (-pi/2, pi/2]."""
        return 0.5 * np.arctan2(self.mean[:, 4], self.mean[:, 5])

    def corners(self) -> np.ndarray:
        """Corners of the median boxes (N, 4, 2) [m], counter-clockwise."""
        return box_corners(self.mean[:, 0], self.mean[:, 1], self.yaw, self.length, self.width)

    def transform(self, pose) -> UncertainBoxes:
        """All boxes seen from another frame; see :meth:`UncertainBox.transform`."""
        tx, ty, theta = _parse_pose(pose)
        J = transform_matrix(theta)
        mean = self.mean @ J.T + np.array([tx, ty, 0, 0, 0, 0])
        cov = J @ self.cov @ J.T
        # variance parts are diagonal: the diagonal of J diag(v) J^T
        parts = [None if v is None else v @ (J * J).T
                 for v in (self.var_epistemic, self.var_aleatoric)]
        return UncertainBoxes(mean, cov=cov, labels=self.labels, scores=self.scores,
                              class_probs=self.class_probs, var_epistemic=parts[0],
                              var_aleatoric=parts[1])

    def to_json(self) -> str:
        """A JSON string with a format name and version; ``from_json`` restores it exactly."""
        def arr(a):
            return None if a is None else a.tolist()
        return json.dumps({
            "format": FORMAT_NAME, "version": FORMAT_VERSION, "parameters": list(PARAMETERS),
            "mean": arr(self.mean), "cov": arr(self.cov), "labels": list(self.labels),
            "scores": arr(self.scores), "class_probs": arr(self.class_probs),
            "var_epistemic": arr(self.var_epistemic), "var_aleatoric": arr(self.var_aleatoric),
        })

    @classmethod
    def from_json(cls, text: str) -> UncertainBoxes:
        """Read what :meth:`to_json` wrote (format version 1)."""
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"text is not JSON: {exc}") from None
        if not isinstance(d, dict) or d.get("format") != FORMAT_NAME:
            raise ValueError(f"format must be {FORMAT_NAME!r}, got "
                             f"{d.get('format') if isinstance(d, dict) else d!r}")
        if d.get("version") != FORMAT_VERSION:
            raise ValueError(f"version must be {FORMAT_VERSION}, got {d.get('version')!r}")
        n = len(d["mean"])

        def arr(key, tail):
            v = d.get(key)
            return None if v is None else np.asarray(v, dtype=np.float64).reshape((n, *tail))
        cp = d.get("class_probs")
        return cls(arr("mean", (6,)), cov=arr("cov", (6, 6)), labels=d["labels"],
                   scores=arr("scores", ()),
                   class_probs=None if cp is None else
                   np.asarray(cp, dtype=np.float64).reshape((n, -1) if n else (0, 0)),
                   var_epistemic=arr("var_epistemic", (6,)),
                   var_aleatoric=arr("var_aleatoric", (6,)))
