"""Rotated bird's-eye-view IoU and non-maximum suppression, vectorised in numpy.

A BEV box is a row ``[x, y, l, w, yaw]``: centre (x, y) [m], length l [m] along the
heading yaw [rad] (counter-clockwise from +x), width w [m] across it. Any right-handed
(or consistently mirrored) ground-plane frame serves, since IoU does not change under a
rigid motion or a reflection applied to both boxes; the project uses the sensor frame.

The intersection of two rectangles is found by Sutherland-Hodgman clipping of one by
the four edges of the other, batched over all pairs: each polygon is a fixed number of
vertex slots, slots past the polygon's last vertex repeat that vertex (zero-length
edges add no area), and every clip stage compacts its output with a stable sort. A
circumscribed-circle and axis-aligned-box prefilter skips the pairs that cannot meet.
"""

from __future__ import annotations

import functools

import numpy as np

from uncertain_objects.boxes import box_corners

__all__ = ["bev_corners", "bev_iou", "bev_iou_paired", "rotated_nms"]

# Pairs clipped per batch: bounds the memory of the (pairs, slots, 2) work arrays.
_CHUNK = 32768
# Relative tolerance of the inside test: vertices within it of a clip line count as
# inside, so rounding noise along shared edges creates no spurious crossings.
_REL_TOL = 1e-12
# rotated_nms clips all candidate pairs at once up to this many per box, else per step.
_NMS_BATCH_PAIRS_PER_BOX = 32


def _check_boxes(name: str, boxes) -> np.ndarray:
    arr = np.asarray(boxes, dtype=np.float64)
    if arr.ndim == 1 and arr.shape == (5,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 5:
        raise ValueError(f"{name} must have shape (N, 5) [x, y, l, w, yaw], got {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be finite, got {arr[i, j]!r} at row {i}, column {j}")
    neg = arr[:, 2:4] < 0
    if neg.any():
        i, j = (int(k) for k in np.argwhere(neg)[0])
        field = "l" if j == 0 else "w"
        raise ValueError(f"{name}[{i}] {field} must be >= 0 [m], got {arr[i, 2 + j]!r}")
    return arr


def bev_corners(boxes) -> np.ndarray:
    """Corners of BEV boxes, counter-clockwise.

    Parameters
    ----------
    boxes : (N, 5) array ``[x, y, l, w, yaw]`` [m, m, m, m, rad].

    Returns
    -------
    (N, 4, 2) array of corner coordinates [m], counter-clockwise from the front-right
    corner (:func:`uncertain_objects.boxes.box_corners`, the one vertex order).

    Examples
    --------
    >>> bev_corners([[0.0, 0.0, 2.0, 1.0, 0.0]])[0].tolist()
    [[1.0, -0.5], [1.0, 0.5], [-1.0, 0.5], [-1.0, -0.5]]
    """
    b = _check_boxes("boxes", boxes)
    return _corners(b)


def _corners(b: np.ndarray) -> np.ndarray:
    return box_corners(b[:, 0], b[:, 1], b[:, 4], b[:, 2], b[:, 3])


@functools.cache
def _compaction_table(width: int) -> np.ndarray:
    """For every pattern of ``width`` valid flags (bit i = slot i), the slots to gather:
    the valid ones in order, then the last valid one repeated, ``width // 2 + 1`` in all
    (slot 0 throughout when none is valid)."""
    codes = np.arange(1 << width)
    valid = (codes[:, None] >> np.arange(width)) & 1 == 1
    order = np.argsort(~valid, axis=1, kind="stable")[:, : width // 2 + 1]
    count = valid.sum(axis=1)
    last = order[codes, np.clip(count - 1, 0, width // 2)]  # more than k + 1 cannot occur
    fill = np.arange(width // 2 + 1)[None, :] >= count[:, None]
    return np.where(fill, last[:, None], order)


def _clip(x: np.ndarray, y: np.ndarray, d: np.ndarray, tol: np.ndarray):
    """Clip convex polygons by one half-plane each.

    ``x, y`` (P, K) vertex slots; ``d`` (P, K) signed distance of each vertex to the
    clip line, positive inside; ``tol`` (P,) slack of the inside test. Returns (P, K + 1)
    slots of the clipped polygons, the last vertex repeated into unused slots.
    """
    n_pairs, k = x.shape
    inside = d >= -tol[:, None]
    crossing = inside != np.roll(inside, -1, axis=1)
    d_next = np.roll(d, -1, axis=1)
    t = np.where(crossing, d / np.where(crossing, d - d_next, 1.0), 0.0)
    # Candidates interleaved: vertex i (when inside), then the crossing on edge i -> i+1.
    cand_x = np.empty((n_pairs, 2 * k))
    cand_y = np.empty((n_pairs, 2 * k))
    valid = np.empty((n_pairs, 2 * k), dtype=bool)
    cand_x[:, 0::2], cand_y[:, 0::2], valid[:, 0::2] = x, y, inside
    cand_x[:, 1::2] = x + t * (np.roll(x, -1, axis=1) - x)
    cand_y[:, 1::2] = y + t * (np.roll(y, -1, axis=1) - y)
    valid[:, 1::2] = crossing
    code = valid.astype(np.int64) @ (1 << np.arange(2 * k, dtype=np.int64))
    order = _compaction_table(2 * k)[code]
    rows = np.arange(n_pairs)
    flat = order + (2 * k) * rows[:, None]
    # An empty result repeats one outside vertex in every slot: zero area.
    return cand_x.ravel()[flat], cand_y.ravel()[flat]


def _intersection_area(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection areas of paired boxes a[i], b[i] (P, 5), in chunks.

    a is clipped in b's own frame, where b is the axis-aligned box
    ``|x| <= l_b / 2, |y| <= w_b / 2``: the clip distances are plain differences.
    """
    out = np.empty(len(a))
    for start in range(0, len(a), _CHUNK):
        sa, sb = a[start:start + _CHUNK], b[start:start + _CHUNK]
        cb, sn = np.cos(sb[:, 4]), np.sin(sb[:, 4])
        dx, dy = sa[:, 0] - sb[:, 0], sa[:, 1] - sb[:, 1]
        local = np.column_stack([cb * dx + sn * dy, -sn * dx + cb * dy, sa[:, 2], sa[:, 3],
                                 sa[:, 4] - sb[:, 4]])
        corners = _corners(local)
        x, y = corners[..., 0], corners[..., 1]
        hx, hy = 0.5 * sb[:, 2:3], 0.5 * sb[:, 3:4]
        tol = _REL_TOL * (np.abs(local[:, 0]) + np.abs(local[:, 1]) + sa[:, 2] + sa[:, 3]
                          + sb[:, 2] + sb[:, 3])
        x, y = _clip(x, y, hx - x, tol)
        x, y = _clip(x, y, hx + x, tol)
        x, y = _clip(x, y, hy - y, tol)
        x, y = _clip(x, y, hy + y, tol)
        area = 0.5 * np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)
        out[start:start + _CHUNK] = np.maximum(area, 0.0)
    return out


def _half_extents(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Half extents [m] of the axis-aligned bounding boxes of BEV boxes."""
    c, s = np.abs(np.cos(x[:, 4])), np.abs(np.sin(x[:, 4]))
    return 0.5 * (x[:, 2] * c + x[:, 3] * s), 0.5 * (x[:, 2] * s + x[:, 3] * c)


def _may_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cheap necessary test for paired boxes: circumscribed circles and bounding boxes."""
    dx, dy = np.abs(a[:, 0] - b[:, 0]), np.abs(a[:, 1] - b[:, 1])
    ra = 0.5 * np.hypot(a[:, 2], a[:, 3])
    rb = 0.5 * np.hypot(b[:, 2], b[:, 3])
    near = dx * dx + dy * dy <= (ra + rb) ** 2
    ax, ay = _half_extents(a)
    bx, by = _half_extents(b)
    return near & (dx <= ax + bx) & (dy <= ay + by)


def _candidate_pairs(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j), i-major, of boxes a[i], b[j] that may overlap.

    A sweep along x: b sorted by centre x, each a[i] takes the b within reach of its
    bounding box (its half extent plus the largest of b's), then :func:`_may_overlap`
    keeps the pairs whose circles and bounding boxes meet.
    """
    n = len(a)
    if n == 0 or len(b) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    ahx = _half_extents(a)[0]
    bhx = _half_extents(b)[0]
    order = np.argsort(b[:, 0], kind="stable")
    bxs = b[order, 0]
    reach = ahx + bhx.max()
    lo = np.searchsorted(bxs, a[:, 0] - reach, side="left")
    hi = np.searchsorted(bxs, a[:, 0] + reach, side="right")
    counts = hi - lo
    ia = np.repeat(np.arange(n), counts)
    first = np.repeat(lo - (np.cumsum(counts) - counts), counts)
    jb = order[first + np.arange(ia.size)]
    keep = _may_overlap(a[ia], b[jb])
    ia, jb = ia[keep], jb[keep]
    # i-major, j ascending within a row (the sweep gives x order).
    resort = np.lexsort((jb, ia))
    return ia[resort], jb[resort]


def _paired_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    iou = np.zeros(len(a))
    cand = np.flatnonzero(_may_overlap(a, b))
    if cand.size == 0:
        return iou
    ac, bc = a[cand], b[cand]
    inter = _intersection_area(ac, bc)
    union = ac[:, 2] * ac[:, 3] + bc[:, 2] * bc[:, 3] - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        val = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
    iou[cand] = np.clip(val, 0.0, 1.0)
    return iou


def bev_iou_paired(a, b) -> np.ndarray:
    """IoU of paired BEV boxes: ``iou[i] = IoU(a[i], b[i])``.

    Parameters
    ----------
    a, b : (P, 5) arrays ``[x, y, l, w, yaw]`` [m, m, m, m, rad], same frame.

    Returns
    -------
    (P,) array in [0, 1]; a pair of zero-area boxes has IoU 0.
    """
    a = _check_boxes("a", a)
    b = _check_boxes("b", b)
    if len(a) != len(b):
        raise ValueError(f"a and b must have the same length, got {len(a)} and {len(b)}")
    return _paired_iou(a, b)


def bev_iou(a, b) -> np.ndarray:
    """Rotated IoU of every box in ``a`` with every box in ``b`` on the ground plane.

    Parameters
    ----------
    a : (N, 5) array ``[x, y, l, w, yaw]`` [m, m, m, m, rad].
    b : (M, 5) array, same frame.

    Returns
    -------
    (N, M) array of IoU in [0, 1].

    Examples
    --------
    >>> box = [0.0, 0.0, 2.0, 2.0, 0.0]
    >>> float(bev_iou([box], [[1.0, 0.0, 2.0, 2.0, 0.0]])[0, 0])  # half overlap: 2 / 6
    0.3333333333333333
    """
    a = _check_boxes("a", a)
    b = _check_boxes("b", b)
    out = np.zeros((len(a), len(b)))
    ia, ib = _candidate_pairs(a, b)
    out[ia, ib] = _paired_iou(a[ia], b[ib])
    return out


def rotated_nms(boxes, scores, iou_threshold: float) -> np.ndarray:
    """Greedy non-maximum suppression with rotated BEV IoU.

    The highest-scoring remaining box is kept and every remaining box whose IoU with it
    exceeds ``iou_threshold`` is dropped, until none remain; ties in score keep the
    earlier index first. Candidate neighbours are found once for all boxes (a sweep
    with circle and bounding-box tests). When they are few, all candidate pairs are
    clipped in one batch; in dense clusters each kept box clips only its remaining
    neighbours, so suppressed boxes cost nothing more.

    Parameters
    ----------
    boxes : (N, 5) array ``[x, y, l, w, yaw]`` [m, m, m, m, rad].
    scores : (N,) array of finite scores.
    iou_threshold : IoU above which a lower-scoring box is suppressed, in [0, 1].

    Returns
    -------
    (K,) int64 indices into ``boxes`` of the kept boxes, by decreasing score.
    """
    b = _check_boxes("boxes", boxes)
    s = np.asarray(scores, dtype=np.float64)
    if s.shape != (len(b),):
        raise ValueError(f"scores must have shape ({len(b)},), got {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"scores must be finite, got {s[~np.isfinite(s)][0]!r}")
    thr = float(iou_threshold)
    if not (0.0 <= thr <= 1.0):
        raise ValueError(f"iou_threshold must lie in [0, 1], got {iou_threshold!r}")
    order = np.argsort(-s, kind="stable")
    bo = b[order]
    n = len(bo)
    # Candidate neighbours (circles and bounding boxes meet) of every box among the
    # boxes after it in score order, found once by a sweep.
    ii, jj = _candidate_pairs(bo, bo)
    later = jj > ii
    ii, jj = ii[later], jj[later]
    batched = ii.size <= _NMS_BATCH_PAIRS_PER_BOX * n
    if batched:  # few candidates: clip them all at once, keep the suppressing pairs
        hit = _paired_iou(bo[ii], bo[jj]) > thr
        ii, jj = ii[hit], jj[hit]
    starts = np.searchsorted(ii, np.arange(n + 1))
    suppressed = np.zeros(n, dtype=bool)
    kept: list[int] = []
    for i in range(n):
        if suppressed[i]:
            continue
        kept.append(i)
        nb = jj[starts[i]:starts[i + 1]]
        if batched:
            suppressed[nb] = True
            continue
        # Dense clusters: clip only the kept box's still unsuppressed neighbours.
        nb = nb[~suppressed[nb]]
        if nb.size:
            iou = _paired_iou(np.repeat(bo[i:i + 1], nb.size, axis=0), bo[nb])
            suppressed[nb[iou > thr]] = True
    return order[np.asarray(kept, dtype=np.int64)]
