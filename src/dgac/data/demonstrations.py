"""In-memory demonstrations: the expert replay ``{s, s', r, a}`` of the paper (section 3.1).

Validation happens here, once, so that everything downstream (the demonstration
environments, pre-training) can trust its input. Every check raises
:class:`~dgac.errors.DgacError` with a one-line message naming the bad value.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from dgac.errors import DgacError


def _as_float_array(name: str, value: Any, where: str) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        raise DgacError(
            f"{where}: {name} contains NaN or inf (first at index {tuple(int(i) for i in bad)}); "
            "clean or re-record the dataset"
        )
    return array


@dataclass(frozen=True, kw_only=True, eq=False)
class Episode:
    """One demonstration episode of ``T`` transitions.

    Attributes:
        observations: ``(T + 1, *obs_shape)`` float64: ``s_0 .. s_T`` (the last one is
            the state reached after the final action).
        actions: ``(T, *act_shape)`` float64: ``a_0 .. a_{T-1}``.
        rewards: ``(T,)`` float64: ``r_0 .. r_{T-1}``.
        terminations: ``(T,)`` bool: true where the environment reached a terminal
            state; only the last entry may be true.
        truncations: ``(T,)`` bool: true where the episode was cut (e.g. a time limit);
            only the last entry may be true.
        index: Position of the episode in its dataset (for messages).
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    index: int = 0

    def __post_init__(self) -> None:
        where = f"episode {self.index}"
        obs = _as_float_array("observations", self.observations, where)
        actions = _as_float_array("actions", self.actions, where)
        rewards = _as_float_array("rewards", self.rewards, where)
        terminations = np.asarray(self.terminations, dtype=bool)
        truncations = np.asarray(self.truncations, dtype=bool)
        steps = rewards.shape[0] if rewards.ndim == 1 else -1
        if steps == -1:
            raise DgacError(f"{where}: rewards must be 1-D, got shape {rewards.shape}")
        if steps == 0:
            raise DgacError(f"{where} has no transitions; drop empty episodes from the dataset")
        if obs.shape[0] != steps + 1:
            raise DgacError(
                f"{where}: expected {steps + 1} observations for {steps} rewards, got {obs.shape[0]}; "
                "Minari episodes hold T+1 observations"
            )
        for name, array in (("actions", actions), ("terminations", terminations), ("truncations", truncations)):
            if array.shape[0] != steps:
                raise DgacError(f"{where}: expected {steps} {name}, got {array.shape[0]}")
        for name, flags in (("terminations", terminations), ("truncations", truncations)):
            if flags[:-1].any():
                raise DgacError(
                    f"{where}: {name} is true at step {int(np.argmax(flags))} before the last of {steps} steps; "
                    "split the episode there"
                )
        for name, array in (
            ("observations", obs),
            ("actions", actions),
            ("rewards", rewards),
            ("terminations", terminations),
            ("truncations", truncations),
        ):
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    @property
    def num_steps(self) -> int:
        """Number of transitions ``T``."""
        return int(self.rewards.shape[0])

    @property
    def terminated(self) -> bool:
        """Whether the episode ended in a terminal state (no bootstrapping past it)."""
        return bool(self.terminations[-1])

    @property
    def episode_return(self) -> float:
        """Undiscounted sum of rewards."""
        return float(self.rewards.sum())


@dataclass(frozen=True, kw_only=True, eq=False)
class Demonstrations:
    """A validated set of demonstration episodes for one environment.

    Attributes:
        episodes: The episodes, at least one.
        observation_space: The environment's observation space (a ``Box``).
        action_space: The environment's action space (a ``Box``).
        env_id: Gymnasium id of the environment the demonstrations were recorded in,
            if known.
        metadata: Free-form facts about the recording (e.g. ``expert_mean_return``).
    """

    episodes: tuple[Episode, ...]
    observation_space: gym.spaces.Box
    action_space: gym.spaces.Box
    env_id: str | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "episodes", tuple(self.episodes))
        if not self.episodes:
            raise DgacError("the dataset has no episodes; record at least one episode")
        for name, space in (("observation", self.observation_space), ("action", self.action_space)):
            if not isinstance(space, gym.spaces.Box):
                raise DgacError(f"{name} space must be a gymnasium Box, got {type(space).__name__}")
        for episode in self.episodes:
            self._check_episode(episode)

    def _check_episode(self, episode: Episode) -> None:
        obs_shape = self.observation_space.shape
        act_shape = self.action_space.shape
        if episode.observations.shape[1:] != obs_shape:
            raise DgacError(
                f"episode {episode.index}: observation shape {episode.observations.shape[1:]} does not match "
                f"the environment's {obs_shape}; record the demonstrations in the same environment"
            )
        if episode.actions.shape[1:] != act_shape:
            raise DgacError(
                f"episode {episode.index}: action shape {episode.actions.shape[1:]} does not match "
                f"the environment's {act_shape}; record the demonstrations in the same environment"
            )
        # Tolerate float32 rounding of the bounds (SB3 and Minari store float32 actions).
        tol = 1e-6 * np.maximum(1.0, np.abs(self.action_space.high))
        low = self.action_space.low - tol
        high = self.action_space.high + tol
        outside = (episode.actions < low) | (episode.actions > high)
        if outside.any():
            t, *dim = (int(i) for i in np.argwhere(outside)[0])
            value = float(episode.actions[(t, *dim)])
            raise DgacError(
                f"episode {episode.index}: action {value:.4g} at step {t}, dimension {tuple(dim)} is outside the "
                f"action bounds [{float(self.action_space.low[tuple(dim)]):.4g}, "
                f"{float(self.action_space.high[tuple(dim)]):.4g}]; clip the actions when recording"
            )

    def check_compatible(self, env: gym.Env, env_id: str | None = None, *, allow_env_mismatch: bool = False) -> None:
        """Raise if these demonstrations cannot drive ``env`` (spaces differ) or were recorded in another env.

        Args:
            env: The target environment.
            env_id: Its id (default: ``env.spec.id``).
            allow_env_mismatch: Accept demonstrations recorded in an environment of
                another id, as long as the spaces match. Demonstrations that record
                no id are accepted either way.
        """
        target = env_id or (env.spec.id if env.spec is not None else None)
        name = target or type(env).__name__
        for what, ours, theirs in (
            ("observation", self.observation_space, env.observation_space),
            ("action", self.action_space, env.action_space),
        ):
            if not isinstance(theirs, gym.spaces.Box) or theirs.shape != ours.shape:
                shape = getattr(theirs, "shape", None)
                # A dataset of another version of the task (dgac/InMoovReach-v0 for -v1, say) names its own env.
                own = f" (these were recorded in {self.env_id}: pass that env)" if self.env_id not in (None, target) else ""
                raise DgacError(
                    f"the demonstrations' {what} shape {ours.shape} does not match {name}'s {shape}; "
                    f"use demonstrations recorded in {name}{own}"
                )
        if not (
            np.allclose(self.action_space.low, env.action_space.low)
            and np.allclose(self.action_space.high, env.action_space.high)
        ):
            raise DgacError(
                f"the demonstrations' action bounds differ from {name}'s; use demonstrations recorded in {name}"
            )
        # Spaces can match across tasks (Walker2d-v5 and HalfCheetah-v5 both take 17
        # numbers and give 6), so the id the dataset records is checked too.
        if not allow_env_mismatch and self.env_id is not None and target is not None and self.env_id != target:
            raise DgacError(
                f"the demonstrations were recorded in {self.env_id}, not {target}; use demonstrations recorded in "
                f"{target}, or pass --allow-env-mismatch to use them anyway"
            )

    @property
    def num_episodes(self) -> int:
        """Number of episodes."""
        return len(self.episodes)

    @property
    def num_transitions(self) -> int:
        """Total number of transitions over all episodes."""
        return sum(e.num_steps for e in self.episodes)

    def episode_returns(self) -> np.ndarray:
        """``(num_episodes,)`` float64: undiscounted return of each episode."""
        return np.array([e.episode_return for e in self.episodes])

    def all_rewards(self) -> np.ndarray:
        """``(num_transitions,)`` float64: every reward, episodes concatenated."""
        return np.concatenate([e.rewards for e in self.episodes])

    def all_observations(self) -> np.ndarray:
        """``(num_transitions, *obs_shape)`` float64: the states ``s_t`` at which actions were taken."""
        return np.concatenate([e.observations[:-1] for e in self.episodes])

    def all_actions(self) -> np.ndarray:
        """``(num_transitions, *act_shape)`` float64: the expert actions ``a_t``."""
        return np.concatenate([e.actions for e in self.episodes])

    @classmethod
    def from_arrays(
        cls,
        *,
        episodes: Sequence[dict[str, Any]],
        observation_space: gym.spaces.Box,
        action_space: gym.spaces.Box,
        env_id: str | None = None,
        metadata: dict[str, Any] | None = None,
    ) -> Demonstrations:
        """Build from dicts with keys ``observations, actions, rewards, terminations, truncations``."""
        return cls(
            episodes=tuple(Episode(index=i, **ep) for i, ep in enumerate(episodes)),
            observation_space=observation_space,
            action_space=action_space,
            env_id=env_id,
            metadata=dict(metadata or {}),
        )
