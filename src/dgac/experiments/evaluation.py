"""Deterministic evaluation of a policy in the target environment."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from dgac.errors import DgacError


@dataclass(frozen=True, kw_only=True)
class EvaluationResult:
    """Returns of a batch of evaluation episodes.

    Attributes:
        returns: ``(episodes,)`` float64 undiscounted episode returns.
        lengths: ``(episodes,)`` int64 episode lengths.
    """

    returns: np.ndarray
    lengths: np.ndarray

    @property
    def mean(self) -> float:
        """Mean return."""
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        """Standard deviation of the returns."""
        return float(np.std(self.returns))


def make_env(env_id: str) -> gym.Env:
    """``gymnasium.make`` with a one-line error for an unknown id."""
    import dgac.envs  # noqa: F401  (registers the dgac/ environments)

    try:
        return gym.make(env_id)
    except gym.error.Error as exc:
        raise DgacError(f"cannot make environment {env_id!r}: {exc}") from None


def evaluate(model: BaseAlgorithm, env: gym.Env, *, episodes: int, seed: int) -> EvaluationResult:
    """Run ``episodes`` deterministic episodes; episode ``i`` resets with seed ``seed + i``.

    Fixed reset seeds make two evaluations of two models start from the same states,
    so their difference is the policies', not the draw's.
    """
    if episodes <= 0:
        raise DgacError(f"episodes must be positive, got {episodes}")
    returns: list[float] = []
    lengths: list[int] = []
    vec_env = DummyVecEnv([lambda: Monitor(env)])
    for i in range(episodes):
        # evaluate_policy resets the VecEnv itself; seed() pins that reset's seed.
        vec_env.seed(seed + i)
        r, n = evaluate_policy(model, vec_env, n_eval_episodes=1, deterministic=True, return_episode_rewards=True)
        returns.extend(r)  # type: ignore[arg-type]
        lengths.extend(n)  # type: ignore[arg-type]
    return EvaluationResult(returns=np.asarray(returns, dtype=np.float64), lengths=np.asarray(lengths, dtype=np.int64))
