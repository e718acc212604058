"""The clone's head on the robot: bounded single clones against linear ones (issue "Teach closely").

Usage (the committed rows, benchmarks/results/teach-closely-robot/v1/heads/runs.jsonl):

    .venv/bin/python benchmarks/robot_demos.py --out DEMOS --episodes 20 --counts 20
    nice -n 8 .venv/bin/python benchmarks/robot_heads.py --demos-root DEMOS/n20 --seeds 0 1 2

Three joined bounded clones (``--clone-members 3``) reached the static fruit less often
than one clone (docs/teach-closely.md, "Three clones joined, at one commit"). This asks
whether the members' head is why: per task and seed, at each of the three member seeds of
:func:`dgac.pretraining.clone.member_seed`, one clone whose policy path ends in a tanh
layer onto the action bounds (``benchmarks/teach_ensemble_bounded.py``, its own epoch
choice) and one clone of the defaults (the preset's linear head), each evaluated on 20
reset seeds ``seed + 1,000,000 + i`` for its success rate and return. One JSON row per task
and seed, appended with the commit the process started at; a task and seed already in the
file is skipped.

Each row also evaluates the mean of the linear members' clipped actions (SB3's ``predict``
clips each member's action to the bounds before the mean, ``teach_ensemble.AveragedPolicy``),
which benchmarks/teach_ensemble.py found the closest ensemble on MuJoCo. ``--heads linear``
fits only the linear members (the committed average rows:
benchmarks/results/teach-closely-robot/v1/heads-average/runs.jsonl).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from teach_ensemble import AveragedPolicy, append_rows  # noqa: E402
from teach_ensemble_bounded import bounded_member  # noqa: E402

import dgac  # noqa: E402
from dgac.algorithms import get_preset  # noqa: E402
from dgac.envs import INMOOV_REACH_ID  # noqa: E402
from dgac.experiments.bench.results import git_state  # noqa: E402
from dgac.experiments.runs.teach import pretrain_model  # noqa: E402
from dgac.experiments.runs.training import EVAL_SEED_OFFSET  # noqa: E402
from dgac.pretraining import CloneSettings, CriticPretrainSettings, PretrainSettings  # noqa: E402
from dgac.pretraining.clone import member_seed  # noqa: E402

OUT = Path("benchmarks/results/teach-closely-robot/v1/heads/runs.jsonl")
ONE_CLONE = PretrainSettings(clone=CloneSettings(members=1), critic=CriticPretrainSettings(epochs=0))
"""One clone of the defaults, without the critic phase (which does not touch the actor)."""


def run_one(
    env_id: str, seed: int, demos_root: Path, episodes: int, heads: tuple[str, ...], git: dict[str, Any]
) -> dict[str, Any]:
    demos = dgac.load_demonstrations(demos_root / env_id / "dataset", env=env_id)
    row: dict[str, Any] = {"env_id": env_id, "seed": seed, "member_seeds": [member_seed(seed, j) for j in range(3)]}
    for head in heads:
        row[f"{head}_success"], row[f"{head}_return"] = [], []
    linears = []
    for at in row["member_seeds"]:
        for head in heads:
            if head == "bounded":
                policy, _ = bounded_member(demos, at)
                policy.set_training_mode(False)
            else:
                policy, _ = pretrain_model(demos, env_id, ONE_CLONE, get_preset(None, "ppo"), seed=at)
                linears.append(policy)
            result = dgac.evaluate(policy, env_id, episodes=episodes, seed=seed + EVAL_SEED_OFFSET)
            row[f"{head}_success"].append(result.success_rate)
            row[f"{head}_return"].append(result.mean)
    if linears:
        result = dgac.evaluate(AveragedPolicy(linears), env_id, episodes=episodes, seed=seed + EVAL_SEED_OFFSET)
        row["linear_average_success"], row["linear_average_return"] = result.success_rate, result.mean
    return {**row, "episodes": episodes, "git": git}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=[INMOOV_REACH_ID])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--demos-root", type=Path, required=True, help="holds <env>/dataset (benchmarks/robot_demos.py)")
    parser.add_argument("--heads", nargs="+", choices=("bounded", "linear"), default=["bounded", "linear"])
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    git = git_state()
    append_rows(args.out, args.envs, args.seeds,
                lambda env_id, seed: run_one(env_id, seed, args.demos_root, args.episodes, tuple(args.heads), git),
                ("env_id", "seed", *(f"{head}_success" for head in args.heads),
                 *(("linear_average_success",) if "linear" in args.heads else ())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
