"""Coverage level: the smallest p whose joint hull holds a given footprint.

This is the conformal score used for calibration: for held-out detections with known
true footprints, the ``ceil((n + 1) p)``-th smallest score is a calibrated level.
"""

from __future__ import annotations

import numpy as np

from uncertain_objects._validate import check_finite
from uncertain_objects.boxes import UncertainBox, UncertainBoxes, as_batch
from uncertain_objects.hull_joint import DEFAULT_DIRECTIONS, hull_directions, joint_support
from uncertain_objects.hull_sampled import BISECTION_STEPS, S_HI, S_LO, level_from_s

# Containment tolerance of the search: far below ``Hull.contains``'s, so the hull at the
# returned level holds the footprint by that test too.
LEVEL_RTOL = 1e-12


def coverage_level(box: UncertainBox | UncertainBoxes, true_corners,
                   n_directions: int = DEFAULT_DIRECTIONS) -> float | np.ndarray:
    """The smallest level p whose joint hull holds the footprint ``true_corners``.

    Parameters
    ----------
    box : UncertainBox with true_corners (4, 2), or UncertainBoxes with (N, 4, 2).
    true_corners : footprint corners [m], sensor frame.
    n_directions : the joint hull's direction count (as in ``confidence_hull``).

    Returns
    -------
    float, or (N,) array. Found by bisection on the nested joint family over
    ``s = log(-log(1 - p))`` with ``p`` in ``[1e-12, 1 - 1e-12]``; the result is the
    bracket's upper end, so the joint hull at the returned level holds the footprint
    (by the support half-planes within ``1e-12`` relative, hence by ``Hull.contains``
    too), and it exceeds the exact level by at most a relative ``1e-9`` in
    ``-log(1 - p)``. 0.0 when even the level 1e-12 holds it (e.g. a zero-variance box
    and its own footprint); 1.0 when the level 1 - 1e-12 does not.

    Examples
    --------
    >>> b = UncertainBox.from_pose(0.0, 0.0, 0.0, 4.0, 2.0, std_x=0.5)
    >>> p = coverage_level(b, UncertainBox.from_pose(0.5, 0.0, 0.0, 4.0, 2.0).corners())
    >>> 0.0 < p < 1.0
    True
    """
    bs, single = as_batch(box, "box")
    c = check_finite("true_corners", np.asarray(true_corners, dtype=np.float64))
    want = (4, 2) if single else (len(bs), 4, 2)
    if c.shape != want:
        raise ValueError(f"true_corners must have shape {want}, got shape {c.shape}")
    c = c.reshape(len(bs), 4, 2)
    psi = hull_directions(bs.mean, n_directions)
    d = np.einsum("nck,nkj->ncj", c, np.stack([np.cos(psi), np.sin(psi)], axis=1)).max(axis=1)

    def holds(s):
        h = joint_support(bs.mean, bs.cov, level_from_s(s), psi)
        tol = LEVEL_RTOL * np.maximum(1.0, np.abs(h).max(axis=1, keepdims=True))
        return (d <= h + tol).all(axis=1)

    n = len(bs)
    lo, hi = np.full(n, S_LO), np.full(n, S_HI)
    at_lo, at_hi = holds(lo), holds(hi)
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        ok = holds(mid)
        hi = np.where(ok, mid, hi)
        lo = np.where(ok, lo, mid)
    out = np.where(at_lo, 0.0, np.where(at_hi, level_from_s(hi), 1.0))
    return float(out[0]) if single else out

