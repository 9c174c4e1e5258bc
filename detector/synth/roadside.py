"""Scene surroundings: buildings, walls, hedges, tree lines, street furniture and the
view's far ends, built as unlabelled clutter into a :class:`~detector.synth.layout.Layout`
(road frame, ground at z = 0)."""

from __future__ import annotations

import numpy as np

from detector.synth import shapes
from detector.synth.layout import SPAWN_RANGE, Layout


def _free(gaps, x_lo, x_hi) -> bool:
    return all(x_hi < g0 or x_lo > g1 for g0, g1 in gaps)


def treeline(lay: Layout, y_near: float, side: float, x0: float, x1: float,
              depth=(2.0, 20.0)):
    """Vegetation from lateral ``y_near`` outwards: porous tree crowns on trunks, bushes
    and long hedges, dense enough to read as a continuous green verge."""
    rng = lay.rng
    x = x0
    while x < x1:
        y = y_near + side * rng.uniform(*depth)
        u = rng.random()
        if u < 0.55:
            lay.add_clutter(shapes.tree(x, y, -0.1, rng.uniform(1.0, 4.0), rng.uniform(1.5, 4.5),
                                        rng.uniform(3.0, 9.0),
                                        trunk_radius=rng.uniform(0.1, 0.35),
                                        refl_crown=rng.uniform(0.05, 0.35)), block=False)
        elif u < 0.8:
            lay.add_clutter(shapes.bush(x, y, -0.2, rng.uniform(1.0, 3.0), rng.uniform(1.0, 3.0),
                                        rng.uniform(1.0, 3.5), refl=rng.uniform(0.05, 0.35)),
                            block=False)
        else:  # a hedge along the road
            length = rng.uniform(4.0, 12.0)
            lay.add_clutter(shapes.bush(x + length / 2, y_near + side * rng.uniform(0.3, 3.0),
                                        -0.2, length / 2, rng.uniform(0.5, 1.5),
                                        rng.uniform(1.0, 2.5), refl=rng.uniform(0.05, 0.35)),
                            block=False)
        x += rng.uniform(1.0, 4.0)


def furniture(lay: Layout, y_edge: float, side: float, gaps=()):
    """Street furniture along a pavement: bins, bollards, signs, benches, cabinets.
    Unlabelled, so they teach the detector what is not a pedestrian."""
    rng = lay.rng
    x = -SPAWN_RANGE + rng.uniform(0, 8)
    while x < SPAWN_RANGE:
        y = y_edge + side * rng.uniform(0.3, 1.2)
        if _free(gaps, x - 1, x + 1):
            k = rng.integers(0, 6)
            yaw = rng.normal(0, 0.1)
            if k == 0:    # bin
                lay.add_clutter(shapes._clutter(shapes.CYLINDER, [x, y, 0.5, 0.3, 0.3, 0.5, 0],
                                                shapes.METAL, rng.uniform(0.05, 0.4)))
            elif k == 1:  # bollards
                for dx in (0.0, 1.5, 3.0):
                    lay.add_clutter(shapes.pole(x + dx, y, -0.1, rng.uniform(0.7, 1.1),
                                                radius=0.08, refl=rng.uniform(0.2, 0.6)))
            elif k == 2:  # sign on a post: retroreflective plate
                hgt = rng.uniform(2.0, 3.0)
                lay.add_clutter(shapes.pole(x, y, -0.1, hgt, radius=0.04))
                lay.add_clutter(shapes._clutter(shapes.BOX, [x, y, hgt - 0.3, 0.02, 0.35, 0.3,
                                                             yaw], shapes.PLATE,
                                                rng.uniform(0.7, 1.0)), block=False)
            elif k == 3:  # bench
                lay.add_clutter(shapes._clutter(shapes.BOX, [x, y, 0.4, 0.9, 0.3, 0.4, yaw],
                                                shapes.WOOD, rng.uniform(0.1, 0.4)))
            elif k == 4:  # utility cabinet
                lay.add_clutter(shapes._clutter(shapes.BOX, [x, y, 0.65, 0.5, 0.25, 0.65, yaw],
                                                shapes.METAL, rng.uniform(0.15, 0.5)))
            else:         # hydrant / post box
                lay.add_clutter(shapes._clutter(shapes.CYLINDER, [x, y, 0.4, 0.15, 0.15, 0.4,
                                                                  0], shapes.PAINT,
                                                rng.uniform(0.1, 0.6)))
        x += rng.uniform(3, 15)


def roadside(lay: Layout, y_edge: float, side: float, buildings: bool, gaps=()):
    """Buildings, walls, hedges and trees beyond a kerb at lateral ``y_edge``, with
    trees and poles along it; ``side`` is +1 (left) or -1 (right); ``gaps`` are
    (x_lo, x_hi) ranges left open."""
    rng = lay.rng
    x = -SPAWN_RANGE - 30
    setback = rng.uniform(0.0, 3.0)
    while x < SPAWN_RANGE + 30:
        seg = rng.uniform(8, 35)
        if _free(gaps, x, x + seg):
            if buildings and rng.random() < 0.85:
                depth = rng.uniform(6, 15)
                y0 = y_edge + side * (setback + rng.uniform(0, 1.5) + depth / 2)
                height = rng.uniform(4, 20)
                lay.add_clutter(shapes.wall(x, y0, x + seg, y0, -0.3, height + 0.3,
                                            thickness=depth, refl=rng.uniform(0.12, 0.45),
                                            segment=10.0))
            else:
                if rng.random() < 0.5:
                    y0 = y_edge + side * (setback * 0.5 + 0.2)
                    lay.add_clutter(shapes.wall(x, y0, x + seg, y0, -0.3,
                                                rng.uniform(1.0, 2.5), thickness=0.2,
                                                refl=rng.uniform(0.1, 0.4)))
                treeline(lay, y_edge + side * (setback + 0.5), side, x, x + seg)
        x += seg + rng.uniform(0, 6)
    # trees and lamp posts along the kerb
    x = -SPAWN_RANGE + rng.uniform(0, 10)
    while x < SPAWN_RANGE:
        y0 = y_edge + side * rng.uniform(0.4, 1.0)
        if _free(gaps, x - 1, x + 1):
            if rng.random() < 0.5:
                lay.add_clutter(shapes.tree(x, y0, -0.1, rng.uniform(1.8, 3.5),
                                            rng.uniform(1.0, 3.0), rng.uniform(1.5, 5.0),
                                            trunk_radius=rng.uniform(0.1, 0.25),
                                            refl_crown=rng.uniform(0.05, 0.3)))
            else:
                lay.add_clutter(shapes.pole(x, y0, -0.1, rng.uniform(2.5, 8.0),
                                            radius=rng.uniform(0.05, 0.15),
                                            refl=rng.uniform(0.2, 0.6)))
        x += rng.uniform(6, 25)


def termini(lay: Layout, y_lo: float, y_hi: float, p: float):
    """Buildings or trees closing the view along the road beyond the spawn range."""
    rng = lay.rng
    for sx in (-1.0, 1.0):
        if rng.random() < p:
            x = sx * rng.uniform(SPAWN_RANGE + 5, 110)
            if rng.random() < 0.5:
                lay.add_clutter(shapes.wall(x, y_lo - 10, x, y_hi + 10, -0.3,
                                            rng.uniform(5, 20), thickness=rng.uniform(5, 15),
                                            refl=rng.uniform(0.15, 0.45), segment=12.0),
                                block=False)
            else:
                for y in np.arange(y_lo - 10, y_hi + 10, rng.uniform(3, 6)):
                    lay.add_clutter(shapes.tree(x + rng.normal(0, 3), y, -0.1,
                                                rng.uniform(1, 3), rng.uniform(2, 4.5),
                                                rng.uniform(4, 10)), block=False)


class Checked:
    """A layout that takes a clutter item only where it meets no object (or blocking
    clutter) placed before: extra clutter added after the labelled objects."""

    def __init__(self, lay: Layout, margin: float = 0.3):
        self.lay, self.rng, self.margin = lay, lay.rng, margin

    def add_clutter(self, prims: shapes.Primitives, block: bool = True) -> bool:
        g = prims.geom
        foot = np.c_[g[:, :3], 2 * g[:, 3:6], g[:, 6]]
        if all(self.lay.fits(b, self.margin) for b in foot):
            self.lay.add_clutter(prims, block)
            return True
        return False


def pavement_clutter(lay: Layout, y_edge: float, side: float, width: float, spacing,
                     bicycles: float, refl=(0.2, 0.6), gaps=()):
    """Dense street clutter on a pavement from the kerb at ``y_edge`` to ``width`` [m]
    beyond it (``side`` +1 left, -1 right), one item every ``spacing`` (lo, hi) [m]:
    bins, bollards, cabinets, hydrants, planters, fence segments at the pavement's
    back, hedges, trees and posts, and with probability ``bicycles`` per item a parked
    bicycle.
    Items go only where they meet nothing placed before (pedestrians included)."""
    rng = lay.rng
    chk = Checked(lay)
    x = -SPAWN_RANGE + rng.uniform(0, spacing[1])
    while x < SPAWN_RANGE:
        y = y_edge + side * rng.uniform(0.3, max(width, 0.6))
        r = rng.uniform(*refl)
        if _free(gaps, x - 1.5, x + 1.5):
            if rng.random() < bicycles:
                yaw = rng.choice([0.0, np.pi]) + rng.normal(0, 0.3) + (
                    np.pi / 2 if rng.random() < 0.4 else 0.0)
                size = (rng.uniform(1.6, 1.85), 0.6, rng.uniform(0.95, 1.1))
                chk.add_clutter(shapes.bicycle(np.array([x, y, size[2] / 2, *size, yaw]),
                                               rng.random(2), r))
            else:
                k = rng.integers(0, 7)
                if k == 0:    # bin
                    rad, hgt = rng.uniform(0.2, 0.35), rng.uniform(0.8, 1.2)
                    chk.add_clutter(shapes._clutter(shapes.CYLINDER,
                                                    [x, y, hgt / 2, rad, rad, hgt / 2, 0],
                                                    shapes.METAL, r))
                elif k == 1:  # bollard or short post
                    chk.add_clutter(shapes.pole(x, y, -0.1, rng.uniform(0.7, 1.3),
                                                radius=rng.uniform(0.05, 0.12), refl=r))
                elif k == 2:  # cabinet, parcel box
                    hx, hy, hz = rng.uniform(0.2, 0.5), rng.uniform(0.15, 0.35), \
                        rng.uniform(0.4, 0.8)
                    chk.add_clutter(shapes._clutter(shapes.BOX, [x, y, hz, hx, hy, hz,
                                                                 rng.normal(0, 0.1)],
                                                    shapes.METAL, r))
                elif k == 3:  # planter or bush
                    chk.add_clutter(shapes.bush(x, y, -0.1, rng.uniform(0.3, 0.8),
                                                rng.uniform(0.3, 0.8), rng.uniform(0.6, 1.5),
                                                refl=r))
                elif k == 4:  # fence segment or hedge at the pavement's back
                    yb = y_edge + side * max(width, 0.6)
                    length = rng.uniform(2.0, 6.0)
                    if rng.random() < 0.5:
                        chk.add_clutter(shapes.wall(x, yb, x + length, yb, -0.1,
                                                    rng.uniform(0.8, 1.4), thickness=0.08,
                                                    refl=r, material=shapes.METAL))
                    else:
                        chk.add_clutter(shapes.bush(x + length / 2, yb + side * 0.5, -0.2,
                                                    length / 2, rng.uniform(0.4, 0.9),
                                                    rng.uniform(0.8, 1.8), refl=r))
                elif k == 5:  # a tree
                    chk.add_clutter(shapes.tree(x, y, -0.1, rng.uniform(1.8, 3.5),
                                                rng.uniform(1.0, 2.5), rng.uniform(1.5, 4.0),
                                                trunk_radius=rng.uniform(0.1, 0.3),
                                                refl_trunk=r, refl_crown=rng.uniform(0.1, 0.4)))
                else:         # a post with a sign
                    chk.add_clutter(shapes.pole(x, y, -0.1, rng.uniform(2.0, 4.0),
                                                radius=rng.uniform(0.04, 0.1), refl=r))
        x += rng.uniform(*spacing)


def verge_clutter(lay: Layout, y_edge: float, side: float, spacing, refl=(0.2, 0.6)):
    """Dense verge clutter beyond a highway's guard rail at ``y_edge``: posts, signs and
    bushes 0.5-6 m out, one every ``spacing`` (lo, hi) [m], where they meet nothing."""
    rng = lay.rng
    chk = Checked(lay)
    x = -SPAWN_RANGE + rng.uniform(0, spacing[1])
    while x < SPAWN_RANGE:
        y = y_edge + side * rng.uniform(0.5, 6.0)
        r = rng.uniform(*refl)
        if rng.random() < 0.5:
            chk.add_clutter(shapes.pole(x, y, -0.1, rng.uniform(1.0, 3.0),
                                        radius=rng.uniform(0.05, 0.12), refl=r))
        else:
            chk.add_clutter(shapes.bush(x, y, -0.2, rng.uniform(0.5, 2.0),
                                        rng.uniform(0.5, 1.5), rng.uniform(0.8, 2.5),
                                        refl=r), block=False)
        x += rng.uniform(*spacing)
