"""Rotated BEV IoU and NMS: against shapely on random pairs, and hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Polygon

import detector.bev_iou as bev_iou_module
from detector.bev_iou import bev_corners, bev_iou, bev_iou_paired, rotated_nms


def _random_boxes(rng: np.random.Generator, n: int, spread: float = 3.0) -> np.ndarray:
    return np.column_stack([
        rng.uniform(-spread, spread, n), rng.uniform(-spread, spread, n),
        rng.uniform(0.1, 5.0, n), rng.uniform(0.1, 3.0, n), rng.uniform(-np.pi, np.pi, n)])


def _shapely_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Reference IoU from shapely polygons built from hand-written corners."""
    out = []
    for x, y in zip(a, b):
        polys = []
        for cx, cy, length, width, yaw in (x, y):
            u = np.array([np.cos(yaw), np.sin(yaw)]) * length / 2
            v = np.array([-np.sin(yaw), np.cos(yaw)]) * width / 2
            c = np.array([cx, cy])
            polys.append(Polygon([c + u + v, c - u + v, c - u - v, c + u - v]))
        p, q = polys
        union = p.union(q).area
        out.append(p.intersection(q).area / union if union > 0 else 0.0)
    return np.array(out)


def test_matches_shapely_on_random_pairs():
    rng = np.random.default_rng(20190611)
    a, b = _random_boxes(rng, 1500), _random_boxes(rng, 1500)
    ref = _shapely_iou(a, b)
    assert (ref > 0).sum() > 300  # many pairs really overlap
    np.testing.assert_allclose(bev_iou_paired(a, b), ref, rtol=0, atol=1e-9)


def test_matches_shapely_with_shared_edges_and_far_from_origin():
    # Axis-aligned and right-angle boxes on a 0.5 m lattice share edges and corners,
    # the case where rounding on a clip line could invent crossings.
    rng = np.random.default_rng(7)
    n = 1000
    def lattice():
        return np.column_stack([
            rng.integers(-4, 5, n) * 0.5 + 1e3, rng.integers(-4, 5, n) * 0.5 - 2e3,
            rng.integers(1, 7, n) * 0.5, rng.integers(1, 7, n) * 0.5,
            rng.integers(-4, 5, n) * (np.pi / 2)])
    a, b = lattice(), lattice()
    np.testing.assert_allclose(bev_iou_paired(a, b), _shapely_iou(a, b), rtol=0, atol=1e-9)


def test_matrix_layout_matches_pairs():
    rng = np.random.default_rng(3)
    a, b = _random_boxes(rng, 7), _random_boxes(rng, 5)
    m = bev_iou(a, b)
    assert m.shape == (7, 5)
    for i in range(7):
        np.testing.assert_allclose(m[i], _shapely_iou(np.repeat(a[i:i + 1], 5, 0), b),
                                   atol=1e-9)
    assert bev_iou(a[:0], b).shape == (0, 5)
    assert bev_iou(a, b[:0]).shape == (7, 0)


@pytest.mark.parametrize(("a", "b", "expected"), [
    # identical
    ([1.0, 2.0, 4.0, 2.0, 0.3], [1.0, 2.0, 4.0, 2.0, 0.3], 1.0),
    # turned by pi: the same footprint
    ([1.0, 2.0, 4.0, 2.0, 0.3], [1.0, 2.0, 4.0, 2.0, 0.3 + np.pi], 1.0),
    # disjoint
    ([0.0, 0.0, 2.0, 2.0, 0.0], [5.0, 0.0, 2.0, 2.0, 0.7], 0.0),
    # touching along an edge: zero area
    ([0.0, 0.0, 2.0, 2.0, 0.0], [2.0, 0.0, 2.0, 2.0, 0.0], 0.0),
    # 2x2 squares shifted by 1 m: intersection 2, union 6
    ([0.0, 0.0, 2.0, 2.0, 0.0], [1.0, 0.0, 2.0, 2.0, 0.0], 1.0 / 3.0),
    # square turned by 90 degrees is itself
    ([0.0, 0.0, 2.0, 2.0, 0.0], [0.0, 0.0, 2.0, 2.0, np.pi / 2], 1.0),
    # 4x2 and the same turned by 90 degrees: intersection 2x2 = 4, union 8 + 8 - 4
    ([0.0, 0.0, 4.0, 2.0, 0.0], [0.0, 0.0, 4.0, 2.0, np.pi / 2], 1.0 / 3.0),
    # 2x2 square and a 90-degree turned 2x2 shifted by 1 m: 2 / 6
    ([0.0, 0.0, 2.0, 2.0, 0.0], [1.0, 0.0, 2.0, 2.0, np.pi / 2], 1.0 / 3.0),
    # 2x2 square and the same turned by 45 degrees: octagon 8(sqrt2 - 1), IoU 1/sqrt2
    ([0.0, 0.0, 2.0, 2.0, 0.0], [0.0, 0.0, 2.0, 2.0, np.pi / 4], 1.0 / np.sqrt(2.0)),
    # a box inside another: 1x1 in 2x2 -> 1 / 4
    ([0.0, 0.0, 2.0, 2.0, 0.0], [0.2, -0.3, 1.0, 1.0, 0.4], 0.25),
    # zero-area box
    ([0.0, 0.0, 0.0, 2.0, 0.0], [0.0, 0.0, 2.0, 2.0, 0.0], 0.0),
])
def test_hand_cases(a, b, expected):
    assert bev_iou([a], [b])[0, 0] == pytest.approx(expected, abs=1e-12)
    assert bev_iou([b], [a])[0, 0] == pytest.approx(expected, abs=1e-12)


def test_corners_counter_clockwise():
    c = bev_corners([[1.0, 1.0, 4.0, 2.0, np.pi / 2]])[0]
    # front-right first: heading +y, so the front is y = 3 and its right side x = 2
    np.testing.assert_allclose(c, [[2.0, 3.0], [0.0, 3.0], [0.0, -1.0], [2.0, -1.0]],
                               atol=1e-12)


@pytest.mark.parametrize(("boxes", "field"), [
    (np.zeros((3, 4)), "shape"),
    ([[0.0, 0.0, -1.0, 1.0, 0.0]], "l must be >= 0"),
    ([[0.0, 0.0, 1.0, -1.0, 0.0]], "w must be >= 0"),
    ([[0.0, np.nan, 1.0, 1.0, 0.0]], "finite"),
])
def test_bad_boxes_refused(boxes, field):
    with pytest.raises(ValueError, match=field):
        bev_iou(boxes, [[0.0, 0.0, 1.0, 1.0, 0.0]])


def test_nms_hand_case():
    boxes = np.array([
        [0.0, 0.0, 2.0, 2.0, 0.0],    # 0
        [1.0, 0.0, 2.0, 2.0, 0.0],    # 1: IoU 1/3 with 0 and with 2
        [2.0, 0.0, 2.0, 2.0, 0.0],    # 2: touches 0 only along an edge
        [10.0, 0.0, 2.0, 2.0, 0.0],   # 3: alone
        [0.1, 0.0, 2.0, 2.0, 0.0],    # 4: IoU 1.9/2.1 with 0
    ])
    scores = np.array([0.5, 0.9, 0.4, 0.1, 0.8])
    # 1 first; 0 and 2 fall at 1/3 > 0.3; 4 overlaps 1 by 1.1/2.9 = 0.379 > 0.3
    assert rotated_nms(boxes, scores, 0.3).tolist() == [1, 3]
    # at 0.5 nothing overlaps 1 enough; 4 (0.8) kills 0 (IoU 3.8/4.2); 2 survives 4 (0.2/7.8)
    assert rotated_nms(boxes, scores, 0.5).tolist() == [1, 4, 2, 3]
    assert rotated_nms(boxes[:0], scores[:0], 0.5).tolist() == []
    # equal scores: the earlier index wins
    assert rotated_nms(boxes[[0, 4]], [0.5, 0.5], 0.5).tolist() == [0]


@pytest.mark.parametrize("pairs_per_box", [0, 10**9])
def test_nms_matches_reference_greedy(pairs_per_box, monkeypatch):
    # Both strategies (per-step clipping and all candidate pairs at once) are exact.
    monkeypatch.setattr(bev_iou_module, "_NMS_BATCH_PAIRS_PER_BOX", pairs_per_box)
    rng = np.random.default_rng(11)
    boxes = _random_boxes(rng, 120, spread=6.0)
    scores = rng.permutation(120) / 120.0
    order = list(np.argsort(-scores))
    ref = []
    while order:
        top = order.pop(0)
        ref.append(top)
        if order:
            iou = _shapely_iou(np.repeat(boxes[top:top + 1], len(order), 0), boxes[order])
            order = [j for j, v in zip(order, iou) if v <= 0.2]
    assert rotated_nms(boxes, scores, 0.2).tolist() == ref


def test_nms_bad_input():
    boxes = np.array([[0.0, 0.0, 1.0, 1.0, 0.0]])
    with pytest.raises(ValueError, match="scores"):
        rotated_nms(boxes, [0.1, 0.2], 0.5)
    with pytest.raises(ValueError, match="iou_threshold"):
        rotated_nms(boxes, [0.1], 1.5)
