"""Record a scripted stand-in for a person's demonstrations of the robot reach, with the recording noise.

Two persons (``--person``, :data:`PERSONS`). ``keys``: a person at the keyboard (``dgac record --teacher keyboard``, or the studio's
held keys) moves the fingertip's target one ``--teleop-step`` (1 cm) per step
along one axis at a time, and the arm follows by the IK core. This script plays
that person: every step it looks at where the fruit is now and presses the key
of the axis on which the target is farthest from it (holding once the target is
within half a step on every axis), for the env's whole 200 steps, so on the
moving task it keeps chasing the fruit. It is recorded exactly as
``dgac record --teacher keyboard`` records (:class:`dgac.robot.teleop.Teleoperator`'s
``recording_env``: the env executes each action plus the seeded DART noise,
``--action-noise``, the dataset keeps the clean action).

``mouse``: a person who drags the studio's hand target onto the fruit
(:class:`FollowingPointer`): every step the target is where the fruit was
``--lag-steps`` steps before (a person's reaction time: 8 steps are 0.27 s at the
studio's pace of 30 steps/s) plus a seeded tremor of ``--tremor`` metres per axis,
in 3-D (the studio's drag sets the target on the view's plane, and Q/E its depth;
the stand-in is as good at depth as at the rest).

Usage (the demonstrations of benchmarks/results/teach-closely-robot/person-proxy):

    nice -n 10 .venv/bin/python benchmarks/person_proxy.py --out /tmp/person-proxy --episodes 20
    nice -n 10 .venv/bin/python benchmarks/teach_closely.py --methods teach --seeds 0 1 2 --episodes 20 \
        --envs dgac/InMoovReach-v1 dgac/InMoovReachMoving-v1 --demos-root /tmp/person-proxy \
        --baseline benchmarks/results/robot --out benchmarks/results/teach-closely-robot/person-proxy/demos20

writes ``OUT/<env>/dataset`` for each ``--envs`` task, the layout
``benchmarks/teach_closely.py --demos-root OUT`` reads. Episode ``i`` resets with
seed ``--seed + i`` (1000 and up; the evaluations use 1,000,000 and up).
"""

from __future__ import annotations

import argparse
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dgac.data import save_demonstrations
from dgac.data.recording import record_episodes
from dgac.envs import INMOOV_REACH_ID, INMOOV_REACH_MOVING_ID  # (importing dgac.envs registers the dgac/ envs)
from dgac.experiments.runs.evaluation import make_env
from dgac.robot.teacher import ACTION_NOISE
from dgac.robot.teleop import KEY_MOVES, KeySource, Teleoperator, TeleopSettings

ENVS = (INMOOV_REACH_ID, INMOOV_REACH_MOVING_ID)


class ChasingKeys(KeySource):
    """A person who presses, each step, the key that moves the target toward the fruit along its farthest axis.

    Args:
        step: The target's step per key press (m), to know when it is close enough to hold.
    """

    def __init__(self, step: float) -> None:
        self.step = step
        self.teleop: Teleoperator | None = None
        self._keys = {move: key for key, move in KEY_MOVES.items()}

    def _read(self, timeout: float) -> str | None:
        assert self.teleop is not None
        gap = np.asarray(self.teleop.env.fruit_position, dtype=np.float64) - self.teleop.target
        axis = int(np.argmax(np.abs(gap)))
        if abs(gap[axis]) <= self.step / 2:
            return None
        move = [0, 0, 0]
        move[axis] = 1 if gap[axis] > 0 else -1
        return self._keys[tuple(move)]  # type: ignore[index]


class NoKeys(KeySource):
    """No key is ever pressed (the mouse person steers with the pointer only)."""

    def _read(self, timeout: float) -> str | None:
        return None


class FollowingPointer(Teleoperator):
    """A person who keeps the hand target on the fruit with the mouse, ``lag`` steps late and with a tremor.

    Args:
        env: The reaching environment.
        lag: Steps between where the fruit is and where the target is put (reaction time).
        tremor: Std of the hand's tremor per axis (m), seeded.
        seed: Seed of the tremor.
        **kwargs: :class:`~dgac.robot.teleop.Teleoperator`'s.
    """

    def __init__(self, env: Any, *, lag: int, tremor: float, seed: int, **kwargs: Any) -> None:
        super().__init__(env, keys=NoKeys(), **kwargs)
        self._seen: deque[np.ndarray] = deque(maxlen=lag + 1)
        self._tremor = tremor
        self._rng = np.random.default_rng(seed)

    def start_episode(self) -> None:
        super().start_episode()
        self._seen.clear()

    def _goal(self, observation: np.ndarray) -> np.ndarray:
        self._seen.append(np.asarray(self.env.fruit_position, dtype=np.float64))
        aim = self._seen[0] + self._rng.normal(0.0, self._tremor, 3)
        self.target = np.clip(aim, self.settings.workspace_low, self.settings.workspace_high)
        return self.target


def _keys_person(env: Any, args: argparse.Namespace, settings: TeleopSettings) -> tuple[Teleoperator, str]:
    keys = ChasingKeys(settings.step)
    teleop = Teleoperator(env, keys=keys, settings=settings, display=None, action_noise=args.action_noise)
    keys.teleop = teleop
    return teleop, "one key per step toward the fruit"


def _mouse_person(env: Any, args: argparse.Namespace, settings: TeleopSettings) -> tuple[Teleoperator, str]:
    teleop = FollowingPointer(
        env, lag=args.lag_steps, tremor=args.tremor, seed=args.seed, settings=settings, display=None,
        action_noise=args.action_noise,
    )
    return teleop, f"the target dragged onto the fruit, {args.lag_steps} steps late, tremor {args.tremor} m"


PERSONS: dict[str, Callable[[Any, argparse.Namespace, TeleopSettings], tuple[Teleoperator, str]]] = {
    "keys": _keys_person,
    "mouse": _mouse_person,
}
"""The scripted persons by name: each makes the teleoperator that records, and says what the person does."""


def record(env_id: str, out: Path, args: argparse.Namespace) -> None:
    """Record ``args.episodes`` scripted-person episodes of ``env_id`` into ``out/<env_id>/dataset``."""
    env = make_env(env_id)
    try:
        settings = TeleopSettings(step=args.teleop_step, key_timeout=0.0)
        teleop, does = PERSONS[args.person](env, args, settings)
        with teleop:
            demos = record_episodes(
                teleop,
                teleop.recording_env(env),
                episodes=args.episodes,
                seed=args.seed,
                env_id=env_id,
                metadata={**teleop.metadata, "person": f"benchmarks/person_proxy.py --person {args.person}: {does}"},
            )
    finally:
        env.close()
    name = env_id.split("/")[-1].lower()
    suffix = "" if args.person == "keys" else f"-{args.person}"
    save_demonstrations(
        demos,
        out / env_id / "dataset",
        dataset_id=f"person-proxy{suffix}/{name}",
        algorithm_name=f"dgac teleoperation, scripted {args.person} person (benchmarks/person_proxy.py)",
    )
    finals = np.array([-e.rewards[-1] for e in demos.episodes])
    print(
        f"{env_id}: {demos.num_episodes} episodes, return {demos.episode_returns().mean():.1f}, "
        f"final distance median {np.median(finals):.3f} m, within 3 cm {int(np.sum(finals < 0.03))}/{len(finals)}",
        flush=True,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--envs", nargs="+", default=list(ENVS), help="robot tasks (default: %(default)s)")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1000, help="first reset seed (evaluations use 1,000,000 and up)")
    parser.add_argument("--action-noise", type=float, default=ACTION_NOISE, help="recording noise (default: %(default)s)")
    parser.add_argument("--teleop-step", type=float, default=TeleopSettings().step, help="m per key (default: %(default)s)")
    parser.add_argument("--person", choices=list(PERSONS), default="keys", help="who demonstrates (default: %(default)s)")
    parser.add_argument("--lag-steps", type=int, default=8, help="mouse: reaction time in steps (default: %(default)s)")
    parser.add_argument("--tremor", type=float, default=0.005, help="mouse: tremor std per axis, m (default: %(default)s)")
    args = parser.parse_args(argv)
    if args.lag_steps < 0 or not args.tremor >= 0:
        parser.error(f"--lag-steps and --tremor must be 0 or more, got {args.lag_steps} and {args.tremor}")
    torch.set_num_threads(1)
    for env_id in args.envs:
        record(env_id, Path(args.out), args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
