"""KITTI BEV AP: hand-built cases with AP derived by hand, and a loop-by-loop reference.

Recall-threshold arithmetic used below (the benchmark's ``get_thresholds``): with N
counted labels and the true positives' scores sorted, the i-th (0-based) score becomes
the k-th threshold (k = number chosen so far) when k/40 <= (i + 1.5)/N, and the last
score always does. For N = 80 that is i = 0, 1, 3, 5, ..., 79: 41 thresholds.
"""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from detector.evaluation import camera_bev_boxes, evaluate, evaluate_folder, format_table
from detector.evaluation.difficulty import MIN_OVERLAP
from detector.kitti import Calib, Object3D, write_calib, write_imageset, write_labels
from uncertain_objects.cli import main as cli_main

DIFFS = ("easy", "moderate", "hard")


def obj(x=0.0, z=10.0, score=None, height=50.0, kind="Car", occ=0, trunc=0.0, ry=0.0,
        dims=(1.5, 2.0, 4.0)):
    """An object on the ground 1.65 m below the camera; bbox height is set directly."""
    return Object3D(kind, trunc, occ, 0.0, [600.0, 150.0, 650.0, 150.0 + height], dims,
                    [x, 1.65, z], ry, score=score)


def row(x, z, **kw):
    return [obj(x, z, **kw)]


def cars(n, z0=5.0, **kw):
    """n frames, one car each, 3 m apart in depth so frames differ."""
    return [row(0.0, z0 + 0.5 * i, **kw) for i in range(n)]


def perfect(gt, base=0.5):
    """One detection per label, the same box, decreasing distinct scores."""
    out, k = [], 0
    for frame in gt:
        dets = []
        for o in frame:
            dets.append(Object3D(o.type, o.truncated, o.occluded, o.alpha, o.bbox,
                                 o.dimensions, o.location, o.rotation_y,
                                 score=base - 1e-4 * k))
            k += 1
        out.append(dets)
    return out


def aps(result, cls="Car"):
    return {d: (result[cls][d]["ap11"], result[cls][d]["ap40"]) for d in DIFFS}


def assert_all(result, ap11, ap40, cls="Car", diffs=DIFFS):
    for d in diffs:
        assert result[cls][d]["ap11"] == pytest.approx(ap11, abs=1e-9), d
        assert result[cls][d]["ap40"] == pytest.approx(ap40, abs=1e-9), d


def test_perfect_predictions_score_100_with_41_or_more_labels():
    gt = cars(80)
    assert_all(evaluate(gt, perfect(gt)), 100.0, 100.0)
    gt = cars(41)  # N = 41: every score is a threshold (k/40 <= (k + 1.5)/41 for k <= 40)
    assert_all(evaluate(gt, perfect(gt)), 100.0, 100.0)


def test_small_set_is_capped_by_the_41_point_sampling():
    # N = 4 perfect: 4 thresholds (all precision 1), samples 4..40 are 0.
    # AP40 = samples 1..3 / 40 = 3/40; AP11 = sample 0 only = 1/11.
    gt = cars(4)
    assert_all(evaluate(gt, perfect(gt)), 100.0 / 11.0, 7.5)


def test_one_false_positive_ranked_first():
    # N = 80; the FP outscores all. At the k-th threshold n true positives
    # (n = 1, 2, 4, ..., 80) and the FP are above it: precision n / (n + 1), rising
    # with n, so the max over higher recalls makes every sample 80/81.
    gt = cars(80)
    dt = perfect(gt)
    dt[3] = dt[3] + [obj(6.0, 30.0, score=0.99)]
    assert_all(evaluate(gt, dt), 8000.0 / 81.0, 8000.0 / 81.0)


def test_half_missed_class():
    # N = 80, every other car detected: 40 TP scores, thresholds at i = 0, 1, 3, ..., 39
    # (k = 0..20), precision 1: AP40 = 20/40, AP11 = samples 0, 4, ..., 20 = 6/11.
    gt = cars(80)
    dt = [d if i % 2 == 0 else [] for i, d in enumerate(perfect(gt))]
    assert_all(evaluate(gt, dt), 600.0 / 11.0, 50.0)


def _with_extra(gt, label_kind, det_kind, n=10, dims=(1.5, 2.0, 4.0)):
    gt, dt = list(gt), perfect(gt)
    for i in range(n):
        gt[i] = gt[i] + [obj(5.0, 20.0, kind=label_kind, dims=dims)]
        dt[i] = dt[i] + [obj(5.0, 20.0, kind=det_kind, score=0.9 + 0.001 * i, dims=dims)]
    return gt, dt


def test_neighbouring_class_is_ignored_not_false_positive():
    # 10 Car detections, ranked first, on Van labels: ignored, AP stays 100.
    assert_all(evaluate(*_with_extra(cars(80), "Van", "Car")), 100.0, 100.0)
    # On Truck labels they are false positives: precision n / (n + 10), envelope 80/90.
    assert_all(evaluate(*_with_extra(cars(80), "Truck", "Car")), 800.0 / 9.0, 800.0 / 9.0)
    # Pedestrian: Person_sitting ignored; Cyclist has no neighbour class.
    ped = (1.7, 0.6, 0.8)
    gt = cars(80, kind="Pedestrian", dims=ped)
    res = evaluate(*_with_extra(gt, "Person_sitting", "Pedestrian", dims=ped))
    assert_all(res, 100.0, 100.0, cls="Pedestrian")
    gt = cars(80, kind="Cyclist", dims=ped)
    res = evaluate(*_with_extra(gt, "Person_sitting", "Cyclist", dims=ped))
    assert_all(res, 800.0 / 9.0, 800.0 / 9.0, cls="Cyclist")


def test_dontcare_suppresses_nothing_in_bev():
    gt = cars(80)
    dt = perfect(gt)
    dt[0] = dt[0] + [obj(6.0, 30.0, score=0.99)]
    gt[0] = gt[0] + [Object3D("DontCare", -1, -1, -10, [590, 140, 660, 210], [-1, -1, -1],
                              [-1000, -1000, -1000], -10)]
    gt[1] = gt[1] + [obj(6.0, 30.0, kind="DontCare")]  # even a DontCare with a real box
    assert_all(evaluate(gt, dt), 8000.0 / 81.0, 8000.0 / 81.0)


def test_difficulty_by_height():
    # 50 easy cars (50 px) and 50 of 30 px: moderate and hard only.
    gt = cars(50) + cars(50, z0=40.0, height=30.0)
    res = evaluate(gt, perfect(gt))
    assert_all(res, 100.0, 100.0)
    # The 30 px cars undetected: easy ignores them (100); moderate and hard find 50
    # of N = 100: thresholds at k/40 <= (i + 1.5)/100, i = 0, 1, 4, 6, ..., 49 (k = 0..20).
    res = evaluate(gt, perfect(gt)[:50] + [[]] * 50)
    assert_all(res, 100.0, 100.0, diffs=("easy",))
    assert_all(res, 600.0 / 11.0, 50.0, diffs=("moderate", "hard"))
    # 50 labels of exactly 40 px are not easy (a label must be taller than 40).
    gt = cars(50, height=40.0)
    res = evaluate(gt, perfect(gt))
    assert_all(res, 0.0, 0.0, diffs=("easy",))
    assert_all(res, 100.0, 100.0, diffs=("moderate", "hard"))


def test_low_detections_are_ignored():
    gt = cars(80)
    dt = perfect(gt)
    dt[5] = dt[5] + [obj(6.0, 30.0, score=0.99, height=20.0)]  # below 25 px: ignored
    assert_all(evaluate(gt, dt), 100.0, 100.0)
    dt = perfect(gt)
    dt[5] = dt[5] + [obj(6.0, 30.0, score=0.99, height=30.0)]  # ignored for easy only
    res = evaluate(gt, dt)
    assert_all(res, 100.0, 100.0, diffs=("easy",))
    assert_all(res, 8000.0 / 81.0, 8000.0 / 81.0, diffs=("moderate", "hard"))
    # A low detection of another class still absorbs a label (the benchmark's rule):
    # the Pedestrian detection, 20 px, outscores the Car detection on the same car,
    # takes the label in the first pass, and the car becomes neither TP nor FN there.
    gt = cars(80)
    dt = perfect(gt)
    dt[0] = [obj(0.0, 5.0, score=0.99, height=20.0, kind="Pedestrian")] + dt[0]
    res = evaluate(gt, dt)
    # First pass: 79 TP scores for N = 80; i = 2k - 1 gives k = 0..39 for i <= 77 and
    # the last score (i = 78) is the 41st threshold. Second pass: the counted Car
    # detection (score 0.5, above every threshold) wins the label over the ignored one,
    # so every threshold has precision 1 and AP = 100.
    assert_all(res, 100.0, 100.0)


def test_occlusion_and_truncation():
    gt = cars(80)
    for i in range(10):
        gt.append(row(5.0, 20.0 + i, occ=2))          # hard only
        gt.append(row(-5.0, 20.0 + i, trunc=0.4))     # hard only
        gt.append(row(8.0, 20.0 + i, occ=3))          # never counted
    dt = perfect(gt)
    assert_all(evaluate(gt, dt), 100.0, 100.0)
    # Without detections on the 30 extra labels: hard has 80 of N = 100 found.
    # k/40 <= (i + 1.5)/100 -> i >= 2.5k - 1.5: i = 0, 1, 4, 6, ..., 79 for k = 0..32
    # (2.5 * 32 - 1.5 = 78.5 -> 79 is also the last): 33 thresholds, precision 1.
    # AP40 = 32/40, AP11 = samples 0, 4, ..., 32 = 9/11.
    res = evaluate(gt, dt[:80] + [[]] * 30)
    assert_all(res, 100.0, 100.0, diffs=("easy", "moderate"))
    assert_all(res, 900.0 / 11.0, 80.0, diffs=("hard",))


@pytest.mark.parametrize("ry", [0.0, np.pi / 2])
def test_bev_overlap_axes_and_class_thresholds(ry):
    # l = 4 along the heading (camera x for ry = 0, -z for ry = pi/2), w = 2 across.
    along = np.array([np.cos(ry), -np.sin(ry)])   # heading in camera (x, z)
    across = np.array([np.sin(ry), np.cos(ry)])
    gt = [row(0.0, 5.0 + 0.5 * i, ry=ry) for i in range(80)]

    def shifted(d):
        return [[obj(o.location[0] + d[0], o.location[2] + d[1], score=0.5 - 1e-4 * k,
                     ry=ry, kind=o.type)] for k, (o,) in enumerate(gt)]

    # 1 m along the length: IoU 3 * 2 / (8 + 8 - 6) = 0.6: no Car match, a Pedestrian one.
    dt = shifted(along * 1.0)
    assert_all(evaluate(gt, dt), 0.0, 0.0)
    relabel = [[Object3D("Pedestrian", o.truncated, o.occluded, o.alpha, o.bbox,
                         o.dimensions, o.location, o.rotation_y, o.score) for o in f]
               for f in (gt + dt)]
    res = evaluate(relabel[:80], relabel[80:], classes=("Pedestrian",))
    assert_all(res, 100.0, 100.0, cls="Pedestrian")
    # 0.25 m across the width: IoU 4 * 1.75 / (16 - 7) = 7/9 > 0.7: a Car match.
    assert_all(evaluate(gt, shifted(across * 0.25)), 100.0, 100.0)


def test_camera_bev_boxes_convention():
    o = obj(x=2.0, z=10.0, ry=0.3, dims=(1.5, 1.8, 4.2))
    np.testing.assert_allclose(camera_bev_boxes([o]),
                               [[10.0, -2.0, 4.2, 1.8, -0.3 - np.pi / 2]])


def test_field_of_view():
    calib = Calib.kitti_default()
    gt = cars(80)
    dt = perfect(gt)
    for i in range(10):
        gt[i] = gt[i] + [obj(0.0, -10.0 - i)]                         # behind the camera
    for i in range(5):
        dt[i] = dt[i] + [obj(40.0, 10.0 + i, score=0.99 - 0.01 * i)]  # right of the image
    assert_all(evaluate(gt, dt, [calib] * 80), 100.0, 100.0)
    # Without the FOV rule: N = 90, 80 found, 5 FPs ranked first: precision n / (n + 5)
    # rises with n, envelope 80/85. Thresholds: i >= 2.25k - 1.5 for k = 0..35 (i <= 77.25
    # -> 78), then the last score (i = 79): 37 thresholds.
    # AP40 = 36/40 * 16/17, AP11 = samples 0, 4, ..., 36 = 10/11 * 16/17.
    res = evaluate(gt, dt)
    assert_all(res, 100 * 10 / 11 * 16 / 17, 100 * 36 / 40 * 16 / 17)


# --- a plain-loop reference of the benchmark's matching, frame by frame -------------

def _ref_flags(frame_gt, frame_dt, cls, d):
    min_h, max_occ, max_tr = (40, 25, 25)[d], (0, 1, 2)[d], (0.15, 0.3, 0.5)[d]
    neighbour = {"car": "van", "pedestrian": "person_sitting"}.get(cls.lower())
    ig = []
    for o in frame_gt:
        name = o.type.lower()
        valid = 1 if name == cls.lower() else (0 if name == neighbour else -1)
        hard = o.occluded > max_occ or o.truncated > max_tr or o.bbox[3] - o.bbox[1] <= min_h
        ig.append(0 if valid == 1 and not hard else (1 if valid == 0 or valid == 1 else -1))
    idt = []
    for o in frame_dt:
        if abs(o.bbox[3] - o.bbox[1]) < min_h:
            idt.append(1)
        else:
            idt.append(0 if o.type.lower() == cls.lower() else -1)
    return ig, idt


def _ref_stats(ov, ig, idt, scores, min_ov, thresh, compute_fp):
    assigned = [False] * len(idt)
    below = [compute_fp and s < thresh for s in scores]
    tp = fp = fn = 0
    tps = []
    for i in range(len(ig)):
        if ig[i] == -1:
            continue
        best, best_j, best_ov, took_ignored = None, -1, 0.0, False
        for j in range(len(idt)):
            if idt[j] == -1 or assigned[j] or below[j]:
                continue
            o = ov[i, j]
            if not compute_fp:
                if o > min_ov and (best is None or scores[j] > best):
                    best, best_j = scores[j], j
            elif o > min_ov and (o > best_ov or took_ignored) and idt[j] == 0:
                best, best_j, best_ov, took_ignored = 1, j, o, False
            elif o > min_ov and best is None and idt[j] == 1:
                best, best_j, took_ignored = 1, j, True
        if best is None:
            fn += ig[i] == 0
        elif ig[i] == 1 or idt[best_j] == 1:
            assigned[best_j] = True
        else:
            tp += 1
            tps.append(scores[best_j])
            assigned[best_j] = True
    if compute_fp:
        fp = sum(1 for j in range(len(idt)) if idt[j] == 0 and not assigned[j] and not below[j])
    return tp, fp, fn, tps


def _reference_ap(gt, dt, cls, d):
    from detector.bev_iou import bev_iou
    frames = []
    for g, t in zip(gt, dt):
        g = [o for o in g if o.type != "DontCare"]
        ov = bev_iou(camera_bev_boxes(g), camera_bev_boxes(t))
        frames.append((ov, *_ref_flags(g, t, cls, d), [o.score for o in t]))
    min_ov = MIN_OVERLAP[cls.lower()]
    n_gt = sum(f[1].count(0) for f in frames)
    scores = sorted((s for f in frames for s in _ref_stats(*f, min_ov, 0.0, False)[3]),
                    reverse=True)
    thresholds, current = [], 0.0
    for i, s in enumerate(scores):
        left = (i + 1) / n_gt
        right = (i + 2) / n_gt if i < len(scores) - 1 else left
        if right - current < current - left and i < len(scores) - 1:
            continue
        thresholds.append(s)
        current += 1 / 40.0
    prec = np.zeros(41)
    for k, th in enumerate(thresholds):
        tp = fp = 0
        for f in frames:
            a, b, _, _ = _ref_stats(*f, min_ov, th, True)
            tp, fp = tp + a, fp + b
        prec[k] = tp / (tp + fp) if tp + fp else 0.0
    prec = np.array([prec[k:].max() for k in range(41)])
    return prec[::4].sum() / 11 * 100, prec[1:].sum() / 40 * 100


def _random_scene(rng, n_frames):
    kinds = ["Car", "Car", "Car", "Van", "Pedestrian", "Person_sitting", "Cyclist", "DontCare"]
    dims = {"Car": (1.5, 1.7, 4.0), "Van": (2.0, 1.9, 5.0), "Pedestrian": (1.7, 0.6, 0.8),
            "Person_sitting": (1.2, 0.6, 0.8), "Cyclist": (1.7, 0.6, 1.8),
            "DontCare": (1.0, 1.0, 1.0)}
    gt, dt = [], []
    for _ in range(n_frames):
        g, t = [], []
        for _ in range(rng.integers(0, 8)):
            kind = kinds[rng.integers(len(kinds))]
            x, z, ry = rng.uniform(-15, 15), rng.uniform(3, 40), rng.uniform(-np.pi, np.pi)
            h = rng.choice([20.0, 30.0, 39.0, 40.0, 60.0, 60.0, 60.0])
            o = obj(x, z, kind=kind, dims=dims[kind], ry=ry, height=h,
                    occ=int(rng.choice([0, 0, 1, 2, 3])),
                    trunc=float(rng.choice([0.0, 0.0, 0.2, 0.4, 0.6])))
            g.append(o)
            if kind != "DontCare" and rng.uniform() < 0.8:
                dkind = kind if rng.uniform() < 0.85 else kinds[rng.integers(7)]
                for _ in range(rng.integers(1, 3)):  # duplicates compete
                    noise = rng.normal(0, [0.08 * dims[kind][2], 0.08 * dims[kind][2], 0.1])
                    t.append(obj(x + noise[0], z + noise[1], kind=dkind, dims=dims[kind],
                                 ry=ry + noise[2], height=h + rng.normal(0, 5),
                                 score=float(np.round(rng.uniform(), 2))))  # ties happen
        for _ in range(rng.integers(0, 3)):  # clutter
            kind = kinds[rng.integers(7)]
            t.append(obj(rng.uniform(-15, 15), rng.uniform(3, 40), kind=kind,
                         dims=dims[kind], height=rng.uniform(15, 80),
                         score=float(rng.uniform())))
        gt.append(g)
        dt.append(t)
    return gt, dt


@pytest.mark.parametrize("small_blocks", [False, True])
def test_matches_plain_loop_reference_on_random_scenes(small_blocks, monkeypatch):
    if small_blocks:  # many IoU chunks and matching blocks, to exercise their seams
        from detector.evaluation import kitti_ap
        monkeypatch.setattr(kitti_ap, "_PAIR_CHUNK", 37)
        monkeypatch.setattr(kitti_ap, "_MAX_WORK", 2000)
    rng = np.random.default_rng(2019)
    gt, dt = _random_scene(rng, 120)
    res = evaluate(gt, dt)
    nonzero = 0
    for cls in ("Car", "Pedestrian", "Cyclist"):
        for d, diff in enumerate(DIFFS):
            ref = _reference_ap(gt, dt, cls, d)
            got = (res[cls][diff]["ap11"], res[cls][diff]["ap40"])
            np.testing.assert_allclose(got, ref, atol=1e-9, err_msg=f"{cls} {diff}")
            nonzero += ref[1] > 0
    assert nonzero >= 8, nonzero


# --- folder, CLI and bad input -------------------------------------------------------

def _write_dataset(root, n=3):
    calib = Calib.kitti_default()
    ids = [f"{i:06d}" for i in range(n)]
    for sub in ("label_2", "calib"):
        (root / "training" / sub).mkdir(parents=True)
    for i, fid in enumerate(ids):
        write_labels(root / "training" / "label_2" / f"{fid}.txt", [obj(0.0, 10.0 + i)])
        write_calib(root / "training" / "calib" / f"{fid}.txt", calib)
    write_imageset(root, "val", ids)
    return ids


def test_evaluate_folder_and_cli(tmp_path, caplog, capsys):
    root, pred = tmp_path / "kitti", tmp_path / "pred"
    ids = _write_dataset(root)
    pred.mkdir()
    write_labels(pred / f"{ids[0]}.txt", [obj(0.0, 10.0, score=0.9)])  # others missing
    with caplog.at_level(logging.WARNING):
        res = evaluate_folder(root, pred, split="val")
    assert "2 of 3 frames have no prediction file" in caplog.text
    # N = 3, 1 found: one threshold of precision 1 -> AP11 = 1/11, AP40 = 0.
    assert_all(res, 100.0 / 11.0, 0.0)
    out = tmp_path / "ap.json"
    code = cli_main(["evaluate-ap", "--data", str(root), "--pred", str(pred), "--json",
                     str(out)])
    assert code == 0
    table = capsys.readouterr().out
    assert "Car" in table and "AP40 mod" in table
    data = json.loads(out.read_text())
    assert list(data) == ["Car", "Pedestrian", "Cyclist"]
    assert all(list(v) == list(DIFFS) for v in data.values())
    assert all(set(e) == {"ap11", "ap40"} for v in data.values() for e in v.values())
    assert data["Car"]["easy"]["ap11"] == pytest.approx(100.0 / 11.0)
    assert cli_main(["evaluate-ap", "--data", str(root), "--pred", str(tmp_path / "no")]) == 2


def test_format_table_rows():
    gt = cars(41)
    text = format_table(evaluate(gt, perfect(gt), classes=("Car",)))
    assert text.splitlines()[2].split() == ["Car"] + ["100.00"] * 6


def test_empty_inputs():
    res = evaluate([], [])
    assert_all(res, 0.0, 0.0)
    res = evaluate([[], []], [[], []])
    assert_all(res, 0.0, 0.0, cls="Cyclist")
    gt = cars(50)
    assert_all(evaluate(gt, [[] for _ in gt]), 0.0, 0.0)  # all missed
    assert_all(evaluate([[] for _ in gt], perfect(gt)), 0.0, 0.0)  # all false


def test_bad_input():
    gt = cars(2)
    with pytest.raises(ValueError, match="one entry per frame"):
        evaluate(gt, gt[:1])
    with pytest.raises(ValueError, match="unknown class 'Bus'"):
        evaluate(gt, perfect(gt), classes=("Bus",))
    with pytest.raises(ValueError, match=r"detections\[0\]\[0\].*no score"):
        evaluate(gt, gt)
    with pytest.raises(ValueError, match="calibs"):
        evaluate(gt, perfect(gt), [Calib.kitti_default()])


def test_real_fixture_frames(tmp_path):
    """The two real KITTI frames, their labels returned as predictions."""
    import shutil
    from pathlib import Path

    from detector.kitti import read_labels
    src = Path(__file__).parent / "data" / "kitti"
    root, pred = tmp_path / "kitti", tmp_path / "pred"
    for sub in ("label_2", "calib"):
        shutil.copytree(src / "training" / sub, root / "training" / sub)
    write_imageset(root, "val", ["000000", "000001"])
    pred.mkdir()
    for fid in ("000000", "000001"):
        labels = read_labels(root / "training" / "label_2" / f"{fid}.txt")
        write_labels(pred / f"{fid}.txt", [
            Object3D(o.type, o.truncated, o.occluded, o.alpha, o.bbox, o.dimensions,
                     o.location, o.rotation_y, score=0.9) for o in labels
            if o.type != "DontCare"])
    res = evaluate_folder(root, pred, split="val")
    # The pedestrian of frame 0 (165 px, visible) is the only counted object: N = 1,
    # one threshold of precision 1 -> AP11 = 1/11, AP40 = 0. The car of frame 1 is
    # 21.6 px high (ignored at every level), the cyclist's occlusion is 3 (ignored).
    assert_all(res, 100.0 / 11.0, 0.0, cls="Pedestrian")
    assert_all(res, 0.0, 0.0, cls="Car")
    assert_all(res, 0.0, 0.0, cls="Cyclist")
