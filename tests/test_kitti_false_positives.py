"""Confident false positives on a labelled frame: score, view, range, labels, DontCare."""

from pathlib import Path

import numpy as np
import pytest

from detector.evaluation.false_positives import confident_false_positives, found_labels
from detector.kitti import read_calib, read_labels

ROOT = Path(__file__).parent / "data" / "kitti" / "training"


def _frame(fid):
    return read_labels(ROOT / "label_2" / f"{fid}.txt"), read_calib(ROOT / "calib" / f"{fid}.txt")


def test_each_rule_of_a_confident_false_positive():
    objs, calib = _frame("000000")  # one pedestrian at about (8.7, -1.8) m
    ped = [o for o in objs if o.type == "Pedestrian"]
    boxes = np.array([[20.0, 0.0, 0.8, 0.6, 0.0],    # empty road ahead: a false positive
                      [20.0, 0.0, 0.8, 0.6, 0.0],    # the same, not confident
                      [-10.0, 0.0, 0.8, 0.6, 0.0],   # behind the camera
                      [45.0, 0.0, 0.8, 0.6, 0.0],    # beyond 40 m
                      [8.7, -1.5, 0.8, 0.6, 0.0]])   # next to the labelled pedestrian
    scores = np.array([0.6, 0.4, 0.9, 0.9, 0.9])
    fp = confident_false_positives(boxes, scores, objs, calib)
    assert fp.tolist() == [True, False, False, False, False]
    assert not confident_false_positives(boxes, scores, objs, calib, max_range=10.0)[0]
    # without its label, the pedestrian-side detection counts
    assert confident_false_positives(boxes[4:], scores[4:], [], calib).tolist() == [True]
    assert len(ped) == 1
    with pytest.raises(ValueError, match="length"):
        confident_false_positives(boxes, scores[:2], objs, calib)


def test_dontcare_regions_do_not_count():
    objs, calib = _frame("000001")  # DontCare boxes around columns 504-591, rows 170-190
    care = [o for o in objs if o.type == "DontCare"]
    # a detection whose centre (placed 0.75 m above the ground) projects into the first:
    # searched on a 0.1 m lattice of ground positions
    gx, gy = np.meshgrid(np.arange(30, 150, 0.1), np.arange(-10, 10, 0.1), indexing="ij")
    cand = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, -1.73 + 0.75)])
    uv = calib.velo_to_image(cand)
    l, t, r, b = care[0].bbox
    k = np.where((uv[:, 0] > l + 2) & (uv[:, 0] < r - 2) & (uv[:, 1] > t + 2)
                 & (uv[:, 1] < b - 2))[0][0]
    x, y = cand[k, :2]
    box = np.array([[x, y, 0.8, 0.6, 0.0]])
    assert np.hypot(x, y) > 40  # the DontCare boxes of this frame lie far out
    assert not confident_false_positives(box, [0.9], objs, calib, max_range=200.0)[0]
    rest = [o for o in objs if o.type != "DontCare"]
    assert confident_false_positives(box, [0.9], rest, calib, max_range=200.0)[0]


def test_found_labels_reports_the_best_overlap_of_the_class():
    objs, calib = _frame("000000")
    from detector.kitti_boxes import objects_to_velo_boxes

    lab = objects_to_velo_boxes([o for o in objs if o.type == "Pedestrian"], calib)[0]
    exact = lab[[0, 1, 3, 4, 6]]
    rows = found_labels(np.stack([exact, exact]), [0.7, 0.9], ["Cyclist", "Pedestrian"], objs,
                        calib)
    ped = [r for r in rows if r["type"] == "Pedestrian"][0]
    assert ped["found"] and ped["best_iou"] == pytest.approx(1.0) and ped["score"] == 0.9
    none = found_labels(exact[None], [0.9], ["Cyclist"], objs, calib)
    assert not [r for r in none if r["type"] == "Pedestrian"][0]["found"]
