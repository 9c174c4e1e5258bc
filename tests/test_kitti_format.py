"""KITTI readers and writers on the two real fixture frames, and bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from detector.dataset import KittiDataset
from detector.kitti import (
    Calib,
    Object3D,
    read_calib,
    read_imageset,
    read_labels,
    read_velodyne,
    write_calib,
    write_imageset,
    write_labels,
    write_velodyne,
)

DATA = Path(__file__).parent / "data" / "kitti"
TRAIN = DATA / "training"
FRAMES = ["000000", "000001"]


def _same_objects(a: list[Object3D], b: list[Object3D]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert (x.type, x.truncated, x.occluded, x.alpha, x.rotation_y, x.score) == (
            y.type, y.truncated, y.occluded, y.alpha, y.rotation_y, y.score)
        for f in ("bbox", "dimensions", "location"):
            assert np.array_equal(getattr(x, f), getattr(y, f))


def test_velodyne_fixture_sizes():
    for fid, n in (("000000", 1846144 // 16), ("000001", 1924288 // 16)):
        pts = read_velodyne(TRAIN / "velodyne" / f"{fid}.bin")
        assert pts.shape == (n, 4) and pts.dtype == np.float32
        # HDL-64E: reflectance in [0, 1], ranges within ~120 m, sensor 1.73 m up
        assert pts[:, 3].min() >= 0 and pts[:, 3].max() <= 1
        assert np.linalg.norm(pts[:, :2], axis=1).max() < 130
        assert np.median(pts[:, 2]) < 0


def test_label_fields_by_hand():
    objs = read_labels(TRAIN / "label_2" / "000000.txt")
    assert len(objs) == 1
    o = objs[0]
    assert o.type == "Pedestrian" and o.truncated == 0.0 and o.occluded == 0
    assert o.alpha == -0.20 and o.rotation_y == 0.01 and o.score is None
    assert o.bbox.tolist() == [712.40, 143.00, 810.73, 307.92]
    assert o.dimensions.tolist() == [1.89, 0.48, 1.20]
    assert o.location.tolist() == [1.84, 1.47, 8.41]
    types = [o.type for o in read_labels(TRAIN / "label_2" / "000001.txt")]
    assert types == ["Truck", "Car", "Cyclist"] + ["DontCare"] * 4


def test_calib_values_by_hand():
    c = read_calib(TRAIN / "calib" / "000000.txt")
    assert c.P2[0, 0] == 7.070493e02 and c.P2[0, 3] == 4.575831e01 and c.P2[2, 3] == 4.981016e-03
    assert c.R0_rect[1, 2] == -4.037671e-03
    assert c.Tr_velo_to_cam[2, 3] == -3.321029e-01 and c.Tr_imu_to_velo[0, 3] == -8.086759e-01
    d = Calib.kitti_default()
    for name in ("P0", "P1", "P2", "P3", "R0_rect", "Tr_velo_to_cam", "Tr_imu_to_velo"):
        assert np.array_equal(getattr(c, name), getattr(d, name)), name


@pytest.mark.parametrize("fid", FRAMES)
def test_roundtrips_exact(tmp_path, fid):
    pts = read_velodyne(TRAIN / "velodyne" / f"{fid}.bin")
    write_velodyne(tmp_path / "v.bin", pts)
    assert (tmp_path / "v.bin").read_bytes() == (TRAIN / "velodyne" / f"{fid}.bin").read_bytes()
    objs = read_labels(TRAIN / "label_2" / f"{fid}.txt")
    write_labels(tmp_path / "l.txt", objs)
    _same_objects(read_labels(tmp_path / "l.txt"), objs)
    write_labels(tmp_path / "l2.txt", objs, precision=2)
    _same_objects(read_labels(tmp_path / "l2.txt"), objs)
    calib = read_calib(TRAIN / "calib" / f"{fid}.txt")
    write_calib(tmp_path / "c.txt", calib)
    back = read_calib(tmp_path / "c.txt")
    for name in ("P0", "P1", "P2", "P3", "R0_rect", "Tr_velo_to_cam", "Tr_imu_to_velo"):
        assert np.array_equal(getattr(back, name), getattr(calib, name)), name


def test_label_roundtrip_arbitrary_floats_and_scores(tmp_path):
    rng = np.random.default_rng(3)
    objs = [Object3D(type="Car", truncated=rng.random(), occluded=int(rng.integers(4)),
                     alpha=rng.uniform(-3, 3), bbox=rng.uniform(0, 1000, 4),
                     dimensions=rng.uniform(1, 5, 3), location=rng.normal(size=3) * 20,
                     rotation_y=rng.uniform(-3, 3), score=s)
            for s in (None, 0.123456789012345, -7.5)]
    write_labels(tmp_path / "p.txt", objs)
    lines = (tmp_path / "p.txt").read_text().splitlines()
    assert [len(line.split()) for line in lines] == [15, 16, 16]
    _same_objects(read_labels(tmp_path / "p.txt"), objs)


def test_imageset_roundtrip(tmp_path):
    write_imageset(tmp_path, "val", ["000003", "000001"])
    assert (tmp_path / "ImageSets" / "val.txt").read_text() == "000003\n000001\n"
    assert read_imageset(tmp_path, "val") == ["000003", "000001"]
    with pytest.raises(FileNotFoundError, match="train"):
        read_imageset(tmp_path, "train")
    with pytest.raises(ValueError, match="ids"):
        write_imageset(tmp_path, "bad", ["a b"])


def test_bad_velodyne_size(tmp_path):
    p = tmp_path / "bad.bin"
    p.write_bytes(np.zeros(10, dtype=np.float32).tobytes())  # 40 bytes
    with pytest.raises(ValueError, match=r"bad\.bin.*40 bytes.*multiple of 16"):
        read_velodyne(p)
    with pytest.raises(ValueError, match="points"):
        write_velodyne(tmp_path / "x.bin", np.zeros((3, 3)))


def test_bad_label_lines(tmp_path):
    good = (TRAIN / "label_2" / "000001.txt").read_text().splitlines()
    p = tmp_path / "l.txt"
    p.write_text("\n".join(good[:2] + [good[2].rsplit(" ", 1)[0]]) + "\n")
    with pytest.raises(ValueError, match=r"l\.txt:3: .*15 fields.*got 14"):
        read_labels(p)
    p.write_text(good[0] + "\n" + good[1].replace("1.67", "abc") + "\n")
    with pytest.raises(ValueError, match=r"l\.txt:2: non-numeric"):
        read_labels(p)
    p.write_text(good[0].replace("69.44", "nan") + "\n")
    with pytest.raises(ValueError, match=r"l\.txt:1: .*location"):
        read_labels(p)


def test_bad_calib(tmp_path):
    lines = (TRAIN / "calib" / "000000.txt").read_text().splitlines()
    p = tmp_path / "c.txt"
    p.write_text("\n".join(line for line in lines if not line.startswith("R0_rect")))
    with pytest.raises(ValueError, match=r"c\.txt: .*lacks matrix R0_rect"):
        read_calib(p)
    short = [line.rsplit(" ", 1)[0] if line.startswith("P2") else line for line in lines]
    p.write_text("\n".join(short))
    with pytest.raises(ValueError, match=r"c\.txt:3: P2 needs 12 values, got 11"):
        read_calib(p)
    with pytest.raises(ValueError, match="R0_rect"):
        Calib(**{**{k: np.eye(3, 4) for k in ("P0", "P1", "P2", "P3", "Tr_velo_to_cam",
                                               "Tr_imu_to_velo")}, "R0_rect": np.eye(4)})


def test_dataset(tmp_path):
    root = tmp_path / "kitti"
    for sub in ("velodyne", "label_2", "calib"):
        (root / "training" / sub).mkdir(parents=True)
        for fid in FRAMES:
            ext = ".bin" if sub == "velodyne" else ".txt"
            src = TRAIN / sub / f"{fid}{ext}"
            if sub == "label_2" and fid == "000001":
                continue  # an unlabelled frame, as in a test split
            (root / "training" / sub / f"{fid}{ext}").write_bytes(src.read_bytes())
    write_imageset(root, "train", FRAMES)
    ds = KittiDataset(root, "train")
    assert len(ds) == 2 and ds.ids == FRAMES
    f0, f1 = ds[0], ds[1]
    assert f0.frame_id == "000000" and f0.points.shape == (115384, 4)
    assert [o.type for o in f0.objects] == ["Pedestrian"] and f1.objects == []
    assert ds.has_labels(0) and not ds.has_labels(1)
    assert np.array_equal(f1.calib.P2, read_calib(TRAIN / "calib" / "000001.txt").P2)
    assert [f.frame_id for f in ds] == FRAMES
    boxes, names = f0.velo_boxes()
    assert boxes.shape == (1, 7) and names == ["Pedestrian"]
    assert f0.velo_boxes(types=["Car"])[0].shape == (0, 7) and f1.velo_boxes()[1] == []
    with pytest.raises(IndexError):
        ds[2]
    with pytest.raises(FileNotFoundError, match="val"):
        KittiDataset(root, "val")
    with pytest.raises(FileNotFoundError, match="root"):
        KittiDataset(tmp_path / "nowhere")
    write_imageset(root, "broken", ["000009"])
    with pytest.raises(FileNotFoundError, match="000009"):
        KittiDataset(root, "broken")[0]


def test_dataset_rejects_nonfinite_points(tmp_path):
    root = tmp_path / "k"
    pts = read_velodyne(TRAIN / "velodyne" / "000000.bin").copy()
    pts[[5, 17], 0] = np.nan
    pts[9, 3] = np.inf
    write_velodyne(root / "training" / "velodyne" / "000000.bin", pts)
    (root / "training" / "calib").mkdir(parents=True)
    (root / "training" / "calib" / "000000.txt").write_bytes(
        (TRAIN / "calib" / "000000.txt").read_bytes())
    write_imageset(root, "test", ["000000"])
    # a corrupt scan is an error in every reader alike (detect, gridmap, train, ...)
    with pytest.raises(ValueError, match=r"000000\.bin: 3 of \d+ points hold NaN or inf "
                       r"\(first at point 5\)"):
        KittiDataset(root, "test")[0]
