"""3-D shapes of synthetic objects and clutter, as primitives the ray caster handles.

Every shape is a union of primitives of three kinds, all axis-aligned in z and turned
by a yaw about the vertical axis (sensor frame: x forward, y left, z up, [m], [rad]):

- ``BOX``: oriented box, ``geom = [cx, cy, cz, hx, hy, hz, yaw]`` (half extents);
- ``CYLINDER``: vertical elliptic cylinder, semi-axes ``hx, hy`` in the box's own x/y
  and half height ``hz``;
- ``ELLIPSOID``: semi-axes ``hx, hy, hz``.

Each primitive carries the index of the labelled object it belongs to (``owner``,
``CLUTTER`` for static background), a material code (for the intensity model), a base
reflectance in [0, 1] and a transmission probability (glass, spokes, foliage: the share
of rays that pass through it).

Objects are built inside their label box ``[x, y, z, l, w, h, yaw]`` (z the box's
vertical centre), so the label encloses every return: a car is wheels, a lower body
with chamfered corners, a glazed cabin under a roof, number plates and rear lights; a
van a tall body with a lower bonnet; a pedestrian legs (cylinders, in stride), an
ellipsoid torso, arms and a head; a cyclist two spoked wheels, a frame and a rider.
Per-object shape parameters in [0, 1] (``shape_params``, 6 columns) vary cabin length,
beltline, chamfer, stride and so on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BOX, CYLINDER, ELLIPSOID = 0, 1, 2
CLUTTER = -2
"""Owner code of static background primitives."""

# Material codes (documentation and the intensity model's range attenuation).
PAINT, GLASS, PLATE, LIGHT, TIRE, CLOTH, SKIN, METAL, CONCRETE, VEGETATION, WOOD = range(11)
RETROREFLECTIVE = (PLATE, LIGHT)
"""Materials whose return falls off less with range (number plates, lamps, signs)."""

N_SHAPE_PARAMS = 6
CLASSES = ("Car", "Van", "Pedestrian", "Cyclist")


@dataclass(frozen=True, eq=False)
class Primitives:
    """A struct-of-arrays set of M primitives.

    Parameters
    ----------
    kind : (M,) int8, ``BOX``, ``CYLINDER`` or ``ELLIPSOID``.
    geom : (M, 7) float64 ``[cx, cy, cz, hx, hy, hz, yaw]``, sensor frame [m], [rad].
    owner : (M,) int64, labelled object index, or ``CLUTTER``.
    material : (M,) int8 material code.
    reflectance : (M,) float64 base reflectance in [0, 1].
    transmit : (M,) float64 probability in [0, 1) that a ray passes through.
    """

    kind: np.ndarray
    geom: np.ndarray
    owner: np.ndarray
    material: np.ndarray
    reflectance: np.ndarray
    transmit: np.ndarray

    def __post_init__(self) -> None:
        m = len(self.kind)
        geom = np.asarray(self.geom, dtype=np.float64).reshape(-1, 7)
        if geom.shape[0] != m:
            raise ValueError(f"Primitives.geom must have shape ({m}, 7), got {geom.shape}")
        if m and not np.all(geom[:, 3:6] > 0):
            raise ValueError("Primitives.geom half extents must be positive, got min "
                             f"{geom[:, 3:6].min()!r}")
        object.__setattr__(self, "geom", geom)
        for name, dtype in (("kind", np.int8), ("owner", np.int64), ("material", np.int8),
                            ("reflectance", np.float64), ("transmit", np.float64)):
            arr = np.asarray(getattr(self, name), dtype=dtype).reshape(-1)
            if arr.shape != (m,):
                raise ValueError(f"Primitives.{name} must have shape ({m},), got {arr.shape}")
            object.__setattr__(self, name, arr)
        if m and not np.all(np.isin(self.kind, (BOX, CYLINDER, ELLIPSOID))):
            raise ValueError(f"Primitives.kind must be 0, 1 or 2, got {np.unique(self.kind)}")
        if m and not (np.all((self.reflectance >= 0) & (self.reflectance <= 1))):
            raise ValueError("Primitives.reflectance must lie in [0, 1]")
        if m and not (np.all((self.transmit >= 0) & (self.transmit < 1))):
            raise ValueError("Primitives.transmit must lie in [0, 1)")

    def __len__(self) -> int:
        return len(self.kind)

    @classmethod
    def _trusted(cls, kind, geom, owner, material, reflectance, transmit) -> Primitives:
        """Construct without validation from arrays this module built itself."""
        obj = object.__new__(cls)
        for name, value, dtype in (("kind", kind, np.int8), ("geom", geom, np.float64),
                                   ("owner", owner, np.int64), ("material", material, np.int8),
                                   ("reflectance", reflectance, np.float64),
                                   ("transmit", transmit, np.float64)):
            object.__setattr__(obj, name, np.asarray(value, dtype=dtype))
        return obj

    @staticmethod
    def empty() -> Primitives:
        return Primitives(np.zeros(0, np.int8), np.zeros((0, 7)), np.zeros(0, np.int64),
                          np.zeros(0, np.int8), np.zeros(0), np.zeros(0))

    @staticmethod
    def concat(parts) -> Primitives:
        parts = [p for p in parts if len(p)]
        if not parts:
            return Primitives.empty()
        if len(parts) == 1:
            return parts[0]
        return Primitives._trusted(*(np.concatenate([getattr(p, f) for p in parts])
                                     for f in ("kind", "geom", "owner", "material",
                                               "reflectance", "transmit")))


class _Builder:
    """Collects primitives given in an object's local frame and places them."""

    def __init__(self) -> None:
        self.rows: list[tuple] = []

    def add(self, kind, local_centre, half, owner, material, refl, transmit=0.0):
        self.rows.append((kind, local_centre, half, owner, material, refl, transmit))

    def build(self, box) -> Primitives:
        """Place local primitives (x along heading, z from the box's bottom) in ``box``."""
        x, y, z, _l, _w, h, yaw = box
        c, s = np.cos(yaw), np.sin(yaw)
        kind, geom, owner, mat, refl, tr = [], [], [], [], [], []
        for k, (lx, ly, lz), half, o, m, r, t in self.rows:
            geom.append([x + c * lx - s * ly, y + s * lx + c * ly, z - h / 2 + lz,
                         *half, yaw])
            kind.append(k)
            owner.append(o)
            mat.append(m)
            refl.append(min(max(r, 0.0), 1.0))
            tr.append(t)
        return Primitives._trusted(np.array(kind), np.array(geom).reshape(-1, 7),
                                   np.array(owner), np.array(mat), np.array(refl),
                                   np.array(tr))


def _car(b: _Builder, l, w, h, u, paint, owner, van: bool) -> None:
    clear = 0.14 + 0.1 * u[0]                       # ground clearance of the body [m]
    wheel_r = min(0.3 + 0.05 * u[1], 0.45 * h)
    axle = l / 2 - (0.7 + 0.25 * u[2]) * l / 4.0     # axle offset from the centre
    for sx in (-1.0, 1.0):
        b.add(BOX, (sx * axle, 0.0, wheel_r),
              (wheel_r * 0.95, w / 2 - 0.01, wheel_r - 0.005), owner, TIRE, 0.06)
    if van:
        hood_l = l * (0.14 + 0.1 * u[3])
        body_l = l - hood_l
        b.add(BOX, (-l / 2 + body_l / 2, 0.0, (clear + h) / 2),
              (body_l / 2, w / 2, (h - clear) / 2), owner, PAINT, paint)
        hood_h = h * (0.42 + 0.1 * u[4])
        b.add(BOX, (l / 2 - hood_l / 2, 0.0, (clear + hood_h) / 2),
              (hood_l / 2 - 0.005, w / 2 - 0.03, (hood_h - clear) / 2), owner, PAINT, paint)
        belt = hood_h
        # windscreen band at the front of the tall body
        b.add(BOX, (-l / 2 + body_l - 0.05, 0.0, (belt + h * 0.92) / 2),
              (0.06, w / 2 - 0.02, (h * 0.92 - belt) / 2), owner, GLASS, 0.05, 0.6)
    else:
        belt = h * (0.48 + 0.1 * u[4])               # beltline height [m]
        # lower body with chamfered corners: the union of a long narrow and a short wide box
        ch = 0.1 + 0.15 * u[5]
        for hx, hy in ((l / 2 - 0.02, w / 2 - ch), (l / 2 - 0.02 - ch, w / 2)):
            b.add(BOX, (0.0, 0.0, (clear + belt) / 2), (hx, hy, (belt - clear) / 2), owner,
                  PAINT, paint)
        cab_l = l * (0.42 + 0.16 * u[3])
        cab_x = -l * (0.02 + 0.08 * u[5])
        roof_t = 0.07
        cab_w = w / 2 - 0.05 - 0.06 * u[1]
        b.add(BOX, (cab_x, 0.0, (belt + h - roof_t) / 2),
              (cab_l / 2, cab_w, (h - roof_t - belt) / 2), owner, GLASS, 0.04, 0.55)
        b.add(BOX, (cab_x, 0.0, h - roof_t / 2),
              (cab_l / 2 - 0.1, cab_w - 0.02, roof_t / 2 - 0.002), owner, PAINT, paint)
    plate_z = clear + 0.2 + 0.15 * u[2]
    for sx in (-1.0, 1.0):
        b.add(BOX, (sx * (l / 2 - 0.015), 0.0, plate_z), (0.015, 0.26, 0.06), owner, PLATE,
              0.95)
    light_z = belt - 0.12
    light_y = w / 2 - (0.1 + 0.15 * u[5] if not van else 0.0) - 0.12
    for sy in (-1.0, 1.0):
        b.add(BOX, (-(l / 2 - 0.015), sy * light_y, light_z), (0.015, 0.1, 0.06),
              owner, LIGHT, 0.8)


def _pedestrian(b: _Builder, l, w, h, u, cloth, owner) -> None:
    leg_r = 0.06 + 0.03 * u[0]
    leg_h = h * (0.45 + 0.05 * u[1])
    stride = (l / 2 - leg_r - 0.02) * u[2]
    for sx, sy in ((1.0, 0.5), (-1.0, -0.5)):
        b.add(CYLINDER, (sx * stride, sy * min(0.2, w / 2 - leg_r), leg_h / 2),
              (leg_r, leg_r, leg_h / 2), owner, CLOTH, cloth)
    head_r = min(0.1 + 0.02 * u[3], h * 0.07)
    torso_top = h - 2 * head_r
    torso_hz = (torso_top - leg_h) / 2 + 0.05
    torso_hx = min(0.12 + 0.06 * u[4], l / 2 - 0.01)
    torso_hy = min(0.17 + 0.06 * u[5], w / 2 - 0.08)
    b.add(ELLIPSOID, (0.0, 0.0, leg_h + torso_hz - 0.05), (torso_hx, torso_hy, torso_hz),
          owner, CLOTH, cloth * 1.1)
    arm_y = min(torso_hy + 0.05, w / 2 - 0.05)
    for sy in (-1.0, 1.0):
        b.add(ELLIPSOID, (0.05 * sy * u[2], sy * arm_y, leg_h + torso_hz),
              (0.05, 0.045, torso_hz * 0.9), owner, CLOTH, cloth)
    b.add(ELLIPSOID, (0.0, 0.0, h - head_r), (head_r * 0.95, head_r * 0.85, head_r), owner,
          SKIN, 0.3 + 0.2 * u[1])


def _bicycle_frame(b: _Builder, l, u0, owner, paint) -> float:
    """Two wheels and the frame of a bicycle of length l; returns the wheel radius."""
    wheel_r = min(0.3 + 0.06 * u0, l / 4)
    for sx in (-1.0, 1.0):
        b.add(ELLIPSOID, (sx * (l / 2 - wheel_r - 0.01), 0.0, wheel_r),
              (wheel_r, 0.03, wheel_r), owner, TIRE, 0.12, 0.45)
    b.add(BOX, (0.0, 0.0, wheel_r + 0.15), (l / 2 - wheel_r - 0.02, 0.03, 0.12), owner,
          METAL, paint)
    return wheel_r


def _cyclist(b: _Builder, l, w, h, u, cloth, owner, paint) -> None:
    wheel_r = _bicycle_frame(b, l, u[0], owner, paint)
    seat_z = wheel_r * 2 + 0.2 + 0.1 * u[1]
    leg_r = 0.06
    for sy in (-1.0, 1.0):
        b.add(CYLINDER, (0.05, sy * 0.12, (seat_z + wheel_r) / 2),
              (leg_r, leg_r, (seat_z - wheel_r) / 2), owner, CLOTH, cloth)
    head_r = min(0.11, h * 0.07)
    torso_top = h - 2 * head_r
    torso_hz = max((torso_top - seat_z) / 2, 0.1)
    b.add(ELLIPSOID, (0.1 + 0.1 * u[2], 0.0, seat_z + torso_hz),
          (0.2, min(0.19, w / 2 - 0.02), torso_hz), owner, CLOTH, cloth)
    b.add(ELLIPSOID, (0.2 + 0.1 * u[2], 0.0, h - head_r), (head_r, head_r * 0.9, head_r),
          owner, SKIN, 0.35)


def object_primitives(boxes, classes, shape_params, reflectance) -> Primitives:
    """Primitives of labelled objects, each inside its label box.

    Parameters
    ----------
    boxes : (N, 7) ``[x, y, z, l, w, h, yaw]``, sensor frame, z the vertical centre.
    classes : (N,) names in ``CLASSES``.
    shape_params : (N, 6) values in [0, 1] choosing proportions.
    reflectance : (N,) base reflectance of the main surface (paint, clothing).

    Returns
    -------
    Primitives, owners 0..N-1 in the order of ``boxes``.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    n = len(boxes)
    u = np.asarray(shape_params, dtype=np.float64).reshape(n, N_SHAPE_PARAMS)
    refl = np.asarray(reflectance, dtype=np.float64).reshape(n)
    parts = []
    for i in range(n):
        cls = str(classes[i])
        b = _Builder()
        l, w, h = boxes[i, 3:6]
        if cls in ("Car", "Van"):
            _car(b, l, w, h, u[i], refl[i], i, van=cls == "Van")
        elif cls == "Pedestrian":
            _pedestrian(b, l, w, h, u[i], refl[i], i)
        elif cls == "Cyclist":
            _cyclist(b, l, w, h, u[i], refl[i], i, paint=0.2 + 0.4 * u[i, 3])
        else:
            raise ValueError(f"classes[{i}] must be one of {CLASSES}, got {cls!r}")
        parts.append(b.build(boxes[i]))
    return Primitives.concat(parts)


# ----------------------------------------------------------------------------- clutter


def truck(box, u, paint) -> Primitives:
    """An unlabelled lorry (KITTI's 'Truck' is not a detection class; seen as clutter it
    teaches the detector that large boxes are not cars): a cab in front of a cargo box.

    Parameters
    ----------
    box : (7,) ``[x, y, z, l, w, h, yaw]``, z the vertical centre.
    u : (3,) shape parameters in [0, 1]; paint : base reflectance.
    """
    b = _Builder()
    l, w, h = box[3:6]
    cab_l = 1.9 + 0.6 * u[0]
    cab_h = h * (0.7 + 0.15 * u[1])
    clear = 0.35
    for x in (l / 2 - cab_l / 2, -l / 2 + 1.2, -l / 2 + 2.5 * (0.5 + u[2] / 2)):
        b.add(BOX, (x, 0.0, 0.5), (0.5, w / 2 - 0.05, 0.5 - 0.005), CLUTTER, TIRE, 0.06)
    b.add(BOX, (l / 2 - cab_l / 2, 0.0, (clear + cab_h) / 2),
          (cab_l / 2 - 0.01, w / 2, (cab_h - clear) / 2), CLUTTER, PAINT, paint)
    b.add(BOX, (l / 2 - 0.05, 0.0, cab_h * 0.75), (0.04, w / 2 - 0.1, cab_h * 0.15), CLUTTER,
          GLASS, 0.04, 0.5)
    cargo_l = l - cab_l - 0.3
    b.add(BOX, (-l / 2 + cargo_l / 2, 0.0, (0.9 + h) / 2), (cargo_l / 2, w / 2, (h - 0.9) / 2),
          CLUTTER, PAINT, min(1.0, paint + 0.2 * u[1]))
    b.add(BOX, (-l / 2 + 0.015, 0.0, 0.6), (0.015, 0.26, 0.06), CLUTTER, PLATE, 0.95)
    return b.build(np.asarray(box, dtype=np.float64))


def bicycle(box, u, paint) -> Primitives:
    """An unlabelled parked bicycle: the cyclist's two spoked wheels and frame without a
    rider, plus handlebars and a saddle (clutter that teaches the detector that a
    bicycle alone is not a cyclist).

    Parameters
    ----------
    box : (7,) ``[x, y, z, l, w, h, yaw]``, z the vertical centre (h about 1.0 m).
    u : (2,) shape parameters in [0, 1]; paint : frame reflectance.
    """
    b = _Builder()
    l, h = box[3], box[5]
    wheel_r = _bicycle_frame(b, l, u[0], CLUTTER, paint)
    top = max(h - 0.03, wheel_r * 2 + 0.1)
    b.add(BOX, (-0.15 - 0.1 * u[1], 0.0, top - 0.05), (0.12, 0.07, 0.03), CLUTTER, CLOTH,
          0.1)
    b.add(BOX, (l / 2 - wheel_r - 0.05, 0.0, top), (0.02, 0.27, 0.02), CLUTTER, METAL,
          paint)
    return b.build(np.asarray(box, dtype=np.float64))


def _clutter(kind, geom, material, refl, transmit=0.0) -> Primitives:
    geom = np.atleast_2d(np.asarray(geom, dtype=np.float64))
    m = len(geom)
    return Primitives._trusted(np.full(m, kind), geom.reshape(m, 7), np.full(m, CLUTTER),
                               np.full(m, material), np.full(m, refl), np.full(m, transmit))


def wall(x0, y0, x1, y1, z_bottom, height, thickness=0.3, refl=0.3, material=CONCRETE,
         segment=8.0) -> Primitives:
    """A straight wall (facade, noise barrier, fence, curb) from (x0, y0) to (x1, y1),
    split into pieces of at most ``segment`` metres so azimuth culling stays tight."""
    length = float(np.hypot(x1 - x0, y1 - y0))
    if not length > 0:
        raise ValueError(f"wall length must be positive, got {length!r}")
    n = max(1, int(np.ceil(length / segment)))
    f = (np.arange(n) + 0.5) / n
    yaw = np.arctan2(y1 - y0, x1 - x0)
    geom = np.c_[x0 + f * (x1 - x0), y0 + f * (y1 - y0), np.full(n, z_bottom + height / 2),
                 np.full(n, length / n / 2), np.full(n, thickness / 2),
                 np.full(n, height / 2), np.full(n, yaw)]
    return _clutter(BOX, geom, material, refl)


def pole(x, y, z_bottom, height, radius=0.1, refl=0.35) -> Primitives:
    """A vertical pole (street lamp, sign post)."""
    return _clutter(CYLINDER, [x, y, z_bottom + height / 2, radius, radius, height / 2, 0.0],
                    METAL, refl)


def tree(x, y, z_bottom, trunk_height, crown_radius, crown_height, trunk_radius=0.15,
         refl_trunk=0.25, refl_crown=0.15) -> Primitives:
    """A tree: a trunk cylinder under a porous crown ellipsoid."""
    trunk = _clutter(CYLINDER, [x, y, z_bottom + trunk_height / 2, trunk_radius, trunk_radius,
                                trunk_height / 2 + 0.1, 0.0], WOOD, refl_trunk)
    crown = _clutter(ELLIPSOID, [x, y, z_bottom + trunk_height + crown_height / 2,
                                 crown_radius, crown_radius, crown_height / 2, 0.0],
                     VEGETATION, refl_crown, 0.35)
    return Primitives.concat([trunk, crown])


def bush(x, y, z_bottom, rx, ry, height, yaw=0.0, refl=0.15) -> Primitives:
    """A porous vegetation blob (hedge, bush) resting on the ground."""
    return _clutter(ELLIPSOID, [x, y, z_bottom + height / 2, rx, ry, height / 2, yaw],
                    VEGETATION, refl, 0.3)


def guard_rail(x0, x1, y, z_bottom, refl=0.4, post_spacing=4.0) -> Primitives:
    """A highway guard rail along x at lateral offset y: a rail band on posts."""
    rail = wall(x0, y, x1, y, z_bottom + 0.45, 0.32, thickness=0.1, refl=refl,
                material=METAL, segment=10.0)
    xs = np.arange(x0, x1, post_spacing)
    posts = np.c_[xs, np.full(len(xs), y), np.full(len(xs), z_bottom + 0.35),
                  np.full(len(xs), 0.06), np.full(len(xs), 0.06), np.full(len(xs), 0.35),
                  np.zeros(len(xs))]
    return Primitives.concat([rail, _clutter(BOX, posts, METAL, refl * 0.8)])
