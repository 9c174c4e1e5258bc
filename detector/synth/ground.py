"""The ground under a synthetic scene: a plane with gentle undulation, a road strip
with lane markings, and a surface reflectance map (sensor frame, [m], [rad])."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Ground:
    """The ground plane and its surface reflectance map (sensor frame).

    Parameters
    ----------
    z0 : ground height under the sensor [m] (-1.73 for KITTI's mounting).
    slope : (dz/dx, dz/dy) of the plane [-].
    road_yaw : heading of the road's axis [rad].
    road_offset, road_half_width : lateral centre and half width of the road surface
        in the road frame [m]; beside it lies pavement/verge.
    road_reflectance, side_reflectance, marking_reflectance : base reflectances [0, 1].
    marking_offsets : lateral offsets of lane lines (road frame) [m], 0.15 m wide.
    marking_dashed : one bool per line: dashed (3 m on, 6 m off) or solid.
    roughness : amplitude of a smooth undulation of the surface about the plane [m].
    roughness_wavelength, roughness_phase : its wavelengths [m] and phases [rad] along
        x and y.
    verge_noise : std of the height of off-road returns about the surface (grass,
        gravel) [m].
    """

    z0: float = -1.73
    slope: tuple[float, float] = (0.0, 0.0)
    road_yaw: float = 0.0
    road_offset: float = 0.0
    road_half_width: float = 5.0
    road_reflectance: float = 0.35
    side_reflectance: float = 0.4
    marking_reflectance: float = 0.75
    marking_offsets: tuple[float, ...] = ()
    marking_dashed: tuple[bool, ...] = ()
    roughness: float = 0.0
    roughness_wavelength: tuple[float, float] = (15.0, 9.0)
    roughness_phase: tuple[float, float] = (0.0, 0.0)
    verge_noise: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.z0) and -10 < self.z0 < 0):
            raise ValueError(f"Ground.z0 must lie in (-10, 0) m, got {self.z0!r}")
        if len(self.slope) != 2 or not all(abs(s) < 0.3 for s in self.slope):
            raise ValueError(f"Ground.slope must be two gradients below 0.3, got {self.slope!r}")
        if len(self.marking_offsets) != len(self.marking_dashed):
            raise ValueError("Ground.marking_dashed needs one entry per marking offset, got "
                             f"{len(self.marking_dashed)} for {len(self.marking_offsets)}")
        if not (0 <= self.roughness <= 0.2):
            raise ValueError(f"Ground.roughness must lie in [0, 0.2] m, got {self.roughness!r}")
        if not (0 <= self.verge_noise <= 0.2):
            raise ValueError(f"Ground.verge_noise must lie in [0, 0.2] m, got "
                             f"{self.verge_noise!r}")
        if not all(w > 0 for w in self.roughness_wavelength):
            raise ValueError("Ground.roughness_wavelength must be positive, got "
                             f"{self.roughness_wavelength!r}")

    def height(self, x, y) -> np.ndarray:
        """Ground height [m] at sensor-frame (x, y): the plane plus the undulation."""
        x, y = np.asarray(x), np.asarray(y)
        return self.z0 + self.slope[0] * x + self.slope[1] * y + self.bump(x, y)

    def bump(self, x, y) -> np.ndarray:
        """The undulation about the plane [m] at (x, y)."""
        if self.roughness == 0:
            return np.zeros(np.broadcast(np.asarray(x), np.asarray(y)).shape)
        (lx, ly), (px, py) = self.roughness_wavelength, self.roughness_phase
        return self.roughness * np.sin(2 * np.pi * np.asarray(x) / lx + px) * np.cos(
            2 * np.pi * np.asarray(y) / ly + py)

    def on_road(self, x, y) -> np.ndarray:
        """Whether (x, y) lies on the road surface."""
        v = -np.sin(self.road_yaw) * np.asarray(x) + np.cos(self.road_yaw) * np.asarray(y)
        return np.abs(v - self.road_offset) <= self.road_half_width

    def reflectance(self, x, y) -> np.ndarray:
        """Base reflectance of the ground surface at (x, y)."""
        c, s = np.cos(self.road_yaw), np.sin(self.road_yaw)
        u = c * x + s * y
        v = -s * x + c * y
        on_road = np.abs(v - self.road_offset) <= self.road_half_width
        refl = np.where(on_road, self.road_reflectance, self.side_reflectance)
        for off, dashed in zip(self.marking_offsets, self.marking_dashed):
            m = np.abs(v - off) < 0.075
            if dashed:
                m &= np.mod(u, 9.0) < 3.0
            refl = np.where(m, self.marking_reflectance, refl)
        return refl
