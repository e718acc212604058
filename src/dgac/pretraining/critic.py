"""The critic phase: v' fitted to discounted returns-to-go from E_v (eq. 6; Algorithm 1, lines 6-9).

v' is the value path of an SB3 ``ActorCriticPolicy`` built exactly like the target
model's, so its weights drop into the target model unchanged. The regression loop
is a few lines written here because SB3 has no supervised value-fitting routine.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from dgac.envs import DemoCriticEnv
from dgac.pretraining.settings import CriticPretrainSettings


@dataclass(frozen=True, kw_only=True)
class CriticBatch:
    """One round of E_v frames.

    Attributes:
        observations: ``(N, *obs_shape)`` float32 states ``s_t``.
        returns_to_go: ``(N,)`` float32 ``G_t`` to the end of each frame's episode.
        bootstrap_discounts: ``(N,)`` float32 weight of ``V(s_T)`` (0 for terminal episodes).
        final_observations: ``(N, *obs_shape)`` float32 ``s_T`` of each frame's episode.
        actions: ``(N, *action_shape)`` float32 expert actions ``a^D_t`` (for Q(s, a) critics).
    """

    observations: np.ndarray
    returns_to_go: np.ndarray
    bootstrap_discounts: np.ndarray
    final_observations: np.ndarray
    actions: np.ndarray

    def __post_init__(self) -> None:
        n = self.observations.shape[0]
        for name in ("returns_to_go", "bootstrap_discounts", "final_observations", "actions"):
            if getattr(self, name).shape[0] != n:
                raise ValueError(f"CriticBatch.{name} has {getattr(self, name).shape[0]} rows, expected {n}")


class CriticFrameSampler:
    """Walks E_v and collects frames with their regression-target parts."""

    def __init__(self, env: DemoCriticEnv, *, seed: int) -> None:
        self._env = env
        self._obs, self._info = env.reset(seed=seed)

    def sample(self, n: int) -> CriticBatch:
        """Collect ``n`` frames that have targets, resetting E_v at each episode end."""
        obs, rtg, disc, final, actions = [], [], [], [], []
        empty = np.zeros(0, dtype=np.float32)
        while len(obs) < n:
            if self._info["has_target"]:
                obs.append(self._obs)
                rtg.append(self._info["return_to_go"])
                disc.append(self._info["bootstrap_discount"])
                final.append(self._info["final_observation"])
                actions.append(self._info["expert_action"])
            self._obs, _, terminated, truncated, self._info = self._env.step(empty)
            if terminated or truncated:
                self._obs, self._info = self._env.reset()
        return CriticBatch(
            observations=np.asarray(obs, dtype=np.float32),
            returns_to_go=np.asarray(rtg, dtype=np.float32),
            bootstrap_discounts=np.asarray(disc, dtype=np.float32),
            final_observations=np.asarray(final, dtype=np.float32),
            actions=np.asarray(actions, dtype=np.float32),
        )


def value_targets(policy: ActorCriticPolicy, batch: CriticBatch) -> torch.Tensor:
    """``G_t + gamma^(T-t) v'(s_T)``: eq. 6's target, bootstrapped on truncated episodes.

    Bootstrapping uses the current v' (held fixed for the round), as PPO's critic
    does at a time limit in the target environment.
    """
    with torch.no_grad():
        final_values = policy.predict_values(torch.as_tensor(batch.final_observations)).squeeze(-1)
    return torch.as_tensor(batch.returns_to_go) + torch.as_tensor(batch.bootstrap_discounts) * final_values


def regression_steps(
    loss: Callable[[torch.Tensor], torch.Tensor],
    optimizer: torch.optim.Optimizer,
    *,
    n: int,
    settings: CriticPretrainSettings,
    generator: torch.Generator,
) -> None:
    """One critic round's updates: ``settings.iterations`` passes over ``n`` frames in minibatches.

    Shared by the V critic here and the twin Q critic of the off-policy family.

    Args:
        loss: Minibatch loss for the frame indices it is given.
        optimizer: Optimizer of the parameters that move.
        n: Frames in the round's batch.
        settings: Critic-phase settings (iterations, batch size; 0 = full batch).
        generator: Source of the minibatch order.
    """
    size = settings.batch_size or n
    for _ in range(settings.iterations):
        order = torch.randperm(n, generator=generator) if size < n else torch.arange(n)
        for start in range(0, n, size):
            value = loss(order[start : start + size])
            optimizer.zero_grad()
            value.backward()
            optimizer.step()


def pretrain_critic(
    policy: ActorCriticPolicy,
    env: DemoCriticEnv,
    settings: CriticPretrainSettings,
    *,
    seed: int,
    on_epoch: Callable[[int, float], None] | None = None,
) -> list[tuple[float, float]]:
    """Fit ``policy``'s value path to returns-to-go for K_v rounds.

    Only the value parameters move (``mlp_extractor.value_net`` and ``value_net``);
    the policy path of this network is never used.

    Args:
        policy: The network holding v'.
        env: E_v.
        settings: Critic-phase settings.
        seed: Seed of E_v and of the minibatch order.
        on_epoch: Called with ``(epoch, mean squared error after the round)``.

    Returns:
        Per round, the mean squared error on its batch before and after its updates.
    """
    params = list(policy.mlp_extractor.value_net.parameters()) + list(policy.value_net.parameters())
    optimizer = torch.optim.Adam(params, lr=settings.learning_rate)
    sampler = CriticFrameSampler(env, seed=seed)
    generator = torch.Generator().manual_seed(seed)
    losses = []
    policy.set_training_mode(True)
    for epoch in range(settings.epochs):
        batch = sampler.sample(settings.steps_per_epoch)
        targets = value_targets(policy, batch)
        observations = torch.as_tensor(batch.observations)
        before = _mse(policy, observations, targets)
        regression_steps(
            lambda idx: torch.mean((policy.predict_values(observations[idx]).squeeze(-1) - targets[idx]) ** 2),
            optimizer,
            n=observations.shape[0],
            settings=settings,
            generator=generator,
        )
        losses.append((before, _mse(policy, observations, targets)))
        if on_epoch is not None:
            on_epoch(epoch, losses[-1][1])
    policy.set_training_mode(False)
    return losses


def _mse(policy: ActorCriticPolicy, observations: torch.Tensor, targets: torch.Tensor) -> float:
    with torch.no_grad():
        return float(torch.mean((policy.predict_values(observations).squeeze(-1) - targets) ** 2))
