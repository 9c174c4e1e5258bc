"""Input checks shared by the library: every failure is a ValueError naming the field."""

from __future__ import annotations

import numpy as np


def as_rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    """A numpy Generator from a Generator, an int seed, or None (fresh entropy)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (int, np.integer)):
        return np.random.default_rng(rng)
    raise ValueError(f"rng must be a numpy Generator, an int seed or None, got {rng!r}")


def check_probability(name: str, p: float) -> float:
    """A level strictly inside (0, 1)."""
    try:
        value = float(p)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in (0, 1), got {p!r}") from None
    if not (0.0 < value < 1.0):
        raise ValueError(f"{name} must lie in (0, 1), got {p!r}")
    return value


def check_finite(name: str, array: np.ndarray) -> np.ndarray:
    """Refuse NaN or inf, naming the field and the first bad value."""
    arr = np.asarray(array, dtype=np.float64)
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be finite, got {float(arr[idx])!r} at index {idx}")
    return arr


def check_nonnegative(name: str, arr: np.ndarray) -> None:
    """Refuse negative entries, naming the field, the first bad value and its index."""
    bad = arr < 0
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be non-negative, got {float(arr[idx])!r} at index {idx}")
