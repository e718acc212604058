"""Record an expert model's demonstrations once and save their first N episodes as separate datasets.

Usage (the demonstrations of benchmarks/results/teach-closely-demos):

    nice -n 10 .venv/bin/python benchmarks/expert_demos.py --out /tmp/demos --counts 20 50 100 \
        --envs Walker2d-v5 Humanoid-v5

writes ``OUT/n<N>/<env>/dataset`` for each count N and each task, recorded by the
expert that made the shipped dataset (``--demos-root/<env>/expert.zip``) with
deterministic actions, exactly as ``dgac record --expert`` does (the largest count is
that recording, written in place; the others are its first episodes); the layout
``benchmarks/teach_closely.py --demos-root OUT/n<N>`` reads. Episode ``i`` resets
with seed ``--seed + i``, so the first N episodes of a longer recording are the
recording of N episodes on the same machine: one recording serves every count. (The
shipped 20 episodes were recorded on another machine; floating-point differences
make this machine's episodes drift from them within an episode, so the counts are
compared among themselves, with ``--reference-root OUT/n<largest>`` as the
normalisation's 1.)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from robot_demos import save_first_episodes  # the same script folder

from dgac.experiments.demos.teachers import record_demonstrations


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--envs", nargs="+", required=True, help="tasks with an expert at DEMOS_ROOT/<env>/expert.zip")
    parser.add_argument("--counts", nargs="+", type=int, default=[20, 50, 100])
    parser.add_argument("--seed", type=int, default=0, help="first reset seed (evaluations use 1,000,000 and up)")
    parser.add_argument("--demos-root", type=Path, default=Path("data/demos"))
    args = parser.parse_args(argv)
    if min(args.counts) < 1:
        parser.error("--counts must be positive")
    episodes = max(args.counts)
    torch.set_num_threads(1)
    out = Path(args.out)
    for env_id in args.envs:
        expert = args.demos_root / env_id / "expert.zip"
        full = record_demonstrations(
            env_id, out / f"n{episodes}" / env_id / "dataset", expert=expert, episodes=episodes, seed=args.seed
        )
        smaller = [n for n in args.counts if n < episodes]
        save_first_episodes(full, smaller, out, env_id=env_id, algorithm_name=f"SB3 expert {expert}")
        print(f"{env_id}: {episodes} episodes from seed {args.seed}; saved the first {args.counts}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
