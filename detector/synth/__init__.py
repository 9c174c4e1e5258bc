"""Synthetic lidar scenes in KITTI format: a ray-casting HDL-64E-like simulator, urban
and highway scene profiles, and a dataset writer.

>>> from detector.synth import generate_dataset, Scene, LidarConfig, LidarSimulator
"""

from detector.synth.lidar import Ground, LidarConfig, LidarSimulator, ScanResult
from detector.synth.scenes import PROFILES, Scene, random_scene

__all__ = ["generate_dataset", "Scene", "LidarConfig", "LidarSimulator", "ScanResult",
           "Ground", "random_scene", "PROFILES"]


def __getattr__(name):
    if name == "generate_dataset":
        from detector.synth.writer import generate_dataset
        return generate_dataset
    raise AttributeError(f"module 'detector.synth' has no attribute {name!r}")
