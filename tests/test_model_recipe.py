"""The small-object recipe's model pieces: target rules with ignored labels, hard
negatives, jittered RoIs, the fine window, per-class regression and the warm start
from a first-recipe checkpoint."""

import math

import numpy as np
import pytest
import torch

from detector.model.anchors import anchor_classes, make_anchors
from detector.model.detector import GridGeometry, TwoStageDetector
from detector.model.roi_pool import rotated_window
from detector.model.targets import (
    TargetRule,
    assign_anchors,
    assign_rois,
    jitter_boxes,
    sample_rois,
)

PED = torch.tensor([[5.0, 0.0, 0.8, 0.6, 0.0]])


def test_ignored_labels_are_neither_positive_nor_negative():
    anchors = make_anchors(16, 16, 0.0, -5.12, 0.64)
    acls = anchor_classes().repeat(256)
    free, _ = assign_anchors(anchors, acls, torch.zeros(0, 5), torch.zeros(0, dtype=torch.long))
    assert (free == 0).all()
    lab, _ = assign_anchors(anchors, acls, torch.zeros(0, 5), torch.zeros(0, dtype=torch.long),
                            ignored=PED)
    # the pedestrian anchors on the ignored label, and no anchor far from it, are ignored
    near = torch.hypot(anchors[:, 0] - 5.0, anchors[:, 1]) < 0.5
    assert (lab[near & (acls == 1)] == -1).all()
    assert (lab[torch.hypot(anchors[:, 0] - 5.0, anchors[:, 1]) > 4.0] == 0).all()
    rois = torch.tensor([[5.05, 0.0, 0.8, 0.6, 0.0], [9.0, 3.0, 0.8, 0.6, 0.0]])
    cls, _ = assign_rois(rois, torch.zeros(0, 5), torch.zeros(0, dtype=torch.long),
                         ignored=PED)
    assert cls.tolist() == [-1, 3]


def test_roi_rule_iou_only_against_the_legacy_radius():
    # 0.25 m along the pedestrian's length: IoU (0.55 * 0.6) / (2 * 0.48 - 0.33) = 0.52;
    # 0.3 m: 0.45, below the new rule's 0.5 but within the legacy radius (0.3 m)
    rois = torch.tensor([[5.25, 0.0, 0.8, 0.6, 0.0], [5.3, 0.0, 0.8, 0.6, 0.0]])
    new, _ = assign_rois(rois, PED, torch.tensor([1]))
    old, _ = assign_rois(rois, PED, torch.tensor([1]), TargetRule.legacy())
    assert new.tolist() == [1, -1]
    assert old.tolist() == [1, 1]
    with pytest.raises(ValueError, match="roi_bg_iou"):
        TargetRule(roi_fg_iou=(0.5, 0.5, 0.5), roi_bg_iou=0.6)


def test_hard_negatives_are_the_highest_scored_background():
    cls = torch.tensor([0] + [3] * 99)
    scores = torch.arange(100, dtype=torch.float32)
    keep = sample_rois(cls, torch.Generator().manual_seed(0), bg_ratio=3, min_bg=40,
                       scores=scores, hard_share=0.5)
    assert len(keep) == 41 and len(set(keep.tolist())) == 41
    assert set(range(80, 100)) <= set(keep.tolist())  # the 20 hard ones
    rand = sample_rois(cls, torch.Generator().manual_seed(0), bg_ratio=3, min_bg=40)
    assert len(rand) == 41


def test_jitter_stays_within_its_bounds():
    boxes = torch.tensor([[10.0, 2.0, 4.0, 2.0, 0.5], [3.0, -1.0, 0.8, 0.6, -1.0]])
    j = jitter_boxes(boxes, 200, torch.Generator().manual_seed(1)).view(200, 2, 5)
    c, s = math.cos(0.5), math.sin(0.5)
    d = j[:, 0, :2] - boxes[0, :2]
    along, across = d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c
    assert along.abs().max() <= 0.4 + 1e-5 and across.abs().max() <= 0.2 + 1e-5
    assert along.abs().max() > 0.3  # the range is used, not only its middle
    ratio = j[:, :, 2:4] / boxes[:, 2:4]
    assert ratio.min() >= 0.9 - 1e-6 and ratio.max() <= 1.1 + 1e-6
    assert (j[:, :, 4] - boxes[:, 4]).abs().max() <= 0.15 + 1e-6
    assert jitter_boxes(boxes, 0).shape == (0, 5)


@pytest.mark.parametrize("length", [0.8, 4.0])
def test_fine_window_has_a_fixed_size_and_follows_the_heading(length):
    cell = 0.16
    h = w = 100
    xs = (torch.arange(h) + 0.5) * cell
    ys = -8.0 + (torch.arange(w) + 0.5) * cell
    grid = torch.stack([xs[:, None].expand(h, w), ys[None, :].expand(h, w)])
    roi = torch.tensor([[8.0, 0.0, length, 0.6, math.pi / 2]])
    out = rotated_window(grid, roi, 0.0, -8.0, cell, size=20, side=3.2)[0]
    u = (torch.arange(20) + 0.5) / 20 - 0.5
    # heading along +y: rows run along y, columns along -x; the window is 3.2 m whatever
    # the RoI's size
    np.testing.assert_allclose(out[1].numpy(), (u[:, None] * 3.2).expand(20, 20).numpy(),
                               atol=1e-4)
    np.testing.assert_allclose(out[0].numpy(), (8.0 - u[None, :] * 3.2).expand(20, 20).numpy(),
                               atol=1e-4)
    with pytest.raises(ValueError, match="side"):
        rotated_window(grid, roi, 0.0, -8.0, cell, side=0.0)


def test_per_class_regression_picks_the_class_rows():
    torch.manual_seed(0)
    m = TwoStageDetector("l1_dropout", 5, width=16, num_rois=10, fine=12,
                         per_class_reg=True).eval()
    grid = torch.rand(1, 5, 64, 64)
    props, out = m(grid, GridGeometry(0.0, -5.12, 0.16))
    assert out.per_class and out.reg.shape == (props[0].shape[0], 3, 6)
    cls = torch.arange(props[0].shape[0]) % 3
    reg, var = out.for_class(cls)
    for r in range(len(cls)):
        assert torch.equal(reg[r], out.reg[r, cls[r]])
        assert torch.equal(var[r], out.reg_logvar[r, cls[r]])
    with pytest.raises(ValueError, match="fine branch"):
        m.pool_rois(torch.zeros(1, 16, 16, 16), props, GridGeometry(0.0, -5.12, 0.16))
    with pytest.raises(ValueError, match="fine"):
        TwoStageDetector("baseline", 5, fine=2)


def test_warm_start_from_a_first_recipe_checkpoint_reproduces_it(tmp_path):
    from detector.checkpoint import save_checkpoint
    from detector.gridmap import GridSpec
    from detector.train import _load_init

    torch.manual_seed(3)
    old = TwoStageDetector("l1_dropout", 5, width=16, num_rois=10).eval()
    save_checkpoint(tmp_path / "old.pt", old, GridSpec().to_dict())
    new = TwoStageDetector("l1_dropout", 5, width=16, num_rois=10, fine=12,
                           per_class_reg=True).eval()
    left = _load_init(new, tmp_path / "old.pt")
    assert left == sorted(k for k in new.state_dict() if k.startswith("head.fine"))
    grid = torch.rand(1, 5, 64, 64, generator=torch.Generator().manual_seed(4))
    geo = GridGeometry(0.0, -5.12, 0.16)
    (p_old,), o_old = old(grid, geo)
    (p_new,), o_new = new(grid, geo)
    assert torch.equal(p_old, p_new)
    torch.testing.assert_close(o_new.cls_logits, o_old.cls_logits)
    for c in range(3):
        torch.testing.assert_close(o_new.reg[:, c], o_old.reg)
        torch.testing.assert_close(o_new.reg_logvar[:, c], o_old.reg_logvar)


def test_recipes_by_name():
    from detector.recipe import get_recipe
    from detector.train import TrainSettings

    assert get_recipe("first").rule == TargetRule.legacy()
    assert get_recipe("first").model_kwargs() == {"fine": 0, "per_class_reg": False}
    small = get_recipe("small_objects")
    assert small.min_points >= 3 and small.rule.roi_fg_radius is None
    with pytest.raises(ValueError, match="recipe"):
        get_recipe("nope")
    with pytest.raises(ValueError, match="recipe"):
        TrainSettings(data="d", out="o", recipe="nope")


CYC = torch.tensor([[5.0, 0.0, 1.76, 0.6, 0.0]])


def test_nested_share_by_hand():
    from detector.model.targets import nested_share

    rois = torch.tensor([[5.3, 0.0, 0.8, 0.6, 0.0],        # wholly inside
                         [5.0, 0.0, 0.8, 0.6, math.pi / 2],  # across: 0.6 x 0.6 of 0.48
                         [5.88, 0.0, 0.8, 0.6, 0.0],       # half out along the length
                         [5.0, 0.6, 0.8, 0.6, 0.0]])       # touching the side
    share = nested_share(rois, CYC.expand(4, 5))
    torch.testing.assert_close(share, torch.tensor([1.0, 0.75, 0.5, 0.0]), atol=1e-5,
                               rtol=0)
    assert nested_share(rois[:0], CYC[:0]).shape == (0,)


def test_nested_rois_take_their_objects_class_only_with_the_nested_rule():
    nested = TargetRule(nested_ioa=0.8)
    # pedestrian-sized RoIs on a cyclist: IoU 0.45, ignored by the default rule
    rois = torch.tensor([[5.3, 0.0, 0.8, 0.6, 0.0], [5.0, 0.0, 0.8, 0.6, math.pi / 2],
                         [8.0, 0.0, 0.8, 0.6, 0.0]])
    cls, _ = assign_rois(rois, CYC, torch.tensor([2]))
    assert cls.tolist() == [-1, -1, 3]
    cls, reg = assign_rois(rois, CYC, torch.tensor([2]), nested)
    assert cls.tolist() == [2, -1, 3]  # across (0.75 < 0.8) stays ignored
    from detector.model.box_coding import encode

    torch.testing.assert_close(reg[0], encode(CYC, rois[:1])[0])
    # and a cyclist-sized RoI around a pedestrian becomes a pedestrian
    cls, _ = assign_rois(torch.tensor([[5.2, 0.0, 1.76, 0.6, 0.0]]), PED, torch.tensor([1]),
                         nested)
    assert cls.tolist() == [1]
    # a RoI below roi_bg_iou stays background however nested (a pole in a car's shadow)
    tiny = torch.tensor([[5.0, 0.0, 0.3, 0.3, 0.0]])
    assert assign_rois(tiny, CYC, torch.tensor([2]), nested)[0].tolist() == [3]
    with pytest.raises(ValueError, match="nested_ioa"):
        TargetRule(nested_ioa=1.5)


def test_the_nested_recipe_differs_from_the_default_only_in_its_additions():
    from dataclasses import asdict

    from detector.recipe import Recipe, get_recipe

    small, nested = get_recipe("small_objects"), get_recipe("small_objects_nested")
    assert nested.model_kwargs() == small.model_kwargs()  # fine-tunes the shipped net
    a, b = asdict(small), asdict(nested)
    assert {k for k in a if a[k] != b[k]} == {"name", "rule", "clutter_crops"}
    assert small.clutter_crops == 0 and small.rule.nested_ioa is None
    assert 0 < nested.clutter_crops < 1 and nested.rule.nested_ioa == 0.8
    with pytest.raises(ValueError, match="clutter_crops"):
        Recipe("bad", clutter_crops=1.5)
