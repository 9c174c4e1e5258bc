"""Which mirror augmentation a detector is deployed with: the bundled default mirrors its
pedestrians, the other weights and checkpoint files none; the options and keywords that
change it, and the harness's detector, which runs without it."""

import argparse
from types import SimpleNamespace

import pytest

pytest.importorskip("torch")

from detector.api import deployed_flip  # noqa: E402
from detector.flip_cli import apply_flip_arguments, expected_flip, requested_flip  # noqa: E402
from detector.inference import InferenceSettings  # noqa: E402
from uncertain_objects.cli_errors import CommandError  # noqa: E402


def _ns(flip, single=False):
    return argparse.Namespace(flip_tta=flip, flip_single_pass=single)


def test_deployed_flip_by_weights_file():
    assert deployed_flip() == ("Pedestrian",) == deployed_flip("l1_dropout")
    for other in ("baseline", "dropout_head", "anch_dropout", "aleatoric_cls"):
        assert deployed_flip(other) == (), other
    assert deployed_flip("l1_dropout", checkpoint="mine.pt") == ()
    assert deployed_flip("runs/x/best.pt") == ()


def test_load_detector_applies_the_deployed_flip_unless_told():
    from detector import load_detector

    assert load_detector(device="cpu").settings.flip_classes == (1,)
    assert load_detector("baseline", device="cpu").settings.flip_classes == ()
    assert load_detector(device="cpu", flip_tta=()).settings.flip_classes == ()
    both = load_detector("baseline", device="cpu", flip_tta=("Cyclist", "Pedestrian"))
    assert both.settings.flip_classes == (2, 1)
    for bad in ("Pedestrian", ("Tram",), ("Car", "pedestrian")):
        with pytest.raises(ValueError, match="flip_tta"):
            load_detector(device="cpu", flip_tta=bad)


def test_flip_options_none_names_and_the_deployed_default():
    assert requested_flip(_ns(None)) is None
    assert expected_flip(_ns(None)) == {"flip_classes": ["Pedestrian"],
                                        "flip_single_pass": False}
    assert expected_flip(_ns(None), "baseline")["flip_classes"] == []
    assert expected_flip(_ns("none"))["flip_classes"] == []
    assert expected_flip(_ns("NONE"), "baseline")["flip_classes"] == []
    assert expected_flip(_ns(" Cyclist , Pedestrian ", True)) == {
        "flip_classes": ["Cyclist", "Pedestrian"], "flip_single_pass": True}
    for bad, match in (((None, True), "needs --flip-tta"), (("none", True), "not none"),
                       ((",", False), "or none"), (("Tram", False), "Tram")):
        with pytest.raises(CommandError, match=match):
            requested_flip(_ns(*bad))


def test_apply_flip_arguments_turns_it_off_keeps_it_or_sets_it():
    det = SimpleNamespace(settings=InferenceSettings(flip_classes=(1,)))
    apply_flip_arguments(det, _ns(None))
    assert det.settings.flip_classes == (1,)
    apply_flip_arguments(det, _ns("none"))
    assert det.settings.flip_classes == () and not det.settings.flip_single_pass
    apply_flip_arguments(det, _ns("Car", True))
    assert det.settings.flip_classes == (0,) and det.settings.flip_single_pass


def test_harness_detector_runs_without_the_mirrored_look():
    from sim_harness.detector_perception import _load

    det = _load(None, 1)
    assert det.config.key == "l1_dropout" and det.settings.flip_classes == ()


def test_report_table_names_the_mirror_augmentation():
    from detector.report.markdown import _ap_table

    ap = {c: {"ap40": 50.0, "ap11": 50.0} for c in ("Car", "Pedestrian", "Cyclist")}
    timing = {"T": {"median_ms": 300.0}, "deterministic": {"median_ms": 200.0}}

    def row(**flip):
        m = {"display_name": "L1 & Dropout", "mode": "batched_head", "T": 15, "ap": ap,
             "timing": timing, **flip}
        return _ap_table({"models": {"l1_dropout": m}})[2]

    assert "| batched_head |" in row()  # an old report without the record
    assert "| batched_head |" in row(flip_classes=[], flip_single_pass=False)
    assert "batched_head + mirror (Pedestrian; same scheme)" in row(flip_classes=["Pedestrian"])
    assert "mirror (Pedestrian, Cyclist; one pass)" in row(
        flip_classes=["Pedestrian", "Cyclist"], flip_single_pass=True)


def test_mirrored_look_on_an_asymmetric_grid_says_how_to_turn_it_off():
    from dataclasses import replace

    import numpy as np

    from detector import load_detector

    det = load_detector(device="cpu")
    spec = replace(det.spec, y_range=(-20.48, 30.72))  # 51.2 m wide, not about y = 0
    pts = np.array([[10.0, 1.0, -1.0, 0.3]] * 8, dtype=np.float32)
    with pytest.raises(ValueError, match=r"symmetric.*flip_tta=\(\)"):
        det.detect(pts, T=1, spec=spec)
    from uncertain_objects import UncertainBoxes

    off = load_detector(device="cpu", flip_tta=())  # the same grid without the mirror: runs
    assert isinstance(off.detect(pts, T=1, spec=spec), UncertainBoxes)
