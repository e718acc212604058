"""Discounted returns-to-go, the critic's regression targets (eq. 6).

Eq. 6 as printed weights reward ``r_i`` by ``gamma^(T-i)``, which discounts the
*first* rewards most; that is not a value function. We use the standard
``G_t = sum_{i=t}^{T-1} gamma^(i-t) r_i`` (Sutton and Barto), which is what PPO's
critic estimates in the target environment, so the pre-trained v' transfers.
"""

from __future__ import annotations

import numpy as np


def discounted_returns_to_go(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Return ``G_t = sum_{i=t}^{T-1} gamma^(i-t) r_i`` for every ``t``.

    Args:
        rewards: ``(T,)`` rewards of one episode.
        gamma: Discount factor in ``[0, 1]``.

    Returns:
        ``(T,)`` float64 returns-to-go (without any bootstrap past the last step).
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    out = np.empty_like(rewards)
    running = 0.0
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def bootstrap_discounts(num_steps: int, gamma: float, terminated: bool) -> np.ndarray:
    """Return the weight of ``V(s_T)`` in each step's target: ``gamma^(T-t)``, or 0 if terminal.

    A truncated episode (cut by a time limit) did not end: its value target is
    ``G_t + gamma^(T-t) V(s_T)``, as SB3's PPO bootstraps on truncation. A terminated
    one has ``V(s_T) = 0``.

    Args:
        num_steps: ``T``.
        gamma: Discount factor.
        terminated: Whether the episode ended in a terminal state.

    Returns:
        ``(T,)`` float64 weights.
    """
    if terminated:
        return np.zeros(num_steps)
    return gamma ** np.arange(num_steps, 0, -1, dtype=np.float64)
