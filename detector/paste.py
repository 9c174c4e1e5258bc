"""Copy-paste augmentation: pedestrians and cyclists, with their points, from other
training frames onto the ground of the frame being trained on (``docs/design.md``,
detector training).

Objects are collected as training goes (:class:`ObjectBank`: every frame read for
training gives its pedestrians and cyclists with enough points), so no pass over the
data is needed before training. A pasted object is turned about the sensor's z axis
only, which keeps its range and hence a point density and beam pattern the sensor
could have produced; it is lifted onto the target frame's local ground (a low
percentile of the nearby points' heights) and placed only where it overlaps no
labelled object and the target frame has almost no points above the ground inside
its footprint (so it does not stand inside a wall, a car or a bush); those few are
removed, the ground returns under it kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from detector.kitti_boxes import points_in_boxes

__all__ = ["ObjectBank", "paste_objects", "box_point_counts"]

_CLEARANCE = 0.15  # [m] above a box's bottom that counts as off the ground


class _SortedPoints:
    """A scan whose points are tested against one box only within the box's bounding
    square (a box holds a few hundredths of a scan)."""

    def __init__(self, points: np.ndarray):
        self.xy = np.asarray(points[:, :2], dtype=np.float32)
        self.points = points

    def inside(self, box: np.ndarray) -> np.ndarray:
        """Indices (into the scan) of the points inside velodyne box (7,)."""
        r = 0.5 * float(np.hypot(box[3], box[4])) + 1e-3
        cand = np.where((np.abs(self.xy[:, 0] - box[0]) <= r)
                        & (np.abs(self.xy[:, 1] - box[1]) <= r))[0]
        if cand.size == 0:
            return cand
        return cand[points_in_boxes(self.points[cand, :3], box[None])[0]]


def box_point_counts(points: np.ndarray, boxes7: np.ndarray) -> np.ndarray:
    """(G,) number of points inside each velodyne box (G, 7) ``[x, y, z, l, w, h, yaw]``
    and more than 0.15 m above its bottom (ground returns do not count)."""
    b = np.asarray(boxes7, dtype=np.float64).reshape(-1, 7)
    if len(b) == 0 or len(points) == 0:
        return np.zeros(len(b), dtype=np.int64)
    raised = b.copy()
    raised[:, 2] += _CLEARANCE / 2
    raised[:, 5] = np.maximum(raised[:, 5] - _CLEARANCE, 1e-3)
    sp = _SortedPoints(points)
    return np.array([sp.inside(box).size for box in raised], dtype=np.int64)


@dataclass
class _Entry:
    points: np.ndarray  # (n, 4) sensor frame, as scanned
    box: np.ndarray  # (7,) velodyne box
    label: int


@dataclass
class ObjectBank:
    """Pedestrians and cyclists seen so far, with their points.

    classes : class indices collected (1 pedestrian, 2 cyclist).
    min_points : fewest points (off the ground) an object needs to be kept.
    capacity : objects kept per class (the oldest are replaced).
    """

    classes: tuple[int, ...] = (1, 2)
    min_points: int = 10
    capacity: int = 1500
    _items: dict = field(default_factory=dict)
    _next: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return sum(len(v) for v in self._items.values())

    def add_frame(self, points: np.ndarray, boxes7: np.ndarray, labels: np.ndarray,
                  counts: np.ndarray) -> None:
        """Keep the frame's objects of the bank's classes with ``counts >= min_points``."""
        sp = None
        for k in np.where(np.isin(labels, self.classes) & (counts >= self.min_points))[0]:
            sp = sp or _SortedPoints(points)
            entry = _Entry(points[sp.inside(boxes7[k])].copy(), boxes7[k].copy(),
                           int(labels[k]))
            items = self._items.setdefault(entry.label, [])
            if len(items) < self.capacity:
                items.append(entry)
            else:
                i = self._next.get(entry.label, 0)
                items[i] = entry
                self._next[entry.label] = (i + 1) % self.capacity

    def draw(self, rng: np.random.Generator) -> _Entry | None:
        """One object, its class drawn uniformly among the classes the bank holds."""
        held = [c for c in self.classes if self._items.get(c)]
        if not held:
            return None
        items = self._items[held[int(rng.integers(len(held)))]]
        return items[int(rng.integers(len(items)))]


def _local_ground(points: np.ndarray, x: float, y: float, radius: float = 1.5,
                  min_support: int = 5) -> float | None:
    """Ground height near (x, y): the 10th percentile of nearby points' z, or None."""
    d2 = (points[:, 0] - x) ** 2 + (points[:, 1] - y) ** 2
    z = points[d2 < radius ** 2, 2]
    if z.size < min_support:
        return None
    return float(np.percentile(z, 10))


def _footprint_overlaps(box: np.ndarray, others: np.ndarray, gap: float = 0.3) -> bool:
    """Whether box (7,)'s circumscribed circle, widened by ``gap``, meets any of
    others' (M, 7)."""
    if len(others) == 0:
        return False
    r = 0.5 * np.hypot(box[3], box[4]) + 0.5 * np.hypot(others[:, 3], others[:, 4]) + gap
    return bool(np.any(np.hypot(others[:, 0] - box[0], others[:, 1] - box[1]) < r))


def paste_objects(points: np.ndarray, boxes7: np.ndarray, labels: np.ndarray,
                  bank: ObjectBank, count: int, rng: np.random.Generator,
                  max_azimuth: float = np.pi / 4, tries: int = 6
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Paste up to ``count`` bank objects into a frame.

    Parameters
    ----------
    points : (N, 4) the frame's scan; boxes7 : (G, 7) its velodyne boxes (every
        labelled object, so that none is pasted over); labels : (G,) their classes.
    max_azimuth : pasted objects land within this azimuth of the sensor's x axis [rad].
    tries : placements tried per object.

    Returns the new points, boxes (G + k, 7) and labels (G + k,).
    """
    pts, boxes, labs = points, np.asarray(boxes7, dtype=np.float64).reshape(-1, 7), labels
    for _ in range(int(count)):
        entry = bank.draw(rng)
        if entry is None:
            break
        az0 = float(np.arctan2(entry.box[1], entry.box[0]))
        for _ in range(tries):
            turn = rng.uniform(-max_azimuth, max_azimuth) - az0
            c, s = np.cos(turn), np.sin(turn)
            box = entry.box.copy()
            bx, by = entry.box[0], entry.box[1]
            box[0], box[1] = c * bx - s * by, s * bx + c * by
            box[6] = entry.box[6] + turn
            if _footprint_overlaps(box, boxes):
                continue
            ground = _local_ground(pts, box[0], box[1])
            if ground is None:
                continue
            dz = ground - (entry.box[2] - entry.box[5] / 2)
            box[2] += dz
            column = box.copy()
            column[2], column[5] = ground + 1.5, 3.0  # from the ground up to 3 m
            cand = np.where((np.abs(pts[:, 0] - box[0]) < 1.5)
                            & (np.abs(pts[:, 1] - box[1]) < 1.5))[0]
            cand = cand[points_in_boxes(pts[cand, :3], column[None])[0]]
            raised = cand[pts[cand, 2] > ground + 0.2]
            if raised.size > 2:
                continue
            inside = np.zeros(len(pts), bool)
            inside[raised] = True
            obj = entry.points.copy()
            ox, oy = obj[:, 0].copy(), obj[:, 1].copy()
            obj[:, 0], obj[:, 1] = c * ox - s * oy, s * ox + c * oy
            obj[:, 2] += dz
            pts = np.concatenate([pts[~inside], obj.astype(pts.dtype)], 0)
            boxes = np.concatenate([boxes, box[None]], 0)
            labs = np.concatenate([labs, [entry.label]]).astype(np.int64)
            break
    return pts, boxes, labs
