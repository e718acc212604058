"""Adapters between pre-trained networks and the target RL algorithm.

An adapter knows how to build the target algorithm's model and where that model
keeps its actor and its critic, so that pre-trained weights can be loaded into them
(Algorithm 1, line 10). Everything else is shared; adding an algorithm is one
adapter class registered in :data:`ADAPTERS`, beside its hyperparameter class and
presets in :mod:`dgac.pretraining.presets` (they live there because the actor
phase builds the same algorithm on E_pi, and imports flow from pretraining to
algorithms).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import torch
from stable_baselines3.common.base_class import BaseAlgorithm

from dgac.data import Demonstrations
from dgac.errors import DgacError
from dgac.pretraining import Hyperparams, PretrainedNets, default_preset, get_preset


class AlgorithmAdapter:
    """Builds a target model and loads pre-trained weights into it.

    Subclasses set :attr:`name` (which is also the key of the algorithm's presets)
    and implement :meth:`_transfer`; :meth:`_seed_replay_buffer` where the
    algorithm has a replay buffer.
    """

    name: ClassVar[str] = ""

    @property
    def family(self) -> str:
        """``on_policy`` or ``off_policy``: which pre-trainer the algorithm's presets use."""
        return get_preset(None, self.name).family

    @property
    def algorithm_class(self) -> type[BaseAlgorithm]:
        """The stock SB3 / sb3-contrib class of this adapter's models (what they load as).

        A preset may build a subclass of it (PPO's ``paper`` builds
        :class:`~dgac.pretraining.value_fit.PPOWithValueFit`); saved, its models are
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

    def transfer(self, model: BaseAlgorithm, nets: PretrainedNets) -> BaseAlgorithm:
        """Load the pre-trained actor and critic into ``model`` (in place) and return it."""
        if nets.hyperparams.algo != self.name:
            raise DgacError(
                f"the networks were pre-trained for {nets.hyperparams.algo}, not {self.name}; "
                f"pre-train with --algo {self.name}"
            )
        with torch.no_grad():
            self._transfer(model, nets)
        return model

    def _transfer(self, model: BaseAlgorithm, nets: PretrainedNets) -> None:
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
    layer is silently left at its random initialisation.

    Args:
        target: The module to load into.
        sources: ``(module, name prefixes)`` pairs.
    """
    state = target.state_dict()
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
"""Adapters by algorithm name (filled in by the modules that define them)."""


def register_adapter(cls: type[AlgorithmAdapter]) -> type[AlgorithmAdapter]:
    """Class decorator: make ``cls`` available as ``--algo cls.name``."""
    ADAPTERS[cls.name] = cls
    return cls


def get_adapter(name: str) -> AlgorithmAdapter:
    """Return an adapter instance for ``name`` or raise a one-line error listing the choices."""
    try:
        return ADAPTERS[name]()
    except KeyError:
        raise DgacError(f"unknown algorithm {name!r}; choose one of {', '.join(sorted(ADAPTERS))}") from None
