"""How well pre-training alone teaches: return before any target-env step, normalised (issue "Teach closely").

Usage (the committed grid, results under benchmarks/results/teach-closely):

    nice -n 10 .venv/bin/python benchmarks/teach_closely.py --seeds 0 1 2 3 4 --commit

Each run pre-trains one seed with one method, exactly as ``dgac pretrain`` does
(:func:`dgac.experiments.runs.teach.pretrain_model`), and evaluates the pre-trained
model deterministically on ``--episodes`` reset seeds ``seed + 1,000,000 + i``
(the first five are those of the bench grids' step-0 evaluation; the
demonstrations were recorded from seeds 0-19). Methods (:data:`METHODS`):

- ``teach``: ``dgac pretrain``'s defaults (the ``teach`` method) without the critic phase,
  which does not touch the actor: the same actor, so the same return, at less cost;
- ``teach-full``: ``dgac pretrain``'s defaults as they are, critic phase included (for its time);
- ``bc``: plain behaviour cloning done carefully on the same network: observations
  standardised by the demonstrations' mean and std, MSE on actions scaled by half
  their range, Adam 1e-3, 10,000 minibatches of 256 (whole passes, so slightly
  more), no critic phase (bc leaves v' at its initialisation);
- ``teach-mean`` / ``teach-mean-full``: ``teach`` with the epochs chosen on the
  held-out frames' mean error and a patience of 2,000 Adam steps
  (``--clone-holdout-statistic mean --clone-patience-steps 2000``);
- ``teach-median``: the median error with that patience;
- ``teach-nofloor``: the default median choice among every pass (``--clone-min-steps 0``);
- ``teach-60k``: the default choice over 60,000 Adam steps (``--clone-max-steps 60000``);
- ``teach-256`` / ``teach-mean-256`` / ``bc-256``: ``teach``, ``teach-mean`` and ``bc`` on 256x256 ReLU networks (preset
  ``paper:net_arch=256x256,activation=relu``, which fine-tuning must then use too);
- ``teach-ensemble3``: three bounded clones joined (``--clone-members 3 --clone-join bounded``);
- ``teach-clipped3``: three clones of the preset's network, each mean action clipped to the bounds before
  the mean (``--clone-members 3 --clone-join clipped``, the defaults);
- ``teach-one``: one clone of the defaults (``--clone-members 1``).
The variants of the epoch choice (``teach-mean``, ``teach-median``, ``teach-nofloor``, ``teach-60k``) fit
one clone, as they did when they ran.

Normalised return: 0 is the mean first evaluation of the ``scratch`` runs of
``--baseline`` (the committed ``paper``-preset grid), 1 the demonstrator's mean over its
recorded episodes. The report's third column is the paper's method (Algorithm 1,
50 actor epochs) from that grid's step-0 evaluations (3 seeds, 5 episodes).

One result file per run, ``OUT/<env>/<method>-seed<seed>.json``, written atomically
with the git commit the process started at; finished runs are skipped (a file with
other settings is an error), so a killed grid resumes where it stopped. ``OUT/REPORT.md``
is made from the result files alone (``--report-only`` remakes it). This is a script
and not a ``dgac bench`` mode because it measures pre-training only: bench runs are
fine-tuning runs (a ``train`` of the target budget), and their step-0 evaluation has 5
episodes and needs a whole fine-tuning run per number.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

import dgac
from dgac.data import Demonstrations
from dgac.experiments.bench.results import git_state
from dgac.experiments.runs.teach import pretrain_model
from dgac.experiments.runs.training import EVAL_SEED_OFFSET, TrainSettings
from dgac.io import write_text
from dgac.pretraining import BCSettings, CloneSettings, CriticPretrainSettings, PretrainSettings

SCHEMA = "dgac-teach-closely/1"
ENVS = ("Ant-v5", "HalfCheetah-v5", "Hopper-v5", "Humanoid-v5", "Swimmer-v5", "Walker2d-v5")
WIDE = "paper:net_arch=256x256,activation=relu"
BC_STEPS = 10_000
"""Minibatches of the careful plain BC (the issue's recipe)."""


def _bc(demos: Demonstrations, seed: int) -> PretrainSettings:
    # The epochs are given, so the choice's statistic and patience do not apply; pinned to
    # the values every committed bc record holds, so that those records stay finished runs.
    settings = PretrainSettings(clone=MEAN_CHOICE, critic=CriticPretrainSettings(epochs=0))
    # The fewest whole passes that make BC_STEPS minibatches.
    passes = BCSettings(steps=BC_STEPS, batch_size=settings.clone.batch_size)  # type: ignore[union-attr]
    epochs = passes.passes(demos.num_transitions)
    return replace(settings, actor=replace(settings.actor, epochs=epochs))


NO_CRITIC = CriticPretrainSettings(epochs=0)
MEAN_CHOICE = CloneSettings(action_scale="bounds", holdout_statistic="mean", patience_steps=2_000, min_steps=0, members=1)
"""The epoch choice on the held-out frames' mean error with a patience of 2,000 steps and no floor (``teach-mean``)."""

NO_FLOOR = CloneSettings(min_steps=0, members=1)
"""The default median choice among every pass, without the floor of 10,000 Adam steps (``teach-nofloor``)."""

LONG_CHOICE = CloneSettings(max_steps=60_000, members=1)
"""The default choice over three times the budget (``teach-60k``): the 64x64 choices ended at the 20,000-step limit."""

ENSEMBLE3 = CloneSettings(members=3, join="bounded")
"""Three bounded clones joined into one policy that averages their actions (``teach-ensemble3``)."""

CLIPPED3 = CloneSettings(members=3, join="clipped")
"""Three clones of the preset's network whose clipped mean actions are averaged (``teach-clipped3``)."""

ONE_CLONE = CloneSettings(members=1)
"""One clone of the defaults (``teach-one``)."""

METHODS: dict[str, Callable[[Demonstrations, int], PretrainSettings]] = {
    # The critic phase does not touch the actor (tests/pretraining/test_clone.py), so the
    # return before any step is the same without it; teach-full times the whole defaults.
    "teach": lambda demos, seed: PretrainSettings(critic=NO_CRITIC),
    "teach-full": lambda demos, seed: PretrainSettings(),
    "bc": _bc,
    "teach-mean": lambda demos, seed: PretrainSettings(clone=MEAN_CHOICE, critic=NO_CRITIC),
    "teach-mean-full": lambda demos, seed: PretrainSettings(clone=MEAN_CHOICE),
    "teach-median": lambda demos, seed: PretrainSettings(
        clone=CloneSettings(holdout_statistic="median", patience_steps=2_000, min_steps=0, members=1), critic=NO_CRITIC
    ),
    "teach-nofloor": lambda demos, seed: PretrainSettings(clone=NO_FLOOR, critic=NO_CRITIC),
    "teach-60k": lambda demos, seed: PretrainSettings(clone=LONG_CHOICE, critic=NO_CRITIC),
    "teach-256": lambda demos, seed: PretrainSettings(critic=NO_CRITIC),
    "teach-mean-256": lambda demos, seed: PretrainSettings(clone=MEAN_CHOICE, critic=NO_CRITIC),
    "bc-256": _bc,
    "teach-ensemble3": lambda demos, seed: PretrainSettings(clone=ENSEMBLE3, critic=NO_CRITIC),
    "teach-clipped3": lambda demos, seed: PretrainSettings(clone=CLIPPED3, critic=NO_CRITIC),
    "teach-one": lambda demos, seed: PretrainSettings(clone=ONE_CLONE, critic=NO_CRITIC),
}
"""Pre-training of each method, by name, from the demonstrations and the seed."""
PRESETS = {"teach-256": WIDE, "teach-mean-256": WIDE, "bc-256": WIDE}
"""The PPO preset of the methods that do not pre-train for the default one."""


def target(env_id: str, method: str, seed: int) -> TrainSettings:
    """What ``method`` pre-trains for: PPO with its preset, at ``seed``."""
    return TrainSettings(env_id=env_id, preset=PRESETS.get(method), seed=seed)


def recorded_settings(settings: PretrainSettings, target: TrainSettings) -> dict[str, Any]:
    """The settings a result file records: the pre-training's and its target's algorithm, preset and seed."""
    return {**asdict(settings), "algo": target.algo, "preset": target.preset, "seed": target.seed}


def run_one(
    env_id: str, method: str, seed: int, episodes: int, demos_root: Path, git: dict[str, Any],
    reference_root: Path | None = None,
) -> dict[str, Any]:
    """Pre-train, evaluate, and return the result record.

    ``reference_root`` holds the datasets whose mean return is the normalisation's 1
    (the demonstrator's own, noiseless episodes where ``demos_root`` holds noisy
    recordings); None: the demonstrations themselves.
    """
    demos = dgac.load_demonstrations(demos_root / env_id / "dataset", env=env_id)
    reference = demos if reference_root is None else dgac.load_demonstrations(
        reference_root / env_id / "dataset", env=env_id)
    settings = METHODS[method](demos, seed)
    ts = target(env_id, method, seed)
    wall, cpu = time.perf_counter(), time.process_time()
    model, nets = pretrain_model(demos, env_id, settings, ts.hyperparams, seed=seed)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    result = dgac.evaluate(model, env_id, episodes=episodes, seed=seed + EVAL_SEED_OFFSET)
    critic = nets.settings.critic
    report = nets.clone_report
    return {
        "schema": SCHEMA,
        "env_id": env_id,
        "method": method,
        "seed": seed,
        "settings": recorded_settings(nets.settings, ts),
        "demos": {"episodes": demos.num_episodes, "transitions": demos.num_transitions,
                  "expert_mean_return": float(reference.episode_returns().mean()),
                  "recorded_mean_return": float(demos.episode_returns().mean()),
                  "action_noise": demos.metadata.get("action_noise")},
        "eval_seeds": [seed + EVAL_SEED_OFFSET, episodes],
        "returns": result.returns.tolist(),
        "mean_return": result.mean,
        "success_rate": result.success_rate,
        "pretrain_wall_s": wall,
        "pretrain_cpu_s": cpu,
        "e_pi_steps": nets.actor_cost.steps,
        "e_v_frames": nets.critic_cost.steps,
        "critic_adam_steps": critic.epochs * critic.iterations * -(-critic.steps_per_epoch // (critic.batch_size or critic.steps_per_epoch)),
        "clone": None if report is None else asdict(report),
        "critic_final_mse": nets.critic_losses[-1][1] if nets.critic_losses else None,
        "git": git,
        "torch_threads": torch.get_num_threads(),
    }


def check_finished(path: Path, env_id: str, method: str, seed: int, demos_root: Path) -> None:
    """Raise unless the result file at ``path`` records the settings this run would use."""
    data = json.loads(path.read_text())
    demos = dgac.load_demonstrations(demos_root / env_id / "dataset", env=env_id)
    want = json.loads(json.dumps(recorded_settings(METHODS[method](demos, seed), target(env_id, method, seed))))
    if not _agrees(want, data.get("settings", {})):
        raise SystemExit(f"{path} records other settings than {method}'s now; move it away to run it again")


def _agrees(want: Any, got: Any) -> bool:
    """Whether recorded settings ``got`` agree with ``want`` wherever ``want`` sets a value.

    The recorded settings are those after pre-training resolved them, so an unset (None)
    setting of ``want`` agrees with any recorded value (the learner, the preset, the kernel
    width); a recorded key ``want`` lacks is one no setting names any more, and a setting
    the record lacks is one that did not exist when it ran.
    """
    if want is None:
        return True
    if isinstance(want, dict):
        # A setting the record lacks is newer than the record, whose commit says what ran.
        return isinstance(got, dict) and all(_agrees(v, got[k]) for k, v in want.items() if k in got)
    return want == got


def write_result(path: Path, record: dict[str, Any]) -> None:
    lines = [f"  {json.dumps(k)}: {json.dumps(record[k], sort_keys=True)}" for k in sorted(record)]
    write_text(path, "{\n" + ",\n".join(lines) + "\n}\n")


# ------------------------------------------------------------------ report
def anchors(baseline: Path, env_id: str) -> tuple[float | None, list[float]]:
    """The scratch runs' mean first evaluation, and the paper's method's step-0 returns per seed (50 actor epochs)."""
    def first(pattern: str) -> list[float]:
        out = []
        for path in sorted((baseline / env_id).glob(pattern)):
            data = json.loads(path.read_text())
            out.append(float(data["eval"]["eval_mean_return"][0]))
        return out

    zero = first("ppo-scratch-seed*.json")
    return (float(np.mean(zero)) if zero else None), first("ppo-dgac-ep50-seed*.json")


def make_report(out: Path, baseline: Path, command: str) -> str:
    records: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for path in sorted(out.rglob("*.json")):
        data = json.loads(path.read_text())
        if data.get("schema") == SCHEMA:
            records.setdefault((data["env_id"], data["method"]), []).append(data)
    # teach-full is teach with its critic phase: the same returns, so it is reported for its time only.
    methods = [m for m in METHODS if m != "teach-full" and any(k[1] == m for k in records)]
    envs = [e for e in ENVS if any(k[0] == e for k in records)] + sorted(
        {k[0] for k in records} - set(ENVS))
    commits = sorted({(r["git"] or {"commit": "unknown"})["commit"][:10] for rs in records.values() for r in rs})
    header = ["task", *[f"{m} (n)" for m in methods], "paper's method (n)", "teach: epochs chosen",
              "`dgac pretrain` defaults: wall s / CPU s (n)"]
    lines = [
        "# Teach closely: return before any target-env step",
        "",
        "Normalised return (0: the `scratch` runs' first evaluation in the baseline grid; 1: the demonstrator's",
        "mean over its recorded episodes), mean ± std over seeds of each seed's mean over its evaluation episodes.",
        "`teach` is `dgac pretrain`'s defaults, `bc` careful plain behaviour cloning on the same 64x64 tanh",
        "network, `-256` the same on 256x256 ReLU; the paper's method is Algorithm 1 (50 actor epochs, step-0",
        f"evaluations of {baseline}).",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    summary: dict[str, dict[str, float]] = {}
    for env_id in envs:
        zero, paper = anchors(baseline, env_id)
        cells = [env_id]
        for method in methods:
            rs = records.get((env_id, method), [])
            expert = rs[0]["demos"]["expert_mean_return"] if rs else None
            success = [r["success_rate"] for r in rs if r.get("success_rate") is not None]
            if not rs or zero is None or expert is None:
                # Without a baseline grid for the task (the robot's -v1) the success rate still says it.
                cells.append(f"success {np.mean(success):.2f} ± {np.std(success):.2f} ({len(success)})" if success else "")
                continue
            norm = np.array([(r["mean_return"] - zero) / (expert - zero) for r in rs])
            summary.setdefault(env_id, {})[method] = float(norm.mean())
            rate = f"; success {np.mean(success):.2f}" if success else ""
            cells.append(f"{norm.mean():.2f} ± {norm.std():.2f} ({len(rs)}){rate}")
        expert = next((rs[0]["demos"]["expert_mean_return"] for (e, _), rs in records.items() if e == env_id), None)
        if paper and zero is not None and expert is not None:
            norm = (np.array(paper) - zero) / (expert - zero)
            cells.append(f"{norm.mean():.2f} ± {norm.std():.2f} ({len(paper)})")
        else:
            cells.append("")
        teach = records.get((env_id, "teach"), [])
        if teach:
            epochs = [r["clone"]["epochs"] for r in teach]
            cells.append(f"{min(epochs)}-{max(epochs)}" if min(epochs) != max(epochs) else f"{epochs[0]}")
        else:
            cells.append("")
        full = records.get((env_id, "teach-full"), [])
        if full:
            wall = np.mean([r["pretrain_wall_s"] for r in full])
            cpu = np.mean([r["pretrain_cpu_s"] for r in full])
            cells.append(f"{wall:.0f} / {cpu:.0f} ({len(full)})")
        else:
            cells.append("")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Per run: pre-training steps and time (E_pi steps 0: the clone learner regresses the",
              "demonstrations instead of stepping E_pi; Adam steps of the actor: choice on held-out episodes +",
              "final fit; E_v frames and Adam steps of the critic phase).", "",
              "| task | method | seed | return | normalised | epochs | actor Adam steps (choice + fit) | final loss | "
              "E_pi steps | E_v frames (Adam steps) | wall s | CPU s |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for env_id in envs:
        zero, _ = anchors(baseline, env_id)
        for method in methods:
            for r in sorted(records.get((env_id, method), []), key=lambda r: r["seed"]):
                c = r["clone"] or {}
                expert = r["demos"]["expert_mean_return"]
                norm = "" if zero is None else f"{(r['mean_return'] - zero) / (expert - zero):.2f}"
                lines.append(
                    f"| {env_id} | {method} | {r['seed']} | {r['mean_return']:.0f} | {norm} | {c.get('epochs', '')} | "
                    f"{c.get('choice_steps', 0)} + {c.get('steps', '')} | {c.get('final_loss', float('nan')):.3g} | "
                    f"{r['e_pi_steps']} | {r['e_v_frames']} ({r['critic_adam_steps']}) | "
                    f"{r['pretrain_wall_s']:.0f} | {r['pretrain_cpu_s']:.0f} |"
                )
    if "teach" in methods and "bc" in methods:
        both = [e for e in summary if "teach" in summary[e] and "bc" in summary[e]]
        above = [e for e in both if summary[e]["teach"] >= 0.9]
        beats = [e for e in both if summary[e]["teach"] >= summary[e]["bc"]]
        lines += ["", f"teach >= 0.9 on {len(above)} of {len(both)} tasks ({', '.join(above) or 'none'}); "
                  f"teach >= bc on {len(beats)} of {len(both)} ({', '.join(beats) or 'none'})."]
    lines += ["", f"Code: commit(s) {', '.join(commits)} (each result file records its own). Runs: "
              "`nice -n 10 .venv/bin/python benchmarks/teach_closely.py --commit --seeds 0 1 2 3 4 --methods teach bc` "
              f"and `... --seeds 0 --methods teach-full`; this report: `{command}`.", ""]
    return "\n".join(lines)


def commit(paths: list[Path], message: str) -> None:
    names = [str(p) for p in paths]
    subprocess.run(["git", "add", *names], check=True)
    subprocess.run(["git", "commit", "-q", "-m", message, "--", *names], check=False)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", nargs="+", default=list(ENVS))
    parser.add_argument("--methods", nargs="+", default=["teach", "bc"], choices=list(METHODS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes per run (default: %(default)s)")
    parser.add_argument("--demos-root", default="data/demos")
    parser.add_argument("--reference-root", default=None,
                        help="datasets whose mean return is the normalisation's 1, e.g. the noiseless recordings "
                        "beside noisy ones in --demos-root (default: --demos-root's)")
    parser.add_argument("--baseline", default="benchmarks/results/mujoco",
                        help="grid whose scratch runs give 0 and whose dgac ep50 runs give the paper's column")
    parser.add_argument("--out", default="benchmarks/results/teach-closely")
    parser.add_argument("--report-only", action="store_true", help="only remake OUT/REPORT.md")
    parser.add_argument("--commit", action="store_true", help="git-commit each result file and the report as it lands")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    out, baseline = Path(args.out), Path(args.baseline)
    command = "python benchmarks/teach_closely.py " + " ".join(sys.argv[1:] if argv is None else argv)
    report_path = out / "REPORT.md"
    if not args.report_only:
        git = git_state()
        reference = None if args.reference_root is None else Path(args.reference_root)
        for seed in args.seeds:  # seed-major: a partial grid covers every task
            for env_id in args.envs:
                for method in args.methods:
                    path = out / env_id / f"{method}-seed{seed}.json"
                    if path.exists():
                        check_finished(path, env_id, method, seed, Path(args.demos_root))
                        continue
                    record = run_one(env_id, method, seed, args.episodes, Path(args.demos_root), git, reference)
                    write_result(path, record)
                    print(f"{env_id} {method} seed {seed}: return {record['mean_return']:.1f}, "
                          f"{record['pretrain_wall_s']:.0f} s", flush=True)
                    write_text(report_path, make_report(out, baseline, command))
                    if args.commit:
                        commit([path, report_path], f"Grid teach-closely: {env_id} {method} seed {seed} finished; report regenerated")
    write_text(report_path, make_report(out, baseline, command))
    print(f"wrote {report_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
