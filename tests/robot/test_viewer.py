"""Watching the robot: which frames an episode gives, and PNG / GIF files that are the same every time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from dgac.envs.inmoov import InMoovReachEnv
from dgac.errors import DgacError
from dgac.robot.teacher import IKReachTeacher
from dgac.robot.viewer import episode_frames, save_frames


@pytest.fixture(scope="module")
def frames() -> list[np.ndarray]:
    env = InMoovReachEnv(render_mode="rgb_array", render_width=48, render_height=36)
    try:
        with IKReachTeacher(env) as teacher:
            first = episode_frames(env, teacher, steps=10, every=4, seed=2)
            again = episode_frames(env, teacher, steps=10, every=4, seed=2)
    finally:
        env.close()
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))  # deterministic
    return first


def test_frames_after_reset_every_k_steps_and_the_last(frames: list[np.ndarray]) -> None:
    assert len(frames) == 4  # after reset, steps 4 and 8, and step 10
    assert all(f.shape == (36, 48, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[-1])  # the arm moved


def test_png_is_the_last_frame_and_gif_bytes_repeat(frames: list[np.ndarray], tmp_path: Path) -> None:
    save_frames(frames, tmp_path / "still.png")
    with Image.open(tmp_path / "still.png") as image:
        assert np.array_equal(np.asarray(image.convert("RGB")), frames[-1])
    save_frames(frames, tmp_path / "a.gif", frame_seconds=0.05)
    save_frames(frames, tmp_path / "b.gif", frame_seconds=0.05)
    assert (tmp_path / "a.gif").read_bytes() == (tmp_path / "b.gif").read_bytes()
    with Image.open(tmp_path / "a.gif") as image:
        assert image.n_frames == 4 and image.size == (48, 36) and image.info["duration"] == 50


def test_bad_requests_are_one_line_errors(frames: list[np.ndarray], tmp_path: Path) -> None:
    with pytest.raises(DgacError, match=r"\.png"):
        save_frames(frames, tmp_path / "x.jpg")
    with pytest.raises(DgacError):
        save_frames([], tmp_path / "x.png")
    env = InMoovReachEnv()
    try:
        with pytest.raises(DgacError, match="render_mode"):
            episode_frames(env, None, steps=1, every=1, seed=0)
    finally:
        env.close()
