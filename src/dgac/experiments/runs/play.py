"""Watching a model act: ``dgac play``, rl-zoo's ``enjoy`` and ``record_video`` for any rendering env.

The model acts deterministically; episode ``i`` resets with seed ``seed + i``, so
the same command shows the same episodes. With an output path the frames come
from the environment's ``rgb_array`` rendering (MuJoCo, the robot, any
Gymnasium env that offers it) and are written atomically as a looping ``.gif``
(Pillow) or an ``.mp4`` (imageio with its ffmpeg plugin, where installed);
without one they are shown in the environment's own window (``human``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dgac import _io
from dgac.errors import DgacError
from dgac.experiments.runs.evaluation import make_env

VIDEO_SUFFIXES = (".gif", ".mp4")
"""The file types :func:`play` writes, chosen by the output path's suffix."""

GIF_MAX_FPS = 50
"""Most GIF frames per second: GIF counts durations in hundredths of a second, and viewers slow anything under 2."""

GIF_COLORS = 128
"""Palette size of each GIF frame."""


@dataclass(frozen=True, kw_only=True)
class PlayResult:
    """What :func:`play` showed or wrote.

    Attributes:
        returns: ``(episodes,)`` undiscounted return of each episode.
        lengths: ``(episodes,)`` steps of each episode.
        frames: Frames written to ``out`` (0 without one).
        fps: Frames per second of the written video (the env's ``render_fps`` for
            ``.mp4``, every k-th frame of it for ``.gif``); 0 without one.
        out: The video written, or None.
    """

    returns: np.ndarray
    lengths: np.ndarray
    frames: int
    fps: float
    out: Path | None

    def __post_init__(self) -> None:
        if self.returns.shape != self.lengths.shape:
            raise DgacError(f"returns {self.returns.shape} and lengths {self.lengths.shape} must have one entry per episode")


def play(
    model: str | os.PathLike[str] | Any,
    env_id: str,
    *,
    episodes: int = 1,
    seed: int = 0,
    out: str | os.PathLike[str] | None = None,
    max_steps: int | None = None,
    trust_model_file: bool = False,
) -> PlayResult:
    """Run a model's deterministic episodes and write them as a video, or show them in a window.

    Args:
        model: An SB3 / sb3-contrib model zip (loaded with
            :func:`dgac.algorithms.model_files.load_model`) or a loaded model.
        env_id: Gymnasium id of the environment.
        episodes: Episodes to run, one after the other in the video.
        seed: Episode ``i`` resets with seed ``seed + i``.
        out: ``.gif`` or ``.mp4`` to write; None shows a window instead.
        max_steps: Steps at most per episode; None lets each episode end itself.
        trust_model_file: Load ``model`` with SB3's own loader, which runs code the
            file holds (``--trust-model-file``).

    Raises:
        DgacError: A bad argument, an env that cannot render that way, a model for
            other spaces, or a missing video writer; one line each.
    """
    if not (isinstance(episodes, int) and episodes >= 1):
        raise DgacError(f"episodes must be a positive integer, got {episodes!r}")
    if max_steps is not None and not (isinstance(max_steps, int) and max_steps >= 1):
        raise DgacError(f"max_steps must be a positive integer or None, got {max_steps!r}")
    path = Path(out) if out is not None else None
    if path is not None and path.suffix.lower() not in VIDEO_SUFFIXES:
        raise DgacError(f"cannot write {path}: the video must end in .gif or .mp4")
    mode = "rgb_array" if path is not None else "human"
    _headless_mujoco()
    env = make_env(env_id, render_mode=mode)
    modes = list(env.metadata.get("render_modes", []))
    # Gymnasium shows an rgb_array-only env in a window of its own (HumanRendering).
    if mode not in modes and not (mode == "human" and "rgb_array" in modes):
        env.close()
        raise DgacError(
            f"{env_id} cannot render as {mode!r} (it offers {', '.join(modes) or 'no rendering'}); "
            "dgac play needs an env with rgb_array rendering"
        )
    try:
        policy = _policy(model, env, trust_model_file=trust_model_file)
        run = _Episodes(env, policy, episodes=episodes, seed=seed, max_steps=max_steps)
        if path is None:
            for _ in run.frames():
                pass
            return PlayResult(returns=run.returns(), lengths=run.lengths(), frames=0, fps=0.0, out=None)
        fps = float(env.metadata.get("render_fps") or 30)
        if path.suffix.lower() == ".gif":
            written, video_fps = _write_gif(path, run.frames(), fps)
        else:
            written, video_fps = _write_mp4(path, run.frames(), fps)
    finally:
        env.close()
    return PlayResult(returns=run.returns(), lengths=run.lengths(), frames=written, fps=video_fps, out=path)


def _headless_mujoco() -> None:
    """Point MuJoCo at EGL where there is no display and the user chose no backend.

    MuJoCo's default, GLFW, needs a display; without one its offscreen
    rendering fails with an OpenGL error instead of falling back.
    """
    if not any(os.environ.get(name) for name in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")):
        os.environ["MUJOCO_GL"] = "egl"


def _policy(model: Any, env: gym.Env, *, trust_model_file: bool) -> Callable[[np.ndarray], np.ndarray]:
    if isinstance(model, (str, os.PathLike)):
        from dgac.algorithms.model_files import load_model

        model = load_model(model, env=env, trust=trust_model_file)
    if model.observation_space.shape != env.observation_space.shape:
        raise DgacError(
            f"the model takes observations of shape {model.observation_space.shape}, {env.spec.id if env.spec else 'the env'} "
            f"gives {env.observation_space.shape}; play it on the environment it was trained for"
        )

    from dgac.data.recording import deterministic_policy

    return deterministic_policy(model)


class _Episodes:
    """The episodes' frames, produced one at a time; returns and lengths are known once consumed."""

    def __init__(
        self,
        env: gym.Env,
        policy: Callable[[np.ndarray], np.ndarray],
        *,
        episodes: int,
        seed: int,
        max_steps: int | None,
    ) -> None:
        self._env, self._policy = env, policy
        self._episodes, self._seed, self._max_steps = episodes, seed, max_steps
        self._returns: list[float] = []
        self._lengths: list[int] = []

    def frames(self) -> Iterator[tuple[np.ndarray, int, bool]]:
        """``(frame, step, last of its episode)`` after each reset (step 0) and each step.

        In ``human`` mode the env draws its window itself and the frames are empty.
        """
        env = self._env
        for i in range(self._episodes):
            observation, _ = env.reset(seed=self._seed + i)
            yield self._render(), 0, False
            total, steps, done = 0.0, 0, False
            while not done:
                observation, reward, terminated, truncated, _ = env.step(self._policy(observation))
                total += float(reward)
                steps += 1
                done = terminated or truncated or steps == self._max_steps
                yield self._render(), steps, done
            self._returns.append(total)
            self._lengths.append(steps)

    def _render(self) -> np.ndarray:
        try:
            frame = self._env.render()
        except Exception as exc:  # GL and window libraries raise many types
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            where = " (no display: write a video with --out video.gif)" if self._env.render_mode == "human" else ""
            raise DgacError(f"cannot render {self._env.spec.id if self._env.spec else 'the env'}{where}: {first}") from exc
        return np.zeros((0, 0, 3), np.uint8) if frame is None else np.asarray(frame, dtype=np.uint8)

    def returns(self) -> np.ndarray:
        return np.asarray(self._returns, dtype=np.float64)

    def lengths(self) -> np.ndarray:
        return np.asarray(self._lengths, dtype=np.int64)


def _write_gif(path: Path, frames: Iterator[tuple[np.ndarray, int, bool]], fps: float) -> tuple[int, float]:
    """Every k-th frame of each episode (and its last) as a looping GIF at ``fps / k``, k the least GIF can show."""
    from PIL import Image

    every = max(1, math.ceil(fps / GIF_MAX_FPS))
    images: list[Any] = []
    for frame, step, last in frames:
        if step % every == 0 or last:
            # One adaptive palette per frame, without dithering: small, and a pure function of the pixels.
            images.append(Image.fromarray(frame).quantize(colors=GIF_COLORS, dither=Image.Dither.NONE))
    centiseconds = max(2, round(100 * every / fps))
    with _io.atomic_path(path, suffix=".gif") as tmp:
        images[0].save(
            tmp, format="GIF", save_all=True, append_images=images[1:], duration=10 * centiseconds, loop=0, optimize=False
        )
    return len(images), 100 / centiseconds


def _write_mp4(path: Path, frames: Iterator[tuple[np.ndarray, int, bool]], fps: float) -> tuple[int, float]:
    """Every frame as an H.264 MP4 at the env's ``fps`` through imageio's ffmpeg plugin."""
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (the plugin imageio writes mp4 with)
    except ImportError:
        raise DgacError(
            "writing .mp4 needs imageio and its ffmpeg plugin (pip install imageio imageio-ffmpeg); or write a .gif"
        ) from None
    written = 0
    with _io.atomic_path(path, suffix=".mp4") as tmp:
        # macro_block_size 1: any frame size, as the env renders it (H.264 pads odd sizes itself).
        writer = imageio.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264", macro_block_size=1)
        try:
            for frame, _, _ in frames:
                writer.append_data(frame)
                written += 1
        finally:
            writer.close()
    return written, fps
