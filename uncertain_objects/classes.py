"""The object classes: the one list of the class names the detector reports (KITTI's
evaluated classes) and the library's per-class defaults are keyed by."""

from __future__ import annotations

#: Class names, in the detector's class-index order (index 0 is "Car").
CLASSES: tuple[str, ...] = ("Car", "Pedestrian", "Cyclist")
