"""The off-policy phases: SAC / TD3 on E_pi, and twin Q regressed at the expert's actions."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dgac.algorithms import get_preset
from dgac.data import Demonstrations
from dgac.envs import DemoCriticEnv
from dgac.errors import DgacError
from dgac.pretraining import ActorPretrainSettings, CriticPretrainSettings, build_policy, policy_kwargs_for
from dgac.pretraining.critic import CriticFrameSampler
from dgac.pretraining.off_policy import build_off_policy_actor_model, pretrain_q_critic, q_targets


def fresh_policy(demos: Demonstrations, algo: str, seed: int = 0):
    hp = get_preset(None, algo)
    return build_policy(demos, hp, policy_kwargs_for(demos, hp, normalize_observations=False), seed=seed)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_actor_phase_runs_the_algorithm_on_e_pi_with_its_own_discount(tiny_demos: Demonstrations, algo: str) -> None:
    hp = get_preset(None, algo)
    settings = ActorPretrainSettings(n_envs=2, off_policy_steps=8, off_policy_gradient_steps=3)
    model = build_off_policy_actor_model(tiny_demos, settings, hp, hp.policy_kwargs(), seed=0)
    assert type(model).__name__ == algo.upper()
    assert model.gamma == 0.0 and model.gradient_steps == 3 and model.n_envs == 2
    assert model.buffer_size == 8 and model.learning_rate == hp.learning_rate
    assert model.env.envs[0].unwrapped.similarity.name == "gaussian"
    assert (model.action_noise is not None) == (algo == "td3")


@pytest.mark.parametrize(("sigma", "expected"), [(None, 0.5), (0.3, 0.3)])
def test_off_policy_learners_take_the_wider_kernel_unless_one_is_given(tiny_demos: Demonstrations, sigma, expected) -> None:
    hp = get_preset(None, "td3")
    settings = ActorPretrainSettings(n_envs=1, off_policy_steps=8, sigma=sigma)
    model = build_off_policy_actor_model(tiny_demos, settings, hp, hp.policy_kwargs(), seed=0)
    assert model.env.envs[0].unwrapped.similarity.sigma == expected


@pytest.mark.parametrize(("off_policy_ent_coef", "expected"), [(None, 0.01), ("auto_0.3", 0.3)])
def test_sac_learns_pi_prime_with_a_small_entropy_weight(tiny_demos: Demonstrations, off_policy_ent_coef, expected) -> None:
    hp = get_preset(None, "sac")
    settings = ActorPretrainSettings(n_envs=1, off_policy_steps=8, off_policy_ent_coef=off_policy_ent_coef)
    model = build_off_policy_actor_model(tiny_demos, settings, hp, hp.policy_kwargs(), seed=0)
    assert model.log_ent_coef.exp().item() == pytest.approx(expected)
    assert hp.ent_coef == "auto"  # the target's preset (fine-tuning's) is not changed


def test_off_policy_ent_coef_is_checked() -> None:
    with pytest.raises(DgacError, match=r"^actor.off_policy_ent_coef must be 'auto', 'auto_X' \(X > 0\) or a number X >= 0, got 'x'$"):
        ActorPretrainSettings(off_policy_ent_coef="x")


def test_sigma_must_be_positive() -> None:
    with pytest.raises(DgacError, match=r"^actor.sigma must be positive \(or none for the algorithm family's\), got 0.0$"):
        ActorPretrainSettings(sigma=0.0)


def test_the_likelihood_similarity_is_refused_for_off_policy(tiny_demos: Demonstrations) -> None:
    hp = get_preset(None, "sac")
    settings = ActorPretrainSettings(similarity="likelihood", n_envs=1)
    with pytest.raises(DgacError, match=r"^the 'likelihood' similarity needs an on-policy Gaussian policy; use --actor-similarity gaussian with sac$"):
        build_off_policy_actor_model(tiny_demos, settings, hp, hp.policy_kwargs(), seed=0)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_q_targets_bootstrap_truncated_episodes_with_the_actors_action(tiny_demos: Demonstrations, algo: str) -> None:
    env = DemoCriticEnv(tiny_demos, gamma=0.5, order="shuffled")
    batch = CriticFrameSampler(env, seed=0).sample(6)
    critic, actor = fresh_policy(tiny_demos, algo), fresh_policy(tiny_demos, algo, seed=1)
    # Each frame carries the expert's action at its state: a_t = 0.5 t, s_t = (t + offset, 10 t + offset).
    np.testing.assert_allclose(batch.actions[:, 0], 0.5 * np.round(batch.observations[:, 1] / 10, 0), atol=1e-6)
    end = torch.tensor([[3.5, 30.5]])
    with torch.no_grad():
        q_end = float(torch.cat(critic.critic(end, actor(end, deterministic=True)), 1).min())
    targets = q_targets(critic, actor, batch).numpy()
    expected = {  # G_t -> target
        2.75: 2.75, 3.5: 3.5, 3.0: 3.0,  # terminal episode: G_t only
        0.25: 0.25 + 0.125 * q_end, 2.5: 2.5 + 0.25 * q_end, 5.0: 5.0 + 0.5 * q_end,  # truncated
    }
    assert sorted(batch.returns_to_go.tolist()) == sorted(expected)
    for g, target in zip(batch.returns_to_go, targets, strict=True):
        assert target == pytest.approx(expected[float(g)], rel=1e-5)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_q_fit_moves_only_the_critic_and_copies_it_into_the_target(tiny_demos: Demonstrations, algo: str) -> None:
    policy, actor = fresh_policy(tiny_demos, algo), fresh_policy(tiny_demos, algo, seed=1)
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    env = DemoCriticEnv(tiny_demos, gamma=0.99, order="shuffled")
    settings = CriticPretrainSettings(epochs=2, steps_per_epoch=6, iterations=150, batch_size=0)
    losses = pretrain_q_critic(policy, actor, env, settings, seed=0)
    assert len(losses) == 2
    # Each round fits its targets (which move between rounds with the bootstrap Q(s_T, mu'(s_T))).
    for before_round, after_round in losses:
        assert after_round < 0.05 * before_round
    after = policy.state_dict()
    for key, value in before.items():
        moved = not torch.equal(value, after[key])
        assert moved == key.startswith(("critic.qf", "critic_target.qf")), key
    for key in after:
        if key.startswith("critic."):
            assert torch.equal(after[key], after["critic_target." + key[len("critic."):]]), key


def test_q_fit_is_deterministic(tiny_demos: Demonstrations) -> None:
    settings = CriticPretrainSettings(epochs=2, steps_per_epoch=8, iterations=2, batch_size=4)
    runs = []
    for _ in range(2):
        policy = fresh_policy(tiny_demos, "sac")
        pretrain_q_critic(policy, fresh_policy(tiny_demos, "sac", seed=1), DemoCriticEnv(tiny_demos), settings, seed=5)
        runs.append(policy.state_dict())
    for key in runs[0]:
        assert torch.equal(runs[0][key], runs[1][key])
