"""Frame-bootstrap intervals of BEV AP, and evaluate-ap over pooled folders."""

from __future__ import annotations

import json

import pytest

from detector.evaluation import evaluate
from detector.evaluation.ap_bootstrap import bootstrap_ap
from detector.kitti import Calib, write_calib, write_imageset, write_labels
from tests.test_kitti_ap import cars, obj, perfect
from uncertain_objects.cli import main as cli_main


def half_found(n):
    """n frames with one car each; the cars of even frames are detected (score by
    frame), odd frames' cars missed and a false positive far away in their place."""
    gt = cars(n)
    det = perfect(gt)
    dt = [d if i % 2 == 0 else [obj(30.0, 40.0, score=0.9 - 1e-4 * i)] for i, d in
          enumerate(det)]
    return gt, dt


def test_perfect_detections_have_a_point_interval():
    gt = cars(60)
    boot = bootstrap_ap(gt, perfect(gt), None, reps=20, classes=("Car",))
    assert boot["Car"]["moderate"]["ap40"] == [100.0, 100.0]
    assert boot["Car"]["moderate"]["ap40_sd"] == 0.0
    assert boot["frames"] == 60 and boot["reps"] == 20 and boot["level"] == 0.95


def test_interval_holds_the_estimate_and_narrows_as_frames_grow():
    gt, dt = half_found(80)
    point = evaluate(gt, dt, classes=("Car",))["Car"]["moderate"]["ap40"]
    small = bootstrap_ap(gt, dt, None, reps=1000, seed=1, classes=("Car",))
    lo, hi = small["Car"]["moderate"]["ap40"]
    assert lo < point < hi and hi - lo > 5.0  # half the cars missed: a wide interval
    # the same frames four times over: the AP is the same, its spread about half
    big = bootstrap_ap(gt * 4, dt * 4, None, reps=1000, seed=1, classes=("Car",))
    assert evaluate(gt * 4, dt * 4, classes=("Car",))["Car"]["moderate"]["ap40"] == \
        pytest.approx(point, abs=1.0)
    ratio = small["Car"]["moderate"]["ap40_sd"] / big["Car"]["moderate"]["ap40_sd"]
    # the spread of a mean-like statistic falls as 1 / sqrt(frames): sqrt(4) = 2. An sd
    # estimated from R = 1000 redraws has a relative error of about 1 / sqrt(2 R) = 2.2 %,
    # the ratio of two about 3.2 %: 3 of those either side. A bootstrap that redrew a
    # fixed number of frames, or none, gives 1 or no spread.
    assert 2.0 * (1 - 3 * 0.032) < ratio < 2.0 * (1 + 3 * 0.032)
    # seeded: the same redraws give the same interval
    again = bootstrap_ap(gt, dt, None, reps=1000, seed=1, classes=("Car",))
    assert again["Car"]["moderate"] == small["Car"]["moderate"]


def test_bootstrap_refuses_bad_input():
    gt, dt = half_found(4)
    with pytest.raises(ValueError, match="one entry per frame"):
        bootstrap_ap(gt, dt[:3], None, reps=2)
    with pytest.raises(ValueError, match="reps"):
        bootstrap_ap(gt, dt, None, reps=0)
    with pytest.raises(ValueError, match="level"):
        bootstrap_ap(gt, dt, None, reps=2, level=1.0)
    with pytest.raises(ValueError, match="at least one frame"):
        bootstrap_ap([], [], None, reps=2)


def _folder(tmp_path, name, gt, dt):
    root, pred = tmp_path / name, tmp_path / f"{name}_pred"
    for sub in ("label_2", "calib"):
        (root / "training" / sub).mkdir(parents=True)
    pred.mkdir()
    ids = [f"{i:06d}" for i in range(len(gt))]
    calib = Calib.kitti_default()
    for fid, g, d in zip(ids, gt, dt):
        write_labels(root / "training" / "label_2" / f"{fid}.txt", g)
        write_calib(root / "training" / "calib" / f"{fid}.txt", calib)
        write_labels(pred / f"{fid}.txt", d)
    write_imageset(root, "test", ids)
    return root, pred


def test_cli_pools_folders_and_writes_the_interval(tmp_path, capsys):
    gt, dt = half_found(40)
    a = _folder(tmp_path, "a", gt[:20], dt[:20])
    b = _folder(tmp_path, "b", gt[20:], dt[20:])
    out = tmp_path / "ap.json"
    code = cli_main(["evaluate-ap", "--data", str(a[0]), str(b[0]), "--pred", str(a[1]),
                     str(b[1]), "--split", "test", "--bootstrap", "50", "--no-progress",
                     "--json", str(out)])
    assert code == 0
    assert "95 % interval over 50 frame redraws (40 frames)" in capsys.readouterr().out
    data = json.loads(out.read_text())
    want = evaluate(gt, dt)  # the two folders evaluated as one set
    assert data["Car"]["moderate"]["ap40"] == pytest.approx(want["Car"]["moderate"]["ap40"])
    lo, hi = data["bootstrap"]["Car"]["moderate"]["ap40"]
    assert lo <= data["Car"]["moderate"]["ap40"] <= hi and data["bootstrap"]["frames"] == 40
    assert cli_main(["evaluate-ap", "--data", str(a[0]), str(b[0]), "--pred",
                     str(a[1])]) == 2  # one prediction folder for two data folders
