"""Adapters between pre-trained networks and the target RL algorithm.

An adapter knows how to build the target algorithm's model and where that model
keeps its actor and its critic, so that pre-trained weights can be loaded into them
(Algorithm 1, line 10). Where a model keeps them is a matter of its algorithm
family (one SB3 ``ActorCriticPolicy``, or an actor and twin Q critics), so there is
one adapter class per family, registered with :func:`register_adapter`, and every
algorithm of that family in :data:`~dgac.algorithms.presets.ALGORITHM_PRESETS` is
served by it. Adding an algorithm is its hyperparameter class and presets in
:mod:`dgac.algorithms.presets`; a new adapter only for a new family.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import gymnasium as gym
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy

from dgac.algorithms.presets import ALGORITHM_PRESETS, Hyperparams, default_preset, get_preset
from dgac.errors import DgacError

if TYPE_CHECKING:  # data builds on algorithms; only the type is named here
    from dgac.data import Demonstrations


class PretrainedWeights(Protocol):
    """What :meth:`AlgorithmAdapter.transfer` reads (``dgac.pretraining.PretrainedNets`` has it)."""

    @property
    def actor(self) -> BasePolicy:
        """A policy of the target model's class holding pi'."""
        ...

    @property
    def critic(self) -> BasePolicy:
        """A policy of the target model's class holding v' (or Q')."""
        ...

    @property
    def hyperparams(self) -> Hyperparams:
        """The preset both were built with."""
        ...


class AlgorithmAdapter:
    """Builds a target model of one algorithm and loads pre-trained weights into it.

    Subclasses (one per algorithm family) set :attr:`family` and implement
    :meth:`_transfer`; :meth:`_seed_replay_buffer` where the family has a replay
    buffer.

    Args:
        name: The algorithm (a key of :data:`~dgac.algorithms.presets.ALGORITHM_PRESETS`).
    """

    family: ClassVar[str] = ""
    """``on_policy`` or ``off_policy``: the family of the algorithms served (as their hyperparameter classes declare)."""

    def __init__(self, name: str) -> None:
        self.name = name

    @property
    def algorithm_class(self) -> type[BaseAlgorithm]:
        """The stock SB3 / sb3-contrib class of this adapter's models (what they load as).

        A preset may build a subclass of it (PPO's ``paper`` builds
        :class:`~dgac.algorithms.value_fit.PPOWithValueFit`); saved, its models are
        still this class's.
        """
        built = get_preset(None, self.name).algorithm_class()
        return next(c for c in built.__mro__ if c.__module__.split(".")[0] in ("stable_baselines3", "sb3_contrib"))

    @property
    def default_preset(self) -> str:
        """The preset used when none is named."""
        return default_preset(self.name)

    def build(
        self,
        env: gym.Env | Any,
        hyperparams: Hyperparams,
        policy_kwargs: dict[str, Any],
        *,
        seed: int,
        tensorboard_log: str | None = None,
    ) -> BaseAlgorithm:
        """Create an untrained target model.

        Args:
            env: The target environment (or a VecEnv).
            hyperparams: The hyperparameter preset (one of this algorithm's).
            policy_kwargs: SB3 policy keyword arguments (as used in pre-training).
            seed: Seed of the model and its env.
            tensorboard_log: Directory for TensorBoard logs.
        """
        return self._build(env, hyperparams, policy_kwargs, seed=seed, tensorboard_log=tensorboard_log)

    def _build(
        self,
        env: gym.Env | Any,
        hyperparams: Hyperparams,
        policy_kwargs: dict[str, Any],
        *,
        seed: int,
        tensorboard_log: str | None,
    ) -> BaseAlgorithm:
        if hyperparams.algo != self.name:
            raise DgacError(
                f"{self.name} cannot be built from {hyperparams.algo} hyperparameters; "
                f"pre-train with --algo {self.name}"
            )
        return hyperparams.build_model(env, policy_kwargs, seed=seed, tensorboard_log=tensorboard_log)

    def transfer(self, model: BaseAlgorithm, nets: PretrainedWeights) -> BaseAlgorithm:
        """Load the pre-trained actor and critic into ``model`` (in place) and return it."""
        if nets.hyperparams.algo != self.name:
            raise DgacError(
                f"the networks were pre-trained for {nets.hyperparams.algo}, not {self.name}; "
                f"pre-train with --algo {self.name}"
            )
        with torch.no_grad():
            self._transfer(model, nets.actor, nets.critic)
        return model

    def load_start(self, model: BaseAlgorithm, start: BaseAlgorithm) -> BaseAlgorithm:
        """Load the actor and critic of ``start`` (a model of this algorithm, e.g. ``dgac pretrain``'s) into ``model``.

        The mapping of :meth:`transfer`, both halves taken from ``start``'s one
        policy; state that ``model``'s policy derives from what it loads (TD3's
        anchor prior) is derived from ``start``'s. In place; returns ``model``.
        """
        if not isinstance(start, self.algorithm_class):
            raise DgacError(
                f"the start model is a {type(start).__name__} model, not a {self.algorithm_class.__name__} one; "
                "start from a model of the algorithm being trained"
            )
        with torch.no_grad():
            self._transfer(model, start.policy, start.policy)
        return model

    def _transfer(self, model: BaseAlgorithm, actor: BasePolicy, critic: BasePolicy) -> None:
        """Load ``actor``'s actor half and ``critic``'s critic half into ``model``'s policy."""
        raise NotImplementedError

    def seed_replay_buffer(self, model: BaseAlgorithm, demos: Demonstrations) -> int:
        """Add every demonstration transition to ``model``'s replay buffer; return how many.

        Only off-policy algorithms have one; the others raise a one-line error.
        """
        return self._seed_replay_buffer(model, demos)

    def _seed_replay_buffer(self, model: BaseAlgorithm, demos: Demonstrations) -> int:
        raise DgacError(f"{self.name} has no replay buffer to seed with demonstrations; use sac or td3")


def merge_state_dicts(
    target: torch.nn.Module,
    sources: list[tuple[torch.nn.Module, tuple[str, ...]]],
) -> None:
    """Load into ``target`` the tensors of each source whose names start with its prefixes.

    Every tensor of ``target`` must be covered by exactly one source, so that no
    layer is silently left at its random initialisation, except those under
    ``target.DERIVED_STATE`` (name prefixes), which its ``load_state_dict``
    derives from the rest (TD3's anchor prior).

    Args:
        target: The module to load into.
        sources: ``(module, name prefixes)`` pairs.
    """
    derived: tuple[str, ...] = getattr(target, "DERIVED_STATE", ())
    state = {k: v for k, v in target.state_dict().items() if not (derived and k.startswith(derived))}
    covered: dict[str, str] = {}
    for module, prefixes in sources:
        source_state = module.state_dict()
        for key in state:
            if key.startswith(prefixes):
                if key in covered:
                    raise DgacError(f"internal: tensor {key} is claimed by two pre-trained networks")
                if key not in source_state or source_state[key].shape != state[key].shape:
                    raise DgacError(
                        f"the pre-trained network has no tensor {key} of shape {tuple(state[key].shape)}; "
                        "pre-train with the same preset and observation normalisation as the target model"
                    )
                state[key] = source_state[key].clone()
                covered[key] = type(module).__name__
    missing = sorted(set(state) - set(covered))
    if missing:
        raise DgacError(f"internal: no pre-trained source for tensors {missing}")
    target.load_state_dict(state)


ADAPTERS: dict[str, type[AlgorithmAdapter]] = {}
"""Adapter classes by algorithm name (filled in by :func:`register_adapter`)."""


def register_adapter(cls: type[AlgorithmAdapter]) -> type[AlgorithmAdapter]:
    """Class decorator: serve every algorithm of ``cls.family`` with ``cls`` (``--algo NAME``)."""
    for name, presets in ALGORITHM_PRESETS.items():
        if next(iter(presets.values())).family == cls.family:
            ADAPTERS[name] = cls
    return cls


def get_adapter(name: str) -> AlgorithmAdapter:
    """Return an adapter instance for ``name`` or raise a one-line error listing the choices."""
    try:
        return ADAPTERS[name](name)
    except KeyError:
        raise DgacError(f"unknown algorithm {name!r}; choose one of {', '.join(sorted(ADAPTERS))}") from None
