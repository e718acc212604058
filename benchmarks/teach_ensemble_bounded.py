"""Clones whose actions cannot leave the bounds, joined exactly (issue "Teach closely").

Usage (the committed rows, benchmarks/results/teach-closely-ensemble-bounded/runs.jsonl):

    nice -n 8 .venv/bin/python benchmarks/teach_ensemble_bounded.py --envs Walker2d-v5 Humanoid-v5 --seeds 0 1 2

dgac's join (``--clone-members``, :mod:`dgac.algorithms.ensembles`) averages the members'
unclipped mean actions, and a linear head overshoots the bounds the experts' actions sit at
(benchmarks/teach_ensemble.py records how often), so one member far past a bound pulls the
average with it; the average of the members' clipped actions does not. A member whose
policy path ends in a tanh layer of the action's width, followed by a fixed affine head onto
the bounds (``(high - low) / 2 * tanh(z) + (high + low) / 2``), cannot leave them, and K such
members join exactly (the tanh layer block-diagonal, the heads averaged) into one stock SB3
policy whose mean action is the mean of their actions: what the clipped average measures,
in a form PPO fine-tunes as it is.

Per task and seed, three such members are fitted with the ``clone`` learner's defaults at
the seeds of benchmarks/teach_ensemble.py (the fixed head does not move while they are
fitted), and each member and their join is evaluated on the same reset seeds. One JSON row
per task and seed, appended with the commit the process started at; a task and seed already
in the file is skipped. ``--report`` writes REPORT.md beside the rows. This measures a
candidate before building it into the ``clone`` learner.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

sys.path.insert(0, str(Path(__file__).resolve().parent))
from teach_ensemble import append_rows  # noqa: E402

import dgac  # noqa: E402
from dgac.algorithms import get_preset  # noqa: E402
from dgac.algorithms.ensembles import joined_net_arch, load_joined  # noqa: E402
from dgac.data import Demonstrations  # noqa: E402
from dgac.experiments.bench.results import git_state  # noqa: E402
from dgac.experiments.runs.training import EVAL_SEED_OFFSET  # noqa: E402
from dgac.io import write_text  # noqa: E402
from dgac.pretraining import CloneSettings, build_policy, policy_kwargs_for  # noqa: E402
from dgac.pretraining.clone import clone_policy, member_seed  # noqa: E402

OUT = Path("benchmarks/results/teach-closely-ensemble-bounded/runs.jsonl")
SETTINGS = CloneSettings(members=1)
"""The clone learner's defaults."""


def bounded_member(demos: Demonstrations, seed: int) -> tuple[ActorCriticPolicy, dict[str, Any]]:
    """One clone of the defaults whose policy path ends in tanh onto the bounds; and its ``policy_kwargs``."""
    hp = get_preset(None, "ppo").without_fine_tuning()
    kwargs = policy_kwargs_for(demos, hp, normalize_observations=True)
    width = int(np.prod(demos.action_space.shape))
    kwargs = {**kwargs, "net_arch": {"pi": [*kwargs["net_arch"]["pi"], width], "vf": kwargs["net_arch"]["vf"]}}
    low = torch.as_tensor(demos.action_space.low, dtype=torch.float32).flatten()
    high = torch.as_tensor(demos.action_space.high, dtype=torch.float32).flatten()

    def make() -> ActorCriticPolicy:
        policy = build_policy(demos, hp, kwargs, seed=seed)
        with torch.no_grad():
            policy.action_net.weight.copy_(torch.diag((high - low) / 2))
            policy.action_net.bias.copy_((high + low) / 2)
        # Adam skips parameters without gradients: the head stays on the bounds while the clone fits.
        policy.action_net.requires_grad_(False)
        return policy  # type: ignore[return-value]

    policy, _ = clone_policy(make, demos, SETTINGS, epochs=None, seed=seed)
    policy.action_net.requires_grad_(True)
    return policy, kwargs  # type: ignore[return-value]


def run_one(env_id: str, seed: int, episodes: int, git: dict[str, Any] | None) -> dict[str, Any]:
    demos = dgac.load_demonstrations(f"data/demos/{env_id}/dataset", env=env_id)
    if not (np.all(np.isfinite(demos.action_space.low)) and np.all(np.isfinite(demos.action_space.high))):
        raise SystemExit(f"{env_id}'s actions are unbounded: a tanh member has no bounds to map onto")
    cpu = time.process_time()
    fitted = [bounded_member(demos, member_seed(seed, j)) for j in range(3)]
    cpu = time.process_time() - cpu
    members = [policy for policy, _ in fitted]
    kwargs = fitted[0][1]
    hp = get_preset(None, "ppo").without_fine_tuning()
    joined = build_policy(demos, hp, {**kwargs, "net_arch": joined_net_arch(kwargs["net_arch"], 3)}, seed=seed)
    load_joined(joined, members)  # type: ignore[arg-type]
    for policy in (*members, joined):
        policy.set_training_mode(False)

    def score(policy: Any) -> float:
        return dgac.evaluate(policy, env_id, episodes=episodes, seed=seed + EVAL_SEED_OFFSET).mean

    return {
        "env_id": env_id,
        "seed": seed,
        "member_seeds": [member_seed(seed, j) for j in range(3)],
        "member_returns": [score(m) for m in members],
        "joined3_return": score(joined),
        "demonstrator_mean_return": float(demos.episode_returns().mean()),
        "episodes": episodes,
        "pretrain_cpu_s": cpu,
        "git": git,
    }


def report(rows: list[dict[str, Any]]) -> str:
    """Per task and seed: the bounded members and their join, over the demonstrator's mean."""
    lines = [
        "# Clones bounded by a tanh layer, joined: return before any target-env step",
        "",
        "Made by `benchmarks/teach_ensemble_bounded.py --report` from `runs.jsonl`. Returns over the",
        "demonstrator's mean on its recorded episodes; members at the seeds of `benchmarks/teach_ensemble.py`.",
        "",
        "| task | seed | member 0 | members' mean | best member | joined 3 | actor CPU s | commit |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for row in sorted(rows, key=lambda r: (r["env_id"], r["seed"])):
        demo, members = row["demonstrator_mean_return"], np.asarray(row["member_returns"])
        cells = [members[0], members.mean(), members.max(), row["joined3_return"]]
        commit = (row["git"] or {}).get("commit", "?")[:7]
        lines.append(f"| {row['env_id']} | {row['seed']} | " + " | ".join(f"{c / demo:.2f}" for c in cells)
                     + f" | {row['pretrain_cpu_s']:.0f} | {commit} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=[])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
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
    torch.set_num_threads(1)
    git = git_state()
    append_rows(args.out, args.envs, args.seeds, lambda env_id, seed: run_one(env_id, seed, args.episodes, git),
                ("env_id", "seed", "member_returns", "joined3_return"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
