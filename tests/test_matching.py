"""The matching rule: greedy by score, class-aware, per-class radius, nearest wins."""

import numpy as np
import pytest

from uncertain_objects.boxes import UncertainBoxes, box_corners
from uncertain_objects.matching import DEFAULT_RADIUS, match_boxes, match_detections


def _match(det, dl, ds, gt, gl, **kw):
    m = match_detections(det, dl, ds, gt, gl, **kw)
    return m.pairs.tolist(), m.unmatched_det.tolist(), m.unmatched_gt.tolist()


def test_default_radii():
    assert DEFAULT_RADIUS == {"Car": 2.0, "Pedestrian": 1.0, "Cyclist": 1.0}


def test_higher_score_takes_the_contested_object_first():
    # Both detections are within 2 m of the one car; the lower-scored one is nearer,
    # but the higher score picks first.
    det = [[0.0, 0.0], [1.5, 0.0]]
    gt = [[0.2, 0.0]]
    assert _match(det, ["Car", "Car"], [0.3, 0.9], gt, ["Car"]) == ([[1, 0]], [0], [])
    assert _match(det, ["Car", "Car"], [0.9, 0.3], gt, ["Car"]) == ([[0, 0]], [1], [])


def test_greedy_is_not_globally_optimal_by_design():
    # Det 0 (high score) takes gt 0 (nearest to it); det 1 could only have matched gt 0,
    # so it stays unmatched although an assignment of both exists (det0->gt1, det1->gt0).
    det = [[0.0, 0.0], [-1.5, 0.0]]
    gt = [[-0.5, 0.0], [1.0, 0.0]]
    pairs, ud, ug = _match(det, ["Car", "Car"], [0.9, 0.5], gt, ["Car", "Car"])
    assert pairs == [[0, 0]] and ud == [1] and ug == [1]


def test_nearest_unmatched_object_wins():
    det = [[0.0, 0.0]]
    gt = [[1.5, 0.0], [0.0, 0.7], [-1.9, 0.0]]
    assert _match(det, ["Car"], [1.0], gt, ["Car"] * 3) == ([[0, 1]], [], [0, 2])
    # Once the nearest is taken by a higher score, the next nearest is used.
    det2 = [[0.0, 0.7], [0.0, 0.0]]
    pairs, _, ug = _match(det2, ["Car", "Car"], [0.9, 0.8], gt, ["Car"] * 3)
    assert pairs == [[0, 1], [1, 0]] and ug == [2]


def test_class_aware():
    det = [[0.0, 0.0]]
    gt = [[0.1, 0.0], [0.5, 0.0]]
    # The nearer object is a pedestrian, the detection a car: it takes the car.
    assert _match(det, ["Car"], [1.0], gt, ["Pedestrian", "Car"]) == ([[0, 1]], [], [0])
    # No object of its class at all: unmatched.
    assert _match(det, ["Cyclist"], [1.0], gt, ["Pedestrian", "Car"]) == ([], [0], [0, 1])


@pytest.mark.parametrize("label, inside, outside", [
    ("Car", 1.99, 2.01), ("Pedestrian", 0.99, 1.01), ("Cyclist", 0.99, 1.01)])
def test_radius_per_class(label, inside, outside):
    for dist, matched in ((inside, True), (outside, False)):
        # Along a diagonal so both coordinates count.
        c = dist / np.sqrt(2.0)
        pairs, _, _ = _match([[3.0, -4.0]], [label], [0.5], [[3.0 + c, -4.0 + c]], [label])
        assert (pairs == [[0, 0]]) is matched


def test_radius_boundary_is_inclusive_and_custom_radius():
    assert _match([[0.0, 0.0]], ["Car"], [1.0], [[2.0, 0.0]], ["Car"])[0] == [[0, 0]]
    assert _match([[0.0, 0.0]], ["Car"], [1.0], [[2.0, 0.0]], ["Car"], radius=1.0)[0] == []
    assert _match([[0.0, 0.0]], ["Van"], [1.0], [[2.5, 0.0]], ["Van"],
                  radius={"Van": 3.0})[0] == [[0, 0]]


def test_equal_scores_and_distances_break_ties_by_index():
    det = [[0.0, 0.0], [0.0, 0.0]]
    gt = [[1.0, 0.0], [-1.0, 0.0]]
    pairs, _, _ = _match(det, ["Car", "Car"], [0.5, 0.5], gt, ["Car", "Car"])
    assert pairs == [[0, 0], [1, 1]]


def test_empty_inputs():
    assert _match(np.zeros((0, 2)), [], [], [[0.0, 0.0]], ["Car"]) == ([], [], [0])
    assert _match([[0.0, 0.0]], ["Car"], [1.0], np.zeros((0, 2)), []) == ([], [0], [])
    m = match_detections(np.zeros((0, 2)), [], [], np.zeros((0, 2)), [])
    assert m.pairs.shape == (0, 2) and m.pairs.dtype == np.int64


def test_scene_matches_brute_force_reference():
    """Random scenes: the vectorised rule equals a plain re-statement of it."""
    rng = np.random.default_rng(7)
    classes = ["Car", "Pedestrian", "Cyclist"]
    for _ in range(50):
        n, m = rng.integers(0, 12, size=2)
        det = rng.uniform(-6, 6, (n, 2))
        gt = rng.uniform(-6, 6, (m, 2))
        dl = list(rng.choice(classes, n))
        gl = list(rng.choice(classes, m))
        ds = rng.uniform(size=n)
        got = match_detections(det, dl, ds, gt, gl)
        taken, want = set(), []
        for i in sorted(range(n), key=lambda i: (-ds[i], i)):
            best = None
            for j in range(m):
                d = float(np.hypot(*(det[i] - gt[j])))
                if j in taken or gl[j] != dl[i] or d > DEFAULT_RADIUS[dl[i]]:
                    continue
                if best is None or d < best[0]:
                    best = (d, j)
            if best is not None:
                taken.add(best[1])
                want.append([i, best[1]])
        assert got.pairs.tolist() == want
        assert sorted(got.unmatched_gt.tolist() + [p[1] for p in want]) == list(range(m))
        assert sorted(got.unmatched_det.tolist() + [p[0] for p in want]) == list(range(n))


@pytest.mark.parametrize("kwargs, field", [
    (dict(det_centres=[[0.0, 0.0, 0.0]]), "det_centres"),
    (dict(gt_centres=[[np.nan, 0.0]]), "gt_centres"),
    (dict(det_labels=["Car", "Car"]), "det_labels"),
    (dict(gt_labels="Car"), "gt_labels"),
    (dict(det_labels=[3]), "det_labels"),
    (dict(det_scores=[1.0, 2.0]), "det_scores"),
    (dict(det_labels=["Truck"]), "Truck"),
    (dict(radius={"Car": -1.0}), "radius"),
    (dict(radius="far"), "radius"),
])
def test_bad_input_names_the_field(kwargs, field):
    args = dict(det_centres=[[0.0, 0.0]], det_labels=["Car"], det_scores=[1.0],
                gt_centres=[[0.0, 0.0]], gt_labels=["Car"])
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        match_detections(**args)


def test_match_boxes_uses_box_centres_labels_and_scores():
    dets = UncertainBoxes(np.array([[0.0, 0.0, 1.5, 0.6, 0.0, 1.0],
                                    [10.0, 0.0, 0.0, -0.7, 0.0, 1.0]]),
                          labels=["Car", "Pedestrian"], scores=[0.4, 0.8])
    gt = box_corners(np.array([1.5, 10.5, 30.0]), 0.0, 0.3, 4.0, 1.8)
    m = match_boxes(dets, gt, ["Car", "Pedestrian", "Car"])
    assert m.pairs.tolist() == [[1, 1], [0, 0]] and m.unmatched_gt.tolist() == [2]
    with pytest.raises(ValueError, match="gt_corners"):
        match_boxes(dets, np.zeros((3, 2)), ["Car"] * 3)
    with pytest.raises(ValueError, match="detections"):
        match_boxes(dets.mean, gt, ["Car"] * 3)
