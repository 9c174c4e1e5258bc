"""The catalogue of standard uncertain objects that hull and collision tests parametrize over.

Each entry is a named :class:`UncertainBox` in the sensor frame. The set covers the
degenerate and awkward cases: zero variance, headings near 0 and +-pi/2, tiny and huge
extents, huge variances, correlated x-y, a full 6x6 covariance with cross-group
correlation, heading ellipses that hold the origin or come close to it, singular
heading covariances, boxes given with l < w, (sin, cos) means off the unit circle, and
``from_pose`` objects.

Use ``pytest.mark.parametrize("name", CATALOGUE_NAMES)`` and ``CATALOGUE[name]``.
"""

from __future__ import annotations

import numpy as np

from uncertain_objects.boxes import UncertainBox


def _full_cov_cross() -> UncertainBox:
    rng = np.random.default_rng(20190501)
    std = np.array([0.4, 0.3, 0.08, 0.06, 0.15, 0.1])
    a = rng.standard_normal((6, 6))
    corr = a @ a.T + 2.0 * np.eye(6)
    d = 1.0 / np.sqrt(np.diag(corr))
    corr = corr * d[:, None] * d[None, :]
    cov = corr * std[:, None] * std[None, :]
    mean = np.array([8.0, -3.0, np.log(4.2), np.log(1.8), np.sin(0.8), np.cos(0.8)])
    return UncertainBox(mean, cov=cov)


def _correlated_xy() -> UncertainBox:
    cov = np.diag([1.0, 0.25, 0.01, 0.01, 0.005, 0.005])
    cov[0, 1] = cov[1, 0] = 0.9 * 1.0 * 0.5
    return UncertainBox([12.0, 4.0, np.log(4.5), np.log(1.9), 0.0, 1.0], cov=cov)


def _touching_origin() -> UncertainBox:
    # Mahalanobis distance of the origin from the heading mean is 2.0: the heading
    # ellipse holds the origin for levels above P(chi2_2 <= 4) = 0.865 and misses it below.
    return UncertainBox([3.0, 1.0, np.log(4.0), np.log(1.8), 0.0, 0.4],
                        var=[0.04, 0.04, 0.003, 0.003, 0.01, 0.04])


CATALOGUE: dict[str, UncertainBox] = {
    "zero_variance": UncertainBox([5.0, 2.0, np.log(4.0), np.log(1.8), np.sin(0.6), np.cos(0.6)]),
    "heading_near_0": UncertainBox.from_pose(10.0, 0.0, 0.01, 4.3, 1.8, std_x=0.3, std_y=0.2,
                                             std_yaw=0.05, std_length=0.3, std_width=0.1),
    "heading_near_plus_half_pi": UncertainBox.from_pose(
        -4.0, 6.0, np.pi / 2 - 0.01, 4.3, 1.8, std_x=0.2, std_y=0.3, std_yaw=0.05,
        std_length=0.3, std_width=0.1),
    "heading_near_minus_half_pi": UncertainBox.from_pose(
        2.0, -6.0, -np.pi / 2 + 0.01, 4.3, 1.8, std_x=0.2, std_y=0.3, std_yaw=0.08,
        std_length=0.3, std_width=0.1),
    "tiny_extent": UncertainBox([1.0, 1.0, np.log(0.05), np.log(0.02), 0.6, 0.8],
                                var=[1e-4, 1e-4, 0.01, 0.01, 0.01, 0.01]),
    "huge_extent": UncertainBox.from_pose(20.0, -2.0, 0.2, 40.0, 3.0, std_x=0.5, std_y=0.3,
                                          std_yaw=0.02, std_length=2.0, std_width=0.2),
    "huge_variance": UncertainBox([0.0, 0.0, np.log(4.0), np.log(1.8), 0.0, 1.0],
                                  var=[100.0, 100.0, 1.0, 1.0, 4.0, 4.0]),
    "correlated_xy": _correlated_xy(),
    "full_cov_cross_group": _full_cov_cross(),
    "heading_holds_origin": UncertainBox([0.0, 0.0, np.log(4.0), np.log(1.8), 0.05, 0.1],
                                         var=[0.1, 0.1, 0.01, 0.01, 0.05, 0.05]),
    "heading_touches_origin": _touching_origin(),
    "singular_heading": UncertainBox([6.0, 6.0, np.log(4.0), np.log(1.8), 0.3, 0.9],
                                     var=[0.05, 0.05, 0.002, 0.002, 0.02, 0.0]),
    "given_l_less_than_w": UncertainBox([-3.0, -3.0, np.log(1.7), np.log(4.4), 0.5, 0.85],
                                        var=[0.1, 0.05, 0.004, 0.01, 0.01, 0.003]),
    "mean_off_unit_circle": UncertainBox([15.0, 3.0, np.log(3.9), np.log(1.7), 0.25, 0.35],
                                         var=[0.2, 0.2, 0.005, 0.005, 0.004, 0.004]),
    "from_pose_car": UncertainBox.from_pose(14.0, -3.5, 2.5, 4.5, 1.9, std_x=0.4, std_y=0.25,
                                            std_yaw=0.1, std_length=0.4, std_width=0.15),
    "from_pose_pedestrian": UncertainBox.from_pose(
        7.0, 4.0, -1.0, 0.8, 0.6, std_x=0.15, std_y=0.15, std_yaw=0.6, std_length=0.1,
        std_width=0.1, label="Pedestrian"),
}

CATALOGUE_NAMES: list[str] = list(CATALOGUE)


# --- the degenerate catalogue: legal inputs where guarantees break first ------------------


def _rank_r(r: int, seed: int) -> UncertainBox:
    """A covariance ``A A'`` with A (6, r) of rank r, parameters at realistic scales."""
    rng = np.random.default_rng(seed)
    scale = np.array([0.4, 0.3, 0.08, 0.06, 0.2, 0.15])
    a = rng.standard_normal((6, r)) * scale[:, None]
    mean = np.array([6.0, -2.0, np.log(4.4), np.log(1.8), np.sin(1.1), np.cos(1.1)])
    return UncertainBox(mean, cov=a @ a.T)


def _heading_rank1(direction: float, radius: float = 0.5, angle: float = 0.7,
                   var: float = 1.0) -> UncertainBox:
    """Heading pair of mean ``radius (sin angle, cos angle)`` with rank-1 covariance along
    ``angle + direction`` (direction 0: radial only; pi/2: tangential only)."""
    d = np.array([np.sin(angle + direction), np.cos(angle + direction)])
    cov = np.diag([0.05, 0.05, 0.001, 0.001, 0.0, 0.0])
    cov[4:, 4:] = var * np.outer(d, d)
    mean = np.array([0.0, 0.0, np.log(4.5), np.log(1.9), radius * np.sin(angle),
                     radius * np.cos(angle)])
    return UncertainBox(mean, cov=cov)


def _sampled_jump() -> UncertainBox:
    """A 20 x 1 m box, wrapped heading std 0.6 rad, corr(x, sin 2phi) = 0.5, var x 1e-8:
    the joint family's heading set jumps from +-pi/4 to every rotation."""
    from uncertain_objects.box_geometry import wrapped_heading_moments

    hm, hc = wrapped_heading_moments(0.0, 0.6)
    mean = np.array([0.0, 0.0, np.log(20.0), np.log(1.0), hm[0], hm[1]])
    cov = np.zeros((6, 6))
    cov[0, 0] = 1e-8
    cov[4:, 4:] = hc
    cov[0, 4] = cov[4, 0] = 0.5 * np.sqrt(cov[0, 0] * cov[4, 4])
    return UncertainBox(mean, cov=cov)


def _origin_heading(mu: float) -> UncertainBox:
    return UncertainBox([0.0, 0.0, np.log(20.0), np.log(1.9), mu, mu],
                        var=[0, 0, 0, 0, 0.5, 0.5])


#: Each case of the soundness issue and the degenerate inputs around it: rank 1-5
#: covariances, heading means 0, 1e-200 and 1e-8, heading variance along (radial) or
#: across (tangential) the mean direction only, extents near float range. Cases whose
#: hull cannot be finite are in ``BEYOND_FLOAT_RANGE`` instead.
DEGENERATE: dict[str, UncertainBox] = {
    "yaw_only": UncertainBox.from_pose(10.0, 0.0, 0.0, 4.5, 1.9, std_yaw=0.1),
    "x_only_rank1": UncertainBox.from_pose(10.0, 0.0, 0.0, 4.5, 1.9, std_x=0.01),
    "extent_only": UncertainBox.from_pose(10.0, 0.0, 0.0, 4.5, 1.9, std_length=0.2,
                                          std_width=0.05),
    "heading_tangential_var_zero": UncertainBox(
        [0.0, 0.0, np.log(4.5), np.log(1.9), 0.0, 0.5], var=[0.05, 0.05, 0.001, 0.001, 0, 1]),
    "heading_rank1_1e-10_off_radial": _heading_rank1(1e-10),
    "heading_radial_only": _heading_rank1(0.0, var=0.3),
    "heading_tangential_only": _heading_rank1(0.5 * np.pi, var=0.3),
    # found by the property tests: a mean of 1e-9 against a rank-1 spread of 1 across
    # it, singular only to round-off, whose hidden small spread decides the wedge
    "heading_mean_1e-9_tangential_rank1": UncertainBox(
        [-14.3, -12.1, 2.285, -0.782, 1e-9 * np.sin(2.0), 1e-9 * np.cos(2.0)],
        cov=np.pad(np.outer([np.sin(2.0 + np.pi / 2), np.cos(2.0 + np.pi / 2)],
                            [np.sin(2.0 + np.pi / 2), np.cos(2.0 + np.pi / 2)]), ((4, 0), (4, 0)))),
    "heading_mean_0": _origin_heading(0.0),
    "heading_mean_1e-200": _origin_heading(1e-200),
    "heading_mean_1e-8": _origin_heading(1e-8),
    "log_length_var_100": UncertainBox([0.0, 0.0, np.log(4.5), np.log(1.9), 0.0, 1.0],
                                       var=[0.05, 0.05, 100.0, 0.001, 0.001, 0.001]),
    "sampled_jump": _sampled_jump(),
    **{f"rank_{r}": _rank_r(r, 100 + r) for r in range(1, 6)},
    "extent_near_float_range": UncertainBox([0.0, 0.0, 600.0, 590.0, 0.0, 1.0],
                                            var=[1.0, 1.0, 1.0, 1.0, 0.01, 0.01]),
    "extent_tiny": UncertainBox([1.0, 1.0, -700.0, -710.0, 0.6, 0.8],
                                var=[1e-4, 1e-4, 0.01, 0.01, 0.01, 0.01]),
}

#: Legal boxes whose hull at some level reaches beyond float range: hulls are refused
#: with a ValueError naming the field, bounds are 1.
BEYOND_FLOAT_RANGE: dict[str, UncertainBox] = {
    "log_length_beyond_float_range": UncertainBox(
        [0.0, 0.0, 705.0, np.log(1.9), 0.0, 1.0], var=[0.05, 0.05, 4.0, 0.001, 0.001, 0.001]),
    "position_var_5e307": UncertainBox([0.0, 0.0, np.log(4.5), np.log(1.9), 0.0, 1.0],
                                       var=[5e307, 5e307, 0.0, 0.0, 0.0, 0.0]),
}

DEGENERATE_NAMES: list[str] = list(DEGENERATE)
