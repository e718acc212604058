"""Pre-training pi' in E_pi and v' in E_v (Algorithm 1)."""

from __future__ import annotations

from dgac.pretraining.pipeline import PretrainedNets, build_policy, policy_kwargs_for, pretrain
from dgac.pretraining.presets import PRESETS, PPOHyperparams, get_preset
from dgac.pretraining.settings import ActorPretrainSettings, CriticPretrainSettings, PretrainSettings

__all__ = [
    "PRESETS",
    "ActorPretrainSettings",
    "CriticPretrainSettings",
    "PPOHyperparams",
    "PretrainSettings",
    "PretrainedNets",
    "build_policy",
    "get_preset",
    "policy_kwargs_for",
    "pretrain",
]
