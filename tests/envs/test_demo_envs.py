"""E_pi and E_v: replay, rewards (both similarity modes), episode ends, env checkers."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.policies import ActorCriticPolicy

from dgac.data import Demonstrations
from dgac.envs import DEMO_ACTOR_ID, DEMO_CRITIC_ID, DemoActorEnv, DemoCriticEnv
from dgac.errors import DgacError


def rollout(env: gym.Env, actions: list[np.ndarray], seed: int) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    steps = [(obs, None, False, False, info)]
    for action in actions:
        steps.append(env.step(action))
        if steps[-1][2] or steps[-1][3]:
            break
    return steps


def episode_index(env: DemoActorEnv | DemoCriticEnv, seed: int) -> int:
    return int(env.reset(seed=seed)[1]["demo_episode"])


def seed_for(env: DemoActorEnv | DemoCriticEnv, wanted: int) -> int:
    return next(s for s in range(100) if episode_index(env, s) == wanted)


def test_actor_env_replays_demo_whatever_the_action(tiny_demos: Demonstrations) -> None:
    env = DemoActorEnv(tiny_demos)
    seed = seed_for(env, 0)
    a = rollout(env, [np.array([2.0])] * 3, seed)
    b = rollout(env, [np.array([-2.0])] * 3, seed)
    for (obs_a, *_), (obs_b, *_) in zip(a, b, strict=True):
        np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(np.stack([s[0] for s in a]), tiny_demos.episodes[0].observations)


def test_actor_env_pays_gaussian_kernel_times_minmax_reward(tiny_demos: Demonstrations) -> None:
    env = DemoActorEnv(tiny_demos, similarity_kwargs={"sigma": 0.5})
    seed = seed_for(env, 0)
    env.reset(seed=seed)
    # Step 0: expert action 0, agent 1 -> normalised distance 1/2 on [-2, 2];
    # kernel exp(-(1/2)^2 / (2 * 0.5^2)) = exp(-1/2). Dataset rewards span [-1, 5], so
    # g(1) = (1 - -1) / 6 = 1/3.
    _, reward, *_ = env.step(np.array([1.0], np.float32))
    assert reward == pytest.approx(math.exp(-0.5) / 3, rel=1e-12)
    # Step 1: expert action 0.5, agent matches it exactly -> kernel 1; g(2) = 1/2.
    _, reward, *_ = env.step(np.array([0.5], np.float32))
    assert reward == pytest.approx(0.5, rel=1e-12)
    # Step 2: actions outside the bounds are clipped first: agent 7 -> 2, expert 1,
    # distance 1/2; g(3) = 2/3.
    _, reward, *_ = env.step(np.array([7.0], np.float32))
    assert reward == pytest.approx(math.exp(-0.5) * 2 / 3, rel=1e-12)


def test_actor_env_raw_reward_is_papers_product(tiny_demos: Demonstrations) -> None:
    env = DemoActorEnv(tiny_demos, similarity_kwargs={"sigma": 0.5}, reward_transform="raw")
    env.reset(seed=seed_for(env, 1))
    _, reward, *_ = env.step(np.array([1.0], np.float32))
    assert reward == pytest.approx(-math.exp(-0.5), rel=1e-12)  # r^D_0 = -1


def test_actor_env_exact_likelihood_mode(tiny_demos: Demonstrations) -> None:
    env = DemoActorEnv(tiny_demos, similarity="likelihood", reward_transform="raw")
    env.reset(seed=seed_for(env, 0))
    with pytest.raises(DgacError, match="needs the agent's policy"):
        env.step(np.array([0.0], np.float32))
    torch.manual_seed(0)
    policy = ActorCriticPolicy(tiny_demos.observation_space, tiny_demos.action_space, lambda _: 1e-3, log_std_init=-0.3)
    env.set_policy(policy)
    env.reset(seed=seed_for(env, 0))
    for t in range(3):
        obs = tiny_demos.episodes[0].observations[t]
        with torch.no_grad():
            mean = policy.get_distribution(torch.as_tensor(np.array(obs[None]), dtype=torch.float32)).distribution.mean
        std = math.exp(-0.3)
        expert = tiny_demos.episodes[0].actions[t, 0]
        density = math.exp(-((expert - float(mean[0, 0])) ** 2) / (2 * std**2)) / (std * math.sqrt(2 * math.pi))
        # The sampled action is irrelevant in this mode.
        _, reward, *_ = env.step(np.array([(-1.0) ** t * 2.0], np.float32))
        assert reward == pytest.approx(density * tiny_demos.episodes[0].rewards[t], rel=1e-5)


@pytest.mark.parametrize(("episode", "terminated"), [(0, True), (1, False)])
def test_actor_env_terminal_vs_truncated(tiny_demos: Demonstrations, episode: int, terminated: bool) -> None:
    env = DemoActorEnv(tiny_demos)
    steps = rollout(env, [np.zeros(1, np.float32)] * 5, seed_for(env, episode))
    assert len(steps) == 4  # reset + three steps, then the episode is over
    assert [s[2] for s in steps[1:]] == [False, False, terminated]
    assert [s[3] for s in steps[1:]] == [False, False, not terminated]
    with pytest.raises(DgacError, match="call reset"):
        env.step(np.zeros(1, np.float32))


def test_unfinished_recording_counts_as_truncated() -> None:
    demos = Demonstrations.from_arrays(
        episodes=[{"observations": np.zeros((3, 1)), "actions": np.zeros((2, 1)), "rewards": [1, 1],
                   "terminations": [0, 0], "truncations": [0, 0]}],
        observation_space=gym.spaces.Box(-1, 1, (1,)),
        action_space=gym.spaces.Box(-1, 1, (1,)),
    )
    steps = rollout(DemoActorEnv(demos), [np.zeros(1, np.float32)] * 2, 0)
    assert (steps[-1][2], steps[-1][3]) == (False, True)


def test_actor_env_reset_is_seeded(tiny_demos: Demonstrations) -> None:
    env = DemoActorEnv(tiny_demos)
    first = [episode_index(env, s) for s in range(20)]
    assert first == [episode_index(env, s) for s in range(20)]
    assert set(first) == {0, 1}


def test_critic_env_sequential_targets(tiny_demos: Demonstrations) -> None:
    env = DemoCriticEnv(tiny_demos, gamma=0.5, order="sequential")
    steps = rollout(env, [np.zeros(0, np.float32)] * 5, seed_for(env, 1))
    assert env.action_space.shape == (0,)
    # Rewards r^v_{t+1} = r^D_t (eq. 2), in demo order.
    assert [s[1] for s in steps[1:]] == [-1.0, 0.0, 5.0]
    infos = [s[4] for s in steps]
    # Truncated episode: G = (-1 + 0 + 1.25, 0 + 2.5, 5) and weights gamma^(T-t) on V(s_T).
    assert [i["return_to_go"] for i in infos[:3]] == [0.25, 2.5, 5.0]
    assert [i["bootstrap_discount"] for i in infos[:3]] == [0.125, 0.25, 0.5]
    assert [i["has_target"] for i in infos] == [True, True, True, False]
    np.testing.assert_array_equal(infos[0]["final_observation"], [3.5, 30.5])
    assert (steps[-1][2], steps[-1][3]) == (False, True)


def test_critic_env_terminal_episode_does_not_bootstrap(tiny_demos: Demonstrations) -> None:
    env = DemoCriticEnv(tiny_demos, gamma=0.5)
    steps = rollout(env, [np.zeros(0, np.float32)] * 5, seed_for(env, 0))
    assert [s[4]["return_to_go"] for s in steps[:3]] == [2.75, 3.5, 3.0]
    assert [s[4]["bootstrap_discount"] for s in steps[:3]] == [0.0, 0.0, 0.0]
    assert (steps[-1][2], steps[-1][3]) == (True, False)


def test_critic_env_shuffled_visits_every_frame_once(tiny_demos: Demonstrations) -> None:
    env = DemoCriticEnv(tiny_demos, gamma=0.5, order="shuffled")
    steps = rollout(env, [np.zeros(0, np.float32)] * 10, seed=3)
    frames = [(s[4]["demo_episode"], s[4]["demo_step"]) for s in steps if s[4]["has_target"]]
    assert sorted(frames) == [(e, t) for e in (0, 1) for t in range(3)]
    other = rollout(env, [np.zeros(0, np.float32)] * 10, seed=4)
    assert frames != [(s[4]["demo_episode"], s[4]["demo_step"]) for s in other if s[4]["has_target"]]
    assert steps[-1][3] and not steps[-1][4]["has_target"]
    again = rollout(env, [np.zeros(0, np.float32)] * 10, seed=3)
    assert frames == [(s[4]["demo_episode"], s[4]["demo_step"]) for s in again if s[4]["has_target"]]


def test_bad_settings_are_one_line_errors(tiny_demos: Demonstrations) -> None:
    with pytest.raises(DgacError, match=r"^unknown similarity 'cosine'; choose one of gaussian, likelihood$"):
        DemoActorEnv(tiny_demos, similarity="cosine")
    with pytest.raises(DgacError, match=r"^unknown reward transform 'log'; choose one of minmax, raw$"):
        DemoActorEnv(tiny_demos, reward_transform="log")
    with pytest.raises(DgacError, match=r"^unknown frame order 'random'"):
        DemoCriticEnv(tiny_demos, order="random")


@pytest.mark.parametrize("env_id", [DEMO_ACTOR_ID, DEMO_CRITIC_ID])
def test_env_checkers(tiny_demos: Demonstrations, pendulum_demos: Demonstrations, env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # infinite observation bounds are legitimate here
        for demos in (tiny_demos, pendulum_demos):
            env = gym.make(env_id, demos=demos)
            gym_check_env(env.unwrapped)
            sb3_check_env(env.unwrapped, warn=False)
            gym_check_env(env)


def test_registered_env_loads_a_dataset_path(tmp_path, tiny_demos: Demonstrations) -> None:
    from dgac.data import save_demonstrations

    path = save_demonstrations(tiny_demos, tmp_path / "demos")
    env = gym.make(DEMO_ACTOR_ID, demos=str(path))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2,)
