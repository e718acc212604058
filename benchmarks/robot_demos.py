"""Record the IK teacher's demonstrations once and save their first N episodes as separate datasets.

Usage (the demonstrations of benchmarks/results/teach-closely-robot/dart, on the v0 envs that
observe no fingertip; without ``--envs``, the v1 envs):

    nice -n 10 .venv/bin/python benchmarks/robot_demos.py --out /tmp/robot-demos --episodes 100 --counts 20 50 100 \
        --envs dgac/InMoovReach-v0 dgac/InMoovReachMoving-v0

writes ``OUT/n<N>/<env>/dataset`` for each count N and each ``--envs`` task, the
layout ``benchmarks/teach_closely.py --demos-root OUT/n<N>`` reads. Episode ``i``
resets with seed ``--seed + i`` and its action noise is seeded by that reset seed
(:class:`dgac.robot.teacher.ActionNoise`), so the first N episodes of a longer
recording are exactly the recording of N episodes: one recording serves every count.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import torch

from dgac.data import Demonstrations, save_demonstrations
from dgac.data.recording import record_episodes
from dgac.envs import INMOOV_REACH_ID, INMOOV_REACH_MOVING_ID  # (importing dgac.envs registers the dgac/ envs)
from dgac.robot.teacher import ACTION_NOISE, IKReachTeacher

ENVS = (INMOOV_REACH_ID, INMOOV_REACH_MOVING_ID)


def save_first_episodes(
    full: Demonstrations, counts: list[int], out: Path, *, env_id: str, algorithm_name: str
) -> None:
    """Save the first N episodes of ``full`` as ``out/n<N>/<env_id>/dataset`` for each N in ``counts``.

    Each dataset's metadata gives the mean and std return of its own episodes.
    """
    returns_all = full.episode_returns()
    for n in counts:
        returns = returns_all[:n]
        facts = {"episodes": n, "expert_mean_return": float(returns.mean()), "expert_std_return": float(returns.std())}
        part = replace(full, episodes=full.episodes[:n], metadata={**full.metadata, **facts})
        save_demonstrations(part, out / f"n{n}" / env_id / "dataset", algorithm_name=algorithm_name)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--envs", nargs="+", default=list(ENVS), help="robot tasks (default: %(default)s)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--counts", nargs="+", type=int, default=[20, 50, 100])
    parser.add_argument("--seed", type=int, default=1000, help="first reset seed (evaluations use 1,000,000 and up)")
    parser.add_argument(
        "--action-noise",
        type=float,
        default=ACTION_NOISE,
        help="the IK teacher's recording noise (default: %(default)s, the teacher's)",
    )
    args = parser.parse_args(argv)
    if any(not 0 < n <= args.episodes for n in args.counts):
        parser.error(f"--counts must lie in 1..--episodes ({args.episodes})")
    torch.set_num_threads(1)
    out = Path(args.out)
    for env_id in args.envs:
        # What `dgac record --teacher ik` does: the teacher's own actions, executed through its recording_env().
        env = gym.make(env_id)
        try:
            with IKReachTeacher(env, action_noise=args.action_noise) as teacher:
                full = record_episodes(
                    teacher,
                    teacher.recording_env(env),
                    episodes=args.episodes,
                    seed=args.seed,
                    env_id=env_id,
                    metadata=teacher.metadata,
                )
        finally:
            env.close()
        save_first_episodes(full, args.counts, out, env_id=env_id, algorithm_name="dgac inverse-kinematics teacher")
        print(f"{env_id}: {args.episodes} episodes from seed {args.seed}; saved the first {args.counts}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
