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


def layer_bases(layers: np.ndarray, codes: np.ndarray, ego: bool) -> np.ndarray:
    """z of the bottom of each object's slab, identification offset included [m]."""
    layers = np.asarray(layers, dtype=np.int64)
    codes = np.asarray(codes, dtype=np.int64)
    if codes.size and (codes.min() < 0 or codes.max() >= MAX_CODES):
        raise ValueError(f"codes must lie in [0, {MAX_CODES}), got {codes.min()}..{codes.max()}")
    offset = -(codes + 1) * Z_CODE_STEP if ego else codes * Z_CODE_STEP
    return layers * LAYER_SPACING + offset


def layer_base(layer: int, code: int, ego: bool) -> float:
    """Scalar :func:`layer_bases`."""
    return float(layer_bases(np.array([layer]), np.array([code]), ego)[0])


def prism_object(vertices: np.ndarray, layer: int = 0, code: int = 0,
                 ego: bool = False) -> fcl.CollisionObject:
    """A collision object for a convex polygon, placed in a time layer."""
    geom = convex_prism(vertices)
    tf = fcl.Transform(np.array([0.0, 0.0, layer_base(layer, code, ego)]))
    return fcl.CollisionObject(geom, tf)


def _box_transforms(poses: np.ndarray, layers: np.ndarray, codes: np.ndarray,
                    ego: bool) -> tuple[np.ndarray, np.ndarray]:
    poses = np.asarray(poses, dtype=np.float64)
    n = len(poses)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    rot = np.zeros((n, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1] = c, -s, s, c
    rot[:, 2, 2] = 1.0
    trans = np.empty((n, 3))
    trans[:, :2] = poses[:, :2]
    trans[:, 2] = layer_bases(layers, codes, ego) + 0.5 * PRISM_HEIGHT
    return rot, trans


def box_objects(geometry: fcl.Box, poses: np.ndarray, layers: np.ndarray, codes: np.ndarray,
                ego: bool = False) -> tuple[list[fcl.CollisionObject], np.ndarray]:
    """Objects sharing one box geometry at poses (N, 3) = (x, y, yaw), with their z (N,)."""
    rot, trans = _box_transforms(poses, layers, codes, ego)
    objs = [fcl.CollisionObject(geometry, fcl.Transform(r, t)) for r, t in zip(rot, trans)]
    return objs, trans[:, 2]


def set_box_poses(objects: list[fcl.CollisionObject], poses: np.ndarray, layers: np.ndarray,
                  codes: np.ndarray, ego: bool = False) -> None:
    """Move box objects to poses (N, 3) = (x, y, yaw) without rebuilding them."""
    rot, trans = _box_transforms(poses, layers, codes, ego)
    for obj, r, t in zip(objects, rot, trans):
        obj.setTransform(fcl.Transform(r, t))


def aabb_objects(lo: np.ndarray, hi: np.ndarray, layers: np.ndarray,
                 codes: np.ndarray) -> tuple[list[fcl.CollisionObject], np.ndarray]:
    """Hull proxies: axis-aligned boxes spanning [lo, hi] (N, 2), with their z (N,)."""
    ext = np.maximum(np.asarray(hi, float) - np.asarray(lo, float), 1e-9)
    centre = np.empty((len(ext), 3))
    centre[:, :2] = 0.5 * (np.asarray(hi, float) + np.asarray(lo, float))
    centre[:, 2] = layer_bases(layers, codes, False) + 0.5 * PRISM_HEIGHT
    objs = [fcl.CollisionObject(fcl.Box(ex, ey, PRISM_HEIGHT), fcl.Transform(centre[i]))
            for i, (ex, ey) in enumerate(ext.tolist())]
    return objs, centre[:, 2]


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

    Objects must be made by this module's ``*_object(s)`` functions with a (layer, code,
    ego) that is unique per object: the callback identifies objects by their z.
    """

    def __init__(self) -> None:
        self._manager = fcl.DynamicAABBTreeCollisionManager()
        self._keys: dict[float, Hashable] = {}
        self._objects: list[fcl.CollisionObject] = []

    def add(self, objects: list[fcl.CollisionObject], keys: list[Hashable],
            zs: np.ndarray | None = None) -> None:
        """Register objects with their keys (call :meth:`setup` afterwards).

        ``zs`` are the objects' translation z as set (read back from FCL when omitted).
        """
        if len(objects) != len(keys):
            raise ValueError(f"objects and keys differ in length: {len(objects)} != {len(keys)}")
        if zs is None:
            zs = [float(obj.getTranslation()[2]) for obj in objects]
        else:
            zs = np.asarray(zs, dtype=np.float64).tolist()
        before = len(self._keys)
        self._keys.update(zip(zs, keys))
        if len(self._keys) != before + len(objects):
            raise ValueError("two objects share an identification z")
        self._objects.extend(objects)
        self._manager.registerObjects(objects)

    def setup(self) -> None:
        """Build the tree after registration."""
        self._manager.setup()

    def update(self) -> None:
        """Refit the tree after objects were moved with :func:`set_box_poses`."""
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
