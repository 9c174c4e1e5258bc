"""Box conversions camera <-> velodyne <-> paper parameters, on the real fixture frames
and hand-built cases."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from detector.kitti import (
    Calib,
    box_corners_bev,
    canonical_velo_boxes,
    in_camera_fov,
    objects_to_velo_boxes,
    params_to_velo_boxes,
    points_in_boxes,
    read_calib,
    read_labels,
    read_velodyne,
    velo_boxes_to_objects,
    velo_boxes_to_params,
    wrap_angle,
)

TRAIN = Path(__file__).parent / "data" / "kitti" / "training"
# Fewest lidar points (above the box's bottom 0.15 m, so ground hits do not count) seen
# inside each labelled object of the fixtures, rounded down by ~20 %: 337 on the
# pedestrian at 8.7 m; 71, 9 and 18 on the truck (69 m), car (58 m) and cyclist (46 m).
MIN_POINTS = {"000000": [270], "000001": [55, 7, 14]}


def _frame(fid):
    objs = [o for o in read_labels(TRAIN / "label_2" / f"{fid}.txt") if o.type != "DontCare"]
    return read_velodyne(TRAIN / "velodyne" / f"{fid}.bin"), objs, read_calib(
        TRAIN / "calib" / f"{fid}.txt")


def _velo_to_rect_by_hand(calib, p):
    tr = np.vstack([calib.Tr_velo_to_cam, [0, 0, 0, 1]])
    r0 = np.eye(4)
    r0[:3, :3] = calib.R0_rect
    h = np.c_[p, np.ones(len(p))]
    return (r0 @ tr @ h.T).T[:, :3]


def test_wrap_angle():
    got = wrap_angle([np.pi, -np.pi, 1.5 * np.pi, -1.5 * np.pi, 0.3, 7.0])
    assert np.allclose(got, [np.pi, np.pi, -0.5 * np.pi, 0.5 * np.pi, 0.3, 7.0 - 2 * np.pi])


@pytest.mark.parametrize("fid", ["000000", "000001"])
def test_velo_rect_inverse(fid):
    _, _, calib = _frame(fid)
    p = np.random.default_rng(0).uniform(-60, 60, (500, 3))
    rect = calib.velo_to_rect(p)
    assert np.allclose(rect, _velo_to_rect_by_hand(calib, p), atol=1e-9)
    assert np.allclose(calib.rect_to_velo(rect), p, atol=1e-9)


def test_rect_to_image_by_hand():
    c = Calib.kitti_default()
    X, Y, Z = 1.0, 0.5, 10.0
    u = (c.P2[0, 0] * X + c.P2[0, 2] * Z + c.P2[0, 3]) / (Z + c.P2[2, 3])
    v = (c.P2[1, 1] * Y + c.P2[1, 2] * Z + c.P2[1, 3]) / (Z + c.P2[2, 3])
    assert np.allclose(c.rect_to_image([[X, Y, Z]]), [[u, v]])


def test_pedestrian_box_by_hand():
    _, objs, calib = _frame("000000")
    box = objects_to_velo_boxes(objs, calib)
    # centre = bottom centre (1.84, 1.47, 8.41) lifted by h/2 = 0.945 (camera y is down)
    centre = np.linalg.solve(calib.R0_rect, [1.84, 1.47 - 0.945, 8.41]) - calib.Tr_velo_to_cam[:, 3]
    centre = np.linalg.solve(calib.Tr_velo_to_cam[:, :3], centre)
    assert np.allclose(box[0, :3], centre, atol=1e-9)
    assert np.allclose(box[0, 3:], [1.20, 0.48, 1.89, -0.01 - np.pi / 2])


@pytest.mark.parametrize("fid", ["000000", "000001"])
def test_labels_enclose_their_points(fid):
    pts, objs, calib = _frame(fid)
    boxes = objects_to_velo_boxes(objs, calib)
    above = pts[None, :, 2] > (boxes[:, 2] - boxes[:, 5] / 2 + 0.15)[:, None]
    inside = (points_in_boxes(pts[:, :3], boxes) & above).sum(axis=1)
    assert np.all(inside >= MIN_POINTS[fid]), inside
    # the box holds the object's cluster: growing it by 0.5 m each side adds few points
    grown = boxes.copy()
    grown[:, 3:5] += 1.0
    near = (points_in_boxes(pts[:, :3], grown) & above).sum(axis=1)
    assert np.all(inside >= 0.85 * near), (inside, near)
    # the same box 3 m to the right (road in both frames; parked cars are to the left of
    # the car in 000001) or hovering above the object holds far fewer
    right = boxes + [0, -3.0, 0, 0, 0, 0, 0]
    hover = boxes + np.outer(boxes[:, 5] + 0.5, [0, 0, 1, 0, 0, 0, 0])
    for moved in (right, hover):
        assert np.all(points_in_boxes(pts[:, :3], moved).sum(axis=1) < 0.5 * inside)


@pytest.mark.parametrize("fid", ["000000", "000001"])
def test_objects_boxes_roundtrip(fid):
    _, objs, calib = _frame(fid)
    boxes = objects_to_velo_boxes(objs, calib)
    back = velo_boxes_to_objects(boxes, calib, [o.type for o in objs])
    for o, b in zip(objs, back):
        assert b.type == o.type and b.score is None and b.occluded == 0
        assert np.allclose(b.location, o.location, atol=1e-9)
        assert np.allclose(b.dimensions, o.dimensions, atol=1e-12)
        assert np.isclose(wrap_angle(b.rotation_y - o.rotation_y), 0, atol=1e-12)
        # the benchmark's own alpha agrees with rotation_y - atan2(x, z) of the centre
        assert abs(wrap_angle(b.alpha - o.alpha)) < 0.02
        assert b.truncated == 0.0
    assert np.allclose(objects_to_velo_boxes(back, calib), boxes, atol=1e-9)


def test_projected_bbox_matches_annotation():
    # the annotated 2-D boxes of the rigid objects are the projected 3-D boxes
    _, objs, calib = _frame("000001")
    back = velo_boxes_to_objects(objects_to_velo_boxes(objs, calib), calib, "Car")
    for o, b in zip(objs, back):
        assert np.allclose(b.bbox, o.bbox, atol=1.0), (o.bbox, b.bbox)


def test_random_boxes_roundtrip_and_scores():
    rng = np.random.default_rng(1)
    n = 50
    boxes = np.c_[rng.uniform(-50, 50, n), rng.uniform(-50, 50, n), rng.uniform(-2, 0, n),
                  rng.uniform(0.5, 6, n), rng.uniform(0.4, 2.5, n), rng.uniform(1, 3, n),
                  rng.uniform(-np.pi, np.pi, n)]
    calib = Calib.kitti_default()
    objs = velo_boxes_to_objects(boxes, calib, ["Car"] * n, scores=np.arange(n) / n,
                                 occluded=np.arange(n) % 4)
    assert [o.score for o in objs] == list(np.arange(n) / n)
    assert [o.occluded for o in objs] == list(np.arange(n) % 4)
    assert np.allclose(objects_to_velo_boxes(objs, calib), boxes, atol=1e-9)
    for o in objs:
        assert 0 <= o.truncated <= 1 and -np.pi < o.alpha <= np.pi
        assert 0 <= o.bbox[0] <= o.bbox[2] <= 1241 and 0 <= o.bbox[1] <= o.bbox[3] <= 374


def test_truncation_and_behind_camera():
    calib = Calib.kitti_default()
    boxes = np.array([[-10.0, 0, -0.9, 4, 2, 1.6, 0.0],   # behind the camera
                      [8.0, 5.5, -0.9, 4, 2, 1.6, 0.0],   # across the left image border
                      [20.0, 0, -0.9, 4, 2, 1.6, 0.0]])   # well inside
    objs = velo_boxes_to_objects(boxes, calib, "Car")
    assert objs[0].truncated == 1.0 and np.array_equal(objs[0].bbox, np.zeros(4))
    assert objs[2].truncated == 0.0
    # by hand: project the 8 corners of box 1 with P2 and clip at u = 0
    sx, sy, sz = np.meshgrid([-2, 2], [-1, 1], [-0.8, 0.8], indexing="ij")
    corners = np.c_[8 + sx.ravel(), 5.5 + sy.ravel(), -0.9 + sz.ravel()]
    rect = calib.velo_to_rect(corners)
    uvw = np.c_[rect, np.ones(8)] @ calib.P2.T
    u, v = uvw[:, 0] / uvw[:, 2], uvw[:, 1] / uvw[:, 2]
    assert u.min() < 0 < u.max()
    clipped = [0, max(v.min(), 0), min(u.max(), 1241), min(v.max(), 374)]
    share = 1 - ((clipped[2] - clipped[0]) * (clipped[3] - clipped[1])
                 / ((u.max() - u.min()) * (v.max() - v.min())))
    assert np.isclose(objs[1].truncated, share, atol=1e-9)
    assert np.allclose(objs[1].bbox, clipped, atol=1e-9)


def test_params_roundtrip():
    rng = np.random.default_rng(2)
    n = 40
    boxes = np.c_[rng.normal(size=(n, 2)) * 20, rng.normal(size=n), rng.uniform(0.5, 6, n),
                  rng.uniform(0.4, 2.5, n), rng.uniform(1, 3, n), rng.uniform(-np.pi, np.pi, n)]
    params = velo_boxes_to_params(boxes)
    assert np.allclose(params[:, 2:4], np.log(boxes[:, 3:5]))
    assert np.allclose(params[:, 4] ** 2 + params[:, 5] ** 2, 1)
    back = params_to_velo_boxes(params, boxes[:, 2], boxes[:, 5])
    assert np.allclose(back[:, :6], boxes[:, :6])
    # heading comes back modulo pi (the 2-yaw encoding), in (-pi/2, pi/2]
    d = wrap_angle(2 * (back[:, 6] - boxes[:, 6]))
    assert np.allclose(d, 0, atol=1e-9) and np.all(np.abs(back[:, 6]) <= np.pi / 2)
    assert np.allclose(params_to_velo_boxes(params[:1], 0.5, 1.5)[0, [2, 5]], [0.5, 1.5])


def test_canonical_boxes_same_footprint():
    boxes = np.array([[1.0, 2, 0, 1.0, 3.0, 1.5, 0.2], [0, 0, 0, 4, 2, 1.5, 1.0]])
    can = canonical_velo_boxes(boxes)
    assert np.allclose(can[0, 3:5], [3.0, 1.0]) and np.isclose(can[0, 6], 0.2 + np.pi / 2)
    assert np.array_equal(can[1], boxes[1])
    a, b = box_corners_bev(boxes[:1])[0], box_corners_bev(can[:1])[0]
    assert np.allclose(np.sort(a, axis=0), np.sort(b, axis=0))


def test_box_corners_bev_by_hand():
    got = box_corners_bev(np.array([[1.0, 2.0, 0.0, 4.0, 2.0, 1.0, np.pi / 2]]))
    assert np.allclose(got[0], [[2, 4], [0, 4], [0, 0], [2, 0]])
    assert np.allclose(box_corners_bev(np.array([[1.0, 2.0, 4.0, 2.0, np.pi / 2]])), got)
    with pytest.raises(ValueError, match="boxes"):
        box_corners_bev(np.zeros((2, 6)))


def test_points_in_boxes_by_hand():
    boxes = np.array([[0.0, 0, 0, 4, 2, 2, 0], [10, 0, 0, 4, 2, 2, np.pi / 2]])
    pts = np.array([[1.9, 0.9, 0.9], [2.1, 0, 0], [0, 0, 1.1],
                    [10.9, 1.9, 0], [11.1, 0, 0], [10, 2.1, 0]])
    want = np.array([[1, 0, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0]], dtype=bool)
    assert np.array_equal(points_in_boxes(pts, boxes), want)
    assert points_in_boxes(pts, np.zeros((0, 7))).shape == (0, 6)


def test_in_camera_fov_by_hand():
    c = Calib.kitti_default()
    boxes = np.array([[10.0, 0, -0.9, 4, 2, 1.6, 0], [-10, 0, -0.9, 4, 2, 1.6, 0],
                      [10, 10, -0.9, 4, 2, 1.6, 0], [10, 8, -0.9, 4, 2, 1.6, 0],
                      [10, -10, -0.9, 4, 2, 1.6, 0]])
    # bottom centres in P2: u ~ 604 + 707 * (-y) / x, so |y| = 10 at x = 10 leaves the image
    assert in_camera_fov(boxes, c).tolist() == [True, False, False, True, False]
    assert in_camera_fov(boxes[:1], c, image_width=600).tolist() == [False]


def test_conversion_bad_input():
    c = Calib.kitti_default()
    with pytest.raises(ValueError, match="boxes"):
        velo_boxes_to_objects(np.zeros((2, 6)), c, "Car")
    with pytest.raises(ValueError, match="types"):
        velo_boxes_to_objects(np.ones((2, 7)), c, ["Car"])
    with pytest.raises(ValueError, match="scores"):
        velo_boxes_to_objects(np.ones((2, 7)), c, "Car", scores=[1.0])
    with pytest.raises(ValueError, match="l and w"):
        velo_boxes_to_params(np.zeros((1, 7)))
    with pytest.raises(ValueError, match="pts"):
        c.velo_to_rect(np.zeros((3, 2)))
    assert objects_to_velo_boxes([], c).shape == (0, 7) and velo_boxes_to_objects(
        np.zeros((0, 7)), c, []) == []
