"""The two demonstration environments of section 3.1: E_pi (eq. 1) and E_v (eq. 2).

Both replay recorded expert episodes whatever the agent does, so they cost no
interaction with the real (slow, costly) environment. They are ordinary
``gymnasium.Env`` classes, registered as ``dgac/DemoActor-v0`` and
``dgac/DemoCritic-v0``, so any Gymnasium/SB3 tooling can drive them.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from dgac.data import Demonstrations, load_demonstrations
from dgac.data.returns import bootstrap_discounts, discounted_returns_to_go
from dgac.envs.rewards import (
    REWARD_TRANSFORMS,
    SIMILARITIES,
    ActionSimilarity,
    RewardTransform,
    lookup,
)
from dgac.errors import DgacError

if TYPE_CHECKING:
    import minari


def _as_demos(demos: Demonstrations | str | os.PathLike[str] | minari.MinariDataset) -> Demonstrations:
    return demos if isinstance(demos, Demonstrations) else load_demonstrations(demos)


class _DemoReplayEnv(gym.Env[np.ndarray, np.ndarray]):
    """Shared replay logic: pick an episode at reset, walk it frame by frame."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, demos: Demonstrations | str | os.PathLike[str] | minari.MinariDataset) -> None:
        self.demos = _as_demos(demos)
        self.observation_space = self.demos.observation_space
        self._episode = self.demos.episodes[0]
        self._t = 0

    def _observation(self) -> np.ndarray:
        return self._episode.observations[self._t].astype(self.observation_space.dtype)

    def _begin(self) -> None:
        """Choose the episode to replay (protected hook of :meth:`reset`)."""
        self._episode = self.demos.episodes[int(self.np_random.integers(self.demos.num_episodes))]
        self._t = 0

    def _require_running(self) -> None:
        if self._t >= self._episode.num_steps:
            raise DgacError("step() called after the demonstration episode ended; call reset() first")

    def _advance(self) -> tuple[bool, bool]:
        """Move one frame on; return ``(terminated, truncated)`` as the demo recorded them."""
        self._require_running()
        self._t += 1
        if self._t < self._episode.num_steps:
            return False, False
        # The demo's own end: terminal means V(s_T) = 0; anything else (a time limit,
        # or a recording that simply stopped) is a truncation, so learners bootstrap.
        terminated = self._episode.terminated
        return terminated, not terminated


class DemoActorEnv(_DemoReplayEnv):
    """E_pi: replays a random demo episode and pays for matching the expert (eq. 1).

    ``reset`` picks an episode uniformly at random (seeded through ``reset(seed=...)``);
    ``step(a)`` ignores ``a`` for the dynamics, returns the next demo state and pays
    ``similarity(s^D_t, a, a^D_t) * g(r^D_t)``. We pair the action taken at ``s^D_t``
    with the expert's action at ``s^D_t``; eq. 1's indices (``s_{t-1}``, ``r_{t+1}``)
    are off by one from that, which we read as a typo. ``terminated`` is true only
    where the demo really terminated, ``truncated`` where it was cut, so value
    bootstrapping stays right.

    Observation and action spaces are the target environment's (those stored with
    the demonstrations).

    Args:
        demos: The demonstrations, or a dataset to load (a path, a Minari id, a ``minari.MinariDataset``).
        similarity: ``"gaussian"`` (default) or ``"likelihood"``, or an
            :class:`~dgac.envs.rewards.ActionSimilarity` instance.
        similarity_kwargs: Keyword arguments for a similarity given by name
            (e.g. ``{"sigma": 0.2}``).
        reward_transform: ``"minmax"`` (default) or ``"raw"``, or a
            :class:`~dgac.envs.rewards.RewardTransform` instance.
    """

    def __init__(
        self,
        demos: Demonstrations | str | os.PathLike[str] | minari.MinariDataset,
        *,
        similarity: str | ActionSimilarity = "gaussian",
        similarity_kwargs: dict[str, Any] | None = None,
        reward_transform: str | RewardTransform = "minmax",
    ) -> None:
        super().__init__(demos)
        self.action_space = self.demos.action_space
        if isinstance(similarity, str):
            similarity = lookup(SIMILARITIES, similarity, "similarity")(self.action_space, **(similarity_kwargs or {}))
        if isinstance(reward_transform, str):
            reward_transform = lookup(REWARD_TRANSFORMS, reward_transform, "reward transform")(self.demos)
        self.similarity = similarity
        self.reward_transform = reward_transform

    def set_policy(self, policy: Any) -> None:
        """Hand the agent's policy to a similarity that needs it (the exact eq. 1 mode)."""
        self.similarity.set_policy(policy)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._begin()
        return self._observation(), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._require_running()
        t = self._t
        reward = self.similarity(
            self._episode.observations[t], action, self._episode.actions[t]
        ) * self.reward_transform(self._episode.rewards[t])
        terminated, truncated = self._advance()
        return self._observation(), float(reward), terminated, truncated, self._info()

    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = {"demo_episode": self._episode.index, "demo_step": self._t}
        if self._t < self._episode.num_steps:
            info["expert_action"] = self._episode.actions[self._t].copy()
        return info


class DemoCriticEnv(_DemoReplayEnv):
    """E_v: replays demo states and rewards with no action (eq. 2).

    The action space is empty (``Box`` of shape ``(0,)``). In ``"sequential"`` order,
    ``reset`` picks a random episode and ``step`` walks it in the expert's order; in
    ``"shuffled"`` order an episode is a seeded random permutation of every frame of
    the dataset (the paper allows either, since the critic is fitted by regression).
    ``step`` pays ``r^v = r^D`` of the frame it leaves.

    The ``info`` of every returned observation carries its regression target's parts
    (eq. 6, with the standard ``gamma^(i-t)``): ``return_to_go`` (``G_t`` to the end of
    its demo episode), ``bootstrap_discount`` (``gamma^(T-t)`` if that episode was
    truncated, else 0) and ``final_observation`` (``s_T``), so that
    ``target = return_to_go + bootstrap_discount * V(final_observation)``.
    ``has_target`` is false for an episode's final state, which has no target.
    ``expert_action`` is the expert's action ``a^D_t`` at the observation (zeros
    where there is no target), which a Q(s, a) critic is regressed at.

    Args:
        demos: The demonstrations, or a dataset to load (a path, a Minari id, a ``minari.MinariDataset``).
        gamma: Discount factor of the returns-to-go.
        order: ``"sequential"`` or ``"shuffled"``.
    """

    ORDERS = ("sequential", "shuffled")

    def __init__(
        self,
        demos: Demonstrations | str | os.PathLike[str] | minari.MinariDataset,
        *,
        gamma: float = 0.99,
        order: str = "sequential",
    ) -> None:
        super().__init__(demos)
        if order not in self.ORDERS:
            raise DgacError(f"unknown frame order {order!r}; choose one of {', '.join(self.ORDERS)}")
        if not 0.0 <= gamma <= 1.0:
            raise DgacError(f"gamma must be in [0, 1], got {gamma}")
        self.gamma = float(gamma)
        self.order = order
        self.action_space = gym.spaces.Box(low=0.0, high=0.0, shape=(0,), dtype=np.float32)
        self._returns = [discounted_returns_to_go(e.rewards, gamma) for e in self.demos.episodes]
        self._discounts = [bootstrap_discounts(e.num_steps, gamma, e.terminated) for e in self.demos.episodes]
        # Shuffled order walks a permutation of (episode, step) pairs.
        self._frames = np.array([(i, t) for i, e in enumerate(self.demos.episodes) for t in range(e.num_steps)])
        self._no_action = np.zeros(self.demos.action_space.shape, dtype=self.demos.action_space.dtype)
        self._permutation = np.arange(len(self._frames))
        self._position = 0
        self._pass_done = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if self.order == "sequential":
            self._begin()
        else:
            self._permutation = self.np_random.permutation(len(self._frames))
            self._position = 0
            self._pass_done = False
            self._goto_frame()
        return self._observation(), self._info()

    def _goto_frame(self) -> None:
        episode, t = self._frames[self._permutation[self._position]]
        self._episode = self.demos.episodes[int(episode)]
        self._t = int(t)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.order == "sequential":
            self._require_running()
            reward = float(self._episode.rewards[self._t])
            terminated, truncated = self._advance()
            return self._observation(), reward, terminated, truncated, self._info()
        if self._position >= len(self._frames):
            raise DgacError("step() called after the shuffled pass ended; call reset() first")
        reward = float(self._episode.rewards[self._t])
        self._position += 1
        if self._position < len(self._frames):
            self._goto_frame()
            return self._observation(), reward, False, False, self._info()
        # One pass over all frames done: show the last frame's successor and stop
        # (it was or will be sampled as a frame of its own, so it carries no target).
        self._t += 1
        self._pass_done = True
        return self._observation(), reward, False, True, self._info()

    def _info(self) -> dict[str, Any]:
        i, t = self._episode.index, self._t
        has_target = t < self._episode.num_steps and not (self.order == "shuffled" and self._pass_done)
        return {
            "demo_episode": i,
            "demo_step": t,
            "has_target": has_target,
            "return_to_go": float(self._returns[i][t]) if has_target else 0.0,
            "bootstrap_discount": float(self._discounts[i][t]) if has_target else 0.0,
            "final_observation": self._episode.observations[-1].copy(),
            "expert_action": self._episode.actions[t].copy() if has_target else self._no_action.copy(),
        }
