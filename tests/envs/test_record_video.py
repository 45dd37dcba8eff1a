"""gymnasium's RecordVideo on `atc_env/Arrivals-v0`: a short real episode becomes an .mp4 (moviepy,
the `rl` extra, writes it; imageio's ffmpeg reads it back here)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import atc_env  # noqa: F401  (registers atc_env/Arrivals-v0)

pytest.importorskip(
    "moviepy", reason="RecordVideo needs moviepy (the rl extra: pip install -e '.[rl]')"
)


def test_record_video_writes_an_mp4_of_the_episode(tmp_path):
    from gymnasium.wrappers import RecordVideo

    env = gymnasium.make("atc_env/Arrivals-v0", render_mode="rgb_array", config={"max_cycles": 12})
    folder = tmp_path / "videos"  # a new folder: RecordVideo warns when it exists
    env = RecordVideo(
        env, str(folder), episode_trigger=lambda episode: episode == 0, disable_logger=True
    )
    obs, info = env.reset(seed=0)
    steps, done = 0, False
    while not done:
        obs, _, terminated, truncated, info = env.step(7)  # straight and level
        steps += 1
        done = terminated or truncated
    env.close()
    (video,) = sorted(folder.glob("*.mp4"))
    assert video.stat().st_size > 10_000
    # It holds the episode: one frame at reset and one per step, each a frame of the env's size.
    import imageio.v2 as imageio

    with imageio.get_reader(str(video), "ffmpeg") as reader:
        frames = [np.asarray(f) for f in reader]
    assert len(frames) == steps + 1 and frames[0].shape[:2] == (600, 600)
    assert np.ptp(frames[-1].astype(int)) > 100  # a picture, not a blank frame
