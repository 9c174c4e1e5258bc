"""Uncertain boxes: a Gaussian over the paper's parameter vector, single and batched.

The parameter vector is ``y = [x, y, log l, log w, sin 2phi, cos 2phi]`` in the sensor
frame (x forward, y left; metres; phi counter-clockwise from +x, radians). The
footprint is the rectangle of length ``l`` along ``phi`` and width ``w`` centred at
``(x, y)``. Uncertainty is a 6x6 covariance (a variance vector is its diagonal form).

Boxes are stored in canonical form ``l >= w`` (by the mean of ``log l`` and ``log w``):
``(phi, l, w)`` and ``(phi + pi/2, w, l)`` are the same footprint, and the swap maps
``log l <-> log w`` and ``(sin 2phi, cos 2phi) -> -(sin 2phi, cos 2phi)``, a linear map
``J`` applied to the mean and as ``J C J^T`` to the covariance.

The parameters fix the box's axis only modulo pi (``sin 2phi``, ``cos 2phi``); a box
also carries a ``heading`` in ``(-pi, pi]``, the direction of travel along that axis
(``phi`` or ``phi + pi``), so a planner keeps the way an object faces. Frames, the
canonical form and the heading are defined in ``docs/design.md``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from uncertain_objects._validate import check_finite, check_nonnegative
from uncertain_objects.angles import wrap_angle
from uncertain_objects.box_geometry import box_corners, transform_matrix, wrapped_heading_moments
from uncertain_objects.box_poses import pose_parameters

__all__ = ["UncertainBox", "UncertainBoxes", "as_batch", "box_corners", "canonical_swap",
           "wrapped_heading_moments"]

FORMAT_NAME = "uncertain_objects.UncertainBoxes"
FORMAT_VERSION = 2  # 2 added heading, velocity, velocity_cov, ids, frame, origin
READABLE_VERSIONS = (1, 2)
PARAMETERS = ("x", "y", "log_l", "log_w", "sin_2phi", "cos_2phi")
# Relative size of a negative eigenvalue accepted as round-off (times the largest |eig|).
PSD_TOLERANCE = 1e-12

# The canonical swap (phi, l, w) -> (phi + pi/2, w, l) as a linear map of y.
_SWAP = np.zeros((6, 6))
_SWAP[0, 0] = _SWAP[1, 1] = 1.0
_SWAP[2, 3] = _SWAP[3, 2] = 1.0
_SWAP[4, 4] = _SWAP[5, 5] = -1.0
_SWAP_VAR = [0, 1, 3, 2, 4, 5]  # the swap on a diagonal (variance) vector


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


def _check_psd(name: str, cov: np.ndarray) -> np.ndarray:
    """Symmetrised (N, d, d) covariances; ValueError naming the first bad box."""
    n = cov.shape[0]
    asym = np.abs(cov - np.swapaxes(cov, 1, 2))
    scale = np.maximum(np.abs(cov).max(axis=(1, 2), initial=0.0), 1e-300)
    bad = asym.max(axis=(1, 2), initial=0.0) > 1e-9 * scale
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{name} must be symmetric, got asymmetry "
                         f"{float(asym[i].max())!r} in box {i}")
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    if n:
        eig = np.linalg.eigvalsh(cov)
        tol = PSD_TOLERANCE * np.abs(eig).max(axis=1)
        neg = eig[:, 0] < -tol
        if neg.any():
            i = int(np.argmax(neg))
            raise ValueError(
                f"{name} must be positive semi-definite, got eigenvalue {float(eig[i, 0])!r} "
                f"in box {i}")
    return cov


def canonical_swap(mean: np.ndarray, cov: np.ndarray | None = None, *variances):
    """Bring boxes to canonical form ``l >= w`` (the one implementation of the swap).

    Parameters
    ----------
    mean : (N, 6) parameter means; cov : (N, 6, 6), optional; variances : (N, 6)
        diagonal variance vectors (e.g. epistemic and aleatoric parts), optional.

    Returns
    -------
    swap : (N,) bool, the boxes that were swapped (``mean log l < mean log w``);
    mean, cov, *variances : new arrays with ``(phi, l, w) -> (phi + pi/2, w, l)`` applied
    to the swapped rows (``J y``, ``J C J^T``, the permuted diagonal); None stays None.
    See ``docs/design.md`` (canonical form).
    """
    swap = mean[:, 2] < mean[:, 3]
    if not swap.any():
        return (swap, mean, cov, *variances)
    mean = mean.copy()
    mean[swap] = mean[swap] @ _SWAP.T + 0.0  # no -0.0 from the sign flip (see _normalize)
    if cov is not None:
        cov = cov.copy()
        cov[swap] = _SWAP @ cov[swap] @ _SWAP.T
    out = []
    for v in variances:
        if v is not None:
            v = v.copy()
            v[swap] = v[swap][:, _SWAP_VAR]
        out.append(v)
    return (swap, mean, cov, *out)


def _normalize(mean, var, cov, var_epistemic=None, var_aleatoric=None):
    """Validate a batch and bring it to canonical form.

    Returns ``(mean (N,6), cov (N,6,6), var_epistemic (N,6)|None, var_aleatoric|None,
    swap (N,) bool)``.
    """
    # + 0.0 turns -0.0 into 0.0: atan2(0, -0.0) = pi, while a footprint drawn from a
    # zero heading component has +0.0 (the median box must be the zero-variance footprint)
    mean = _as_batch("mean", mean, None, (6,)) + 0.0
    n = mean.shape[0]
    if var is not None and cov is not None:
        raise ValueError("give either var or cov, not both (var is the diagonal form of cov)")
    if cov is not None:
        cov = _check_psd("cov", _as_batch("cov", cov, n, (6, 6)))
    else:
        if var is None:
            var = np.zeros((n, 6))
        var = _as_batch("var", var, n, (6,))
        check_nonnegative("var", var)
        cov = np.zeros((n, 6, 6))
        idx = np.arange(6)
        cov[:, idx, idx] = var
    parts = []
    for name, v in (("var_epistemic", var_epistemic), ("var_aleatoric", var_aleatoric)):
        if v is not None:
            v = _as_batch(name, v, n, (6,))
            check_nonnegative(name, v)
        parts.append(v)
    swap, mean, cov, ve, va = canonical_swap(mean, cov, *parts)
    return mean, cov, ve, va, swap


def _axis(mean: np.ndarray) -> np.ndarray:
    """The box axes atan2(sin 2phi, cos 2phi) / 2 (N,) [rad], in (-pi/2, pi/2]."""
    return 0.5 * np.arctan2(mean[:, 4], mean[:, 5])


def _headings(mean: np.ndarray, given, swap: np.ndarray) -> np.ndarray:
    """Headings (N,) in (-pi, pi]: the axis, turned by pi where ``given`` points the other
    way (``given`` is turned by pi/2 first for boxes the canonical swap turned)."""
    axis = _axis(mean)
    if given is None:
        return axis
    g = _as_batch("heading", given, mean.shape[0], ()) + 0.5 * np.pi * swap
    back = np.cos(g - axis) < 0.0
    return np.where(back, wrap_angle(axis + np.pi), axis)


def _velocity(velocity, velocity_cov, n: int):
    if velocity is None:
        if velocity_cov is not None:
            raise ValueError("velocity_cov needs velocity")
        return None, None
    vel = _as_batch("velocity", velocity, n, (2,))
    vc = None if velocity_cov is None else _check_psd(
        "velocity_cov", _as_batch("velocity_cov", velocity_cov, n, (2, 2)))
    return vel, vc


def _frozen(arr: np.ndarray | None) -> np.ndarray | None:
    if arr is None:
        return None
    arr = np.array(arr, copy=True)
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
    heading : float, optional: the direction of travel [rad]; only which way along
        the box axis counts (it is stored as the axis or the axis + pi, in (-pi, pi]).
        None: the axis itself, in (-pi/2, pi/2].
    velocity : array_like (2,), optional [m/s]; velocity_cov : (2, 2), optional
        [m^2/s^2] (needs velocity).

    Boxes with ``l < w`` are stored in canonical form (``w, l, phi + pi/2``).
    After construction ``var`` is always the diagonal of ``cov``; arrays are read-only.
    See ``docs/design.md`` (parameter vector, canonical form).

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
    heading: float | None = None
    velocity: np.ndarray | None = None
    velocity_cov: np.ndarray | None = None

    def __post_init__(self):
        try:
            mean = np.asarray(self.mean, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"mean must be numeric, got {self.mean!r}") from None
        if mean.shape != (6,):
            raise ValueError(f"mean must have shape (6,), got shape {mean.shape}")
        shapes = {"var": (6,), "cov": (6, 6), "var_epistemic": (6,), "var_aleatoric": (6,),
                  "velocity": (2,), "velocity_cov": (2, 2)}
        arrs = {}
        for k, shape in shapes.items():
            v = getattr(self, k)
            if v is not None:
                try:
                    v = np.asarray(v, dtype=np.float64)
                except (TypeError, ValueError):
                    raise ValueError(f"{k} must be numeric, got {v!r}") from None
                if v.shape != shape:
                    raise ValueError(f"{k} must have shape {shape}, got shape {v.shape}")
                v = v[None]
            arrs[k] = v
        m, c, ve, va, swap = _normalize(mean[None], arrs["var"], arrs["cov"],
                                        arrs["var_epistemic"], arrs["var_aleatoric"])
        heading = _headings(m, None if self.heading is None else [self.heading], swap)
        vel, vc = _velocity(arrs["velocity"], arrs["velocity_cov"], 1)
        if not isinstance(self.label, str):
            raise ValueError(f"label must be a str, got {self.label!r}")
        score = float(check_finite("score", np.asarray(self.score, dtype=np.float64)))
        cp = None
        if self.class_probs is not None:
            cp = check_finite("class_probs", np.asarray(self.class_probs, dtype=np.float64))
            if cp.ndim != 1:
                raise ValueError(f"class_probs must have shape (C,), got shape {cp.shape}")
            check_nonnegative("class_probs", cp)
        set_ = object.__setattr__
        set_(self, "mean", _frozen(m[0]))
        set_(self, "cov", _frozen(c[0]))
        set_(self, "var", _frozen(np.diagonal(c[0])))
        set_(self, "score", score)
        set_(self, "class_probs", _frozen(cp))
        set_(self, "var_epistemic", _frozen(None if ve is None else ve[0]))
        set_(self, "var_aleatoric", _frozen(None if va is None else va[0]))
        set_(self, "heading", float(heading[0]))
        set_(self, "velocity", _frozen(None if vel is None else vel[0]))
        set_(self, "velocity_cov", _frozen(None if vc is None else vc[0]))

    @classmethod
    def from_pose(cls, x, y, yaw, length, width, std_x=0.0, std_y=0.0, std_yaw=0.0,
                  std_length=0.0, std_width=0.0, **kwargs) -> UncertainBox:
        """A box from a pose, extents and standard deviations (uncorrelated groups).

        Parameters
        ----------
        x, y : centre [m]; yaw : heading [rad] (kept as the box's ``heading``, the
            direction of travel); length, width : extents [m] (> 0).
        std_x, std_y : position std [m]; std_yaw : heading std [rad].
        std_length, std_width : extent std [m]. The extent is log-normal with median
            ``length`` (``mean[2] = log length``) and
            ``sigma_log = sqrt(log(1 + (std_length / length)^2))``, the log-normal whose
            std equals ``std_length`` when its mean is ``length`` (so, with the median
            kept at ``length``, the std is ``std_length`` to first order).
        kwargs : label, score, class_probs, velocity, ... passed to the constructor.

        The heading part uses the wrapped-normal moments of ``2 phi``, see
        :func:`wrapped_heading_moments`: the mean of ``(sin 2phi, cos 2phi)`` shrinks by
        ``exp(-2 std_yaw^2)`` and its covariance has full rank. The N=1 case of
        :meth:`UncertainBoxes.from_poses`.
        """
        vals = dict(x=x, y=y, yaw=yaw, length=length, width=width, std_x=std_x, std_y=std_y,
                    std_yaw=std_yaw, std_length=std_length, std_width=std_width)
        for k, v in vals.items():
            if np.ndim(v) != 0:
                raise ValueError(f"{k} must be a scalar, got shape {np.shape(v)}")
        mean, cov, yaw_ = pose_parameters(**vals, std_log_length=None, std_log_width=None)
        kwargs.setdefault("heading", float(yaw_[0]))
        return cls(mean[0], cov=cov[0], **kwargs)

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
        """Box axis atan2(mean sin 2phi, mean cos 2phi) / 2 [rad], in (-pi/2, pi/2]
        (the direction of travel is :attr:`heading`)."""
        return float(0.5 * np.arctan2(self.mean[4], self.mean[5]))

    def corners(self) -> np.ndarray:
        """Corners of the median box (4, 2) [m], counter-clockwise from the front-right
        corner (front: along :attr:`heading`)."""
        return box_corners(self.x, self.y, self.heading, self.length, self.width)

    def transform(self, pose) -> UncertainBox:
        """The box seen from another frame.

        Parameters
        ----------
        pose : (tx, ty, theta), the pose of this box's frame in the target frame
            [m, m, rad]: a point p maps to ``R(theta) p + t`` and the heading to
            ``phi + theta``. The covariance maps as ``J C J^T`` with J block-diagonal:
            R(theta) on (x, y), identity on the log-extents, the rotation of
            (sin 2phi, cos 2phi) by 2 theta on the heading pair. The diagonal variance
            parts (epistemic, aleatoric) become the diagonal of ``J diag(v) J^T``;
            a velocity turns by R(theta), its covariance as ``R C R^T``.
        """
        return UncertainBoxes.from_list([self]).transform(pose)[0]

    def __repr__(self) -> str:
        return (f"UncertainBox({self.label!r}, x={self.x:.2f}, y={self.y:.2f}, "
                f"heading={self.heading:.3f}, l={self.length:.2f}, w={self.width:.2f}, "
                f"score={self.score:.2f})")


# The per-box arrays of UncertainBoxes (besides labels), in constructor order.
_ARRAY_FIELDS = ("mean", "cov", "scores", "class_probs", "var_epistemic", "var_aleatoric",
                 "heading", "velocity", "velocity_cov", "ids")


@dataclass(frozen=True, eq=False, repr=False)
class UncertainBoxes:
    """A batch of uncertain objects, struct-of-arrays: the one hand-over type from
    detector to tracker to planner (see ``docs/design.md``, harness data flow).

    Parameters
    ----------
    mean : array_like (N, 6); var : (N, 6) or cov : (N, 6, 6) (neither: zero variance).
    labels : sequence of N str (default "Car"); scores : (N,) (default 1).
    class_probs : (N, C), optional; var_epistemic, var_aleatoric : (N, 6), optional.
    heading : (N,), optional: direction of travel [rad] (which way along each box axis;
        stored in (-pi, pi]); None: the axes, in (-pi/2, pi/2].
    velocity : (N, 2) [m/s], optional; velocity_cov : (N, 2, 2) [m^2/s^2], optional
        (needs velocity).
    ids : (N,) int, optional: an identity per box (a track id; in simulation the true
        object's id, -1 for a false positive).
    frame : str, the frame the boxes are in (default ``"sensor"``).
    origin : (2,) [m], the sensor's position in that frame (default (0, 0)); distances
        from the sensor (e.g. a calibrator's distance bins) are measured from it.

    Attributes ``mean``, ``var``, ``cov`` and ``heading`` are always set (``var`` the
    diagonal of ``cov``), read-only, canonical (l >= w). ``len``, iteration
    (UncertainBox), indexing (int -> UncertainBox; slice, mask or index array ->
    UncertainBoxes, every field kept).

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
    heading: np.ndarray | None = None
    velocity: np.ndarray | None = None
    velocity_cov: np.ndarray | None = None
    ids: np.ndarray | None = None
    frame: str = "sensor"
    origin: np.ndarray | tuple = (0.0, 0.0)

    def __post_init__(self):
        m, c, ve, va, swap = _normalize(self.mean, self.var, self.cov, self.var_epistemic,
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
            check_nonnegative("class_probs", cp)
        heading = _headings(m, self.heading, swap)
        vel, vc = _velocity(self.velocity, self.velocity_cov, n)
        ids = None
        if self.ids is not None:
            raw = np.asarray(self.ids)
            if raw.shape != (n,) or not (np.issubdtype(raw.dtype, np.integer) or n == 0):
                raise ValueError(f"ids must be {n} integers, got {self.ids!r}")
            ids = raw.astype(np.int64)
        if not isinstance(self.frame, str) or not self.frame:
            raise ValueError(f"frame must be a non-empty str, got {self.frame!r}")
        origin = check_finite("origin", np.asarray(self.origin, dtype=np.float64))
        if origin.shape != (2,):
            raise ValueError(f"origin must have shape (2,), got shape {origin.shape}")
        set_ = object.__setattr__
        set_(self, "mean", _frozen(m))
        set_(self, "cov", _frozen(c))
        set_(self, "var", _frozen(np.diagonal(c, axis1=1, axis2=2)))
        set_(self, "labels", labels)
        set_(self, "scores", _frozen(scores))
        set_(self, "class_probs", _frozen(cp))
        set_(self, "var_epistemic", _frozen(ve))
        set_(self, "var_aleatoric", _frozen(va))
        set_(self, "heading", _frozen(heading))
        set_(self, "velocity", _frozen(vel))
        set_(self, "velocity_cov", _frozen(vc))
        set_(self, "ids", _frozen(ids))
        set_(self, "origin", _frozen(origin))

    @classmethod
    def from_poses(cls, x, y, yaw, length, width, *, std_x=0.0, std_y=0.0, std_yaw=0.0,
                   std_length=None, std_width=None, std_log_length=None, std_log_width=None,
                   **kwargs) -> UncertainBoxes:
        """Boxes from poses, extents and standard deviations, vectorised.

        Box by box the same as :meth:`UncertainBox.from_pose` (position, extent and
        heading uncorrelated; log-normal extents; wrapped-normal heading moments).

        Parameters
        ----------
        x, y : (N,) centres [m]; yaw : (N,) direction of travel [rad] (kept as
            ``heading``); length, width : (N,) extents [m] (> 0). Scalars broadcast.
        std_x, std_y : position std [m]; std_yaw : heading std [rad]; scalars or (N,).
        std_length, std_width : extent std [m] (the log-normal of
            :meth:`UncertainBox.from_pose`), or instead std_log_length, std_log_width :
            the std of ``log l``, ``log w`` directly [log m]. None: zero.
        kwargs : labels, scores, class_probs, velocity, velocity_cov, ids, frame,
            origin, ... passed to the constructor.

        Examples
        --------
        >>> bs = UncertainBoxes.from_poses([10.0, 20.0], [0.0, 3.5], [0.0, np.pi], 4.5, 1.9,
        ...                                std_x=0.3, std_y=0.2, std_yaw=0.05,
        ...                                velocity=[[20.0, 0.0], [-15.0, 0.0]])
        >>> [round(float(h), 4) for h in bs.heading]
        [0.0, 3.1416]
        """
        mean, cov, yaw_ = pose_parameters(x, y, yaw, length, width, std_x, std_y, std_yaw,
                                       std_length, std_width, std_log_length, std_log_width)
        kwargs.setdefault("heading", yaw_)
        return cls(mean, cov=cov, **kwargs)

    @classmethod
    def from_list(cls, boxes: Iterable[UncertainBox], frame: str = "sensor",
                  origin=(0.0, 0.0)) -> UncertainBoxes:
        """Stack single boxes (optional fields must be given for all boxes or none)."""
        boxes = list(boxes)
        if not boxes:
            return cls(np.zeros((0, 6)), frame=frame, origin=origin)
        opt = {}
        for name in ("class_probs", "var_epistemic", "var_aleatoric", "velocity",
                     "velocity_cov"):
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
                   labels=[b.label for b in boxes], scores=[b.score for b in boxes],
                   heading=[b.heading for b in boxes], frame=frame, origin=origin, **opt)

    @classmethod
    def concatenate(cls, batches: Sequence[UncertainBoxes]) -> UncertainBoxes:
        """One batch of several, in order (all in one frame and with one origin; an
        optional field must be set in every batch or in none, unless a batch is empty)."""
        batches = [b for b in batches]
        if not batches:
            raise ValueError("concatenate needs at least one UncertainBoxes")
        for i, b in enumerate(batches):
            if not isinstance(b, UncertainBoxes):
                raise ValueError(f"batches[{i}] must be UncertainBoxes, got {type(b).__name__}")
        first = batches[0]
        for i, b in enumerate(batches[1:], 1):
            if b.frame != first.frame or not np.array_equal(b.origin, first.origin):
                raise ValueError(f"batches[{i}] is in frame {b.frame!r} with origin "
                                 f"{b.origin.tolist()}, batches[0] in {first.frame!r} with "
                                 f"{first.origin.tolist()}")
        full = [b for b in batches if len(b)] or [first]
        arrays = {}
        for name in _ARRAY_FIELDS:
            have = [getattr(b, name) is not None for b in full]
            if any(have) and not all(have):
                raise ValueError(f"{name} must be set in every batch or none, missing in "
                                 f"batch {batches.index(full[have.index(False)])}")
            arrays[name] = None
            if all(have):
                try:
                    arrays[name] = np.concatenate([getattr(b, name) for b in full])
                except ValueError:
                    raise ValueError(f"{name} must have the same shape per box in every "
                                     f"batch, got {[getattr(b, name).shape for b in full]}"
                                     ) from None
        arrays["labels"] = tuple(s for b in full for s in b.labels)
        return cls._trusted(arrays, first.frame, first.origin)

    def __len__(self) -> int:
        return int(self.mean.shape[0])

    def __iter__(self) -> Iterator[UncertainBox]:
        for i in range(len(self)):
            yield self[i]

    def __repr__(self) -> str:
        counts: dict[str, int] = {}
        for s in self.labels:
            counts[s] = counts.get(s, 0) + 1
        extra = [name for name in ("velocity", "class_probs", "ids")
                 if getattr(self, name) is not None]
        return (f"UncertainBoxes(n={len(self)}, frame={self.frame!r}, labels={counts}"
                + (f", with {'/'.join(extra)}" if extra else "") + ")")

    def _opt(self, name: str, idx):
        v = getattr(self, name)
        return None if v is None else v[idx]

    def __getitem__(self, key):
        if isinstance(key, (int, np.integer)):
            n = len(self)
            if not -n <= key < n:
                raise IndexError(f"box index {key} out of range for {n} boxes")
            i = int(key)
            return UncertainBox(
                self.mean[i], cov=self.cov[i], label=self.labels[i], score=float(self.scores[i]),
                class_probs=self._opt("class_probs", i),
                var_epistemic=self._opt("var_epistemic", i),
                var_aleatoric=self._opt("var_aleatoric", i), heading=float(self.heading[i]),
                velocity=self._opt("velocity", i), velocity_cov=self._opt("velocity_cov", i))
        return self.select(key)

    def select(self, key) -> UncertainBoxes:
        """The boxes at a slice, boolean mask or index array, every field kept."""
        idx = np.atleast_1d(np.arange(len(self))[key])
        kw = {f: self._opt(f, idx) for f in _ARRAY_FIELDS}
        kw["labels"] = tuple(self.labels[i] for i in idx.tolist())
        return UncertainBoxes._trusted(kw, self.frame, self.origin)

    @classmethod
    def _trusted(cls, arrays: dict, frame: str, origin: np.ndarray) -> UncertainBoxes:
        """A batch of rows of validated batches (selection, concatenation): no checks."""
        out = object.__new__(cls)
        set_ = object.__setattr__
        for name, value in arrays.items():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            set_(out, name, value)
        set_(out, "var", np.diagonal(arrays["cov"], axis1=1, axis2=2))
        set_(out, "frame", frame)
        set_(out, "origin", origin)
        return out

    def replace_arrays(self, idx=None, **changes) -> UncertainBoxes:
        """A new batch: the rows ``idx`` (all when None), with fields replaced by
        ``changes`` (e.g. ``mean=``, ``cov=``, ``velocity=``)."""
        kw = {f: (getattr(self, f) if idx is None else self._opt(f, idx))
              for f in _ARRAY_FIELDS}
        kw["labels"] = self.labels if idx is None else [self.labels[i] for i in idx]
        kw["frame"], kw["origin"] = self.frame, self.origin
        kw.update(changes)
        return UncertainBoxes(**kw)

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
        """Box axes (N,) [rad], in (-pi/2, pi/2] (the directions of travel are
        :attr:`heading`)."""
        return _axis(self.mean)

    def distances(self) -> np.ndarray:
        """Distances (N,) of the box centres from the sensor origin [m]."""
        return np.hypot(self.mean[:, 0] - self.origin[0], self.mean[:, 1] - self.origin[1])

    def corners(self) -> np.ndarray:
        """Corners of the median boxes (N, 4, 2) [m], counter-clockwise from the
        front-right corner (front: along :attr:`heading`); see :func:`box_corners`."""
        return box_corners(self.mean[:, 0], self.mean[:, 1], self.heading, self.length,
                           self.width)

    def transform(self, pose, frame: str | None = None) -> UncertainBoxes:
        """All boxes seen from another frame; see :meth:`UncertainBox.transform`.

        ``frame`` names the target frame (None: keep the name); the sensor origin is
        moved with the boxes, so distances from the sensor do not change.
        """
        tx, ty, theta = _parse_pose(pose)
        J = transform_matrix(theta)
        t = np.array([tx, ty, 0, 0, 0, 0])
        mean = self.mean @ J.T + t
        cov = J @ self.cov @ J.T
        # variance parts are diagonal: the diagonal of J diag(v) J^T
        parts = [None if v is None else v @ (J * J).T
                 for v in (self.var_epistemic, self.var_aleatoric)]
        R = J[:2, :2]
        vel = None if self.velocity is None else self.velocity @ R.T
        vc = None if self.velocity_cov is None else R @ self.velocity_cov @ R.T
        return self.replace_arrays(
            mean=mean, cov=cov, var_epistemic=parts[0], var_aleatoric=parts[1],
            heading=wrap_angle(self.heading + theta), velocity=vel, velocity_cov=vc,
            frame=self.frame if frame is None else frame, origin=R @ self.origin + t[:2])

    def to_json(self) -> str:
        """A JSON string with a format name and version; ``from_json`` restores it exactly."""
        def arr(a):
            return None if a is None else a.tolist()
        return json.dumps({
            "format": FORMAT_NAME, "version": FORMAT_VERSION, "parameters": list(PARAMETERS),
            "mean": arr(self.mean), "cov": arr(self.cov), "labels": list(self.labels),
            "scores": arr(self.scores), "class_probs": arr(self.class_probs),
            "var_epistemic": arr(self.var_epistemic), "var_aleatoric": arr(self.var_aleatoric),
            "heading": arr(self.heading), "velocity": arr(self.velocity),
            "velocity_cov": arr(self.velocity_cov), "ids": arr(self.ids),
            "frame": self.frame, "origin": arr(self.origin),
        })

    @classmethod
    def from_json(cls, text: str) -> UncertainBoxes:
        """Read what :meth:`to_json` wrote (format versions 1 and 2)."""
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"text is not JSON: {exc}") from None
        if not isinstance(d, dict) or d.get("format") != FORMAT_NAME:
            raise ValueError(f"format must be {FORMAT_NAME!r}, got "
                             f"{d.get('format') if isinstance(d, dict) else d!r}")
        if d.get("version") not in READABLE_VERSIONS:
            raise ValueError(f"version must be one of {list(READABLE_VERSIONS)}, got "
                             f"{d.get('version')!r}")
        n = len(d["mean"])

        def arr(key, tail):
            v = d.get(key)
            return None if v is None else np.asarray(v, dtype=np.float64).reshape((n, *tail))
        cp = d.get("class_probs")
        ids = d.get("ids")
        return cls(arr("mean", (6,)), cov=arr("cov", (6, 6)), labels=d["labels"],
                   scores=arr("scores", ()),
                   class_probs=None if cp is None else
                   np.asarray(cp, dtype=np.float64).reshape((n, -1) if n else (0, 0)),
                   var_epistemic=arr("var_epistemic", (6,)),
                   var_aleatoric=arr("var_aleatoric", (6,)), heading=arr("heading", ()),
                   velocity=arr("velocity", (2,)), velocity_cov=arr("velocity_cov", (2, 2)),
                   ids=None if ids is None else np.asarray(ids, dtype=np.int64).reshape(n),
                   frame=d.get("frame", "sensor"), origin=d.get("origin", (0.0, 0.0)))


def as_batch(boxes, name: str = "boxes") -> tuple[UncertainBoxes, bool]:
    """The library's one-box-or-a-batch check.

    Parameters
    ----------
    boxes : UncertainBoxes, one UncertainBox, or a list or tuple of UncertainBox.
    name : the argument's name in the error.

    Returns
    -------
    (UncertainBoxes, single): the batch, and whether one UncertainBox was given (so a
    caller can hand back one result for one box).
    """
    if isinstance(boxes, UncertainBoxes):
        return boxes, False
    if isinstance(boxes, UncertainBox):
        return UncertainBoxes.from_list([boxes]), True
    if isinstance(boxes, (list, tuple)):
        for i, b in enumerate(boxes):
            if not isinstance(b, UncertainBox):
                raise ValueError(f"{name}[{i}] must be an UncertainBox, got {type(b).__name__}")
        return UncertainBoxes.from_list(boxes), False
    raise ValueError(f"{name} must be UncertainBoxes, an UncertainBox or a list of them, got "
                     f"{type(boxes).__name__}")
