from __future__ import annotations

import pytest
import torch
from stable_baselines3.common.utils import update_learning_rate

from dgac.algorithms import get_preset
from dgac.algorithms.policies import ValueScaledAdam
from dgac.data import Demonstrations
from dgac.pretraining import policy_kwargs_for
from dgac.pretraining.pipeline import build_policy


def test_the_value_scale_survives_sb3_learning_rate_updates() -> None:
    a = torch.nn.Parameter(torch.zeros(1))
    b = torch.nn.Parameter(torch.zeros(1))
    opt = ValueScaledAdam([a, b], value_params=[b], value_lr_scale=10 / 3, lr=1.0)
    update_learning_rate(opt, 3e-4)  # what SB3 does before every update
    (a + b).sum().backward()
    opt.step()
    # Adam's first step moves each parameter by its learning rate.
    assert a.item() == pytest.approx(-3e-4, rel=1e-4)
    assert b.item() == pytest.approx(-1e-3, rel=1e-4)
    # One group at the schedule's rate, as SB3's own optimizer has.
    assert [g["lr"] for g in opt.param_groups] == [3e-4]
    assert opt.param_groups[0]["params"] == [a, b]


def test_paper_preset_policy_has_separate_value_rate_in_one_group(tiny_demos: Demonstrations) -> None:
    hp = get_preset("paper")
    policy = build_policy(tiny_demos, hp, policy_kwargs_for(tiny_demos, hp, normalize_observations=False), seed=0)
    assert isinstance(policy.optimizer, ValueScaledAdam)
    assert policy.optimizer.value_lr_scale == pytest.approx(1e-3 / 3e-4)
    (group,) = policy.optimizer.param_groups
    assert group["params"] == list(policy.parameters())
    value = [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]
    assert {id(p) for p in policy.value_parameters()} == {id(p) for p in value}
    # A stock Adam over the same policy takes its state.
    policy.optimizer.zero_grad()
    policy.predict_values(torch.zeros(2, *tiny_demos.observation_space.shape)).sum().backward()
    policy.optimizer.step()
    stock = torch.optim.Adam(policy.parameters(), lr=1.0)
    stock.load_state_dict(policy.optimizer.state_dict())
    assert stock.state_dict()["state"].keys() == policy.optimizer.state_dict()["state"].keys()


def test_normalizer_uses_demo_statistics(pendulum_demos: Demonstrations) -> None:
    hp = get_preset("sb3")
    kwargs = policy_kwargs_for(pendulum_demos, hp, normalize_observations=True)
    policy = build_policy(pendulum_demos, hp, kwargs, seed=0)
    obs = torch.as_tensor(pendulum_demos.all_observations(), dtype=torch.float32)
    features = policy.extract_features(obs, policy.pi_features_extractor)
    torch.testing.assert_close(features.mean(0), torch.zeros(3), atol=1e-4, rtol=0)
    torch.testing.assert_close(features.std(0, unbiased=False), torch.ones(3), atol=1e-3, rtol=0)


# ---------------------------------------------------- the anchored SAC / TD3 actor loss
def _td3(preset: str, seed: int = 0):
    return _off_policy("td3", preset, seed)


def _off_policy(algo: str, preset: str, seed: int = 0):
    import gymnasium as gym

    from dgac.algorithms import get_adapter

    hp = get_preset(preset, algo)
    return get_adapter(algo).build(gym.make("Pendulum-v1"), hp, hp.policy_kwargs(), seed=seed)


def test_the_anchored_q1_forward_is_td3_plus_bc_with_the_prior_in_place_of_the_data() -> None:
    from dgac.algorithms.policies import AnchoredTD3Policy

    model = _td3("sb3:actor_anchor_alpha=0.5")
    policy = model.policy
    assert isinstance(policy, AnchoredTD3Policy)
    generator = torch.Generator().manual_seed(0)
    obs = torch.randn(32, 3, generator=generator)
    actions = torch.rand(32, 1, generator=generator) * 2 - 1
    q = policy.critic.q_networks[0](torch.cat([obs, actions], dim=1))
    prior = policy.actor_prior(obs)
    expected = q - q.abs().mean() / 0.5 * ((actions - prior) ** 2).mean(dim=1, keepdim=True)
    torch.testing.assert_close(policy.critic.q1_forward(obs, actions), expected, rtol=0, atol=0)
    # At the prior's own actions there is nothing to pay, and the critic's own
    # forward (its loss, the targets) is SB3's.
    torch.testing.assert_close(policy.critic.q1_forward(obs, prior), q_at(policy, obs, prior), rtol=0, atol=0)
    torch.testing.assert_close(policy.critic(obs, actions)[0], q, rtol=0, atol=0)
    torch.testing.assert_close(policy.critic_target.q1_forward(obs, actions), q_target(policy, obs, actions))
    # Only the actor's action carries a gradient: the weight and the prior are constants.
    ours = actions.clone().requires_grad_(True)
    policy.critic.q1_forward(obs, ours).sum().backward()
    theirs = actions.clone().requires_grad_(True)
    q = q_at(policy, obs, theirs)
    (q - q.detach().abs().mean() / 0.5 * ((theirs - prior.detach()) ** 2).mean(dim=1, keepdim=True)).sum().backward()
    torch.testing.assert_close(ours.grad, theirs.grad)
    with_weight_gradient = actions.clone().requires_grad_(True)
    q = q_at(policy, obs, with_weight_gradient)
    (q - q.abs().mean() / 0.5 * ((with_weight_gradient - prior.detach()) ** 2).mean(dim=1, keepdim=True)).sum().backward()
    assert not torch.allclose(ours.grad, with_weight_gradient.grad)


def q_at(policy, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    return policy.critic.q_networks[0](torch.cat([obs, actions], dim=1))


def q_target(policy, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    return policy.critic_target.q_networks[0](torch.cat([obs, actions], dim=1))


@pytest.mark.parametrize("anchor_filter", ["q", "twin-q"])
def test_the_td3_filters_anchor_only_where_the_critic_may_rate_the_prior_higher(anchor_filter: str) -> None:
    policy = _td3(f"sb3:actor_anchor_alpha=0.5,actor_anchor_filter={anchor_filter}").policy
    generator = torch.Generator().manual_seed(1)
    obs = torch.randn(64, 3, generator=generator)
    actions = torch.rand(64, 1, generator=generator) * 2 - 1
    q, prior = q_at(policy, obs, actions), policy.actor_prior(obs)
    if anchor_filter == "q":
        higher = (q_at(policy, obs, prior) > q).to(q.dtype)
    else:
        both = [torch.cat([net(torch.cat([obs, a], dim=1)) for net in policy.critic.q_networks], dim=1) for a in (prior, actions)]
        higher = (both[0].max(dim=1, keepdim=True).values >= both[1].min(dim=1, keepdim=True).values).to(q.dtype)
    assert 0 < higher.sum() < len(higher)  # both kinds of state are in the batch
    expected = q - q.abs().mean() / 0.5 * higher * ((actions - prior) ** 2).mean(dim=1, keepdim=True)
    torch.testing.assert_close(policy.critic.q1_forward(obs, actions), expected, rtol=0, atol=0)


@pytest.mark.parametrize("anchor_filter", ["none", "q", "twin-q"])
def test_the_anchored_sac_critic_pulls_the_actors_mean_only_where_the_actor_loss_calls_it(anchor_filter: str) -> None:
    from dgac.algorithms.policies import AnchoredSACPolicy

    policy = _off_policy("sac", f"sb3:actor_anchor_alpha=0.5,actor_anchor_filter={anchor_filter}").policy
    assert isinstance(policy, AnchoredSACPolicy)
    with torch.no_grad():  # an actor that has moved from its start
        policy.actor.mu.bias.add_(0.3)
    generator = torch.Generator().manual_seed(0)
    obs = torch.randn(64, 3, generator=generator)
    actions = torch.rand(64, 1, generator=generator) * 2 - 1

    def plain(a: torch.Tensor) -> torch.Tensor:
        return torch.cat([net(torch.cat([obs, a], dim=1)) for net in policy.critic.q_networks], dim=1)

    values = plain(actions)
    # The critic's loss (the replay buffer's actions, no gradient) and the target are SB3's.
    torch.testing.assert_close(torch.cat(policy.critic(obs, actions), dim=1), values, rtol=0, atol=0)
    torch.testing.assert_close(
        torch.cat(policy.critic_target(obs, actions.clone().requires_grad_(True)), dim=1),
        torch.cat([net(torch.cat([obs, actions], dim=1)) for net in policy.critic_target.q_networks], dim=1),
    )
    with torch.no_grad():
        prior = policy.actor_prior(obs, deterministic=True)
        mean = policy.actor(obs, deterministic=True)
    assert float(((mean - prior) ** 2).mean()) > 0.01
    if anchor_filter == "twin-q":
        distinct = plain(prior).max(dim=1, keepdim=True).values >= plain(mean).min(dim=1, keepdim=True).values
        # Held wherever the plain Q-filter holds, and where the twins disagree too.
        assert bool((distinct >= (plain(prior).min(dim=1, keepdim=True).values > plain(mean).min(dim=1, keepdim=True).values)).all())
        # With twins that agree it is the Q-filter, ties held.
        policy.critic.q_networks[1].load_state_dict(policy.critic.q_networks[0].state_dict())
        values = plain(actions)
    lowest = values.min(dim=1, keepdim=True).values
    weight = lowest.abs().mean() / 0.5
    if anchor_filter == "q":
        held = plain(prior).min(dim=1, keepdim=True).values > plain(mean).min(dim=1, keepdim=True).values
    elif anchor_filter == "twin-q":
        held = plain(prior)[:, :1] >= plain(mean)[:, :1]
    if anchor_filter != "none":
        assert 0 < held.sum() < len(held)  # both kinds of state are in the batch
        weight = weight * held.to(lowest.dtype)
    term = weight * ((mean - prior) ** 2).mean(dim=1, keepdim=True)
    ours = actions.clone().requires_grad_(True)
    anchored = torch.cat(policy.critic(obs, ours), dim=1)
    torch.testing.assert_close(anchored, values - term, rtol=0, atol=1e-6)
    # The sample's gradient is the critic's alone; the term's goes to the actor's mean.
    policy.actor.zero_grad()
    anchored.min(dim=1).values.sum().backward()
    ours_actor = [p.grad.clone() for p in policy.actor.parameters() if p.grad is not None]
    theirs = actions.clone().requires_grad_(True)
    plain(theirs).min(dim=1).values.sum().backward()
    torch.testing.assert_close(ours.grad, theirs.grad)
    policy.actor.zero_grad()
    (-(weight * ((policy.actor(obs, deterministic=True) - prior) ** 2).mean(dim=1, keepdim=True))).sum().backward()
    theirs_actor = [p.grad.clone() for p in policy.actor.parameters() if p.grad is not None]
    assert len(ours_actor) == len(theirs_actor) > 0
    for a, b in zip(ours_actor, theirs_actor, strict=True):
        torch.testing.assert_close(a, b)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_the_anchor_weight_scales_the_term_and_at_zero_leaves_the_algorithms_own_actor_loss(algo: str) -> None:
    policy = _off_policy(algo, "sb3:actor_anchor_alpha=0.5,actor_anchor_filter=none").policy
    with torch.no_grad():  # an actor that has moved from its start
        head = policy.actor.mu if algo == "sac" else policy.actor.mu[-2]  # SAC's mean layer; TD3's last before its tanh
        head.bias.add_(0.3)
    generator = torch.Generator().manual_seed(1)
    obs = torch.randn(32, 3, generator=generator)
    actions = (torch.rand(32, 1, generator=generator) * 2 - 1).requires_grad_(True)

    def actor_value() -> torch.Tensor:
        if algo == "td3":
            return policy.critic.q1_forward(obs, actions)
        return torch.cat(policy.critic(obs, actions), dim=1).min(dim=1, keepdim=True).values

    with torch.no_grad():
        own = torch.cat([net(torch.cat([obs, actions], dim=1)) for net in policy.critic.q_networks], dim=1)
        own = own[:, :1] if algo == "td3" else own.min(dim=1, keepdim=True).values
    full = (own - actor_value()).detach()
    assert float(full.min()) > 0
    policy.critic.anchor_weight = 0.25
    torch.testing.assert_close(own - actor_value(), 0.25 * full)
    policy.critic.anchor_weight = 0.0
    torch.testing.assert_close(actor_value(), own, rtol=0, atol=0)


def test_sacs_own_training_step_anchors_its_actor_loss_once_and_its_critic_loss_never() -> None:
    """SB3's SAC calls the critic at actions with a gradient in its actor loss only."""
    model = _off_policy("sac", "sb3:actor_anchor_alpha=0.5,learning_starts=20", seed=0)
    model.learn(40)
    calls: list[int] = []
    prior = model.policy.critic.prior
    assert prior is not None

    def counted(obs: torch.Tensor) -> torch.Tensor:
        calls.append(len(obs))
        return prior(obs)

    model.policy.critic.prior = counted
    model.train(gradient_steps=3, batch_size=16)
    assert calls == [16, 16, 16]


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_the_anchor_leaves_the_networks_and_the_random_stream_as_without_it(algo: str) -> None:
    plain = _off_policy(algo, "sb3", seed=4).policy
    plain_stream = torch.get_rng_state()
    anchored = _off_policy(algo, "sb3:actor_anchor_alpha=2.5,actor_anchor_filter=q", seed=4).policy
    # Building the prior draws nothing from torch's generator (it is made under a fork).
    assert torch.equal(torch.get_rng_state(), plain_stream)
    ours = {k: v for k, v in anchored.state_dict().items() if not k.startswith("actor_prior.")}
    assert ours.keys() == plain.state_dict().keys()
    for key, value in plain.state_dict().items():
        torch.testing.assert_close(ours[key], value, rtol=0, atol=0)
    # The prior starts as the actor, and is not among the parameters SB3's optimizers move.
    for key, value in anchored.actor.state_dict().items():
        torch.testing.assert_close(anchored.actor_prior.state_dict()[key], value, rtol=0, atol=0)
    optimised = {id(p) for opt in (anchored.actor.optimizer, anchored.critic.optimizer) for g in opt.param_groups for p in g["params"]}
    assert not optimised & {id(p) for p in anchored.actor_prior.parameters()}


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_an_unanchored_state_anchors_to_its_own_actor_and_an_anchored_one_keeps_its_prior(algo: str) -> None:
    start = _off_policy(algo, "sb3", seed=1).policy.state_dict()
    policy = _off_policy(algo, "sb3:actor_anchor_alpha=0.5", seed=2).policy
    policy.load_state_dict(start)
    for key, value in policy.actor_prior.state_dict().items():
        torch.testing.assert_close(value, start["actor." + key], rtol=0, atol=0)
    # A state that has a prior (a checkpoint of an anchored run) keeps it, whatever its actor is now.
    saved = policy.state_dict()
    saved = {**saved, **{k: v + 1.0 for k, v in saved.items() if k.startswith("actor.mu.")}}
    other = _off_policy(algo, "sb3:actor_anchor_alpha=0.5", seed=3).policy
    other.load_state_dict(saved)
    for key, value in other.actor_prior.state_dict().items():
        torch.testing.assert_close(value, start["actor." + key], rtol=0, atol=0)


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_fine_tuning_moves_the_actor_but_not_its_anchor_and_a_saved_model_resumes_with_it(tmp_path, algo: str) -> None:
    from stable_baselines3 import SAC, TD3
    from stable_baselines3.sac.policies import SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    from dgac.algorithms.model_files import load_model

    model = _off_policy(algo, "sb3:actor_anchor_alpha=0.5,actor_anchor_filter=q,learning_starts=50", seed=0)
    prior = {k: v.clone() for k, v in model.policy.actor_prior.state_dict().items()}
    actor = {k: v.clone() for k, v in model.policy.actor.state_dict().items()}
    model.learn(200)
    assert any(not torch.equal(v, model.policy.actor.state_dict()[k]) for k, v in actor.items())
    for key, value in prior.items():
        torch.testing.assert_close(model.policy.actor_prior.state_dict()[key], value, rtol=0, atol=0)
    model.save(tmp_path / "anchored.zip")
    loaded = load_model(tmp_path / "anchored.zip")
    assert loaded.policy.actor_anchor_alpha == 0.5 and loaded.policy.actor_anchor_filter == "q"
    assert loaded.policy.critic.actor_anchor_filter == "q"
    for key, value in prior.items():
        torch.testing.assert_close(loaded.policy.actor_prior.state_dict()[key], value, rtol=0, atol=0)
    # Plain SB3 loads it as its own policy: the same actor, without the anchor.
    algorithm, stock = {"td3": (TD3, TD3Policy), "sac": (SAC, SACPolicy)}[algo]
    plain = algorithm.load(tmp_path / "anchored.zip", device="cpu")
    assert type(plain.policy) is stock
    for key, value in model.policy.actor.state_dict().items():
        torch.testing.assert_close(plain.policy.actor.state_dict()[key], value, rtol=0, atol=0)
