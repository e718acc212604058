"""The off-policy phases: SAC or TD3 on E_pi, and Q(s, a) fitted to returns-to-go.

Actor phase (Algorithm 1, lines 2-5, for an off-policy learner). The paper's
recipe is "the target algorithm on E_pi, with an auxiliary critic that is thrown
away" (section 3.2). For SAC and TD3 that is the algorithm itself, run by SB3 on
copies of E_pi: its actor (SAC's squashed Gaussian, TD3's deterministic actor
with exploration noise) is pi', and its twin Q-nets learn the auxiliary
Q'(s, a) of E_pi's similarity reward and are discarded. The discount is
``settings.gamma`` (0 by default): E_pi's next state does not depend on the
action, so Q' of the immediate reward ranks actions exactly as the discounted
one would, and needs no bootstrapping. E_pi's Gaussian kernel is wider than the
on-policy phase's (``sigma`` unset: 0.5 against 0.2): Q' is fitted to the
kernel's raw value, which at 0.2 is nearly 0 for most actions in 6 dimensions.

Critic phase (eq. 6 for a Q-critic). The target algorithm's critic is Q(s, a),
so both Q-nets are regressed at the expert's action: ``Q_i(s^D_t, a^D_t) -> G_t +
gamma^(T-t) Q(s_T, mu'(s_T))``. The bootstrap on truncated demo episodes (there is
no demo action at ``s_T``) takes the pre-trained actor's deterministic action
``mu'(s_T)`` and the smaller of the twin Q-values of the current critic, held
fixed for the round, as SB3's SAC/TD3 targets do, without SAC's entropy bonus
(the soft value's ``-alpha log pi`` term): that is our departure, since alpha is
only known once fine-tuning starts. Both Q-nets start from their own random
initialisations and are fitted independently; the target critic is then copied
from them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import DummyVecEnv

from dgac.algorithms.presets import OffPolicyHyperparams, SACHyperparams
from dgac.data import Demonstrations
from dgac.envs import SIMILARITIES, DemoCriticEnv
from dgac.errors import DgacError
from dgac.pretraining.actor import make_actor_env
from dgac.pretraining.critic import CriticBatch, CriticFrameSampler, regression_steps
from dgac.pretraining.settings import ActorPretrainSettings, CriticPretrainSettings


def build_off_policy_actor_model(
    demos: Demonstrations,
    settings: ActorPretrainSettings,
    hyperparams: OffPolicyHyperparams,
    policy_kwargs: dict[str, Any],
    *,
    seed: int,
    tensorboard_log: str | None = None,
) -> OffPolicyAlgorithm:
    """Create the SAC / TD3 model that learns pi' (and the auxiliary Q') in E_pi.

    Args:
        demos: The demonstrations.
        settings: Actor-phase settings: ``n_envs`` copies of E_pi with the kernel width
            ``sigma`` (unset: SAC's and TD3's), discount ``gamma``, ``off_policy_gradient_steps`` after
            every step of the copies, SAC's entropy coefficient ``off_policy_ent_coef``.
        hyperparams: Off-policy preset (learning rate, batch size, networks, ...).
        policy_kwargs: SB3 policy keyword arguments (shared with the target model).
        seed: Seed of the model and of E_pi.
        tensorboard_log: Directory for TensorBoard logs.
    """
    if SIMILARITIES[settings.similarity].needs_policy:
        raise DgacError(
            f"the {settings.similarity!r} similarity needs an on-policy Gaussian policy; "
            f"use --actor-similarity gaussian with {hyperparams.algo}"
        )
    hp = replace(
        hyperparams,
        gamma=settings.gamma,
        train_freq=1,
        gradient_steps=settings.off_policy_gradient_steps,
        # E_pi's whole phase fits; no need to allocate the preset's million transitions.
        buffer_size=min(hyperparams.buffer_size, settings.off_policy_steps),
    )
    if isinstance(hp, SACHyperparams):
        # E_pi's reward is at most 1 per step: a small entropy weight, not the
        # preset's start at 1 (see ``off_policy_ent_coef``).
        hp = replace(hp, ent_coef=settings.resolved_off_policy_ent_coef())
    # Off-policy learners fit Q' to the kernel's raw value, so an unset width is
    # their wider one (see ``ActorPretrainSettings.sigma``).
    env_settings = settings.for_family(hyperparams.family)
    env = DummyVecEnv([lambda: Monitor(make_actor_env(demos, env_settings))] * settings.n_envs)
    model = hp.build_model(env, policy_kwargs, seed=seed, tensorboard_log=tensorboard_log)
    assert isinstance(model, OffPolicyAlgorithm)
    return model


def pretrain_off_policy_actor(
    model: OffPolicyAlgorithm,
    settings: ActorPretrainSettings,
    *,
    progress_bar: bool = False,
) -> OffPolicyAlgorithm:
    """Run ``settings.off_policy_steps`` E_pi steps of ``model``; then actor_target = actor."""
    model.learn(
        total_timesteps=settings.off_policy_steps,
        progress_bar=progress_bar,
        tb_log_name="actor_pretraining",
        reset_num_timesteps=True,
    )
    # TD3's actor target lags the actor by Polyak averaging; fine-tuning starts
    # from pi' in both (as SB3 itself starts them equal).
    actor_target = getattr(model.policy, "actor_target", None)
    if actor_target is not None:
        actor_target.load_state_dict(model.policy.actor.state_dict())
    return model


def q_targets(critic_policy: BasePolicy, actor_policy: BasePolicy, batch: CriticBatch) -> torch.Tensor:
    """``G_t + gamma^(T-t) min_i Q_i(s_T, mu'(s_T))``: eq. 6's target for a twin Q critic."""
    with torch.no_grad():
        final = torch.as_tensor(batch.final_observations)
        final_actions = actor_policy(final, deterministic=True)
        q = torch.cat(critic_policy.critic(final, final_actions), dim=1)  # type: ignore[attr-defined,operator]
        final_values = q.min(dim=1).values
    return torch.as_tensor(batch.returns_to_go) + torch.as_tensor(batch.bootstrap_discounts) * final_values


def pretrain_q_critic(
    policy: BasePolicy,
    actor_policy: BasePolicy,
    env: DemoCriticEnv,
    settings: CriticPretrainSettings,
    *,
    seed: int,
    on_epoch: Callable[[int, float], None] | None = None,
) -> list[tuple[float, float]]:
    """Fit ``policy``'s twin Q-nets to returns-to-go at the expert's actions for K_v rounds.

    Only ``policy.critic`` moves (its feature extractor has no parameters of its
    own to fit: SB3 builds it apart from the actor's); at the end
    ``policy.critic_target`` is copied from it.

    Args:
        policy: A SAC / TD3 policy holding Q (its actor is unused).
        actor_policy: The pre-trained policy, whose deterministic action at ``s_T``
            the truncated episodes bootstrap with.
        env: E_v.
        settings: Critic-phase settings.
        seed: Seed of E_v and of the minibatch order.
        on_epoch: Called with ``(epoch, mean squared error after the round)``.

    Returns:
        Per round, the mean over both Q-nets of the squared error on its batch,
        before and after its updates.
    """
    critic: Any = policy.critic  # type: ignore[attr-defined]
    params = [p for name, p in critic.named_parameters() if "features_extractor" not in name]
    optimizer = torch.optim.Adam(params, lr=settings.learning_rate)
    sampler = CriticFrameSampler(env, seed=seed)
    generator = torch.Generator().manual_seed(seed)
    losses = []
    policy.set_training_mode(True)
    for epoch in range(settings.epochs):
        batch = sampler.sample(settings.steps_per_epoch)
        targets = q_targets(policy, actor_policy, batch)
        observations = torch.as_tensor(batch.observations)
        # The critics see actions scaled to [-1, 1], as SB3 stores them in its buffer.
        actions = torch.as_tensor(policy.scale_action(batch.actions).astype(np.float32))
        before = _q_mse(critic, observations, actions, targets)

        def loss(idx: torch.Tensor) -> torch.Tensor:
            qs = critic(observations[idx], actions[idx])
            # Sum, not mean: each Q-net gets the gradient of its own regression.
            return sum(torch.mean((q.squeeze(-1) - targets[idx]) ** 2) for q in qs)  # type: ignore[return-value]

        regression_steps(loss, optimizer, n=observations.shape[0], settings=settings, generator=generator)
        losses.append((before, _q_mse(critic, observations, actions, targets)))
        if on_epoch is not None:
            on_epoch(epoch, losses[-1][1])
    policy.critic_target.load_state_dict(critic.state_dict())  # type: ignore[attr-defined]
    policy.set_training_mode(False)
    return losses


def _q_mse(critic: Any, observations: torch.Tensor, actions: torch.Tensor, targets: torch.Tensor) -> float:
    with torch.no_grad():
        qs = critic(observations, actions)
        return float(np.mean([float(torch.mean((q.squeeze(-1) - targets) ** 2)) for q in qs]))
