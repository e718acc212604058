"""Pre-training pi' in E_pi and v' in E_v (Algorithm 1)."""

from __future__ import annotations

from dgac.pretraining.pipeline import (
    PRETRAINERS,
    PretrainedNets,
    Pretrainer,
    actor_learner_hyperparams,
    build_policy,
    get_pretrainer,
    policy_kwargs_for,
    pretrain,
)
from dgac.pretraining.settings import ActorPretrainSettings, CriticPretrainSettings, PretrainSettings

__all__ = [
    "PRETRAINERS",
    "ActorPretrainSettings",
    "CriticPretrainSettings",
    "PretrainSettings",
    "PretrainedNets",
    "Pretrainer",
    "actor_learner_hyperparams",
    "build_policy",
    "get_pretrainer",
    "policy_kwargs_for",
    "pretrain",
]
