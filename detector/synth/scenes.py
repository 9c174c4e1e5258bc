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

Clutter styles (:data:`CLUTTER_STYLES`, ``random_scene(..., clutter=...)``): ``first``
(the default, the scenes every bundled dataset was made with) and ``dense``, which
moves the background towards the real fixture scans': they hold more obstacles (a
larger share of occupied cells more than 0.3 m above the ground) and brighter ones
(``benchmarks/bench_synth.py`` measures both). ``dense`` adds, after the labelled
objects and only where nothing stands, street clutter on the pavements (bins, posts,
cabinets, planters, fences, trees, parked bicycles: ``roadside.pavement_clutter``),
bushes and trees in front gardens between the pavements and the buildings, and
posts and bushes on the highway verges (``roadside.verge_clutter``), and scales the
reflectance of all clutter but number plates and lamps by ``reflectance_gain``. With
``first`` no extra random number is drawn, so its scenes are unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from detector.synth import shapes
from detector.synth.ground import Ground
from detector.synth.layout import (
    SIZE_STATS,
    SPAWN_RANGE,
    Layout,
    footprints_overlap,
    sample_sizes,
)
from detector.synth.roadside import (
    Checked,
    furniture,
    pavement_clutter,
    roadside,
    termini,
    treeline,
    verge_clutter,
)
from detector.synth.shapes import CLASSES, N_SHAPE_PARAMS, Primitives

__all__ = ["Scene", "random_scene", "urban_scene", "highway_scene", "PROFILES",
           "SPAWN_RANGE", "SIZE_STATS", "footprints_overlap", "sample_sizes", "finish",
           "ClutterStyle", "CLUTTER_STYLES", "get_clutter_style"]

PROFILES = ("urban", "highway")
PED_RATE = 7.0
"""Mean pedestrians placed in an urban scene (Poisson; some fail to find room)."""
CYCLIST_RATE = 3.0
"""Mean cyclists placed in an urban scene (Poisson)."""
TRUCK_RATE = 0.6
"""Mean unlabelled lorries in an urban scene (Poisson): clutter, not a detection class."""


@dataclass(frozen=True)
class ClutterStyle:
    """How much background clutter a scene holds, and how bright (module notes).

    Parameters
    ----------
    name : the style's name.
    pavement_spacing : (lo, hi) [m] between extra items on each urban pavement, or
        None for none.
    bicycles : probability that an extra pavement item is a parked bicycle.
    verge_spacing : (lo, hi) [m] between extra items on each highway verge, or None.
    reflectance_gain : factor on the clutter's reflectance (plates and lamps excepted),
        clipped to 1.
    """

    name: str = "first"
    pavement_spacing: tuple[float, float] | None = None
    bicycles: float = 0.0
    verge_spacing: tuple[float, float] | None = None
    reflectance_gain: float = 1.0

    def __post_init__(self):
        for f in ("pavement_spacing", "verge_spacing"):
            v = getattr(self, f)
            if v is not None and not (len(v) == 2 and 0 < v[0] <= v[1]):
                raise ValueError(f"ClutterStyle.{f} must be None or (lo, hi) with "
                                 f"0 < lo <= hi, got {v!r}")
        if not 0 <= self.bicycles <= 1:
            raise ValueError(f"ClutterStyle.bicycles must be in [0, 1], got {self.bicycles!r}")
        if not self.reflectance_gain > 0:
            raise ValueError(f"ClutterStyle.reflectance_gain must be > 0, got "
                             f"{self.reflectance_gain!r}")


CLUTTER_STYLES = {c.name: c for c in (
    ClutterStyle(),
    ClutterStyle("dense", pavement_spacing=(0.8, 2.5), bicycles=0.15,
                 verge_spacing=(1.0, 4.0), reflectance_gain=1.2),
)}


def get_clutter_style(style: str | ClutterStyle) -> ClutterStyle:
    """A style by name (or as given); the error lists the names."""
    if isinstance(style, ClutterStyle):
        return style
    try:
        return CLUTTER_STYLES[style]
    except (KeyError, TypeError):
        raise ValueError(f"clutter must be one of {', '.join(CLUTTER_STYLES)}; got "
                         f"{style!r}") from None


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


def reflectance(rng: np.random.Generator, classes) -> np.ndarray:
    """Surface reflectances (N,) in [0, 1] of objects of ``classes``, drawn from ``rng``
    as the scene generator draws them (vehicle paint, or clothing)."""
    return _reflectance(rng, classes)


def finish(lay: Layout, ground: Ground, profile: str, reflectance_gain: float = 1.0) -> Scene:
    """The scene of a layout: its road frame turned by ``lay.yaw`` into the sensor frame,
    everything raised onto the ground surface, shapes and paint drawn; the clutter's
    reflectance (plates and lamps excepted) scaled by ``reflectance_gain``."""
    rng = lay.rng
    c, s = np.cos(lay.yaw), np.sin(lay.yaw)
    b = np.array(lay.boxes).reshape(-1, 7)
    x = c * b[:, 0] - s * b[:, 1]
    y = s * b[:, 0] + c * b[:, 1]
    z = ground.height(x, y) + b[:, 5] / 2
    yaw = np.mod(b[:, 6] + lay.yaw + np.pi, 2 * np.pi) - np.pi
    boxes = np.c_[x, y, z, b[:, 3:6], yaw]
    clutter = Primitives.concat(lay.clutter)
    g = clutter.geom.copy()
    gx = c * g[:, 0] - s * g[:, 1]
    gy = s * g[:, 0] + c * g[:, 1]
    g[:, 0], g[:, 1] = gx, gy
    g[:, 2] += ground.height(gx, gy)
    g[:, 6] += lay.yaw
    refl = clutter.reflectance
    if reflectance_gain != 1.0:
        retro = np.isin(clutter.material, shapes.RETROREFLECTIVE)
        refl = np.where(retro, refl, np.clip(refl * reflectance_gain, 0.0, 1.0))
    clutter = Primitives(clutter.kind, g, clutter.owner, clutter.material, refl,
                         clutter.transmit)
    classes = np.array(lay.classes, dtype=object)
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


def _row(lay: Layout, x0, x1, y, heading, gap, skip, lateral_std=0.15, p_van=0.1,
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


def urban_scene(rng, clutter: str | ClutterStyle = "first") -> Scene:
    """A city street (see the module notes for the statistics and clutter styles)."""
    style = get_clutter_style(clutter)
    lane_w = rng.uniform(3.0, 3.6)
    n_lanes = int(rng.choice([2, 2, 3, 4]))
    n_same = max(1, n_lanes // 2)
    ego_lane = int(rng.integers(0, n_same))
    centres = (np.arange(n_lanes) - ego_lane) * lane_w
    lay = Layout(rng, yaw=np.radians(rng.normal(0, 2.0)))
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
        roadside(lay, edge + side * ww, side, buildings=rng.random() < 0.8, gaps=gaps)
        furniture(lay, edge + side * 0.2, side, gaps=gaps)
    termini(lay, y_lo - 8, y_hi + 8, 0.6)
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
    if style.pavement_spacing is not None:  # after the objects, where nothing stands
        for side, edge, ww in ((-1.0, y_lo, walk_w[0]), (1.0, y_hi, walk_w[1])):
            pavement_clutter(lay, edge, side, ww, style.pavement_spacing, style.bicycles,
                             gaps=gaps)
            # front gardens: bushes and trees between the pavement and the buildings
            treeline(Checked(lay), edge + side * ww, side, -SPAWN_RANGE, SPAWN_RANGE,
                     depth=(0.3, 3.0))
    markings = [(y, True) for y in (centres[:-1] + lane_w / 2) if abs(y - (
        centres[n_same - 1] + lane_w / 2)) > 0.1]
    if n_lanes > 1:
        markings.append((centres[n_same - 1] + lane_w / 2, False))
    ground = _ground(rng, (y_lo + y_hi) / 2, (y_hi - y_lo) / 2, lay.yaw, markings)
    return finish(lay, ground, "urban", style.reflectance_gain)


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


def highway_scene(rng, clutter: str | ClutterStyle = "first") -> Scene:
    """A divided motorway with cars at highway spacing in every lane."""
    style = get_clutter_style(clutter)
    lane_w = 4.0
    n = int(rng.choice([2, 3, 4]))
    ego_lane = int(rng.integers(0, n))
    same = (np.arange(n) - ego_lane) * lane_w
    median = rng.uniform(1.5, 4.0)
    oppo = same[-1] + lane_w / 2 + median + lane_w / 2 + np.arange(n) * lane_w
    lay = Layout(rng, yaw=np.radians(rng.normal(0, 1.5)))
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
        treeline(lay, y_edge + side * 1.5, side, -SPAWN_RANGE - 40, SPAWN_RANGE + 40,
                  depth=(1.0, 25.0))
        if rng.random() < 0.4:
            roadside(lay, y_edge + side * rng.uniform(8, 30), side, buildings=True)
    termini(lay, y_lo, y_hi, 0.3)
    if style.verge_spacing is not None:
        for y_edge, side in ((y_lo, -1.0), (y_hi, 1.0)):
            verge_clutter(lay, y_edge, side, style.verge_spacing)
    markings = [(y, True) for y in np.r_[same[:-1], oppo[:-1]] + lane_w / 2]
    markings += [(same[0] - lane_w / 2, False), (same[-1] + lane_w / 2, False),
                 (oppo[0] - lane_w / 2, False), (oppo[-1] + lane_w / 2, False)]
    ground = _ground(rng, (y_lo + y_hi) / 2, (y_hi - y_lo) / 2, lay.yaw, markings)
    return finish(lay, ground, "highway", style.reflectance_gain)


def random_scene(rng, profile: str = "urban", clutter: str | ClutterStyle = "first"
                 ) -> Scene:
    """A random scene of the given profile ('urban' or 'highway') and clutter style
    (:data:`CLUTTER_STYLES`: 'first', the default, or 'dense').

    Examples
    --------
    >>> import numpy as np
    >>> s = random_scene(np.random.default_rng(0), "highway")
    >>> set(s.classes) <= {"Car", "Van"}
    True
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
    style = get_clutter_style(clutter)
    if profile == "urban":
        return urban_scene(rng, style)
    if profile == "highway":
        return highway_scene(rng, style)
    raise ValueError(f"profile must be one of {PROFILES}, got {profile!r}")
