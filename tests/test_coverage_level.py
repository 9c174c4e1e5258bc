"""coverage_level: the smallest joint level holding a footprint."""

import numpy as np
import pytest
from catalogue import CATALOGUE, CATALOGUE_NAMES

from uncertain_objects.boxes import UncertainBox, UncertainBoxes
from uncertain_objects.coverage import coverage_level
from uncertain_objects.hull import confidence_hull
from uncertain_objects.sampling import sample_footprints


@pytest.mark.parametrize("name", [n for n in CATALOGUE_NAMES if n != "zero_variance"])
def test_level_is_the_boundary(name):
    box = CATALOGUE[name]
    fp = sample_footprints(box, 3, rng=8)
    for corners in fp:
        q = coverage_level(box, corners)
        assert 0.0 < q < 1.0
        assert confidence_hull(box, q).contains(corners)
        below = 1 - (1 - q) * (1 + 1e-4)  # a slightly lower level no longer holds it
        assert not confidence_hull(box, below).contains(corners)


def test_scores_give_the_joint_coverage():
    # P(score <= p) is the joint hull's coverage at p, which is >= p
    box = CATALOGUE["from_pose_car"]
    n = 400
    fp = sample_footprints(box, n, rng=9)
    scores = coverage_level(UncertainBoxes.from_list([box] * n), fp)
    hull_cov = confidence_hull(box, 0.9).contains(fp)
    np.testing.assert_array_equal(scores <= 0.9, hull_cov)
    assert np.mean(scores <= 0.5) >= 0.5 - 3 * np.sqrt(0.25 / n)


def test_degenerate_ends():
    box = CATALOGUE["zero_variance"]
    assert coverage_level(box, box.corners()) == 0.0
    far = UncertainBox.from_pose(100.0, 0.0, 0.0, 4.0, 2.0).corners()
    assert coverage_level(CATALOGUE["from_pose_car"], far) == 1.0


def test_batch_matches_single_and_bad_input():
    boxes = [CATALOGUE[n] for n in ["from_pose_car", "correlated_xy", "heading_holds_origin"]]
    corners = np.stack([sample_footprints(b, 1, rng=i)[0] for i, b in enumerate(boxes)])
    batch = coverage_level(UncertainBoxes.from_list(boxes), corners)
    single = [coverage_level(b, c) for b, c in zip(boxes, corners)]
    np.testing.assert_allclose(batch, single, rtol=1e-12)
    with pytest.raises(ValueError, match="true_corners"):
        coverage_level(boxes[0], np.zeros((3, 2)))
    with pytest.raises(ValueError, match="true_corners must be finite"):
        coverage_level(boxes[0], np.full((4, 2), np.nan))
    with pytest.raises(ValueError, match="box must"):
        coverage_level("box", np.zeros((4, 2)))
