"""Fixtures of the report's tests: hand-made result files with known curves."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from dgac.experiments.bench.results import RESULT_SCHEMA, write_result

STEPS = [0, 10, 20, 30]


def make_result(
    env: str, method: str, seed: int, returns: list[float], *, algo: str = "ppo", actor_epochs: int = 50, k_v: int = 20,
    preset: str | None = "paper", learner: str | None = None,
) -> dict[str, Any]:
    config: dict[str, Any] = {
        "env_id": env, "method": method, "algo": algo, "seed": seed,
        "train": {"env_id": env, "steps": STEPS[-1], "seed": seed, "algo": algo, "preset": preset,
                  "eval_every": 10, "eval_episodes": 5},
    }  # fmt: skip
    if method != "scratch":
        config["demos"] = {"path": "d", "sha256": "0", "episodes": 20, "transitions": 1, "expert_mean_return": 200.0}
    if method in ("dgac", "paper"):
        config["pretrain"] = {"actor": {"epochs": actor_epochs, "learner": learner}, "critic": {"epochs": k_v}}
    return {
        "schema": RESULT_SCHEMA,
        "name": f"{algo}-{method}-seed{seed}",
        "config": config,
        "eval": {"timesteps": STEPS, "eval_mean_return": returns, "eval_std_return": [0.0] * 4,
                 "eval_episodes": [5] * 4, "wall_time_s": [1.0, 2.0, 3.0, 4.0], "eval_success_rate": [0.0] * 4},
        "train_episodes": {"end_step": [30], "return": [1.0], "length": [30]},
        "wall_time_s": 4.0, "env_steps": 30, "env_steps_per_s": 7.5,
        "pretrain_time_s": None if method == "scratch" else 2.0, "pretrain": {}, "versions": {},
    }  # fmt: skip


@pytest.fixture
def results(tmp_path: Path) -> Path:
    root = tmp_path / "benchmarks" / "results" / "grid"
    curves = {
        # PPO's mean curve [0, 10, 50, 100] (maximum 100); dgac's [60, 80, 90, 100]; bc's [0, 0, 40, 90].
        "scratch": ([0, 0, 40, 90], [0, 20, 60, 110]),
        "dgac": ([50, 70, 90, 100], [70, 90, 90, 100]),
        "bc": ([0, 0, 30, 80], [0, 0, 50, 100]),
    }
    for method, per_seed in curves.items():
        for seed, returns in enumerate(per_seed):
            write_result(root / "Hopper-v5" / f"ppo-{method}-seed{seed}.json", make_result("Hopper-v5", method, seed, list(map(float, returns))))
    (root / "notes.json").write_text('{"not": "a result"}\n')
    return root
