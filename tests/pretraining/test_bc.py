"""Behaviour cloning of the actor: fits the expert's actions, leaves the value net and log-std alone."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from dgac.algorithms import get_preset
from dgac.data import Demonstrations
from dgac.errors import DgacError
from dgac.pretraining.bc import BCSettings, actor_parameters, clone_actor, deterministic_action, mean_action


def _policy(demos: Demonstrations, seed: int = 0) -> torch.nn.Module:
    from dgac.pretraining import build_policy

    hp = get_preset("paper")
    return build_policy(demos, hp, hp.policy_kwargs(), seed=seed)


def test_bc_fits_the_expert_actions_and_touches_only_the_actor(pendulum_demos: Demonstrations) -> None:
    policy = _policy(pendulum_demos)
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    losses = clone_actor(policy, pendulum_demos, BCSettings(epochs=30, batch_size=64, learning_rate=3e-3), seed=0)
    assert len(losses) == 30 and losses[-1] < 0.2 * losses[0]
    after = policy.state_dict()
    actor = {id(p) for p in actor_parameters(policy)}
    for name, param in policy.named_parameters():
        changed = not torch.equal(before[name], after[name])
        assert changed == (id(param) in actor), name
    assert torch.equal(before["log_std"], after["log_std"])
    obs = torch.as_tensor(pendulum_demos.all_observations(), dtype=torch.float32)
    with torch.no_grad():
        error = mean_action(policy, obs) - torch.as_tensor(pendulum_demos.all_actions(), dtype=torch.float32)
    # Pendulum's actions span [-2, 2]: the loss is on the [-1, 1] scale, a quarter of the raw MSE.
    assert float(torch.mean(error**2)) / 4 == pytest.approx(losses[-1], rel=0.5)


def test_bc_is_deterministic(tiny_demos: Demonstrations) -> None:
    settings = BCSettings(epochs=3, batch_size=2)
    runs = []
    for _ in range(2):
        policy = _policy(tiny_demos)
        runs.append((clone_actor(policy, tiny_demos, settings, seed=4), policy.state_dict()))
    assert runs[0][0] == runs[1][0]
    assert all(torch.equal(runs[0][1][k], runs[1][1][k]) for k in runs[0][1])


@pytest.mark.parametrize("field", ["epochs", "batch_size", "learning_rate"])
def test_settings_are_validated(field: str) -> None:
    with pytest.raises(DgacError, match=f"bc.{field} must be positive, got 0"):
        BCSettings(**{field: 0})


def test_action_scale_of_unbounded_dimensions_is_one() -> None:
    from dgac.pretraining.bc import action_scale

    class P:
        action_space = gym.spaces.Box(low=-float("inf"), high=float("inf"), shape=(1,))

    assert action_scale(P()).tolist() == [1.0]  # type: ignore[arg-type]


def _off_policy(demos: Demonstrations, algo: str, seed: int = 0):
    from dgac.pretraining import build_policy

    hp = get_preset(None, algo)
    return build_policy(demos, hp, hp.policy_kwargs(), seed=seed)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_bc_fits_the_squashed_action_of_sac_and_td3(pendulum_demos: Demonstrations, algo: str) -> None:
    policy = _off_policy(pendulum_demos, algo)
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    losses = clone_actor(policy, pendulum_demos, BCSettings(epochs=20, batch_size=64, learning_rate=3e-3), seed=0)
    assert len(losses) == 20 and losses[-1] < 0.2 * losses[0]
    after = policy.state_dict()
    # Only the actor moves (SAC: not its log-std head); TD3's actor target is copied from it.
    for key in after:
        moved = not torch.equal(before[key], after[key])
        expected = key.startswith(("actor.", "actor_target.")) and "log_std" not in key
        assert moved == expected, key
        if key.startswith("actor_target."):
            assert torch.equal(after[key], after["actor." + key[len("actor_target."):]])
    obs = torch.as_tensor(pendulum_demos.all_observations(), dtype=torch.float32)
    with torch.no_grad():
        played = policy._predict(obs, deterministic=True).numpy()  # SB3's deterministic action, in [-1, 1]
        mapped = deterministic_action(policy, obs).numpy()
    assert mapped == pytest.approx(policy.unscale_action(played), abs=1e-6)
    scaled_error = played - policy.scale_action(pendulum_demos.all_actions())
    assert float(np.mean(scaled_error**2)) == pytest.approx(losses[-1], rel=0.5)


def test_bc_refuses_a_policy_it_cannot_clone(tiny_demos: Demonstrations) -> None:
    class Other(torch.nn.Module):
        actor = torch.nn.Linear(1, 1)

    with pytest.raises(DgacError, match=r"^behaviour cloning fits an SB3 ActorCriticPolicy \(ppo, a2c, trpo\) or a SAC / TD3 policy, got Other$"):
        clone_actor(Other(), tiny_demos, BCSettings(epochs=1), seed=0)  # type: ignore[arg-type]


def test_bc_defaults_to_10000_minibatches_in_whole_passes() -> None:
    from dgac.pretraining.bc import BC_STEPS

    settings = BCSettings()
    assert settings.steps == BC_STEPS == 10_000 and settings.epochs is None and settings.normalize_observations
    assert settings.passes(20_000) == 127  # 79 minibatches a pass: 10,033 steps
    assert settings.passes(100) == 10_000 and BCSettings(epochs=3).passes(20_000) == 3
    with pytest.raises(DgacError, match=r"give bc.epochs \(3\) or bc.steps \(5\), not both"):
        BCSettings(epochs=3, steps=5)
    with pytest.raises(DgacError, match="bc.steps must be positive, got 0"):
        BCSettings(steps=0)
