"""The inverse-kinematics teacher reaches the fruit, static or moving, within the horizon."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from dgac.envs.inmoov import InMoovReachEnv, InMoovReachMovingEnv
from dgac.errors import DgacError
from dgac.robot import JOINT_NAMES, REST_POSITIONS, RIGHT_ARM_CHAIN
from dgac.robot.teacher import IKReachTeacher


def final_distances(env: gym.Env, seeds: range) -> list[float]:
    """Run the teacher for a full (TimeLimit) episode per seed; return each episode's last distance."""
    with IKReachTeacher(env) as teacher:
        distances = []
        for seed in seeds:
            obs, _ = env.reset(seed=seed)
            done = False
            while not done:
                action = teacher(obs)
                assert action.shape == (53,) and action.dtype == np.float32 and np.all(np.abs(action) <= 1)
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            distances.append(info["distance"])
    return distances


@pytest.mark.parametrize(("cls", "seeds"), [(InMoovReachEnv, range(4)), (InMoovReachMovingEnv, range(100, 102))])
def test_teacher_reaches_the_fruit(cls: type[InMoovReachEnv], seeds: range) -> None:
    env = gym.wrappers.TimeLimit(cls(), max_episode_steps=200)
    try:
        distances = final_distances(env, seeds)
    finally:
        env.close()
    # Measured (seeds 0-29, 200 steps): 30/30 static episodes end within 7 mm, 29/30 moving (0.1 m/s) within 3 cm.
    assert np.mean(np.array(distances) < 0.03) >= 0.75, distances


def test_teacher_moves_only_the_right_arm_and_stops_at_the_goal() -> None:
    env = InMoovReachEnv()
    try:
        obs, _ = env.reset(seed=5)
        with IKReachTeacher(env) as teacher:
            arm = [JOINT_NAMES.index(name) for name in RIGHT_ARM_CHAIN]
            others = np.setdiff1d(np.arange(53), arm)
            for _ in range(80):
                action = teacher(obs)
                assert np.all(action[others] == 0)  # the others already sit at their rest targets
                obs, *_ = env.step(action)
            assert np.allclose(env.joint_targets[others], np.array(REST_POSITIONS)[others])
            assert np.max(np.abs(teacher(obs))) < 0.05  # converged: barely any correction left
    finally:
        env.close()


def test_teacher_rejects_other_environments() -> None:
    with pytest.raises(DgacError):
        IKReachTeacher(gym.make("Pendulum-v1"))
    env = InMoovReachEnv()
    try:
        with pytest.raises(DgacError):
            IKReachTeacher(env, gain=0.0)
        with IKReachTeacher(env) as teacher, pytest.raises(DgacError):
            teacher(np.zeros(10))
    finally:
        env.close()
