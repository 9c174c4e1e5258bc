"""``uncertain-objects gridmap``: render the grid-map layers of one velodyne scan, with
ground-truth boxes, like the paper's Fig. 3."""

from __future__ import annotations

import argparse
import io

from uncertain_objects.cli import Command, CommandError
from uncertain_objects.cli_errors import (
    atomic_write_bytes,
    float_in,
    input_file,
    output_file,
)

_FORMATS = ("png", "pdf", "svg", "jpg", "jpeg")


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--velodyne", required=True, type=input_file,
                   help="KITTI velodyne .bin scan")
    p.add_argument("--calib", type=input_file, help="KITTI calib .txt (needed with --label)")
    p.add_argument("--label", type=input_file, help="KITTI label .txt: boxes to draw")
    p.add_argument("--out", required=True, type=output_file,
                   help="output image, written under exactly this name (format from the "
                   "suffix: .png, .pdf, .svg, .jpg; PNG when there is none)")
    p.add_argument("--surround", action="store_true",
                   help="360-degree map (x, y in [-51.2, 51.2) m) instead of the front view")
    p.add_argument("--x-range", type=float, nargs=2, metavar=("MIN", "MAX"),
                   help="map extent along x [m] (default 0 51.2; with --surround -51.2 51.2)")
    p.add_argument("--y-range", type=float, nargs=2, metavar=("MIN", "MAX"),
                   help="map extent along y [m] (default -25.6 25.6)")
    p.add_argument("--cell-size", type=float_in(0.0, 10.0, lo_open=True), default=0.16,
                   help="cell edge [m]")
    p.add_argument("--ground", choices=["flat", "plane"], default="flat",
                   help="ground model: flat at -1.73 m, or a fitted plane")
    p.add_argument("--free-space", action="store_true", help="add the free-space layer")


def _run(args: argparse.Namespace) -> int:
    import matplotlib.pyplot as plt

    from detector.gridmap import GridSpec, build_gridmap
    from detector.gridmap_render import render_gridmap
    from detector.kitti import objects_to_velo_boxes, read_calib, read_labels, read_velodyne

    if args.label is not None and args.calib is None:
        raise CommandError("--label needs --calib (labels are in the camera frame)")
    kw = {"cell_size": args.cell_size, "ground": args.ground, "free_space": args.free_space}
    if args.x_range is not None:
        kw["x_range"] = tuple(args.x_range)
    if args.y_range is not None:
        kw["y_range"] = tuple(args.y_range)
    spec = GridSpec.surround(**kw) if args.surround else GridSpec(**kw)
    fmt = args.out.suffix.lower().lstrip(".") or "png"
    if fmt not in _FORMATS:
        raise CommandError(f"--out {args.out}: unknown image format {fmt!r}; use one of "
                           f"{', '.join('.' + f for f in _FORMATS)} (or no suffix for PNG)")
    points = read_velodyne(args.velodyne)
    gridmap, plane = build_gridmap(points, spec, return_ground=True)
    boxes, names = None, None
    if args.label is not None:
        calib = read_calib(args.calib)
        objects = [o for o in read_labels(args.label) if o.type != "DontCare"]
        boxes = objects_to_velo_boxes(objects, calib).reshape(-1, 7)
        # only labels whose centre lies on the map are drawn and counted
        view = ((boxes[:, 0] >= spec.x_range[0]) & (boxes[:, 0] < spec.x_range[1])
                & (boxes[:, 1] >= spec.y_range[0]) & (boxes[:, 1] < spec.y_range[1]))
        n_labels = len(objects)
        boxes = boxes[view]
        names = [o.type for o, k in zip(objects, view) if k]
    fig = render_gridmap(gridmap, spec, boxes=boxes, labels=names,
                         title=f"{args.velodyne.name}: {len(points)} points, ground z = "
                               f"{plane[0]:.3f} x + {plane[1]:.3f} y + {plane[2]:.2f}")
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=110)
    plt.close(fig)
    atomic_write_bytes(args.out, buf.getvalue())
    counted = ""
    if boxes is not None:
        off = n_labels - len(boxes)
        counted = f", {len(boxes)} boxes" + (f"; {off} more labelled off the map" if off else "")
    print(f"wrote {args.out} ({len(spec.channels)} layers, {spec.shape[0]}x{spec.shape[1]} "
          f"cells{counted})")
    return 0


COMMAND = Command(name="gridmap", help="render the grid-map layers of a velodyne scan "
                  "with ground-truth boxes (paper Fig. 3)", add_arguments=_add_arguments,
                  run=_run, extra="detector",
                  examples=("uncertain-objects gridmap --velodyne ROOT/training/velodyne/"
                            "000000.bin --calib ROOT/training/calib/000000.txt --label "
                            "ROOT/training/label_2/000000.txt --out gridmap.png",
                            "uncertain-objects gridmap --velodyne scan.bin --surround "
                            "--free-space --out surround.png"))
