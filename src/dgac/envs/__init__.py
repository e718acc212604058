"""Environments, registered with Gymnasium under the ``dgac/`` namespace.

Importing this package registers ``dgac/DemoActor-v0`` (E_pi) and
``dgac/DemoCritic-v0`` (E_v), which take the demonstrations (or a dataset path) as
the ``demos`` keyword of ``gymnasium.make``, and the robot tasks (PyBullet, 200
steps): ``dgac/InMoovReach-v1`` and ``dgac/InMoovReachMoving-v1`` observe the joint
angles, the fruit and the vector fingertip -> fruit (59 values); ``-v0`` are the
same tasks observing the joint angles and the fruit only (56 values), kept for the
datasets and results recorded on them.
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
INMOOV_REACH_ID = "dgac/InMoovReach-v1"
"""The static reach that new recordings and runs use (observes fruit minus fingertip)."""
INMOOV_REACH_MOVING_ID = "dgac/InMoovReachMoving-v1"
"""The moving-fruit reach that new recordings and runs use (observes fruit minus fingertip)."""
INMOOV_REACH_V0_ID = "dgac/InMoovReach-v0"
"""The static reach without the fingertip in the observation."""
INMOOV_REACH_MOVING_V0_ID = "dgac/InMoovReachMoving-v0"
"""The moving-fruit reach without the fingertip in the observation."""


def register_envs() -> None:
    """Register the environments with Gymnasium (idempotent)."""
    for env_id, entry_point in (
        (DEMO_ACTOR_ID, "dgac.envs.demo_envs:DemoActorEnv"),
        (DEMO_CRITIC_ID, "dgac.envs.demo_envs:DemoCriticEnv"),
    ):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)
    # The robot module imports PyBullet only when one of these is made.
    for env_id, entry_point, kwargs in (
        (INMOOV_REACH_V0_ID, "dgac.envs.inmoov:InMoovReachEnv", {}),
        (INMOOV_REACH_MOVING_V0_ID, "dgac.envs.inmoov:InMoovReachMovingEnv", {}),
        (INMOOV_REACH_ID, "dgac.envs.inmoov:InMoovReachEnv", {"observe_fingertip": True}),
        (INMOOV_REACH_MOVING_ID, "dgac.envs.inmoov:InMoovReachMovingEnv", {"observe_fingertip": True}),
    ):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=200, kwargs=kwargs)


register_envs()

__all__ = [
    "DEMO_ACTOR_ID",
    "DEMO_CRITIC_ID",
    "INMOOV_REACH_ID",
    "INMOOV_REACH_MOVING_ID",
    "INMOOV_REACH_MOVING_V0_ID",
    "INMOOV_REACH_V0_ID",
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
