"""Target algorithms, the base the rest builds on: each one's hyperparameters and presets, its policies, building a model, loading pre-trained weights into it, and reading model files."""

from __future__ import annotations

from dgac.algorithms.base import (
    ADAPTERS,
    AlgorithmAdapter,
    PretrainedWeights,
    get_adapter,
    merge_state_dicts,
    register_adapter,
)
from dgac.algorithms.off_policy import OffPolicyAdapter
from dgac.algorithms.on_policy import OnPolicyAdapter
from dgac.algorithms.presets import (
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

__all__ = [
    "ADAPTERS",
    "ALGORITHM_PRESETS",
    "OFF_POLICY",
    "ON_POLICY",
    "A2CHyperparams",
    "AlgorithmAdapter",
    "Hyperparams",
    "OffPolicyAdapter",
    "OffPolicyHyperparams",
    "OnPolicyAdapter",
    "OnPolicyHyperparams",
    "PPOHyperparams",
    "PretrainedWeights",
    "SACHyperparams",
    "TD3Hyperparams",
    "TRPOHyperparams",
    "default_preset",
    "get_adapter",
    "get_preset",
    "merge_state_dicts",
    "register_adapter",
]
