"""Random traffic scenes around the sensor: urban streets and multi-lane highways.

A :class:`Scene` holds labelled objects as arrays (boxes ``[x, y, z, l, w, h, yaw]``
in the sensor frame with z the box's vertical centre, [m], [rad]), per-object shape
parameters and reflectances, static clutter primitives and the ground.

Statistics (urban profile). Sizes follow KITTI's training labels (mean +- std, clipped):
Car 3.88 x 1.63 x 1.53 m (0.43, 0.10, 0.14), Van 5.08 x 1.90 x 2.21 (0.46, 0.14, 0.32),
Pedestrian 0.84 x 0.66 x 1.76 (0.23, 0.14, 0.11), Cyclist 1.76 x 0.60 x 1.74 (0.18,
0.12, 0.09). KITTI's class counts are Car 28.7k, Van 2.9k, Pedestrian 4.5k, Cyclist
1.6k (76 / 8 / 12 / 4 %). Here a vehicle slot is a van with probability 0.1, and
pedestrians (Poisson, mean ``PED_RATE`` = 7 a scene) and cyclists (mean
``CYCLIST_RATE`` = 3) are oversampled so that nearly every frame holds some of each:
over 300 seeded urban scenes, objects within 70 m were 72.5 % cars, 8.2 % vans, 13.1 %
pedestrians and 6.2 % cyclists, about 47 a scene, with pedestrians in every frame and
cyclists in 93 %.
Headings follow the streets: moving and parked cars along the road (0 or pi, a few
degrees of spread), perpendicular parking rows and cross-street traffic near +-pi/2,
and a uniform part (cars in yards and lots, pedestrians wandering): 91.6 % of headings
lie within 10 degrees of 0, +-90 or 180 degrees (a uniform law would give 44 %).
Urban scenes also hold unlabelled lorries (``TRUCK_RATE``), street furniture, trees,
hedges and buildings as background.

The highway profile has 2-4 lanes of 4 m each way, a median barrier, guard rails and
roadside vegetation, with cars (8 % vans, no trucks) at highway spacing (10-60 m gaps)
all around the sensor, headings along the lanes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from detector.synth import shapes
from detector.synth.lidar import Ground
from detector.synth.shapes import CLASSES, N_SHAPE_PARAMS, Primitives

PROFILES = ("urban", "highway")
SPAWN_RANGE = 75.0
"""Objects are placed within this horizontal distance of the sensor [m]."""

SIZE_STATS = {  # class: (mean l, w, h), (std l, w, h), (min l, w, h), (max l, w, h)
    "Car": ((3.88, 1.63, 1.53), (0.43, 0.10, 0.14), (2.8, 1.35, 1.2), (5.2, 2.0, 2.0)),
    "Van": ((5.08, 1.90, 2.21), (0.46, 0.14, 0.32), (4.0, 1.6, 1.7), (6.2, 2.3, 2.9)),
    "Pedestrian": ((0.84, 0.66, 1.76), (0.23, 0.14, 0.11), (0.45, 0.4, 1.2), (1.3, 1.0, 2.0)),
    "Cyclist": ((1.76, 0.60, 1.74), (0.18, 0.12, 0.09), (1.4, 0.45, 1.45), (2.1, 0.9, 2.0)),
}
PED_RATE = 7.0
"""Mean pedestrians placed in an urban scene (Poisson; some fail to find room)."""
CYCLIST_RATE = 3.0
"""Mean cyclists placed in an urban scene (Poisson)."""
TRUCK_RATE = 0.6
"""Mean unlabelled lorries in an urban scene (Poisson): clutter, not a detection class."""
_EGO = np.array([-0.9, 0.0, 0.0, 5.2, 2.2, 2.0, 0.0])  # sensor's own vehicle footprint


@dataclass(frozen=True, eq=False)
class Scene:
    """Labelled objects, clutter and ground for the ray caster.

    Parameters
    ----------
    boxes : (N, 7) ``[x, y, z, l, w, h, yaw]``, sensor frame, z the vertical centre.
    classes : (N,) class names in {Car, Van, Pedestrian, Cyclist}.
    shape_params : (N, 6) values in [0, 1] (see :mod:`detector.synth.shapes`).
    reflectance : (N,) base reflectance of each object's main surface in [0, 1].
    clutter : static background primitives.
    ground : ground plane and surface map.
    profile : name of the profile that made the scene.
    """

    boxes: np.ndarray
    classes: np.ndarray
    shape_params: np.ndarray
    reflectance: np.ndarray
    clutter: Primitives = field(default_factory=Primitives.empty)
    ground: Ground = field(default_factory=Ground)
    profile: str = "custom"

    def __post_init__(self) -> None:
        b = np.asarray(self.boxes, dtype=np.float64).reshape(-1, 7)
        n = len(b)
        if not np.all(np.isfinite(b)):
            raise ValueError("Scene.boxes must be finite")
        if n and not np.all(b[:, 3:6] > 0):
            raise ValueError(f"Scene.boxes sizes l, w, h must be positive, got min "
                             f"{b[:, 3:6].min()!r}")
        cls = np.asarray(self.classes, dtype=object).reshape(-1)
        if cls.shape != (n,):
            raise ValueError(f"Scene.classes must have shape ({n},), got {cls.shape}")
        bad = [c for c in cls if c not in CLASSES]
        if bad:
            raise ValueError(f"Scene.classes must be in {CLASSES}, got {bad[0]!r}")
        u = np.asarray(self.shape_params, dtype=np.float64).reshape(-1, N_SHAPE_PARAMS)
        if u.shape != (n, N_SHAPE_PARAMS) or not np.all((u >= 0) & (u <= 1)):
            raise ValueError(f"Scene.shape_params must be ({n}, {N_SHAPE_PARAMS}) in [0, 1]")
        r = np.asarray(self.reflectance, dtype=np.float64).reshape(-1)
        if r.shape != (n,) or not np.all((r >= 0) & (r <= 1)):
            raise ValueError(f"Scene.reflectance must be ({n},) in [0, 1]")
        if not isinstance(self.clutter, Primitives) or np.any(self.clutter.owner >= 0):
            raise ValueError("Scene.clutter must be Primitives owned by shapes.CLUTTER")
        for name, arr in (("boxes", b), ("classes", cls), ("shape_params", u),
                          ("reflectance", r)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "_prims", None)

    @property
    def n_objects(self) -> int:
        return len(self.boxes)

    def primitives(self) -> Primitives:
        """Object primitives (owners 0..N-1) followed by the clutter (cached)."""
        if self._prims is None:
            obj = shapes.object_primitives(self.boxes, self.classes, self.shape_params,
                                           self.reflectance)
            object.__setattr__(self, "_prims", Primitives.concat([obj, self.clutter]))
        return self._prims

    @classmethod
    def from_boxes(cls, boxes, classes, rng=None, ground: Ground | None = None,
                   clutter: Primitives | None = None) -> Scene:
        """A scene of given objects (e.g. highway-env vehicles) with random shapes and
        paint drawn from ``rng`` (a Generator or int seed; None means seed 0), flat
        ground 1.73 m below the sensor unless ``ground`` is given, no clutter unless
        given."""
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(
            0 if rng is None else rng)
        b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
        classes = np.asarray(classes, dtype=object).reshape(-1)
        if classes.shape != (len(b),):
            raise ValueError(f"classes must have shape ({len(b)},), got {classes.shape}")
        return cls(boxes=b, classes=classes,
                   shape_params=rng.random((len(b), N_SHAPE_PARAMS)),
                   reflectance=_reflectance(rng, classes),
                   clutter=Primitives.empty() if clutter is None else clutter,
                   ground=Ground() if ground is None else ground)


def _reflectance(rng, classes) -> np.ndarray:
    classes = np.asarray(classes, dtype=object)
    vehicle = np.isin(classes, ("Car", "Van"))
    paint = rng.beta(1.4, 3.5, len(classes)) * 0.85
    cloth = 0.05 + rng.beta(2.0, 3.5, len(classes)) * 0.6
    return np.where(vehicle, paint, cloth)


def sample_sizes(rng, classes) -> np.ndarray:
    """(N, 3) ``[l, w, h]`` [m] drawn from KITTI-like normal laws, clipped."""
    out = np.empty((len(classes), 3))
    for i, c in enumerate(classes):
        mean, std, lo, hi = (np.array(v) for v in SIZE_STATS[c])
        out[i] = np.clip(rng.normal(mean, std), lo, hi)
    return out


def _corners(b: np.ndarray, margin: float = 0.0) -> np.ndarray:
    l, w = b[:, 3] / 2 + margin, b[:, 4] / 2 + margin
    c, s = np.cos(b[:, 6])[:, None], np.sin(b[:, 6])[:, None]
    sl = np.array([1, -1, -1, 1])[None] * l[:, None]
    sw = np.array([1, 1, -1, -1])[None] * w[:, None]
    return np.stack([b[:, :1] + c * sl - s * sw, b[:, 1:2] + s * sl + c * sw], axis=-1)


def footprints_overlap(box, boxes, margin: float = 0.0) -> np.ndarray:
    """(M,) bool: the footprint of ``box`` (7,) grown by ``margin`` meets each of
    ``boxes`` (M, 7) (separating-axis test on rectangles)."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    if not len(boxes):
        return np.zeros(0, bool)
    a = _corners(np.asarray(box, dtype=np.float64)[None], margin)[0]  # (4, 2)
    bc = _corners(boxes)  # (M, 4, 2)
    yaws = np.c_[np.full(len(boxes), box[6]), np.full(len(boxes), box[6] + np.pi / 2),
                 boxes[:, 6], boxes[:, 6] + np.pi / 2]  # (M, 4)
    ax = np.stack([np.cos(yaws), np.sin(yaws)], axis=-1)  # (M, 4, 2)
    pa = np.einsum("kd,mad->mak", a, ax)  # (M, axes, 4 corners)
    pb = np.einsum("mkd,mad->mak", bc, ax)
    sep = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))
    return ~sep.any(axis=1)


class _Layout:
    """Places objects in the road frame without overlap, then maps them to the sensor
    frame (road turned by ``yaw``, ground height added)."""

    def __init__(self, rng, yaw: float):
        self.rng = rng
        self.yaw = yaw
        self.boxes: list[np.ndarray] = []
        self.classes: list[str] = []
        self._obs = np.zeros((256, 7))
        self._obs[0] = _EGO
        self._n_obs = 1
        self.clutter: list[Primitives] = []

    def _block(self, boxes: np.ndarray) -> None:
        n = self._n_obs + len(boxes)
        if n > len(self._obs):
            self._obs = np.concatenate([self._obs, np.zeros((max(n, 2 * len(self._obs)), 7))])
        self._obs[self._n_obs:n] = boxes
        self._n_obs = n

    def fits(self, b: np.ndarray, margin: float) -> bool:
        """Whether footprint ``b`` (7,) is clear of everything placed so far."""
        if np.hypot(b[0], b[1]) > SPAWN_RANGE:
            return False
        obs = self._obs[:self._n_obs]
        reach = np.hypot(b[3], b[4]) / 2 + np.hypot(obs[:, 3], obs[:, 4]) / 2 + margin
        near = np.hypot(obs[:, 0] - b[0], obs[:, 1] - b[1]) <= reach
        return not (near.any() and footprints_overlap(b, obs[near], margin).any())

    def try_add(self, cls: str, x: float, y: float, heading: float, margin: float = 0.25,
                size=None) -> bool:
        l, w, h = sample_sizes(self.rng, [cls])[0] if size is None else size
        b = np.array([x, y, 0.0, l, w, h, heading])
        if not self.fits(b, margin):
            return False
        self.boxes.append(b)
        self.classes.append(cls)
        self._block(b[None])
        return True

    def add_clutter(self, prims: Primitives, block: bool = True) -> None:
        self.clutter.append(prims)
        if block:
            g = prims.geom
            self._block(np.c_[g[:, :3], 2 * g[:, 3:6], g[:, 6]])

    def scene(self, ground: Ground, profile: str) -> Scene:
        rng = self.rng
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        b = np.array(self.boxes).reshape(-1, 7)
        x = c * b[:, 0] - s * b[:, 1]
        y = s * b[:, 0] + c * b[:, 1]
        z = ground.height(x, y) + b[:, 5] / 2
        yaw = np.mod(b[:, 6] + self.yaw + np.pi, 2 * np.pi) - np.pi
        boxes = np.c_[x, y, z, b[:, 3:6], yaw]
        clutter = Primitives.concat(self.clutter)
        g = clutter.geom.copy()
        gx = c * g[:, 0] - s * g[:, 1]
        gy = s * g[:, 0] + c * g[:, 1]
        g[:, 0], g[:, 1] = gx, gy
        g[:, 2] += ground.height(gx, gy)
        g[:, 6] += self.yaw
        clutter = Primitives(clutter.kind, g, clutter.owner, clutter.material,
                             clutter.reflectance, clutter.transmit)
        classes = np.array(self.classes, dtype=object)
        return Scene(boxes=boxes, classes=classes,
                     shape_params=rng.random((len(b), N_SHAPE_PARAMS)),
                     reflectance=_reflectance(rng, classes), clutter=clutter,
                     ground=ground, profile=profile)


def _heading(rng, along: float, p_across: float = 0.2, p_uniform: float = 0.2,
             spread_deg: float = 4.0) -> float:
    u = rng.random()
    if u < p_uniform:
        return rng.uniform(-np.pi, np.pi)
    base = along + (np.pi / 2 * rng.choice([-1, 1]) if u < p_uniform + p_across else 0.0)
    return base + np.radians(rng.normal(0, spread_deg))


def _vehicle(rng, p_van: float = 0.1) -> str:
    return "Van" if rng.random() < p_van else "Car"


def _row(lay: _Layout, x0, x1, y, heading, gap, skip, lateral_std=0.15, p_van=0.1,
         spread_deg=2.0, across=False):
    """Vehicles along x from x0 to x1 at lateral y: each slot's gap drawn from ``gap``."""
    rng = lay.rng
    x = x0 + rng.uniform(0, gap[1])
    while x < x1:
        cls = _vehicle(rng, p_van)
        size = sample_sizes(rng, [cls])[0]
        along = size[1] if across else size[0]
        x += along / 2
        if rng.random() >= skip:
            lay.try_add(cls, x, y + rng.normal(0, lateral_std),
                        heading + np.radians(rng.normal(0, spread_deg)), size=size)
        x += along / 2 + rng.uniform(*gap)


def _free(gaps, x_lo, x_hi) -> bool:
    return all(x_hi < g0 or x_lo > g1 for g0, g1 in gaps)


def _treeline(lay: _Layout, y_near: float, side: float, x0: float, x1: float,
              depth=(2.0, 20.0)):
    """Vegetation from lateral ``y_near`` outwards: porous tree crowns on trunks, bushes
    and long hedges, dense enough to read as a continuous green verge."""
    rng = lay.rng
    x = x0
    while x < x1:
        y = y_near + side * rng.uniform(*depth)
        u = rng.random()
        if u < 0.55:
            lay.add_clutter(shapes.tree(x, y, -0.1, rng.uniform(1.0, 4.0), rng.uniform(1.5, 4.5),
                                        rng.uniform(3.0, 9.0),
                                        trunk_radius=rng.uniform(0.1, 0.35),
                                        refl_crown=rng.uniform(0.05, 0.35)), block=False)
        elif u < 0.8:
            lay.add_clutter(shapes.bush(x, y, -0.2, rng.uniform(1.0, 3.0), rng.uniform(1.0, 3.0),
                                        rng.uniform(1.0, 3.5), refl=rng.uniform(0.05, 0.35)),
                            block=False)
        else:  # a hedge along the road
            length = rng.uniform(4.0, 12.0)
            lay.add_clutter(shapes.bush(x + length / 2, y_near + side * rng.uniform(0.3, 3.0),
                                        -0.2, length / 2, rng.uniform(0.5, 1.5),
                                        rng.uniform(1.0, 2.5), refl=rng.uniform(0.05, 0.35)),
                            block=False)
        x += rng.uniform(1.0, 4.0)


def _furniture(lay: _Layout, y_edge: float, side: float, gaps=()):
    """Street furniture along a pavement: bins, bollards, signs, benches, cabinets.
    Unlabelled, so they teach the detector what is not a pedestrian."""
    rng = lay.rng
    x = -SPAWN_RANGE + rng.uniform(0, 8)
    while x < SPAWN_RANGE:
        y = y_edge + side * rng.uniform(0.3, 1.2)
        if _free(gaps, x - 1, x + 1):
            k = rng.integers(0, 6)
            yaw = rng.normal(0, 0.1)
            if k == 0:    # bin
                lay.add_clutter(shapes._clutter(shapes.CYLINDER, [x, y, 0.5, 0.3, 0.3, 0.5, 0],
                                                shapes.METAL, rng.uniform(0.05, 0.4)))
            elif k == 1:  # bollards
                for dx in (0.0, 1.5, 3.0):
                    lay.add_clutter(shapes.pole(x + dx, y, -0.1, rng.uniform(0.7, 1.1),
                                                radius=0.08, refl=rng.uniform(0.2, 0.6)))
            elif k == 2:  # sign on a post: retroreflective plate
                hgt = rng.uniform(2.0, 3.0)
                lay.add_clutter(shapes.pole(x, y, -0.1, hgt, radius=0.04))
                lay.add_clutter(shapes._clutter(shapes.BOX, [x, y, hgt - 0.3, 0.02, 0.35, 0.3,
                                                             yaw], shapes.PLATE,
                                                rng.uniform(0.7, 1.0)), block=False)
            elif k == 3:  # bench
                lay.add_clutter(shapes._clutter(shapes.BOX, [x, y, 0.4, 0.9, 0.3, 0.4, yaw],
                                                shapes.WOOD, rng.uniform(0.1, 0.4)))
            elif k == 4:  # utility cabinet
                lay.add_clutter(shapes._clutter(shapes.BOX, [x, y, 0.65, 0.5, 0.25, 0.65, yaw],
                                                shapes.METAL, rng.uniform(0.15, 0.5)))
            else:         # hydrant / post box
                lay.add_clutter(shapes._clutter(shapes.CYLINDER, [x, y, 0.4, 0.15, 0.15, 0.4,
                                                                  0], shapes.PAINT,
                                                rng.uniform(0.1, 0.6)))
        x += rng.uniform(3, 15)


def _roadside(lay: _Layout, y_edge: float, side: float, buildings: bool, gaps=()):
    """Buildings, walls, hedges and trees beyond a kerb at lateral ``y_edge``, with
    trees and poles along it; ``side`` is +1 (left) or -1 (right); ``gaps`` are
    (x_lo, x_hi) ranges left open."""
    rng = lay.rng
    x = -SPAWN_RANGE - 30
    setback = rng.uniform(0.0, 3.0)
    while x < SPAWN_RANGE + 30:
        seg = rng.uniform(8, 35)
        if _free(gaps, x, x + seg):
            if buildings and rng.random() < 0.85:
                depth = rng.uniform(6, 15)
                y0 = y_edge + side * (setback + rng.uniform(0, 1.5) + depth / 2)
                height = rng.uniform(4, 20)
                lay.add_clutter(shapes.wall(x, y0, x + seg, y0, -0.3, height + 0.3,
                                            thickness=depth, refl=rng.uniform(0.12, 0.45),
                                            segment=10.0))
            else:
                if rng.random() < 0.5:
                    y0 = y_edge + side * (setback * 0.5 + 0.2)
                    lay.add_clutter(shapes.wall(x, y0, x + seg, y0, -0.3,
                                                rng.uniform(1.0, 2.5), thickness=0.2,
                                                refl=rng.uniform(0.1, 0.4)))
                _treeline(lay, y_edge + side * (setback + 0.5), side, x, x + seg)
        x += seg + rng.uniform(0, 6)
    # trees and lamp posts along the kerb
    x = -SPAWN_RANGE + rng.uniform(0, 10)
    while x < SPAWN_RANGE:
        y0 = y_edge + side * rng.uniform(0.4, 1.0)
        if _free(gaps, x - 1, x + 1):
            if rng.random() < 0.5:
                lay.add_clutter(shapes.tree(x, y0, -0.1, rng.uniform(1.8, 3.5),
                                            rng.uniform(1.0, 3.0), rng.uniform(1.5, 5.0),
                                            trunk_radius=rng.uniform(0.1, 0.25),
                                            refl_crown=rng.uniform(0.05, 0.3)))
            else:
                lay.add_clutter(shapes.pole(x, y0, -0.1, rng.uniform(2.5, 8.0),
                                            radius=rng.uniform(0.05, 0.15),
                                            refl=rng.uniform(0.2, 0.6)))
        x += rng.uniform(6, 25)


def _termini(lay: _Layout, y_lo: float, y_hi: float, p: float):
    """Buildings or trees closing the view along the road beyond the spawn range."""
    rng = lay.rng
    for sx in (-1.0, 1.0):
        if rng.random() < p:
            x = sx * rng.uniform(SPAWN_RANGE + 5, 110)
            if rng.random() < 0.5:
                lay.add_clutter(shapes.wall(x, y_lo - 10, x, y_hi + 10, -0.3,
                                            rng.uniform(5, 20), thickness=rng.uniform(5, 15),
                                            refl=rng.uniform(0.15, 0.45), segment=12.0),
                                block=False)
            else:
                for y in np.arange(y_lo - 10, y_hi + 10, rng.uniform(3, 6)):
                    lay.add_clutter(shapes.tree(x + rng.normal(0, 3), y, -0.1,
                                                rng.uniform(1, 3), rng.uniform(2, 4.5),
                                                rng.uniform(4, 10)), block=False)


def urban_scene(rng) -> Scene:
    """A city street (see the module notes for the statistics)."""
    lane_w = rng.uniform(3.0, 3.6)
    n_lanes = int(rng.choice([2, 2, 3, 4]))
    n_same = max(1, n_lanes // 2)
    ego_lane = int(rng.integers(0, n_same))
    centres = (np.arange(n_lanes) - ego_lane) * lane_w
    lay = _Layout(rng, yaw=np.radians(rng.normal(0, 2.0)))
    y_lo, y_hi = centres[0] - lane_w / 2, centres[-1] + lane_w / 2
    cross = None
    if rng.random() < 0.35:
        xc = rng.uniform(-40, 50)
        cross = (xc - rng.uniform(3.5, 6), xc + rng.uniform(3.5, 6))
    gaps = [cross] if cross else []
    # parking lanes (parallel or perpendicular rows)
    for side in (-1.0, 1.0):
        if rng.random() < 0.6:
            perp = rng.random() < 0.25
            depth = 5.2 if perp else 2.3
            edge = y_hi if side > 0 else y_lo
            yc = edge + side * depth / 2
            heading = (np.pi / 2 * rng.choice([-1, 1]) if perp
                       else (0.0 if rng.random() < 0.7 else np.pi))
            spans = [(-SPAWN_RANGE, SPAWN_RANGE)] if cross is None else \
                [(-SPAWN_RANGE, cross[0]), (cross[1], SPAWN_RANGE)]
            for a, b in spans:
                _row(lay, a, b, yc, heading, gap=(0.5, 3.0), skip=0.35, across=perp,
                     spread_deg=4.0 if perp else 2.0)
            if side > 0:
                y_hi += depth
            else:
                y_lo -= depth
    # moving traffic
    for k, yc in enumerate(centres):
        heading = 0.0 if k < n_same else np.pi
        _row(lay, -SPAWN_RANGE, SPAWN_RANGE, yc, heading, gap=(5.0, 35.0), skip=0.2,
             lateral_std=0.3, spread_deg=2.5)
    if cross is not None:
        xc = (cross[0] + cross[1]) / 2
        for off, heading in ((-1.6, -np.pi / 2), (1.6, np.pi / 2)):
            for ys in (np.arange(y_hi + 2, SPAWN_RANGE, 8.0), np.arange(y_lo - 2, -SPAWN_RANGE,
                                                                          -8.0)):
                for yy in ys:
                    if rng.random() < 0.3:
                        lay.try_add(_vehicle(rng), xc + off, yy,
                                    heading + np.radians(rng.normal(0, 3.0)))
    walk_w = (rng.uniform(2.0, 4.5), rng.uniform(2.0, 4.5))
    kerb_h = rng.uniform(0.08, 0.16)
    for side, edge, ww in ((-1.0, y_lo, walk_w[0]), (1.0, y_hi, walk_w[1])):
        spans = [(-SPAWN_RANGE - 5, SPAWN_RANGE + 5)] if cross is None else \
            [(-SPAWN_RANGE - 5, cross[0]), (cross[1], SPAWN_RANGE + 5)]
        for a, b in spans:
            lay.add_clutter(shapes.wall(a, edge + side * 0.1, b, edge + side * 0.1, -0.2,
                                        kerb_h + 0.2, thickness=0.2,
                                        refl=rng.uniform(0.25, 0.5), segment=6.0),
                            block=False)
        _roadside(lay, edge + side * ww, side, buildings=rng.random() < 0.8, gaps=gaps)
        _furniture(lay, edge + side * 0.2, side, gaps=gaps)
    _termini(lay, y_lo - 8, y_hi + 8, 0.6)
    # pedestrians on the pavements and crossing, cyclists near the kerbs
    for _ in range(rng.poisson(PED_RATE)):
        side = rng.choice([-1.0, 1.0])
        edge = y_hi if side > 0 else y_lo
        ww = walk_w[1] if side > 0 else walk_w[0]
        if cross is not None and rng.random() < 0.25:
            x, y = rng.uniform(*cross), rng.uniform(y_lo, y_hi)
        else:
            x, y = rng.uniform(-SPAWN_RANGE, SPAWN_RANGE), edge + side * rng.uniform(0.4, ww)
        for _try in range(5):
            if lay.try_add("Pedestrian", x, y, _heading(rng, 0.0, 0.25, 0.3, 10.0),
                           margin=0.1):
                break
            x += rng.normal(0, 2.0)
    for _ in range(rng.poisson(CYCLIST_RATE)):
        side = rng.choice([-1.0, 1.0])
        y = (centres[0] - lane_w / 2 + 0.8) if side < 0 else (centres[-1] + lane_w / 2 - 0.8)
        along = 0.0 if side < 0 else np.pi
        if rng.random() < 0.3:
            y = (y_hi + 1.0) if side > 0 else (y_lo - 1.0)
        heading = _heading(rng, along, 0.1, 0.2, 5.0)
        for _try in range(6):
            if lay.try_add("Cyclist", rng.uniform(-SPAWN_RANGE, SPAWN_RANGE), y, heading):
                break
    # unlabelled lorries in the lanes and parking lanes
    rng_lanes = np.r_[centres, y_lo + 1.3, y_hi - 1.3]
    for _ in range(rng.poisson(TRUCK_RATE)):
        rng_y = rng.choice(rng_lanes)
        size = (rng.uniform(6.5, 12.0), rng.uniform(2.3, 2.55), rng.uniform(2.8, 3.8))
        heading = (0.0 if rng.random() < 0.5 else np.pi) + np.radians(rng.normal(0, 2))
        for _try in range(4):
            b = np.array([rng.uniform(-60, 60), rng_y, size[2] / 2, *size, heading])
            if lay.fits(b, 0.5):
                lay.add_clutter(shapes.truck(b, rng.random(3), rng.uniform(0.1, 0.6)))
                break
    # the uniform part: vehicles at any heading in yards, lots and driveways
    for _ in range(rng.poisson(1.5)):
        side = rng.choice([-1.0, 1.0])
        edge = y_hi if side > 0 else y_lo
        lay.try_add(_vehicle(rng), rng.uniform(-60, 60), edge + side * rng.uniform(3, 25),
                    rng.uniform(-np.pi, np.pi))
    markings = [(y, True) for y in (centres[:-1] + lane_w / 2) if abs(y - (
        centres[n_same - 1] + lane_w / 2)) > 0.1]
    if n_lanes > 1:
        markings.append((centres[n_same - 1] + lane_w / 2, False))
    ground = _ground(rng, (y_lo + y_hi) / 2, (y_hi - y_lo) / 2, lay.yaw, markings)
    return lay.scene(ground, "urban")


def _ground(rng, offset, half_width, yaw, markings) -> Ground:
    # the real fixture scans put the near ground 1.63-1.76 m below the sensor, with
    # gradients of 1-2 % along and across (vehicle pitch and roll, road camber)
    return Ground(z0=float(np.clip(-1.71 + rng.normal(0, 0.06), -1.9, -1.5)),
                  slope=(float(rng.normal(0, 0.015)), float(rng.normal(0, 0.015))),
                  road_yaw=float(yaw), road_offset=float(offset),
                  road_half_width=float(half_width),
                  road_reflectance=rng.uniform(0.25, 0.5),
                  side_reflectance=rng.uniform(0.25, 0.6),
                  marking_reflectance=rng.uniform(0.6, 0.95),
                  marking_offsets=tuple(float(m[0]) for m in markings),
                  marking_dashed=tuple(bool(m[1]) for m in markings),
                  roughness=float(rng.uniform(0.0, 0.05)),
                  verge_noise=float(rng.uniform(0.0, 0.05)),
                  roughness_wavelength=(float(rng.uniform(6, 30)), float(rng.uniform(4, 20))),
                  roughness_phase=(float(rng.uniform(0, 2 * np.pi)),
                                   float(rng.uniform(0, 2 * np.pi))))


def highway_scene(rng) -> Scene:
    """A divided motorway with cars at highway spacing in every lane."""
    lane_w = 4.0
    n = int(rng.choice([2, 3, 4]))
    ego_lane = int(rng.integers(0, n))
    same = (np.arange(n) - ego_lane) * lane_w
    median = rng.uniform(1.5, 4.0)
    oppo = same[-1] + lane_w / 2 + median + lane_w / 2 + np.arange(n) * lane_w
    lay = _Layout(rng, yaw=np.radians(rng.normal(0, 1.5)))
    y_med = same[-1] + lane_w / 2 + median / 2
    if rng.random() < 0.5:
        lay.add_clutter(shapes.wall(-SPAWN_RANGE - 5, y_med, SPAWN_RANGE + 5, y_med, -0.2,
                                    rng.uniform(0.9, 1.2), thickness=0.5,
                                    refl=rng.uniform(0.2, 0.45), segment=6.0))
    else:
        for dy in (-0.3, 0.3):
            lay.add_clutter(shapes.guard_rail(-SPAWN_RANGE - 5, SPAWN_RANGE + 5, y_med + dy,
                                              0.0, refl=rng.uniform(0.3, 0.6)))
    for lanes, heading in ((same, 0.0), (oppo, np.pi)):
        for yc in lanes:
            lo = rng.uniform(10, 30)
            _row(lay, -SPAWN_RANGE, SPAWN_RANGE, yc, heading, gap=(lo, lo + 35), skip=0.1,
                 lateral_std=0.35, p_van=0.08, spread_deg=1.5)
    shoulder = rng.uniform(2.5, 3.5)
    y_lo = same[0] - lane_w / 2 - shoulder
    y_hi = oppo[-1] + lane_w / 2 + shoulder
    for y_edge, side in ((y_lo, -1.0), (y_hi, 1.0)):
        lay.add_clutter(shapes.guard_rail(-SPAWN_RANGE - 5, SPAWN_RANGE + 5, y_edge, 0.0,
                                          refl=rng.uniform(0.3, 0.6)))
        if rng.random() < 0.3:
            yw = y_edge + side * rng.uniform(2, 6)
            lay.add_clutter(shapes.wall(-SPAWN_RANGE - 5, yw, SPAWN_RANGE + 5, yw, -0.3,
                                        rng.uniform(2.5, 5.0), thickness=0.3,
                                        refl=rng.uniform(0.15, 0.4), segment=10.0))
        _treeline(lay, y_edge + side * 1.5, side, -SPAWN_RANGE - 40, SPAWN_RANGE + 40,
                  depth=(1.0, 25.0))
        if rng.random() < 0.4:
            _roadside(lay, y_edge + side * rng.uniform(8, 30), side, buildings=True)
    _termini(lay, y_lo, y_hi, 0.3)
    markings = [(y, True) for y in np.r_[same[:-1], oppo[:-1]] + lane_w / 2]
    markings += [(same[0] - lane_w / 2, False), (same[-1] + lane_w / 2, False),
                 (oppo[0] - lane_w / 2, False), (oppo[-1] + lane_w / 2, False)]
    ground = _ground(rng, (y_lo + y_hi) / 2, (y_hi - y_lo) / 2, lay.yaw, markings)
    return lay.scene(ground, "highway")


def random_scene(rng, profile: str = "urban") -> Scene:
    """A random scene of the given profile ('urban' or 'highway').

    Examples
    --------
    >>> import numpy as np
    >>> s = random_scene(np.random.default_rng(0), "highway")
    >>> set(s.classes) <= {"Car", "Van"}
    True
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
    if profile == "urban":
        return urban_scene(rng)
    if profile == "highway":
        return highway_scene(rng)
    raise ValueError(f"profile must be one of {PROFILES}, got {profile!r}")
