"""Coverage table of the degenerate catalogue: joint and sampled hulls at five levels.

Each case of ``tests/catalogue.py``'s ``DEGENERATE`` (rank-deficient covariances,
heading means 0 to 1e-8, radial-only and tangential-only heading variance, extents near
float range, the soundness reproducers) is sampled independently of the library (numpy's
multivariate normal by SVD, corners by hand, shapely containment: the helpers of
``tests/test_degenerate_catalogue.py``) and the share of footprints inside each hull is
printed with the one-standard-error width at p. Joint hulls are proven: a cell below
p - 3 SE is a failure. Sampled hulls are PAC (coverage >= p with probability 1 - delta
over their own draw): their table gives the mean over ``--draws`` independent draws and,
starred, the number of draws below p - 2 SE, to be read against delta = 0.05.

    python benchmarks/degenerate_coverage.py [--samples N] [--draws R]
"""

from __future__ import annotations

import argparse
import sys
import zlib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from catalogue import DEGENERATE, DEGENERATE_NAMES  # noqa: E402
from test_degenerate_catalogue import LEVELS, own_corners, shapely_inside  # noqa: E402

from uncertain_objects import confidence_hull  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20_000)
    ap.add_argument("--draws", type=int, default=20, help="sampled hulls' draws per cell")
    args = ap.parse_args()
    n, draws = args.samples, args.draws
    se = {p: np.sqrt(p * (1 - p) / n) for p in LEVELS}
    print(f"\njoint hulls: share of {n} independent footprints inside, per level")
    print(f"{'case':42s}" + "".join(f"{p:>9g}" for p in LEVELS))
    low = 0
    for name in DEGENERATE_NAMES:
        box = DEGENERATE[name]
        corners = own_corners(box, n, seed=zlib.crc32(name.encode()) + 1)
        row = f"{name:42s}"
        for p in LEVELS:
            hull = confidence_hull(box, p)
            cov = float(shapely_inside(hull.vertices, corners, box.mean[:2]).mean())
            flag = cov < p - 3.0 * se[p]
            low += flag
            row += f"{cov:8.4f}{'*' if flag else ' '}"
        print(row)
    print(f"(* below p - 3 SE: {low} of {len(DEGENERATE_NAMES) * len(LEVELS)}; one SE at "
          + ", ".join(f"{p:g}: {se[p]:.4f}" for p in LEVELS) + ")")
    print(f"\nsampled hulls: mean share inside over {draws} draws, and [draws below p - 2 SE]")
    print(f"{'case':42s}" + "".join(f"{p:>13g}" for p in LEVELS))
    for name in DEGENERATE_NAMES:
        box = DEGENERATE[name]
        corners = own_corners(box, n, seed=zlib.crc32(name.encode()) + 1)
        row = f"{name:42s}"
        for p in LEVELS:
            cov = np.array([float(shapely_inside(confidence_hull(box, p, method="sampled",
                                                                  rng=r).vertices, corners,
                                                 box.mean[:2]).mean()) for r in range(draws)])
            row += f"{cov.mean():8.4f} [{int(np.sum(cov < p - 2.0 * se[p])):2d}]"
        print(row)
    print(f"(PAC with delta = 0.05: about {0.05 * draws:g} of {draws} draws may fall below p)")

if __name__ == "__main__":
    main()
