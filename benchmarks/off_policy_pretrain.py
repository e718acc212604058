"""Time and imitation quality of dgac's SAC / TD3 pre-training on the shipped demonstrations.

Runs :func:`dgac.pretraining.pretrain` with the settings of ``--method`` (``paper`` by
default: E_pi's kernel width and SAC's entropy start, which this script varies, are
the actor phase of Algorithm 1; ``teach`` clones the actor and uses neither) and the
defaults otherwise (but for ``--sigma``, ``--ent-coef`` and ``--critic-epochs``) for
one algorithm and prints,
as one JSON line: the actor phase's wall time, the action MSE of the
deterministic actor on the demonstration states against the expert's actions,
the critic phase's wall time and MSE (wall and CPU seconds of each phase), and
the return of the transferred model before any step of the target env (5
evaluation episodes).

    OMP_NUM_THREADS=1 PYTHONPATH=src python benchmarks/off_policy_pretrain.py --algo sac

With ``--out DIR`` the line is also added to ``DIR/results.jsonl`` and
``DIR/REPORT.md`` is rewritten from all its lines (the kernel-width comparison in
``benchmarks/results/off-policy-sigma``).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import dgac
from dgac.algorithms import get_adapter, get_preset
from dgac.envs import GaussianKernel
from dgac.experiments.runs.training import EVAL_SEED_OFFSET
from dgac.io import write_text
from dgac.pretraining import PretrainSettings, action_mse, pretrain
from dgac.pretraining.settings import METHODS


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--algo", default="sac")
    parser.add_argument("--env", default="Hopper-v5")
    parser.add_argument("--demos", default="data/demos/Hopper-v5/dataset")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--critic-epochs", type=int, default=None, help="K_v (default: the settings' default)")
    parser.add_argument("--out", default=None, help="folder whose results.jsonl gets the line and whose REPORT.md is rewritten")
    parser.add_argument("--ent-coef", default=None, help="SAC's entropy coefficient in E_pi, off_policy_ent_coef (default: the settings')")
    parser.add_argument("--sigma", type=float, default=None, help="E_pi's kernel width, actor.sigma (default: the settings' default for the algorithm)")
    parser.add_argument("--method", default="paper", choices=sorted(METHODS), help="pre-training method (default: paper, whose actor phase is E_pi's)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    demos = dgac.load_demonstrations(args.demos, env=args.env)
    settings = PretrainSettings(method=args.method)
    if args.critic_epochs is not None:
        # The returns measured depend only on the actor; a shorter critic phase saves time.
        settings = replace(settings, critic=replace(settings.critic, epochs=args.critic_epochs))
    if args.sigma is not None:
        settings = replace(settings, actor=replace(settings.actor, sigma=args.sigma))
    if args.ent_coef is not None:
        settings = replace(settings, actor=replace(settings.actor, off_policy_ent_coef=args.ent_coef))
    nets = pretrain(demos, settings, get_preset(None, args.algo), seed=args.seed)
    # CPU time too: the machine is shared, so wall time overstates the cost.
    times = {"actor_s": nets.actor_cost.wall_s, "actor_cpu_s": nets.actor_cost.cpu_s,
             "critic_s": nets.critic_cost.wall_s, "critic_cpu_s": nets.critic_cost.cpu_s}
    mse = action_mse(nets.actor, demos)
    adapter = get_adapter(args.algo)
    model = adapter.build(gym.make(args.env), nets.hyperparams, nets.policy_kwargs, seed=args.seed)
    adapter.transfer(model, nets)
    result = dgac.evaluate(model, args.env, episodes=5, seed=args.seed + EVAL_SEED_OFFSET)
    row = {
        "algo": args.algo, "env": args.env, "demos": args.demos, "seed": args.seed, "method": args.method,
        "sigma": nets.settings.actor.sigma,
        "ent_coef": settings.actor.resolved_off_policy_ent_coef() if args.algo == "sac" else None,
        **{k: round(v, 1) for k, v in times.items()},
        "action_mse": round(mse, 4), "critic_mse": [round(x, 1) for x in nets.critic_losses[-1]],
        "initial_return": round(result.mean, 1), "initial_return_std": round(result.std, 1),
        "expert_return": demos.metadata.get("expert_mean_return"),
    }
    print(json.dumps(row))
    if args.out:
        out = Path(args.out)
        raw = out / "results.jsonl"
        lines = raw.read_text().splitlines() if raw.exists() else []
        write_text(raw, "\n".join([*lines, json.dumps(row)]) + "\n")
        write_report(out)


def write_report(out: Path) -> None:
    """``out/REPORT.md``: one row per line of ``out/results.jsonl``, by env, algorithm, kernel width and SAC's entropy start."""
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    rows.sort(key=lambda r: (r["env"], r["algo"], r["sigma"], r["ent_coef"] or "", r["seed"]))
    lines = [
        "# Off-policy actor phase: E_pi's kernel width and SAC's entropy coefficient",
        "",
        "Generated by `benchmarks/off_policy_pretrain.py` from `results.jsonl` beside it. Each row is one run of",
        "",
        "    OMP_NUM_THREADS=1 PYTHONPATH=src python benchmarks/off_policy_pretrain.py --algo ALGO --env ENV \\",
        "        --demos data/demos/ENV/dataset --critic-epochs 1 --sigma SIGMA [--ent-coef X] --out " + out.as_posix(),
        "",
        "with dgac's default actor phase otherwise (40,000 E_pi steps, 10,000 gradient steps). Action MSE: the "
        "deterministic actor's against the expert's on every demonstration state (acting 0 for scale); return: "
        "5 episodes of the target env before any step of it (the critic phase is cut to one round: the return "
        "depends on the actor only). SAC's entropy coefficient is learned from the value given (`auto`: from 1, "
        "the `sb3` preset's). Actor-phase seconds are CPU seconds on a shared 2-core machine.",
        "",
        "| env | algo | sigma | SAC's entropy coef. | seed | action MSE | acting 0 | return before any step | actor phase (s) |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|",
    ]
    demos = {path: dgac.load_demonstrations(path) for path in sorted({r["demos"] for r in rows})}
    zero = {path: float(np.mean(d.all_actions() ** 2)) for path, d in demos.items()}
    for r in rows:
        coef = f"`{r['ent_coef']}`" if r["ent_coef"] else "—"
        lines.append(f"| {r['env']} | {r['algo']} | {r['sigma']:g} | {coef} | {r['seed']} | {r['action_mse']:.4f} | "
                     f"{zero[r['demos']]:.4f} | {r['initial_return']:.1f} ± {r['initial_return_std']:.1f} | "
                     f"{r['actor_cpu_s']:.0f} |")
    lines += [
        "",
        "Why a wider kernel: the mean kernel score E_pi pays a uniformly random action on the demonstration "
        "states (rng seed 0), that is, an actor that has not learned yet:",
        "",
        "| env | " + " | ".join(f"sigma {sigma:g}" for sigma in RANDOM_ACTION_SIGMAS) + " |",
        "|---|" + "---:|" * len(RANDOM_ACTION_SIGMAS),
    ]
    for env_id, path in sorted({(r["env"], r["demos"]) for r in rows}):
        scores = [random_action_score(demos[path], sigma) for sigma in RANDOM_ACTION_SIGMAS]
        lines.append(f"| {env_id} | " + " | ".join(f"{x:.4f}" for x in scores) + " |")
    # Made from results.jsonl alone: an interrupted write is remade by the next run.
    (out / "REPORT.md").write_text("\n".join(lines) + "\n")


RANDOM_ACTION_SIGMAS = (0.2, 0.5)


def random_action_score(demos, sigma: float) -> float:
    """Mean of E_pi's Gaussian kernel (dgac's own) between uniform random actions and the expert's, seed 0."""
    kernel = GaussianKernel(demos.action_space, sigma=sigma)
    rng = np.random.default_rng(0)
    observations, expert = demos.all_observations(), demos.all_actions()
    low, high = demos.action_space.low, demos.action_space.high
    actions = rng.uniform(low, high, size=expert.shape)
    return float(np.mean([kernel(o, a, e) for o, a, e in zip(observations, actions, expert, strict=True)]))

if __name__ == "__main__":
    main()
