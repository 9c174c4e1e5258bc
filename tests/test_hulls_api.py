"""Hull objects, method dispatch and bad input."""

import numpy as np
import pytest
import shapely
from catalogue import CATALOGUE

from uncertain_objects.boxes import UncertainBox
from uncertain_objects.hull import Hull, HullMethod, confidence_hull, confidence_hulls


def test_hull_by_hand():
    h = Hull(np.array([[0, 0], [2, 0], [2, 1], [0, 1.0]]), p=0.9, method="joint")
    assert h.area == 2.0
    assert isinstance(h.polygon, shapely.Polygon) and h.polygon.area == 2.0
    assert h.contains(np.array([1.0, 0.5])) is True
    assert h.contains(np.array([2.0, 1.0])) is True  # boundary
    assert h.contains(np.array([2.0 + 1e-6, 0.5])) is False
    pts = np.array([[[0.5, 0.5], [3.0, 0.5]]])
    np.testing.assert_array_equal(h.contains(pts), [[True, False]])
    fps = np.array([[[0, 0], [1, 0], [1, 1], [0, 1.0]], [[0, 0], [3, 0], [3, 1], [0, 1.0]]])
    np.testing.assert_array_equal(h.contains(fps), [True, False])
    with pytest.raises(ValueError):
        h.vertices[0, 0] = 1.0
    with pytest.raises(AttributeError):
        h.p = 0.5


def test_hull_validation():
    with pytest.raises(ValueError, match="counter-clockwise"):
        Hull(np.array([[0, 0], [0, 1], [2, 1], [2, 0.0]]), p=0.9, method="joint")
    with pytest.raises(ValueError, match="vertices"):
        Hull(np.array([[0, 0], [1, 0.0]]), p=0.9, method="joint")
    with pytest.raises(ValueError, match="vertices must be finite"):
        Hull(np.array([[0, 0], [1, 0], [np.nan, 1.0]]), p=0.9, method="joint")
    with pytest.raises(ValueError, match="p must lie"):
        Hull(np.array([[0, 0], [1, 0], [0, 1.0]]), p=1.0, method="joint")


def test_method_enum_lists_valid():
    box = CATALOGUE["from_pose_car"]
    with pytest.raises(ValueError, match="'joint', 'paper', 'sampled'.*'jiont'"):
        confidence_hull(box, 0.9, method="jiont")
    assert HullMethod.parse("paper") is HullMethod.PAPER
    assert confidence_hull(box, 0.9, method=HullMethod.JOINT).method == "joint"


@pytest.mark.parametrize("p", [0.0, 1.0, -0.1, 1.5, float("nan"), "high"])
def test_p_outside_unit_interval(p):
    with pytest.raises(ValueError, match="p must") as exc:
        confidence_hull(CATALOGUE["from_pose_car"], p)
    assert repr(p) in str(exc.value)


def test_bad_options_and_boxes():
    box = CATALOGUE["from_pose_car"]
    with pytest.raises(ValueError, match="n_samples.*joint"):
        confidence_hull(box, 0.9, n_samples=10)
    with pytest.raises(ValueError, match="n_directions"):
        confidence_hull(box, 0.9, n_directions=30)
    with pytest.raises(ValueError, match="box must"):
        confidence_hull(np.zeros(6), 0.9)
    with pytest.raises(ValueError, match="boxes must"):
        confidence_hulls("boxes", 0.9)


@pytest.mark.parametrize("method", ["joint", "paper", "sampled", "median"])
def test_every_method_gives_valid_hulls(method):
    boxes = [CATALOGUE["from_pose_car"], CATALOGUE["huge_variance"],
             UncertainBox.from_pose(0, 0, 0, 4, 2)]
    for h in confidence_hulls(boxes, 0.9, method=method):
        assert h.method == method and h.p == 0.9
        assert h.polygon.is_valid and h.area == pytest.approx(h.polygon.area)
        assert shapely.is_ccw(h.polygon.exterior)
