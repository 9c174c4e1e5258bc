"""The ``hull-demo`` command: confidence hulls of a handful of objects, in the style of
the paper's Fig. 1, written to ``DIR/hulls.png``.

For each object: sampled true footprints (light grey), the median box (blue), the joint
hull (red), the paper's hull (dashed black) and the sampled hull (orange), each labelled
with its coverage measured on fresh samples.
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import numpy as np

from uncertain_objects.cli import Command
from uncertain_objects.cli_errors import atomic_write_bytes, float_in, int_at_least, output_dir

N_FRESH = 20_000  # footprints per object for the measured coverage
N_DRAWN = 60  # footprints drawn in the picture


def demo_objects():
    """The objects shown: (title, UncertainBox), sensor frame."""
    from uncertain_objects.boxes import UncertainBox

    cov = np.diag([0.6, 0.15, 0.004, 0.004, 0.003, 0.003])
    cov[0, 1] = cov[1, 0] = 0.8 * np.sqrt(0.6 * 0.15)
    cross = cov.copy()
    cross[0, 2] = cross[2, 0] = 0.015
    cross[1, 4] = cross[4, 1] = 0.006
    return [
        ("car, 12 m ahead", UncertainBox.from_pose(12.0, 1.5, 0.15, 4.4, 1.85, std_x=0.25,
                                                   std_y=0.15, std_yaw=0.05, std_length=0.3,
                                                   std_width=0.1)),
        ("crossing car, far", UncertainBox.from_pose(35.0, -6.0, np.pi / 2 - 0.05, 4.6, 1.9,
                                                     std_x=0.6, std_y=0.4, std_yaw=0.12,
                                                     std_length=0.6, std_width=0.2)),
        ("correlated x-y and cross terms", UncertainBox(
            [20.0, 4.0, np.log(4.2), np.log(1.8), np.sin(0.5), np.cos(0.5)], cov=cross)),
        ("heading unknown", UncertainBox([8.0, -4.0, np.log(4.0), np.log(1.8), 0.1, 0.2],
                                         var=[0.05, 0.05, 0.003, 0.003, 0.08, 0.08])),
        ("pedestrian", UncertainBox.from_pose(6.0, 3.0, -0.8, 0.8, 0.6, std_x=0.15,
                                              std_y=0.15, std_yaw=0.5, std_length=0.1,
                                              std_width=0.08, label="Pedestrian")),
        ("truck", UncertainBox.from_pose(25.0, -3.0, 0.05, 12.0, 2.5, std_x=0.5, std_y=0.2,
                                         std_yaw=0.03, std_length=1.5, std_width=0.15)),
    ]


def _ring(v):
    return np.vstack([v, v[:1]])


def draw(path: Path, p: float = 0.95, seed: int = 0, n_fresh: int = N_FRESH) -> list[dict]:
    """Draw the figure; returns the measured coverage and area per object and method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uncertain_objects.hull import confidence_hull
    from uncertain_objects.sampling import sample_footprints

    objects = demo_objects()
    fig, axes = plt.subplots(2, 3, figsize=(15, 10.5))
    rows = []
    for k, (ax, (title, box)) in enumerate(zip(axes.ravel(), objects)):
        fresh = sample_footprints(box, n_fresh, rng=seed + 1000 + k)
        for fp in fresh[:N_DRAWN]:
            r = _ring(fp)
            ax.plot(r[:, 0], r[:, 1], color="0.55", lw=0.6, alpha=0.35, zorder=1)
        styles = [("joint", dict(color="tab:red", lw=2.0, ls="-")),
                  ("paper", dict(color="black", lw=1.6, ls="--")),
                  ("sampled", dict(color="tab:orange", lw=2.0, ls="-"))]
        for method, style in styles:
            opts = {} if method == "joint" else {"rng": seed + k}
            hull = confidence_hull(box, p, method=method, **opts)
            cov = float(hull.contains(fresh).mean())
            rows.append(dict(object=title, method=method, coverage=cov, area=hull.area))
            r = _ring(hull.vertices)
            ax.plot(r[:, 0], r[:, 1], zorder=3, **style,
                    label=f"{method} {p:.0%} hull: holds {cov:.1%}, {hull.area:.1f} m$^2$")
        r = _ring(box.corners())
        ax.plot(r[:, 0], r[:, 1], color="tab:blue", lw=2.0, zorder=4, label="median box")
        ax.plot([], [], color="0.55", lw=0.8, label="sampled true footprints")
        ax.set_title(f"{title} ({box.label})", fontsize=11)
        # a square window around the joint hull, with the top third for the legend
        v = confidence_hull(box, p).vertices
        (x0, y0), (x1, y1) = v.min(axis=0), v.max(axis=0)
        half = 0.55 * max(x1 - x0, y1 - y0)
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        ax.set_xlim(cx - 1.35 * half, cx + 1.35 * half)
        ax.set_ylim(cy - 1.05 * half, cy + 1.65 * half)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(loc="upper center", fontsize=8, framealpha=0.9, ncol=1)
    fig.suptitle(f"Confidence hulls at p = {p:.2f}: coverage measured on {n_fresh} sampled "
                 "footprints per object", fontsize=13)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=110, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return rows


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=output_dir, default="demo_out",
                        help="output folder; writes OUT/hulls.png")
    parser.add_argument("--p", type=float_in(0.0, 1.0, lo_open=True, hi_open=True),
                        default=0.95, help="coverage level of the hulls, in (0, 1)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the samples")
    parser.add_argument("--n-fresh", type=int_at_least(N_DRAWN), default=N_FRESH,
                        help=f"sampled footprints per object for the measured coverage "
                        f"(at least {N_DRAWN}, the number drawn)")


def _run(args: argparse.Namespace) -> int:
    from uncertain_objects._validate import check_probability

    p = check_probability("p", args.p)
    path = Path(args.out) / "hulls.png"
    if args.n_fresh < N_DRAWN:
        raise ValueError(f"n_fresh must be at least {N_DRAWN}, got {args.n_fresh!r}")
    if path.is_dir():
        raise ValueError(f"{path} is a folder; hull-demo writes the file OUT/hulls.png")
    rows = draw(path, p=p, seed=args.seed, n_fresh=args.n_fresh)
    print(f"{'object':34s} {'method':8s} {'coverage':>9s} {'area m2':>9s}")
    for r in rows:
        print(f"{r['object']:34s} {r['method']:8s} {r['coverage']:9.4f} {r['area']:9.2f}")
    print(f"wrote {path}")
    return 0


COMMAND = Command(name="hull-demo", help="draw confidence hulls of example objects (Fig. 1 "
                  "style) to DIR/hulls.png", add_arguments=_add_arguments, run=_run,
                  examples=("uncertain-objects hull-demo --out demo_out",
                            "uncertain-objects hull-demo --out figs --p 0.9 --n-fresh 2000"))
