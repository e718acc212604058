"""Pre-training pi' in E_pi and v' in E_v (Algorithm 1)."""

from __future__ import annotations

from dgac.pretraining.bc import BCSettings, action_scale, deterministic_action
from dgac.pretraining.clone import CloneReport, CloneSettings
from dgac.pretraining.metrics import action_mse
from dgac.pretraining.pipeline import (
    PRETRAINERS,
    PhaseCost,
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
    "BCSettings",
    "CloneReport",
    "CloneSettings",
    "CriticPretrainSettings",
    "PhaseCost",
    "PretrainSettings",
    "PretrainedNets",
    "Pretrainer",
    "action_mse",
    "action_scale",
    "actor_learner_hyperparams",
    "build_policy",
    "deterministic_action",
    "get_pretrainer",
    "policy_kwargs_for",
    "pretrain",
]
