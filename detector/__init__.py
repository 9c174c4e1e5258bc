"""detector: the two-stage MC-dropout lidar detector, KITTI data and synthetic scans.

``load_detector`` is imported lazily, so ``import detector.kitti`` never imports torch.
"""

__all__ = ["load_detector"]


def load_detector(*a, **k):
    """Load a detector; see :func:`detector.api.load_detector`."""
    from detector.api import load_detector as f

    return f(*a, **k)
