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
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from teach_ensemble import append_rows  # noqa: E402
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


def run_one(env_id: str, seed: int, demos_root: Path, episodes: int, git: dict[str, Any]) -> dict[str, Any]:
    demos = dgac.load_demonstrations(demos_root / env_id / "dataset", env=env_id)
    row: dict[str, Any] = {"env_id": env_id, "seed": seed, "member_seeds": [member_seed(seed, j) for j in range(3)]}
    for head in ("bounded", "linear"):
        row[f"{head}_success"], row[f"{head}_return"] = [], []
    for at in row["member_seeds"]:
        bounded, _ = bounded_member(demos, at)
        bounded.set_training_mode(False)
        linear, _ = pretrain_model(demos, env_id, ONE_CLONE, get_preset(None, "ppo"), seed=at)
        for head, policy in (("bounded", bounded), ("linear", linear)):
            result = dgac.evaluate(policy, env_id, episodes=episodes, seed=seed + EVAL_SEED_OFFSET)
            row[f"{head}_success"].append(result.success_rate)
            row[f"{head}_return"].append(result.mean)
    return {**row, "episodes": episodes, "git": git}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=[INMOOV_REACH_ID])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--demos-root", type=Path, required=True, help="holds <env>/dataset (benchmarks/robot_demos.py)")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    git = git_state()
    append_rows(args.out, args.envs, args.seeds,
                lambda env_id, seed: run_one(env_id, seed, args.demos_root, args.episodes, git),
                ("env_id", "seed", "bounded_success", "linear_success"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
