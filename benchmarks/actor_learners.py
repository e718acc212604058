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
import dataclasses
import itertools
import shlex
import sys

import numpy as np
from imitation import actor_phase_curve, mean_std, start, write_rows

from dgac.algorithms import get_preset
from dgac.io import write_text
from dgac.pretraining import ActorPretrainSettings

# name -> (algorithm, rollout steps per copy of E_pi, preset fields replaced)
VARIANTS: dict[str, tuple[str, int, dict[str, float]]] = {
    "ppo, target KL 0.01 (Table A.1)": ("ppo", 500, {}),
    "ppo, 125 steps x 8 per update": ("ppo", 125, {}),
    "ppo, target KL 0.05 (the dgac default)": ("ppo", 500, {"target_kl": 0.05}),
    # Tests whether a collapsing std stalls the mean (PPO's clip and KL bound let it move
    # only a fraction of the std per update). On HalfCheetah-v5 it does not: the bonus
    # keeps the std up and the MSE barely moves (README, HalfCheetah findings).
    "ppo, target KL 0.05, entropy coefficient 0.01": ("ppo", 500, {"target_kl": 0.05, "ent_coef": 0.01}),
    "ppo, target KL 0.05, entropy coefficient 0.05": ("ppo", 500, {"target_kl": 0.05, "ent_coef": 0.05}),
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
    # The KL bound is the variant's preset's (pinned, so that a later default cannot change a variant).
    settings = ActorPretrainSettings(epochs=epochs, target_kl=None)
    rows = actor_phase_curve(demos, env_id, settings, hp, seed=seed, every=every)
    per_update = per_env * settings.n_envs
    return [{"variant": variant, "seed": seed, "updates": r["epoch"] * settings.steps_per_epoch // per_update, **r}
            for r in rows]


def _cells(group: list[dict]) -> str:
    """The action MSE, policy std and return cells of a table row, over the seeds in ``group``."""
    std = np.mean([r["policy_std"] for r in group])
    return (f"{mean_std((r['action_mse'] for r in group), 3)} | {std:.3f} | "
            f"{mean_std((r['return'] for r in group), 1)}")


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
    out, raw, rows, demos = start(args, "actor-learners", text_fields=("variant",))
    todo = [(v, s) for v, s in itertools.product(args.variants, args.seeds)
            if not any(r["variant"] == v and r["seed"] == s for r in rows)]
    # Rows accumulate over invocations, so the report lists every command that added some.
    commands_file = out / "commands.txt"
    commands = commands_file.read_text().splitlines() if commands_file.exists() else []
    command = "OMP_NUM_THREADS=1 PYTHONPATH=src python benchmarks/actor_learners.py " + shlex.join(sys.argv[1:])
    if todo and command not in commands:
        commands.append(command)
        write_text(commands_file, "\n".join(commands) + "\n")
    for variant, seed in todo:
        rows += run(demos, args.env, variant, seed, args.epochs, args.every)
        write_rows(raw, rows, FIELDS)
    last = max(int(r["epoch"]) for r in rows)
    lines = [
        f"# On-policy actor phase on {args.env}: PPO against A2C and TRPO as E_pi learners",
        "",
        "Generated by `benchmarks/actor_learners.py` from `results.csv` beside it, whose rows these commands added "
        "(`commands.txt`):",
        "",
        *(f"    {c}" for c in commands),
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
        sec = np.array([r["seconds"] for r in group])
        lines.append(f"| {variant} | {len(group)} | {int(group[0]['updates'])} | {_cells(group)} | {sec.mean():.0f} |")
    # The last epoch alone hides a return that peaks and falls while the MSE still drops
    # (HalfCheetah-v5: 457 after 25 epochs, -365 after 200), so every recorded epoch too.
    lines += ["", "By epoch:", "",
              "| learner and rollout | epoch | seeds | action MSE | policy std | return (3 episodes) |",
              "|---|---:|---:|---:|---:|---:|"]
    for variant in VARIANTS:
        for epoch in sorted({int(r["epoch"]) for r in rows if r["variant"] == variant}):
            group = [r for r in rows if r["variant"] == variant and int(r["epoch"]) == epoch]
            lines.append(f"| {variant} | {epoch} | {len(group)} | {_cells(group)} |")
    # Made from results.csv alone: an interrupted write is remade by the next run.
    (out / "REPORT.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
