"""Pre-training end to end: actor phase in E_pi, then critic phase in E_v (Algorithm 1)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from dgac.data import Demonstrations
from dgac.envs import DemoCriticEnv
from dgac.pretraining.actor import build_actor_model, pretrain_actor
from dgac.pretraining.critic import pretrain_critic
from dgac.pretraining.policies import FixedObservationNormalizer
from dgac.pretraining.presets import PPOHyperparams, get_preset
from dgac.pretraining.settings import PretrainSettings


@dataclass(frozen=True, kw_only=True, eq=False)
class PretrainedNets:
    """The result of pre-training, ready to be loaded into a target model.

    Attributes:
        actor: Policy network holding pi' (its value path is the discarded v'_pi').
        critic: Policy network holding v' (its policy path is unused).
        hyperparams: The PPO preset both were built with.
        policy_kwargs: SB3 ``policy_kwargs`` both were built with; the target model
            must use the same so that every tensor has a home.
        critic_losses: Per critic round, the MSE of v' on its batch before and after the round.
        settings: The settings used.
    """

    actor: ActorCriticPolicy
    critic: ActorCriticPolicy
    hyperparams: PPOHyperparams
    policy_kwargs: dict[str, Any]
    settings: PretrainSettings
    critic_losses: list[tuple[float, float]] = field(default_factory=list)


def policy_kwargs_for(
    demos: Demonstrations, hyperparams: PPOHyperparams, *, normalize_observations: bool
) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` for pre-training and the target model.

    With ``normalize_observations`` the demonstrations' statistics are baked into a
    fixed normaliser (section "Observation normalisation" of the README).
    """
    kwargs = hyperparams.policy_kwargs()
    if normalize_observations:
        observations = demos.all_observations()
        kwargs["features_extractor_class"] = FixedObservationNormalizer
        kwargs["features_extractor_kwargs"] = {
            "mean": observations.mean(axis=0).tolist(),
            "std": np.sqrt(observations.var(axis=0) + 1e-8).tolist(),
        }
    return kwargs


def build_policy(
    demos: Demonstrations, hyperparams: PPOHyperparams, policy_kwargs: dict[str, Any], *, seed: int
) -> ActorCriticPolicy:
    """A fresh policy network of the target model's class and shape, seeded locally."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return hyperparams.policy_class()(
            demos.observation_space,
            demos.action_space,
            lambda _: hyperparams.learning_rate,
            **policy_kwargs,
        )


def pretrain(
    demos: Demonstrations,
    settings: PretrainSettings,
    *,
    progress_bar: bool = False,
    tensorboard_log: str | None = None,
    on_critic_epoch: Callable[[int, float], None] | None = None,
) -> PretrainedNets:
    """Pre-train pi' in E_pi and v' in E_v.

    Args:
        demos: Validated demonstrations.
        settings: Pre-training settings.
        progress_bar: Show a progress bar during the actor phase.
        tensorboard_log: Directory for the actor phase's TensorBoard logs.
        on_critic_epoch: Called with ``(epoch, mse)`` after each critic round.
    """
    hyperparams = get_preset(settings.preset)
    policy_kwargs = policy_kwargs_for(demos, hyperparams, normalize_observations=settings.normalize_observations)
    actor_model = build_actor_model(
        demos,
        settings.actor,
        hyperparams,
        policy_kwargs,
        seed=settings.seed,
        tensorboard_log=tensorboard_log,
    )
    pretrain_actor(actor_model, settings.actor, progress_bar=progress_bar)
    critic = build_policy(demos, hyperparams, policy_kwargs, seed=settings.seed + 1)
    critic_env = DemoCriticEnv(demos, gamma=hyperparams.gamma, order=settings.critic.order)
    losses = pretrain_critic(critic, critic_env, settings.critic, seed=settings.seed, on_epoch=on_critic_epoch)
    actor_model.policy.set_training_mode(False)
    return PretrainedNets(
        actor=actor_model.policy,
        critic=critic,
        hyperparams=hyperparams,
        policy_kwargs=policy_kwargs,
        settings=settings,
        critic_losses=losses,
    )
