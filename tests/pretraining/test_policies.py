from __future__ import annotations

import pytest
import torch
from stable_baselines3.common.utils import update_learning_rate

from dgac.data import Demonstrations
from dgac.pretraining import get_preset, policy_kwargs_for
from dgac.pretraining.pipeline import build_policy
from dgac.pretraining.policies import GroupScaledAdam


def test_group_scale_survives_sb3_learning_rate_updates() -> None:
    a = torch.nn.Parameter(torch.zeros(1))
    b = torch.nn.Parameter(torch.zeros(1))
    opt = GroupScaledAdam([{"params": [a], "lr_scale": 1.0}, {"params": [b], "lr_scale": 10 / 3}], lr=1.0)
    update_learning_rate(opt, 3e-4)  # what SB3 does before every update
    (a + b).sum().backward()
    opt.step()
    # Adam's first step moves each parameter by its learning rate.
    assert a.item() == pytest.approx(-3e-4, rel=1e-4)
    assert b.item() == pytest.approx(-1e-3, rel=1e-4)
    assert [g["lr"] for g in opt.param_groups] == [3e-4, 3e-4]


def test_paper_preset_policy_has_separate_value_rate(tiny_demos: Demonstrations) -> None:
    hp = get_preset("paper")
    policy = build_policy(tiny_demos, hp, policy_kwargs_for(tiny_demos, hp, normalize_observations=False), seed=0)
    policy_group, value_group = policy.optimizer.param_groups
    assert value_group["lr_scale"] == pytest.approx(1e-3 / 3e-4)
    value_ids = {id(p) for p in value_group["params"]}
    assert value_ids == {id(p) for p in [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]}
    assert len(policy_group["params"]) + len(value_group["params"]) == len(list(policy.parameters()))


def test_normalizer_uses_demo_statistics(pendulum_demos: Demonstrations) -> None:
    hp = get_preset("sb3")
    kwargs = policy_kwargs_for(pendulum_demos, hp, normalize_observations=True)
    policy = build_policy(pendulum_demos, hp, kwargs, seed=0)
    obs = torch.as_tensor(pendulum_demos.all_observations(), dtype=torch.float32)
    features = policy.extract_features(obs, policy.pi_features_extractor)
    torch.testing.assert_close(features.mean(0), torch.zeros(3), atol=1e-4, rtol=0)
    torch.testing.assert_close(features.std(0, unbiased=False), torch.ones(3), atol=1e-3, rtol=0)
