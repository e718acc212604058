"""The on-policy actor phase: PPO (A2C, TRPO) on E_pi (Algorithm 1, lines 2-5; eqs. 3-5).

The policy pi' is trained by the stock SB3 / sb3-contrib algorithm in the actor
demonstration environment; its own value net plays the auxiliary value function
v'_pi' that the paper uses as the GAE baseline (eq. 5) and is thrown away
afterwards (section 3.2), because E_pi's rewards are not the target task's.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv

from dgac.algorithms.presets import OnPolicyHyperparams, PPOHyperparams
from dgac.data import Demonstrations
from dgac.envs import SIMILARITIES, DemoActorEnv
from dgac.errors import DgacError, DgacWarning
from dgac.pretraining.bc import state_independent_log_std
from dgac.pretraining.settings import PAPER_EPOCHS, ActorPretrainSettings


def make_actor_env(demos: Demonstrations, settings: ActorPretrainSettings) -> DemoActorEnv:
    """Build E_pi from the settings (their kernel width resolved: :meth:`ActorPretrainSettings.for_family`)."""
    if settings.similarity == "gaussian" and settings.sigma is None:
        raise DgacError("internal: E_pi's kernel width is unset; resolve it with ActorPretrainSettings.for_family")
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
    hyperparams: OnPolicyHyperparams,
    policy_kwargs: dict[str, Any],
    *,
    seed: int,
    tensorboard_log: str | None = None,
) -> OnPolicyAlgorithm:
    """Create the model that learns pi' (and v'_pi') in E_pi.

    Args:
        demos: The demonstrations.
        settings: Actor-phase settings.
        hyperparams: On-policy preset; its rollout is cut to the epoch length where
            it is longer (so PPO and TRPO update once per epoch, A2C every
            ``n_steps``), its discount replaced by ``settings.gamma``, its KL
            bound by ``settings.target_kl`` (where it has one and that is set)
            and, for PPO, its value loop by SB3's joint step unless
            ``settings.value_loop``.
        policy_kwargs: SB3 policy keyword arguments (shared with the target model so
            the weights transfer one to one).
        seed: Seed of the model and of E_pi.
        tensorboard_log: Directory for TensorBoard logs.
    """
    settings = settings.for_family(hyperparams.family)
    per_env = min(hyperparams.n_steps, settings.steps_per_epoch // settings.n_envs)
    hp = replace(hyperparams.with_rollout(per_env, n_envs=settings.n_envs), gamma=settings.gamma)
    if settings.target_kl is not None and hasattr(hp, "target_kl"):
        # PPO's and TRPO's KL bound (A2C has none); the target model keeps the preset's.
        hp = replace(hp, target_kl=settings.target_kl)
    if isinstance(hp, PPOHyperparams) and hp.value_epochs and not settings.value_loop:
        # SB3's joint step for the auxiliary critic (ActorPretrainSettings.value_loop).
        hp = replace(hp, value_epochs=0, vf_coef=PPOHyperparams.vf_coef)
    env = DummyVecEnv([lambda: Monitor(make_actor_env(demos, settings))] * settings.n_envs)
    model = hp.build_model(env, policy_kwargs, seed=seed, tensorboard_log=tensorboard_log)
    assert isinstance(model, OnPolicyAlgorithm)
    if settings.initial_std is not None:
        _set_initial_std(model, settings.initial_std)
    else:
        _warn_if_std_spans_the_actions(model, settings)
    if SIMILARITIES[settings.similarity].needs_policy:
        # The exact eq. 1 pays pi'(a^D | s^D) under the *current* policy.
        env.env_method("set_policy", model.policy)
    return model


def _gaussian_std(model: OnPolicyAlgorithm) -> tuple[torch.nn.Parameter, torch.Tensor] | None:
    """pi''s state-independent ``log_std`` and half of each action dimension's range; None without one (gSDE).

    The range is finite: SB3 refuses a continuous action space without finite bounds.
    """
    log_std = state_independent_log_std(model.policy)
    if log_std is None:
        return None
    space = model.action_space
    assert isinstance(space, gym.spaces.Box)
    half_range = torch.as_tensor((space.high - space.low) / 2, dtype=log_std.dtype, device=log_std.device)
    return log_std, half_range


def _set_initial_std(model: OnPolicyAlgorithm, std: float) -> None:
    """Start pi' with ``std`` per normalised action dimension (``ActorPretrainSettings.initial_std``)."""
    found = _gaussian_std(model)
    if found is None:
        raise DgacError("actor.initial_std needs a diagonal Gaussian policy with a state-independent std (no gSDE)")
    log_std, half_range = found
    # Per dimension: the normalised std times half that dimension's range, in the env's units.
    with torch.no_grad():
        log_std.copy_(torch.log(std * half_range))


def _warn_if_std_spans_the_actions(model: OnPolicyAlgorithm, settings: ActorPretrainSettings) -> None:
    """Warn when pi' starts wider than the action range, where the Gaussian kernel pays almost nothing.

    Measured on Humanoid-v5 (actions in [-0.4, 0.4], the preset's std 1.5 normalised
    units): after 50 epochs pi' was further from the expert than the zero action
    (README, "Benchmarks", Humanoid-v5).
    """
    found = _gaussian_std(model)
    if settings.similarity != "gaussian" or found is None:
        return
    log_std, half_range = found
    normalised = float((log_std.detach().exp() / half_range).max())
    if normalised > 1.0:
        warnings.warn(
            f"pi' starts E_pi with a std of {normalised:.2f} in normalised action units (the preset's std over half "
            f"the action range), wider than the actions themselves, so the Gaussian kernel (sigma {settings.sigma:g}) "
            "will pay almost nothing; set --actor-initial-std 0.6 and a wider --actor-sigma such as 0.5 "
            "(README, Humanoid-v5)",
            DgacWarning,
            stacklevel=3,
        )


def pretrain_actor(
    model: OnPolicyAlgorithm,
    settings: ActorPretrainSettings,
    *,
    progress_bar: bool = False,
) -> OnPolicyAlgorithm:
    """Run K_pi iterations (``epochs x steps_per_epoch`` E_pi steps; unset epochs: ``PAPER_EPOCHS``) and return ``model``."""
    model.learn(
        total_timesteps=(settings.epochs or PAPER_EPOCHS) * settings.steps_per_epoch,
        progress_bar=progress_bar,
        tb_log_name="actor_pretraining",
        reset_num_timesteps=True,
    )
    return model
