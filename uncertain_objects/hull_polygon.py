"""``Hull``, one convex confidence hull, and ``HullMethod``, the constructions.

A hull is a convex counter-clockwise polygon in the frame of its box [m]; see
``docs/design.md`` (hull family) for what each method guarantees.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from uncertain_objects._validate import check_finite, check_probability
from uncertain_objects.support import points_in_convex, polygon_area

__all__ = ["Hull", "HullMethod"]


class HullMethod(str, enum.Enum):
    """Hull construction methods; ``HullMethod.parse("jiont")`` lists the valid ones."""

    JOINT = "joint"
    PAPER = "paper"
    SAMPLED = "sampled"
    MEDIAN = "median"
    CALIBRATED = "calibrated"

    @classmethod
    def parse(cls, value) -> HullMethod:
        try:
            return cls(value)
        except ValueError:
            valid = ", ".join(repr(m.value) for m in cls)
            raise ValueError(f"method must be one of {valid}, got {value!r}") from None



@dataclass(frozen=True, eq=False, repr=False)
class Hull:
    """A convex confidence hull in the sensor frame.

    Parameters
    ----------
    vertices : (K, 2) float [m], counter-clockwise, convex, K >= 3.
    p : float, the level asked for.
    method : str, the construction (a :class:`HullMethod` value).
    level : float, optional: the joint-family level used (the ``sampled`` method's q;
        ``p`` for ``joint``; the calibrator's level for ``calibrated``; None for
        ``paper`` and ``median``).

    Examples
    --------
    >>> h = Hull(np.array([[0, 0], [2, 0], [2, 1], [0, 1.0]]), p=0.9, method="joint")
    >>> h.area, bool(h.contains(np.array([1.0, 0.5])))
    (2.0, True)
    """

    vertices: np.ndarray
    p: float
    method: str
    level: float | None = None

    def __post_init__(self):
        v = check_finite("vertices", np.asarray(self.vertices, dtype=np.float64))
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
            raise ValueError(f"vertices must have shape (K, 2) with K >= 3, got {v.shape}")
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
        scale = float(np.abs(e).max()) ** 2
        if polygon_area(v) <= 0 or (cross < -1e-9 * scale).any():
            raise ValueError("vertices must form a convex counter-clockwise polygon")
        object.__setattr__(self, "vertices", _read_only(v))
        object.__setattr__(self, "p", check_probability("p", self.p))
        object.__setattr__(self, "method", HullMethod.parse(self.method).value)

    @classmethod
    def _make(cls, vertices: np.ndarray, p: float, method: str, level: float | None) -> Hull:
        """Construct without validation or copy (for fresh vertices built here)."""
        vertices.setflags(write=False)
        h = object.__new__(cls)
        h.__dict__.update(vertices=vertices, p=p, method=method, level=level)
        return h

    def __repr__(self) -> str:
        level = "None" if self.level is None else f"{self.level:.4g}"
        return (f"Hull(method={self.method!r}, p={self.p:g}, level={level}, "
                f"vertices={len(self.vertices)}, area={self.area:.3f})")

    @cached_property
    def polygon(self):
        """The hull as a shapely Polygon (built on first use)."""
        import shapely

        return shapely.Polygon(self.vertices)

    @property
    def area(self) -> float:
        """Area [m^2]."""
        return polygon_area(self.vertices)

    def contains(self, corners) -> np.ndarray | bool:
        """Whether points or footprints lie inside (boundary within 1e-9 relative).

        Parameters
        ----------
        corners : (..., 4, 2) footprints (all four corners must be inside; a (4, 2)
            array is one footprint) or (..., 2) points.

        Returns
        -------
        bool array of shape (...), or a bool for one footprint or point.
        """
        c = check_finite("corners", np.asarray(corners, dtype=np.float64))
        if c.ndim == 0 or c.shape[-1] != 2:
            raise ValueError(f"corners must have shape (..., 2) or (..., 4, 2), got {c.shape}")
        inside = points_in_convex(self.vertices, c)
        if c.ndim >= 2 and c.shape[-2] == 4:
            inside = inside.all(axis=-1)
        return inside if np.ndim(inside) else bool(inside)


def _read_only(v: np.ndarray) -> np.ndarray:
    v = np.array(v, dtype=np.float64, copy=True)
    v.setflags(write=False)
    return v
