"""How far fine-tuning's first steps move a pre-trained actor, by preset.

Loads one ``dgac pretrain --algo ALGO`` model into ALGO under each ``--presets``
entry (as ``dgac train --init`` does) and records, every ``--every`` env steps of
fine-tuning: the mean absolute change of the actor's weights since the start, the
deterministic actor's action MSE against the expert's on every demonstration
state, the deterministic return (3 episodes) and, for SAC, the entropy
coefficient.

Why: on Hopper-v5 A2C's fine-tuning lost the pre-trained gait within 10,000 steps
(benchmarks/REPORT.md, "Per algorithm"). A2C's ``paper`` preset takes PPO's
rollout of 4,000 steps, so a 400,000-step run has only 100 updates, and PyTorch's
RMSprop starts its square average at zero without bias correction: its first
step is about 10 x the learning rate on every weight whatever the gradient's
size. Adam corrects that bias. SAC's entropy coefficient starts at 1, which might
likewise pull a pre-trained actor back towards a wide policy (measured: it is not
the cause; the README's "What the benchmark found, per algorithm" has the findings).

Run from the repository root (one thread), e.g.::

    dgac pretrain --demos data/demos/Hopper-v5/dataset --env Hopper-v5 --algo a2c --seed 0 --out /tmp/a2c/pre0.zip
    OMP_NUM_THREADS=1 PYTHONPATH=src python benchmarks/first_updates.py --demos data/demos/Hopper-v5/dataset \
        --env Hopper-v5 --algo a2c --init /tmp/a2c/pre0.zip --seed 0 --every 4000 --checks 10 \
        --presets paper paper:use_rms_prop=false

Rows are appended to ``benchmarks/results/first-updates-ALGO-ENV/results.csv`` (one
per preset, seed and check; a (preset, seed) already there is skipped) and
``REPORT.md`` beside it is rewritten from all rows.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from imitation import mean_std, start, write_rows
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor

import dgac
from dgac.algorithms import get_adapter
from dgac.experiments.bench.results import git_state
from dgac.experiments.runs.training import EVAL_SEED_OFFSET, build_model
from dgac.pretraining import action_mse, action_scale, deterministic_action
from dgac.pretraining.bc import squashed_log_std_head

FIELDS = ["preset", "seed", "check", "timesteps", "weight_change", "action_mse", "ent_coef", "return", "commit"]
TEXT_FIELDS = ["preset", "commit"]


def actor_parameters(model: BaseAlgorithm) -> list[torch.Tensor]:
    """The actor's weights: SAC's / TD3's actor, or an ActorCriticPolicy without its value net."""
    actor = getattr(model.policy, "actor", None)
    if actor is not None:
        return list(actor.parameters())
    value = {id(p) for p in model.policy.value_net.parameters()}
    value |= {id(p) for p in model.policy.mlp_extractor.value_net.parameters()}
    return [p for p in model.policy.parameters() if id(p) not in value]


def set_actor_trainable(model: BaseAlgorithm, trainable: bool) -> None:
    """Let the optimizer move the actor's weights, or not."""
    for parameter in actor_parameters(model):
        parameter.requires_grad_(trainable)


class DemoCloningCallback(BaseCallback):
    """A candidate remedy, not dgac's method: one behaviour-cloning step on the actor after each env step.

    The step is on a batch of demonstration states, the MSE of the deterministic
    actor's scaled action against the expert's, with an Adam of its own (so that
    its step size does not depend on the scale of the algorithm's actor loss, and
    the algorithm's optimizer state is left alone). Off-policy algorithms only.
    """

    def __init__(self, demos, *, learning_rate: float, batch_size: int, seed: int, steps: int = 1,
                 decay_steps: int = 0) -> None:
        super().__init__()
        self.demos, self.learning_rate, self.batch_size, self.steps = demos, learning_rate, batch_size, steps
        self.decay_steps = decay_steps
        self.generator = np.random.default_rng(seed)

    def _on_training_start(self) -> None:
        policy = self.model.policy
        self.observations = torch.as_tensor(self.demos.all_observations(), dtype=torch.float32)
        self.actions = torch.as_tensor(self.demos.all_actions(), dtype=torch.float32)
        self.scale = torch.as_tensor(action_scale(policy), dtype=torch.float32)
        if not hasattr(self, "optimizer"):
            self.optimizer = torch.optim.Adam(policy.actor.parameters(), lr=self.learning_rate)

    def _on_step(self) -> bool:
        policy = self.model.policy
        if self.decay_steps:
            # Linear decay of the cloning's learning rate to 0 over --bc-decay-steps env steps.
            fraction = max(0.0, 1.0 - self.num_timesteps / self.decay_steps)
            for group in self.optimizer.param_groups:
                group["lr"] = self.learning_rate * fraction
            if fraction == 0.0:
                return True
        for _ in range(self.steps):
            idx = torch.as_tensor(self.generator.integers(0, len(self.observations), self.batch_size))
            # dgac's cloning loss (the squashed action's error on the [-1, 1] scale).
            error = (deterministic_action(policy, self.observations[idx]) - self.actions[idx]) * self.scale
            loss = torch.mean(error**2)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
        return True


def anchored(preset: str, alpha: float) -> str:
    """``preset`` with dgac's TD3 actor anchor (``actor_anchor_alpha``) added, for ``--anchor-alpha``."""
    return preset + ("," if ":" in preset else ":") + f"actor_anchor_alpha={alpha!r}"


def set_sac_log_std(model: BaseAlgorithm, log_std: float) -> None:
    """SAC: the actor's log-std head set to ``log_std`` on every state (weights 0), before any update."""
    head = squashed_log_std_head(model.policy)
    if head is None:
        raise SystemExit(f"--initial-log-std needs SAC's state-dependent log-std head, which {type(model).__name__} lacks")
    with torch.no_grad():
        head.weight.zero_()
        head.bias.fill_(log_std)


def entropy_coefficient(model: BaseAlgorithm) -> float:
    """SAC's current entropy coefficient (learned or fixed); NaN for other algorithms."""
    log_coef = getattr(model, "log_ent_coef", None)
    if log_coef is not None:
        return float(torch.exp(log_coef.detach()))
    coef = getattr(model, "ent_coef_tensor", None)
    return float(coef) if coef is not None else float("nan")


def code_commit() -> str:
    """The commit the process runs (with ``+modified`` where dgac's source differs from it), or ``unknown``."""
    state = git_state()
    return "unknown" if state is None else state["commit"][:7] + ("+modified" if state["modified"] else "")


def preset_curve(preset: str, args, demos) -> list[dict]:
    """Rows for one preset: check 0 (the pre-trained actor as loaded), then one every ``args.every`` steps."""
    # The rows keep the preset's name as given; --anchor-alpha is reported in the setup.
    train_preset = anchored(preset, args.anchor_alpha) if args.anchor_alpha > 0 else preset
    settings = dgac.TrainSettings(env_id=args.env, algo=args.algo, preset=train_preset, seed=args.seed, steps=1)
    env = Monitor(gym.make(args.env))
    model = build_model(settings, env, init=args.init, tensorboard_log=None)
    if args.replay_demos:
        get_adapter(args.algo).seed_replay_buffer(model, demos)
    if args.initial_log_std is not None:
        set_sac_log_std(model, args.initial_log_std)
    start_weights = [p.detach().clone() for p in actor_parameters(model)]
    rows, commit = [], code_commit()
    # --freeze-actor-steps: the actor gets no gradient until then (the critic and,
    # for SAC, the entropy coefficient still learn); checked between chunks of --every.
    set_actor_trainable(model, args.freeze_actor_steps <= 0)
    cloning = (DemoCloningCallback(demos, learning_rate=args.bc_learning_rate, batch_size=256, seed=args.seed,
                                   steps=args.bc_steps, decay_steps=args.bc_decay_steps)
               if args.bc_learning_rate > 0 else None)
    for check in range(args.checks + 1):
        if check:
            set_actor_trainable(model, model.num_timesteps >= args.freeze_actor_steps)
            model.learn(args.every, reset_num_timesteps=False, callback=cloning)
        with torch.no_grad():
            change = torch.cat([(p - p0).abs().flatten() for p, p0 in zip(actor_parameters(model), start_weights, strict=True)])
        mse = action_mse(model.policy, demos)
        ret = dgac.evaluate(model, args.env, episodes=3, seed=EVAL_SEED_OFFSET + args.seed).mean
        rows.append({"preset": preset, "seed": args.seed, "check": check, "timesteps": model.num_timesteps,
                     "weight_change": float(change.mean()), "action_mse": mse,
                     "ent_coef": entropy_coefficient(model), "return": ret, "commit": commit})
        print(rows[-1], flush=True)
    env.close()
    return rows


def setup_sentences(args: argparse.Namespace) -> str:
    """What the runs of ``args`` did beyond loading the model and fine-tuning, for the report."""
    text = ""
    if args.replay_demos:
        text += " The replay buffer starts with the demonstrations (`--replay-demos`)."
    if args.initial_log_std is not None:
        text += (f" SAC's log-std head is set to {args.initial_log_std:g} on every state (std "
                 f"{np.exp(args.initial_log_std):.3g} before the tanh) first (`--initial-log-std`).")
    if args.freeze_actor_steps > 0:
        text += f" The actor is frozen for the first {args.freeze_actor_steps:,} steps (`--freeze-actor-steps`)."
    if args.anchor_alpha > 0:
        text += (" TD3's actor loss is anchored to a frozen copy of the starting actor as TD3+BC anchors it, "
                 f"-Q1 + (mean|Q1| / {args.anchor_alpha:g}) mean((a - prior(s))^2) on replay states (`--anchor-alpha`).")
    if args.bc_learning_rate > 0:
        steps = "one behaviour-cloning step" if args.bc_steps == 1 else f"{args.bc_steps} behaviour-cloning steps"
        flags = "`--bc-learning-rate`" + (f", `--bc-steps {args.bc_steps}`" if args.bc_steps > 1 else "")
        text += (f" After each env step the actor takes {steps} on 256 demonstration states "
                 f"(Adam of its own, lr {args.bc_learning_rate:g}; {flags}).")
        if args.bc_decay_steps:
            text += (f" The cloning's learning rate falls linearly to 0 over the first {args.bc_decay_steps:,} "
                     "steps (`--bc-decay-steps`).")
    return text


def write_report(out: Path, rows: list[dict], args: argparse.Namespace) -> None:
    """Per preset and check: mean ± population std over seeds of each figure."""
    algo = args.algo
    with_coef = any(not np.isnan(r["ent_coef"]) for r in rows)
    lines = [
        f"# Fine-tuning's first steps on a pre-trained {algo} actor, by preset ({args.env})",
        "",
        "Generated by `benchmarks/first_updates.py` from `results.csv`. Each seed loads its own "
        f"`dgac pretrain --algo {algo}` model ({args.made_with}) into {algo} under each preset, as "
        "`dgac train --init` does; weight change is the mean absolute change of the actor's weights "
        "since the start; action MSE is the deterministic actor's against the expert's on every "
        "demonstration state; return is deterministic, 3 episodes. Mean ± std over seeds."
        + setup_sentences(args),
        "",
        "| preset | steps | seeds | actor weight change | action MSE |" + (" entropy coef. |" if with_coef else "")
        + " return |",
        "|---|---:|---:|---:|---:|" + ("---:|" if with_coef else "") + "---:|",
    ]
    for preset in dict.fromkeys(r["preset"] for r in rows):
        mine = [r for r in rows if r["preset"] == preset]
        for check in sorted({int(r["check"]) for r in mine}):
            at = [r for r in mine if int(r["check"]) == check]
            change, mse, ret = (mean_std((r[key] for r in at), digits)
                                for key, digits in (("weight_change", 5), ("action_mse", 4), ("return", 1)))
            coef = f" {mean_std((r['ent_coef'] for r in at), 3)} |" if with_coef else ""
            lines.append(f"| `{preset}` | {int(at[0]['timesteps']):,} | {len(at)} | {change} | {mse} |{coef} {ret} |")
    commits = sorted({r.get("commit") or "none recorded" for r in rows})
    lines += ["", f"Code: {', '.join(commits)} (each row of `results.csv` records the commit it ran at; where it "
              "records none, the folder's README names it)."]
    # Made from results.csv alone: an interrupted write is remade by the next run.
    (out / "REPORT.md").write_text("\n".join(lines) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--demos", required=True)
    parser.add_argument("--env", required=True)
    parser.add_argument("--algo", required=True)
    parser.add_argument("--init", required=True, help="model zip from dgac pretrain --algo ALGO")
    parser.add_argument("--presets", nargs="+", required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every", type=int, required=True, help="env steps of fine-tuning between checks")
    parser.add_argument("--checks", type=int, default=10)
    parser.add_argument("--replay-demos", action="store_true",
                        help="add the demonstrations to the replay buffer first (sac, td3), as dgac train --replay-demos")
    parser.add_argument("--freeze-actor-steps", type=int, default=0,
                        help="no actor updates for this many steps (a multiple of --every) while the critic learns")
    parser.add_argument("--bc-learning-rate", type=float, default=0.0,
                        help="after each env step, one behaviour-cloning step on the actor at this rate (off-policy; 0: none)")
    parser.add_argument("--bc-steps", type=int, default=1,
                        help="behaviour-cloning steps after each env step with --bc-learning-rate")
    parser.add_argument("--anchor-alpha", type=float, default=0.0,
                        help="td3: anchor the actor loss to the starting actor, TD3+BC's way, with this alpha "
                             "(dgac's preset field actor_anchor_alpha; 0: none)")
    parser.add_argument("--bc-decay-steps", type=int, default=0,
                        help="the cloning's learning rate falls linearly to 0 over this many env steps (0: constant)")
    parser.add_argument("--made-with", default="default settings",
                        help="how the --init models were pre-trained, for the report (e.g. '--critic-epochs 0')")
    parser.add_argument("--initial-log-std", type=float, default=None,
                        help="sac: set the actor's log-std head to this value on every state before fine-tuning")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    out, raw, rows, demos = start(args, f"first-updates-{args.algo}", text_fields=TEXT_FIELDS)
    for preset in args.presets:
        if any(r["preset"] == preset and int(r["seed"]) == args.seed for r in rows):
            continue
        rows += preset_curve(preset, args, demos)
        write_rows(raw, rows, FIELDS)
    write_report(out, rows, args)


if __name__ == "__main__":
    main()
