"""Hyperparameter presets per target algorithm, shared by the actor phase and fine-tuning.

Each algorithm has a hyperparameter class (its SB3 / sb3-contrib constructor
arguments, names as in SB3) and named presets, looked up with
:func:`get_preset` ``(name, algo)``.

On-policy family (``ppo``, ``a2c``, ``trpo``): SB3's ``ActorCriticPolicy`` with
separate policy and value nets.

- ``paper`` follows Table A.1 and the reference PPO it follows (Spinning Up: 64x64
  tanh networks, log-std starting at -0.5, full-batch updates). Mapped onto SB3's
  PPO: one 4,000-step rollout per iteration, up to 80 full-batch policy epochs with
  the early stop at KL > 1.5 x target KL (SB3 and Spinning Up use the same rule),
  then 80 full-batch value passes that the KL stop does not cut short, as the
  reference's two loops (``vf_coef=0`` keeps the value out of SB3's joint step,
  ``value_epochs=80`` adds the value loop: :mod:`dgac.algorithms.value_fit`, which
  says what SB3's joint step did to fine-tuning). Departure: SB3 clips the gradient
  norm at 0.5, in both loops. For A2C and TRPO, ``paper`` sets the parameters of
  Table A.1 that those algorithms have (4,000-step rollouts, gamma 0.99, lambda
  0.97, the learning rates, the networks, log-std -0.5; TRPO's trust region is
  the target KL 0.01 and its value net gets 80 full-batch passes at 1e-3, as in
  the reference TRPO) and leaves the rest at SB3's defaults. A2C takes one
  gradient step per rollout, so its ``paper`` preset updates once per 4,000
  steps (in fine-tuning and in the actor phase alike).
- ``sb3`` is the algorithm's own SB3 / sb3-contrib defaults.

Off-policy family (``sac``, ``td3``): only ``sb3``, SB3's defaults (256x256 ReLU
actor and twin critics); the paper gives no hyperparameters for them. TD3's
Gaussian exploration noise (std 0.1 of the normalised action), which SB3 leaves
to the user, is the TD3 paper's.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np
import torch
from stable_baselines3 import A2C, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import TD3Policy

from dgac.algorithms.policies import (
    AnchoredSACPolicy,
    AnchoredTD3Policy,
    ClippedMembersActorCriticPolicy,
    SplitLrActorCriticPolicy,
    check_anchor_filter,
)
from dgac.algorithms.stock_zip import saving_class
from dgac.algorithms.value_fit import PPOWithValueFit
from dgac.errors import DgacError

_ACTIVATIONS: dict[str, type[torch.nn.Module]] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}

ON_POLICY = "on_policy"
OFF_POLICY = "off_policy"


@dataclass(frozen=True, kw_only=True)
class Hyperparams:
    """What every preset has; subclasses add their algorithm's constructor arguments.

    Subclasses set :attr:`algo` and :attr:`family` and implement
    :meth:`algorithm_class`, :meth:`policy_class`, :meth:`policy_kwargs` and
    :meth:`model_kwargs`.
    """

    algo: ClassVar[str] = ""
    family: ClassVar[str] = ""

    learning_rate: float = 3e-4
    """Learning rate (of the policy, for the on-policy family; see each class)."""
    gamma: float = 0.99
    """Discount factor."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layer sizes, the same for the actor and the critic (separate nets)."""
    activation: str = "tanh"
    """``tanh`` or ``relu``."""

    def __post_init__(self) -> None:
        for spec in dataclasses.fields(self):
            value = getattr(self, spec.name)
            if isinstance(value, float) and math.isnan(value):
                raise DgacError(f"{spec.name} must be a number, got nan")
        _check_rate("learning_rate", self.learning_rate)
        if self.activation not in _ACTIVATIONS:
            raise DgacError(f"unknown activation {self.activation!r}; choose one of {', '.join(_ACTIVATIONS)}")
        if not 0.0 <= self.gamma <= 1.0:
            raise DgacError(f"gamma must be in [0, 1], got {self.gamma}")
        if any(not isinstance(size, int) or size <= 0 for size in self.net_arch):
            # () is a valid, linear net; a layer of no units is not a layer.
            raise DgacError(
                f"net_arch sizes must be positive, got {'x'.join(map(str, self.net_arch))}; write e.g. 64x64"
            )

    def algorithm_class(self) -> type[BaseAlgorithm]:
        """The SB3 / sb3-contrib algorithm class."""
        raise NotImplementedError

    def policy_class(self) -> type[BasePolicy]:
        """The SB3 policy class of the model."""
        raise NotImplementedError

    def policy_kwargs(self) -> dict[str, Any]:
        """``policy_kwargs`` for SB3 (network shape, activation, ...)."""
        raise NotImplementedError

    def policy_class_for(self, policy_kwargs: dict[str, Any]) -> type[BasePolicy]:
        """The policy class a model of these hyperparameters and ``policy_kwargs`` is built with."""
        return self.policy_class()

    def model_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the algorithm's constructor (without env, policy, seed)."""
        raise NotImplementedError

    def build_model(
        self, env: Any, policy_kwargs: dict[str, Any], *, seed: int, tensorboard_log: str | None = None
    ) -> BaseAlgorithm:
        """A model of :meth:`algorithm_class` with these hyperparameters, on the CPU.

        It saves as the stock SB3 / sb3-contrib model
        (:func:`~dgac.algorithms.stock_zip.saving_class`).

        Args:
            env: Environment or VecEnv.
            policy_kwargs: SB3 policy keyword arguments (e.g. from :meth:`policy_kwargs`).
            seed: Seed of the model and its env.
            tensorboard_log: Directory for TensorBoard logs.
        """
        return saving_class(self.algorithm_class())(
            self.policy_class_for(policy_kwargs),
            env,
            seed=seed,
            # A copy: SB3 keeps (and A2C edits) the dict it is given.
            policy_kwargs=dict(policy_kwargs),
            tensorboard_log=tensorboard_log,
            device="cpu",
            **self.model_kwargs(),
        )

    def without_fine_tuning(self) -> Hyperparams:
        """These hyperparameters less those that act only in fine-tuning, which pre-training uses.

        The pre-training phases and the pre-trained model are built from them, so
        a fine-tuning setting (SAC's and TD3's ``actor_anchor_alpha``) changes neither, and
        the pre-trained model loads with the stock class's ``load``.
        """
        return self

    def needs_start(self) -> bool:
        """Whether fine-tuning with these needs a pre-trained start (a setting that acts on the start it is given)."""
        return self.without_fine_tuning() != self

    def _activation(self) -> type[torch.nn.Module]:
        return _ACTIVATIONS[self.activation]


# ----------------------------------------------------------------- on-policy
@dataclass(frozen=True, kw_only=True)
class OnPolicyHyperparams(Hyperparams):
    """The on-policy family: SB3 ``ActorCriticPolicy`` with separate pi and vf nets."""

    family: ClassVar[str] = ON_POLICY

    value_learning_rate: float | None = None
    """Value-net learning rate; ``None`` means the same as ``learning_rate``."""
    n_steps: int = 2048
    """Env steps per rollout (one iteration, on one env)."""
    gae_lambda: float = 0.95
    """GAE lambda (eq. 5)."""
    log_std_init: float = 0.0
    """Initial log standard deviation of the Gaussian policy."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.value_learning_rate is not None:
            _check_rate("value_learning_rate", self.value_learning_rate)
        if self.n_steps <= 0:
            raise DgacError(f"n_steps must be positive, got {self.n_steps}")

    def policy_kwargs(self) -> dict[str, Any]:
        """``policy_kwargs`` for SB3 (network shape, activation, value lr scale)."""
        arch = list(self.net_arch)
        kwargs: dict[str, Any] = {
            "net_arch": {"pi": arch, "vf": list(arch)},
            "activation_fn": self._activation(),
            "log_std_init": self.log_std_init,
        }
        if self.value_learning_rate is not None:
            kwargs["value_lr_scale"] = self.value_learning_rate / self.learning_rate
        return kwargs

    def policy_class(self) -> type[ActorCriticPolicy]:
        """The SB3 policy class: SB3's own unless a separate value lr is set."""
        return SplitLrActorCriticPolicy if self.value_learning_rate is not None else ActorCriticPolicy

    def policy_class_for(self, policy_kwargs: dict[str, Any]) -> type[BasePolicy]:
        """:meth:`policy_class`, or dgac's clipped members where ``policy_kwargs`` name them (``clipped_members``)."""
        return ClippedMembersActorCriticPolicy if "clipped_members" in policy_kwargs else self.policy_class()

    def with_rollout(self, n_steps: int, *, n_envs: int = 1) -> OnPolicyHyperparams:
        """A copy with ``n_steps`` per env per rollout."""
        return replace(self, n_steps=n_steps)


@dataclass(frozen=True, kw_only=True)
class PPOHyperparams(OnPolicyHyperparams):
    """Hyperparameters of an SB3 PPO model (names as in SB3 where they exist)."""

    algo: ClassVar[str] = "ppo"

    learning_rate: float = 3e-4
    """Policy learning rate (Adam)."""
    batch_size: int = 64
    """Minibatch size of the updates."""
    n_epochs: int = 10
    """Passes over each rollout."""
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
    value_epochs: int = 0
    """Value-only passes over each rollout after PPO's update, which the KL stop does not cut short.

    The reference PPO's ``train_v_iters`` (:class:`~dgac.algorithms.value_fit.PPOWithValueFit`);
    0: none, SB3's PPO as it is."""

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("batch_size", "n_epochs"):
            if getattr(self, name) <= 0:
                raise DgacError(f"{name} must be positive, got {getattr(self, name)}")
        if self.value_epochs < 0:
            raise DgacError(f"value_epochs must be 0 or more, got {self.value_epochs}")

    def algorithm_class(self) -> type[BaseAlgorithm]:
        """SB3's ``PPO``, or its subclass with the value passes where ``value_epochs`` is set."""
        return PPOWithValueFit if self.value_epochs else PPO

    def model_kwargs(self) -> dict[str, Any]:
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
            # Only PPOWithValueFit takes it; stock PPO is built without.
            **({"value_epochs": self.value_epochs} if self.value_epochs else {}),
        }

    def with_rollout(self, n_steps: int, *, n_envs: int = 1) -> PPOHyperparams:
        """A copy with ``n_steps`` per env per rollout (full-batch presets keep full batches)."""
        return replace(self, n_steps=n_steps, batch_size=_rollout_batch(self.batch_size, self.n_steps, n_steps * n_envs))


@dataclass(frozen=True, kw_only=True)
class A2CHyperparams(OnPolicyHyperparams):
    """Hyperparameters of an SB3 A2C model (SB3's defaults).

    A3C is A2C's asynchronous form; SB3's A2C is the synchronous one (several envs
    stepped in parallel, one learner), which serves the paper's "A3C".
    """

    algo: ClassVar[str] = "a2c"

    learning_rate: float = 7e-4
    """Policy learning rate (RMSprop by default)."""
    n_steps: int = 5
    """Env steps per rollout (one gradient step) per env."""
    gae_lambda: float = 1.0
    """GAE lambda (1: plain n-step returns, SB3's default)."""
    ent_coef: float = 0.0
    """Entropy bonus coefficient."""
    vf_coef: float = 0.5
    """Weight of the value loss in the joint loss."""
    max_grad_norm: float = 0.5
    """Gradient norm clip."""
    use_rms_prop: bool = True
    """RMSprop (SB3's default, as in the A3C paper) rather than Adam."""
    rms_prop_eps: float = 1e-5
    """RMSprop epsilon."""
    normalize_advantage: bool = False
    """Normalise advantages per rollout."""

    def algorithm_class(self) -> type[BaseAlgorithm]:
        return A2C

    def policy_kwargs(self) -> dict[str, Any]:
        """As the family's, with A2C's RMSprop spelled out.

        A2C would otherwise add the optimizer to the ``policy_kwargs`` dict it is given;
        naming it here keeps pre-training and fine-tuning on one optimizer, and lets
        :class:`SplitLrActorCriticPolicy` scale its value group.
        """
        kwargs = super().policy_kwargs()
        if self.use_rms_prop:
            kwargs["optimizer_class"] = torch.optim.RMSprop
            kwargs["optimizer_kwargs"] = {"alpha": 0.99, "eps": self.rms_prop_eps, "weight_decay": 0}
        return kwargs

    def model_kwargs(self) -> dict[str, Any]:
        return {
            "learning_rate": self.learning_rate,
            "n_steps": self.n_steps,
            "gamma": self.gamma,
            "gae_lambda": self.gae_lambda,
            "ent_coef": self.ent_coef,
            "vf_coef": self.vf_coef,
            "max_grad_norm": self.max_grad_norm,
            "use_rms_prop": self.use_rms_prop,
            "rms_prop_eps": self.rms_prop_eps,
            "normalize_advantage": self.normalize_advantage,
        }


@dataclass(frozen=True, kw_only=True)
class TRPOHyperparams(OnPolicyHyperparams):
    """Hyperparameters of an sb3-contrib TRPO model (its defaults).

    TRPO's optimizer only fits the value net (the policy step is the KL-constrained
    natural-gradient step), so ``learning_rate`` *is* the value learning rate and
    ``value_learning_rate`` must stay ``None``.
    """

    algo: ClassVar[str] = "trpo"

    learning_rate: float = 1e-3
    """Value-net learning rate (Adam, ``n_critic_updates`` passes per rollout)."""
    batch_size: int = 128
    """Minibatch size of the value updates."""
    target_kl: float = 0.01
    """The trust region: the KL bound of each policy step."""
    n_critic_updates: int = 10
    """Passes of value updates per rollout."""
    cg_max_steps: int = 15
    """Conjugate-gradient steps of the natural gradient."""
    cg_damping: float = 0.1
    """Damping of the Fisher-vector products."""
    line_search_shrinking_factor: float = 0.8
    """Step shrink factor of the line search."""
    line_search_max_iter: int = 10
    """Line-search steps."""
    normalize_advantage: bool = True
    """Normalise advantages per rollout."""
    sub_sampling_factor: int = 1
    """Use every k-th sample of the rollout for the Fisher-vector products."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.value_learning_rate is not None:
            raise DgacError(
                f"trpo takes no value_learning_rate (got {self.value_learning_rate}): its optimizer only "
                "fits the value net, so learning_rate is the value learning rate"
            )
        if self.batch_size <= 0:
            raise DgacError(f"batch_size must be positive, got {self.batch_size}")

    def algorithm_class(self) -> type[BaseAlgorithm]:
        from sb3_contrib import TRPO

        return TRPO

    def model_kwargs(self) -> dict[str, Any]:
        return {
            "learning_rate": self.learning_rate,
            "n_steps": self.n_steps,
            "batch_size": self.batch_size,
            "gamma": self.gamma,
            "gae_lambda": self.gae_lambda,
            "target_kl": self.target_kl,
            "n_critic_updates": self.n_critic_updates,
            "cg_max_steps": self.cg_max_steps,
            "cg_damping": self.cg_damping,
            "line_search_shrinking_factor": self.line_search_shrinking_factor,
            "line_search_max_iter": self.line_search_max_iter,
            "normalize_advantage": self.normalize_advantage,
            "sub_sampling_factor": self.sub_sampling_factor,
        }

    def with_rollout(self, n_steps: int, *, n_envs: int = 1) -> TRPOHyperparams:
        """A copy with ``n_steps`` per env per rollout (full-batch presets keep full batches)."""
        return replace(self, n_steps=n_steps, batch_size=_rollout_batch(self.batch_size, self.n_steps, n_steps * n_envs))


# ---------------------------------------------------------------- off-policy
@dataclass(frozen=True, kw_only=True)
class OffPolicyHyperparams(Hyperparams):
    """The off-policy family: a replay buffer, an actor and twin Q critics with targets."""

    family: ClassVar[str] = OFF_POLICY

    net_arch: tuple[int, ...] = (256, 256)
    """Hidden layer sizes, the same for the actor and each Q-net (SB3's default)."""
    activation: str = "relu"
    """``tanh`` or ``relu`` (SB3's default)."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity (transitions)."""
    learning_starts: int = 100
    """Steps of uniformly random actions before learning starts."""
    batch_size: int = 256
    """Minibatch size of each gradient step."""
    tau: float = 0.005
    """Polyak coefficient of the target networks."""
    train_freq: int = 1
    """Env steps (of every env together, per VecEnv step) between training phases."""
    gradient_steps: int = 1
    """Gradient steps per training phase."""
    actor_anchor_alpha: float | None = None
    """Fine-tuning only: TD3+BC's alpha anchoring the actor to its start (smaller holds it closer); None: the algorithm's own loss.

    Needs a pre-trained start; pre-training ignores it
    (:class:`~dgac.algorithms.policies.AnchoredTD3Policy`, ``AnchoredSACPolicy``; docs/presets.md)."""
    actor_anchor_filter: str = "none"
    """Fine-tuning only: where the anchor holds a replay state: ``none`` (every one), ``q`` or ``twin-q`` (docs/presets.md)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("buffer_size", "batch_size", "train_freq", "gradient_steps"):
            if getattr(self, name) <= 0:
                raise DgacError(f"{name} must be positive, got {getattr(self, name)}")
        if self.actor_anchor_alpha is not None and not self.actor_anchor_alpha > 0:
            raise DgacError(f"actor_anchor_alpha must be positive (or none), got {self.actor_anchor_alpha}")
        check_anchor_filter(self.actor_anchor_filter)
        if self.actor_anchor_filter != "none" and self.actor_anchor_alpha is None:
            raise DgacError("actor_anchor_filter filters the actor's anchor: set actor_anchor_alpha too")

    def stock_policy_class(self) -> type[BasePolicy]:
        """The SB3 policy class of the algorithm, without an anchor."""
        raise NotImplementedError

    def anchored_policy_class(self) -> type[BasePolicy]:
        """dgac's policy class that anchors the algorithm's actor loss."""
        raise NotImplementedError

    def policy_class(self) -> type[BasePolicy]:
        return self.stock_policy_class() if self.actor_anchor_alpha is None else self.anchored_policy_class()

    def policy_kwargs(self) -> dict[str, Any]:
        arch = list(self.net_arch)
        kwargs: dict[str, Any] = {"net_arch": {"pi": arch, "qf": list(arch)}, "activation_fn": self._activation()}
        if self.actor_anchor_alpha is not None:
            kwargs["actor_anchor_alpha"] = self.actor_anchor_alpha
            if self.actor_anchor_filter != "none":
                kwargs["actor_anchor_filter"] = self.actor_anchor_filter
        return kwargs

    def without_fine_tuning(self) -> OffPolicyHyperparams:
        return replace(self, actor_anchor_alpha=None, actor_anchor_filter="none")

    def model_kwargs(self) -> dict[str, Any]:
        return {
            "learning_rate": self.learning_rate,
            "buffer_size": self.buffer_size,
            "learning_starts": self.learning_starts,
            "batch_size": self.batch_size,
            "tau": self.tau,
            "gamma": self.gamma,
            "train_freq": self.train_freq,
            "gradient_steps": self.gradient_steps,
        }


@dataclass(frozen=True, kw_only=True)
class SACHyperparams(OffPolicyHyperparams):
    """Hyperparameters of an SB3 SAC model (SB3's defaults)."""

    algo: ClassVar[str] = "sac"

    ent_coef: str = "auto"
    """Entropy coefficient: ``auto`` (learned, starting at 1), ``auto_X`` (learned, from X) or a number."""
    target_entropy: str = "auto"
    """Target entropy of the learned coefficient (``auto``: minus the action dimension) or a number."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_ent_coef(self.ent_coef, "ent_coef")
        if self.target_entropy != "auto" and not _is_number(self.target_entropy):
            raise DgacError(f"target_entropy must be 'auto' or a number, got {self.target_entropy!r}")

    def algorithm_class(self) -> type[BaseAlgorithm]:
        return SAC

    def stock_policy_class(self) -> type[BasePolicy]:
        return SACPolicy

    def anchored_policy_class(self) -> type[BasePolicy]:
        return AnchoredSACPolicy

    def model_kwargs(self) -> dict[str, Any]:
        return {
            **super().model_kwargs(),
            "ent_coef": _number_or_text(self.ent_coef),
            "target_entropy": _number_or_text(self.target_entropy),
        }


@dataclass(frozen=True, kw_only=True)
class TD3Hyperparams(OffPolicyHyperparams):
    """Hyperparameters of an SB3 TD3 model (SB3's defaults, plus exploration noise)."""

    algo: ClassVar[str] = "td3"

    learning_rate: float = 1e-3
    """Learning rate of the actor and the critics (SB3's TD3 default)."""
    policy_delay: int = 2
    """Critic updates per actor (and target) update."""
    target_policy_noise: float = 0.2
    """Std of the target policy smoothing noise."""
    target_noise_clip: float = 0.5
    """Bound of the target policy smoothing noise."""
    action_noise: float = 0.1
    """Std of the Gaussian exploration noise on the normalised action (0: none, SB3's default)."""

    def algorithm_class(self) -> type[BaseAlgorithm]:
        return TD3

    def stock_policy_class(self) -> type[BasePolicy]:
        return TD3Policy

    def anchored_policy_class(self) -> type[BasePolicy]:
        return AnchoredTD3Policy

    def model_kwargs(self) -> dict[str, Any]:
        return {
            **super().model_kwargs(),
            "policy_delay": self.policy_delay,
            "target_policy_noise": self.target_policy_noise,
            "target_noise_clip": self.target_noise_clip,
        }

    def build_model(
        self, env: Any, policy_kwargs: dict[str, Any], *, seed: int, tensorboard_log: str | None = None
    ) -> BaseAlgorithm:
        model = super().build_model(env, policy_kwargs, seed=seed, tensorboard_log=tensorboard_log)
        if self.action_noise > 0:
            # Set after construction because its size is the model's action dimension.
            from stable_baselines3.common.noise import NormalActionNoise

            dim = int(np.prod(model.action_space.shape))
            model.action_noise = NormalActionNoise(np.zeros(dim), self.action_noise * np.ones(dim))
        return model


def _check_rate(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise DgacError(f"{name} must be a positive number, got {value}")


def _rollout_batch(batch_size: int, n_steps: int, total: int) -> int:
    """The minibatch size for a rollout of ``total`` steps: full if it was full, else no larger."""
    return total if batch_size == n_steps else min(batch_size, total)


def check_ent_coef(value: str, name: str) -> None:
    """Raise a one-line error unless ``value`` is an entropy coefficient SB3's SAC takes.

    That is ``auto``, ``auto_X`` (learned, starting at X > 0) or a fixed number X >= 0.
    """
    if value == "auto":
        return
    learned = value.startswith("auto_")
    number = value[len("auto_"):] if learned else value
    if not (_is_number(number) and (float(number) > 0 if learned else float(number) >= 0)):
        raise DgacError(f"{name} must be 'auto', 'auto_X' (X > 0) or a number X >= 0, got {value!r}")


def _is_number(value: str) -> bool:
    return isinstance(_number_or_text(value), float)


def _number_or_text(value: str) -> float | str:
    try:
        return float(value)
    except ValueError:
        return value


ALGORITHM_PRESETS: dict[str, dict[str, Hyperparams]] = {
    "ppo": {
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
            # The reference PPO's separate value loop (Spinning Up's train_v_iters=80):
            # policy-only joint steps, then value passes the KL stop does not end.
            vf_coef=0.0,
            value_epochs=80,
        ),
        "sb3": PPOHyperparams(),
    },
    "a2c": {
        "paper": A2CHyperparams(
            learning_rate=3e-4,
            value_learning_rate=1e-3,
            n_steps=4000,
            gamma=0.99,
            gae_lambda=0.97,
            log_std_init=-0.5,
        ),
        "sb3": A2CHyperparams(),
    },
    "trpo": {
        "paper": TRPOHyperparams(
            learning_rate=1e-3,  # Table A.1's value lr: TRPO's optimizer only fits the value net
            n_steps=4000,
            batch_size=4000,  # 80 full-batch value passes, as the reference (Spinning Up) TRPO and PPO
            n_critic_updates=80,
            gamma=0.99,
            gae_lambda=0.97,
            target_kl=0.01,
            log_std_init=-0.5,
        ),
        "sb3": TRPOHyperparams(),
    },
    "sac": {"sb3": SACHyperparams()},
    "td3": {"sb3": TD3Hyperparams()},
}
"""Presets by algorithm, then by name; the first of each is the algorithm's default."""



def default_preset(algo: str) -> str:
    """The preset used when none is named: ``paper`` where it exists, else ``sb3``."""
    return next(iter(_presets_of(algo)))


def get_preset(name: str | None, algo: str = "ppo") -> Hyperparams:
    """Return ``algo``'s preset ``name`` (its default if ``None``) or raise a one-line error.

    ``name`` may change fields of the preset after a colon, e.g.
    ``sb3:ent_coef=auto_0.1,learning_starts=1000`` or ``paper:n_steps=8,net_arch=128x128``
    (tuples are written with ``x``, ``none`` clears an optional field). The whole
    string is the preset's name wherever it is recorded (run.json, bench results),
    so a changed preset is a different run.
    """
    presets = _presets_of(algo)
    if name is None:
        name = default_preset(algo)
    base, _, changes = name.partition(":")
    try:
        preset = presets[base]
    except KeyError:
        known = {n for p in ALGORITHM_PRESETS.values() for n in p}
        if base in known:
            raise DgacError(
                f"preset {base!r} does not apply to {algo}; choose one of {', '.join(presets)}"
            ) from None
        raise DgacError(f"unknown preset {base!r}; choose one of {', '.join(presets)}") from None
    if not changes:
        return preset
    return replace(preset, **_parse_changes(type(preset), changes, name))


def _parse_changes(cls: type[Hyperparams], changes: str, name: str) -> dict[str, Any]:
    """``field=value,...`` as typed keyword arguments of ``cls``."""
    hints = typing.get_type_hints(cls)
    fields = sorted(f.name for f in dataclasses.fields(cls))
    parsed: dict[str, Any] = {}
    for item in changes.split(","):
        key, eq, text = (part.strip() for part in item.partition("="))
        if not eq or not key or not text:
            raise DgacError(f"preset {name!r}: write each change as field=value, got {item!r}")
        if key not in fields:
            raise DgacError(f"preset {name!r}: {cls.algo} has no hyperparameter {key!r}; choose from {', '.join(fields)}")
        parsed[key] = _parse_value(hints[key], text, f"preset {name!r}: {key}")
    return parsed


def _parse_value(annotation: Any, text: str, what: str) -> Any:
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if type(None) in typing.get_args(annotation):
        if text.lower() == "none":
            return None
        annotation = args[0]
    origin = typing.get_origin(annotation)
    try:
        if origin is tuple:
            return tuple(int(part) for part in text.split("x"))
        if annotation is bool:
            if text.lower() not in ("true", "false"):
                raise ValueError
            return text.lower() == "true"
        return annotation(text)
    except ValueError:
        expected = "sizes such as 256x256" if origin is tuple else getattr(annotation, "__name__", str(annotation))
        raise DgacError(f"{what} must be {expected}, got {text!r}") from None


def _presets_of(algo: str) -> dict[str, Hyperparams]:
    try:
        return ALGORITHM_PRESETS[algo]
    except KeyError:
        raise DgacError(f"unknown algorithm {algo!r}; choose one of {', '.join(sorted(ALGORITHM_PRESETS))}") from None
