"""Risk allocation over the planning horizon: per-step hull levels from one plan budget.

The chance constraint (docs/design.md, "risk allocation"): a plan is accepted when

    P(the plan collides at some check step)  <=  budget.

Checking the ego against a hull of level ``1 - delta_k`` at step ``k`` proves
``P(collision at step k) <= delta_k`` (a free hull leaves at most the hull's miss
probability), and Boole's inequality gives

    P(collision at some step)  <=  sum_k P(collision at step k)  <=  sum_k delta_k.

So any per-step miss probabilities with ``sum_k delta_k <= budget`` make the hard
per-step checks imply the plan's chance constraint; with ``J`` objects the same union
bound splits ``delta_k`` over them (:func:`split_over_objects`). A single level ``p``
at every one of ``K`` steps is the special case ``delta_k = 1 - p`` with budget
``K (1 - p)``; weighting lets far steps, whose predictions are wide, take a larger
share, so their hulls need not carry the margin that near steps need.

Everything here is pure numpy on arrays of check times [s].
"""

from __future__ import annotations

import numpy as np

WEIGHTINGS = ("uniform", "linear", "std")


def allocate(budget: float, weights) -> np.ndarray:
    """Per-step miss probabilities ``delta_k = budget * w_k / sum(w)``.

    Parameters
    ----------
    budget : the plan's total miss probability, in (0, 1).
    weights : (K,) non-negative step weights, at least one positive.

    Returns
    -------
    (K,) deltas summing to ``budget`` (up to rounding, never above it: the last step
    takes what the others leave).

    Examples
    --------
    >>> allocate(0.05, [1, 1, 2, 4]).tolist()
    [0.00625, 0.00625, 0.0125, 0.025]
    """
    if not (0.0 < budget < 1.0):
        raise ValueError(f"budget must lie in (0, 1), got {budget!r}")
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 1 or w.size == 0:
        raise ValueError(f"weights must be a non-empty (K,) array, got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
        raise ValueError(f"weights must be finite, >= 0 and not all zero, got {w!r}")
    delta = budget * w / w.sum()
    # keep the sum at or below the budget despite rounding
    excess = delta.sum() - budget
    if excess > 0:
        k = int(np.argmax(delta))
        delta[k] = max(delta[k] - excess, 0.0)
    return delta


def step_weights(times, kind: str = "uniform", std=None) -> np.ndarray:
    """Step weights for :func:`allocate`.

    Parameters
    ----------
    times : (K,) check times [s], positive and increasing.
    kind : ``uniform`` (every step alike), ``linear`` (proportional to the time ahead:
        far steps take more of the budget) or ``std`` (proportional to the predicted
        position std at each step, given as ``std``).
    std : (K,) position std per step [m], for ``kind="std"``.
    """
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or t.size == 0 or np.any(~np.isfinite(t)) or np.any(t <= 0):
        raise ValueError(f"times must be a non-empty (K,) array of positive times, got {t!r}")
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"times must increase, got {t!r}")
    if kind == "uniform":
        return np.ones_like(t)
    if kind == "linear":
        return t.copy()
    if kind == "std":
        if std is None:
            raise ValueError("kind='std' needs the per-step std")
        s = np.asarray(std, dtype=np.float64)
        if s.shape != t.shape or np.any(~np.isfinite(s)) or np.any(s < 0):
            raise ValueError(f"std must be {t.shape} finite and >= 0, got {s!r}")
        return s.copy()
    raise ValueError(f"kind must be one of {', '.join(WEIGHTINGS)}; got {kind!r}")


def step_levels(budget: float, times, kind: str = "uniform", std=None) -> np.ndarray:
    """Per-step hull levels ``p_k = 1 - delta_k`` whose miss probabilities add to ``budget``.

    Examples
    --------
    >>> step_levels(0.08, [0.4, 0.8, 1.2, 1.6]).round(3).tolist()
    [0.98, 0.98, 0.98, 0.98]
    """
    return 1.0 - allocate(budget, step_weights(times, kind, std))


def split_over_objects(deltas, n_objects: int) -> np.ndarray:
    """Each object's miss probability per step, ``delta_k / J`` (Boole over the objects).

    Parameters
    ----------
    deltas : (K,) per-step miss probabilities. n_objects : J >= 1.

    Returns
    -------
    (K,) per-object, per-step miss probability.
    """
    if isinstance(n_objects, bool) or int(n_objects) != n_objects or n_objects < 1:
        raise ValueError(f"n_objects must be an integer >= 1, got {n_objects!r}")
    d = np.asarray(deltas, dtype=np.float64)
    return d / int(n_objects)


def plan_bound(step_miss) -> float:
    """The union bound on a plan's collision probability from per-step bounds, capped at 1.

    Parameters
    ----------
    step_miss : (K,) or (K, J) per-step (per-object) collision-probability bounds.
    """
    m = np.asarray(step_miss, dtype=np.float64)
    if np.any(~np.isfinite(m)) or np.any(m < 0) or np.any(m > 1):
        raise ValueError(f"step_miss must lie in [0, 1], got {m!r}")
    return float(min(1.0, m.sum()))


def uniform_equivalent_budget(p: float, n_steps: int) -> float:
    """The budget a single level ``p`` at ``n_steps`` steps spends: ``n_steps (1 - p)``."""
    if not (0.0 < p < 1.0):
        raise ValueError(f"p must lie in (0, 1), got {p!r}")
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps!r}")
    return float(n_steps * (1.0 - p))


def horizon_levels(p: float, check_dt: float, n_checks: int, kind: str = "uniform"
                   ) -> np.ndarray:
    """The planner's hull level at each check time ``0, dt, ..., J dt`` (J + 1,).

    The budget is what a single level ``p`` at the J check steps spends,
    ``J (1 - p)`` (:func:`uniform_equivalent_budget`), spread over the steps by ``kind``
    (``uniform``: every step at p, the planner without allocation; ``linear``: far
    steps take more). The hull now (time 0) only opens the first check interval, swept
    with step 1's hull, so it takes step 1's level.

    Examples
    --------
    >>> horizon_levels(0.95, 0.4, 4, "linear").round(3).tolist()
    [0.98, 0.98, 0.96, 0.94, 0.92]
    """
    if n_checks < 1:
        raise ValueError(f"n_checks must be >= 1, got {n_checks!r}")
    times = check_dt * np.arange(1, n_checks + 1)
    if kind == "uniform":
        return np.full(n_checks + 1, float(p))
    # J (1 - p) may pass 1 (the union bound is then vacuous, the levels still defined)
    w = step_weights(times, kind)
    levels = 1.0 - uniform_equivalent_budget(p, n_checks) * w / w.sum()
    if np.any(levels <= 0.0):
        raise ValueError(f"risk allocation {kind!r} at p={p} over {n_checks} steps gives a "
                         f"step a miss probability >= 1; use a higher p or uniform")
    return np.concatenate([levels[:1], levels])
