"""Who records the demonstrations: an SB3 expert, or a teacher registered by name (``ik``, ``keyboard``).

``dgac record`` and ``dgac robot render`` are thin shells over
:func:`record_demonstrations` and :func:`render_robot`. A teacher is an
:class:`~dgac.robot.teacher.IKTeacher` variant: a policy (observation -> action)
that may wrap the environment for its episode events (:meth:`wrap`), may ask to
stop recording early (:attr:`stop_requested`) and holds resources (:meth:`close`).
New teachers register in :data:`TEACHERS` under their ``name``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dgac.data import Demonstrations, save_demonstrations
from dgac.data.minari_io import dataset_location
from dgac.data.recording import record_episodes, sb3_policy
from dgac.errors import DgacError
from dgac.experiments.runs.evaluation import make_env
from dgac.robot.teacher import IKReachTeacher, IKTeacher, check_action_noise, reach_env, with_action_noise
from dgac.robot.teleop import Teleoperator, TeleopSettings

TEACHERS: dict[str, type[IKTeacher]] = {cls.name: cls for cls in (IKReachTeacher, Teleoperator)}
"""Teacher name -> class; each is built as ``cls(env, **options)``."""

EXPERT_TEACHER = "expert"
"""The ``teacher`` recorded in a dataset's metadata when an SB3 model played."""

_ALGORITHM_NAMES = {"ik": "dgac inverse-kinematics teacher", "keyboard": "dgac keyboard teleoperation"}


def make_teacher(name: str, env: gym.Env, **options: Any) -> IKTeacher:
    """Build the teacher registered as ``name`` for ``env``.

    Args:
        name: A key of :data:`TEACHERS`.
        env: The environment it will act in (a robot reaching env).
        **options: Keyword arguments of the teacher's class (e.g. ``settings=`` for ``keyboard``).
    """
    if name not in TEACHERS:
        raise DgacError(f"unknown teacher {name!r}; choose one of {sorted(TEACHERS)} (or pass --expert MODEL.zip)")
    reach_env(env, f"teacher {name!r}")
    return TEACHERS[name](env, **options)


def _teacher_options(name: str, teleop: TeleopSettings | None, extra: dict[str, Any] | None) -> dict[str, Any]:
    if name != Teleoperator.name:
        if teleop is not None and teleop != TeleopSettings():
            raise DgacError(
                f"the keyboard options (--teleop-step, --key-timeout, --view, ...) are for --teacher keyboard, not {name!r}"
            )
        return dict(extra or {})
    return {**({"settings": teleop} if teleop is not None else {}), **(extra or {})}


def _check_one_source(expert: str | os.PathLike[str] | None, teacher: str | None) -> None:
    if (expert is None) == (teacher is None):
        raise DgacError("pass exactly one of an expert model (--expert MODEL.zip) or a teacher name (--teacher NAME)")


def record_demonstrations(
    env_id: str,
    out: str | os.PathLike[str] | None,
    *,
    expert: str | os.PathLike[str] | None = None,
    teacher: str | None = None,
    episodes: int,
    seed: int,
    dataset_id: str | None = None,
    teleop: TeleopSettings | None = None,
    teacher_options: dict[str, Any] | None = None,
    progress: Callable[[int], None] | None = None,
    trust_model_file: bool = False,
    expert_action_noise: float = 0.0,
) -> Demonstrations:
    """Record ``episodes`` episodes of ``env_id`` by an expert model or a named teacher into a Minari dataset.

    Args:
        env_id: Gymnasium id of the environment.
        out: Dataset directory to write (replaced atomically); ``None`` for Minari's
            datasets root, ``ROOT/<dataset_id>`` (:func:`dgac.data.minari_io.dataset_location`).
        expert: An SB3 / sb3-contrib model zip (deterministic actions), or None.
        teacher: A name in :data:`TEACHERS`, or None; exactly one of ``expert`` and ``teacher``.
        episodes: Episodes to record (the keyboard teacher may stop sooner).
        seed: Episode ``i`` resets with seed ``seed + i``.
        dataset_id: Minari id ``[namespace/]name-vN``; derived from ``out`` if omitted.
        teleop: Settings of the ``keyboard`` teacher.
        teacher_options: More keyword arguments of the teacher's class (e.g. the
            keyboard teacher's ``keys`` source or ``display``).
        progress: Called with the number of episodes done after each one.
        trust_model_file: Load ``expert`` with SB3's own loader, which runs code the
            file holds (``--trust-model-file``).
        expert_action_noise: The expert's recording executes each action plus seeded
            Gaussian noise of this std (share of half the action range, DART: Laskey et
            al. 2017) and the dataset keeps the expert's clean action, as a teacher's
            ``action_noise`` does; 0: the expert's own actions.

    Returns:
        The demonstrations written; ``metadata["teacher"]`` says who played
        (``expert``, ``ik`` or ``keyboard``).
    """
    _check_one_source(expert, teacher)
    if check_action_noise(expert_action_noise) > 0 and expert is None:
        raise DgacError("expert_action_noise is for an --expert; a teacher takes its action_noise among its options")
    # Settle where the dataset goes before recording, so a bad id or place costs no episodes.
    out, dataset_id = dataset_location(out, dataset_id)
    options = _teacher_options(teacher or EXPERT_TEACHER, teleop, teacher_options)
    if episodes <= 0:
        raise DgacError(f"episodes must be positive, got {episodes}")
    watching = teacher == Teleoperator.name and teleop is not None and teleop.view_path is not None
    env = make_env(env_id, **({"render_mode": "rgb_array"} if watching else {}))
    try:
        if expert is not None:
            metadata = {
                "teacher": EXPERT_TEACHER,
                "expert": os.path.basename(expert),
                "action_noise": float(expert_action_noise),
            }
            demos = record_episodes(
                sb3_policy(expert, env, trust_model_file=trust_model_file),
                with_action_noise(env, expert_action_noise),
                episodes=episodes,
                seed=seed,
                env_id=env_id,
                metadata=metadata,
                progress=progress,
            )
            algorithm = f"SB3 expert {expert}"
        else:
            assert teacher is not None
            with make_teacher(teacher, env, **options) as policy:
                metadata = policy.metadata
                demos = record_episodes(
                    policy,
                    policy.recording_env(env),
                    episodes=episodes,
                    seed=seed,
                    env_id=env_id,
                    metadata=metadata,
                    progress=progress,
                    stop=lambda: policy.stop_requested,
                )
            algorithm = _ALGORITHM_NAMES.get(teacher, f"dgac teacher {teacher}")
    finally:
        env.close()
    save_demonstrations(demos, out, dataset_id=dataset_id, algorithm_name=algorithm)
    return demos


def render_robot(
    env_id: str,
    out: str | os.PathLike[str],
    *,
    model: str | os.PathLike[str] | None = None,
    teacher: str | None = None,
    steps: int = 100,
    every: int = 4,
    seed: int = 0,
    width: int = 320,
    height: int = 240,
    trust_model_file: bool = False,
) -> Path:
    """Run one episode of a robot env and write its camera images: a ``.png`` still (the last frame) or a ``.gif``.

    Args:
        env_id: A robot env id (``dgac/InMoovReach-v1``, ``dgac/InMoovReachMoving-v1`` or their ``-v0``).
        out: Image path; the suffix picks the format.
        model: An SB3 model zip to act (deterministic), or None.
        teacher: A teacher name in :data:`TEACHERS` to act, or None; with neither,
            the robot holds its rest pose (zero actions).
        steps: Steps to run (0: the reset image).
        every: Steps between GIF frames.
        seed: Seed of the reset.
        width: Image width (pixels).
        height: Image height (pixels).
        trust_model_file: Load ``model`` with SB3's own loader, which runs code the
            file holds (``--trust-model-file``).

    Returns:
        ``out`` as a path.
    """
    from dgac.robot.viewer import IMAGE_SUFFIXES, episode_frames, save_frames

    if model is not None and teacher is not None:
        raise DgacError("pass at most one of --model and --teacher")
    if Path(out).suffix.lower() not in IMAGE_SUFFIXES:
        raise DgacError(f"cannot write {out}: the image must end in .png (last frame) or .gif (animation)")
    try:
        env = make_env(env_id, render_mode="rgb_array", render_width=width, render_height=height)
    except TypeError:  # an env without render_width: not one of the robot's
        raise DgacError(
            f"dgac robot render needs a robot reaching env (dgac/InMoovReach-v1 or dgac/InMoovReachMoving-v1, "
            f"or their -v0), got {env_id}"
        ) from None
    try:
        reach_env(env, "dgac robot render")
        if teacher is not None:
            with make_teacher(teacher, env) as policy:
                frames = episode_frames(policy.wrap(env), policy, steps=steps, every=every, seed=seed)
        else:
            policy_fn = sb3_policy(model, env, trust_model_file=trust_model_file) if model is not None else None
            frames = episode_frames(env, policy_fn, steps=steps, every=every, seed=seed)
        # Real time: each frame stands for `every` steps of dt seconds.
        frame_seconds = every * float(getattr(env.unwrapped, "dt", 1 / 60))
    finally:
        env.close()
    return save_frames([np.asarray(f) for f in frames], out, frame_seconds=frame_seconds)
