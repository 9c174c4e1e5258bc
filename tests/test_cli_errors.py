"""The command line's error policy: every expected failure is one line naming the file,
option or value and what to do, with a non-zero exit and no traceback, and it comes
before the expensive work (no detector run, no episode, no partial output).

Each test reproduces one failure a user met; they run ``cli.main`` in-process and fail
at argument parsing or at the first check, so they take seconds.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import pytest

from uncertain_objects import cli, cli_errors

KITTI = Path(__file__).parent / "data" / "kitti" / "training"
CALIB_JSON = Path(__file__).parents[1] / "detector" / "weights" / "l1_dropout.calib.json"


def _one_line_error(capsys, *needles: str) -> str:
    """The stderr of a failed command: one line, no traceback, holding every needle."""
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture
def kitti_root(tmp_path) -> Path:
    """A two-frame KITTI root (split ``val``) built from the test frames."""
    from detector.kitti import write_imageset

    root = tmp_path / "kitti"
    for sub in ("velodyne", "calib", "label_2"):
        (root / "training" / sub).mkdir(parents=True)
        for f in sorted((KITTI / sub).iterdir()):
            os.symlink(f, root / "training" / sub / f.name)
    write_imageset(root, "val", ["000000", "000001"])
    return root


# ------------------------------------------------------------------ output paths

# Each command with the least arguments that reach its --out check.
OUT_COMMANDS = {
    "hull-demo": ["hull-demo"],
    "sim": ["sim"],
    "sim sweep": ["sim", "sweep"],
    "synth": ["synth", "--frames", "1"],
    "detect": ["detect", "--data", "{root}"],
    "train": ["train", "--data", "{root}", "--config", "baseline"],
    "evaluate": ["evaluate", "--data", "{root}"],
}


def _argv(args, root):
    return [a.format(root=root) for a in args]


@pytest.mark.parametrize("name", sorted(OUT_COMMANDS))
def test_out_that_is_a_file_is_refused(name, tmp_path, kitti_root, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x\n")
    code = cli.main(_argv(OUT_COMMANDS[name], kitti_root) + ["--out", str(afile)])
    assert code == 2
    _one_line_error(capsys, "--out", str(afile), "exists and is a file; give a folder")
    assert afile.read_text() == "x\n"


def test_calibrate_out_that_is_a_folder_is_refused_before_the_detector(tmp_path, kitti_root,
                                                                        capsys):
    folder = tmp_path / "existing_dir"
    folder.mkdir()
    code = cli.main(["calibrate", "--data", str(kitti_root), "--out", f"{folder}/"])
    assert code == 2
    _one_line_error(capsys, "--out", "is a folder; give a file name")


def test_evaluate_ap_json_folder_is_refused_before_the_table(tmp_path, kitti_root, capsys):
    folder = tmp_path / "dir"
    folder.mkdir()
    code = cli.main(["evaluate-ap", "--data", str(kitti_root), "--pred", str(folder),
                     "--json", str(folder)])
    assert code == 2
    out = capsys.readouterr()
    assert out.out == ""  # no table printed before the failure
    assert "--json" in out.err and "is a folder; give a file name" in out.err


READONLY_COMMANDS = {
    **OUT_COMMANDS,
    "gridmap": ["gridmap", "--velodyne", str(KITTI / "velodyne" / "000000.bin")],
    "calibrate": ["calibrate", "--data", "{root}"],
}


@pytest.fixture
def readonly_dir(tmp_path, monkeypatch) -> Path:
    """A folder no file can be created in: permissions where they bind (not root);
    for root, whom permissions do not stop, the write probe answers as a read-only
    file system does (EROFS, the failure users met)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    if os.geteuid() != 0:
        ro.chmod(0o555)
        yield ro
        ro.chmod(0o755)
        return

    def refuse(*args, dir=None, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(dir))

    monkeypatch.setattr(cli_errors.tempfile, "TemporaryFile", refuse)
    yield ro


@pytest.mark.parametrize("name", sorted([*READONLY_COMMANDS, "evaluate-ap"]))
def test_readonly_output_is_refused_by_every_command(name, readonly_dir, kitti_root, capsys):
    if name == "evaluate-ap":
        argv = ["evaluate-ap", "--data", str(kitti_root), "--pred", str(kitti_root),
                "--json", str(readonly_dir / "ap.json")]
        option = "--json"
    else:
        target = readonly_dir / ("g.png" if name == "gridmap" else
                                 "c.json" if name == "calibrate" else "out")
        argv = _argv(READONLY_COMMANDS[name], kitti_root) + ["--out", str(target)]
        option = "--out"
    assert cli.main(argv) == 2
    line = _one_line_error(capsys, option, f"cannot write in {readonly_dir}")
    assert "read-only" in line or "ermission" in line
    assert list(readonly_dir.iterdir()) == []


def test_os_errors_from_deep_inside_are_one_line(monkeypatch, capsys):
    def run(_args):
        raise IsADirectoryError(errno.EISDIR, "Is a directory", "some/dir")

    fake = cli.Command(name="fake", help="x", add_arguments=lambda p: None, run=run)
    monkeypatch.setattr(cli, "discover_commands", lambda: {"fake": fake})
    assert cli.main(["fake"]) == 2
    _one_line_error(capsys, "some/dir", "Is a directory", "give a file name")
    with pytest.raises(IsADirectoryError):  # --debug shows the real exception
        cli.main(["--debug", "fake"])


# ------------------------------------------------------------------ option values


@pytest.mark.parametrize("argv, needles", [
    (["sim", "--policy-frequency", "0"], ["--policy-frequency", "integer >= 1, got 0"]),
    (["sim", "--episodes", "0"], ["--episodes", "integer >= 1, got 0"]),
    (["sim", "--duration", "-1"], ["--duration", "must lie in (0, 3600], got -1"]),
    (["sim", "--device", "cuda"], ["--device", "invalid choice: 'cuda'", "'cpu'"]),
    (["hull-demo", "--p", "1.5"], ["--p", "must lie in (0, 1), got 1.5"]),
    (["train", "--data", ".", "--config", "baseline", "--out", "x", "--epochs", "0"],
     ["--epochs", ">= 1"]),
    (["detect", "--data", "no/such/root", "--out", "x"], ["--data", "no such folder"]),
    (["gridmap", "--velodyne", "no/such.bin", "--out", "g.png"], ["--velodyne", "no such file"]),
])
def test_bad_option_values_are_one_line(argv, needles, capsys):
    assert cli.main(argv) == 2
    line = _one_line_error(capsys, *needles)
    assert line.endswith("--help')")  # says where the help is


def test_sim_negative_seed_is_refused_before_any_episode(tmp_path, capsys):
    out = tmp_path / "o"
    assert cli.main(["sim", "--seed", "-1", "--out", str(out)]) == 2
    _one_line_error(capsys, "--seed", "got -1")
    assert not out.exists()  # no journal.jsonl left behind


def test_sim_unreachable_ray_fails_fast(tmp_path, capsys):
    import socket
    import time

    with socket.socket() as s:  # a port that was just free: nothing listens there
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    code = cli.main(["sim", "--backend", "ray", "--ray-address", f"127.0.0.1:{port}",
                     "--out", str(tmp_path / "o")])
    assert code == 2
    _one_line_error(capsys, "--ray-address", "no Ray cluster reachable", "ray start --head")
    # refused at once, not after Ray's own minutes-long connection retries
    assert time.monotonic() - t0 < 60
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("address", ["nohost", "host:port"])
def test_ray_address_without_port_is_named(address):
    with pytest.raises(cli_errors.CommandError, match="expected HOST:PORT"):
        cli_errors.check_tcp_reachable(address, "--ray-address")


def test_detect_flip_tta_names_the_classes(tmp_path, kitti_root, capsys):
    code = cli.main(["detect", "--data", str(kitti_root), "--out", str(tmp_path / "p"),
                     "--device", "cpu", "--flip-tta", "Pedestrian,Tram"])
    assert code == 2
    _one_line_error(capsys, "--flip-tta", "Tram", "Pedestrian, Cyclist")
    assert not (tmp_path / "p").exists()


def test_detect_without_gpu_names_the_option(tmp_path, kitti_root, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("a CUDA device is present, so --device cuda is not a failure here")
    code = cli.main(["detect", "--data", str(kitti_root), "--out", str(tmp_path / "p"),
                     "--device", "cuda"])
    assert code == 2
    _one_line_error(capsys, "no CUDA device", "--device cpu")
    assert not (tmp_path / "p").exists()


# ------------------------------------------------------------------ Ctrl-C


def test_interrupt_says_how_to_resume(monkeypatch, capsys):
    def run(_args):
        raise KeyboardInterrupt

    fake = cli.Command(name="fake", help="x", add_arguments=lambda p: None, run=run,
                       on_interrupt="rerun with --resume")
    plain = cli.Command(name="plain", help="x", add_arguments=lambda p: None, run=run)
    monkeypatch.setattr(cli, "discover_commands", lambda: {"fake": fake, "plain": plain})
    assert cli.main(["fake"]) == 130
    err = capsys.readouterr().err.strip()
    assert err == "uncertain-objects fake: interrupted: rerun with --resume"
    assert cli.main(["plain"]) == 130
    assert capsys.readouterr().err.strip() == "uncertain-objects plain: interrupted"


def test_resumable_commands_say_so_on_interrupt():
    commands = cli.discover_commands()
    for name in ("sim", "synth", "train", "evaluate"):
        assert commands[name].on_interrupt.startswith("rerun with --resume"), name


@pytest.mark.slow
def test_ctrl_c_during_sim_sweep_is_clean_and_resumable(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "sweep"
    # far more episodes than can finish before the signal, however fast the machine
    argv = [sys.executable, "-m", "uncertain_objects", "sim", "sweep", "--hull",
            "median,joint", "--episodes", "2000", "--duration", "4", "--vehicles", "3",
            "--workers", "2", "--no-progress", "--out", str(out)]
    # the child gets Ctrl-C's default handling even where the test runs as a background
    # job of a non-interactive shell, which starts its children with SIGINT ignored
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    journal = out / "journal.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.is_file() and journal.read_text().count("\n") >= 2:
            break
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert "sim: interrupted: rerun with --resume" in err
    lines = journal.read_text().splitlines()
    assert lines and all(json.loads(ln)["key"] for ln in lines)  # every line whole
    assert not (out / "episodes.csv").exists()  # nothing that looks finished


# ------------------------------------------------------------------ late failures


def _bad_calibration(tmp_path, **change) -> Path:
    doc = json.loads(CALIB_JSON.read_text())
    for key, value in change.items():
        if key == "scales":
            doc["pooled"]["scales"] = value
        else:
            doc[key] = value
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    return path


def test_evaluate_rejects_bad_calibration_before_the_detector(tmp_path, kitti_root, capsys):
    bad = _bad_calibration(tmp_path, scales=[1.0, -1.0, 1.0])
    out = tmp_path / "R"
    code = cli.main(["evaluate", "--data", str(kitti_root), "--split", "val",
                     "--calibration", str(bad), "--out", str(out)])
    assert code == 2
    _one_line_error(capsys, "--calibration", "bad.json", "scales must be 3 finite numbers > 0")
    assert not (out / "cache").exists()


def test_detect_checks_every_frame_before_the_first(tmp_path, kitti_root, capsys):
    from detector.kitti import write_imageset

    vel = kitti_root / "training" / "velodyne"
    for sub, ext in (("calib", "txt"), ("label_2", "txt")):
        os.symlink(KITTI / sub / f"000001.{ext}", kitti_root / "training" / sub / f"000002.{ext}")
    (vel / "000002.bin").write_bytes((KITTI / "velodyne" / "000001.bin").read_bytes()[:1000])
    write_imageset(kitti_root, "val", ["000000", "000001", "000002"])
    out = tmp_path / "preds"
    code = cli.main(["detect", "--data", str(kitti_root), "--out", str(out)])
    assert code == 2
    _one_line_error(capsys, "000002.bin", "1000 bytes", "not a multiple of 16", "nothing was run")
    assert not out.exists()  # no predictions for the first two frames


def test_staged_dir_leaves_nothing_on_failure_and_merges_on_success(tmp_path):
    dest = tmp_path / "preds"
    dest.mkdir()
    (dest / "keep.txt").write_text("old")
    with pytest.raises(KeyboardInterrupt), cli_errors.staged_dir(dest) as stage:
        (stage / "000000.txt").write_text("partial")
        raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["preds"]  # no staging left
    assert sorted(p.name for p in dest.iterdir()) == ["keep.txt"]
    with cli_errors.staged_dir(dest) as stage:
        (stage / "sub").mkdir()
        (stage / "sub" / "a.txt").write_text("new")
        (stage / "keep.txt").write_text("new")
    assert (dest / "keep.txt").read_text() == "new" and (dest / "sub" / "a.txt").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["preds"]


def test_atomic_write_replaces_whole_or_not_at_all(tmp_path, monkeypatch):
    path = tmp_path / "a.json"
    cli_errors.atomic_write_text(path, "old")

    def boom(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", str(dst))

    monkeypatch.setattr(cli_errors.os, "replace", boom)
    with pytest.raises(OSError):
        cli_errors.atomic_write_text(path, "new")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]  # the temporary is gone


# ------------------------------------------------------------------ loaded data


@pytest.mark.parametrize("change, needle", [
    ({"scales": [1.0, -1.0, 1.0]}, "scales must be 3 finite numbers > 0"),
    ({"scales": [1.0, 1.0]}, "scales must be 3 finite numbers > 0"),
    ({"scales": [1.0, 0.0, 1.0]}, "scales must be 3 finite numbers > 0"),
    ({"p_levels": [0.5, 1.5]}, "p_levels"),
    ({"p_levels": [0.0]}, "p_levels"),
])
def test_calibrator_load_refuses_impossible_files(tmp_path, change, needle):
    from uncertain_objects import Calibrator

    bad = _bad_calibration(tmp_path, **change)
    with pytest.raises(ValueError, match=needle) as exc:
        Calibrator.load(bad)
    assert str(bad) in str(exc.value)
    Calibrator.load(CALIB_JSON)  # the shipped file still loads


@pytest.mark.parametrize("dims", ["0.00 1.60 3.90", "1.50 -1.60 3.90", "1.50 1.60 0"])
def test_label_sizes_must_be_positive(tmp_path, dims):
    from detector.kitti import read_labels

    path = tmp_path / "l.txt"
    path.write_text(f"Car 0.00 0 0.0 0 0 50 50 {dims} 2.0 1.7 20.0 0.0\n"
                    "DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 "
                    "-1000 -10\n")
    with pytest.raises(ValueError, match=r"l\.txt:1: .*Car must be > 0"):
        read_labels(path)
    path.write_text("DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 "
                    "-1000 -10\n")
    assert [o.type for o in read_labels(path)] == ["DontCare"]  # KITTI's -1 sizes stay


def test_empty_scan_is_an_error(tmp_path, capsys):
    from detector.kitti import read_velodyne

    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="empty velodyne file"):
        read_velodyne(empty)
    assert cli.main(["gridmap", "--velodyne", str(empty), "--out", str(tmp_path / "g.png")]) == 2
    _one_line_error(capsys, "empty.bin", "empty velodyne file")


def test_nan_points_are_refused_alike_by_gridmap_and_detect(tmp_path, kitti_root, capsys):
    import numpy as np

    from detector.dataset import KittiDataset
    from detector.kitti import read_velodyne, write_velodyne

    vel = kitti_root / "training" / "velodyne" / "000000.bin"
    pts = read_velodyne(vel).copy()
    pts[7, 2] = np.nan
    vel.unlink()
    write_velodyne(vel, pts)
    assert cli.main(["gridmap", "--velodyne", str(vel), "--out", str(tmp_path / "g.png")]) == 2
    line = _one_line_error(capsys, "000000.bin", "1 of", "NaN or inf", "first at point 7")
    with pytest.raises(ValueError) as exc:  # what detect, calibrate, evaluate, train read
        KittiDataset(kitti_root, "val")[0]
    assert str(exc.value) in line
    assert not (tmp_path / "g.png").exists()


def test_gridmap_writes_exactly_the_name_given(tmp_path, capsys):
    out = tmp_path / "noext"
    code = cli.main(["gridmap", "--velodyne", str(KITTI / "velodyne" / "000001.bin"),
                     "--calib", str(KITTI / "calib" / "000001.txt"),
                     "--label", str(KITTI / "label_2" / "000001.txt"), "--out", str(out)])
    assert code == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["noext"]
    said = capsys.readouterr().out
    assert f"wrote {out} " in said and "1 boxes; 2 more labelled off the map" in said
    assert cli.main(["gridmap", "--velodyne", str(KITTI / "velodyne" / "000001.bin"),
                     "--out", str(tmp_path / "g.xyz")]) == 2
    _one_line_error(capsys, "--out", "unknown image format 'xyz'")


def test_evaluate_ap_warns_below_41_labels(tmp_path, kitti_root, capsys, caplog):
    pred = tmp_path / "pred"
    pred.mkdir()
    for fid in ("000000", "000001"):
        lines = (KITTI / "label_2" / f"{fid}.txt").read_text().splitlines()
        (pred / f"{fid}.txt").write_text("".join(f"{ln} 0.9\n" for ln in lines
                                                 if not ln.startswith("DontCare")))
    with caplog.at_level("WARNING"):
        assert cli.main(["evaluate-ap", "--data", str(kitti_root), "--pred", str(pred),
                         "--json", str(tmp_path / "ap.json")]) == 0
    assert "Pedestrian: only easy 1, moderate 1, hard 1 counted labels, fewer than the 41 " \
        "recall points of AP40" in caplog.text
    assert json.loads((tmp_path / "ap.json").read_text())["Car"]["easy"].keys() == \
        {"ap11", "ap40"}
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_missing_split_is_named(tmp_path, kitti_root, capsys):
    code = cli.main(["detect", "--data", str(kitti_root), "--split", "nope",
                     "--out", str(tmp_path / "p")])
    assert code == 2
    _one_line_error(capsys, "image set 'nope' not found")


def test_debug_flag_also_after_the_command(tmp_path, kitti_root):
    shutil.rmtree(kitti_root / "training" / "calib")
    with pytest.raises(cli_errors.CommandError, match="missing"):
        cli.main(["detect", "--debug", "--data", str(kitti_root), "--out",
                  str(tmp_path / "p")])


def test_atomic_outputs_get_the_usual_file_mode(tmp_path):
    old = os.umask(0o022)
    try:
        path = cli_errors.atomic_write_text(tmp_path / "r.md", "x")
        plain = tmp_path / "plain.md"
        plain.write_text("x")
        assert path.stat().st_mode & 0o777 == plain.stat().st_mode & 0o777 == 0o644
    finally:
        os.umask(old)


@pytest.mark.parametrize("argv, needles", [
    (["sim", "--forecast", "no/such/fit.json"], ["--forecast", "no file 'no/such/fit.json'"]),
    (["sim", "--hard-horizon", "0"], ["--hard-horizon", "must lie in (0, 60], got 0"]),
    (["sim", "--risk-allocation", "quadratic"], ["--risk-allocation", "invalid choice"]),
    (["sim", "horizon", "--perception", "oracle"], ["sim horizon needs uncertain perception"]),
    (["sim", "horizon", "--p", "0.9,0.95"], ["sim horizon scores one setting"]),
    (["sim", "horizon", "--hull", "median,jiont"], ["--hull must name", "jiont"]),
    (["sim", "horizon", "--fit-episodes", "0"], ["--fit-episodes"]),
    (["sim", "--maneuver-lateral-noise", "-1"], ["--maneuver-lateral-noise"]),
])
def test_sim_forecast_and_horizon_refusals_are_one_line(argv, needles, tmp_path, capsys):
    out = tmp_path / "o"
    assert cli.main(argv + ["--out", str(out)]) == 2
    _one_line_error(capsys, *needles)
    assert not (out / "horizon.json").exists()
