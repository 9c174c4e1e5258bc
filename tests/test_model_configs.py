"""Registry, dropout wrapper, and one training step for every configuration."""

import pytest
import torch

from detector.model import REGISTRY, GridBatch, GridGeometry, MCMode, TwoStageDetector, get_config
from detector.model.dropout import MCDropout, mc_dropout_active, set_mc_dropout
from detector.model.objective import compute_losses

torch.set_num_threads(1)

KEYS = ("baseline", "dropout_head", "conv_dropout", "dropout_fully", "anch_dropout",
        "aleatoric_l1", "aleatoric_l2", "l1_dropout", "aleatoric_cls", "aleatoric_cls_rpn")
GEO = GridGeometry(0.0, -5.12, 0.16)


def _batch(seed=0):
    g = torch.Generator().manual_seed(seed)
    grid = torch.rand(2, 5, 64, 64, generator=g) * 0.1
    grid[0, :, 15:40, 27:37] = 1.0  # a car-sized blob at x ~ 4.4 m, y ~ 0
    boxes = [torch.tensor([[4.4, 0.0, 4.0, 1.6, 0.0], [8.0, -3.0, 0.8, 0.6, 0.5]]),
             torch.zeros(0, 5)]
    labels = [torch.tensor([0, 1]), torch.zeros(0, dtype=torch.long)]
    return GridBatch(grid, boxes, labels, GEO)


def test_registry_has_the_papers_ten():
    assert tuple(REGISTRY) == KEYS
    names = {c.display_name for c in REGISTRY.values()}
    assert {"Baseline", "Dropout Head", "Conv. Dropout", "Dropout Fully", "Anch. Dropout",
            "Aleatoric L1", "Aleatoric L2", "L1 & Dropout", "Aleatoric Cls.",
            "Aleatoric Cls. + RPN Cls."} == names
    assert get_config("anch_dropout").weights == "dropout_head"
    assert get_config("conv_dropout").default_mode is MCMode.FULL_PASSES
    assert get_config("dropout_head").default_mode is MCMode.BATCHED_HEAD
    assert get_config("l1_dropout").default_mode is MCMode.BATCHED_HEAD
    assert get_config("anch_dropout").default_mode is MCMode.ANCHORWISE
    assert not get_config("aleatoric_l1").has_dropout


def test_unknown_config_and_mode_list_the_choices():
    with pytest.raises(ValueError, match="baseline, dropout_head"):
        get_config("dropuot_head")
    with pytest.raises(ValueError, match="anchorwise"):
        MCMode.parse("anchor")


def test_dropout_sites_follow_the_config():
    def ps(key):
        m = TwoStageDetector(key, 5, width=16)
        return {n: mod.p for n, mod in m.named_modules() if isinstance(mod, MCDropout)}

    head = ps("dropout_head")
    assert [n for n, p in head.items() if p > 0] == ["head.drop_in"]
    conv = ps("conv_dropout")
    assert all(p > 0 for n, p in conv.items() if n.startswith("head."))
    assert all(p == 0 for n, p in conv.items() if not n.startswith("head."))
    assert all(p == 0.2 for p in ps("dropout_fully").values())
    assert all(p == 0 for p in ps("baseline").values())


def test_mc_dropout_stays_active_in_eval_only_when_switched_on():
    d = MCDropout(0.5).eval()
    x = torch.ones(1000)
    assert torch.equal(d(x), x)
    set_mc_dropout(d, True)
    torch.manual_seed(0)
    y = d(x)
    kept = (y > 0).float().mean().item()
    assert abs(kept - 0.5) < 3 * (0.25 / 1000) ** 0.5  # 3 standard errors
    assert torch.allclose(y[y > 0], torch.full_like(y[y > 0], 2.0))
    assert mc_dropout_active(d)
    with pytest.raises(ValueError, match="p must be"):
        MCDropout(1.0)


@pytest.mark.parametrize("key", KEYS)
def test_each_config_runs_a_training_step(key):
    torch.manual_seed(0)
    model = TwoStageDetector(key, 5, width=16).train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    before = [p.detach().clone() for p in model.parameters()]
    terms = compute_losses(model, _batch(), generator=torch.Generator().manual_seed(0))
    assert all(torch.isfinite(torch.tensor(v)) for v in terms.as_floats().values())
    opt.zero_grad()
    terms.total.backward()
    cfg = get_config(key)
    if cfg.aleatoric_regression:
        assert model.head.reg_logvar.weight.grad.abs().sum() > 0
    if cfg.cls_noise_head:
        assert model.head.cls_logvar.weight.grad.abs().sum() > 0
    if cfg.cls_noise_rpn:
        assert model.rpn.out.weight.grad.abs().sum() > 0
    opt.step()
    changed = sum(not torch.equal(a, b) for a, b in zip(before, model.parameters()))
    assert changed > 0.9 * len(before)


def test_baseline_overfits_one_batch():
    torch.manual_seed(1)
    model = TwoStageDetector("baseline", 5, width=16).train()
    opt = torch.optim.Adam(model.parameters(), lr=2e-3)
    batch = _batch()
    gen = torch.Generator().manual_seed(0)
    losses = []
    for _ in range(25):
        terms = compute_losses(model, batch, generator=gen)
        opt.zero_grad()
        terms.total.backward()
        opt.step()
        losses.append(terms.total.item())
    assert sum(losses[-5:]) / 5 < 0.5 * sum(losses[:3]) / 3
