"""The action MSE: the actions deterministic evaluation plays against the expert's, exactly."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from stable_baselines3.common.policies import BasePolicy

from dgac.algorithms import get_preset
from dgac.data import Demonstrations
from dgac.pretraining import action_mse, build_policy

# tiny_demos: actions 0, 0.5, 1 in each of two episodes, action bounds [-2, 2].


def _constant_policy(demos: Demonstrations, algo: str, output: float) -> BasePolicy:
    """A policy of ``algo``'s default preset whose last actor layer outputs ``output`` on every state."""
    hp = get_preset(None, algo)
    policy = build_policy(demos, hp, hp.policy_kwargs(), seed=0)
    if algo == "ppo":
        last = policy.action_net
    elif algo == "sac":
        last = policy.actor.mu
    else:  # TD3's mu ends with its tanh
        last = policy.actor.mu[-2]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(output)
    return policy


def test_a_gaussian_policy_is_measured_by_its_mean_clipped_to_the_bounds(tiny_demos: Demonstrations) -> None:
    policy = _constant_policy(tiny_demos, "ppo", 3.0)  # clipped to the bound 2
    # Errors 2, 1.5, 1 in both episodes.
    assert action_mse(policy, tiny_demos) == 14.5 / 6
    # On [-1, 1] the bounds' range 4 becomes 2: the errors halve.
    assert action_mse(policy, tiny_demos, scaled=True) == 3.625 / 6


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_a_squashed_policy_is_measured_by_its_action_mapped_onto_the_bounds(
    tiny_demos: Demonstrations, algo: str
) -> None:
    # tanh(0) = 0 is the middle of [-2, 2]: the policy plays 0 everywhere.
    policy = _constant_policy(tiny_demos, algo, 0.0)
    assert action_mse(policy, tiny_demos) == 2.5 / 6
    assert action_mse(policy, tiny_demos, scaled=True) == 0.625 / 6


def test_each_action_is_taken_at_its_own_state(tiny_demos: Demonstrations) -> None:
    hp = get_preset("paper")
    policy = build_policy(tiny_demos, hp, hp.policy_kwargs(), seed=3)
    # One state at a time, the final observation of each episode (no action) left out.
    errors = [
        policy.predict(observation, deterministic=True)[0] - action
        for episode in tiny_demos.episodes
        for observation, action in zip(episode.observations[:-1], episode.actions, strict=True)
    ]
    assert action_mse(policy, tiny_demos) == pytest.approx(float(np.mean(np.square(errors))), rel=1e-6)


@pytest.mark.parametrize("training", [True, False])
def test_the_training_mode_is_left_as_it_was(tiny_demos: Demonstrations, training: bool) -> None:
    policy = _constant_policy(tiny_demos, "ppo", 0.0)
    policy.set_training_mode(training)
    action_mse(policy, tiny_demos)
    assert policy.training is training
