"""Copy-paste augmentation: point counts, the object bank, where pasted objects land."""

import numpy as np

from detector.paste import ObjectBank, box_point_counts, paste_objects


def _ground(rng, n=20000, z=-1.73):
    return np.column_stack([rng.uniform(0, 40, n), rng.uniform(-20, 20, n),
                            rng.normal(z, 0.01, n), rng.uniform(0, 1, n)]).astype(np.float32)


def _pedestrian(rng, x, y, bottom, n=60):
    pts = np.column_stack([rng.uniform(x - 0.3, x + 0.3, n), rng.uniform(y - 0.2, y + 0.2, n),
                           rng.uniform(bottom + 0.2, bottom + 1.7, n), np.full(n, 0.5)])
    box = np.array([x, y, bottom + 0.9, 0.8, 0.6, 1.8, 0.3])
    return pts.astype(np.float32), box


def test_point_counts_leave_out_ground_returns():
    rng = np.random.default_rng(0)
    ped, box = _pedestrian(rng, 10.0, 2.0, -1.73)
    ground = _ground(rng)
    pts = np.concatenate([ground, ped])
    n = box_point_counts(pts, np.stack([box, box + [0, 15, 0, 0, 0, 0, 0]]))
    assert n.tolist() == [60, 0]  # the ground under both boxes does not count
    assert box_point_counts(pts, np.zeros((0, 7))).shape == (0,)


def test_paste_keeps_range_lands_on_the_ground_and_clears_the_footprint():
    rng = np.random.default_rng(1)
    src = _ground(rng, z=-1.73)
    ped, box = _pedestrian(rng, 15.0, 0.0, -1.73)
    bank = ObjectBank(min_points=10)
    pts = np.concatenate([src, ped])
    bank.add_frame(pts, box[None], np.array([1]), box_point_counts(pts, box[None]))
    assert len(bank) == 1
    # the target frame's ground is 0.4 m higher; a car sits in front of the sensor
    target = _ground(rng, z=-1.33)
    car = np.array([[8.0, 0.0, -0.6, 4.0, 1.8, 1.5, 0.0]])
    out_pts, boxes, labels = paste_objects(target, car, np.array([0]), bank, 3,
                                           np.random.default_rng(2))
    assert len(boxes) == 4 and labels.tolist() == [0, 1, 1, 1]
    for b in boxes[1:]:
        assert abs(np.hypot(b[0], b[1]) - 15.0) < 1e-9  # turned about the sensor only
        assert abs(np.arctan2(b[1], b[0])) <= np.pi / 4 + 1e-9
        assert abs((b[2] - b[5] / 2) - (-1.33)) < 0.05  # bottom on the target's ground
        assert np.hypot(b[0] - 8.0, b[1]) > 2.5  # clear of the car
        assert box_point_counts(out_pts, b[None])[0] == 60
    # the target's ground returns are all kept (it has nothing else there); each pasted
    # object brings the returns of its source box (its 60 and the ground at its feet)
    from detector.kitti_boxes import points_in_boxes

    n_src = int(points_in_boxes(pts[:, :3], box[None]).sum())
    assert n_src > 60
    assert len(out_pts) == len(target) + 3 * n_src
    np.testing.assert_array_equal(out_pts[:len(target)], target)


def test_paste_refuses_cluttered_or_unsupported_places():
    rng = np.random.default_rng(3)
    bank = ObjectBank(min_points=10)
    ped, box = _pedestrian(rng, 15.0, 0.0, -1.73)
    bank.add_frame(ped, box[None], np.array([1]), np.array([60]))
    # a wall of returns everywhere at 15 m: every placement is inside clutter
    ang = rng.uniform(-np.pi / 2, np.pi / 2, 20000)
    wall = np.column_stack([15 * np.cos(ang), 15 * np.sin(ang), rng.uniform(-1.7, 0.5, 20000),
                            np.full(20000, 0.3)]).astype(np.float32)
    pts, boxes, _ = paste_objects(np.concatenate([_ground(rng), wall]), np.zeros((0, 7)),
                                  np.zeros(0, np.int64), bank, 4, np.random.default_rng(4))
    assert len(boxes) == 0
    # no returns at all: no ground to stand on
    pts, boxes, _ = paste_objects(np.zeros((0, 4), np.float32), np.zeros((0, 7)),
                                  np.zeros(0, np.int64), bank, 4, np.random.default_rng(4))
    assert len(boxes) == 0 and len(pts) == 0
    empty = ObjectBank()
    assert empty.draw(np.random.default_rng(0)) is None
