"""The one module that touches python-fcl.

2-D polygons become convex prisms (``fcl.Convex``) of height :data:`PRISM_HEIGHT`
standing on the plane z = 0. Every narrowphase query builds a fresh
``CollisionRequest`` and ``CollisionResult`` (a reused result keeps the contacts of
earlier queries) with the GJK solver pinned to :data:`GJK_SOLVER`, on prisms placed at
z = 0 only: python-fcl 0.7's GST_INDEP solver misses real overlaps of ``fcl.Box``
objects and of objects with small z offsets.

Broadphase: :class:`ProxyTree` holds axis-aligned ``fcl.Box`` proxies, the hull side's
in an FCL dynamic AABB tree that each ego-side proxy is queried against; proxies take
part in broadphase queries only, never in a narrowphase. Time layers: step ``t`` lives
in its own slab of z, ``[t * LAYER_SPACING, t * LAYER_SPACING + PRISM_HEIGHT]``; a proxy
for steps ``a .. b - 1`` spans the slabs of those steps, so a query pairs only proxies
whose step ranges share a step. Proxies are told apart in the tree's callback by a
small z offset of their centre (the callback receives fresh wrappers, not the
registered Python objects): hull-side proxies sit ``code * Z_CODE_STEP`` above their
range's centre, ego-side ones ``(code + 1) * Z_CODE_STEP`` below, both far less than
the slab gap.

The rest of the library speaks numpy and shapely; python-fcl's camelCase stays here.
"""

from __future__ import annotations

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




class ProxyTree:
    """Axis-aligned proxy boxes over time-step ranges in an FCL dynamic AABB tree.

    Parameters
    ----------
    lo, hi : numpy.ndarray, shape (N, 2)
        Corners of each proxy's box in x and y [m]. Boxes are grown by a relative
        1e-9 so that FCL's round-off never drops a touching pair.
    first, last : numpy.ndarray of int, shape (N,)
        Each proxy covers time steps ``first .. last - 1`` (``last > first``).
    ego : bool
        Which side of a query the proxies are on (their z offsets differ in sign, so
        the two sides never share an identification z). Ego-side proxies are only
        queried against a hull-side tree, one by one, and are not put in a tree.
    """

    def __init__(self, lo: np.ndarray, hi: np.ndarray, first: np.ndarray, last: np.ndarray,
                 ego: bool = False) -> None:
        self._ego = ego
        ext, centre = self._layout(lo, hi, first, last)
        box, obj = fcl.Box, fcl.CollisionObject
        self._boxes = [box(ex, ey, ez) for ex, ey, ez in ext.tolist()]
        objects = []
        for g, c in zip(self._boxes, centre):
            o = obj(g)
            o.setTranslation(c)
            objects.append(o)
        self._objects = objects
        self._index(centre[:, 2])
        self._z = centre[:, 2]
        self._manager = None
        if objects and not ego:
            self._manager = fcl.DynamicAABBTreeCollisionManager()
            self._manager.registerObjects(objects)
            self._manager.setup()

    def _layout(self, lo, hi, first, last) -> tuple[np.ndarray, np.ndarray]:
        """Extents and centres (N, 3) of the proxies' boxes, identification z included."""
        lo = np.asarray(lo, dtype=np.float64).reshape(-1, 2)
        hi = np.asarray(hi, dtype=np.float64).reshape(-1, 2)
        n = len(lo)
        if n >= MAX_CODES:
            raise ValueError(f"a proxy tree holds at most {MAX_CODES - 1} boxes, got {n}")
        first = np.asarray(first, dtype=np.int64)
        last = np.asarray(last, dtype=np.int64)
        codes = np.arange(n)
        grow = 1e-9 * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))
        ext = np.empty((n, 3))
        ext[:, :2] = np.maximum(hi - lo, 0.0) + 2.0 * grow
        ext[:, 2] = (last - first - 1) * LAYER_SPACING + PRISM_HEIGHT
        centre = np.empty((n, 3))
        centre[:, :2] = 0.5 * (lo + hi)
        offset = -(codes + 1) * Z_CODE_STEP if self._ego else codes * Z_CODE_STEP
        centre[:, 2] = 0.5 * (first + last - 1) * LAYER_SPACING + 0.5 * PRISM_HEIGHT + offset
        return ext, centre

    def _index(self, z: np.ndarray) -> None:
        # Callback z values are looked up here (python-fcl returns the exact doubles).
        self._order = np.argsort(z, kind="stable")
        self._z_sorted = z[self._order]
        if len(z) > 1 and (np.diff(self._z_sorted) == 0).any():
            raise ValueError("two proxies share an identification z")

    def move(self, lo: np.ndarray, hi: np.ndarray, first: np.ndarray, last: np.ndarray) -> bool:
        """Resize and move the proxies to new boxes, as many as before (a tree is refitted).

        Returns False, changing nothing, when the number of boxes differs.
        """
        if len(lo) != len(self._objects):
            return False
        ext, centre = self._layout(lo, hi, first, last)
        for g, o, e, c in zip(self._boxes, self._objects, ext.tolist(), centre):
            g.side = e
            g.computeLocalAABB()
            o.setTranslation(c)  # recomputes the object's AABB from the box's
        self._index(centre[:, 2])
        self._z = centre[:, 2]
        if self._manager is not None:
            self._manager.update()
        return True

    def __len__(self) -> int:
        return len(self._objects)

    def _lookup(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        i = np.minimum(np.searchsorted(self._z_sorted, z), len(self._z_sorted) - 1)
        return self._order[i], self._z_sorted[i] == z

    def candidate_pairs(self, other: ProxyTree) -> tuple[np.ndarray, np.ndarray]:
        """Indices (into self, into other) of proxy pairs whose boxes overlap.

        Each of the other side's proxies is queried against this tree (a hull-side
        one), so the callback reads only the z of the tree's object.
        """
        if not self._objects or not other._objects:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty
        if self._manager is None:
            raise ValueError("candidate pairs are found from the hull-side (ego=False) tree")
        zs: list = []
        append = zs.append
        query_z = [0.0]  # z of the object being queried

        def callback(o1: fcl.CollisionObject, o2: fcl.CollisionObject, _data) -> bool:
            z = o1.getTranslation()[2]
            # FCL passes (tree object, query object); accept the other order all the same.
            append(o2.getTranslation()[2] if z == query_z[0] else z)
            return False

        collide = self._manager.collide
        counts = []
        for obj, z in zip(other._objects, other._z.tolist()):
            query_z[0] = z
            before = len(zs)
            collide(obj, None, callback)
            counts.append(len(zs) - before)
        own, found = self._lookup(np.array(zs, dtype=np.float64))
        if not found.all():
            raise RuntimeError("FCL reported an object that is not in the tree")
        return own.astype(np.int64), np.repeat(np.arange(len(other._objects)), counts)
