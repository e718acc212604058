"""PPO hyperparameter presets, shared by the actor phase and fine-tuning.

``paper`` follows Table A.1 and the reference PPO it follows (Spinning Up: 64x64
tanh networks, log-std starting at -0.5, full-batch updates). Mapped onto SB3:
one 4,000-step rollout per iteration, 80 full-batch epochs, early stop at KL >
1.5 x target KL (SB3 and Spinning Up use the same rule). Departures: SB3 takes one
joint step for policy and value, so the early KL stop also stops the value updates
(Spinning Up keeps fitting the value 80 times), and SB3 clips the joint gradient
norm at 0.5. ``sb3`` is SB3's own PPO defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy

from dgac.errors import DgacError
from dgac.pretraining.policies import SplitLrActorCriticPolicy

_ACTIVATIONS: dict[str, type[torch.nn.Module]] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}


@dataclass(frozen=True, kw_only=True)
class PPOHyperparams:
    """Hyperparameters of an SB3 PPO model (names as in SB3 where they exist)."""

    learning_rate: float = 3e-4
    """Policy learning rate (Adam)."""
    value_learning_rate: float | None = None
    """Value-net learning rate; ``None`` means the same as ``learning_rate``."""
    n_steps: int = 2048
    """Env steps per rollout (one PPO iteration, on one env)."""
    batch_size: int = 64
    """Minibatch size of the updates."""
    n_epochs: int = 10
    """Passes over each rollout."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda (eq. 5)."""
    clip_range: float = 0.2
    """PPO clip ratio epsilon (eq. 3)."""
    target_kl: float | None = None
    """Stop an iteration's updates once the approximate KL exceeds 1.5 x this."""
    ent_coef: float = 0.0
    """Entropy bonus coefficient."""
    vf_coef: float = 0.5
    """Weight of the value loss in the joint loss."""
    max_grad_norm: float = 0.5
    """Gradient norm clip."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layer sizes, the same for the policy and the value net (separate nets)."""
    activation: str = "tanh"
    """``tanh`` or ``relu``."""
    log_std_init: float = 0.0
    """Initial log standard deviation of the Gaussian policy."""

    def __post_init__(self) -> None:
        if self.activation not in _ACTIVATIONS:
            raise DgacError(f"unknown activation {self.activation!r}; choose one of {', '.join(_ACTIVATIONS)}")
        for name in ("n_steps", "batch_size", "n_epochs"):
            if getattr(self, name) <= 0:
                raise DgacError(f"{name} must be positive, got {getattr(self, name)}")

    def policy_kwargs(self) -> dict[str, Any]:
        """``policy_kwargs`` for SB3 (network shape, activation, value lr scale)."""
        arch = list(self.net_arch)
        kwargs: dict[str, Any] = {
            "net_arch": {"pi": arch, "vf": list(arch)},
            "activation_fn": _ACTIVATIONS[self.activation],
            "log_std_init": self.log_std_init,
        }
        if self.value_learning_rate is not None:
            kwargs["value_lr_scale"] = self.value_learning_rate / self.learning_rate
        return kwargs

    def policy_class(self) -> type[ActorCriticPolicy]:
        """The SB3 policy class: SB3's own unless a separate value lr is set."""
        return SplitLrActorCriticPolicy if self.value_learning_rate is not None else ActorCriticPolicy

    def ppo_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``stable_baselines3.PPO`` (without env and policy)."""
        return {
            "learning_rate": self.learning_rate,
            "n_steps": self.n_steps,
            "batch_size": self.batch_size,
            "n_epochs": self.n_epochs,
            "gamma": self.gamma,
            "gae_lambda": self.gae_lambda,
            "clip_range": self.clip_range,
            "target_kl": self.target_kl,
            "ent_coef": self.ent_coef,
            "vf_coef": self.vf_coef,
            "max_grad_norm": self.max_grad_norm,
        }

    def build_ppo(
        self, env: Any, policy_kwargs: dict[str, Any], *, seed: int, tensorboard_log: str | None = None
    ) -> PPO:
        """A stock SB3 ``PPO`` model with these hyperparameters, on the CPU.

        Args:
            env: Environment or VecEnv.
            policy_kwargs: SB3 policy keyword arguments (e.g. from :meth:`policy_kwargs`).
            seed: Seed of the model and its env.
            tensorboard_log: Directory for TensorBoard logs.
        """
        return PPO(
            self.policy_class(),
            env,
            seed=seed,
            policy_kwargs=policy_kwargs,
            tensorboard_log=tensorboard_log,
            device="cpu",
            **self.ppo_kwargs(),
        )

    def with_rollout(self, n_steps: int, *, n_envs: int = 1) -> PPOHyperparams:
        """A copy with ``n_steps`` per env per rollout (full-batch presets keep full batches)."""
        full_batch = self.batch_size == self.n_steps
        total = n_steps * n_envs
        return replace(self, n_steps=n_steps, batch_size=total if full_batch else min(self.batch_size, total))


PRESETS: dict[str, PPOHyperparams] = {
    "paper": PPOHyperparams(
        learning_rate=3e-4,
        value_learning_rate=1e-3,
        n_steps=4000,
        batch_size=4000,
        n_epochs=80,
        gamma=0.99,
        gae_lambda=0.97,
        clip_range=0.2,
        target_kl=0.01,
        log_std_init=-0.5,
    ),
    "sb3": PPOHyperparams(),
}
"""Presets by name."""


def get_preset(name: str) -> PPOHyperparams:
    """Return the preset called ``name`` or raise a one-line error listing them."""
    try:
        return PRESETS[name]
    except KeyError:
        raise DgacError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}") from None
