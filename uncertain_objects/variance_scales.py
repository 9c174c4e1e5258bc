"""Step 1 of calibration: one variance scale per parameter group, by maximum likelihood.

Per class and per parameter group (position ``[x, y]``, extent ``[log l, log w]``,
heading ``[sin 2phi, cos 2phi]``) one factor ``s`` with ``cov_group -> s * cov_group``
(:func:`fit_variance_scales`), fitted on matched detections and their true footprints
(:func:`true_parameters`). For the heading the likelihood is that of the true *angle*
under the projected normal that the (sin 2phi, cos 2phi) Gaussian implies, since a true
heading is a point on the unit circle and carries no radial information.
:func:`scale_covariances` applies the scales to full 6x6 covariances. Used by
:class:`uncertain_objects.calibration.Calibrator`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import erfcx
from scipy.stats import norm

from uncertain_objects._validate import check_finite
from uncertain_objects.boxes import box_corners

GROUPS = ("position", "extent", "heading")
"""Parameter groups, each with one variance scale: [x, y], [log l, log w], [sin, cos]."""
AXIS_GROUPS = ("x", "y", "extent", "heading")
"""The groups with the position scale split per axis (``per_axis=True``)."""
SCALE_BOUNDS = (1e-6, 1e6)
"""Fitted scales are clipped to this range (degenerate data, e.g. exact predictions)."""

_GROUP_SLICES = (slice(0, 2), slice(2, 4), slice(4, 6))
_RANK_TOL = 1e-9  # eigenvalues below this times the group's largest count as zero

__all__ = ["AXIS_GROUPS", "GROUPS", "SCALE_BOUNDS", "ScaleFit", "expand_scales",
           "fit_variance_scales", "scale_covariances", "true_parameters"]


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
    scales : tuple of 3 float, one per group in :data:`GROUPS` (multiply the covariance),
        or 4, one per group in :data:`AXIS_GROUPS` (``per_axis``).
    scale_se : standard errors of the scales (observed information, delta method); inf
        where a group had no information.
    n_used : objects that informed each group (a zero-variance group carries none; see
        :func:`fit_variance_scales`).
    """

    scales: tuple[float, ...]
    scale_se: tuple[float, ...]
    n_used: tuple[int, ...]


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


def fit_variance_scales(mean, cov, truth, per_axis: bool = False) -> ScaleFit:
    """Maximum-likelihood variance scale per parameter group.

    Parameters
    ----------
    mean : array_like (K, 6), detections' means ``[x, y, log l, log w, sin, cos]``.
    cov : array_like (K, 6, 6), their covariances (as reported by the detector).
    truth : array_like (K, 4, 2) true corners [m] or (K, 6) true parameters, matched
        row by row (see :func:`true_parameters`).
    per_axis : one scale for x and one for y instead of one for the position
        (:data:`AXIS_GROUPS`): for errors that differ by axis, as a forecast's along and
        across the road do.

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
    is nearer the detection. Per axis: each axis's scale from its marginal, ``s_x =
    mean(r_x^2 / S_xx)`` over the objects with ``S_xx > 0`` (``se = s sqrt(2 / n)``); under
    ``D S D`` with ``D = diag(sqrt(s_x), sqrt(s_y))`` the marginal of x is ``N(0, s_x
    S_xx)`` whatever the correlation, so each is the maximum-likelihood scale of its own
    axis. Scales are clipped to :data:`SCALE_BOUNDS`; a group with no information gets
    scale 1 and an infinite standard error.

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
    if per_axis:
        for a in (0, 1):
            var = cov[:, a, a]
            ok = var > 0
            n = int(ok.sum())
            if n == 0:
                scales.append(1.0), ses.append(math.inf), used.append(0)
                continue
            r = params[ok, a] - mean[ok, a]
            s = float(np.clip(np.mean(r * r / var[ok]), *SCALE_BOUNDS))
            scales.append(s), ses.append(s * math.sqrt(2.0 / n)), used.append(n)
    for g in _GROUP_SLICES[1 if per_axis else 0:2]:  # position (unless per axis), extent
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


def expand_scales(scales) -> np.ndarray:
    """Per-parameter factors (..., 6) of group scales (..., 3) (:data:`GROUPS`) or
    (..., 4) (:data:`AXIS_GROUPS`).

    >>> expand_scales([2.0, 3.0, 4.0]).tolist(), expand_scales([1.0, 2.0, 3.0, 4.0]).tolist()
    ([2.0, 2.0, 3.0, 3.0, 4.0, 4.0], [1.0, 2.0, 3.0, 3.0, 4.0, 4.0])
    """
    s = np.asarray(scales, dtype=np.float64)
    if s.shape[-1:] == (3,):
        return np.repeat(s, 2, axis=-1)
    if s.shape[-1:] == (4,):
        return np.concatenate([s[..., :2], np.repeat(s[..., 2:], 2, axis=-1)], axis=-1)
    raise ValueError(f"scales must have last dimension 3 ({', '.join(GROUPS)}) or 4 "
                     f"({', '.join(AXIS_GROUPS)}), got shape {s.shape}")


def scale_covariances(cov, scales) -> np.ndarray:
    """Covariances with each group scaled: ``cov_ij * sqrt(s_g(i) s_g(j))``.

    Parameters
    ----------
    cov : array_like (N, 6, 6) or (6, 6).
    scales : array_like (3,) or (N, 3), one positive factor per group of :data:`GROUPS`;
        or (4,) or (N, 4), per group of :data:`AXIS_GROUPS`.

    Returns
    -------
    ndarray, the shape of ``cov``: ``D cov D`` with ``D = diag(sqrt(s))`` per component,
    so a PSD input stays PSD and each group's block is multiplied by its own s.
    """
    cov = np.asarray(cov, dtype=np.float64)
    s = check_finite("scales", np.asarray(scales, dtype=np.float64))
    if s.shape[-1:] not in ((3,), (4,)) or (s <= 0).any():
        raise ValueError(f"scales must be positive with last dimension 3 or 4, got {s!r}")
    d = np.sqrt(expand_scales(s))
    return cov * d[..., :, None] * d[..., None, :]
