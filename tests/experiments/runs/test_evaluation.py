"""Deterministic evaluation: returns, lengths and success rates."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from dgac.experiments.runs.evaluation import evaluate


class _CountingEnv(gym.Env[np.ndarray, np.ndarray]):
    """Episodes of ``3 + seed % 2`` steps paying 1 each; success on the last step iff the seed is even."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, *, report_success: bool) -> None:
        self._report = report_success
        self._t = 0
        self._length = 3
        self._success = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._t = 0
        if seed is not None:  # the VecEnv's automatic resets pass no seed
            self._length, self._success = 3 + seed % 2, seed % 2 == 0
        return np.zeros(1, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self._t += 1
        done = self._t == self._length
        # Success only on the last step: earlier steps report False, so only the
        # final info may decide.
        info = {"is_success": done and self._success} if self._report else {}
        return np.zeros(1, np.float32), 1.0, done, False, info


class _ZeroPolicy:
    def predict(self, observation: np.ndarray, **_: Any) -> tuple[np.ndarray, None]:
        return np.zeros((len(observation), 1), np.float32), None


def test_success_rate_comes_from_the_last_step_of_each_episode() -> None:
    result = evaluate(_ZeroPolicy(), _CountingEnv(report_success=True), episodes=4, seed=10)  # type: ignore[arg-type]
    assert result.returns.tolist() == [3.0, 4.0, 3.0, 4.0]
    assert result.lengths.tolist() == [3, 4, 3, 4]
    assert result.successes is not None and result.successes.tolist() == [True, False, True, False]
    assert result.success_rate == 0.5


def test_no_success_rate_without_is_success() -> None:
    result = evaluate(_ZeroPolicy(), _CountingEnv(report_success=False), episodes=2, seed=0)  # type: ignore[arg-type]
    assert result.successes is None and result.success_rate is None
