"""--video: one GIF frame per policy step, with the drawing colours of the contract."""

from dataclasses import replace

import numpy as np

from sim_harness.config import EnvConfig, default_config
from sim_harness.video import write_video


def test_gif_has_a_frame_per_step_and_draws_hulls(tmp_path):
    import imageio.v2 as imageio

    base = default_config()
    cfg = replace(base, env=EnvConfig(vehicles=6, duration=1.0))
    path = write_video(cfg, 0, tmp_path / "e.gif")
    frames = imageio.mimread(path)
    assert len(frames) == 6
    img = np.asarray(frames[-1])[..., :3].astype(int)
    red = (img[..., 0] > 200) & (img[..., 1] < 80) & (img[..., 2] < 80)
    blue = (img[..., 2] > 150) & (img[..., 0] < 80) & (img[..., 1] < 80)
    assert red.any() and blue.any()
