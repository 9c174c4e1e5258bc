"""``--video``: a top-view GIF of one episode around the ego.

True boxes are green, the tracked (median) boxes blue, the hulls red and the planned
trajectory black; the view follows the ego. Drawn with matplotlib, written with Pillow:
one GIF frame per recorded policy step, each shown ``1 / fps`` seconds (GIF stores the
delay in hundredths of a second, so it is rounded to 10 ms); the file is written whole
or not at all.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from sim_harness.config import SimConfig
from sim_harness.episode import run_episode
from uncertain_objects.boxes import box_corners
from uncertain_objects.cli_errors import atomic_write_bytes


def frame_delay_ms(fps: float) -> int:
    """The GIF frame delay for ``fps`` frames per second [ms], in GIF's 10 ms steps."""
    if not (isinstance(fps, (int, float)) and np.isfinite(fps) and 0.5 <= fps <= 100):
        raise ValueError(f"fps must lie in [0.5, 100] frames per second, got {fps!r}")
    return int(10 * round(100.0 / fps))


def write_video(cfg: SimConfig, seed: int, path: Path, every: int = 1, fps: float = 10,
                view: tuple[float, float] = (-30.0, 70.0)) -> Path:
    """Run an episode and write its GIF (every ``every``-th policy step, ``fps`` frames
    per second; ``fps = policy frequency / every`` plays in real time); returns the
    path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon
    from PIL import Image

    delay = frame_delay_ms(fps)
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be an integer >= 1, got {every!r}")
    result = run_episode(cfg, seed, record=True)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 2.2), dpi=80)
    images = []
    for frame in result.frames[::every]:
        sc = frame.scene
        ax.clear()
        ex, ey = sc.ego[0], sc.ego[1]
        for y in np.r_[sc.lanes_y + sc.lane_width / 2, sc.lanes_y[-1] - sc.lane_width / 2]:
            ax.axhline(y, color="0.7", lw=0.8)
        for c in box_corners(sc.xy[:, 0], sc.xy[:, 1], sc.yaw, sc.length, sc.width):
            ax.add_patch(Polygon(c, closed=True, fill=False, ec="green", lw=1.2))
        for h in frame.hulls:
            ax.add_patch(Polygon(h.vertices, closed=True, fill=True, fc=(1, 0, 0, 0.15), ec="red",
                                 lw=0.8))
        for c in frame.tracks.corners():
            ax.add_patch(Polygon(c, closed=True, fill=False, ec="blue", lw=0.8))
        ego = box_corners(ex, ey, sc.ego[2], sc.ego_length, sc.ego_width)
        ax.add_patch(Polygon(ego, closed=True, fill=True, fc="0.3", ec="black"))
        ax.plot(frame.plan[:, 0], frame.plan[:, 1], "k-", lw=1.0)
        ax.set_xlim(ex + view[0], ex + view[1])
        ax.set_ylim(sc.lanes_y[-1] - sc.lane_width, sc.lanes_y[0] + sc.lane_width)
        ax.set_aspect("equal")
        ax.set_title(f"{cfg.perception}/{cfg.hull_label} p={cfg.planner.p:g}  t={sc.time:.1f}s"
                     f"  v={sc.ego[3]:.1f} m/s" + ("  CRASH" if sc.crashed else ""), fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.tight_layout()
        fig.canvas.draw()
        images.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    frames = [Image.fromarray(im) for im in images]
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:],
                   duration=delay, loop=0)
    atomic_write_bytes(path, buf.getvalue())
    return path
