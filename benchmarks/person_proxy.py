"""Record a scripted stand-in for a person's keyboard demonstrations of the robot reach, with the recording noise.

A person at the keyboard (``dgac record --teacher keyboard``, or the studio's
held keys) moves the fingertip's target one ``--teleop-step`` (1 cm) per step
along one axis at a time, and the arm follows by the IK core. This script plays
that person: every step it looks at where the fruit is now and presses the key
of the axis on which the target is farthest from it (holding once the target is
within half a step on every axis), for the env's whole 200 steps, so on the
moving task it keeps chasing the fruit. It is recorded exactly as
``dgac record --teacher keyboard`` records (:class:`dgac.robot.teleop.Teleoperator`'s
``recording_env``: the env executes each action plus the seeded DART noise,
``--action-noise``, the dataset keeps the clean action).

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
from pathlib import Path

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


def record(env_id: str, out: Path, *, episodes: int, seed: int, action_noise: float, step: float) -> None:
    """Record ``episodes`` scripted-person episodes of ``env_id`` into ``out/<env_id>/dataset``."""
    env = make_env(env_id)
    keys = ChasingKeys(step)
    try:
        settings = TeleopSettings(step=step, key_timeout=0.0)
        with Teleoperator(env, keys=keys, settings=settings, display=None, action_noise=action_noise) as teleop:
            keys.teleop = teleop
            demos = record_episodes(
                teleop,
                teleop.recording_env(env),
                episodes=episodes,
                seed=seed,
                env_id=env_id,
                metadata={**teleop.metadata, "person": "benchmarks/person_proxy.py: one key per step toward the fruit"},
            )
    finally:
        env.close()
    name = env_id.split("/")[-1].lower()
    save_demonstrations(
        demos,
        out / env_id / "dataset",
        dataset_id=f"person-proxy/{name}",
        algorithm_name="dgac keyboard teleoperation (benchmarks/person_proxy.py)",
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
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    for env_id in args.envs:
        record(
            env_id, Path(args.out), episodes=args.episodes, seed=args.seed, action_noise=args.action_noise,
            step=args.teleop_step,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
