"""The one module that touches highway-env; past it all is in the road frame (docs/design.md).

highway-env's road frame has x along the road, y pointing right and headings turning
clockwise. The harness uses the road frame of docs/design.md (y left) instead: x
along the road, y to the left, counter-clockwise yaw. The two differ by the reflection
``S = diag(1, -1)``: y, the heading, the lateral velocity, the steering angle and
``sin 2phi`` change sign, and a covariance ``C`` over an affected pair becomes
``S C S``. The helpers below apply it to struct-of-arrays input, and
:class:`HighwayAdapter` applies it to every state that leaves or action that enters
highway-env.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_harness.config import ACCEL_RANGE, EnvConfig

#: Sign flips of the reflection on the parameter vector [x, y, log l, log w, sin 2phi, cos 2phi].
PARAM_SIGNS = np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0])
#: Sign flips on a tracker state [x, y, vx, vy].
STATE_SIGNS = np.array([1.0, -1.0, 1.0, -1.0])

STEERING_RANGE = (-np.pi / 4, np.pi / 4)  # [rad]
SPEED_RANGE = (0.0, 40.0)  # the ego never reverses [m/s]


def reflect(mean: np.ndarray, cov: np.ndarray | None = None,
            signs: np.ndarray = PARAM_SIGNS) -> tuple[np.ndarray, np.ndarray | None]:
    """Apply the reflection between highway-env's frame and the road frame of docs/design.md.

    The map is its own inverse, so the same call converts either way.

    Parameters
    ----------
    mean : (..., D) vectors; ``signs`` gives the sign of each component.
    cov : optional (..., D, D) covariances, returned as ``S C S``.
    signs : (D,) the diagonal of ``S``: :data:`PARAM_SIGNS` for the 6-parameter
        box vector, :data:`STATE_SIGNS` for [x, y, vx, vy].
    """
    signs = np.asarray(signs, dtype=np.float64)
    mean = np.asarray(mean, dtype=np.float64)
    if mean.shape[-1:] != signs.shape:
        raise ValueError(f"mean must end in dimension {signs.size}, got shape {mean.shape}")
    out_cov = None
    if cov is not None:
        cov = np.asarray(cov, dtype=np.float64)
        if cov.shape[-2:] != (signs.size, signs.size):
            raise ValueError(f"cov must end in ({signs.size}, {signs.size}), got {cov.shape}")
        out_cov = cov * signs[:, None] * signs[None, :]
    return mean * signs, out_cov


@dataclass(frozen=True)
class Scene:
    """Ground truth at one policy step, road frame of docs/design.md (y left).

    Attributes
    ----------
    time : simulated time [s].
    ids : (N,) stable integer id of each other vehicle.
    xy : (N, 2) centre [m].
    yaw : (N,) heading [rad], counter-clockwise from +x.
    length, width : (N,) footprint [m].
    velocity : (N, 2) [m/s].
    ego : (4,) ego state [x, y, yaw, speed] in [m, m, rad, m/s].
    ego_length, ego_width : ego footprint [m].
    lanes_y : (L,) lane centre lines [m], lane 0 the leftmost.
    lane_width : [m].
    crashed : highway-env's crash flag for the ego.
    """

    time: float
    ids: np.ndarray
    xy: np.ndarray
    yaw: np.ndarray
    length: np.ndarray
    width: np.ndarray
    velocity: np.ndarray
    ego: np.ndarray
    ego_length: float
    ego_width: float
    lanes_y: np.ndarray
    lane_width: float
    crashed: bool

    def __len__(self) -> int:
        return int(self.ids.size)

    @property
    def ego_lane(self) -> int:
        """Index of the lane whose centre is nearest the ego."""
        return int(np.argmin(np.abs(self.lanes_y - self.ego[1])))


def no_reversing(vehicles) -> None:
    """Stop vehicles that highway-env drove backwards (in place).

    highway-env lets a vehicle's speed fall to ``Vehicle.MIN_SPEED`` (-40 m/s): an IDM
    car that brakes hard behind a stopped one keeps braking through zero and reverses
    into whoever stopped behind it. On a highway nobody reverses, so a negative speed
    is set to 0 after every policy step (the ego's own speed range starts at 0).
    """
    for v in vehicles:
        if v.speed < 0.0:
            v.speed = 0.0


class HighwayAdapter:
    """A highway-env episode seen and driven in the road frame of docs/design.md.

    Parameters
    ----------
    cfg : the scene.
    ego : ``"planner"`` drives the ego through ContinuousAction (acceleration [m/s^2],
        steering [rad]); ``"idm"`` hands it to highway-env's IDM/MOBIL model.
    render : keep highway-env able to render RGB frames.
    observe : let highway-env compute its own observation every step (False, the
        default: nothing reads it, so :meth:`reset` replaces it by a constant array of
        the observation space's shape; the dynamics do not depend on it).

    Examples
    --------
    >>> adapter = HighwayAdapter(EnvConfig(vehicles=5, duration=2.0))  # doctest: +SKIP
    >>> scene = adapter.reset(seed=0)  # doctest: +SKIP
    >>> scene = adapter.step(np.array([0.0, 0.0]))  # doctest: +SKIP
    """

    def __init__(self, cfg: EnvConfig, ego: str = "planner", observe: bool = False) -> None:
        import gymnasium as gym
        import highway_env  # noqa: F401  (registers the highway-env ids)

        if ego not in ("planner", "idm"):
            raise ValueError(f"ego must be 'planner' or 'idm', got {ego!r}")
        self.cfg = cfg
        self.ego_mode = ego
        self.observe = observe
        config = {
            # The harness reads the scene directly; keep highway-env's own observation cheap.
            "observation": {"type": "Kinematics", "vehicles_count": 1, "features": ["x"],
                            "normalize": False, "clip": False},
            "action": {"type": "ContinuousAction", "acceleration_range": ACCEL_RANGE,
                       "steering_range": STEERING_RANGE, "speed_range": SPEED_RANGE},
            "lanes_count": cfg.lanes,
            "vehicles_count": cfg.vehicles,
            "vehicles_density": cfg.density,
            "duration": cfg.duration,
            "policy_frequency": cfg.policy_frequency,
            "simulation_frequency": cfg.simulation_frequency,
        }
        self.env = gym.make(cfg.env_id, config=config)
        self._ids: dict[int, int] = {}
        self.terminated = False
        self.truncated = False

    @property
    def road(self):
        return self.env.unwrapped.road

    @property
    def vehicle(self):
        return self.env.unwrapped.vehicle

    def reset(self, seed: int) -> Scene:
        """Start an episode; the same seed gives the same traffic."""
        self.env.reset(seed=int(seed))
        if not self.observe:
            self._skip_observation()
        self._ids = {}
        self.terminated = self.truncated = False
        if self.ego_mode == "idm":
            from highway_env.vehicle.behavior import IDMVehicle

            unwrapped = self.env.unwrapped
            old = unwrapped.vehicle
            new = IDMVehicle(self.road, old.position, heading=old.heading, speed=old.speed,
                             target_lane_index=old.lane_index, target_speed=30.0)
            self.road.vehicles[self.road.vehicles.index(old)] = new
            unwrapped.controlled_vehicles = [new]
        if self.cfg.vehicle_size == "kitti":
            self._kitti_sizes(np.random.default_rng([int(seed), 5]))
        return self.scene()

    def _skip_observation(self) -> None:
        """Replace highway-env's per-step observation (made again at every reset) by a
        constant array: the harness reads the scene directly (:meth:`scene`)."""
        obs_type = self.env.unwrapped.observation_type
        space = obs_type.space()
        shape, dtype = space.shape, space.dtype
        obs_type.observe = lambda: np.zeros(shape, dtype=dtype)  # a new array each step

    def _kitti_sizes(self, rng: np.random.Generator) -> None:
        """Give every other vehicle a KITTI car's length and width (clipped normals)."""
        from sim_harness.config import KITTI_CAR_SIZE

        mean, std, lo, hi = (np.asarray(a) for a in KITTI_CAR_SIZE)
        for v in self.road.vehicles:
            if v is self.vehicle:
                continue
            length, width = np.clip(mean + std * rng.standard_normal(2), lo, hi)
            v.LENGTH, v.WIDTH = float(length), float(width)
            v.diagonal = float(np.hypot(length, width))

    def step(self, action: np.ndarray | None) -> Scene:
        """Advance one policy step.

        Parameters
        ----------
        action : (2,) [acceleration [m/s^2], steering [rad]] in the road frame of docs/design.md
            (positive steering turns left); ignored for the IDM ego.
        """
        if self.ego_mode == "idm":
            env_action = None
        else:
            action = np.asarray(action, dtype=np.float64)
            if action.shape != (2,) or not np.all(np.isfinite(action)):
                raise ValueError(f"action must be 2 finite numbers, got {action!r}")
            env_action = np.array([
                _to_unit(action[0], ACCEL_RANGE),
                _to_unit(-action[1], STEERING_RANGE),  # the reflection flips steering
            ], dtype=np.float64)
        _, _, self.terminated, self.truncated, _ = self.env.step(env_action)
        no_reversing(self.road.vehicles)
        return self.scene()

    @property
    def done(self) -> bool:
        return bool(self.terminated or self.truncated)

    def scene(self) -> Scene:
        """The current ground truth, converted to the road frame of docs/design.md."""
        ego = self.vehicle
        others = [v for v in self.road.vehicles if v is not ego]
        ids = np.array([self._id(v) for v in others], dtype=np.int64)
        n = len(others)
        xy = np.array([v.position for v in others], dtype=np.float64).reshape(n, 2)
        vel = np.array([v.velocity for v in others], dtype=np.float64).reshape(n, 2)
        yaw = -np.array([v.heading for v in others], dtype=np.float64)
        xy[:, 1] *= -1.0
        vel[:, 1] *= -1.0
        lanes = self.road.network.lanes_list()
        lanes_y = -np.array([lane.start[1] for lane in lanes], dtype=np.float64)
        return Scene(
            time=float(self.env.unwrapped.time),
            ids=ids, xy=xy, yaw=yaw,
            length=np.array([v.LENGTH for v in others], dtype=np.float64),
            width=np.array([v.WIDTH for v in others], dtype=np.float64),
            velocity=vel,
            ego=np.array([ego.position[0], -ego.position[1], -ego.heading, ego.speed]),
            ego_length=float(ego.LENGTH), ego_width=float(ego.WIDTH),
            lanes_y=lanes_y, lane_width=float(lanes[0].width_at(0.0)),
            crashed=bool(ego.crashed),
        )

    def _id(self, vehicle) -> int:
        key = id(vehicle)
        if key not in self._ids:
            self._ids[key] = len(self._ids)
        return self._ids[key]

    def close(self) -> None:
        self.env.close()


def _to_unit(value: float, bounds: tuple[float, float]) -> float:
    lo, hi = bounds
    return float(np.clip(2.0 * (value - lo) / (hi - lo) - 1.0, -1.0, 1.0))
