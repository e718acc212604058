from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.policies import ActorCriticPolicy

from dgac.algorithms.ensembles import (
    DEFAULT_NET_ARCH,
    average_stacked_head,
    bounded_member_net_arch,
    ensemble_members,
    ensemble_net_arch,
    joined_net_arch,
    load_joined,
    load_stacked,
)
from dgac.algorithms.policies import ClippedMembersActorCriticPolicy
from dgac.errors import DgacError


def _policy(seed: int, net_arch: object, *, space: gym.spaces.Box | None = None, **kwargs: object) -> ActorCriticPolicy:
    torch.manual_seed(seed)
    observation_space = gym.spaces.Box(-1.0, 1.0, (5,), np.float32)
    action_space = space or gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    return ActorCriticPolicy(observation_space, action_space, lambda _: 1e-3, net_arch=net_arch, **kwargs)


def _means(policy: ActorCriticPolicy, observations: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():
        return policy.get_distribution(observations).distribution.mean


@pytest.mark.parametrize(
    ("member_arch", "activation"),
    [({"pi": [16, 8], "vf": [4]}, torch.nn.Tanh), ([6], torch.nn.ReLU), ({"pi": [7, 5, 3], "vf": [9, 9]}, torch.nn.Tanh)],
)
def test_the_joined_policy_acts_as_the_mean_of_its_members(member_arch: object, activation: type) -> None:
    members = [_policy(seed, member_arch, activation_fn=activation, log_std_init=-0.3) for seed in range(3)]
    joined = _policy(9, joined_net_arch(member_arch, 3), activation_fn=activation)
    load_joined(joined, members)
    observations = torch.randn(64, 5, generator=torch.Generator().manual_seed(0))
    average = torch.stack([_means(member, observations) for member in members]).mean(dim=0)
    torch.testing.assert_close(_means(joined, observations), average, rtol=0, atol=1e-6)
    # Everything beside the policy path is member 0's, bit for bit.
    with torch.no_grad():
        assert torch.equal(joined.predict_values(observations), members[0].predict_values(observations))
        assert torch.equal(joined.log_std, members[0].log_std)


def test_one_member_joined_is_that_member() -> None:
    member = _policy(1, {"pi": [8, 8], "vf": [8, 8]})
    joined = _policy(2, joined_net_arch({"pi": [8, 8], "vf": [8, 8]}, 1))
    load_joined(joined, [member])
    state = member.state_dict()
    assert all(torch.equal(joined.state_dict()[key], state[key]) for key in state)


def test_the_layers_are_stacked_then_block_diagonal_then_averaged() -> None:
    members = [_policy(seed, {"pi": [3, 2], "vf": [2]}) for seed in range(2)]
    joined = _policy(5, joined_net_arch({"pi": [3, 2], "vf": [2]}, 2))
    load_joined(joined, members)
    first, second = (m for m in joined.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear))
    own = [[m for m in member.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)] for member in members]
    assert torch.equal(first.weight, torch.cat([own[0][0].weight, own[1][0].weight]))
    assert torch.equal(second.weight[:2, :3], own[0][1].weight) and torch.equal(second.weight[2:, 3:], own[1][1].weight)
    assert not second.weight[:2, 3:].any() and not second.weight[2:, :3].any()
    head = joined.action_net.weight
    assert torch.equal(head[:, :2], members[0].action_net.weight / 2)
    torch.testing.assert_close(joined.action_net.bias, (members[0].action_net.bias + members[1].action_net.bias) / 2)


def test_net_arch_of_a_join_and_of_an_ensemble_of_bounded_members_and_back() -> None:
    assert joined_net_arch({"pi": [64, 64], "vf": [64, 64]}, 3) == {"pi": [192, 192], "vf": [64, 64]}
    assert joined_net_arch([32], 2) == {"pi": [64], "vf": [32]}
    preset = {"pi": [64, 64], "vf": [64, 64]}
    assert bounded_member_net_arch(preset, 6) == {"pi": [64, 64, 6], "vf": [64, 64]}
    assert ensemble_net_arch(preset, 3, 6) == {"pi": [192, 192, 18], "vf": [64, 64]}
    assert ensemble_net_arch([64, 64], 1, 6) == preset
    assert ensemble_members({"pi": [192, 192, 18], "vf": [64, 64]}, preset, 6) == 3
    assert ensemble_members(preset, None, 6) == 1
    assert ensemble_members(None, DEFAULT_NET_ARCH, 6) == 1
    for other in ({"pi": [192, 192], "vf": [64, 64]}, {"pi": [192, 192, 12], "vf": [64, 64]},
                  {"pi": [128, 64, 12], "vf": [64, 64]}, {"pi": [192, 192, 18], "vf": [32, 32]},
                  {"pi": [100, 100], "vf": [64, 64]}, {"pi": [192], "vf": [64, 64]}):
        assert ensemble_members(other, preset, 6) is None
    with pytest.raises(ValueError, match="members must be 1 or more, got 0"):
        joined_net_arch([64], 0)


def test_members_that_cannot_be_joined_are_refused() -> None:
    with pytest.raises(ValueError, match="gSDE"):
        load_joined(_policy(0, [4], use_sde=True), [_policy(0, [4], use_sde=True)])
    with pytest.raises(ValueError, match="member 1's network differs in shape"):
        load_joined(_policy(0, [8]), [_policy(0, [4]), _policy(1, [8])])
    with pytest.raises(ValueError, match=r"policy layer 0 of the joined policy is \(4, 5\), 2 members joined make \(8, 5\)"):
        load_joined(_policy(0, [4]), [_policy(0, [4]), _policy(1, [4])])
    sac = SAC("MlpPolicy", gym.make("Pendulum-v1"), seed=0).policy
    with pytest.raises(ValueError, match="only Gaussian actor-critic policies can be joined, got SACPolicy"):
        load_joined(_policy(0, [4]), [sac])  # type: ignore[list-item]


def test_members_must_share_their_observation_normaliser() -> None:
    from dgac.algorithms.policies import FixedObservationNormalizer

    def normalised(seed: int, mean: float, net_arch: object) -> ActorCriticPolicy:
        return _policy(
            seed, net_arch, features_extractor_class=FixedObservationNormalizer,
            features_extractor_kwargs={"mean": [mean] * 5, "std": [1.0] * 5},
        )

    with pytest.raises(ValueError, match="member 1's features_extractor.mean differs from member 0's"):
        load_joined(normalised(0, 0.0, [8]), [normalised(0, 0.0, [4]), normalised(1, 0.5, [4])])
    joined = normalised(2, 0.0, joined_net_arch([4], 2))
    load_joined(joined, [normalised(0, 0.0, [4]), normalised(1, 0.0, [4])])
    assert joined.features_extractor.mean.tolist() == [0.0] * 5


def _clipped(seed: int, net_arch: object, members: int, **kwargs: object) -> ClippedMembersActorCriticPolicy:
    torch.manual_seed(seed)
    return ClippedMembersActorCriticPolicy(
        gym.spaces.Box(-1.0, 1.0, (5,), np.float32), gym.spaces.Box(-1.0, 1.0, (2,), np.float32), lambda _: 1e-3,
        net_arch=net_arch, clipped_members=members, **kwargs,
    )


def test_clipped_members_act_as_the_mean_of_their_members_clipped_means() -> None:
    members = [_policy(seed, {"pi": [7, 5], "vf": [4]}, log_std_init=-0.3) for seed in range(3)]
    for member in members:  # heads large enough that many means leave [-1, 1]
        with torch.no_grad():
            member.action_net.weight.mul_(400.0)
    joined = _clipped(9, joined_net_arch({"pi": [7, 5], "vf": [4]}, 3), 3)
    load_stacked(joined, members)
    observations = torch.randn(256, 5, generator=torch.Generator().manual_seed(0))
    means = torch.stack([_means(member, observations) for member in members])
    assert 0.2 < float((means.abs() > 1).float().mean()) < 0.8
    torch.testing.assert_close(_means(joined, observations), means.clamp(-1, 1).mean(dim=0), rtol=0, atol=1e-6)
    with torch.no_grad():
        assert torch.equal(joined.predict_values(observations), members[0].predict_values(observations))
        assert torch.equal(joined.log_std, members[0].log_std)
        # The stacked head is block-diagonal: member k's rows read only member k's units.
        head = joined.action_net.weight
        assert head.shape == (6, 15) and torch.equal(head[2:4, 5:10], members[1].action_net.weight)
        assert not head[2:4, :5].any() and not head[2:4, 10:].any()
        # Averaged back, the head is load_joined's, the mean of the unclipped means.
        plain = _policy(3, joined_net_arch({"pi": [7, 5], "vf": [4]}, 3))
        load_joined(plain, members)
        weight, bias = average_stacked_head(head, joined.action_net.bias, 3)
        torch.testing.assert_close(weight, plain.action_net.weight, rtol=0, atol=1e-7)
        torch.testing.assert_close(bias, plain.action_net.bias, rtol=0, atol=1e-7)
    # Its optimizer steps every parameter it has, the stacked head's among them.
    optimised = {id(p) for group in joined.optimizer.param_groups for p in group["params"]}
    assert optimised == {id(p) for p in joined.parameters()}


def test_clipped_members_are_refused_where_they_cannot_be() -> None:
    for bad in (1, 0, 2.5, True):
        with pytest.raises(DgacError, match=f"clipped_members must be a whole number, 2 or more, got {bad!r}"):
            _clipped(0, [4], bad)  # type: ignore[arg-type]
    with pytest.raises(DgacError, match="gSDE"):
        _clipped(0, [8], 2, use_sde=True)
    with pytest.raises(DgacError, match="finite bounds"):
        ClippedMembersActorCriticPolicy(
            gym.spaces.Box(-1.0, 1.0, (5,), np.float32), gym.spaces.Box(-np.inf, np.inf, (2,), np.float32),
            lambda _: 1e-3, clipped_members=2,
        )
