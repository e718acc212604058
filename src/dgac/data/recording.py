"""Recording demonstrations by replaying a policy (an SB3 expert, a script, a person).

The paper collects "demonstration data by replaying the expert model during 20
episodes" (section 4.1); we replay with deterministic actions and seeded resets, so
the same expert and seed always give the same dataset.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from dgac.data.demonstrations import Demonstrations, Episode
from dgac.errors import DgacError

Policy = Callable[[np.ndarray], np.ndarray]
"""Maps one observation to one action."""


def record_episodes(
    policy: Policy,
    env: gym.Env,
    *,
    episodes: int,
    seed: int,
    env_id: str | None = None,
    metadata: dict[str, Any] | None = None,
    progress: Callable[[int], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> Demonstrations:
    """Run ``policy`` in ``env`` for ``episodes`` episodes and return them.

    Args:
        policy: Observation to action.
        env: The environment (with its time limit, so episodes end).
        episodes: How many episodes to record.
        seed: Episode ``i`` is reset with seed ``seed + i``.
        env_id: Stored with the demonstrations.
        metadata: Extra facts to store; the mean and std of the episode returns are
            added as ``expert_mean_return`` and ``expert_std_return``.
        progress: Called with the number of episodes done after each one.
        stop: Asked after each episode; True ends the recording there, keeping the
            episodes so far (a person who has shown enough). ``episodes`` in the
            metadata is the number actually recorded.
    """
    if episodes <= 0:
        raise DgacError(f"episodes must be positive, got {episodes}")
    if not isinstance(env.action_space, gym.spaces.Box):
        raise DgacError(f"dgac needs a Box action space, got {type(env.action_space).__name__}")
    recorded = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        observations, actions, rewards = [obs], [], []
        terminated = truncated = False
        while not (terminated or truncated):
            action = np.clip(np.asarray(policy(obs)), env.action_space.low, env.action_space.high)
            obs, reward, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            actions.append(action)
            rewards.append(float(reward))
        flags = np.zeros(len(rewards), dtype=bool)
        recorded.append(
            Episode(
                index=i,
                observations=np.stack(observations),
                actions=np.stack(actions),
                rewards=np.asarray(rewards),
                terminations=np.concatenate([flags[:-1], [bool(terminated)]]),
                truncations=np.concatenate([flags[:-1], [bool(truncated and not terminated)]]),
            )
        )
        if progress is not None:
            progress(i + 1)
        if stop is not None and stop():
            break
    returns = np.array([e.episode_return for e in recorded])
    info = dict(metadata or {})
    info.update(
        expert_mean_return=float(returns.mean()),
        expert_std_return=float(returns.std()),
        episodes=len(recorded),
        seed=seed,
    )
    return Demonstrations(
        episodes=tuple(recorded),
        observation_space=env.observation_space,
        action_space=env.action_space,
        env_id=env_id,
        metadata=info,
    )


def sb3_policy(model_path: str | os.PathLike[str], env: gym.Env, *, trust_model_file: bool = False) -> Policy:
    """Load an SB3 or sb3-contrib model zip as a deterministic policy.

    The algorithm is read from the archive, so any SB3 algorithm works.

    Args:
        model_path: Path of the ``.zip`` saved by ``model.save``.
        env: The environment it will act in (spaces must match).
        trust_model_file: Load with SB3's own loader, which runs code the file holds
            (see :func:`dgac.algorithms.model_files.load_model`).
    """
    from dgac.algorithms.model_files import load_model

    model = load_model(model_path, env=env, trust=trust_model_file)
    if model.observation_space.shape != env.observation_space.shape:
        raise DgacError(
            f"the model at {model_path} takes observations of shape {model.observation_space.shape}, "
            f"the environment gives {env.observation_space.shape}; use the model trained on this environment"
        )

    return deterministic_policy(model)


def deterministic_policy(model: Any) -> Policy:
    """An SB3 model's deterministic action as a :data:`Policy`."""

    def act(obs: np.ndarray) -> np.ndarray:
        action, _ = model.predict(obs, deterministic=True)
        return np.asarray(action)

    return act
