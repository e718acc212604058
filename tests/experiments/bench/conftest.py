"""Fixtures of the benchmark grid's tests: a tiny grid on Pendulum-v1 and its demonstrations."""

from __future__ import annotations

from pathlib import Path

import pytest

from dgac.data import Demonstrations, save_demonstrations
from dgac.experiments.bench.grid import BenchSettings
from dgac.pretraining import ActorPretrainSettings, CriticPretrainSettings, PretrainSettings
from dgac.pretraining.bc import BCSettings

TINY_PRETRAIN = PretrainSettings(
    method="paper",
    actor=ActorPretrainSettings(epochs=1, steps_per_epoch=256, n_envs=2),
    critic=CriticPretrainSettings(epochs=1, steps_per_epoch=256, iterations=2),
)


def make_settings(**kwargs: object) -> BenchSettings:
    base: dict[str, object] = {
        "envs": ("Pendulum-v1",),
        "methods": ("scratch",),
        "seeds": (0,),
        "steps": 512,
        "eval_every": 256,
        "eval_episodes": 1,
        "preset": "sb3",
        "pretrain": TINY_PRETRAIN,
        "bc": BCSettings(epochs=2),
    }
    base.update(kwargs)
    return BenchSettings(**base)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def demos_root(tmp_path_factory: pytest.TempPathFactory, pendulum_demos: Demonstrations) -> Path:
    root = tmp_path_factory.mktemp("demos")
    save_demonstrations(pendulum_demos, root / "Pendulum-v1" / "dataset")
    return root
