"""Box encoding/decoding, anchors, assignment and rotated RoI pooling on hand examples."""

import math

import numpy as np
import pytest
import torch

from detector.model.anchors import NUM_ANCHORS, aligned_iou, make_anchors, nearest_bev
from detector.model.box_coding import (
    canonical_boxes,
    decode,
    decode_jacobian,
    encode,
    params_to_boxes,
)
from detector.model.roi_pool import rotated_roi_pool
from detector.model.targets import assign_anchors, assign_rois

torch.set_num_threads(1)
PROP = torch.tensor([[10.0, 5.0, 4.0, 2.0, math.pi / 2]], dtype=torch.float64)


def test_decode_hand_example():
    t = torch.tensor([[0.1, 0.2, math.log(1.1), math.log(0.9), math.sin(0.2), math.cos(0.2)]],
                     dtype=torch.float64)
    y = decode(t, PROP)[0].numpy()
    d = math.sqrt(20.0)
    # heading +y: tx moves along +y, ty along -x
    expect = [10 - 0.2 * d, 5 + 0.1 * d, math.log(4.4), math.log(1.8),
              -math.sin(0.2), -math.cos(0.2)]
    np.testing.assert_allclose(y, expect, atol=1e-12)


def test_decode_covariance_hand_example():
    a = decode_jacobian(PROP)[0].numpy()
    s_rel = np.diag([0.01, 0.04, 0.1, 0.2, 0.3, 0.4])
    s = a @ s_rel @ a.T
    # d^2 = 20; the proposal's length axis is sensor +y, so var x = 20 * 0.04
    # the angle block is R(2 ta) = R(pi) = -I: sin and cos variances unchanged
    np.testing.assert_allclose(np.diag(s), [0.8, 0.2, 0.1, 0.2, 0.3, 0.4], atol=1e-12)


def test_encode_inverts_decode():
    g = torch.Generator().manual_seed(0)
    refs = torch.cat([torch.rand(50, 2, generator=g) * 20, 0.5 + torch.rand(50, 2, generator=g)
                      * 4, (torch.rand(50, 1, generator=g) - 0.5) * 6], 1).double()
    boxes = canonical_boxes(refs + torch.randn(50, 5, generator=g).double() * 0.3
                            * torch.tensor([1, 1, 0.1, 0.1, 1]).double())
    y = decode(encode(boxes, refs), refs)
    back = params_to_boxes(y)
    np.testing.assert_allclose(back[:, :4].numpy(), boxes[:, :4].numpy(), atol=1e-9)
    dyaw = torch.remainder(back[:, 4] - boxes[:, 4] + math.pi / 2, math.pi) - math.pi / 2
    assert dyaw.abs().max() < 1e-9


def test_canonical_boxes_swaps_and_wraps():
    b = torch.tensor([[0, 0, 1.0, 3.0, 0.2], [0, 0, 3.0, 1.0, 2.0]])
    c = canonical_boxes(b)
    np.testing.assert_allclose(c[0].numpy(), [0, 0, 3.0, 1.0, 0.2 - math.pi / 2], atol=1e-6)
    np.testing.assert_allclose(c[1].numpy(), [0, 0, 3.0, 1.0, 2.0 - math.pi], atol=1e-6)


def test_anchor_layout():
    a = make_anchors(2, 3, 0.0, -1.0, 0.64)
    assert a.shape == (2 * 3 * NUM_ANCHORS, 5)
    # second feature column, first row, the pedestrian anchor at 90 degrees
    k = (0 * 3 + 1) * NUM_ANCHORS + 3
    np.testing.assert_allclose(a[k].numpy(), [0.32, -1 + 0.96, 0.8, 0.6, math.pi / 2],
                               atol=1e-6)


def test_nearest_bev_and_aligned_iou():
    b = torch.tensor([[0.0, 0.0, 4.0, 2.0, 0.0], [0.0, 0.0, 4.0, 2.0, 1.4]])
    nb = nearest_bev(b)
    np.testing.assert_allclose(nb.numpy(), [[-2, -1, 2, 1], [-1, -2, 1, 2]])
    assert aligned_iou(nb, nb)[0, 1].item() == pytest.approx(4 / 12)


def test_assignment_marks_the_best_anchor():
    anchors = make_anchors(8, 8, 0.0, -2.56, 0.64)
    cls = torch.arange(3).repeat_interleave(2).repeat(64)
    gt = torch.tensor([[2.5, 0.0, 3.9, 1.6, 0.05]])
    labels, reg = assign_anchors(anchors, cls, gt, torch.tensor([0]))
    pos = torch.nonzero(labels == 1).flatten()
    assert len(pos) >= 1 and (cls[pos] == 0).all()
    assert (anchors[pos, 4] == 0).all()
    back = params_to_boxes(decode(reg[pos], anchors[pos]))
    np.testing.assert_allclose(back[:, :2].numpy(), [[2.5, 0.0]] * len(pos), atol=1e-5)
    rc, _ = assign_rois(torch.tensor([[2.5, 0.1, 3.9, 1.6, 0.0], [9.0, 9.0, 1, 1, 0]]), gt,
                        torch.tensor([0]))
    assert rc.tolist() == [0, 3]


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2])
def test_rotated_roi_pool_samples_a_linear_field_exactly(yaw):
    step, hf, wf = 0.5, 20, 20
    x0, y0 = 0.0, -5.0
    xs = x0 + (torch.arange(hf) + 0.5) * step
    ys = y0 + (torch.arange(wf) + 0.5) * step
    feats = torch.stack([xs[:, None].expand(hf, wf), ys[None, :].expand(hf, wf)])
    roi = torch.tensor([[5.0, 0.0, 2.0, 1.0, yaw]])
    out = rotated_roi_pool(feats, roi, x0, y0, step, size=4, scale=1.0, margin=0.0)[0]
    u = (torch.arange(4) + 0.5) / 4 - 0.5
    along, across = u * 2.0, u * 1.0  # sample offsets along the length / width
    if yaw == 0.0:
        ex, ey = 5.0 + along[:, None].expand(4, 4), across[None, :].expand(4, 4)
    else:
        ex, ey = 5.0 - across[None, :].expand(4, 4), along[:, None].expand(4, 4)
    np.testing.assert_allclose(out[0].numpy(), ex.numpy(), atol=1e-5)
    np.testing.assert_allclose(out[1].numpy(), ey.numpy(), atol=1e-5)
