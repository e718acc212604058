"""dgac: Demonstration-Guided Actor-Critic.

Pre-trains an actor-critic agent's policy and value networks in two demonstration
environments built from a few expert episodes (the paper's E_pi and E_v), then
fine-tunes the agent in the target environment with an ordinary SB3 algorithm.

The notebook API, at the top level (docs/api.md)::

    import dgac

    demos = dgac.load_demonstrations("data/demos/Hopper-v5/dataset")
    model = dgac.pretrain(demos, "Hopper-v5", dgac.PretrainSettings())
    result = dgac.teach(demos, "Hopper-v5", "runs/teach", steps=20_000)

Its names are imported on first use, so ``import dgac`` stays light. Packages, in
the one direction imports flow (docs/architecture.md):
``algorithms`` -> ``data`` -> ``envs`` -> ``pretraining`` -> ``finetuning`` -> ``experiments`` -> ``cli``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from dgac.errors import DgacError, DgacWarning

__version__ = "0.1.0"

if TYPE_CHECKING:
    from dgac.api import evaluate, load_demonstrations, pretrain, teach
    from dgac.data import Demonstrations, Episode
    from dgac.envs import DemoActorEnv, DemoCriticEnv
    from dgac.experiments.runs.evaluation import EvaluationResult
    from dgac.experiments.runs.teach import TeachResult, TeachSettings
    from dgac.experiments.runs.training import TrainSettings
    from dgac.pretraining import ActorPretrainSettings, CriticPretrainSettings, PretrainSettings
    from dgac.pretraining.bc import BCSettings

_LAZY = {
    "load_demonstrations": "dgac.api",
    "pretrain": "dgac.api",
    "teach": "dgac.api",
    "evaluate": "dgac.api",
    "Demonstrations": "dgac.data",
    "Episode": "dgac.data",
    "DemoActorEnv": "dgac.envs",
    "DemoCriticEnv": "dgac.envs",
    "PretrainSettings": "dgac.pretraining",
    "ActorPretrainSettings": "dgac.pretraining",
    "CriticPretrainSettings": "dgac.pretraining",
    "BCSettings": "dgac.pretraining.bc",
    "TrainSettings": "dgac.experiments.runs.training",
    "TeachSettings": "dgac.experiments.runs.teach",
    "TeachResult": "dgac.experiments.runs.teach",
    "EvaluationResult": "dgac.experiments.runs.evaluation",
}
"""Top-level name -> the module it lives in (imported when the name is first used)."""


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'dgac' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "ActorPretrainSettings",
    "BCSettings",
    "CriticPretrainSettings",
    "DemoActorEnv",
    "DemoCriticEnv",
    "Demonstrations",
    "DgacError",
    "DgacWarning",
    "Episode",
    "EvaluationResult",
    "PretrainSettings",
    "TeachResult",
    "TeachSettings",
    "TrainSettings",
    "__version__",
    "evaluate",
    "load_demonstrations",
    "pretrain",
    "teach",
]
