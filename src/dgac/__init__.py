"""dgac: Demonstration-Guided Actor-Critic.

Pre-trains an actor-critic agent's policy and value networks in two demonstration
environments built from a few expert episodes (the paper's E_pi and E_v), then
fine-tunes the agent in the target environment with an ordinary SB3 algorithm.

Packages, in the one direction imports flow:
``data`` -> ``envs`` -> ``pretraining`` -> ``algorithms`` -> ``experiments`` -> ``cli``.
"""

from __future__ import annotations

__version__ = "0.1.0"

from dgac.errors import DgacError

__all__ = ["DgacError", "__version__"]
