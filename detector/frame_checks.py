"""Checks of a whole split's files before a long command starts on it.

``detect``, ``calibrate`` and ``evaluate`` run a detector frame by frame for minutes; a
missing, empty or truncated scan as frame 300 would otherwise end the run there. The
check reads no scan: it stats each frame's files (a velodyne file's size says whether
it is empty or truncated), so it costs milliseconds for thousands of frames. NaN points
are found when a scan is read (:func:`detector.kitti.read_velodyne`).
"""

from __future__ import annotations

from detector.kitti import check_velodyne_size
from uncertain_objects.cli_errors import CommandError

__all__ = ["check_frames"]


def check_frames(ds, frames: int = 0, labels: bool = False) -> int:
    """Check the velodyne and calib files (and, with ``labels``, the label files) of the
    first ``frames`` frames of a :class:`~detector.dataset.KittiDataset` (0: all).

    Returns the number of frames checked; CommandError naming the first bad file and
    how many frames are bad otherwise.
    """
    n = len(ds) if frames <= 0 else min(frames, len(ds))
    if n == 0:
        raise CommandError(f"split {ds.split!r} of {ds.root} lists no frames")
    kinds = ("velodyne", "calib", "label") if labels else ("velodyne", "calib")
    bad: list[str] = []
    for i in range(n):
        for kind in kinds:
            path = ds.path(kind, i)
            if not path.is_file():
                bad.append(f"missing {path}")
            elif kind == "velodyne":
                try:
                    check_velodyne_size(path)
                except ValueError as exc:
                    bad.append(str(exc))
    if bad:
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        raise CommandError(f"split {ds.split!r} of {ds.root}: {bad[0]}{more}; nothing was "
                           f"run: fix or remove the frame (and its ImageSets line) first")
    return n
