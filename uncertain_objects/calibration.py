"""Calibrated confidence hulls: variance scales and a conformal level, fitted on held-out data.

A joint hull holds the true footprint with probability >= p only as far as the
detector's covariances are right. :class:`Calibrator` fits, on held-out *matched*
detections (detection, true footprint; pairs made by
:func:`uncertain_objects.matching.match_detections`), two corrections and applies
both at run time. "Calibrated hull" always means both steps.

1. **Variance scales.** Per class and per parameter group (position ``[x, y]``, extent
   ``[log l, log w]``, heading ``[sin 2phi, cos 2phi]``) one factor ``s`` with
   ``cov_group -> s * cov_group``, fitted by maximum likelihood of the true
   parameters under each detection's Gaussian (:func:`fit_variance_scales`); for the
   heading, of the true *angle* under the projected normal that the (sin 2phi,
   cos 2phi) Gaussian implies, since a true heading is a point on the unit circle
   and carries no radial information.
   :func:`scale_covariances` applies them to the full 6x6 covariance, cross-group
   blocks scaled by ``sqrt(s_i s_j)`` (``D C D`` with ``D`` diagonal, so the matrix
   stays positive semi-definite).
2. **Conformal level.** The score of a calibration object is
   :func:`~uncertain_objects.coverage.coverage_level` of its *scaled* box: the smallest
   p whose joint hull holds its true footprint. With n scores, the calibrated level for
   nominal p is the ``ceil((n + 1) p)``-th smallest score (:func:`conformal_level`);
   the joint hull at that level then holds the true footprint of a fresh detection with
   probability >= p (split conformal prediction; Vovk et al. 2005, Lei et al. 2018),
   whether or not step 1 left the variances right. Step 1 makes the hulls' *shape*
   right (which group to widen), step 2 makes the *level* exact. The sorted scores
   are kept, so any p can be asked at run time.

Assumptions
-----------
- *Exchangeability*: calibration and run-time detections come from the same
  distribution (same detector, sensor, class mix, distance range, weather). The
  guarantee is marginal over such detections, not conditional on one object; with
  per-class levels it holds per class (given the label used at fit and run time).
- It covers *matched* detections only. Objects the detector misses and detections
  with no object are separate rates (reported by the evaluation), not part of p.
- Calibration data must not be data the detector trained on.

Classes with fewer than ``min_samples`` matched detections, or too few for the highest
requested level (n < p / (1 - p)), and labels never seen at fit time, use the pooled
fit over all classes; :meth:`Calibrator.summary` records which and why.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import erfcx
from scipy.stats import norm

from uncertain_objects._validate import check_finite, check_probability
from uncertain_objects.boxes import UncertainBox, UncertainBoxes, box_corners
from uncertain_objects.coverage import coverage_level
from uncertain_objects.hull import Hull, confidence_hulls

FORMAT_NAME = "uncertain_objects.Calibrator"
FORMAT_VERSION = 1
GROUPS = ("position", "extent", "heading")
"""Parameter groups, each with one variance scale: [x, y], [log l, log w], [sin, cos]."""
DEFAULT_P_LEVELS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99)
DEFAULT_MIN_SAMPLES = 50
SCALE_BOUNDS = (1e-6, 1e6)
"""Fitted scales are clipped to this range (degenerate data, e.g. exact predictions)."""

MIN_LEVEL = 1e-12
"""The smallest level returned: a score of 0 means even this joint hull held it."""

_GROUP_SLICES = (slice(0, 2), slice(2, 4), slice(4, 6))
_RANK_TOL = 1e-9  # eigenvalues below this times the group's largest count as zero

__all__ = [
    "DEFAULT_P_LEVELS",
    "GROUPS",
    "Calibrator",
    "ClassCalibration",
    "ScaleFit",
    "conformal_level",
    "fit_variance_scales",
    "min_calibration_size",
    "scale_covariances",
    "true_parameters",
]


# --------------------------------------------------------------------------- truth


def _params_from_corners(corners: np.ndarray) -> np.ndarray:
    """Canonical parameters (K, 6) of rectangles (K, 4, 2) given in polygon order."""
    e0 = corners[:, 1] - corners[:, 0]
    e1 = corners[:, 2] - corners[:, 1]
    n0 = np.hypot(e0[:, 0], e0[:, 1])
    n1 = np.hypot(e1[:, 0], e1[:, 1])
    scale = np.maximum(n0 + n1, 1e-300)
    gap = np.hypot(*(corners[:, 0] + corners[:, 2] - corners[:, 1] - corners[:, 3]).T)
    with np.errstate(divide="ignore", invalid="ignore"):
        ortho = np.abs(np.sum(e0 * e1, axis=1)) / scale**2
    bad = (gap > 1e-6 * scale) | (ortho > 1e-6) | (np.minimum(n0, n1) <= 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"true_corners[{i}] is not a rectangle with positive sides in "
                         f"polygon order: {corners[i].tolist()}")
    long_is_0 = n0 >= n1
    along = np.where(long_is_0[:, None], e0, e1)
    psi = 2.0 * np.arctan2(along[:, 1], along[:, 0])  # 2 phi: the edge's sign drops out
    return np.column_stack([corners.mean(axis=1), np.log(np.maximum(n0, n1)),
                            np.log(np.minimum(n0, n1)), np.sin(psi), np.cos(psi)])


def true_parameters(truth) -> tuple[np.ndarray, np.ndarray]:
    """True footprints as canonical parameter vectors and as corners.

    Parameters
    ----------
    truth : array_like (K, 4, 2) rectangle corners [m] in polygon order (either turning
        sense), sensor frame; or (K, 6) parameter vectors
        ``[x, y, log l, log w, sin 2phi, cos 2phi]`` (only the angle of the (sin, cos)
        pair is used).

    Returns
    -------
    params : ndarray (K, 6), canonical (l >= w) with (sin 2phi, cos 2phi) on the unit
        circle.
    corners : ndarray (K, 4, 2) [m].

    Examples
    --------
    >>> p, c = true_parameters([[0.0, 0.0, np.log(2.0), np.log(4.0), 0.0, 1.0]])
    >>> np.round(np.exp(p[0, 2:4]), 6).tolist(), np.round(p[0, 4:], 6).tolist()
    ([4.0, 2.0], [0.0, -1.0])
    """
    arr = check_finite("true_corners", np.asarray(truth, dtype=np.float64))
    if arr.ndim == 2 and arr.shape[1] == 6:
        corners = box_corners(arr[:, 0], arr[:, 1], 0.5 * np.arctan2(arr[:, 4], arr[:, 5]),
                              np.exp(arr[:, 2]), np.exp(arr[:, 3]))
    elif arr.ndim == 3 and arr.shape[1:] == (4, 2):
        corners = arr
    else:
        raise ValueError(f"true_corners must have shape (K, 4, 2) (corners) or (K, 6) "
                         f"(parameter vectors), got shape {arr.shape}")
    return _params_from_corners(corners), corners


def _pinv_quadratic(S: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``r' S^+ r`` and rank of S for (K, d, d), (K, d), pseudo-inverse via ``eigh``."""
    w, V = np.linalg.eigh(S)
    keep = w > _RANK_TOL * np.maximum(w[:, -1:], 0.0)
    keep &= w > 0
    z = np.einsum("kij,ki->kj", V, r)
    q = np.sum(np.where(keep, z**2 / np.where(keep, w, 1.0), 0.0), axis=1)
    return q, keep.sum(axis=1)


def _align_truth(mean: np.ndarray, cov: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Pick, per object, the truth's representation nearer to the detection.

    ``(l, w, phi)`` and ``(w, l, phi + pi/2)`` are the same footprint; canonical form
    (l >= w) picks one, but for a near-square object the detection may be canonical the
    other way round. Each object's truth is written in the form with the smaller
    Mahalanobis distance (extent and heading groups, pseudo-inverse) to the detection,
    i.e. the form the detection's distribution explains.
    """
    swapped = params.copy()
    swapped[:, 2], swapped[:, 3] = params[:, 3], params[:, 2]
    swapped[:, 4:] = -params[:, 4:]
    d = []
    for cand in (params, swapped):
        q_ext, _ = _pinv_quadratic(cov[:, 2:4, 2:4], cand[:, 2:4] - mean[:, 2:4])
        q_head, _ = _pinv_quadratic(cov[:, 4:6, 4:6], cand[:, 4:6] - mean[:, 4:6])
        d.append(q_ext + q_head)
    return np.where((d[1] < d[0])[:, None], swapped, params)


# --------------------------------------------------------------------------- step 1


@dataclass(frozen=True)
class ScaleFit:
    """Maximum-likelihood variance scales of one set of detections.

    Attributes
    ----------
    scales : tuple of 3 float, one per group in :data:`GROUPS` (multiply the covariance).
    scale_se : tuple of 3 float, standard errors of the scales (observed information,
        delta method); inf where a group had no information.
    n_used : tuple of 3 int, objects that informed each group (a zero-variance group
        carries none; see :func:`fit_variance_scales`).
    """

    scales: tuple[float, float, float]
    scale_se: tuple[float, float, float]
    n_used: tuple[int, int, int]


def _log_g(D: np.ndarray) -> np.ndarray:
    """``log(1 + D Phi(D) / phi(D))`` for all D: ``erfcx`` in the middle, the form
    ``log(phi + D Phi) + D^2 / 2 + log(2 pi) / 2`` above 5 (``erfcx`` overflows) and the
    asymptotic series ``1/D^2 - 3/D^4 + 15/D^6`` below -30 (cancellation)."""
    D = np.asarray(D, dtype=np.float64)
    out = np.empty_like(D)
    low, high = D < -30.0, D > 5.0
    mid = ~(low | high)
    Dm = D[mid]
    out[mid] = np.log1p(Dm * math.sqrt(math.pi / 2.0) * erfcx(-Dm / math.sqrt(2.0)))
    Dh = D[high]
    out[high] = (np.log(norm.pdf(Dh) + Dh * norm.cdf(Dh)) + 0.5 * Dh**2
                 + 0.5 * math.log(2.0 * math.pi))
    inv2 = 1.0 / D[low] ** 2
    out[low] = np.log(inv2 * (1.0 - 3.0 * inv2 + 15.0 * inv2**2))
    return out


def _heading_terms(mean: np.ndarray, S: np.ndarray, unit: np.ndarray):
    """Per-object pieces of the heading log-likelihood as a function of the scale.

    The footprint's heading is the *angle* of the (sin 2phi, cos 2phi) draw (that is how
    footprints are sampled and how the joint hull's heading interval is built), so the
    likelihood of the true heading is that of a projected normal: for
    ``x ~ N(mu, s S)`` in the plane and the true direction ``u``, the density of the
    angle of x at u is (Wang and Gelfand 2013)

        p(u) = exp(-C / 2s) / (2 pi |S|^(1/2) A) * g(D / sqrt(s)),
        A = u'S^-1 u, B = u'S^-1 mu, C = mu'S^-1 mu, D = B / sqrt(A),
        g(t) = 1 + t Phi(t) / phi(t),

    in which the powers of s cancel except in ``-C / 2s`` and ``g``. (A Gaussian
    likelihood of the unit-circle point would be biased: the truth carries no radial
    information, so it would count two dimensions where the data has one.)

    Singular S: rank 1 (a segment of directions) gives the 1-D Gaussian along the
    segment at the point where the ray through u meets it, ``-log(s) / 2 - z^2 / 2s``;
    a truth the segment cannot reach (and rank 0, a point) carries no information about
    s and is left out.
    """
    w, V = np.linalg.eigh(S)
    wmax = np.maximum(w[:, 1], 0.0)
    rank = np.sum((w > _RANK_TOL * wmax[:, None]) & (w > 0), axis=1)
    full = rank == 2
    Sinv = np.einsum("kij,kj,klj->kil", V[full], 1.0 / w[full], V[full])
    u, mu = unit[full], mean[full]
    A = np.einsum("ki,kij,kj->k", u, Sinv, u)
    B = np.einsum("ki,kij,kj->k", u, Sinv, mu)
    C = np.einsum("ki,kij,kj->k", mu, Sinv, mu)
    D = B / np.sqrt(A)

    one = rank == 1
    v = V[one, :, 1]
    u1, mu1 = unit[one], mean[one]
    cross_uv = u1[:, 0] * v[:, 1] - u1[:, 1] * v[:, 0]
    cross_um = u1[:, 0] * mu1[:, 1] - u1[:, 1] * mu1[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = -cross_um / cross_uv
    ahead = np.sum(u1 * (mu1 + z[:, None] * v), axis=1) > 0
    reach = np.isfinite(z) & (np.abs(cross_uv) > 1e-12) & ahead
    q1 = z[reach] ** 2 / w[one, 1][reach]
    return C, D, q1, int(full.sum() + reach.sum())


def _heading_scale(mean, S, unit) -> tuple[float, float, int]:
    C, D, q1, n_used = _heading_terms(mean, S, unit)
    if n_used == 0:
        return 1.0, math.inf, 0

    def nll(tau: float) -> float:
        e = math.exp(-tau)
        ll = np.sum(-0.5 * C * e + _log_g(D * math.sqrt(e)))
        ll += np.sum(-0.5 * tau - 0.5 * q1 * e)
        return -float(ll)

    lo, hi = math.log(SCALE_BOUNDS[0]), math.log(SCALE_BOUNDS[1])
    res = minimize_scalar(nll, bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-7, "maxiter": 500})
    tau = float(np.clip(res.x, lo, hi))
    h = 1e-3
    curv = (nll(tau + h) - 2.0 * nll(tau) + nll(tau - h)) / h**2
    se_tau = 1.0 / math.sqrt(curv) if curv > 0 else math.inf
    s = math.exp(tau)
    return s, s * se_tau, n_used


def fit_variance_scales(mean, cov, truth) -> ScaleFit:
    """Maximum-likelihood variance scale per parameter group.

    Parameters
    ----------
    mean : array_like (K, 6), detections' means ``[x, y, log l, log w, sin, cos]``.
    cov : array_like (K, 6, 6), their covariances (as reported by the detector).
    truth : array_like (K, 4, 2) true corners [m] or (K, 6) true parameters, matched
        row by row (see :func:`true_parameters`).

    Returns
    -------
    ScaleFit

    Notes
    -----
    Position and extent: for residual ``r = truth - mean`` and group covariance ``S``,
    ``-2 log L(s) = sum_k (d_k log s + r_k' S_k^+ r_k / s) + const``, so
    ``s = sum_k r_k' S_k^+ r_k / sum_k d_k`` (the mean of ``r' S^-1 r / d`` when every
    S has full rank d) with ``se(log s) = sqrt(2 / sum d_k)``. A singular S is handled
    with its pseudo-inverse from ``eigh`` and ``d_k`` its rank: residual components in
    directions the detection gives zero variance carry no information about s and are
    dropped (no scale of a zero variance explains them); a zero-variance group counts
    ``d_k = 0`` and drops out. Heading: the true angle under the projected normal of
    the (sin 2phi, cos 2phi) Gaussian, maximised numerically (see ``_heading_terms``).
    The truth is written in the representation (l, w, phi) or (w, l, phi + pi/2) that
    is nearer the detection. Scales are clipped to :data:`SCALE_BOUNDS`; a group with no
    information gets scale 1 and an infinite standard error.

    Examples
    --------
    >>> mean = np.array([[0.0, 0.0, np.log(4.0), np.log(2.0), 0.0, 1.0]] * 2)
    >>> cov = np.stack([np.eye(6) * 0.01] * 2)
    >>> truth = mean + [[0.1, 0.1, 0, 0, 0, 0], [-0.1, -0.1, 0, 0, 0, 0]]
    >>> round(fit_variance_scales(mean, cov, truth).scales[0], 6)
    1.0
    """
    mean = check_finite("mean", np.asarray(mean, dtype=np.float64))
    cov = check_finite("cov", np.asarray(cov, dtype=np.float64))
    if mean.ndim != 2 or mean.shape[1] != 6:
        raise ValueError(f"mean must have shape (K, 6), got shape {mean.shape}")
    k = mean.shape[0]
    if cov.shape != (k, 6, 6):
        raise ValueError(f"cov must have shape ({k}, 6, 6), got shape {cov.shape}")
    params, _ = true_parameters(truth)
    if params.shape[0] != k:
        raise ValueError(f"true_corners must have {k} rows (one per detection), "
                         f"got {params.shape[0]}")
    if k == 0:
        raise ValueError("fit needs at least one matched detection, got 0")
    params = _align_truth(mean, cov, params)
    scales, ses, used = [], [], []
    for g in _GROUP_SLICES[:2]:
        q, d = _pinv_quadratic(cov[:, g, g], params[:, g] - mean[:, g])
        dsum = int(d.sum())
        if dsum == 0:
            scales.append(1.0), ses.append(math.inf), used.append(0)
            continue
        s = float(np.clip(q.sum() / dsum, *SCALE_BOUNDS))
        scales.append(s), ses.append(s * math.sqrt(2.0 / dsum)), used.append(int((d > 0).sum()))
    s, se, n = _heading_scale(mean[:, 4:], cov[:, 4:, 4:], params[:, 4:])
    scales.append(s), ses.append(se), used.append(n)
    return ScaleFit(tuple(scales), tuple(ses), tuple(used))


def scale_covariances(cov, scales) -> np.ndarray:
    """Covariances with each group scaled: ``cov_ij * sqrt(s_g(i) s_g(j))``.

    Parameters
    ----------
    cov : array_like (N, 6, 6) or (6, 6).
    scales : array_like (3,) or (N, 3), one positive factor per group of :data:`GROUPS`.

    Returns
    -------
    ndarray, the shape of ``cov``: ``D cov D`` with ``D = diag(sqrt(s))`` per component,
    so a PSD input stays PSD and each group's block is multiplied by its own s.
    """
    cov = np.asarray(cov, dtype=np.float64)
    s = check_finite("scales", np.asarray(scales, dtype=np.float64))
    if s.shape[-1:] != (3,) or (s <= 0).any():
        raise ValueError(f"scales must be positive with last dimension 3, got {s!r}")
    d = np.sqrt(np.repeat(s, 2, axis=-1))
    return cov * d[..., :, None] * d[..., None, :]


# --------------------------------------------------------------------------- step 2


def min_calibration_size(p: float) -> int:
    """Smallest n with ``ceil((n + 1) p) <= n``, i.e. ``n >= p / (1 - p)``."""
    p = check_probability("p", p)
    n = math.ceil(p / (1.0 - p) - 1e-9)
    while math.ceil((n + 1) * p - 1e-9) > n:
        n += 1
    return n


def conformal_level(scores, p: float) -> float:
    """The split-conformal level: the ``ceil((n + 1) p)``-th smallest of n scores.

    Parameters
    ----------
    scores : array_like (n,), calibration scores (coverage levels in (0, 1]).
    p : float in (0, 1), nominal coverage.

    Returns
    -------
    float : the level q such that a fresh, exchangeable object's score is <= q with
    probability >= p.

    Raises
    ------
    ValueError
        When n is too small for p (``ceil((n + 1) p) > n``: no finite-sample level
        exists); the message names the n needed.

    Examples
    --------
    >>> conformal_level(np.arange(1, 20) / 20, 0.9)
    0.9
    """
    p = check_probability("p", p)
    s = np.sort(check_finite("scores", np.asarray(scores, dtype=np.float64)).ravel())
    n = s.size
    k = math.ceil((n + 1) * p - 1e-9)  # the tolerance keeps (n+1)p = 90.000...01 at 90
    if k > n:
        raise ValueError(f"n={n} calibration samples are too few for p={p}: "
                         f"ceil((n+1)p)={k} > n; need n >= {min_calibration_size(p)}")
    return float(s[k - 1])


# --------------------------------------------------------------------------- Calibrator


@dataclass(frozen=True)
class ClassCalibration:
    """Both calibration steps for one class (or the pooled fit over all classes).

    Attributes
    ----------
    label : str, the class ("*" for the pooled fit).
    n : int, matched detections it was fitted on.
    scales, scale_se, n_used : as in :class:`ScaleFit`.
    scores : tuple of n float, sorted conformal scores of the scaled boxes.
    """

    label: str
    n: int
    scales: tuple[float, float, float]
    scale_se: tuple[float, float, float]
    n_used: tuple[int, int, int]
    scores: tuple[float, ...]

    def level(self, p: float) -> float:
        """Calibrated joint-hull level for nominal p (see :func:`conformal_level`)."""
        return conformal_level(self.scores, p)


POOLED = "*"


def _as_boxes(boxes) -> UncertainBoxes:
    if isinstance(boxes, UncertainBoxes):
        return boxes
    if isinstance(boxes, UncertainBox):
        return UncertainBoxes.from_list([boxes])
    if isinstance(boxes, Iterable) and not isinstance(boxes, (str, bytes)):
        items = list(boxes)
        for i, b in enumerate(items):
            if not isinstance(b, UncertainBox):
                raise ValueError(f"boxes[{i}] must be an UncertainBox, got {type(b).__name__}")
        return UncertainBoxes.from_list(items)
    raise ValueError(f"boxes must be UncertainBoxes or a list of UncertainBox, "
                     f"got {type(boxes).__name__}")


def _scores(boxes: UncertainBoxes, corners: np.ndarray) -> tuple[float, ...]:
    """Sorted conformal scores: the coverage level of each true footprint."""
    return tuple(np.sort(coverage_level(boxes, corners)).tolist())


def _fit_one(label: str, boxes: UncertainBoxes, truth: np.ndarray,
             corners: np.ndarray) -> ClassCalibration:
    fit = fit_variance_scales(boxes.mean, boxes.cov, truth)
    scaled = UncertainBoxes(boxes.mean, cov=scale_covariances(boxes.cov, fit.scales),
                            labels=boxes.labels, scores=boxes.scores)
    return ClassCalibration(label, len(boxes), fit.scales, fit.scale_se, fit.n_used,
                            _scores(scaled, corners))


def _check_p_levels(p_levels) -> tuple[float, ...]:
    if isinstance(p_levels, (int, float)):
        p_levels = (p_levels,)
    levels = tuple(sorted({check_probability("p_levels", p) for p in p_levels}))
    if not levels:
        raise ValueError("p_levels must hold at least one level, got none")
    return levels


@dataclass(frozen=True)
class Calibrator:
    """Fitted calibration: per-class variance scales and conformal levels.

    Build it with :meth:`fit` (or :meth:`load`); it is immutable. See the module
    docstring for the method and its assumptions.

    Attributes
    ----------
    pooled : ClassCalibration, the fit over all classes (label "*"); used for classes
        that fell back and for labels not seen at fit time.
    classes : tuple of ClassCalibration, classes with their own fit.
    fallback : tuple of (label, n, reason), classes that use the pooled fit.
    p_levels : tuple of float, the nominal levels checked at fit time (every one is
        available for every class); others may be asked if n allows.
    min_samples : int, the smallest class size given its own fit.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> mean = np.tile([0.0, 0.0, np.log(4.0), np.log(2.0), 0.0, 1.0], (60, 1))
    >>> cov = np.tile(np.diag([0.04, 0.04, 0.01, 0.01, 0.01, 0.01]), (60, 1, 1))
    >>> truth = mean + rng.normal(size=(60, 6)) * np.sqrt(np.diag(cov[0])) * 2
    >>> cal = Calibrator.fit(UncertainBoxes(mean, cov=cov), truth, p_levels=(0.9,))
    >>> 2.0 < cal.scales("Car")[0] < 6.0
    True
    """

    pooled: ClassCalibration
    classes: tuple[ClassCalibration, ...] = ()
    fallback: tuple[tuple[str, int, str], ...] = ()
    p_levels: tuple[float, ...] = DEFAULT_P_LEVELS
    min_samples: int = DEFAULT_MIN_SAMPLES

    # ---- fitting

    @classmethod
    def fit(cls, boxes, true_corners, labels: Sequence[str] | None = None,
            p_levels: Sequence[float] = DEFAULT_P_LEVELS,
            min_samples: int = DEFAULT_MIN_SAMPLES) -> Calibrator:
        """Fit both steps on held-out matched detections.

        Parameters
        ----------
        boxes : UncertainBoxes or list of UncertainBox, K matched detections with the
            detector's (uncalibrated) covariances, sensor frame.
        true_corners : array_like (K, 4, 2) true footprint corners [m] or (K, 6) true
            parameter vectors, row k the object matched to detection k.
        labels : sequence of K str, optional: classes to fit by (default the boxes'
            labels; pass the true classes to calibrate by those). At run time
            :meth:`apply` and :meth:`hull` look up each box's own label.
        p_levels : nominal levels that must be available for every class; a class too
            small for the highest one falls back to the pooled fit.
        min_samples : int, classes with fewer matched detections fall back too.

        Returns
        -------
        Calibrator

        Raises
        ------
        ValueError
            On mismatched lengths, bad corners, or when even the pooled n is too small
            for max(p_levels).
        """
        bx = _as_boxes(boxes)
        params, corners = true_parameters(true_corners)
        k = len(bx)
        if params.shape[0] != k:
            raise ValueError(f"true_corners must have {k} rows (one per box), "
                             f"got {params.shape[0]}")
        if labels is None:
            labels = bx.labels
        elif (isinstance(labels, str) or len(labels) != k
              or not all(isinstance(lab, str) for lab in labels)):
            raise ValueError(f"labels must be a sequence of {k} str, got {labels!r}")
        labels = np.array(list(labels), dtype=object)
        levels = _check_p_levels(p_levels)
        if isinstance(min_samples, bool) or not isinstance(min_samples, (int, np.integer)) \
                or min_samples < 1:
            raise ValueError(f"min_samples must be a positive int, got {min_samples!r}")
        need = max(int(min_samples), min_calibration_size(levels[-1]))
        if k < min_calibration_size(levels[-1]):
            raise ValueError(f"n={k} matched detections are too few for p={levels[-1]}: "
                             f"need n >= {min_calibration_size(levels[-1])}")

        pooled = _fit_one(POOLED, bx, params, corners)
        own, fallback = [], []
        names = sorted(set(labels))
        for name in names:
            idx = np.flatnonzero(labels == name)
            if idx.size >= need and len(names) == 1:  # the pooled fit is this class's fit
                own.append(ClassCalibration(name, pooled.n, pooled.scales, pooled.scale_se,
                                            pooled.n_used, pooled.scores))
            elif idx.size >= need:
                own.append(_fit_one(name, bx[idx], params[idx], corners[idx]))
            else:
                fallback.append((name, int(idx.size),
                                 f"n={idx.size} < {need} (min_samples={min_samples}, "
                                 f"p={levels[-1]} needs {min_calibration_size(levels[-1])})"))
        return cls(pooled, tuple(own), tuple(fallback), levels, int(min_samples))

    # ---- run time

    def for_label(self, label: str) -> ClassCalibration:
        """The calibration used for ``label`` (its own, else the pooled one)."""
        for c in self.classes:
            if c.label == label:
                return c
        return self.pooled

    def scales(self, label: str) -> tuple[float, float, float]:
        """Variance scales (position, extent, heading) used for ``label``."""
        return self.for_label(label).scales

    def level(self, p: float, label: str = "Car") -> float:
        """Calibrated joint-hull level for nominal p and class ``label``.

        A level below :data:`MIN_LEVEL` (scores of 0) is returned as ``MIN_LEVEL``.
        Raises ValueError when the class's calibration set is too small for p, or when
        the level would be 1 (some calibration footprint lies outside every joint hull,
        e.g. a detection with zero variance that missed its object).
        """
        q = self.for_label(label).level(p)
        if q < MIN_LEVEL:  # footprints held by the smallest hull coverage_level tries
            return MIN_LEVEL
        if not q < 1.0:
            raise ValueError(f"calibrated level for p={p}, label={label!r} is {q}: no joint "
                             f"hull level below 1 held enough calibration footprints")
        return q

    def apply(self, boxes):
        """Boxes with calibrated (scaled) covariances.

        Parameters
        ----------
        boxes : UncertainBox, UncertainBoxes or list of UncertainBox, as the detector
            reports them.

        Returns
        -------
        UncertainBox for one box, else UncertainBoxes: each box's covariance (and the
        epistemic/aleatoric variance parts) scaled by its class's group scales; means,
        labels and scores unchanged.
        """
        if isinstance(boxes, UncertainBox):
            s = np.repeat(self.scales(boxes.label), 2)
            return UncertainBox(
                boxes.mean, cov=scale_covariances(boxes.cov, self.scales(boxes.label)),
                label=boxes.label, score=boxes.score, class_probs=boxes.class_probs,
                var_epistemic=None if boxes.var_epistemic is None else boxes.var_epistemic * s,
                var_aleatoric=None if boxes.var_aleatoric is None else boxes.var_aleatoric * s)
        boxes = _as_boxes(boxes)
        sc = np.array([self.scales(lab) for lab in boxes.labels], dtype=np.float64)
        sc = sc.reshape(len(boxes), 3)
        s6 = np.repeat(sc, 2, axis=1)
        return UncertainBoxes(
            boxes.mean, cov=scale_covariances(boxes.cov, sc), labels=boxes.labels,
            scores=boxes.scores, class_probs=boxes.class_probs,
            var_epistemic=None if boxes.var_epistemic is None else boxes.var_epistemic * s6,
            var_aleatoric=None if boxes.var_aleatoric is None else boxes.var_aleatoric * s6)

    def hull(self, box: UncertainBox, p: float = 0.95) -> Hull:
        """The calibrated joint hull of a detector box: scale, then the conformal level.

        Parameters
        ----------
        box : UncertainBox with the detector's (uncalibrated) covariance.
        p : nominal coverage in (0, 1).

        Returns
        -------
        Hull : the vertices of ``confidence_hull(apply(box), level(p, box.label),
        method="joint")``, with ``.p`` the nominal p (the coverage calibration claims)
        and ``.level`` the calibrated joint-family level.
        """
        if not isinstance(box, UncertainBox):
            raise ValueError(f"box must be an UncertainBox, got {type(box).__name__}")
        return self.hulls(UncertainBoxes.from_list([box]), p)[0]

    def hulls(self, boxes, p: float = 0.95) -> list[Hull]:
        """:meth:`hull` for a batch (UncertainBoxes or list of UncertainBox), in order;
        one vectorised :func:`confidence_hulls` call per class."""
        p = check_probability("p", p)
        bx = self.apply(_as_boxes(boxes))
        labels = np.array(bx.labels, dtype=object)
        out: list[Hull | None] = [None] * len(bx)
        for name in sorted(set(bx.labels)):
            idx = np.flatnonzero(labels == name)
            q = self.level(p, name)
            for i, h in zip(idx, confidence_hulls(bx[idx], q, method="joint")):
                out[i] = Hull(h.vertices, p=p, method="joint", level=q)
        return out

    # ---- reporting and persistence

    def summary(self) -> dict:
        """Plain-dict overview: per class n, source, scales with standard errors and
        the calibrated levels at :attr:`p_levels`."""
        def entry(c: ClassCalibration, source: str) -> dict:
            levels = {}
            for p in self.p_levels:
                try:
                    levels[str(p)] = self.for_label(c.label).level(p)
                except ValueError:
                    levels[str(p)] = None
            return {"n": c.n, "source": source,
                    "scales": dict(zip(GROUPS, c.scales)),
                    "scale_se": dict(zip(GROUPS, c.scale_se)),
                    "n_used": dict(zip(GROUPS, c.n_used)),
                    "levels": levels}

        out = {"format": FORMAT_NAME, "version": FORMAT_VERSION,
               "p_levels": list(self.p_levels), "min_samples": self.min_samples,
               "pooled": entry(self.pooled, "pooled"), "classes": {}}
        for c in self.classes:
            out["classes"][c.label] = entry(c, "own")
        for label, n, reason in self.fallback:
            e = entry(self.pooled, "pooled")
            e["n"] = n
            e["reason"] = reason
            out["classes"][label] = e
        return out

    def to_json(self) -> str:
        """Versioned JSON text; :meth:`from_json` restores an equal Calibrator."""
        def cc(c: ClassCalibration) -> dict:
            return {"label": c.label, "n": c.n, "scales": list(c.scales),
                    "scale_se": [_enc(v) for v in c.scale_se], "n_used": list(c.n_used),
                    "scores": list(c.scores)}

        return json.dumps({
            "format": FORMAT_NAME, "version": FORMAT_VERSION,
            "p_levels": list(self.p_levels), "min_samples": self.min_samples,
            "pooled": cc(self.pooled), "classes": [cc(c) for c in self.classes],
            "fallback": [list(f) for f in self.fallback]})

    @classmethod
    def from_json(cls, text: str) -> Calibrator:
        """Parse :meth:`to_json` output; refuses other formats and unknown versions."""
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"calibration file is not valid JSON: {e}") from None
        if not isinstance(d, Mapping) or d.get("format") != FORMAT_NAME:
            got = d.get("format") if isinstance(d, Mapping) else type(d).__name__
            raise ValueError(f"format must be {FORMAT_NAME!r}, got {got!r}")
        if d.get("version") != FORMAT_VERSION:
            raise ValueError(f"version {d.get('version')!r} of {FORMAT_NAME} is not "
                             f"supported (this library reads version {FORMAT_VERSION})")
        try:
            def cc(e: Mapping) -> ClassCalibration:
                return ClassCalibration(
                    str(e["label"]), int(e["n"]), tuple(float(v) for v in e["scales"]),
                    tuple(_dec(v) for v in e["scale_se"]), tuple(int(v) for v in e["n_used"]),
                    tuple(float(v) for v in e["scores"]))

            return cls(cc(d["pooled"]), tuple(cc(e) for e in d["classes"]),
                       tuple((str(a), int(b), str(c)) for a, b, c in d["fallback"]),
                       tuple(float(p) for p in d["p_levels"]), int(d["min_samples"]))
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"calibration file is malformed: {e!r}") from None

    def save(self, path: str | Path) -> None:
        """Write :meth:`to_json` to ``path``."""
        Path(path).write_text(self.to_json())

    @classmethod
    def load(cls, path: str | Path) -> Calibrator:
        """Read a file written by :meth:`save`."""
        return cls.from_json(Path(path).read_text())


def _enc(v: float):
    return v if math.isfinite(v) else "inf"


def _dec(v) -> float:
    return math.inf if v == "inf" else float(v)
