"""Environments, registered with Gymnasium under the ``dgac/`` namespace.

Importing this package registers ``dgac/DemoActor-v0`` (E_pi) and
``dgac/DemoCritic-v0`` (E_v), which take the demonstrations (or a dataset path) as
the ``demos`` keyword of ``gymnasium.make``, and the robot tasks
``dgac/InMoovReach-v0`` and ``dgac/InMoovReachMoving-v0`` (PyBullet, 200 steps).
"""

from __future__ import annotations

import gymnasium as gym

from dgac.envs.demo_envs import DemoActorEnv, DemoCriticEnv
from dgac.envs.rewards import (
    REWARD_TRANSFORMS,
    SIMILARITIES,
    ActionSimilarity,
    GaussianKernel,
    MinMaxReward,
    PolicyLikelihood,
    RawReward,
    RewardTransform,
)

DEMO_ACTOR_ID = "dgac/DemoActor-v0"
DEMO_CRITIC_ID = "dgac/DemoCritic-v0"
INMOOV_REACH_ID = "dgac/InMoovReach-v0"
INMOOV_REACH_MOVING_ID = "dgac/InMoovReachMoving-v0"


def register_envs() -> None:
    """Register the environments with Gymnasium (idempotent)."""
    for env_id, entry_point in (
        (DEMO_ACTOR_ID, "dgac.envs.demo_envs:DemoActorEnv"),
        (DEMO_CRITIC_ID, "dgac.envs.demo_envs:DemoCriticEnv"),
    ):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)
    # The robot module imports PyBullet only when one of these is made.
    for env_id, entry_point in (
        (INMOOV_REACH_ID, "dgac.envs.inmoov:InMoovReachEnv"),
        (INMOOV_REACH_MOVING_ID, "dgac.envs.inmoov:InMoovReachMovingEnv"),
    ):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=200)


register_envs()

__all__ = [
    "DEMO_ACTOR_ID",
    "DEMO_CRITIC_ID",
    "INMOOV_REACH_ID",
    "INMOOV_REACH_MOVING_ID",
    "REWARD_TRANSFORMS",
    "SIMILARITIES",
    "ActionSimilarity",
    "DemoActorEnv",
    "DemoCriticEnv",
    "GaussianKernel",
    "MinMaxReward",
    "PolicyLikelihood",
    "RawReward",
    "RewardTransform",
    "register_envs",
]
