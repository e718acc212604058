"""Demonstration data: typed in-memory episodes, Minari storage, recording."""

from __future__ import annotations

from dgac.data.demonstrations import Demonstrations, Episode
from dgac.data.minari_io import load_demonstrations, save_demonstrations
from dgac.data.returns import discounted_returns_to_go

__all__ = [
    "Demonstrations",
    "Episode",
    "discounted_returns_to_go",
    "load_demonstrations",
    "save_demonstrations",
]
