"""Deterministic evaluation of a policy in the target environment."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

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
        successes: ``(episodes,)`` bool, whether each episode ended in success
            (``info["is_success"]`` of its last step), or ``None`` where the
            environment reports no ``is_success``.
    """

    returns: np.ndarray
    lengths: np.ndarray
    successes: np.ndarray | None = None

    @property
    def mean(self) -> float:
        """Mean return."""
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        """Standard deviation of the returns."""
        return float(np.std(self.returns))

    @property
    def success_rate(self) -> float | None:
        """Fraction of episodes that ended in success (``None`` without ``is_success``)."""
        return None if self.successes is None else float(np.mean(self.successes))


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)`` with a one-line error for an unknown id."""
    import dgac.envs  # noqa: F401  (registers the dgac/ environments)

    try:
        return gym.make(env_id, **kwargs)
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
    successes: list[bool] = []
    vec_env = DummyVecEnv([lambda: Monitor(env)])

    def last_info(local: dict[str, Any], _: dict[str, Any]) -> None:
        # Success is judged on the episode's last step, as SB3's EvalCallback does.
        if local["done"] and "is_success" in local["info"]:
            successes.append(bool(local["info"]["is_success"]))

    for i in range(episodes):
        # evaluate_policy resets the VecEnv itself; seed() pins that reset's seed.
        vec_env.seed(seed + i)
        r, n = evaluate_policy(
            model, vec_env, n_eval_episodes=1, deterministic=True, return_episode_rewards=True, callback=last_info
        )
        returns.extend(r)  # type: ignore[arg-type]
        lengths.extend(n)  # type: ignore[arg-type]
    return EvaluationResult(
        returns=np.asarray(returns, dtype=np.float64),
        lengths=np.asarray(lengths, dtype=np.int64),
        successes=np.asarray(successes, dtype=bool) if len(successes) == len(returns) else None,
    )
