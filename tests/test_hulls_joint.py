"""The joint hull: coverage on the catalogue and on drawn objects, nesting, degenerate
cases, geometry checked against closed forms."""

import numpy as np
import pytest
from catalogue import CATALOGUE, CATALOGUE_NAMES
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uncertain_objects.boxes import UncertainBox, UncertainBoxes, box_corners
from uncertain_objects.hull import confidence_hull, confidence_hulls
from uncertain_objects.hull_joint import (
    ellipse_heading_interval,
    hull_directions,
    joint_sets,
    joint_vertices,
)
from uncertain_objects.sampling import sample_footprints
from uncertain_objects.support import (
    grid_polygon_xy,
    polygon_from_grid_support,
    polygon_from_support,
    rotating_box_support,
    rotating_box_support_grid,
)

LEVELS = [0.5, 0.9, 0.95, 0.99]
N_SAMPLES = 4000


def coverage(hull, box, n, seed):
    return float(hull.contains(sample_footprints(box, n, rng=seed)).mean())


def three_se(p, n):
    return 3.0 * np.sqrt(p * (1 - p) / n)


@pytest.mark.parametrize("name", CATALOGUE_NAMES)
def test_catalogue_coverage(name):
    box = CATALOGUE[name]
    hulls = confidence_hulls([box] * len(LEVELS), LEVELS[0])  # warm the batch path
    for i, p in enumerate(LEVELS):
        hull = confidence_hull(box, p)
        cov = coverage(hull, box, N_SAMPLES, seed=100 + i)
        assert cov >= p - three_se(p, N_SAMPLES), (name, p, cov)
        assert np.isfinite(hull.vertices).all() and hull.area > 0
    assert len(hulls) == len(LEVELS)


def _drawn_box(seed, pos_scale, ext_scale, rot_scale, correlated, zero_mask):
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-np.pi, np.pi)
    radius = rng.uniform(0.05, 1.3)
    mean = np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), np.log(rng.uniform(0.2, 20)),
                     np.log(rng.uniform(0.2, 5)), radius * np.sin(2 * yaw),
                     radius * np.cos(2 * yaw)])
    std = np.array([pos_scale, pos_scale, ext_scale, ext_scale, rot_scale, rot_scale])
    std = std * rng.uniform(0.2, 1.0, 6) * (1 - np.array(zero_mask))
    if correlated:
        a = rng.standard_normal((6, 6))
        corr = a @ a.T + 0.5 * np.eye(6)
        d = 1 / np.sqrt(np.diag(corr))
        cov = corr * np.outer(d, d) * np.outer(std, std)
        return UncertainBox(mean, cov=cov)
    return UncertainBox(mean, var=std ** 2)


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 31 - 1), pos_scale=st.floats(0.0, 3.0),
       ext_scale=st.floats(0.0, 0.6), rot_scale=st.floats(0.0, 0.8),
       correlated=st.booleans(), zero_mask=st.lists(st.booleans(), min_size=6, max_size=6))
def test_drawn_objects_coverage(seed, pos_scale, ext_scale, rot_scale, correlated, zero_mask):
    box = _drawn_box(seed, pos_scale, ext_scale, rot_scale, correlated, zero_mask)
    n = 1500
    fp = sample_footprints(box, n, rng=seed)
    hulls = confidence_hulls([box] * 4, 0.5)  # batch path, then per level below
    assert len(hulls) == 4
    for p in LEVELS:
        hull = confidence_hull(box, p)
        assert np.isfinite(hull.vertices).all()
        assert hull.contains(fp).mean() >= p - three_se(p, n)


def test_zero_variance_is_the_box():
    for yaw in [0.0, 0.6, np.pi / 2, -np.pi / 2 + 1e-3, 2.9]:
        box = UncertainBox.from_pose(3.0, -2.0, yaw, 4.5, 1.8)
        for p in [0.01, 0.5, 0.999999]:
            v = confidence_hull(box, p).vertices
            assert v.shape == (4, 2)
            # same point set as the box's corners
            d = np.linalg.norm(v[:, None, :] - box.corners()[None], axis=-1)
            assert d.min(axis=1).max() < 1e-9 and d.min(axis=0).max() < 1e-9


def test_position_only_isotropic_matches_minkowski_area():
    # zero heading/extent variance, isotropic position: H = box (+) disc of radius R
    sigma, p = 0.5, 0.9
    box = UncertainBox([0, 0, np.log(4.0), np.log(2.0), 0.0, 1.0],
                       var=[sigma ** 2, sigma ** 2, 0, 0, 0, 0])
    R = sigma * np.sqrt(-2 * np.log(1 - p))  # the only uncertain group gets all of p
    exact = 8.0 + 2 * R * (4 + 2) + np.pi * R ** 2
    k = 64
    hull = confidence_hull(box, p, n_directions=k)
    # circumscribing the disc's quarter arcs by k/4 edges each scales their area by
    # tan(pi/k) / (pi/k)
    circ = np.pi * R ** 2 * np.tan(np.pi / k) / (np.pi / k)
    assert hull.area == pytest.approx(8.0 + 2 * R * 6 + circ, rel=1e-9)
    assert hull.area >= exact


def test_single_uncertain_group_is_tight():
    # position-only uncertainty: the footprint lies in box (+) ellipse exactly when the
    # centre lies in the ellipse, so the coverage is p itself (plus the polygon's slack)
    cov = np.zeros((6, 6))
    cov[:2, :2] = [[0.5, 0.2], [0.2, 0.3]]
    box = UncertainBox([0, 0, np.log(4.0), np.log(2.0), 0.6, 0.8], cov=cov)
    n = 20_000
    for p in [0.5, 0.9]:
        cov_p = coverage(confidence_hull(box, p), box, n, seed=3)
        assert p - three_se(p, n) <= cov_p <= p + 0.01 + three_se(p, n)
    # extent-only, uncorrelated: one-sided bounds at sqrt(p) each, the hull is the box
    # (l_u, w_u) and holds a footprint exactly when l <= l_u and w <= w_u: coverage p
    box = UncertainBox([0, 0, np.log(4.0), np.log(2.0), 0.6, 0.8],
                       var=[0, 0, 0.01, 0.02, 0, 0])
    for p in [0.5, 0.9]:
        hull = confidence_hull(box, p)
        assert len(hull.vertices) == 4
        cov_p = coverage(hull, box, n, seed=4)
        assert abs(cov_p - p) <= three_se(p, n)


def test_heading_interval_isotropic_by_hand():
    # heading pair N(m, s^2 I) with |m| = 0.8: the tangent half-angle is asin(r s / |m|)
    m = np.array([[0.8 * np.cos(1.0), 0.8 * np.sin(1.0)]])
    s, r2 = 0.1, 9.0
    phi_c, delta = ellipse_heading_interval(m, np.eye(2)[None] * s ** 2, np.array([r2]))
    assert phi_c[0] == pytest.approx(0.5)
    assert delta[0] == pytest.approx(0.5 * np.arcsin(3 * s / 0.8), rel=1e-12)
    # singular: variance only along the mean direction -> a radial segment, no spread
    S = np.outer(m[0], m[0])[None] / 0.64 * 0.01
    phi_c, delta = ellipse_heading_interval(m, S, np.array([r2]))
    assert delta[0] == pytest.approx(0.0, abs=1e-7) and phi_c[0] == pytest.approx(0.5)
    # origin inside
    _, delta = ellipse_heading_interval(m, np.eye(2)[None], np.array([r2]))
    assert delta[0] == pytest.approx(np.pi / 2)
    # origin exactly on the boundary: every rotation
    _, delta = ellipse_heading_interval(m, np.eye(2)[None] * 0.64 / r2, np.array([r2]))
    assert delta[0] == pytest.approx(np.pi / 2)


def test_origin_holding_heading_is_rotation_complete():
    box = UncertainBox([1.0, 2.0, np.log(4.0), np.log(2.0), 0.05, 0.1],
                       cov=np.diag([0, 0, 0, 0, 0.05, 0.05]))
    hull = confidence_hull(box, 0.9)
    yaws = np.linspace(0, np.pi, 181)
    turned = box_corners(1.0, 2.0, yaws, 4.0, 2.0)
    assert hull.contains(turned).all()
    # and it is close to the disc of radius half the diagonal, not bigger than needed
    r = 0.5 * np.hypot(4.0, 2.0)
    assert np.pi * r ** 2 <= hull.area <= np.pi * r ** 2 / np.cos(np.pi / 64) ** 2
    # correlated case (the ellipse path) also gives every rotation
    cov = np.diag([0.1, 0.1, 0, 0, 0.05, 0.05])
    cov[0, 4] = cov[4, 0] = 0.01
    hull = confidence_hull(UncertainBox(box.mean, cov=cov), 0.9)
    assert hull.contains(turned).all()


def test_huge_variance_finite():
    # log-extent sd 100: l_u = e^331 m at p = 0.999, held as it is (never capped)
    box = UncertainBox([0, 0, 1, 0.5, 0, 1], var=[1e12, 1e12, 1e4, 1e4, 1e6, 1e6])
    for p in [0.5, 0.999]:
        h = confidence_hull(box, p)
        assert np.isfinite(h.vertices).all() and h.area > 0
        s = joint_sets(box.mean[None], box.cov[None], np.array([p]))
        assert np.abs(h.vertices).max() >= 0.5 * s["l_u"][0]
    assert s["l_u"][0] > 1e100


def test_nesting():
    for name in CATALOGUE_NAMES:
        box = CATALOGUE[name]
        hulls = [confidence_hull(box, p) for p in [0.3, 0.5, 0.9, 0.95, 0.99, 0.9999]]
        for small, big in zip(hulls, hulls[1:]):
            assert np.all(big.contains(small.vertices[:, None, :])), name
            assert big.area >= small.area - 1e-9


def test_batch_equals_single_and_mixed_batch():
    boxes = [CATALOGUE[n] for n in CATALOGUE_NAMES]
    batch = confidence_hulls(UncertainBoxes.from_list(boxes), 0.9)
    for b, h in zip(boxes, batch):
        np.testing.assert_allclose(confidence_hull(b, 0.9).vertices, h.vertices, atol=1e-12)
    assert len(confidence_hulls(UncertainBoxes(np.zeros((0, 6))), 0.9)) == 0


def test_vertices_ccw_convex():
    for name in CATALOGUE_NAMES:
        v = confidence_hull(CATALOGUE[name], 0.95).vertices
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
        assert (cross >= -1e-9 * np.abs(e).max() ** 2).all(), name


def test_hull_is_frame_equivariant():
    # the hull of the box seen from another frame is the hull moved to that frame
    tx, ty, th = 5.0, -3.0, 0.7
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    for name in CATALOGUE_NAMES:
        box = CATALOGUE[name]
        moved = confidence_hull(box.transform((tx, ty, th)), 0.9).vertices
        expect = confidence_hull(box, 0.9).vertices @ R.T + [tx, ty]
        d = np.linalg.norm(moved[:, None, :] - expect[None], axis=-1)
        assert len(moved) == len(expect), name
        # 1e-7 m: a heading covariance exactly singular in one frame (diagonal, error
        # bound 0) is singular only to round-off in the other, whose hidden spread the
        # wedge is charged for (heading_wedge.psd_factor_2x2), 2e-8 m here
        assert d.min(axis=1).max() < 1e-7 and d.min(axis=0).max() < 1e-7, name


# --- the fast vertex path against straightforward references -------------------------


def _reference_vertices(box, p, k=64):
    """One object at a time, the construction as written in the design: normal angles
    psi with their own cos and sin, support = centre + position spread + the closed-form
    rotating-box support, lines of consecutive directions intersected."""
    mean, cov = box.mean[None], box.cov[None]
    s = joint_sets(mean, cov, np.array([p]))
    psi = hull_directions(mean, k)
    c, t = np.cos(psi), np.sin(psi)
    quad = c * c * cov[:, 0, 0, None] + 2 * c * t * cov[:, 0, 1, None] + t * t * cov[:, 1, 1, None]
    h = (c * mean[:, 0, None] + t * mean[:, 1, None] + np.sqrt(s["chi2"][:, None] *
         np.maximum(quad, 0.0)) + rotating_box_support(psi, s["phi_c"], s["delta"],
                                                         s["l_u"], s["w_u"]))
    return polygon_from_support(psi, h)[0]


def _assert_same_ring(got, ref):
    scale = max(1.0, float(np.abs(ref).max()))
    d = np.linalg.norm(got[:, None, :] - ref[None], axis=-1)
    assert d.min(axis=1).max() <= 1e-9 * scale and d.min(axis=0).max() <= 1e-9 * scale


@pytest.mark.parametrize("name", CATALOGUE_NAMES)
def test_vertices_match_reference_catalogue(name):
    box = CATALOGUE[name]
    for p in [0.3, 0.9, 0.99, 0.999999]:
        batch = joint_vertices(box.mean[None], box.cov[None], p)[0]
        np.testing.assert_allclose(batch, _reference_vertices(box, p), rtol=0,
                                   atol=1e-9 * max(1.0, float(np.abs(batch).max())))
        _assert_same_ring(confidence_hull(box, p).vertices, batch)


@settings(max_examples=100, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 31 - 1), pos_scale=st.floats(0.0, 3.0),
       ext_scale=st.floats(0.0, 0.6), rot_scale=st.floats(0.0, 0.8),
       correlated=st.booleans(), zero_mask=st.lists(st.booleans(), min_size=6, max_size=6),
       p=st.floats(0.01, 0.9999), k=st.sampled_from([8, 16, 64]))
def test_vertices_match_reference_drawn(seed, pos_scale, ext_scale, rot_scale, correlated,
                                        zero_mask, p, k):
    box = _drawn_box(seed, pos_scale, ext_scale, rot_scale, correlated, zero_mask)
    got = joint_vertices(box.mean[None], box.cov[None], p, k)[0]
    ref = _reference_vertices(box, p, k)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * max(1.0, float(np.abs(ref).max())))


def test_grid_box_support_against_sampled_headings():
    # the closed form is the maximum over the heading interval: never below a dense
    # sample of headings, and above it by no more than the sampling's own gap
    rng = np.random.default_rng(5)
    n, k = 40, 64
    offset = rng.uniform(-1, 1, n)
    delta = np.concatenate([[0.0, 0.5 * np.pi, 1e-9], rng.uniform(0, 0.5 * np.pi, n - 3)])
    length, width = rng.uniform(0.1, 10, n), rng.uniform(0.1, 4, n)
    got = rotating_box_support_grid(k, offset, delta, length, width)
    alpha = 2 * np.pi * np.arange(k) / k
    turn = np.linspace(-1.0, 1.0, 4001)
    for i in range(n):
        phi = -offset[i] + delta[i] * turn  # headings relative to the grid anchor
        a = alpha[:, None] - phi[None]
        sampled = (0.5 * length[i] * np.abs(np.cos(a)) + 0.5 * width[i] * np.abs(np.sin(a))
                   ).max(axis=1)
        r = 0.5 * np.hypot(length[i], width[i])
        assert (got[i] >= sampled - 1e-12 * r).all()
        assert (got[i] <= sampled + r * (delta[i] / 4000) ** 2 + 1e-12 * r).all()


def test_grid_polygon_matches_generic_polygon():
    rng = np.random.default_rng(6)
    n, k = 30, 32
    phi0 = rng.uniform(-np.pi, np.pi, n)
    centre = rng.uniform(-50, 50, (n, 2))
    h = rng.uniform(1, 5, (n, k))
    psi = phi0[:, None] + 2 * np.pi * np.arange(k) / k
    shift = np.cos(psi) * centre[:, :1] + np.sin(psi) * centre[:, 1:]
    np.testing.assert_allclose(polygon_from_grid_support(phi0, centre, h),
                               polygon_from_support(psi, h + shift), rtol=0, atol=1e-11)


def test_hull_internals_are_lazy_and_read_only():
    boxes = UncertainBoxes.from_list([CATALOGUE[n] for n in CATALOGUE_NAMES])
    hulls = confidence_hulls(boxes, 0.9)
    for h in hulls:
        assert "polygon" not in h.__dict__  # not built until asked for
        assert not h.vertices.flags.writeable
        with pytest.raises(ValueError):
            h.vertices[0, 0] = 0.0
    poly = hulls[0].polygon
    assert hulls[0].polygon is poly and poly.area == pytest.approx(hulls[0].area)
    assert hulls[0].level == 0.9 and hulls[0].method == "joint"


def test_symmetric_half_ring_is_the_full_ring():
    # a centrally symmetric support given by its first half gives the same ring
    rng = np.random.default_rng(8)
    n, k = 20, 64
    phi0 = rng.uniform(-np.pi, np.pi, n)
    centre = rng.uniform(-50, 50, (n, 2))
    half = rng.uniform(1, 5, (n, k // 2))
    full = np.concatenate([half, half], axis=1)
    x, y = grid_polygon_xy(phi0, centre, half, symmetric=True)
    xf, yf = grid_polygon_xy(phi0, centre, full)
    np.testing.assert_allclose(x, xf, rtol=0, atol=1e-11)
    np.testing.assert_allclose(y, yf, rtol=0, atol=1e-11)
    # and the grid box support is pi-periodic, so its first half is all it takes
    offset, delta = rng.uniform(-1, 1, n), rng.uniform(0, 1.5, n)
    length, width = rng.uniform(0.5, 8, n), rng.uniform(0.5, 3, n)
    box = rotating_box_support_grid(k, offset, delta, length, width)
    np.testing.assert_allclose(box[:, k // 2:], box[:, :k // 2], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(
        rotating_box_support_grid(k, offset, delta, length, width, count=k // 2),
        box[:, :k // 2])


def test_large_mixed_batch_matches_reference_per_object():
    # several blocks of the batch path, per-object levels, every catalogue case
    names = CATALOGUE_NAMES * 40
    boxes = UncertainBoxes.from_list([CATALOGUE[n] for n in names])
    levels = np.random.default_rng(9).uniform(0.05, 0.999, len(names))
    got = joint_vertices(boxes.mean, boxes.cov, levels)
    for i in range(0, len(names), 7):
        ref = _reference_vertices(CATALOGUE[names[i]], levels[i])
        np.testing.assert_allclose(got[i], ref, rtol=0,
                                   atol=1e-9 * max(1.0, float(np.abs(ref).max())))


def test_reflected_quarter_box_support_is_the_half():
    from uncertain_objects.hull_joint import _half_box_support

    rng = np.random.default_rng(10)
    n = 30
    delta = rng.uniform(0, 0.5 * np.pi, n)
    length, width = rng.uniform(0.5, 8, n), rng.uniform(0.2, 3, n)
    for k in (8, 16, 64):
        for offset in (np.zeros(n), rng.uniform(-0.5, 0.5, n)):
            np.testing.assert_allclose(
                _half_box_support(k, offset, delta, length, width),
                rotating_box_support_grid(k, offset, delta, length, width, count=k // 2),
                rtol=0, atol=1e-12)


@pytest.mark.parametrize("weights", [(8, 1, 1), (1, 8, 1), (1, 1, 8), (1, 0.1, 3)])
def test_any_split_of_the_level_holds(weights):
    """The Gaussian correlation inequality holds for every split whose product is p:
    uneven shares of log p among the groups keep the coverage."""
    from uncertain_objects.hull_joint import joint_halfplanes
    from uncertain_objects.support import points_in_convex

    p, n = 0.9, 4000
    for name in ["from_pose_car", "full_cov_cross_group", "heading_touches_origin"]:
        box = CATALOGUE[name]
        _, _, verts = joint_halfplanes(box.mean[None], box.cov[None], p, weights=weights)
        feet = sample_footprints(box, n, rng=9)
        cov = float(points_in_convex(verts[0], feet).all(axis=-1).mean())
        assert cov >= p - three_se(p, n), (name, weights, cov)


def test_area_split_never_larger_and_still_covers():
    """The per-object split of p across the groups (``split="area"``): never more area
    than the equal split (which is among its candidates), and, being a function of the
    object alone, a coverage of at least p on fresh samples, checked where it moves
    the split most (small extents, a pedestrian, correlated position)."""
    for name in CATALOGUE_NAMES:
        for p in (0.5, 0.95):
            eq = confidence_hull(CATALOGUE[name], p)
            ar = confidence_hull(CATALOGUE[name], p, split="area")
            assert ar.area <= eq.area * (1 + 1e-9), (name, p)
    n = 20_000
    for name in ("tiny_extent", "from_pose_pedestrian", "correlated_xy", "mean_off_unit_circle"):
        box = CATALOGUE[name]
        fresh = sample_footprints(box, n, rng=99)
        for p in (0.5, 0.9, 0.99):
            cov = float(confidence_hull(box, p, split="area").contains(fresh).mean())
            assert cov >= p - 3 * np.sqrt(p * (1 - p) / n), (name, p, cov)
    with pytest.raises(ValueError, match="split"):
        confidence_hull(CATALOGUE["from_pose_car"], 0.9, split="smallest")
