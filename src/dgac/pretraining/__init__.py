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
from dgac.pretraining.presets import (
    ALGORITHM_PRESETS,
    OFF_POLICY,
    ON_POLICY,
    A2CHyperparams,
    Hyperparams,
    OffPolicyHyperparams,
    OnPolicyHyperparams,
    PPOHyperparams,
    SACHyperparams,
    TD3Hyperparams,
    TRPOHyperparams,
    default_preset,
    get_preset,
)
from dgac.pretraining.settings import ActorPretrainSettings, CriticPretrainSettings, PretrainSettings

__all__ = [
    "ALGORITHM_PRESETS",
    "OFF_POLICY",
    "ON_POLICY",
    "PRETRAINERS",
    "A2CHyperparams",
    "Hyperparams",
    "OffPolicyHyperparams",
    "OnPolicyHyperparams",
    "Pretrainer",
    "SACHyperparams",
    "TD3Hyperparams",
    "TRPOHyperparams",
    "default_preset",
    "get_pretrainer",
    "ActorPretrainSettings",
    "CriticPretrainSettings",
    "PPOHyperparams",
    "PretrainSettings",
    "PretrainedNets",
    "actor_learner_hyperparams",
    "build_policy",
    "get_preset",
    "policy_kwargs_for",
    "pretrain",
]
