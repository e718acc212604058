"""dgac play: a model's deterministic episodes as a GIF or MP4 of the env's rgb_array frames."""

from __future__ import annotations

import builtins
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image
from stable_baselines3 import PPO

from dgac.cli.main import main
from dgac.errors import DgacError
from dgac.experiments.runs.play import play

TINY_ID = "dgac-test/Paint-v0"
EPISODE_STEPS = 7


class PaintEnv(gym.Env[np.ndarray, np.ndarray]):
    """Seven steps; each frame paints the step number into its pixels; reward 1 a step."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None) -> None:
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._t = 0
        self._start = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._t, self._start = 0, int(seed or 0)
        return np.zeros(2, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._t += 1
        return np.zeros(2, np.float32), 1.0, False, self._t == EPISODE_STEPS, {}

    def render(self) -> np.ndarray:
        frame = np.zeros((6, 8, 3), np.uint8)
        frame[..., 0] = 30 * self._t  # the step
        frame[..., 1] = 40 * self._start  # the episode's reset seed
        return frame


gym.register(TINY_ID, entry_point=PaintEnv)


@pytest.fixture(scope="module")
def model_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("play") / "model.zip"
    PPO("MlpPolicy", PaintEnv(), n_steps=16, batch_size=16, seed=0, device="cpu").save(path)
    return path


def _gif_frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as gif:
        frames = []
        for i in range(gif.n_frames):
            gif.seek(i)
            frames.append(np.asarray(gif.convert("RGB")))
        return frames


def test_a_gif_holds_every_frame_of_every_episode_in_order(tmp_path: Path, model_zip: Path) -> None:
    result = play(model_zip, TINY_ID, episodes=2, seed=3, out=tmp_path / "video.gif")
    assert result.returns.tolist() == [7.0, 7.0] and result.lengths.tolist() == [7, 7]
    # 10 fps needs no thinning: the reset frame and 7 steps, twice.
    assert (result.frames, result.fps, result.out) == (16, 10.0, tmp_path / "video.gif")
    frames = _gif_frames(tmp_path / "video.gif")
    steps = [int(f[0, 0, 0]) // 30 for f in frames]
    seeds = [int(f[0, 0, 1]) // 40 for f in frames]
    assert steps == [*range(8), *range(8)] and seeds == [3] * 8 + [4] * 8
    with Image.open(tmp_path / "video.gif") as gif:
        assert gif.info["duration"] == 100 and gif.info["loop"] == 0


def test_a_fast_env_is_thinned_to_what_gif_can_show(tmp_path: Path, model_zip: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(PaintEnv.metadata, "render_fps", 125)  # MuJoCo's Hopper renders at 125 fps
    result = play(model_zip, TINY_ID, out=tmp_path / "fast.gif")
    # Every 3rd step (125 / 3 <= 50 fps) and the episode's last: steps 0, 3, 6 and 7.
    assert [int(f[0, 0, 0]) // 30 for f in _gif_frames(tmp_path / "fast.gif")] == [0, 3, 6, 7]
    assert result.fps == 50.0


def test_max_steps_cuts_each_episode(tmp_path: Path, model_zip: Path) -> None:
    result = play(model_zip, TINY_ID, episodes=2, max_steps=2, out=tmp_path / "short.gif")
    assert result.lengths.tolist() == [2, 2] and result.frames == 6


def test_mp4_needs_imageio_and_says_so_in_one_line(tmp_path: Path, model_zip: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = builtins.__import__

    def no_imageio(name: str, *args: Any, **kwargs: Any) -> Any:
        if name.split(".")[0] in ("imageio", "imageio_ffmpeg"):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_imageio)
    with pytest.raises(DgacError, match=r"writing \.mp4 needs imageio and its ffmpeg plugin .*; or write a \.gif"):
        play(model_zip, TINY_ID, out=tmp_path / "video.mp4")
    assert not (tmp_path / "video.mp4").exists()


def test_an_mp4_holds_every_frame(tmp_path: Path, model_zip: Path) -> None:
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("imageio_ffmpeg")
    result = play(model_zip, TINY_ID, episodes=2, out=tmp_path / "video.mp4")
    assert (result.frames, result.fps) == (16, 10.0)
    reader = imageio.get_reader(tmp_path / "video.mp4")
    try:
        assert sum(1 for _ in reader) == 16
    finally:
        reader.close()


def test_bad_requests_are_one_line_errors(tmp_path: Path, model_zip: Path) -> None:
    with pytest.raises(DgacError, match=r"must end in \.gif or \.mp4"):
        play(model_zip, TINY_ID, out=tmp_path / "video.avi")
    with pytest.raises(DgacError, match="episodes must be a positive integer"):
        play(model_zip, TINY_ID, episodes=0, out=tmp_path / "video.gif")
    with pytest.raises(DgacError, match=r"was saved for the observation_space Box\(-1.0, 1.0, \(2,\), float32\)"):
        play(model_zip, "Pendulum-v1", out=tmp_path / "video.gif")
    loaded = PPO.load(model_zip, device="cpu")
    with pytest.raises(DgacError, match=r"takes observations of shape \(2,\), Pendulum-v1 gives \(3,\)"):
        play(loaded, "Pendulum-v1", out=tmp_path / "video.gif")


def test_an_env_without_rgb_array_rendering_is_refused(tmp_path: Path, model_zip: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(PaintEnv.metadata, "render_modes", [])
    with pytest.raises(DgacError, match=r"cannot render as 'rgb_array' \(it offers no rendering\)"):
        play(model_zip, TINY_ID, out=tmp_path / "video.gif")


def test_mujoco_renders_too_without_a_display(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)  # restored (unset) after the test
    env = gym.make("Hopper-v5")
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0, device="cpu")
    result = play(model, "Hopper-v5", max_steps=3, out=tmp_path / "hopper.gif")
    frames = _gif_frames(tmp_path / "hopper.gif")
    # Hopper renders 480x480 at 125 fps: steps 0 and 3 (the last) of every 3rd.
    assert (len(frames), frames[0].shape, result.lengths.tolist()) == (2, (480, 480, 3), [3])
    assert frames[0].std() > 0  # a scene, not a blank image
    assert os.environ["MUJOCO_GL"] == "egl"  # GLFW needs a display; play chose EGL


def test_the_cli_plays_and_prints_the_returns(tmp_path: Path, model_zip: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli.gif"
    assert main(["play", str(model_zip), "--env", TINY_ID, "--episodes", "2", "--out", str(out)]) == 0
    assert capsys.readouterr().out.split() == (
        f"{TINY_ID}: return 7.0, 7.0 over 2 episode(s); wrote {out} (16 frames at 10 fps)".split()
    )
    assert main(["play", str(model_zip), "--env", TINY_ID, "--out", str(tmp_path / "x.webm")]) == 2
    assert "dgac: error: cannot write" in capsys.readouterr().err
