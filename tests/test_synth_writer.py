"""The synthetic KITTI dataset: files readable by detector.kitti, labels enclosing their
points, occlusion and truncation, disjoint splits, determinism per seed, the command."""

from __future__ import annotations

import json

import numpy as np
import pytest

from detector.kitti import (
    Calib,
    frame_path,
    in_camera_fov,
    objects_to_velo_boxes,
    points_in_boxes,
    read_calib,
    read_imageset,
    read_labels,
    read_velodyne,
)
from detector.synth import generate_dataset
from detector.synth.writer import simulate_frame, split_ids, write_frame

SEED = 21
FRAMES = 4


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth") / "ds"
    return generate_dataset(root, FRAMES, SEED, profile="mixed", fast=True, progress=False)


def files(root, i):
    fid = f"{i:06d}"
    return [frame_path(root, k, fid) for k in ("velodyne", "label", "calib")]


def test_layout_is_readable_kitti(dataset):
    for i in range(FRAMES):
        velo, label, calib = files(dataset, i)
        pts = read_velodyne(velo)
        assert pts.shape[1] == 4 and len(pts) > 10000
        assert np.all((pts[:, 3] >= 0) & (pts[:, 3] <= 1))
        objs = read_labels(label)
        assert len(objs) > 0
        assert {o.type for o in objs} <= {"Car", "Van", "Pedestrian", "Cyclist"}
        c = read_calib(calib)
        np.testing.assert_allclose(c.P2, Calib.kitti_default().P2)
    assert (dataset / "synth.json").is_file()


def test_splits_are_disjoint_and_cover_all_frames(dataset):
    sets = {n: read_imageset(dataset, n) for n in ("train", "val", "test")}
    all_ids = sum(sets.values(), [])
    assert sorted(all_ids) == [f"{i:06d}" for i in range(FRAMES)]
    assert len(set(all_ids)) == len(all_ids)
    big = split_ids(1000, 3, (0.7, 0.15, 0.15))
    assert [len(big[k]) for k in ("train", "val", "test")] == [700, 150, 150]
    assert not set(big["train"]) & set(big["val"]) and not set(big["val"]) & set(big["test"])


def test_labels_enclose_the_points_of_their_objects(dataset):
    for i in range(FRAMES):
        scene, result, objects, index = simulate_frame(SEED, i, "mixed", fast=True)
        labels = read_labels(files(dataset, i)[1])
        assert len(labels) == len(objects) == len(index)
        calib = read_calib(files(dataset, i)[2])
        boxes = objects_to_velo_boxes(labels, calib)
        np.testing.assert_allclose(boxes[:, 3:6], scene.boxes[index, 3:6], atol=1e-9)
        # range noise (std <= 3 cm, bias 1 cm) moves returns off the surfaces: 0.15 m
        grown = boxes.copy()
        grown[:, 3:6] += 0.3
        pts = read_velodyne(files(dataset, i)[0])
        np.testing.assert_array_equal(pts, result.points)
        for k, j in enumerate(index):
            own = result.points[result.owner == j]
            if len(own):
                assert points_in_boxes(own, grown[k:k + 1]).mean() == 1.0
            if labels[k].occluded < 3:
                assert len(own) > 0 and points_in_boxes(pts, grown[k:k + 1]).sum() >= len(own)
            else:
                assert len(own) == 0


def test_occlusion_truncation_and_boxes_behave_like_kitti(dataset):
    occ, heights, front, behind, easy = [], [], 0, 0, 0
    for i in range(FRAMES):
        labels = read_labels(files(dataset, i)[1])
        calib = read_calib(files(dataset, i)[2])
        boxes = objects_to_velo_boxes(labels, calib)
        fov = in_camera_fov(boxes, calib)
        for o, f, b in zip(labels, fov, boxes):
            occ.append(o.occluded)
            assert np.hypot(b[0], b[1]) <= 75.0 + 1e-6
            if b[0] < -5:
                behind += 1
                assert o.truncated == pytest.approx(1.0)
            if f and o.truncated < 0.5:
                front += 1
                heights.append(o.height)
                assert 0 <= o.bbox[0] < o.bbox[2] <= 1241 and 0 <= o.bbox[1] < o.bbox[3] <= 374
                easy += o.height >= 40 and o.occluded == 0 and o.truncated <= 0.15
    occ = np.array(occ)
    assert behind > 0 and front > 0 and easy > 0       # labels all around, some easy
    assert {0, 1, 2} <= set(occ.tolist())              # occlusion levels are used
    assert set(occ.tolist()) <= {0, 1, 2, 3}


def test_frames_reproduce_per_seed_and_resume(dataset, tmp_path):
    # a frame written alone equals the same frame of the full dataset
    write_frame(tmp_path / "one", SEED, 2, "mixed", True)
    for a, b in zip(files(tmp_path / "one", 2), files(dataset, 2)):
        assert a.read_bytes() == b.read_bytes()
    # resume fills in a missing frame identically and keeps the others
    root = generate_dataset(tmp_path / "again", 3, SEED, "mixed", fast=True, progress=False)
    saved = [p.read_bytes() for p in files(root, 1)]
    for p in files(root, 1):
        p.unlink()
    stamp = files(root, 0)[0].stat().st_mtime_ns
    generate_dataset(root, 3, SEED, "mixed", fast=True, progress=False, resume=True)
    assert [p.read_bytes() for p in files(root, 1)] == saved
    assert files(root, 0)[0].stat().st_mtime_ns == stamp
    other = generate_dataset(tmp_path / "other", 1, SEED + 1, "mixed", fast=True,
                             progress=False)
    assert files(other, 0)[0].read_bytes() != files(dataset, 0)[0].read_bytes()


def test_parallel_workers_give_the_same_files(dataset, tmp_path):
    root = generate_dataset(tmp_path / "par", FRAMES, SEED, "mixed", fast=True,
                            progress=False, workers=2)
    for i in range(FRAMES):
        for a, b in zip(files(root, i), files(dataset, i)):
            assert a.read_bytes() == b.read_bytes()


def test_command_line(tmp_path, capsys):
    from uncertain_objects.cli import main

    code = main(["synth", "--out", str(tmp_path / "cli"), "--frames", "2", "--seed", "1",
                 "--profile", "highway", "--fast", "--no-progress"])
    assert code == 0
    assert "wrote 2 frames" in capsys.readouterr().out
    assert len(read_imageset(tmp_path / "cli", "train")) + len(
        read_imageset(tmp_path / "cli", "test")) + len(read_imageset(tmp_path / "cli", "val")) == 2
    assert main(["synth", "--out", str(tmp_path / "bad"), "--frames", "0"]) == 2
    assert main(["synth", "--out", str(tmp_path / "dense"), "--frames", "1", "--fast",
                 "--clutter", "dense", "--no-progress"]) == 0
    meta = json.loads((tmp_path / "dense" / "synth.json").read_text())
    assert meta["clutter"] == "dense"
    assert json.loads((tmp_path / "cli" / "synth.json").read_text())["clutter"] == "first"


@pytest.mark.parametrize("kwargs, field", [
    ({"frames": 0}, "frames"), ({"profile": "rural"}, "profile"),
    ({"split_fractions": (0.5, 0.2, 0.2)}, "split_fractions"), ({"seed": -1}, "seed"),
    ({"workers": 0}, "workers"), ({"clutter": "sparse"}, "clutter"),
])
def test_bad_arguments_are_refused(tmp_path, kwargs, field):
    args = {"out": tmp_path / "x", "frames": 1, "seed": 0, "fast": True, "progress": False,
            **kwargs}
    with pytest.raises(ValueError, match=field):
        generate_dataset(**args)


def test_docstring_examples_run():
    import doctest

    import detector.synth as pkg
    from detector.synth import labels, lidar, scenes, writer

    for mod in (pkg, labels, lidar, scenes, writer):
        result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
        assert result.failed == 0, mod.__name__
