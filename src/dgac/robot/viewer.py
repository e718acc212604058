"""Watching the robot: run a policy in a reaching env and write its camera images as PNG or GIF.

Frames come from the environment's own ``render()`` (PyBullet's TinyRenderer, a
CPU rasteriser with no randomness), episodes reset with an explicit seed and the
policies are deterministic, so the same command always writes the same image.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dgac import _io
from dgac.errors import DgacError

IMAGE_SUFFIXES = (".png", ".gif")
"""The file types :func:`save_frames` writes, chosen by the path's suffix."""


def episode_frames(
    env: Any,
    policy: Callable[[np.ndarray], np.ndarray] | None,
    *,
    steps: int,
    every: int,
    seed: int,
) -> list[np.ndarray]:
    """Images of one episode: after reset, then after every ``every``-th step, and after the last.

    Args:
        env: An environment made with ``render_mode="rgb_array"``.
        policy: Observation to action; None holds the joints where they are (zero actions).
        steps: Steps to run at most (the episode may end sooner); 0 gives the reset image only.
        every: Steps between frames.
        seed: Seed of the reset.

    Returns:
        ``(H, W, 3)`` uint8 arrays, in order.
    """
    if not (isinstance(steps, int) and steps >= 0):
        raise DgacError(f"steps must be a non-negative integer, got {steps!r}")
    if not (isinstance(every, int) and every >= 1):
        raise DgacError(f"every must be a positive integer, got {every!r}")
    if getattr(env, "render_mode", None) != "rgb_array":
        raise DgacError("the environment must be made with render_mode='rgb_array' to be watched")
    obs, _ = env.reset(seed=seed)
    frames = [env.render()]
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    for t in range(1, steps + 1):
        action = zero if policy is None else policy(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
        if t % every == 0 or t == steps or done:
            frames.append(env.render())
        if done:
            break
    return frames


def save_frames(frames: Sequence[np.ndarray], path: str | os.PathLike[str], *, frame_seconds: float = 0.1) -> Path:
    """Write ``frames`` atomically: a ``.png`` gets the last frame, a ``.gif`` all of them, looping.

    Args:
        frames: ``(H, W, 3)`` uint8 images.
        path: Destination; its suffix picks the format.
        frame_seconds: How long each GIF frame shows.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    from PIL import Image

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise DgacError(f"cannot write {path}: the image must end in .png (last frame) or .gif (animation)")
    if not frames:
        raise DgacError("no frames to write")
    if not frame_seconds > 0:
        raise DgacError(f"frame_seconds must be positive, got {frame_seconds!r}")
    images = [Image.fromarray(np.asarray(frame, dtype=np.uint8)) for frame in frames]
    with _io.atomic_path(path, suffix=suffix) as tmp:
        if suffix == ".png":
            images[-1].save(tmp, format="PNG")
        else:
            # One adaptive palette per frame, without dithering, keeps the file small and
            # the bytes a pure function of the pixels.
            paletted = [image.quantize(colors=128, dither=Image.Dither.NONE) for image in images]
            paletted[0].save(
                tmp,
                format="GIF",
                save_all=True,
                append_images=paletted[1:],
                # GIF stores durations in hundredths of a second.
                duration=10 * max(2, round(100 * frame_seconds)),
                loop=0,
                optimize=False,
            )
    return path
