"""record_episodes: seeded resets, early stop after an episode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from dgac.data.recording import record_episodes


def test_stop_ends_the_recording_after_the_episode_it_returns_true() -> None:
    env = gym.wrappers.TimeLimit(gym.make("Pendulum-v1").unwrapped, max_episode_steps=3)
    asked = []

    def stop() -> bool:
        asked.append(True)
        return len(asked) == 2

    demos = record_episodes(lambda obs: np.zeros(1, dtype=np.float32), env, episodes=5, seed=7, stop=stop)
    assert demos.num_episodes == 2 and demos.num_transitions == 6
    assert demos.metadata["episodes"] == 2 and demos.metadata["seed"] == 7
