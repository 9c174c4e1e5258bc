"""The ``paper`` hull: the seed paper's construction (Wirges et al. 2019, Sec. III-D),
kept for comparison.

1. Percentile headings: the lower and upper percentiles ``mu -+ z sigma`` of
   ``sin 2phi`` and ``cos 2phi`` (``z = Phi^-1(p)``) span a box in the (sin, cos) plane;
   rotations are sampled equidistantly (``n_rotations``) between the smallest and the
   largest angle ``atan2(sin, cos) / 2`` over that box's four corners (every rotation
   when the box holds the origin). Deviation from the seed: the seed writes
   ``phi_min = atan(sin_min / cos_max) / 2`` and ``phi_max = atan(sin_max / cos_min) /
   2``, which is off by 90 degrees once ``|2 phi|`` passes 90 degrees (atan folds the
   left half-plane onto the right); atan2 over the corners is what the formula means.
2. Face distributions: for each rotation the x-y covariance is turned into the box frame
   (the full 2x2 block; the seed speaks of the variances only), and the distance of the
   front face from the mean centre, ``u + l / 2`` with ``u ~ N(0, sigma_u^2)`` and ``l``
   log-normal, is sampled by Monte Carlo (``n_samples`` draws, the same standard-normal
   draws for all rotations); likewise ``v + w / 2`` for the side face.
3. The upper percentile p of each face distance gives the corners ``(+-b_l, +-b_w)``,
   turned back to the sensor frame; the hull is the convex hull over all rotations.

Each face is bounded separately, so the joint coverage falls below p. Correlations
other than x-y are ignored (the paper assumes uncorrelated parameters).
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtri

from uncertain_objects._validate import as_rng
from uncertain_objects.angles import wrap_angle
from uncertain_objects.support import convex_hull


def percentile_heading_range(mean: np.ndarray, var: np.ndarray, p: float):
    """``(phi_min, phi_max)`` [rad] of the percentile box, per object (N,), or full
    rotation ``(-pi/2, pi/2)`` when the box holds the origin."""
    z = ndtri(p)
    sd = np.sqrt(var)
    s = mean[:, 4, None] + np.array([-1, -1, 1, 1]) * z * sd[:, 4, None]
    c = mean[:, 5, None] + np.array([-1, 1, -1, 1]) * z * sd[:, 5, None]
    theta = np.arctan2(s, c)
    theta_m = np.arctan2(mean[:, 4], mean[:, 5])
    d = wrap_angle(theta - theta_m[:, None])
    lo = theta_m + d.min(axis=1)
    hi = theta_m + d.max(axis=1)
    s_lo, s_hi = s.min(axis=1), s.max(axis=1)
    c_lo, c_hi = c.min(axis=1), c.max(axis=1)
    holds_origin = (s_lo <= 0) & (s_hi >= 0) & (c_lo <= 0) & (c_hi >= 0)
    lo = np.where(holds_origin, -np.pi, lo)
    hi = np.where(holds_origin, np.pi, hi)
    return 0.5 * lo, 0.5 * hi


def paper_vertices(mean: np.ndarray, cov: np.ndarray, p: float, n_samples: int = 10_000,
                   n_rotations: int = 16, rng=0) -> list[np.ndarray]:
    """Vertices of the paper's hulls, one (K, 2) counter-clockwise ring per object."""
    rng = as_rng(rng)
    var = np.maximum(np.diagonal(cov, axis1=1, axis2=2), 0.0)
    phi_lo, phi_hi = percentile_heading_range(mean, var, p)
    k = int(np.ceil(p * n_samples)) - 1  # index of the upper percentile p
    k = min(max(k, 0), n_samples - 1)
    out = []
    t = np.linspace(0.0, 1.0, n_rotations) if n_rotations > 1 else np.array([0.5])
    for i in range(len(mean)):
        phi = phi_lo[i] + t * (phi_hi[i] - phi_lo[i])  # (R,)
        z = rng.standard_normal((4, n_samples))
        length = np.exp(mean[i, 2] + np.sqrt(var[i, 2]) * z[2])
        width = np.exp(mean[i, 3] + np.sqrt(var[i, 3]) * z[3])
        c, s = np.cos(phi), np.sin(phi)
        sxx, syy, sxy = cov[i, 0, 0], cov[i, 1, 1], cov[i, 0, 1]
        var_u = np.maximum(c * c * sxx + 2 * c * s * sxy + s * s * syy, 0.0)
        var_v = np.maximum(s * s * sxx - 2 * c * s * sxy + c * c * syy, 0.0)
        face_l = np.sqrt(var_u)[:, None] * z[0] + 0.5 * length
        face_w = np.sqrt(var_v)[:, None] * z[1] + 0.5 * width
        b_l = np.partition(face_l, k, axis=1)[:, k]
        b_w = np.partition(face_w, k, axis=1)[:, k]
        u = b_l[:, None] * np.array([1.0, 1.0, -1.0, -1.0])
        v = b_w[:, None] * np.array([-1.0, 1.0, 1.0, -1.0])
        x = mean[i, 0] + c[:, None] * u - s[:, None] * v
        y = mean[i, 1] + s[:, None] * u + c[:, None] * v
        out.append(convex_hull(np.stack([x.ravel(), y.ravel()], axis=1)))
    return out
