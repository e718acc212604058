"""Which algorithm should learn the on-policy actor in E_pi: PPO, or A2C / TRPO themselves?

Usage (the figures in benchmarks/results/actor-learners-<ENV>/REPORT.md and the
README's "Algorithms" section):

    OMP_NUM_THREADS=1 PYTHONPATH=src python benchmarks/actor_learners.py \
        --demos data/demos/Hopper-v5/dataset --env Hopper-v5 --seeds 0 --epochs 50 --every 10

Each variant runs the actor phase (``ActorPretrainSettings`` defaults: 8 copies
of E_pi, 4,000 steps per epoch, discount 0, Gaussian kernel 0.2) with one
learner and rollout length. Every ``--every`` epochs it records, on all
demonstration states, the mean squared error between the policy's clipped mean
action and the expert's, the policy's mean std, and the deterministic return
over 3 episodes of the target env. Raw rows go to ``results.csv`` (variants and
seeds already there are kept, not recomputed), the table to ``REPORT.md``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import itertools
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from dgac.data import load_demonstrations
from dgac.experiments.evaluation import evaluate
from dgac.pretraining import ActorPretrainSettings, get_preset, policy_kwargs_for
from dgac.pretraining.actor import build_actor_model

# name -> (algorithm, rollout steps per copy of E_pi, preset fields replaced)
VARIANTS: dict[str, tuple[str, int, dict[str, float]]] = {
    "ppo (default learner)": ("ppo", 500, {}),
    "a2c, 500 steps x 8 per update (paper rollout)": ("a2c", 500, {}),
    "a2c, 5 steps x 8 per update": ("a2c", 5, {}),
    "a2c, 5 steps x 8 per update, lr 1e-3": ("a2c", 5, {"learning_rate": 1e-3}),
    "trpo, 500 steps x 8 per update (paper rollout)": ("trpo", 500, {}),
    "trpo, 64 steps x 8 per update": ("trpo", 64, {}),
    "trpo, 64 steps x 8 per update, target KL 0.05": ("trpo", 64, {"target_kl": 0.05}),
}
FIELDS = ("variant", "seed", "epoch", "updates", "action_mse", "policy_std", "return", "seconds")


def run(demos, env_id: str, variant: str, seed: int, epochs: int, every: int) -> list[dict]:
    algo, per_env, changes = VARIANTS[variant]
    hp = dataclasses.replace(get_preset("paper", algo), n_steps=per_env, **changes)
    settings = ActorPretrainSettings(epochs=epochs)
    model = build_actor_model(demos, settings, hp, policy_kwargs_for(demos, hp, normalize_observations=False), seed=seed)
    obs = torch.as_tensor(demos.all_observations(), dtype=torch.float32)
    act = torch.as_tensor(demos.all_actions(), dtype=torch.float32)
    low, high = torch.as_tensor(demos.action_space.low), torch.as_tensor(demos.action_space.high)
    env = gym.make(env_id)
    rows, started = [], time.perf_counter()
    for done in range(every, epochs + 1, every):
        model.learn(every * settings.steps_per_epoch, reset_num_timesteps=False)
        with torch.no_grad():
            dist = model.policy.get_distribution(obs).distribution
            mse = float(((torch.clamp(dist.mean, low, high) - act) ** 2).mean())
            std = float(dist.stddev.mean())
        ret = evaluate(model, env, episodes=3, seed=1_000_000 + seed).mean
        updates = done * settings.steps_per_epoch // (per_env * settings.n_envs)
        rows.append(dict(variant=variant, seed=seed, epoch=done, updates=updates, action_mse=mse, policy_std=std,
                         **{"return": ret}, seconds=time.perf_counter() - started))
        print(rows[-1], flush=True)
    env.close()
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", required=True)
    parser.add_argument("--env", required=True)
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--epochs", type=int, default=50)
    parser.add_argument("--every", type=int, default=10)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    out = Path(args.out or f"benchmarks/results/actor-learners-{args.env}")
    out.mkdir(parents=True, exist_ok=True)
    raw = out / "results.csv"
    rows: list[dict] = []
    if raw.exists():
        with raw.open() as handle:
            rows = [{k: (v if k == "variant" else float(v)) for k, v in r.items()} for r in csv.DictReader(handle)]
    demos = load_demonstrations(args.demos)
    for variant, seed in itertools.product(args.variants, args.seeds):
        if any(r["variant"] == variant and r["seed"] == seed for r in rows):
            continue
        rows += run(demos, args.env, variant, seed, args.epochs, args.every)
        tmp = raw.with_suffix(".tmp")
        with tmp.open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=FIELDS, lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
        tmp.replace(raw)
    last = max(int(r["epoch"]) for r in rows)
    lines = [
        f"# On-policy actor phase on {args.env}: PPO against A2C and TRPO as E_pi learners",
        "",
        "Generated by `benchmarks/actor_learners.py` from `results.csv` beside it:",
        "",
        "    OMP_NUM_THREADS=1 PYTHONPATH=src python benchmarks/actor_learners.py " + " ".join(sys.argv[1:]),
        "",
        f"After {last} epochs of 4,000 E_pi steps (`paper` preset, 8 copies, discount 0); mean ± std over seeds; "
        f"expert return in the dataset {demos.metadata.get('expert_mean_return', float('nan')):.1f}.",
        "",
        "| learner and rollout | seeds | policy updates | action MSE | policy std | return (3 episodes) | seconds |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for variant in VARIANTS:
        group = [r for r in rows if r["variant"] == variant and int(r["epoch"]) == last]
        if not group:
            continue
        mse, std, ret, sec = (np.array([r[k] for r in group]) for k in ("action_mse", "policy_std", "return", "seconds"))
        lines.append(f"| {variant} | {len(group)} | {int(group[0]['updates'])} | {mse.mean():.3f} ± {mse.std():.3f} | "
                     f"{std.mean():.3f} | {ret.mean():.1f} ± {ret.std():.1f} | {sec.mean():.0f} |")
    (out / "REPORT.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
