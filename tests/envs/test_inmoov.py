"""The humanoid reaching environments: spaces, checkers, reward, motors, seeding, rendering, the fruit box."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from dgac.envs import INMOOV_REACH_ID, INMOOV_REACH_MOVING_ID, INMOOV_REACH_MOVING_V0_ID, INMOOV_REACH_V0_ID
from dgac.envs.inmoov import (
    FRUIT_BOX_HIGH,
    FRUIT_BOX_LOW,
    InMoovReachEnv,
    InMoovReachMovingEnv,
)
from dgac.errors import DgacError
from dgac.robot import FINGERTIP_LINK, JOINT_LIMITS, JOINT_NAMES, REST_POSITIONS
from dgac.robot.kinematics import RobotKinematics, box_points, reach_errors

REPO = Path(__file__).resolve().parents[2]
LOWER = np.array([low for low, _ in JOINT_LIMITS])
UPPER = np.array([high for _, high in JOINT_LIMITS])


@pytest.fixture(scope="module")
def env(private_cache: Path) -> Iterator[InMoovReachEnv]:
    environment = InMoovReachEnv()
    yield environment
    environment.close()


def test_spaces(env: InMoovReachEnv) -> None:
    assert env.observation_space.shape == (56,) and env.observation_space.dtype == np.float32
    assert np.all(np.isfinite(env.observation_space.low)) and np.all(np.isfinite(env.observation_space.high))
    assert np.allclose(env.observation_space.low[:53], LOWER) and np.allclose(env.observation_space.high[:53], UPPER)
    assert np.allclose(env.observation_space.low[53:], FRUIT_BOX_LOW)
    assert np.allclose(env.observation_space.high[53:], FRUIT_BOX_HIGH)
    assert env.action_space.shape == (53,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    obs, info = env.reset(seed=0)
    assert obs in env.observation_space and set(info) == {"distance", "is_success"}
    assert np.allclose(obs[:53], REST_POSITIONS, atol=1e-6)


@pytest.mark.parametrize("cls", [InMoovReachEnv, InMoovReachMovingEnv])
def test_env_checkers_pass(cls: type[InMoovReachEnv]) -> None:
    environment = cls(render_mode="rgb_array", render_width=32, render_height=24)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no spec" and similar notes from the checkers
            gym_check_env(environment, skip_render_check=False)
            sb3_check_env(environment, warn=False)
    finally:
        environment.close()


def test_reward_is_minus_the_fingertip_to_fruit_distance(env: InMoovReachEnv) -> None:
    assert env.client.getJointInfo(env.robot, env.tip_link)[12].decode() == FINGERTIP_LINK
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 53).astype(np.float32))
        tip = np.array(env.client.getLinkState(env.robot, env.tip_link, computeForwardKinematics=True)[4])
        fruit = np.array(env.client.getBasePositionAndOrientation(env.fruit)[0])
        distance = float(np.linalg.norm(tip - fruit))
        assert reward == pytest.approx(-distance, abs=1e-6)
        assert info["distance"] == pytest.approx(distance, abs=1e-6) and info["is_success"] == (distance < 0.03)
        assert np.allclose(obs[53:], fruit, atol=1e-6)
        assert not terminated and not truncated


def test_time_limit_and_no_early_termination(env: InMoovReachEnv) -> None:
    wrapped = gym.wrappers.TimeLimit(env, max_episode_steps=200)
    wrapped.reset(seed=2)
    zero = np.zeros(53, dtype=np.float32)
    for t in range(200):
        _, _, terminated, truncated, _ = wrapped.step(zero)
        assert not terminated and truncated == (t == 199)


def test_terminate_on_success_flag() -> None:
    # A huge success radius makes every step a success.
    environment = InMoovReachEnv(terminate_on_success=True, success_distance=10.0)
    try:
        environment.reset(seed=0)
        _, _, terminated, _, info = environment.step(np.zeros(53, dtype=np.float32))
        assert terminated and info["is_success"]
    finally:
        environment.close()


def test_actions_move_the_joints_gradually_without_teleporting(
    env: InMoovReachEnv, monkeypatch: pytest.MonkeyPatch
) -> None:
    env.reset(seed=3)

    def teleport(*args: object, **kwargs: object) -> None:
        raise AssertionError("step() must not teleport joints")

    for name in ("resetJointState", "resetJointStateMultiDof", "resetJointStatesMultiDof"):
        monkeypatch.setattr(env.client, name, teleport, raising=False)
    rng = np.random.default_rng(1)
    previous_q, previous_targets = env.joint_positions(), env.joint_targets
    for _ in range(100):
        env.step(rng.uniform(-1, 1, 53).astype(np.float32))
        q, targets = env.joint_positions(), env.joint_targets
        assert np.all(np.abs(targets - previous_targets) <= env.max_joint_delta + 1e-9)
        assert np.all((targets >= LOWER) & (targets <= UPPER))
        assert np.max(np.abs(q - previous_q)) <= env.max_joint_delta + 0.02
        previous_q, previous_targets = q, targets
    # With the targets held still, the motors settle on them.
    for _ in range(40):
        env.step(np.zeros(53, dtype=np.float32))
    assert np.max(np.abs(env.joint_positions() - env.joint_targets)) < 0.02
    # A full push moves a joint's target by exactly max_joint_delta (the elbow is mid-range here).
    elbow = JOINT_NAMES.index("right_elbow_flexion")
    before = env.joint_targets[elbow]
    push = np.zeros(53, dtype=np.float32)
    push[elbow] = 1.0 if before < 1.0 else -1.0
    env.step(push)
    assert abs(env.joint_targets[elbow] - before) == pytest.approx(env.max_joint_delta)


def test_seeded_resets_reproduce_the_fruit(env: InMoovReachEnv) -> None:
    first, _ = env.reset(seed=7)
    env.step(env.action_space.sample())
    again, _ = env.reset(seed=7)
    other, _ = env.reset(seed=8)
    assert np.array_equal(first, again) and not np.array_equal(first[53:], other[53:])
    positions = np.array([env.reset(seed=s)[0][53:] for s in range(20)])
    assert np.all((positions >= np.float32(FRUIT_BOX_LOW)) & (positions <= np.float32(FRUIT_BOX_HIGH)))
    assert np.all(positions.std(axis=0) > 0.03)  # spread over the box, not stuck in a corner
    given = (0.4, -0.2, 1.2)
    assert np.allclose(env.reset(options={"fruit_position": given})[0][53:], given)


def test_bad_input_raises_dgac_errors(env: InMoovReachEnv) -> None:
    with pytest.raises(DgacError):
        env.reset(options={"fruit_position": (2.0, 0.0, 0.0)})
    env.reset(seed=0)
    with pytest.raises(DgacError):
        env.step(np.zeros(52, dtype=np.float32))
    with pytest.raises(DgacError):
        env.step(np.full(53, np.nan, dtype=np.float32))
    for kwargs in ({"max_joint_delta": -0.1}, {"frame_skip": 0}, {"render_mode": "human"}, {"sim_hz": float("nan")}):
        with pytest.raises(DgacError):
            InMoovReachEnv(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(DgacError):
        InMoovReachMovingEnv(fruit_speed=0.0)
    fresh = InMoovReachEnv()
    with pytest.raises(DgacError):
        fresh.step(np.zeros(53, dtype=np.float32))  # before reset
    fresh.close()
    fresh.close()  # idempotent


def test_render_returns_an_rgb_image() -> None:
    environment = InMoovReachEnv(render_mode="rgb_array", render_width=160, render_height=120)
    try:
        environment.reset(seed=0)
        image = environment.render()
        assert image is not None and image.shape == (120, 160, 3) and image.dtype == np.uint8
        assert len(np.unique(image.reshape(-1, 3), axis=0)) > 10
        # The red fruit is in view: some pixels are red, and moving the fruit changes the image.
        red = (image[..., 0] > 150) & (image[..., 1] < 80) & (image[..., 2] < 80)
        assert red.sum() > 2
        environment.reset(options={"fruit_position": FRUIT_BOX_HIGH})
        assert not np.array_equal(environment.render(), image)
        assert environment.metadata["render_fps"] == 60
    finally:
        environment.close()
    assert InMoovReachEnv().render() is None


def test_moving_fruit_moves_smoothly_inside_the_box() -> None:
    environment = InMoovReachMovingEnv(fruit_speed=0.2)
    try:
        obs, _ = environment.reset(seed=4)
        path = [obs[53:].astype(np.float64)]
        for _ in range(60):
            obs, *_ = environment.step(np.zeros(53, dtype=np.float32))
            path.append(obs[53:].astype(np.float64))
            assert obs in environment.observation_space
        path_array = np.array(path)
        speeds = np.linalg.norm(np.diff(path_array, axis=0), axis=1) / environment.dt
        assert np.linalg.norm(path_array[-1] - path_array[0]) > 0.05
        assert np.all(speeds > 0) and np.all(speeds <= 0.2 * 1.001)
        again, _ = environment.reset(seed=4)
        assert np.array_equal(again[53:], path_array[0].astype(np.float32))
    finally:
        environment.close()


def test_fruit_box_is_in_front_of_the_right_shoulder_and_reachable() -> None:
    low, high = np.array(FRUIT_BOX_LOW), np.array(FRUIT_BOX_HIGH)
    assert np.all(low < high)
    with RobotKinematics() as kinematics:
        client, body = kinematics._client, kinematics.body
        shoulder_link = next(
            j for j in range(client.getNumJoints(body)) if client.getJointInfo(body, j)[12] == b"right_shoulder"
        )
        kinematics.set_positions(kinematics.rest)
        shoulder = np.array(client.getLinkState(body, shoulder_link, computeForwardKinematics=True)[4])
        assert low[0] > shoulder[0] + 0.2  # in front
        assert low[1] < shoulder[1] < high[1]  # straddles the shoulder sideways
        assert low[2] < shoulder[2] + 0.01 and high[2] > shoulder[2] - 0.4
        points = box_points(low, high, num_random=40, rng=np.random.default_rng(0))
        assert np.all(reach_errors(kinematics, points) < 0.03)
        # Random right-arm poses put the fingertip inside the box often enough for it
        # to be part of the reachable cloud rather than a thin sliver at its edge.
        cloud = kinematics.sample_fingertip_positions(2000, np.random.default_rng(1))
        assert np.mean(np.all((cloud >= low) & (cloud <= high), axis=1)) > 0.01


@pytest.mark.parametrize(("v0", "v1"), [(INMOOV_REACH_V0_ID, INMOOV_REACH_ID), (INMOOV_REACH_MOVING_V0_ID, INMOOV_REACH_MOVING_ID)])
def test_v0_observes_56_values_and_replays_its_shipped_dataset_exactly(v0: str, v1: str) -> None:
    import dgac

    demos = dgac.load_demonstrations(REPO / "data" / "demos" / v0 / "dataset", env=v0)
    episode, seed = demos.episodes[0], int(demos.metadata["seed"])
    observed = {}
    for env_id in (v0, v1):
        environment = gym.make(env_id)
        try:
            first, _ = environment.reset(seed=seed)
            observed[env_id] = np.array([first, *(environment.step(a)[0] for a in episode.actions)])
            observed.setdefault("spaces", []).append(environment.observation_space)
        finally:
            environment.close()
    v0_space, v1_space = observed["spaces"]
    assert v0_space.shape == (56,) and v1_space.shape == (59,)
    assert np.array_equal(v1_space.low[:56], v0_space.low) and np.array_equal(v1_space.high[:56], v0_space.high)
    assert demos.observation_space == v0_space
    # v0 is the env its datasets were recorded on, to the bit; v1 adds three values after them.
    assert np.array_equal(observed[v0], episode.observations)
    assert np.array_equal(observed[v1][:, :56], episode.observations)


@pytest.mark.parametrize("cls", [InMoovReachEnv, InMoovReachMovingEnv])
def test_observe_fingertip_appends_fruit_minus_fingertip(cls: type[InMoovReachEnv]) -> None:
    environment = cls(observe_fingertip=True)
    try:
        assert environment.observation_space.shape == (59,) and environment.observation_space.dtype == np.float32
        obs, info = environment.reset(seed=5)
        rng = np.random.default_rng(2)
        for _ in range(30):
            fruit, tip = environment.fruit_position, environment.fingertip_position()
            assert obs.dtype == np.float32 and obs.shape == (59,)
            assert np.array_equal(obs[:53], np.clip(environment.joint_positions(), LOWER, UPPER).astype(np.float32))
            assert np.array_equal(obs[53:56], fruit.astype(np.float32))
            assert np.array_equal(obs[56:], (fruit - tip).astype(np.float32))
            assert np.linalg.norm(fruit - tip) == info["distance"]
            obs, _, _, _, info = environment.step(rng.uniform(-1, 1, 53).astype(np.float32))
    finally:
        environment.close()
    with pytest.raises(DgacError, match="observe_fingertip"):
        InMoovReachEnv(observe_fingertip=1)  # type: ignore[arg-type]


def test_registered_ids_pick_the_observation() -> None:
    for env_id, size in ((INMOOV_REACH_V0_ID, 56), (INMOOV_REACH_MOVING_V0_ID, 56), (INMOOV_REACH_ID, 59), (INMOOV_REACH_MOVING_ID, 59)):
        environment = gym.make(env_id)
        try:
            assert environment.observation_space.shape == (size,), env_id
            assert environment.unwrapped.observe_fingertip == (size == 59)
            assert environment.spec is not None and environment.spec.max_episode_steps == 200
        finally:
            environment.close()
    assert gym.spec(INMOOV_REACH_V0_ID).kwargs == {} and gym.spec(INMOOV_REACH_MOVING_V0_ID).kwargs == {}


def test_the_reach_ball_holds_every_fingertip_position() -> None:
    environment = InMoovReachEnv(observe_fingertip=True)
    try:
        centre, radius = environment.reach_centre, environment.reach_radius
        assert centre is not None and radius is not None and 0.5 < radius < 2.0
    finally:
        environment.close()
    with RobotKinematics() as kinematics:
        rng = np.random.default_rng(3)
        # All 53 joints anywhere in their limits, and at their corners (the arm stretched).
        poses = [rng.uniform(LOWER, UPPER) for _ in range(300)]
        poses += [np.where(rng.random(53) < 0.5, LOWER, UPPER) for _ in range(100)]
        distances = np.array([np.linalg.norm(kinematics.fingertip_position(q) - centre) for q in poses])
    assert np.all(distances <= radius)
    assert distances.max() > 0.5 * radius  # the bound is a bound on this robot, not on anything


@pytest.mark.parametrize("cls", [InMoovReachEnv, InMoovReachMovingEnv])
def test_v1_observations_stay_inside_their_bounds(cls: type[InMoovReachEnv]) -> None:
    environment = cls(observe_fingertip=True)
    space = environment.observation_space
    assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high)) and np.all(space.low < space.high)
    rng = np.random.default_rng(4)
    try:
        for seed in range(16):
            obs, _ = environment.reset(seed=seed)
            assert obs in space
            # Half the episodes hold one random full push (the arm runs to its limits), half act at random.
            held = np.where(rng.random(53) < 0.5, -1.0, 1.0).astype(np.float32)
            for _ in range(25):
                action = held if seed % 2 else rng.uniform(-1, 1, 53).astype(np.float32)
                obs, *_ = environment.step(action)
                assert obs in space, (seed, obs[56:], space.low[56:], space.high[56:])
    finally:
        environment.close()
