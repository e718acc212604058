"""One development run of a pre-training variant: return before any target-env step (issue "Teach closely").

Usage (each row of docs/teach-closely.md's development table):

    nice -n 10 .venv/bin/python benchmarks/teach_closely_dev.py ENV VARIANT SEED [EPISODES] >> OUT.jsonl

Prints one JSON line: the mean return over EPISODES (default 10) deterministic episodes
reset with seeds SEED + 1,000,000 + i (those of benchmarks/teach_closely.py), the
pre-training time, and what the clone learner did. The critic phase is skipped: it
does not touch the actor, so the pre-trained actor (and this return) is the one
``dgac pretrain`` makes with the same settings. Variants: ``teach`` (the ``clone``
learner's defaults at the commit it runs from: the committed rows were made at earlier
defaults, docs/teach-closely.md's "Development runs"),
``bc`` (careful plain BC: 10,000 minibatches, no held-out choice), ``teach-spread``
(action scale ``spread``), ``teach-spread-noise`` (and observation noise 0.1), and
``-256`` forms on 256x256 ReLU networks (preset ``paper:net_arch=256x256,activation=relu``).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import replace

import torch

import dgac
from dgac.algorithms import get_preset
from dgac.experiments.runs.teach import pretrain_model
from dgac.pretraining import BCSettings, CloneSettings, CriticPretrainSettings, PretrainSettings

WIDE = "paper:net_arch=256x256,activation=relu"


def settings_for(variant: str, demos) -> PretrainSettings:  # noqa: ANN001
    base = variant.removesuffix("-256")
    crit = CriticPretrainSettings(epochs=0)
    clone = {
        "teach": CloneSettings(members=1),
        "bc": CloneSettings(members=1),
        "teach-spread": CloneSettings(action_scale="spread", members=1),
        "teach-spread-noise": CloneSettings(action_scale="spread", observation_noise=0.1, members=1),
    }[base]
    s = PretrainSettings(critic=crit, clone=clone)
    if base == "bc":
        s = replace(s, actor=replace(s.actor, epochs=BCSettings(steps=10_000, batch_size=256).passes(demos.num_transitions)))
    return s


def main() -> None:
    torch.set_num_threads(1)
    env_id, variant, seed = sys.argv[1], sys.argv[2], int(sys.argv[3])
    episodes = int(sys.argv[4]) if len(sys.argv) > 4 else 10
    demos = dgac.load_demonstrations(f"data/demos/{env_id}/dataset", env=env_id)
    settings = settings_for(variant, demos)
    preset = get_preset(WIDE if variant.endswith("-256") else None, "ppo")
    started = time.perf_counter()
    model, nets = pretrain_model(demos, env_id, settings, preset, seed=seed)
    seconds = time.perf_counter() - started
    result = dgac.evaluate(model, env_id, episodes=episodes, seed=seed + 1_000_000)
    report = nets.clone_report
    print(json.dumps({
        "env": env_id, "variant": variant, "seed": seed, "ret": result.mean, "success": result.success_rate,
        "time": seconds, "epochs": report.epochs, "steps": report.steps, "choice_steps": report.choice_steps,
        "final_loss": report.final_loss, "holdout": [round(x, 4) for x in report.holdout_losses[::10]],
    }), flush=True)


if __name__ == "__main__":
    main()
