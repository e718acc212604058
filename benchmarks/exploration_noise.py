"""What a taught policy returns while it explores: its mean action plus Gaussian noise of several stds.

Usage (the figures of docs/fine-tuning.md, "How far the exploring policy is from the taught one"):

    nice -n 5 .venv/bin/python benchmarks/exploration_noise.py --model RUN/init.zip --env Ant-v5 --seed 0

PPO learns from the policy it explores with: the mean action plus independent noise of
the policy's std at every step, clipped to the action bounds (SB3's rollouts). This
plays the model's deterministic action with such noise added, for each std of
``--stds`` and the model's own (``model``: exp of its log-std, per dimension), and
prints each one's mean episode return beside the deterministic policy's. With
``--correlations`` the noise is also drawn as an AR(1) process of that coefficient and
the same per-step std, the slower, state-independent kind of exploration (gSDE-like
noise held across steps). Episode ``i`` resets with seed ``--seed`` + 1,000,000 + ``i``,
the evaluation's reset seeds of a run of seed ``--seed``, so the deterministic row is the
run's step-0 evaluation. The noise draws are seeded by ``--noise-seed``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from dgac.algorithms.model_files import load_model
from dgac.errors import DgacError
from dgac.experiments.runs.evaluation import make_env
from dgac.experiments.runs.training import EVAL_SEED_OFFSET


def model_std(model: object) -> np.ndarray | None:
    """The per-dimension std an SB3 actor-critic policy explores with; None for a policy without a log-std."""
    log_std = getattr(getattr(model, "policy", None), "log_std", None)
    if not isinstance(log_std, torch.Tensor):
        return None
    return np.exp(log_std.detach().double().numpy())


def play(model: object, env_id: str, *, std: np.ndarray | float, correlation: float, episodes: int, seed: int,
         noise_seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``episodes`` episodes of the mean action plus noise of ``std``; their returns and lengths."""
    env = make_env(env_id)
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(noise_seed)
    keep = np.sqrt(1.0 - correlation**2)
    returns, lengths = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + EVAL_SEED_OFFSET + i)
        noise = rng.normal(0.0, 1.0, low.shape) * std
        total, steps, done = 0.0, 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)  # type: ignore[attr-defined]
            obs, reward, terminated, truncated, _ = env.step(np.clip(action + noise, low, high))
            total += float(reward)
            steps += 1
            done = terminated or truncated
            # AR(1) with stationary std ``std``; correlation 0 is a fresh draw at every step.
            noise = correlation * noise + keep * rng.normal(0.0, 1.0, low.shape) * std
        returns.append(total)
        lengths.append(steps)
    env.close()
    return np.asarray(returns), np.asarray(lengths)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", type=Path, required=True, help="a model zip (an init.zip of dgac bench, a pretrained.zip)")
    parser.add_argument("--env", required=True)
    parser.add_argument("--stds", nargs="+", default=["0.05", "0.1", "0.2", "0.3", "model"],
                        help="noise stds in the env's action units, or 'model' for the policy's own")
    parser.add_argument("--correlations", nargs="+", type=float, default=[0.0], help="AR(1) coefficients in [0, 1)")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0, help="the run's seed: resets at its evaluation's seeds")
    parser.add_argument("--noise-seed", type=int, default=0)
    parser.add_argument("--trust-model-file", action="store_true", help="load the zip with SB3's own loader (pickles)")
    args = parser.parse_args(argv)
    if args.episodes < 1 or any(not 0.0 <= c < 1.0 for c in args.correlations):
        parser.error("--episodes must be positive and --correlations in [0, 1)")
    torch.set_num_threads(1)
    try:
        model = load_model(args.model, trust=args.trust_model_file)
        own = model_std(model)
        stds: list[tuple[str, np.ndarray | float]] = []
        for text in args.stds:
            if text == "model":
                if own is None:
                    raise DgacError(f"{args.model} has no log-std to explore with; drop 'model' from --stds")
                label = f"model ({own.min():.3g}-{own.max():.3g})" if own.min() != own.max() else f"model ({own.min():.3g})"
                stds.append((label, own))
            else:
                stds.append((text, float(text)))
        kwargs = {"episodes": args.episodes, "seed": args.seed, "noise_seed": args.noise_seed}
        base, base_len = play(model, args.env, std=0.0, correlation=0.0, **kwargs)
    except DgacError as exc:
        print(f"exploration_noise: error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.env}, {args.model}, {args.episodes} episodes from reset seed {args.seed + EVAL_SEED_OFFSET}\n")
    print("| noise | std | return | share of deterministic | episode length |")
    print("|---|---|---:|---:|---:|")
    print(f"| none (deterministic) | 0 | {base.mean():.1f} ± {base.std():.1f} | 1.00 | {base_len.mean():.0f} |")
    for correlation in args.correlations:
        kind = "independent" if correlation == 0 else f"AR(1), {correlation:g}"
        for label, std in stds:
            returns, lengths = play(model, args.env, std=std, correlation=correlation, **kwargs)
            share = returns.mean() / base.mean() if base.mean() > 0 else float("nan")
            print(f"| {kind} | {label} | {returns.mean():.1f} ± {returns.std():.1f} | {share:.2f} | {lengths.mean():.0f} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
