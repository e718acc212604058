"""The inverse-kinematics teacher reaches the fruit, static or moving, within the horizon."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from dgac.data.recording import record_episodes
from dgac.envs.inmoov import InMoovReachEnv, InMoovReachMovingEnv
from dgac.errors import DgacError
from dgac.robot import JOINT_NAMES, REST_POSITIONS, RIGHT_ARM_CHAIN
from dgac.robot.teacher import ACTION_NOISE, NOISE_SEED_KEY, ActionNoise, IKReachTeacher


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
    # Measured (seeds 0-29, 200 steps): 30/30 static episodes end within 1 mm, 30/30 moving (0.1 m/s) within 3 mm.
    assert np.mean(np.array(distances) < 0.03) >= 0.75, distances


def test_teacher_moves_only_the_right_arm_and_stops_at_the_goal() -> None:
    env = InMoovReachEnv()
    try:
        obs, _ = env.reset(seed=5)
        with IKReachTeacher(env) as teacher:
            arm = [JOINT_NAMES.index(name) for name in RIGHT_ARM_CHAIN]
            others = np.setdiff1d(np.arange(53), arm)
            rest = np.array(REST_POSITIONS)
            for _ in range(80):
                action = teacher(obs)
                # The others are steered back to rest from their observed angles: gain 0.5 of the error per step.
                expected = np.clip(0.5 * (rest - obs[:53].astype(np.float64)) / env.max_joint_delta, -1, 1)
                np.testing.assert_allclose(action[others], expected[others], rtol=1e-6, atol=1e-7)
                assert np.max(np.abs(action[others])) < 0.1  # they stay within 0.01 rad of rest
                obs, *_ = env.step(action)
            assert np.max(np.abs(teacher(obs))) < 0.05  # converged: barely any correction left
    finally:
        env.close()


def test_teacher_action_is_a_function_of_the_observation_alone() -> None:
    env = InMoovReachEnv()
    try:
        obs, _ = env.reset(seed=3)
        with IKReachTeacher(env) as teacher:
            for _ in range(6):  # mid-reach: the joint targets run ahead of the observed angles
                obs, *_ = env.step(teacher(obs))
            assert np.max(np.abs(env.joint_targets - obs[:53])) > 0.01
            action = teacher(obs)
            env.reset(seed=4)  # other targets, other fruit: nothing of the env's state may matter
            np.testing.assert_array_equal(teacher(obs), action)
    finally:
        env.close()


class _Probe(gym.Env[np.ndarray, np.ndarray]):
    """Records the actions it executes; actions in [-2, 2] (half range 2)."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-2.0, 2.0, (3,), np.float32)

    def __init__(self) -> None:
        self.executed: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.executed.append(np.asarray(action).copy())
        return np.zeros(1, np.float32), 0.0, False, False, {}


def test_action_noise_adds_seeded_gaussian_noise_scaled_by_half_the_range_and_clips() -> None:
    probe = _Probe()
    env = ActionNoise(probe, 0.25)
    env.reset(seed=7)
    for action in ([0.0, 1.0, -1.0], [1.9, -1.9, 0.5]):
        env.step(np.array(action, np.float32))
    z = np.random.default_rng((7, NOISE_SEED_KEY)).standard_normal((2, 3))
    expected = np.clip(np.array([[0.0, 1.0, -1.0], [1.9, -1.9, 0.5]]) + 0.25 * 2.0 * z, -2.0, 2.0)
    np.testing.assert_allclose(np.stack(probe.executed), expected.astype(np.float32), rtol=1e-6)
    env.reset(seed=7)  # the same seed: the same noise
    env.step(np.zeros(3, np.float32))
    np.testing.assert_allclose(probe.executed[-1], np.clip(0.5 * z[0], -2, 2).astype(np.float32), rtol=1e-6)
    quiet = ActionNoise(_Probe(), 0.0)
    quiet.reset(seed=1)
    quiet.step(np.array([0.5, -0.5, 0.0], np.float32))
    np.testing.assert_array_equal(quiet.env.executed[-1], [0.5, -0.5, 0.0])  # type: ignore[attr-defined]
    for bad in (-0.1, float("nan"), "0.3"):
        with pytest.raises(DgacError, match="action_noise"):
            ActionNoise(_Probe(), bad)  # type: ignore[arg-type]
    with pytest.raises(DgacError, match="bounded"):
        ActionNoise(_Unbounded(), 0.1)


class _Unbounded(_Probe):
    action_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)


def test_recording_keeps_the_teachers_own_actions_while_the_env_executes_noisy_ones() -> None:
    env = gym.wrappers.TimeLimit(InMoovReachEnv(), max_episode_steps=6)
    try:
        with IKReachTeacher(env) as teacher:
            assert teacher.metadata == {"teacher": "ik", "action_noise": ACTION_NOISE}
            assert teacher.wrap(env) is env  # rendering and evaluation run without noise
            noisy = record_episodes(teacher, teacher.recording_env(env), episodes=1, seed=11)
            episode = noisy.episodes[0]
            for obs, action in zip(episode.observations[:-1], episode.actions, strict=True):
                np.testing.assert_array_equal(action, teacher(obs))  # the label is the teacher's, noise-free
        with IKReachTeacher(env, action_noise=0.0) as quiet:
            assert quiet.recording_env(env) is env
            plain = record_episodes(quiet, quiet.recording_env(env), episodes=1, seed=11).episodes[0]
        np.testing.assert_array_equal(plain.observations[0], episode.observations[0])
        assert np.max(np.abs(plain.observations[1:] - episode.observations[1:])) > 1e-3  # the noise was executed
        with pytest.raises(DgacError, match="action_noise"):
            IKReachTeacher(env, action_noise=-1.0)
    finally:
        env.close()


@pytest.mark.parametrize(
    ("v0", "v1"), [("dgac/InMoovReach-v0", "dgac/InMoovReach-v1"), ("dgac/InMoovReachMoving-v0", "dgac/InMoovReachMoving-v1")]
)
def test_teacher_records_the_same_actions_on_v0_and_v1(v0: str, v1: str, tmp_path: Path) -> None:
    from dgac.experiments.demos.teachers import record_demonstrations

    # What `dgac record --teacher ik --episodes 1 --seed 3` records (with its action noise) on each.
    recorded = {
        env_id: record_demonstrations(env_id, tmp_path / env_id.replace("/", "_"), teacher="ik", episodes=1, seed=3).episodes[0]
        for env_id in (v0, v1)
    }
    assert recorded[v0].observations.shape == (201, 56) and recorded[v1].observations.shape == (201, 59)
    np.testing.assert_array_equal(recorded[v1].actions, recorded[v0].actions)
    np.testing.assert_array_equal(recorded[v1].observations[:, :56], recorded[v0].observations)
    np.testing.assert_array_equal(recorded[v1].rewards, recorded[v0].rewards)


def test_teacher_rejects_other_environments() -> None:
    with pytest.raises(DgacError):
        IKReachTeacher(gym.make("Pendulum-v1"))
    env = InMoovReachEnv()
    try:
        with pytest.raises(DgacError):
            IKReachTeacher(env, gain=0.0)
        with IKReachTeacher(env) as teacher:
            for size in (10, 55, 57, 60):
                with pytest.raises(DgacError, match="56 or 59 values"):
                    teacher(np.zeros(size))
    finally:
        env.close()
