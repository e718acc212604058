from __future__ import annotations

import pytest
import torch

from dgac.algorithms import get_preset
from dgac.data import Demonstrations
from dgac.envs import DemoCriticEnv
from dgac.pretraining import CriticPretrainSettings, build_policy, policy_kwargs_for
from dgac.pretraining.critic import CriticFrameSampler, pretrain_critic, value_targets


def fresh_policy(demos: Demonstrations, seed: int = 0):
    hp = get_preset("paper")
    return build_policy(demos, hp, policy_kwargs_for(demos, hp, normalize_observations=False), seed=seed)


def test_targets_bootstrap_only_truncated_episodes(tiny_demos: Demonstrations) -> None:
    env = DemoCriticEnv(tiny_demos, gamma=0.5, order="shuffled")
    batch = CriticFrameSampler(env, seed=0).sample(6)
    policy = fresh_policy(tiny_demos)
    with torch.no_grad():
        v_end = float(policy.predict_values(torch.tensor([[3.5, 30.5]])).item())
    targets = value_targets(policy, batch).numpy()
    expected = {  # (episode's first reward, G_t) -> target
        2.75: 2.75, 3.5: 3.5, 3.0: 3.0,                    # terminal episode: G_t only
        0.25: 0.25 + 0.125 * v_end, 2.5: 2.5 + 0.25 * v_end, 5.0: 5.0 + 0.5 * v_end,  # truncated
    }
    assert sorted(batch.returns_to_go.tolist()) == sorted(expected)
    for g, target in zip(batch.returns_to_go, targets, strict=True):
        assert target == pytest.approx(expected[float(g)], rel=1e-6)


def test_critic_fit_moves_only_the_value_path(tiny_demos: Demonstrations) -> None:
    policy = fresh_policy(tiny_demos)
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    env = DemoCriticEnv(tiny_demos, gamma=0.99, order="shuffled")
    settings = CriticPretrainSettings(epochs=3, steps_per_epoch=6, iterations=300, batch_size=0)
    losses = pretrain_critic(policy, env, settings, seed=0)
    assert len(losses) == 3
    assert losses[-1][1] < 0.01 * losses[0][0]
    after = policy.state_dict()
    for key, value in before.items():
        moved = not torch.equal(value, after[key])
        assert moved == key.startswith(("mlp_extractor.value_net", "value_net")), key


def test_critic_fit_is_deterministic(tiny_demos: Demonstrations) -> None:
    settings = CriticPretrainSettings(epochs=2, steps_per_epoch=8, iterations=3, batch_size=4)
    runs = []
    for _ in range(2):
        policy = fresh_policy(tiny_demos)
        pretrain_critic(policy, DemoCriticEnv(tiny_demos), settings, seed=5)
        runs.append(policy.state_dict())
    for key in runs[0]:
        assert torch.equal(runs[0][key], runs[1][key])
