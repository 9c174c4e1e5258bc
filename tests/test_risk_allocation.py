"""Risk allocation over the horizon (sim_harness.risk_allocation)."""

import numpy as np
import pytest

from sim_harness import risk_allocation as ra

TIMES = np.arange(1, 9) * 0.4


@pytest.mark.parametrize("kind", ["uniform", "linear", "std"])
@pytest.mark.parametrize("budget", [1e-12, 0.05, 0.5, 1 - 1e-9])
def test_deltas_add_up_to_the_budget_never_above(kind, budget):
    std = 0.3 + 0.5 * TIMES ** 1.5
    d = ra.allocate(budget, ra.step_weights(TIMES, kind, std))
    assert d.sum() <= budget
    assert d.sum() == pytest.approx(budget, rel=1e-12)
    assert np.all(d >= 0)
    levels = ra.step_levels(budget, TIMES, kind, std)
    assert np.all((levels > 0) & (levels <= 1))
    assert np.allclose(1 - levels, d)


def test_proportional_to_weights_by_hand():
    assert ra.allocate(0.08, [1, 1, 2, 4]).tolist() == pytest.approx([0.01, 0.01, 0.02, 0.04])
    # linear weights at 0.4 .. 1.6 s: deltas in the ratio 1 : 2 : 3 : 4 of a 0.1 budget
    lin = ra.allocate(0.1, ra.step_weights([0.4, 0.8, 1.2, 1.6], "linear"))
    assert lin == pytest.approx([0.01, 0.02, 0.03, 0.04])
    # zero-weight steps get no risk (their hulls are at level 1: a hard constraint)
    assert ra.allocate(0.05, [0.0, 1.0])[0] == 0.0


def test_uniform_matches_a_single_level():
    # a 0.95 check at each of 8 steps spends a budget of 8 * 0.05 = 0.4
    budget = ra.uniform_equivalent_budget(0.95, TIMES.size)
    assert budget == pytest.approx(0.4)
    assert ra.step_levels(budget, TIMES) == pytest.approx(np.full(TIMES.size, 0.95))


def test_chance_constraint_holds_on_a_monte_carlo_plan():
    """Per-step events with P <= delta_k, correlated: the union never exceeds the sum."""
    rng = np.random.default_rng(0)
    deltas = ra.allocate(0.1, ra.step_weights(TIMES, "linear"))
    n = 200_000
    u = rng.uniform(size=(n, 1))  # one shared draw: events strongly correlated
    u = np.concatenate([u, rng.uniform(size=(n, TIMES.size - 1))], axis=1)
    events = u < deltas[None]
    p_any = events.any(axis=1).mean()
    # the union bound: P(any) <= sum delta = 0.1, binomial 4-sigma slack
    assert p_any <= 0.1 + 4 * np.sqrt(0.1 * 0.9 / n)
    assert ra.plan_bound(deltas) == pytest.approx(0.1)


def test_split_over_objects_and_plan_bound():
    d = ra.allocate(0.06, [1.0, 2.0])
    per = ra.split_over_objects(d, 3)
    assert per == pytest.approx([0.02 / 3, 0.04 / 3])
    assert ra.plan_bound(np.tile(per[:, None], (1, 3))) == pytest.approx(0.06)
    assert ra.plan_bound([0.7, 0.7]) == 1.0


@pytest.mark.parametrize("call, match", [
    (lambda: ra.allocate(0.0, [1.0]), "budget"),
    (lambda: ra.allocate(1.0, [1.0]), "budget"),
    (lambda: ra.allocate(0.1, [0.0, 0.0]), "not all zero"),
    (lambda: ra.allocate(0.1, [-1.0, 2.0]), ">= 0"),
    (lambda: ra.allocate(0.1, [np.nan]), "finite"),
    (lambda: ra.step_weights([0.4, 0.4], "uniform"), "increase"),
    (lambda: ra.step_weights([0.0, 0.4], "uniform"), "positive"),
    (lambda: ra.step_weights(TIMES, "cubic"), "uniform, linear, std"),
    (lambda: ra.step_weights(TIMES, "std"), "std"),
    (lambda: ra.split_over_objects([0.1], 0), "n_objects"),
    (lambda: ra.plan_bound([1.5]), r"\[0, 1\]"),
])
def test_bad_input_is_a_clear_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()
