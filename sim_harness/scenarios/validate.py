"""Checks shared by the scenario configs (ValueErrors naming the field)."""

from __future__ import annotations

import numpy as np


def check_range(name: str, value: tuple[float, float], lo: float | None = None) -> None:
    """A (low, high) pair with low <= high, both finite (and >= ``lo`` when given)."""
    if len(value) != 2 or not all(np.isfinite(v) for v in value) or value[0] > value[1]:
        raise ValueError(f"{name} must be a finite (low, high) pair with low <= high, "
                         f"got {value!r}")
    if lo is not None and value[0] < lo:
        raise ValueError(f"{name} must not go below {lo}, got {value!r}")


def check_times(name: str, times: tuple[float, ...], lead_s: float, duration: float) -> None:
    """Increasing event times, each at least ``lead_s`` after the start and before the end."""
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or not np.all(np.isfinite(t)):
        raise ValueError(f"{name} must be a tuple of finite times, got {times!r}")
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"{name} must increase, got {times!r}")
    if t.size and (t[0] < lead_s or t[-1] >= duration):
        raise ValueError(f"{name} must lie in [{lead_s}, {duration}) s (after the set-up "
                         f"time and before the episode's end), got {times!r}")
