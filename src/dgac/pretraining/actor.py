"""The actor phase: PPO on E_pi (Algorithm 1, lines 2-5; eqs. 3-5).

The policy pi' is trained by SB3's stock PPO in the actor demonstration
environment; PPO's own value net plays the auxiliary value function v'_pi' that
the paper uses as the GAE baseline (eq. 5) and is thrown away afterwards (section
3.2), because E_pi's rewards are not the target task's.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from stable_baselines3 import PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from dgac.data import Demonstrations
from dgac.envs import SIMILARITIES, DemoActorEnv
from dgac.pretraining.presets import PPOHyperparams
from dgac.pretraining.settings import ActorPretrainSettings


def make_actor_env(demos: Demonstrations, settings: ActorPretrainSettings) -> DemoActorEnv:
    """Build E_pi from the settings."""
    kwargs: dict[str, Any] = {"sigma": settings.sigma} if settings.similarity == "gaussian" else {}
    return DemoActorEnv(
        demos,
        similarity=settings.similarity,
        similarity_kwargs=kwargs,
        reward_transform=settings.reward_transform,
    )


def build_actor_model(
    demos: Demonstrations,
    settings: ActorPretrainSettings,
    hyperparams: PPOHyperparams,
    policy_kwargs: dict[str, Any],
    *,
    seed: int,
    tensorboard_log: str | None = None,
) -> PPO:
    """Create the PPO model that learns pi' (and v'_pi') in E_pi.

    Args:
        demos: The demonstrations.
        settings: Actor-phase settings.
        hyperparams: PPO preset; its rollout length is replaced by the epoch length
            and its discount by ``settings.gamma``.
        policy_kwargs: SB3 policy keyword arguments (shared with the target model so
            the weights transfer one to one).
        seed: Seed of PPO and of E_pi.
        tensorboard_log: Directory for TensorBoard logs.
    """
    hp = replace(
        hyperparams.with_rollout(settings.steps_per_epoch // settings.n_envs, n_envs=settings.n_envs),
        gamma=settings.gamma,
    )
    env = DummyVecEnv([lambda: Monitor(make_actor_env(demos, settings))] * settings.n_envs)
    model = hp.build_ppo(env, policy_kwargs, seed=seed, tensorboard_log=tensorboard_log)
    if SIMILARITIES[settings.similarity].needs_policy:
        # The exact eq. 1 pays pi'(a^D | s^D) under the *current* policy.
        env.env_method("set_policy", model.policy)
    return model


def pretrain_actor(
    model: PPO,
    settings: ActorPretrainSettings,
    *,
    progress_bar: bool = False,
) -> PPO:
    """Run K_pi PPO iterations of ``model`` in E_pi and return it."""
    model.learn(
        total_timesteps=settings.epochs * settings.steps_per_epoch,
        progress_bar=progress_bar,
        tb_log_name="actor_pretraining",
        reset_num_timesteps=True,
    )
    return model
