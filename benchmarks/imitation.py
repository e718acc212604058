"""Shared by the actor-phase benchmarks: how closely a policy in training imitates the expert, CSV I/O, and
the ``mean ± std`` cells of their reports.

Imported by ``actor_phase.py``, ``actor_learners.py``, ``initial_std.py`` and ``first_updates.py`` (run from
the repository root, so this folder is on ``sys.path``).
"""

from __future__ import annotations

import csv
import time
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

import dgac
from dgac.algorithms import OnPolicyHyperparams
from dgac.data import Demonstrations
from dgac.io import atomic_path
from dgac.pretraining import ActorPretrainSettings, action_mse, get_pretrainer, policy_kwargs_for


def actor_phase_curve(demos: Demonstrations, env_id: str, settings: ActorPretrainSettings,
                      hyperparams: OnPolicyHyperparams, *, seed: int, every: int) -> list[dict]:
    """Build the actor phase's E_pi learner (``hyperparams``' algorithm itself, observations not normalised) and
    record its :func:`imitation_curve`."""
    kwargs = policy_kwargs_for(demos, hyperparams, normalize_observations=False)
    # learner "target": the algorithm of ``hyperparams`` learns in E_pi, A2C and TRPO included.
    settings = replace(settings, learner="target")
    model = get_pretrainer(hyperparams.family).build_actor_model(
        demos, settings, hyperparams, kwargs, seed=seed, tensorboard_log=None
    )
    return imitation_curve(model, demos, env_id, seed=seed, epochs=settings.epochs, every=every,
                           steps_per_epoch=settings.steps_per_epoch)


def imitation_curve(model, demos: Demonstrations, env_id: str, *, seed: int, epochs: int, every: int,
                    steps_per_epoch: int) -> list[dict]:
    """Train ``model`` for ``epochs`` epochs; every ``every`` epochs record one row of imitation figures.

    Each row: ``epoch``, ``action_mse`` (the policy's clipped mean action against the
    expert's on every demonstration state), ``policy_std`` (mean over states and
    dimensions), ``return`` (deterministic, 3 episodes of ``env_id``) and
    ``seconds`` since the start.
    """
    obs = torch.as_tensor(demos.all_observations(), dtype=torch.float32)
    rows, started = [], time.perf_counter()
    for done in range(every, epochs + 1, every):
        model.learn(every * steps_per_epoch, reset_num_timesteps=False)
        with torch.no_grad():
            std = float(model.policy.get_distribution(obs).distribution.stddev.mean())
        ret = dgac.evaluate(model, env_id, episodes=3, seed=1_000_000 + seed).mean
        rows.append({"epoch": done, "action_mse": action_mse(model.policy, demos), "policy_std": std, "return": ret,
                     "seconds": time.perf_counter() - started})
        print(rows[-1], flush=True)
    return rows


def start(args, name: str, text_fields: Iterable[str] = ()) -> tuple[Path, Path, list[dict], Demonstrations]:
    """One thread; the output folder (``--out`` or benchmarks/results/NAME-ENV), its results CSV, its rows, the demos."""
    torch.set_num_threads(1)
    out = Path(args.out or f"benchmarks/results/{name}-{args.env}")
    out.mkdir(parents=True, exist_ok=True)
    raw = out / "results.csv"
    return out, raw, read_rows(raw, text_fields), dgac.load_demonstrations(args.demos)


def read_rows(path: Path, text_fields: Iterable[str] = ()) -> list[dict]:
    """Rows of a results CSV (numbers as floats but for ``text_fields``); none if it does not exist."""
    if not path.exists():
        return []
    text = set(text_fields)
    with path.open() as handle:
        return [{k: (v if k in text else float(v)) for k, v in r.items()} for r in csv.DictReader(handle)]


def write_rows(path: Path, rows: list[dict], fields: Iterable[str]) -> None:
    """Write a results CSV atomically (temp file, then rename)."""
    with atomic_path(path) as tmp, tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(fields), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)


def mean_std(values: Iterable[float], digits: int) -> str:
    """``mean ± std`` of ``values`` (population std, as ``np.std``) to ``digits`` decimals."""
    arr = np.asarray(list(values), dtype=float)
    return f"{arr.mean():.{digits}f} ± {arr.std():.{digits}f}"
