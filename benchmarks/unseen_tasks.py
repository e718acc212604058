"""Pre-training's defaults on tasks and demonstrators nobody here tuned for (issue "Teach closely", goal 3).

Usage (the committed runs, results under benchmarks/results/unseen-tasks):

    nice -n 10 .venv/bin/python benchmarks/unseen_tasks.py --seeds 0 1 2 3 4 --methods untrained zero random expert
    nice -n 10 .venv/bin/python benchmarks/unseen_tasks.py --seeds 0 --methods teach-full bc paper
    nice -n 10 .venv/bin/python benchmarks/unseen_tasks.py --seeds 1 2 3 4 --methods teach bc
    nice -n 10 .venv/bin/python benchmarks/unseen_tasks.py --seeds 1 2 --methods paper

The tasks are Gymnasium MuJoCo tasks outside the six the defaults were developed
on, and their demonstrators were trained with other algorithms than the shipped
SAC / ARS experts (the dataset's ``expert.json`` beside it says how). Each run
pre-trains one seed with one method through :func:`dgac.experiments.teach.pretrain_model`,
exactly as ``dgac pretrain`` does, and evaluates the pre-trained model
deterministically on ``--episodes`` reset seeds ``seed + 1,000,000 + i`` (the
demonstrations were recorded from seeds 0-19, ``dgac record``'s default). Methods
(:data:`METHODS`):

- ``teach-full``: ``dgac pretrain``'s defaults as they are (the ``teach`` method, critic phase included);
  ``teach``: the same without the critic phase, which does not touch the actor;
- ``teach-nofloor``: ``teach`` with the median choice among every pass (``--clone-min-steps 0``);
  ``teach-mean`` / ``teach-mean-full``: with the mean held-out error, a 2,000-step patience and no floor;
- ``teach-ensemble3``: ``teach`` with three clones joined into one policy (``--clone-members 3``);
- ``bc``: careful plain behaviour cloning on the same network, as ``benchmarks/teach_closely.py`` makes it;
- ``paper``: the paper's method (``--method paper``: Algorithm 1, PPO on E_pi, 50 actor epochs);
- ``untrained``: the untrained model that training from scratch starts with (0 of the normalised return);
- ``zero``: the zero action; ``random``: uniform random actions (seeded);
- ``expert``: the demonstrator itself, on the same unseen reset seeds.

Normalised return: 0 is the mean over seeds of the ``untrained`` runs' returns (the
counterpart of the ``scratch`` runs' first evaluation in ``benchmarks/teach_closely.py``),
1 the demonstrator's mean over its recorded episodes. One result file per run,
``OUT/<env>/<method>-seed<seed>.json``, written atomically with the git commit the
process started at; finished runs are skipped, so a killed run resumes. ``OUT/REPORT.md``
is made from the result files alone (``--report-only`` remakes it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from teach_closely import (  # noqa: E402
    CLIPPED3,
    ENSEMBLE3,
    MEAN_CHOICE,
    NO_CRITIC,
    NO_FLOOR,
    ONE_CLONE,
    _bc,
    recorded_settings,
    write_result,
)

from dgac import io as _io  # noqa: E402  (dgac.io: the atomic writers)
from dgac.algorithms.model_files import load_model  # noqa: E402
from dgac.data import Demonstrations  # noqa: E402
from dgac.experiments.bench.results import git_state  # noqa: E402
from dgac.experiments.runs.evaluation import evaluate, make_env  # noqa: E402
from dgac.experiments.runs.teach import load_for_env, pretrain_model, scratch_model  # noqa: E402
from dgac.experiments.runs.training import EVAL_SEED_OFFSET, TrainSettings  # noqa: E402
from dgac.pretraining import PretrainSettings  # noqa: E402

SCHEMA = "dgac-unseen-tasks/1"

PRETRAIN: dict[str, Callable[[Demonstrations, int], PretrainSettings]] = {
    "teach-full": lambda demos, seed: PretrainSettings(),
    "teach": lambda demos, seed: PretrainSettings(critic=NO_CRITIC),
    "teach-mean-full": lambda demos, seed: PretrainSettings(clone=MEAN_CHOICE),
    "teach-mean": lambda demos, seed: PretrainSettings(clone=MEAN_CHOICE, critic=NO_CRITIC),
    "teach-nofloor": lambda demos, seed: PretrainSettings(clone=NO_FLOOR, critic=NO_CRITIC),
    "bc": _bc,
    "paper": lambda demos, seed: PretrainSettings(method="paper"),
    "teach-ensemble3": lambda demos, seed: PretrainSettings(clone=ENSEMBLE3, critic=NO_CRITIC),
    "teach-clipped3": lambda demos, seed: PretrainSettings(clone=CLIPPED3, critic=NO_CRITIC),
    "teach-one": lambda demos, seed: PretrainSettings(clone=ONE_CLONE, critic=NO_CRITIC),
}
"""Pre-training methods, by name, from the demonstrations and the seed."""

REFERENCES = ("untrained", "zero", "random", "expert")
"""Policies that are not pre-trained: the two ends of the normalised return, and two more references."""

METHODS = (*REFERENCES, *PRETRAIN)

DEFAULTS = "teach"
"""The report's column of ``dgac pretrain``'s defaults (``teach-full`` and ``teach`` runs together)."""


class _FixedPolicy:
    """A policy with SB3's ``predict``: the zero action, or uniform random actions from a seeded space."""

    def __init__(self, space: Any, *, random: bool, seed: int) -> None:
        self._space = space
        self._random = random
        space.seed(seed)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = False) -> tuple[np.ndarray, None]:
        n = len(observation)
        if self._random:
            return np.stack([self._space.sample() for _ in range(n)]), None
        return np.zeros((n, *self._space.shape), dtype=self._space.dtype), None


def run_one(env_id: str, method: str, seed: int, episodes: int, demos_root: Path, git: dict[str, Any]) -> dict[str, Any]:
    """Make (pre-train, or build) the policy of ``method``, evaluate it, and return the result record."""
    dataset = demos_root / env_id / "dataset"
    demos = load_for_env(dataset, env_id)
    env = make_env(env_id)
    record: dict[str, Any] = {
        "schema": SCHEMA, "env_id": env_id, "method": method, "seed": seed, "dataset": str(dataset),
        "demos": {"episodes": demos.num_episodes, "transitions": demos.num_transitions,
                  "expert_mean_return": float(demos.episode_returns().mean()),
                  "expert_std_return": float(demos.episode_returns().std())},
        "eval_seeds": [seed + EVAL_SEED_OFFSET, episodes], "git": git, "torch_threads": torch.get_num_threads(),
    }
    wall, cpu = time.perf_counter(), time.process_time()
    if method in PRETRAIN:
        ts = TrainSettings(env_id=env_id, seed=seed)
        model, nets = pretrain_model(demos, env_id, PRETRAIN[method](demos, seed), ts.hyperparams, seed=seed)
        actor, critic = nets.settings.actor, nets.settings.critic
        learns_in_e_pi = actor.learner not in ("clone", "bc")
        record.update(
            settings=recorded_settings(nets.settings, ts),
            # On-policy E_pi learners step K_pi epochs of steps_per_epoch (all copies together).
            e_pi_steps=actor.epochs * actor.steps_per_epoch if learns_in_e_pi else 0,
            e_v_frames=critic.epochs * critic.steps_per_epoch,
            critic_adam_steps=critic.epochs * critic.iterations
            * -(-critic.steps_per_epoch // (critic.batch_size or critic.steps_per_epoch)),
            clone=None if nets.clone_report is None else asdict(nets.clone_report),
            actor_final_loss=nets.actor_losses[-1] if nets.actor_losses else None,
            critic_final_mse=nets.critic_losses[-1][1] if nets.critic_losses else None,
        )
    elif method == "untrained":
        model = scratch_model(env_id, algo="ppo", preset=None, seed=seed)
    elif method == "expert":
        model = load_model(demos_root / env_id / "expert.zip", env=env)
    else:
        model = _FixedPolicy(env.action_space, random=method == "random", seed=seed)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    result = evaluate(model, env, episodes=episodes, seed=seed + EVAL_SEED_OFFSET)  # type: ignore[arg-type]
    record.update(returns=result.returns.tolist(), lengths=result.lengths.tolist(), mean_return=result.mean,
                  success_rate=result.success_rate, pretrain_wall_s=wall, pretrain_cpu_s=cpu)
    return record


# ------------------------------------------------------------------ report
def _records(out: Path) -> dict[tuple[str, str], list[dict[str, Any]]]:
    records: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for path in sorted(out.rglob("*.json")):
        data = json.loads(path.read_text())
        if data.get("schema") == SCHEMA:
            records.setdefault((data["env_id"], data["method"]), []).append(data)
    return records


def make_report(out: Path, command: str) -> str:
    """``OUT/REPORT.md`` from the result files alone."""
    records = _records(out)
    envs = sorted({e for e, _ in records})
    methods = [m for m in METHODS if any(k[1] == m for k in records)]
    # teach is teach-full without the critic phase, which leaves the actor as it is: the
    # same policy, so the summary pools them as one column of dgac pretrain's defaults.
    pooled = {k: v for k, v in records.items() if k[1] not in ("teach", "teach-full", "teach-mean", "teach-mean-full")}
    for (env_id, method), rs in records.items():
        if method in ("teach", "teach-full"):
            pooled.setdefault((env_id, DEFAULTS), []).extend(rs)
        elif method in ("teach-mean", "teach-mean-full"):
            pooled.setdefault((env_id, "teach-mean"), []).extend(rs)
    columns = [m for m in (*REFERENCES, DEFAULTS, "teach-nofloor", "teach-mean", "teach-ensemble3", "teach-clipped3", "bc", "paper")
               if any(k[1] == m for k in pooled)]
    commits = sorted({(r["git"] or {"commit": "unknown"})["commit"][:10] for rs in records.values() for r in rs})
    lines = [
        "# Pre-training's defaults on unseen tasks: return before any target-env step",
        "",
        "Normalised return (0: the mean return of the `untrained` runs, the model training from scratch starts",
        "with; 1: the demonstrator's mean over its recorded episodes), mean ± std over seeds of each seed's mean",
        "over its evaluation episodes (reset seeds seed + 1,000,000 + i; the demonstrations used 0-19).",
        "`teach-full` is `dgac pretrain`'s defaults, `bc` careful plain behaviour cloning on the same network,",
        "`paper` the paper's method (`--method paper`).",
        "",
        "| task | demonstrator's mean (recorded) | " + " | ".join(f"{m} (n)" for m in columns) + " |",
        "|---|---:|" + "---:|" * len(columns),
    ]
    anchors: dict[str, tuple[float, float]] = {}
    for env_id in envs:
        untrained = records.get((env_id, "untrained"), [])
        some = next(rs for (e, _), rs in records.items() if e == env_id)
        expert = some[0]["demos"]["expert_mean_return"]
        cells = [env_id, f"{expert:.1f}"]
        if untrained:
            zero = float(np.mean([r["mean_return"] for r in untrained]))
            anchors[env_id] = (zero, expert)
        for method in columns:
            rs = pooled.get((env_id, method), [])
            if not rs or env_id not in anchors:
                cells.append("")
                continue
            norm = np.array([(r["mean_return"] - zero) / (expert - zero) for r in rs])
            raw = np.mean([r["mean_return"] for r in rs])
            cells.append(f"{norm.mean():.2f} ± {norm.std():.2f} ({len(rs)}; {raw:.1f})")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Each cell: normalised mean ± std (seeds; mean raw return). `teach` pools `teach-full` (the defaults",
              "as they are) and `teach` (the same without the critic phase, which leaves the actor as it is).", "",
              "Per run: return, pre-training steps and time (E_pi steps: PPO steps in E_pi, 0 for the regression",
              "learners; actor Adam steps: choice on held-out episodes + final fit; E_v frames and Adam steps of the",
              "critic phase; wall and CPU seconds of pre-training, one torch thread, on a shared 2-core machine).", "",
              "| task | method | seed | return | normalised | episode lengths (min-max) | epochs | "
              "actor Adam steps (choice + fit) | final actor loss | E_pi steps | E_v frames (Adam steps) | wall s | CPU s |",
              "|---|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for env_id in envs:
        zero, expert = anchors.get(env_id, (None, None))
        for method in methods:
            for r in sorted(records.get((env_id, method), []), key=lambda r: r["seed"]):
                c = r.get("clone") or {}
                norm = "" if zero is None else f"{(r['mean_return'] - zero) / (expert - zero):.2f}"
                loss = r.get("actor_final_loss")
                pre = method in PRETRAIN
                steps = f"{c.get('choice_steps', 0)} + {c.get('steps', '')}" if c else ""
                lines.append(
                    f"| {env_id} | {method} | {r['seed']} | {r['mean_return']:.1f} | {norm} | "
                    f"{min(r['lengths'])}-{max(r['lengths'])} | {c.get('epochs', r.get('settings', {}).get('actor', {}).get('epochs', '')) if pre else ''} | "
                    f"{steps} | {'' if loss is None else f'{loss:.3g}'} | {r.get('e_pi_steps', '') if pre else ''} | "
                    + (f"{r['e_v_frames']} ({r['critic_adam_steps']})" if pre else "")
                    + f" | {r['pretrain_wall_s']:.0f} | {r['pretrain_cpu_s']:.0f} |"
                )
    lines += ["", f"Code: commit(s) {', '.join(commits)} (each result file records its own). This report: `{command}`.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", nargs="+", default=["InvertedDoublePendulum-v5", "Reacher-v5"])
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes per run (default: %(default)s)")
    parser.add_argument("--demos-root", default="benchmarks/results/unseen-tasks/demos",
                        help="holds <env>/dataset (a Minari dataset) and <env>/expert.zip (its demonstrator)")
    parser.add_argument("--out", default="benchmarks/results/unseen-tasks")
    parser.add_argument("--report-only", action="store_true", help="only remake OUT/REPORT.md")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out)
    command = "python benchmarks/unseen_tasks.py " + " ".join(sys.argv[1:] if argv is None else argv)
    report_path = out / "REPORT.md"
    if not args.report_only:
        git = git_state()
        for seed in args.seeds:
            for env_id in args.envs:
                for method in args.methods:
                    path = out / env_id / f"{method}-seed{seed}.json"
                    if path.exists():
                        continue
                    record = run_one(env_id, method, seed, args.episodes, Path(args.demos_root), git)
                    write_result(path, record)
                    print(f"{env_id} {method} seed {seed}: return {record['mean_return']:.1f}, "
                          f"{record['pretrain_wall_s']:.0f} s", flush=True)
                    _io.write_text(report_path, make_report(out, command))
    _io.write_text(report_path, make_report(out, command))
    print(f"wrote {report_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
