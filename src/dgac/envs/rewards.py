"""The pieces of E_pi's reward ``r^pi_t = similarity(a_t, a^D_t) * g(r^D_t)`` (eq. 1).

Both pieces are small classes looked up by name, so a variant is one new class.

Similarity
    Eq. 1 pays the probability of the expert's action under the agent's current
    policy, ``pi'(a^D | s^D)``. Read literally, that reward does not depend on the
    action the agent sampled, so its expectation carries no policy gradient: PPO's
    surrogate (eq. 3) only sees noise. The default, ``gaussian``, instead pays a
    Gaussian kernel of the sampled action's distance to the expert action. Its
    expectation over the policy, ``E_{a~pi'}[k(a, a^D)]``, is the policy's density at
    ``a^D`` smoothed by the kernel: the same quantity as eq. 1, estimated by Monte
    Carlo from the one action the agent took, and it does depend on that action, so
    PPO's gradient points at the expert. It also keeps E_pi a plain environment that
    any algorithm can use. ``likelihood`` is the exact eq. 1, for fidelity and study.

Reward transform g
    Eq. 1 multiplies by the raw expert reward. Where rewards are negative (the robot
    task pays minus a distance, eq. 7) that *inverts* the incentive: the agent is paid
    most for being far from the expert. ``minmax`` (the default) maps the dataset's
    rewards onto ``[0, 1]``, which keeps the paper's weighting (better expert steps
    count more) with a non-negative sign, and a reward scale PPO's value net handles
    well. ``raw`` is the paper's.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from dgac.data import Demonstrations
from dgac.errors import DgacError


class ActionSimilarity:
    """How well an agent action matches the expert's, in ``[0, inf)``.

    Subclasses implement :meth:`_score`. Register new ones in :data:`SIMILARITIES`.
    """

    name: ClassVar[str] = ""
    needs_policy: ClassVar[bool] = False

    def __init__(self, action_space: gym.spaces.Box) -> None:
        self.action_space = action_space

    def __call__(self, observation: np.ndarray, action: np.ndarray, expert_action: np.ndarray) -> float:
        """Score ``action`` taken at ``observation`` against ``expert_action``."""
        return float(self._score(observation, np.asarray(action, dtype=np.float64), expert_action))

    def _score(self, observation: np.ndarray, action: np.ndarray, expert_action: np.ndarray) -> float:
        raise NotImplementedError

    def set_policy(self, policy: Any) -> None:
        """Hand over the agent's current policy (only :class:`PolicyLikelihood` uses it)."""


class GaussianKernel(ActionSimilarity):
    """``exp(-||a_n - a^D_n||^2 / (2 sigma^2 d))`` over actions normalised to ``[-1, 1]``.

    ``a_n`` is the action mapped from the action bounds onto ``[-1, 1]`` and ``d`` the
    action dimension. Dividing by ``d`` (our choice; the squared norm alone is the
    textbook kernel) makes ``sigma`` a per-dimension scale, so one default works for
    Hopper's 3 joints and the robot's 53. The agent's action is clipped to the bounds
    first, as the target environment would.
    """

    name = "gaussian"

    def __init__(self, action_space: gym.spaces.Box, *, sigma: float = 0.2) -> None:
        super().__init__(action_space)
        if not sigma > 0:
            raise DgacError(f"the similarity's sigma must be positive, got {sigma}")
        self.sigma = float(sigma)
        low = action_space.low.astype(np.float64)
        high = action_space.high.astype(np.float64)
        bounded = np.isfinite(low) & np.isfinite(high) & (high > low)
        # Unbounded dimensions are compared unscaled.
        self._centre = np.where(bounded, (high + low) / 2, 0.0)
        self._half_range = np.where(bounded, (high - low) / 2, 1.0)
        self._low, self._high = low, high

    def _score(self, observation: np.ndarray, action: np.ndarray, expert_action: np.ndarray) -> float:
        action = np.clip(action, self._low, self._high)
        diff = (action - expert_action) / self._half_range
        mean_sq = float(np.mean(diff**2)) if diff.size else 0.0
        return float(np.exp(-mean_sq / (2 * self.sigma**2)))


class PolicyLikelihood(ActionSimilarity):
    """The exact eq. 1: the density ``pi'(a^D | s^D)`` of the expert action under the policy.

    The environment must be handed the agent's policy with :meth:`set_policy` (an SB3
    policy exposing ``get_distribution``); the sampled action is ignored, which is
    why this is not the default (see the module docstring).
    """

    name = "likelihood"
    needs_policy = True

    def __init__(self, action_space: gym.spaces.Box) -> None:
        super().__init__(action_space)
        self._policy: Any = None

    def set_policy(self, policy: Any) -> None:
        self._policy = policy

    def _score(self, observation: np.ndarray, action: np.ndarray, expert_action: np.ndarray) -> float:
        if self._policy is None:
            raise DgacError("the 'likelihood' similarity needs the agent's policy; call env.set_policy(policy) first")
        import torch

        with torch.no_grad():
            obs_tensor, _ = self._policy.obs_to_tensor(np.array(observation))
            distribution = self._policy.get_distribution(obs_tensor)
            # A copy: the demonstrations' arrays are read-only, which torch warns about.
            expert = torch.tensor(np.array(expert_action, dtype=np.float32)[None], device=obs_tensor.device)
            log_prob = distribution.log_prob(expert)
        return float(torch.exp(log_prob).item())


class RewardTransform:
    """Maps expert rewards ``r^D_t`` to the weight ``g(r^D_t)`` of eq. 1.

    Built from the demonstrations (:meth:`fit`), then applied per step.
    Subclasses implement :meth:`_apply`. Register new ones in :data:`REWARD_TRANSFORMS`.
    """

    name: ClassVar[str] = ""

    def __init__(self, demos: Demonstrations) -> None:
        self._fit(demos.all_rewards())

    def _fit(self, rewards: np.ndarray) -> None:
        """Learn whatever the transform needs from all dataset rewards."""

    def __call__(self, reward: float) -> float:
        """Return ``g(reward)``."""
        return float(self._apply(float(reward)))

    def _apply(self, reward: float) -> float:
        raise NotImplementedError


class RawReward(RewardTransform):
    """``g(r) = r``: the paper's eq. 1 as printed."""

    name = "raw"

    def _apply(self, reward: float) -> float:
        return reward


class MinMaxReward(RewardTransform):
    """``g(r) = (r - r_min) / (r_max - r_min)`` over the dataset's rewards, in ``[0, 1]``.

    If every reward is equal, ``g = 1`` (pure imitation).
    """

    name = "minmax"

    def _fit(self, rewards: np.ndarray) -> None:
        self.low = float(rewards.min())
        self.span = float(rewards.max() - rewards.min())

    def _apply(self, reward: float) -> float:
        if self.span == 0.0:
            return 1.0
        return min(max((reward - self.low) / self.span, 0.0), 1.0)


SIMILARITIES: dict[str, type[ActionSimilarity]] = {cls.name: cls for cls in (GaussianKernel, PolicyLikelihood)}
"""Similarity classes by name."""

REWARD_TRANSFORMS: dict[str, type[RewardTransform]] = {cls.name: cls for cls in (MinMaxReward, RawReward)}
"""Reward transforms by name."""


def lookup(registry: dict[str, type[Any]], name: str, what: str) -> type[Any]:
    """Return ``registry[name]`` or raise a one-line error listing the choices."""
    try:
        return registry[name]
    except KeyError:
        raise DgacError(f"unknown {what} {name!r}; choose one of {', '.join(sorted(registry))}") from None
