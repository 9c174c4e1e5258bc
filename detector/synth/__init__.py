"""Synthetic lidar scenes in KITTI format: a ray-casting HDL-64E-like simulator, urban
and highway scene profiles, and a dataset writer.

Real KITTI cannot be downloaded here, so the detector trains on these scans; they are
made to look like KITTI's (checked against the real fixture scans by
``benchmarks/bench_synth.py`` and ``tests/test_synth_lidar.py``): 64 beams in the
HDL-64E's two blocks, about 110k points a scan, rings nearly full (about 1850 of 2083
columns), reflectance in [0, 1] quantised to 0.01 with road around 0.25-0.35, many
zeros beyond 40 m, bright number plates and lamps, porous vegetation, glass that lets
rays through. What differs between simulators and real sensors is drawn afresh per
scan (intensity scale and per-beam gain, range noise and bias, beam elevation jitter,
drop-out rates, mixed pixels at depth edges, ground slope and undulation, object
proportions).

Modules: :mod:`~detector.synth.shapes` (objects and clutter as primitives),
:mod:`~detector.synth.lidar` (the ray caster), :mod:`~detector.synth.scenes` (profiles),
:mod:`~detector.synth.labels` (occlusion, truncation, 2-D boxes),
:mod:`~detector.synth.writer` (the dataset), :mod:`~detector.synth.cli`
(``uncertain-objects synth``).

Labelling decisions: every object within 75 m of the sensor (all that are placed) is
labelled, all around (behind the camera too, with truncation 1 and an empty 2-D box);
objects that no return lands on are kept with occlusion level 3 (KITTI's "unknown"),
so the benchmark ignores them instead of counting misses. Pedestrians and cyclists are
oversampled relative to KITTI so most frames hold some (see
:mod:`~detector.synth.scenes`).

Examples
--------
>>> import numpy as np
>>> from detector.synth import LidarConfig, LidarSimulator, random_scene
>>> rng = np.random.default_rng(0)
>>> points, owner = LidarSimulator(LidarConfig.fast()).scan(random_scene(rng), rng)
>>> points.shape[1], points.dtype.name
(4, 'float32')

From highway-env poses (the harness): ``Scene.from_boxes(boxes, ["Car"] * len(boxes))``
with boxes ``[x, y, z, l, w, h, yaw]`` in the sensor frame (z the box centre: -1.73 +
h / 2 on flat ground).
"""

from detector.synth.lidar import GROUND, MIXED, Ground, LidarConfig, LidarSimulator, ScanResult
from detector.synth.scenes import PROFILES, Scene, random_scene
from detector.synth.shapes import CLUTTER
from detector.synth.writer import generate_dataset

__all__ = ["generate_dataset", "Scene", "LidarConfig", "LidarSimulator", "ScanResult",
           "Ground", "random_scene", "PROFILES", "GROUND", "CLUTTER", "MIXED"]

