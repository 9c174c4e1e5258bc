"""The one module that touches python-fcl.

2-D polygons become convex prisms (``fcl.Convex``) of height :data:`PRISM_HEIGHT`
standing on the plane z = 0; rectangles may also be ``fcl.Box`` objects. Every query
builds a fresh ``CollisionRequest`` and ``CollisionResult`` (a reused result keeps the
contacts of earlier queries) with the GJK solver pinned to :data:`GJK_SOLVER`.

Time layers: a planner checks hulls and ego footprints per time step. Step ``t`` lives
in its own slab of z, ``[t * LAYER_SPACING, t * LAYER_SPACING + PRISM_HEIGHT]``, so one
broadphase over all steps never pairs objects of different steps. Objects in a
:class:`Broadphase` are told apart in its callbacks by a small per-object z offset (the
callback receives fresh wrappers, not the registered Python objects): hull objects sit
``code * Z_CODE_STEP`` above their slab, ego objects ``(code + 1) * Z_CODE_STEP`` below,
both far less than the prism height, so the slabs still overlap fully in z.

The rest of the library speaks numpy and shapely; python-fcl's camelCase stays here.
"""

from __future__ import annotations

from collections.abc import Hashable
from functools import lru_cache

import fcl
import numpy as np

#: GJK solver used for every narrowphase query. The independent solver counts exact
#: contact (touching faces) as a collision, as shapely's ``intersects`` does; libccd's
#: does not (a 1 x 1 square resting on another measures no collision under libccd).
GJK_SOLVER = fcl.GJKSolverType.GST_INDEP

#: Height of the prisms that stand for 2-D polygons [m]. Any positive value serves.
PRISM_HEIGHT = 1.0

#: z distance between the slabs of consecutive time layers [m].
LAYER_SPACING = 4.0

#: z offset per identification code [m]; 2**18 codes per side stay below 0.25 m.
Z_CODE_STEP = 2.0**-20
MAX_CODES = 2**18


@lru_cache(maxsize=256)
def _prism_faces(k: int) -> tuple[int, tuple[int, ...]]:
    """Face count and flattened face list of a prism over a CCW k-gon (outward normals)."""
    faces = [k, *range(k - 1, -1, -1), k, *range(k, 2 * k)]
    for i in range(k):
        j = (i + 1) % k
        faces += [4, i, j, k + j, k + i]
    return k + 2, tuple(faces)


def convex_prism(vertices: np.ndarray, height: float = PRISM_HEIGHT) -> fcl.Convex:
    """A prism over a CCW convex polygon, from z = 0 to z = height.

    Parameters
    ----------
    vertices : numpy.ndarray, shape (K, 2)
        Counter-clockwise convex polygon (see :func:`uncertain_objects.geometry.as_polygon`)
        [m].
    height : float
        Prism height [m].
    """
    v = np.asarray(vertices, dtype=np.float64)
    k = len(v)
    verts = np.empty((2 * k, 3))
    verts[:k, :2] = v
    verts[k:, :2] = v
    verts[:k, 2] = 0.0
    verts[k:, 2] = height
    num_faces, faces = _prism_faces(k)
    return fcl.Convex(list(verts), num_faces, faces)


def box_geometry(length: float, width: float, height: float = PRISM_HEIGHT) -> fcl.Box:
    """An fcl box of the given extents [m], centred at its origin."""
    return fcl.Box(float(length), float(width), float(height))


def _rotation_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def layer_base(layer: int, code: int, ego: bool) -> float:
    """z of the bottom of an object's slab, identification offset included [m]."""
    if not 0 <= code < MAX_CODES:
        raise ValueError(f"code must lie in [0, {MAX_CODES}), got {code}")
    offset = -(code + 1) * Z_CODE_STEP if ego else code * Z_CODE_STEP
    return layer * LAYER_SPACING + offset


def prism_object(vertices: np.ndarray, layer: int = 0, code: int = 0,
                 ego: bool = False) -> fcl.CollisionObject:
    """A collision object for a convex polygon, placed in a time layer."""
    geom = convex_prism(vertices)
    tf = fcl.Transform(np.array([0.0, 0.0, layer_base(layer, code, ego)]))
    return fcl.CollisionObject(geom, tf)


def box_object(geometry: fcl.Box, x: float, y: float, yaw: float, layer: int = 0,
               code: int = 0, ego: bool = False) -> fcl.CollisionObject:
    """A collision object for a box geometry with its centre at (x, y), turned by yaw."""
    obj = fcl.CollisionObject(geometry, fcl.Transform())
    set_box_pose(obj, x, y, yaw, layer, code, ego)
    return obj


def set_box_pose(obj: fcl.CollisionObject, x: float, y: float, yaw: float, layer: int = 0,
                 code: int = 0, ego: bool = False) -> None:
    """Move a box object (centred geometry) to a new pose without rebuilding it."""
    z = layer_base(layer, code, ego) + 0.5 * PRISM_HEIGHT
    obj.setTransform(fcl.Transform(_rotation_z(yaw), np.array([x, y, z])))


def aabb_object(lo: np.ndarray, hi: np.ndarray, layer: int = 0, code: int = 0,
                ego: bool = False) -> fcl.CollisionObject:
    """An axis-aligned box object spanning [lo, hi] in x-y: a cheap broadphase proxy."""
    ext = np.maximum(np.asarray(hi, float) - np.asarray(lo, float), 1e-9)
    centre = 0.5 * (np.asarray(hi, float) + np.asarray(lo, float))
    z = layer_base(layer, code, ego) + 0.5 * PRISM_HEIGHT
    return fcl.CollisionObject(
        fcl.Box(float(ext[0]), float(ext[1]), PRISM_HEIGHT),
        fcl.Transform(np.array([centre[0], centre[1], z])),
    )


def collide(o1: fcl.CollisionObject, o2: fcl.CollisionObject) -> bool:
    """Narrowphase collision of two objects, with a fresh request and result."""
    request = fcl.CollisionRequest(num_max_contacts=1, enable_contact=False,
                                   gjk_solver_type=GJK_SOLVER)
    result = fcl.CollisionResult()
    fcl.collide(o1, o2, request, result)
    return bool(result.is_collision)


def collide_polygons(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two normalised convex polygons (K, 2) meet, by FCL on prisms."""
    return collide(prism_object(a), prism_object(b))


class Broadphase:
    """An FCL dynamic AABB tree over keyed objects.

    Objects must be made by this module's ``*_object`` functions with a (layer, code,
    ego) that is unique per object: the callback identifies objects by their z.
    """

    def __init__(self) -> None:
        self._manager = fcl.DynamicAABBTreeCollisionManager()
        self._keys: dict[float, Hashable] = {}
        self._objects: list[fcl.CollisionObject] = []

    def add(self, objects: list[fcl.CollisionObject], keys: list[Hashable]) -> None:
        """Register objects with their keys (call :meth:`setup` afterwards)."""
        if len(objects) != len(keys):
            raise ValueError(f"objects and keys differ in length: {len(objects)} != {len(keys)}")
        for obj, key in zip(objects, keys):
            z = float(obj.getTranslation()[2])
            if z in self._keys:
                raise ValueError(f"two objects share the identification z {z!r}")
            self._keys[z] = key
        self._objects.extend(objects)
        self._manager.registerObjects(objects)

    def setup(self) -> None:
        """Build the tree after registration."""
        self._manager.setup()

    def update(self) -> None:
        """Refit the tree after objects were moved with ``set_box_pose``."""
        self._manager.update()

    def __len__(self) -> int:
        return len(self._objects)

    def candidate_pairs(self, other: Broadphase) -> list[tuple[Hashable, Hashable]]:
        """Key pairs (key in self, key in other) whose AABBs overlap."""
        if not self._objects or not other._objects:
            return []
        pairs: list[tuple[Hashable, Hashable]] = []
        mine, theirs = self._keys, other._keys

        def callback(o1: fcl.CollisionObject, o2: fcl.CollisionObject, data: list) -> bool:
            z1 = float(o1.getTranslation()[2])
            z2 = float(o2.getTranslation()[2])
            if z1 in mine and z2 in theirs:
                data.append((mine[z1], theirs[z2]))
            else:
                data.append((mine[z2], theirs[z1]))
            return False

        self._manager.collide(other._manager, pairs, callback)
        return pairs
