"""Time and imitation quality of dgac's SAC / TD3 pre-training on the shipped Hopper demonstrations.

Runs :func:`dgac.pretraining.pretrain` with the default settings for one
algorithm and prints, as one JSON line: the actor phase's wall time, the action
MSE of the deterministic actor on the demonstration states against the expert's
actions, the critic phase's wall time and MSE (wall and CPU seconds of each phase), and the return of the transferred
model before any Hopper step (5 evaluation episodes).

    OMP_NUM_THREADS=1 python benchmarks/off_policy_pretrain.py --algo sac
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np
import torch

from dgac.algorithms import get_adapter
from dgac.experiments.evaluation import evaluate, make_env
from dgac.experiments.teach import load_for_env
from dgac.experiments.training import EVAL_SEED_OFFSET
from dgac.pretraining import PretrainSettings, pipeline


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--algo", default="sac")
    parser.add_argument("--env", default="Hopper-v5")
    parser.add_argument("--demos", default="data/demos/Hopper-v5/dataset")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--critic-epochs", type=int, default=None, help="K_v (default: the settings' default)")
    parser.add_argument("--preset", default=None, help="the algorithm's preset (default: its default, sb3)")
    parser.add_argument("--sigma", type=float, default=None, help="E_pi's kernel width, off_policy_sigma (default: the settings' default)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    demos = load_for_env(args.demos, args.env)
    settings = PretrainSettings(algo=args.algo, seed=args.seed, **({"preset": args.preset} if args.preset else {}))
    if args.critic_epochs is not None:
        # The returns measured depend only on the actor; a shorter critic phase saves time.
        settings = replace(settings, critic=replace(settings.critic, epochs=args.critic_epochs))
    if args.sigma is not None:
        settings = replace(settings, actor=replace(settings.actor, off_policy_sigma=args.sigma))
    times: dict[str, float] = {}
    # Time each phase by wrapping the pre-trainer's two steps.
    pretrainer_cls = pipeline.PRETRAINERS[pipeline.get_preset(settings.preset, settings.algo).family]
    train_actor, train_critic = pretrainer_cls.train_actor, pretrainer_cls.train_critic

    def timed(name, fn):
        def run(*a, **k):
            start, cpu = time.perf_counter(), time.process_time()
            out = fn(*a, **k)
            times[name] = time.perf_counter() - start
            # CPU time too: the machine is shared, so wall time overstates the cost.
            times[name.replace("_s", "_cpu_s")] = time.process_time() - cpu
            return out

        return run

    pretrainer_cls.train_actor = timed("actor_s", train_actor)  # type: ignore[method-assign]
    pretrainer_cls.train_critic = timed("critic_s", train_critic)  # type: ignore[method-assign]
    nets = pipeline.pretrain(demos, settings)
    obs = torch.as_tensor(demos.all_observations(), dtype=torch.float32)
    with torch.no_grad():
        scaled = nets.actor(obs, deterministic=True).numpy()
    actions = nets.actor.unscale_action(scaled)
    mse = float(np.mean((actions - demos.all_actions()) ** 2))
    adapter = get_adapter(args.algo)
    model = adapter.build(make_env(args.env), nets.hyperparams, nets.policy_kwargs, seed=args.seed)
    adapter.transfer(model, nets)
    result = evaluate(model, make_env(args.env), episodes=5, seed=args.seed + EVAL_SEED_OFFSET)
    print(json.dumps({
        "algo": args.algo, "env": args.env, "preset": settings.preset, "sigma": settings.actor.resolved_off_policy_sigma(), "seed": args.seed, **{k: round(v, 1) for k, v in times.items()},
        "action_mse": round(mse, 4), "critic_mse": [round(x, 1) for x in nets.critic_losses[-1]],
        "initial_return": round(result.mean, 1), "initial_return_std": round(result.std, 1),
        "expert_return": demos.metadata.get("expert_mean_return"),
    }))


if __name__ == "__main__":
    main()
