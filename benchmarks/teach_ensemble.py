"""Does averaging several clones' actions teach more closely than one? (issue "Teach closely")

Usage (the committed rows, benchmarks/results/teach-closely-ensemble/runs.jsonl):

    nice -n 12 .venv/bin/python benchmarks/teach_ensemble.py --envs Walker2d-v5 Ant-v5 --seeds 0 1 2

Per task and seed, ``--members`` policies are pre-trained with ``dgac pretrain``'s defaults
(critic phase skipped: it does not touch the actor), member 0 at the seed itself (the
``teach`` run of benchmarks/teach_closely.py) and member j > 0 at ``seed + 1000 (j + 1)``,
so each member has its own initialisation, held-out episodes and minibatch order. Each
member, and the ensembles of the first 3 and of all members (the mean of their
deterministic actions), is evaluated on the reset seeds of benchmarks/teach_closely.py
(``seed + 1,000,000 + i``). One JSON row per task and seed, appended with the commit the
process started at; a task and seed already in the file is skipped. ``--report`` writes
REPORT.md beside the rows from them alone.

Each row also evaluates dgac's own ensemble of members 0-2 (``--clone-members 3``, the exact
join of :mod:`dgac.algorithms.ensembles`), which averages the members' unclipped mean
actions where the ensembles here average their clipped actions, and records how often the
members' means leave the action bounds on the demonstration states. Rows of the join are
in ``benchmarks/results/teach-closely-ensemble-joined`` (``--members 3 --out`` there).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

import dgac
from dgac.algorithms import get_preset
from dgac.algorithms.ensembles import joined_net_arch, load_joined
from dgac.experiments.bench.results import git_state
from dgac.experiments.runs.teach import pretrain_model
from dgac.experiments.runs.training import EVAL_SEED_OFFSET
from dgac.io import write_text
from dgac.pretraining import CloneSettings, CriticPretrainSettings, PretrainSettings, build_policy

OUT = Path("benchmarks/results/teach-closely-ensemble/runs.jsonl")


class AveragedPolicy:
    """The mean of several models' deterministic actions, as SB3's ``evaluate_policy`` asks a policy for one."""

    def __init__(self, models: list[Any]) -> None:
        self.models = models

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        actions = [m.predict(observation, deterministic=True)[0] for m in self.models]
        return np.mean(actions, axis=0), None


def member_seed(seed: int, member: int) -> int:
    """Member 0 is the ``teach`` run at ``seed``; the others are far from every grid's seeds."""
    return seed if member == 0 else seed + 1000 * (member + 1)


def run_one(env_id: str, seed: int, members: int, episodes: int, git: dict[str, Any] | None) -> dict[str, Any]:
    demos = dgac.load_demonstrations(f"data/demos/{env_id}/dataset", env=env_id)
    settings = PretrainSettings(clone=CloneSettings(members=1), critic=CriticPretrainSettings(epochs=0))
    preset = get_preset(None, "ppo")
    cpu = time.process_time()
    models = [pretrain_model(demos, env_id, settings, preset, seed=member_seed(seed, j))[0] for j in range(members)]
    cpu = time.process_time() - cpu

    def score(policy: Any) -> float:
        return dgac.evaluate(policy, env_id, episodes=episodes, seed=seed + EVAL_SEED_OFFSET).mean

    # dgac's own ensemble (--clone-members 3): members 0-2 joined exactly into one stock policy, whose mean
    # action is the mean of the members' unclipped means, where AveragedPolicy averages their clipped actions.
    hp = preset.without_fine_tuning()
    kwargs = models[0].policy_kwargs
    joined = build_policy(demos, hp, {**kwargs, "net_arch": joined_net_arch(kwargs["net_arch"], 3)}, seed=seed)
    load_joined(joined, [m.policy for m in models[:3]])
    joined.set_training_mode(False)
    obs = torch.as_tensor(demos.all_observations(), dtype=torch.float32)
    with torch.no_grad():
        means = np.stack([m.policy.get_distribution(obs).distribution.mean.numpy() for m in models[:3]])
    space = models[0].action_space
    beyond = float(((means < space.low) | (means > space.high)).mean())

    return {
        "env_id": env_id,
        "seed": seed,
        "members": members,
        "member_seeds": [member_seed(seed, j) for j in range(members)],
        "member_returns": [score(m) for m in models],
        "ensemble3_return": score(AveragedPolicy(models[:3])),
        "ensemble_return": score(AveragedPolicy(models)),
        "joined3_return": score(joined),
        "members3_means_beyond_bounds": beyond,
        "demonstrator_mean_return": float(demos.episode_returns().mean()),
        "episodes": episodes,
        "pretrain_cpu_s": cpu,
        "git": git,
    }


def report(rows: list[dict[str, Any]]) -> str:
    """A table of the rows: per task and seed, the members' mean and best, and both ensembles, over the demonstrator's."""
    lines = [
        "# An ensemble of clones against its members: return before any target-env step",
        "",
        "Made by `benchmarks/teach_ensemble.py --report` from `runs.jsonl`. Returns are over the",
        "demonstrator's mean return on its recorded episodes (1.00: the teacher's level); member 0",
        "is the `teach` default at the seed itself.",
        "",
        "The ensembles average the members' clipped actions; `joined 3` is dgac's `--clone-members 3` (members",
        "0-2 joined into one policy, whose mean action is the mean of their unclipped means, clipped by the env",
        "step), with the share of the three members' mean-action entries beyond the action bounds on the",
        "demonstration states (rows made before it existed leave both empty).",
        "",
        "| task | seed | member 0 | members' mean | best member | ensemble of 3 | ensemble of all | joined 3 "
        "| beyond bounds | commit |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for row in sorted(rows, key=lambda r: (r["env_id"], r["seed"])):
        demo, members = row["demonstrator_mean_return"], np.asarray(row["member_returns"])
        cells = [members[0], members.mean(), members.max(), row["ensemble3_return"], row["ensemble_return"]]
        joined = f"{row['joined3_return'] / demo:.2f}" if "joined3_return" in row else ""
        beyond = f"{row['members3_means_beyond_bounds']:.3f}" if "members3_means_beyond_bounds" in row else ""
        commit = (row["git"] or {}).get("commit", "?")[:7]
        lines.append(f"| {row['env_id']} | {row['seed']} | " + " | ".join(f"{c / demo:.2f}" for c in cells)
                     + f" | {joined} | {beyond} | {commit} |")
    return "\n".join(lines) + "\n"


def append_rows(
    out: Path, envs: list[str], seeds: list[int], run: Callable[[str, int], dict[str, Any]], shown: tuple[str, ...]
) -> None:
    """``run(env_id, seed)`` for each task and seed without a row in ``out``, each row appended as it finishes."""
    done = set()
    if out.exists():
        done = {(r["env_id"], r["seed"]) for r in map(json.loads, out.read_text().splitlines())}
    out.parent.mkdir(parents=True, exist_ok=True)
    for env_id in envs:
        for seed in seeds:
            if (env_id, seed) in done:
                continue
            row = run(env_id, seed)
            with out.open("a") as f:  # one short line per run: a killed run loses only itself
                f.write(json.dumps(row) + "\n")
            print(json.dumps({k: row[k] for k in shown}), flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=[])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--members", type=int, default=5, help="clones per ensemble (at least 3)")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--report", action="store_true", help="write REPORT.md beside --out from its rows, run nothing")
    args = parser.parse_args(argv)
    if args.report:
        rows = [json.loads(line) for line in args.out.read_text().splitlines()]
        write_text(args.out.parent / "REPORT.md", report(rows))
        return 0
    if not args.envs:
        parser.error("give --envs to run, or --report to remake the report")
    if args.members < 3:
        parser.error("--members must be at least 3")
    torch.set_num_threads(1)
    git = git_state()
    append_rows(args.out, args.envs, args.seeds, lambda env_id, seed: run_one(env_id, seed, args.members, args.episodes, git),
                ("env_id", "seed", "member_returns", "ensemble3_return", "ensemble_return"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
