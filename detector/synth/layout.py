"""Placing objects and clutter in a scene without overlap (road frame).

Positions are generated in the road's own frame (x along the road, the sensor at the
origin) with the ground at z = 0; :func:`detector.synth.scenes.finish` turns the result into
the sensor frame and puts it on the ground surface.
"""

from __future__ import annotations

import numpy as np

from detector.synth.shapes import Primitives

SPAWN_RANGE = 75.0
"""Objects are placed within this horizontal distance of the sensor [m]."""

SIZE_STATS = {  # class: (mean l, w, h), (std l, w, h), (min l, w, h), (max l, w, h)
    "Car": ((3.88, 1.63, 1.53), (0.43, 0.10, 0.14), (2.8, 1.35, 1.2), (5.2, 2.0, 2.0)),
    "Van": ((5.08, 1.90, 2.21), (0.46, 0.14, 0.32), (4.0, 1.6, 1.7), (6.2, 2.3, 2.9)),
    "Pedestrian": ((0.84, 0.66, 1.76), (0.23, 0.14, 0.11), (0.45, 0.4, 1.2), (1.3, 1.0, 2.0)),
    "Cyclist": ((1.76, 0.60, 1.74), (0.18, 0.12, 0.09), (1.4, 0.45, 1.45), (2.1, 0.9, 2.0)),
}
_EGO = np.array([-0.9, 0.0, 0.0, 5.2, 2.2, 2.0, 0.0])  # sensor's own vehicle footprint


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


class Layout:
    """Places objects in the road frame without overlap; ``yaw`` is the road's heading
    in the sensor frame (applied by :func:`detector.synth.scenes.finish`)."""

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
