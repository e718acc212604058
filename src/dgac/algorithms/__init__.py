"""Target algorithms: build a model, load pre-trained weights into it."""

from __future__ import annotations

from dgac.algorithms.base import ADAPTERS, AlgorithmAdapter, get_adapter, register_adapter
from dgac.algorithms.on_policy import PPOAdapter

__all__ = ["ADAPTERS", "AlgorithmAdapter", "PPOAdapter", "get_adapter", "register_adapter"]
