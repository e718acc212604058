"""The actor phase runs SB3's PPO on E_pi; check its advantages against eq. 5 by hand."""

from __future__ import annotations

import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from dgac.algorithms import get_preset
from dgac.algorithms.stock_zip import saving_class
from dgac.algorithms.value_fit import PPOWithValueFit
from dgac.data import Demonstrations
from dgac.errors import DgacError, DgacWarning
from dgac.pretraining import (
    ActorPretrainSettings,
    CriticPretrainSettings,
    PretrainSettings,
    policy_kwargs_for,
    pretrain,
)
from dgac.pretraining.actor import build_actor_model, make_actor_env
from tests.conftest import OBS_SPACE, three_step_episode


@pytest.mark.parametrize("episode", [0, 1])
def test_gae_on_three_step_demo_matches_eq5(tiny_demos: Demonstrations, episode: int) -> None:
    hp = get_preset("paper")  # lambda 0.97
    # The paper's discount, so that eq. 5 is checked with every term alive.
    settings = ActorPretrainSettings(steps_per_epoch=3, n_envs=1, sigma=0.5, gamma=0.99)
    seed = next(s for s in range(100) if make_actor_env(tiny_demos, settings).reset(seed=s)[1]["demo_episode"] == episode)
    model = build_actor_model(
        tiny_demos, settings, hp, policy_kwargs_for(tiny_demos, hp, normalize_observations=False), seed=seed
    )
    model.env.seed(seed)
    model._setup_learn(total_timesteps=3)
    model.collect_rollouts(model.env, model._init_callback(None), model.rollout_buffer, n_rollout_steps=3)
    buf = model.rollout_buffer
    demo = tiny_demos.episodes[episode]
    np.testing.assert_allclose(buf.observations[:, 0], demo.observations[:3], rtol=0, atol=1e-6)

    with torch.no_grad():
        values = model.policy.predict_values(torch.as_tensor(np.array(demo.observations), dtype=torch.float32)).numpy()[:, 0]
    np.testing.assert_allclose(buf.values[:, 0], values[:3], rtol=1e-5, atol=1e-6)
    # E_pi's reward for each sampled action: kernel(a_t, a^D_t) * minmax(r^D_t) (eq. 1).
    env = make_actor_env(tiny_demos, settings)
    clipped = np.clip(buf.actions[:, 0], -2, 2)
    rewards = np.array(
        [env.similarity(demo.observations[t], clipped[t], demo.actions[t]) * env.reward_transform(demo.rewards[t])
         for t in range(3)]
    )
    gamma, lam = settings.gamma, hp.gae_lambda
    if not demo.terminated:
        rewards[2] += gamma * values[3]  # SB3 bootstraps a truncated end through the reward
    np.testing.assert_allclose(buf.rewards[:, 0], rewards, rtol=1e-5)
    # Eq. 5 by hand: delta_t = r_t + gamma V(s_{t+1}) - V(s_t), the episode's end has no successor.
    next_values = np.array([values[1], values[2], 0.0])
    deltas = rewards + gamma * next_values - values[:3]
    advantages = np.array([
        deltas[0] + gamma * lam * deltas[1] + (gamma * lam) ** 2 * deltas[2],
        deltas[1] + gamma * lam * deltas[2],
        deltas[2],
    ])
    np.testing.assert_allclose(buf.advantages[:, 0], advantages, rtol=1e-5, atol=1e-6)


def test_actor_phase_uses_its_own_discount(tiny_demos: Demonstrations) -> None:
    hp = get_preset("paper")
    kwargs = policy_kwargs_for(tiny_demos, hp, normalize_observations=False)
    model = build_actor_model(tiny_demos, ActorPretrainSettings(steps_per_epoch=8, n_envs=2), hp, kwargs, seed=0)
    assert model.gamma == 0.0 and model.n_steps == 4 and model.batch_size == 8
    assert model.gae_lambda == hp.gae_lambda and model.target_kl == ActorPretrainSettings().target_kl


def test_on_policy_family_learns_its_actor_with_ppo_by_default(pendulum_demos: Demonstrations) -> None:
    """A2C's and TRPO's pi' is PPO's (paper preset, same network) tensor for tensor; ``target`` runs them instead."""
    small = dict(
        actor=ActorPretrainSettings(epochs=1, steps_per_epoch=400, n_envs=2),
        critic=CriticPretrainSettings(epochs=1, steps_per_epoch=400, iterations=2),
    )
    reference = pretrain(
        pendulum_demos, PretrainSettings(**small, method="paper"), get_preset(None, "ppo"), seed=5
    ).actor.state_dict()
    for algo in ("a2c", "trpo"):
        nets = pretrain(pendulum_demos, PretrainSettings(**small, method="paper"), get_preset(None, algo), seed=5)
        assert nets.settings.actor.learner == "ppo"
        actor = nets.actor.state_dict()
        assert sorted(actor) == sorted(reference)
        assert all(torch.equal(actor[k], reference[k]) for k in reference)
        own_settings = {**small, "actor": replace(small["actor"], learner="target")}
        own = pretrain(pendulum_demos, PretrainSettings(**own_settings, method="paper"), get_preset(None, algo), seed=5)
        assert own.settings.actor.learner == "target"
        assert not torch.equal(own.actor.state_dict()["action_net.weight"], reference["action_net.weight"])


def test_ppo_cannot_learn_an_off_policy_actor(pendulum_demos: Demonstrations) -> None:
    settings = PretrainSettings(actor=ActorPretrainSettings(learner="ppo"))
    with pytest.raises(DgacError, match="actor.learner 'ppo' cannot pre-train sac's actor"):
        pretrain(pendulum_demos, settings, get_preset(None, "sac"), seed=0)
    with pytest.raises(DgacError, match="actor.learner must be one of ppo, target"):
        ActorPretrainSettings(learner="a2c")


def test_actor_phase_kl_bound_is_its_own(pendulum_demos: Demonstrations) -> None:
    """PPO and TRPO in E_pi get ``actor.target_kl`` (None: the preset's); A2C has no KL bound."""
    def actor_kl(algo: str, **changes: object) -> float | None:
        settings = ActorPretrainSettings(epochs=1, steps_per_epoch=400, n_envs=2, **changes)
        hp = get_preset("paper", algo)
        model = build_actor_model(pendulum_demos, settings, hp, policy_kwargs_for(pendulum_demos, hp,
                                  normalize_observations=False), seed=0)
        return getattr(model, "target_kl", "none")

    assert ActorPretrainSettings().target_kl == 0.05
    assert actor_kl("ppo") == 0.05 and actor_kl("trpo") == 0.05
    assert actor_kl("ppo", target_kl=None) == get_preset("paper", "ppo").target_kl == 0.01
    assert actor_kl("ppo", target_kl=0.2) == 0.2
    assert actor_kl("a2c") == "none"
    with pytest.raises(DgacError, match=r"actor.target_kl must be positive \(or none for the preset's\), got 0"):
        ActorPretrainSettings(target_kl=0)


def test_actor_phase_initial_std_is_in_normalised_action_units(pendulum_demos: Demonstrations) -> None:
    """Pendulum's torque lies in [-2, 2], so 0.3 normalised units is a std of 0.6 torque units."""
    def start_log_std(algo: str, **changes: object) -> torch.Tensor:
        settings = ActorPretrainSettings(epochs=1, steps_per_epoch=400, n_envs=2, **changes)
        hp = get_preset("paper", algo)
        model = build_actor_model(pendulum_demos, settings, hp, policy_kwargs_for(pendulum_demos, hp,
                                  normalize_observations=False), seed=0)
        return model.policy.log_std.detach()

    assert torch.equal(start_log_std("ppo"), torch.full((1,), get_preset("paper").log_std_init))
    for algo in ("ppo", "a2c", "trpo"):
        torch.testing.assert_close(start_log_std(algo, initial_std=0.3), torch.log(torch.tensor([0.6])))
    with pytest.raises(DgacError, match=r"actor.initial_std must be positive \(or none for the preset's\), got -1"):
        ActorPretrainSettings(initial_std=-1)


def test_actor_phase_warns_when_the_preset_std_spans_the_action_range(pendulum_demos: Demonstrations) -> None:
    """Humanoid-v5's case: actions in [-0.4, 0.4] against the preset's std 0.61 (1.52 normalised units)."""
    narrow = gym.spaces.Box(-0.4, 0.4, (1,), np.float32)
    episodes = [{**three_step_episode(terminated=True), "actions": np.array([[0.0], [0.1], [0.2]])}]
    demos = Demonstrations.from_arrays(episodes=episodes, observation_space=OBS_SPACE, action_space=narrow)
    hp = get_preset("paper")

    def build(demos: Demonstrations, **changes: object) -> None:
        settings = ActorPretrainSettings(epochs=1, steps_per_epoch=400, n_envs=2, **changes)
        build_actor_model(demos, settings, hp, policy_kwargs_for(demos, hp, normalize_observations=False), seed=0)

    with pytest.warns(DgacWarning, match=r"std of 1\.52 in normalised action units .* kernel \(sigma 0\.2\)"):
        build(demos)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DgacWarning)
        build(demos, initial_std=0.6)
        build(pendulum_demos)  # 0.61 over Pendulum's half range 2: 0.30


def test_actor_phase_fits_its_auxiliary_critic_in_the_joint_step_unless_asked(tiny_demos: Demonstrations) -> None:
    """``paper`` has a separate value loop; E_pi's PPO takes SB3's joint step unless ``value_loop``."""
    hp = get_preset("paper")
    assert (hp.value_epochs, hp.vf_coef) == (80, 0.0)
    kwargs = policy_kwargs_for(tiny_demos, hp, normalize_observations=False)

    def learner(**changes: object) -> PPO:
        settings = ActorPretrainSettings(steps_per_epoch=8, n_envs=2, **changes)
        model = build_actor_model(tiny_demos, settings, hp, kwargs, seed=0)
        assert isinstance(model, PPO)
        return model

    joint = learner()
    assert type(joint) is saving_class(PPO) and joint.vf_coef == 0.5
    looped = learner(value_loop=True)
    assert type(looped) is saving_class(PPOWithValueFit) and looped.value_epochs == 80 and looped.vf_coef == 0.0
