"""CollisionChecker (FCL broadphase) against pairwise collides and shapely."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from uncertain_objects import CollisionChecker, collides
from uncertain_objects.boxes import box_corners
from uncertain_objects.geometry import convex_hull_points

# (narrowphase, broadphase) combinations; the default is sat over FCL's tree.
PHASES = [dict(narrowphase="sat", broadphase="fcl"), dict(narrowphase="fcl", broadphase="fcl"),
          dict(narrowphase="sat", broadphase="numpy")]


def random_hulls(rng: np.random.Generator, n: int, spread: float = 20.0) -> list[np.ndarray]:
    out = []
    for _ in range(n):
        k = int(rng.integers(3, 40))
        centre = rng.uniform(-spread, spread, 2)
        axes = rng.uniform(0.3, 3, 2)
        out.append(convex_hull_points(centre + rng.standard_normal((k, 2)) * axes))
    return out


def random_rects(rng: np.random.Generator, n: int, spread: float = 20.0, length=4.5, width=1.9):
    xy = rng.uniform(-spread, spread, (n, 2))
    yaw = rng.uniform(-np.pi, np.pi, n)
    return box_corners(xy[:, 0], xy[:, 1], yaw, length, width)


def pairwise(egos, hulls) -> np.ndarray:
    return np.array([[shapely.Polygon(e).intersects(shapely.Polygon(h)) for h in hulls]
                     for e in egos], dtype=bool).reshape(len(egos), len(hulls))


@pytest.mark.parametrize("phases", PHASES)
def test_query_agrees_with_pairwise_collides(phases):
    rng = np.random.default_rng(31)
    hulls = random_hulls(rng, 40)
    egos = random_rects(rng, 30)
    checker = CollisionChecker(hulls, **phases)
    got = checker.query(egos)
    ref = np.array([[collides(e, h) for h in hulls] for e in egos])
    assert got.shape == (30, 40)
    assert got.any() and not got.all()
    np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(got, pairwise(egos, hulls))


@pytest.mark.parametrize("phases", PHASES)
def test_moved_ego_objects_give_fresh_answers(phases):
    """Queries reuse and move the ego boxes; every answer must match a fresh check."""
    rng = np.random.default_rng(32)
    hulls = random_hulls(rng, 25, spread=10)
    checker = CollisionChecker(hulls, **phases)
    for _ in range(5):
        egos = random_rects(rng, 12, spread=10)
        np.testing.assert_array_equal(checker.query(egos), pairwise(egos, hulls))
    # Another size, then general convex (non-rectangular) ego polygons.
    egos = random_rects(rng, 12, spread=10, length=2.0, width=1.0)
    np.testing.assert_array_equal(checker.query(egos), pairwise(egos, hulls))
    egos = random_hulls(rng, 12, spread=10)
    np.testing.assert_array_equal(checker.query(egos), pairwise(egos, hulls))
    # Clockwise rectangles.
    egos = random_rects(rng, 12, spread=10)[:, ::-1]
    np.testing.assert_array_equal(checker.query(egos), pairwise(egos, hulls))


@pytest.mark.parametrize("phases", PHASES)
def test_time_indexed_trajectories_agree_with_pairwise(phases):
    rng = np.random.default_rng(33)
    n_steps, n_traj = 6, 5
    hulls = [random_hulls(rng, int(rng.integers(0, 12)), spread=15) for _ in range(n_steps)]
    x = np.linspace(-15, 15, n_steps)
    ego = np.stack([box_corners(x, np.full(n_steps, lane), 0.0, 4.5, 1.9)
                    for lane in np.linspace(-12, 12, n_traj)])
    checker = CollisionChecker(hulls, **phases)
    assert checker.n_hulls == [len(h) for h in hulls]
    res = checker.query_trajectories(ego)
    ref = np.zeros((n_traj, n_steps), dtype=bool)
    ref_hits = [[] for _ in range(n_traj)]
    for i in range(n_traj):
        for t in range(n_steps):
            for j, h in enumerate(hulls[t]):
                if collides(ego[i, t], h):
                    ref[i, t] = True
                    ref_hits[i].append((t, j))
    np.testing.assert_array_equal(res.by_step, ref)
    np.testing.assert_array_equal(res.collides, ref.any(axis=1))
    assert res.hits == ref_hits
    assert ref.any()
    # A hull of step t never answers for another step.
    for t in range(n_steps):
        np.testing.assert_array_equal(checker.query(ego[:, t], step=t),
                                      pairwise(ego[:, t], hulls[t]))


def test_mapping_of_steps_and_empty_steps():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    checker = CollisionChecker({0.5: [sq + [10, 0]], 0.0: [sq], 1.0: []})
    assert checker.steps == (0.0, 0.5, 1.0)
    ego = np.stack([sq + [0.5, 0], sq + [9.5, 0], sq + [0.5, 0]])[None]  # one trajectory
    res = checker.query_trajectories(ego)
    assert res.by_step.tolist() == [[True, True, False]]
    assert res.hits == [[(0.0, 0), (0.5, 0)]]
    with pytest.raises(ValueError, match="step"):
        checker.query([sq], step=2.0)


def test_swept_footprints_catch_tunnelling():
    """An ego that jumps over a thin hull between two samples is caught only when swept."""
    wall = np.array([[4.0, -3.0], [4.5, -3.0], [4.5, 3.0], [4.0, 3.0]])
    x = np.array([0.0, 9.0])
    ego = box_corners(x, np.zeros(2), 0.0, 4.5, 1.9)[None]
    checker = CollisionChecker([[wall], [wall]])
    assert not checker.query_trajectories(ego).collides[0]
    res = checker.query_trajectories(ego, swept=True)
    assert res.collides[0] and res.hits == [[(0, 0)]]


def test_bad_inputs():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    with pytest.raises(ValueError, match="single polygon"):
        CollisionChecker(sq.tolist())
    with pytest.raises(ValueError, match=r"hulls\[1\]"):
        CollisionChecker([sq, [[0, 0], [1, 1], [2, 2]]])
    checker = CollisionChecker([sq])
    with pytest.raises(ValueError, match="ego_polygons"):
        checker.query([[[0, 0], [1, 0], [2, 0]]])
    with pytest.raises(ValueError, match="ego_footprints"):
        checker.query_trajectories(np.zeros((2, 3, 4, 2)))
    assert checker.query(np.zeros((0, 4, 2))).shape == (0, 1)
    assert CollisionChecker([]).query([sq]).shape == (1, 0)
    with pytest.raises(ValueError, match="sat"):
        CollisionChecker([sq], narrowphase="gjk")
    with pytest.raises(ValueError, match="numpy"):
        CollisionChecker([sq], broadphase="sap")
    with pytest.raises(ValueError, match="narrowphase"):
        CollisionChecker([sq], narrowphase="fcl", broadphase="numpy")


def test_real_hulls_per_step_agree_with_shapely():
    """Joint hulls of predicted objects (the Hull fast path) against shapely."""
    from catalogue import CATALOGUE

    from uncertain_objects import UncertainBoxes, confidence_hulls

    # The huge objects' hulls would cover every ego placement.
    boxes = UncertainBoxes.from_list([b for k, b in CATALOGUE.items() if "huge" not in k])
    hulls = [confidence_hulls(boxes, p) for p in (0.5, 0.9, 0.99)]
    rng = np.random.default_rng(34)
    ego = np.stack([random_rects(rng, 3, spread=20) for _ in range(8)])  # (8 traj, 3 steps)
    for phases in PHASES:
        res = CollisionChecker(hulls, **phases).query_trajectories(ego)
        for i in range(8):
            for t in range(3):
                ref = any(shapely.Polygon(ego[i, t]).intersects(h.polygon) for h in hulls[t])
                assert res.by_step[i, t] == ref
    assert res.by_step.any() and not res.by_step.all()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_hulls=st.integers(0, 15), n_ego=st.integers(1, 10))
def test_query_property(seed, n_hulls, n_ego):
    rng = np.random.default_rng(seed)
    hulls = random_hulls(rng, n_hulls, spread=8)
    egos = random_rects(rng, n_ego, spread=8, length=rng.uniform(0.5, 6), width=1.0)
    for phases in PHASES:
        got = CollisionChecker(hulls, **phases).query(egos)
        np.testing.assert_array_equal(got, pairwise(egos, hulls))


class VertexOnly:
    """A polygon known only by its ``vertices`` (validated, unlike a Hull)."""

    def __init__(self, vertices):
        self.vertices = np.asarray(vertices, dtype=np.float64)


def moving_hulls(rng: np.random.Generator, n_obj: int, n_steps: int, shuffle: bool = False):
    """Per step, the hulls of objects moving along x (one index per object unless shuffled)."""
    base = random_hulls(rng, n_obj, spread=25)
    speed = rng.uniform(-3, 3, (n_obj, 2)) * [1.0, 0.1]
    steps = []
    for t in range(n_steps):
        step = [h * (1 + 0.02 * t) - h.mean(axis=0) * 0.02 * t + speed[j] * t
                for j, h in enumerate(base)]
        if shuffle:
            step = [step[j] for j in rng.permutation(n_obj)]
        steps.append(step[: n_obj - (t % 3)])  # counts differ per step
    return steps


@pytest.mark.parametrize("shuffle", [False, True])
@pytest.mark.parametrize("phases", PHASES)
def test_shared_step_proxies_agree_with_pairwise(phases, shuffle):
    """Proxies over several steps (tight tracks) and one-step proxies (shuffled indices)."""
    rng = np.random.default_rng(35)
    n_steps, n_traj = 13, 7
    hulls = moving_hulls(rng, 12, n_steps, shuffle)
    t = np.arange(n_steps)
    ego = np.stack([box_corners(-25 + v * t, lane + 0.2 * t, 0.05 * t, 4.5, 1.9)
                    for v, lane in zip(rng.uniform(1, 5, n_traj), np.linspace(-8, 8, n_traj))])
    checker = CollisionChecker(hulls, **phases)
    if phases["broadphase"] == "fcl":  # tracks share proxies; shuffled indices do not
        assert (len(checker._tree) < sum(checker.n_hulls) / 2) != shuffle
    res = checker.query_trajectories(ego)
    ref = [[pairwise(ego[i, s][None], hulls[s])[0] for s in range(n_steps)]
           for i in range(n_traj)]
    np.testing.assert_array_equal(res.by_step, [[r.any() for r in row] for row in ref])
    assert res.hits == [[(s, j) for s in range(n_steps) for j in np.flatnonzero(ref[i][s])]
                        for i in range(n_traj)]
    assert res.by_step.any() and not res.by_step.all()


def test_trusted_and_validated_inputs_agree():
    """Hull objects (trusted), vertex arrays, vertex-only objects, shapely polygons and
    clockwise or padded inputs (validated) give the same answers."""
    from uncertain_objects import UncertainBoxes, confidence_hulls

    rng = np.random.default_rng(36)
    mean = np.column_stack([rng.uniform(-20, 20, 15), rng.uniform(-6, 6, 15),
                            np.full(15, np.log(4.5)), np.full(15, np.log(1.9)),
                            np.zeros(15), np.ones(15)])
    boxes = UncertainBoxes(mean, var=np.tile([0.3, 0.2, 0.01, 0.01, 0.01, 0.002], (15, 1)))
    hulls = [confidence_hulls(boxes, p) for p in (0.5, 0.9, 0.99)]
    ego = np.stack([random_rects(rng, 3, spread=20) for _ in range(10)])  # (10 traj, 3 steps)
    forms = {
        "hull": hulls,
        "array": [[h.vertices for h in s] for s in hulls],
        "clockwise": [[h.vertices[::-1].tolist() for h in s] for s in hulls],
        "vertex_only": [[VertexOnly(h.vertices) for h in s] for s in hulls],
        "shapely": [[h.polygon for h in s] for s in hulls],
        "repeated_vertex": [[np.vstack([h.vertices, h.vertices[:1]]) for h in s] for s in hulls],
    }
    egos = {
        "array": ego,
        "nested": [[VertexOnly(p) for p in tr] for tr in ego],
        "clockwise": ego[:, :, ::-1],
        "list": ego.tolist(),
    }
    ref = None
    for phases in PHASES:
        for hname, hs in forms.items():
            checker = CollisionChecker(hs, **phases)
            for ename, e in egos.items():
                res = checker.query_trajectories(e)
                if ref is None:
                    ref = res
                    assert ref.by_step.any() and not ref.by_step.all()
                np.testing.assert_array_equal(res.by_step, ref.by_step, err_msg=f"{hname} {ename}")
                assert res.hits == ref.hits, (phases, hname, ename)
    for i in range(10):
        for t in range(3):
            assert ref.by_step[i, t] == any(shapely.Polygon(ego[i, t]).intersects(h.polygon)
                                            for h in hulls[t])


def test_validation_still_names_bad_polygons():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    with pytest.raises(ValueError, match=r"hulls\[1\]\[0\]"):
        CollisionChecker([[sq], [VertexOnly([[0, 0], [1, 1], [2, 2]])]])
    bad = np.stack([sq, sq])[None].copy()
    bad[0, 1, 2] = np.nan
    with pytest.raises(ValueError, match=r"ego_footprints\[0\]\[1\]"):
        CollisionChecker([[sq], [sq]]).query_trajectories(bad)
