"""Detector perception: a simulated 360-degree lidar scan through the bundled detector.

Per frame: the highway-env vehicles become a :class:`detector.synth.Scene` in the ego's
sensor frame (each vehicle keeps one body shape and paint for the whole episode; flat
road 1.73 m below the sensor, with its lane lines), the data pipeline's
:class:`~detector.synth.LidarSimulator` casts the training sensor's rays, the grid map
is built on the 360-degree spec (:meth:`detector.gridmap.GridSpec.surround` with the
detector's own layer settings), and the detector's uncertain boxes are turned into the
road frame (``frame="road"``, the sensor origin at the ego). As in
:meth:`detector.api.Detector.detect`, detections with fewer than the detector's
``settings.min_points`` returns off the ground are dropped (:mod:`detector.evidence`).
The detector runs without its deployed mirror augmentation for pedestrians
(:data:`detector.api.DEPLOY_FLIP`): the highway has none, and the second look would
double the network's work per frame for no detection the planner uses.
Each detection is matched to a true vehicle by the project's matching rule
(:func:`uncertain_objects.match_detections`) for the metrics only (``ids``).

With the ``calibrated`` hull the planner's hulls use the detector's calibrator
(:func:`detector_calibrator`): its variance scales and its level per class and
distance bin.

Needs the ``detector`` extra (torch); nothing here is imported by the other modes.
"""

from __future__ import annotations

import time
from functools import lru_cache

import numpy as np

from sim_harness.config import DetectorSettings, SimConfig
from sim_harness.env_adapter import Scene
from sim_harness.errors import PerceptionUnavailable
from uncertain_objects import UncertainBoxes, match_detections, wrap_angle

SENSOR_HEIGHT = 1.73  # sensor above the road [m], as in the training data
VEHICLE_HEIGHT = 1.5  # highway-env has no heights [m]
DETECTOR_STAGES = ("scan", "gridmap", "detector")


@lru_cache(maxsize=4)
def _load(model: str | None, threads: int):
    try:
        import torch

        from detector import load_detector
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise PerceptionUnavailable(
            f"perception 'detector' needs the detector extra (pip install "
            f"'uncertain-objects[detector]'): {exc}") from None
    torch.set_num_threads(int(threads))
    return load_detector(model, device="cpu", flip_tta=())


def detector_calibrator(settings: DetectorSettings):
    """The detector's :class:`uncertain_objects.Calibrator` (PerceptionUnavailable when
    its weights ship without one)."""
    det = _load(settings.model, settings.threads)
    if det.calibrator is None:
        raise PerceptionUnavailable(
            f"hull 'calibrated' needs a calibration file next to the weights of "
            f"{settings.model or 'the bundled default'!r} (uncertain-objects calibrate)")
    return det.calibrator


class DetectorPerception:
    """Simulated 360-degree lidar scan -> grid map -> detector -> road-frame detections.

    Parameters
    ----------
    cfg : the setting; ``cfg.detector`` holds the detector settings.

    Attributes
    ----------
    timings : wall time spent per stage (``scan``, ``gridmap``, ``detector``) [s].
    """

    def __init__(self, cfg: SimConfig) -> None:
        from detector.gridmap import GridSpec
        from detector.synth import LidarConfig, LidarSimulator

        s = cfg.detector
        self.settings = s
        self.detector = _load(s.model, s.threads)
        if cfg.planner.hull == "calibrated":
            detector_calibrator(s)  # raises with the reason when there is none
        r = float(s.half_extent)
        self.spec = GridSpec.from_dict({**self.detector.spec.to_dict(),
                                        "x_range": (-r, r), "y_range": (-r, r)})
        lidar = LidarConfig.fast() if s.lidar == "fast" else LidarConfig()
        self.lidar = LidarSimulator(lidar)
        self.timings = dict.fromkeys(DETECTOR_STAGES, 0.0)
        self._looks: dict[int, tuple[np.ndarray, float]] = {}
        self._look_seed: int | None = None

    def _scene(self, scene: Scene, rng: np.random.Generator):
        """The synthetic-lidar scene of the vehicles, in the ego's sensor frame."""
        from detector.synth import Ground
        from detector.synth import Scene as LidarScene
        from detector.synth.scenes import N_SHAPE_PARAMS, reflectance

        if self._look_seed is None:
            self._look_seed = int(rng.integers(2**62))
        ex, ey, eyaw = (float(v) for v in scene.ego[:3])
        c, s = np.cos(eyaw), np.sin(eyaw)
        dx, dy = scene.xy[:, 0] - ex, scene.xy[:, 1] - ey
        x, y = c * dx + s * dy, -s * dx + c * dy
        yaw = wrap_angle(scene.yaw - eyaw)
        n = len(scene)
        boxes = np.c_[x, y, np.full(n, -SENSOR_HEIGHT + VEHICLE_HEIGHT / 2), scene.length,
                      scene.width, np.full(n, VEHICLE_HEIGHT), yaw]
        shape = np.empty((n, N_SHAPE_PARAMS))
        refl = np.empty(n)
        for k, vid in enumerate(scene.ids.tolist()):
            if vid not in self._looks:
                g = np.random.default_rng([self._look_seed, int(vid)])
                self._looks[vid] = (g.random(N_SHAPE_PARAMS), float(reflectance(g, ["Car"])[0]))
            shape[k], refl[k] = self._looks[vid]
        half = 0.5 * scene.lane_width
        edges = np.unique(np.round(np.r_[scene.lanes_y - half, scene.lanes_y[-1:] + half] - ey,
                                   6))
        ground = Ground(z0=-SENSOR_HEIGHT, road_yaw=-eyaw,
                        road_offset=float(np.mean(scene.lanes_y) - ey),
                        road_half_width=float(half * scene.lanes_y.size + 0.5),
                        marking_offsets=tuple(float(e) for e in edges),
                        marking_dashed=(False,) * edges.size)
        return LidarScene(boxes=boxes, classes=np.array(["Car"] * n, dtype=object),
                          shape_params=shape, reflectance=refl, ground=ground)

    def detect(self, scene: Scene, rng: np.random.Generator) -> UncertainBoxes:
        import torch

        s, det, clock = self.settings, self.detector, time.perf_counter
        t = clock()
        points, _ = self.lidar.scan(self._scene(scene, rng), rng)
        self.timings["scan"] += clock() - t
        t = clock()
        grid = det.grid(points, self.spec)
        self.timings["gridmap"] += clock() - t
        t = clock()
        # MC dropout draws from torch's generator: seed it from the episode's stream so
        # a seed gives the same episode, without touching the caller's torch state
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(rng.integers(2**62)))
            # the scan goes along so that the evidence filter (>= min_points returns
            # off the ground, the detector's settings) acts as in Detector.detect
            found = det.detect_grid(grid, s.passes, s.mode, self.spec, points=points)
        found = found.select(np.flatnonzero(found.scores >= s.min_score))
        boxes = found.to_uncertain_boxes()
        self.timings["detector"] += clock() - t
        road = boxes.transform((float(scene.ego[0]), float(scene.ego[1]), float(scene.ego[2])),
                               frame="road")
        truth = np.full(len(road), -1, dtype=np.int64)
        if len(scene) and len(road):
            m = match_detections(road.mean[:, :2], list(road.labels), road.scores, scene.xy,
                                 ["Car"] * len(scene))
            truth[m.pairs[:, 0]] = scene.ids[m.pairs[:, 1]]
        return road.replace_arrays(ids=truth)


__all__ = ["DETECTOR_STAGES", "DetectorPerception", "detector_calibrator"]
