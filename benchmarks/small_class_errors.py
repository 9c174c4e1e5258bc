"""Error budget of a detector's pedestrians (or cyclists) on a labelled KITTI-format set:
what limits their AP (``docs/design.md``, detector training).

Run: ``python benchmarks/small_class_errors.py --model baseline --data data/synth_test
--split test [--cls Pedestrian] [--frames N]`` (one thread, deterministic pass; about
2 s a frame on the 2-core machine). Prints, for the class's moderate labels in the
camera's view:

- recall at BEV IoU 0.5 and 0.3 at any score (the ceiling), with the default
  post-processing, and from the RPN's proposals before the head;
- the best match's IoU, centre error and what IoU it would have with the true centre;
- the scores of true and false positives;
- what each false positive stands on: a label of another class, a label of its own
  class at IoU < 0.5 (localisation or duplicate), or, on synthetic sets (``synth.json``
  beside the frames), the clutter the scene generator placed there (bin, pole, trunk,
  ...), all and for scores >= 0.5.

Detections are matched in the velodyne frame (rotated BEV IoU), a close stand-in for
the benchmark's camera-frame one.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from detector.api import load_detector  # noqa: E402
from detector.bev_iou import bev_iou  # noqa: E402
from detector.dataset import KittiDataset  # noqa: E402
from detector.evaluation.difficulty import COUNTED, NEIGHBOUR_CLASS, label_flags  # noqa: E402
from detector.evidence import nonground_point_counts  # noqa: E402
from detector.inference import InferenceSettings, run_inference  # noqa: E402
from detector.kitti import in_camera_fov, objects_to_velo_boxes  # noqa: E402
from detector.model.anchors import CLASSES  # noqa: E402
from detector.model.detector import GridGeometry  # noqa: E402
from detector.synth import shapes as S  # noqa: E402
from detector.synth.writer import frame_scene  # noqa: E402


def clutter_name(kind: int, material: int, g: np.ndarray) -> str:
    """What a clutter primitive of :mod:`detector.synth.roadside` is."""
    hx, hy, hz = g[3:6]
    if kind == S.CYLINDER:
        if material == S.METAL:
            return "bin" if hx >= 0.2 else ("bollard" if 2 * hz < 1.3 else "pole/post")
        return {S.PAINT: "hydrant/postbox", S.WOOD: "tree trunk"}.get(int(material),
                                                                      "cylinder")
    if kind == S.ELLIPSOID:
        return {S.TIRE: "parked bicycle"}.get(int(material), "bush/hedge/crown")
    names = {S.WOOD: "bench", S.PLATE: "sign plate", S.CONCRETE: "wall/kerb/building",
             S.PAINT: "lorry", S.TIRE: "lorry", S.GLASS: "lorry"}
    if material == S.METAL:
        return "cabinet/post" if max(hx, hy) < 0.5 else "guard rail/fence"
    return names.get(int(material), f"box (material {material})")


def _footprint_distance(x: float, y: float, kind: int, g: np.ndarray) -> float:
    c, s = np.cos(g[6]), np.sin(g[6])
    u, v = c * (x - g[0]) + s * (y - g[1]), -s * (x - g[0]) + c * (y - g[1])
    if kind == S.BOX:
        return float(np.hypot(max(abs(u) - g[3], 0.0), max(abs(v) - g[4], 0.0)))
    return float(max(0.0, (np.hypot(u / g[3], v / g[4]) - 1) * min(g[3], g[4])))


def _clutter_at(scene, x: float, y: float, reach: float = 0.5) -> str:
    """The nearest clutter primitive (within ``reach`` [m], standing 0.1-2 m above the
    sensor's ground) to (x, y), by name."""
    cl, best = scene.clutter, (np.inf, "")
    ground = scene.ground.height(np.array([x]), np.array([y]))[0]
    for k in range(len(cl.kind)):
        g = cl.geom[k]
        if g[2] + g[5] < ground + 0.1 or g[2] - g[5] > ground + 2.0:
            continue
        d = _footprint_distance(x, y, int(cl.kind[k]), g)
        if d < best[0]:
            best = (d, clutter_name(int(cl.kind[k]), int(cl.material[k]), g))
    return best[1] if best[0] <= reach else "nothing within 0.5 m"


def _quartiles(a) -> str:
    a = np.asarray(a, dtype=np.float64)
    if a.size == 0:
        return "n=0"
    return f"n={a.size} " + "/".join(f"{v:.2f}" for v in np.percentile(a, (25, 50, 75)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="baseline")
    ap.add_argument("--data", default="data/synth_test")
    ap.add_argument("--split", default="test")
    ap.add_argument("--cls", default="Pedestrian", choices=("Pedestrian", "Cyclist"))
    ap.add_argument("--frames", type=int, default=0, help="first N frames (0: all)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    det = load_detector(args.model, device="cpu")
    det.settings = InferenceSettings(score_threshold=0.01, min_points=0)
    spec, m, c = det.spec, det.model, CLASSES.index(args.cls)
    geo = GridGeometry(float(spec.x_range[0]), float(spec.y_range[0]), float(spec.cell_size))
    ds = KittiDataset(args.data, args.split)
    meta_path = Path(args.data) / "synth.json"
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else None
    own = {args.cls, NEIGHBOUR_CLASS.get(args.cls.lower(), "-").capitalize()}
    n = len(ds) if args.frames <= 0 else min(args.frames, len(ds))
    recall, n_mod, best, tp, fp = Counter(), 0, [], [], []
    kinds, kinds_conf = Counter(), Counter()
    t0 = time.perf_counter()
    for k in range(n):
        fr = ds[k]
        grid = det.grid(fr.points)
        with torch.no_grad():
            feats = m.backbone(grid)
            props = m.propose(m.rpn(feats), m.anchors(feats.shape[2], feats.shape[3], geo),
                              m.num_rois, m.pre_nms)[0][0].numpy()
        d = run_inference(m, grid, geo, 1, "deterministic", det.settings)
        counts = nonground_point_counts(fr.points, d.boxes, spec)
        objs = [o for o in fr.objects if o.type != "DontCare"]
        vb = objects_to_velo_boxes(objs, fr.calib) if objs else np.zeros((0, 7))
        gb, types = vb[:, [0, 1, 3, 4, 6]], np.array([o.type for o in objs], dtype=str)
        flags = label_flags(types, np.array([o.bbox[3] - o.bbox[1] for o in objs]),
                            np.array([o.occluded for o in objs]),
                            np.array([o.truncated for o in objs]), args.cls, "moderate")
        mod = np.flatnonzero((flags == COUNTED) & in_camera_fov(vb, fr.calib))
        db = d.boxes
        dfov = in_camera_fov(np.c_[db[:, :2], np.full(len(db), -0.9), db[:, 2:4],
                                   np.full(len(db), 1.7), db[:, 4]], fr.calib)
        mine = (d.labels == c) & dfov
        default = mine & (d.scores >= 0.05) & (counts >= 5)
        iou = bev_iou(gb, db) if len(gb) and len(db) else np.zeros((len(gb), len(db)))
        piou = bev_iou(gb, props) if len(gb) and len(props) else np.zeros((len(gb), 0))
        n_mod += len(mod)
        for g in mod:
            for name, sel in (("any score", mine), ("default post-processing", default)):
                v = np.where(sel, iou[g], 0).max(initial=0)
                recall[(name, 0.5)] += v >= 0.5
                recall[(name, 0.3)] += v >= 0.3
            v = piou[g].max(initial=0)
            recall[("RPN proposals", 0.5)] += v >= 0.5
            recall[("RPN proposals", 0.3)] += v >= 0.3
            j = int(np.argmax(np.where(mine, iou[g], -1))) if mine.any() else -1
            if j >= 0 and iou[g, j] > 0.05:
                t = gb[g]
                moved = np.array([[t[0], t[1], *db[j, 2:]]])
                best.append((iou[g, j], np.hypot(*(db[j, :2] - t[:2])),
                             bev_iou(t[None], moved)[0, 0]))
        # true and false positives of the default post-processing, greedy by score
        same = np.flatnonzero(np.isin(types, list(own)))
        used: set[int] = set()
        scene = None
        for j in np.flatnonzero(default)[np.argsort(-d.scores[default])]:
            cand = [g for g in same if g not in used and iou[g, j] >= 0.5]
            if cand:
                g = max(cand, key=lambda g: iou[g, j])
                used.add(g)
                if g in mod:
                    tp.append(d.scores[j])
                continue
            fp.append(d.scores[j])
            x, y = db[j, :2]
            dist = np.hypot(gb[:, 0] - x, gb[:, 1] - y)
            near = [g for g in np.argsort(dist) if iou[g, j] > 0 or
                    dist[g] < 0.5 * np.hypot(gb[g, 2], gb[g, 3]) + 0.3]
            if any(g in same for g in near):
                kind = f"{args.cls} label, IoU < 0.5"
            elif near:
                kind = f"on a {types[near[0]]} label"
            elif meta is not None:
                if scene is None:
                    scene, _ = frame_scene(meta["seed"], int(fr.frame_id), meta["profile"],
                                           meta.get("clutter", "first"))
                kind = _clutter_at(scene, x, y)
            else:
                kind = "unlabelled"
            kinds[kind] += 1
            if d.scores[j] >= 0.5:
                kinds_conf[kind] += 1
    secs = (time.perf_counter() - t0) / max(n, 1)
    print(f"{args.model} on {args.data} ({args.split}, {n} frames, {secs:.1f} s a frame): "
          f"{n_mod} moderate {args.cls} labels in the camera's view")
    for (name, thr), v in sorted(recall.items()):
        print(f"  recall at IoU {thr}, {name:24s} {v / max(n_mod, 1):.3f}")
    b = np.asarray(best).reshape(-1, 3)
    print(f"  best match: IoU {_quartiles(b[:, 0])}, centre error [m] {_quartiles(b[:, 1])}, "
          f"IoU with the true centre {_quartiles(b[:, 2])} (quartiles)")
    print(f"  scores: true positives {_quartiles(tp)}, false positives {_quartiles(fp)}")
    print(f"  false positives: {len(fp)} ({len(fp) / max(n, 1):.2f} a frame), "
          f"{sum(kinds_conf.values())} scoring >= 0.5")
    for kind, v in kinds.most_common():
        print(f"    {v:5d} {kinds_conf[kind]:5d}  {kind}")


if __name__ == "__main__":
    main()
