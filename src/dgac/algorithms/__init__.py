"""Target algorithms: build a model, load pre-trained weights into it."""

from __future__ import annotations

from dgac.algorithms.base import ADAPTERS, AlgorithmAdapter, get_adapter, merge_state_dicts, register_adapter
from dgac.algorithms.off_policy import OffPolicyAdapter, SACAdapter, TD3Adapter
from dgac.algorithms.on_policy import A2CAdapter, OnPolicyAdapter, PPOAdapter, TRPOAdapter

__all__ = [
    "ADAPTERS",
    "A2CAdapter",
    "AlgorithmAdapter",
    "OffPolicyAdapter",
    "OnPolicyAdapter",
    "PPOAdapter",
    "SACAdapter",
    "TD3Adapter",
    "TRPOAdapter",
    "get_adapter",
    "merge_state_dicts",
    "register_adapter",
]
