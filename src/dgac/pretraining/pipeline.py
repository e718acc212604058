"""Pre-training end to end: actor phase in E_pi, then critic phase in E_v (Algorithm 1).

The two phases differ by algorithm family, so each family has a
:class:`Pretrainer` (registered in :data:`PRETRAINERS` under the family name its
hyperparameter class declares): it builds the E_pi learner, runs it, and fits the
critic. The rest (presets, network construction, E_v, the order of the phases)
is shared.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy

from dgac.algorithms.ensembles import DEFAULT_NET_ARCH
from dgac.algorithms.policies import FixedObservationNormalizer
from dgac.algorithms.presets import (
    OFF_POLICY,
    ON_POLICY,
    Hyperparams,
    OffPolicyHyperparams,
    OnPolicyHyperparams,
    get_preset,
)
from dgac.data import Demonstrations
from dgac.envs import DemoCriticEnv
from dgac.errors import DgacError
from dgac.pretraining.actor import build_actor_model, pretrain_actor
from dgac.pretraining.bc import BCSettings, clone_actor
from dgac.pretraining.clone import JOINS, CloneReport, CloneSettings, clone_ensemble
from dgac.pretraining.critic import pretrain_critic
from dgac.pretraining.off_policy import build_off_policy_actor_model, pretrain_off_policy_actor, pretrain_q_critic
from dgac.pretraining.settings import ActorPretrainSettings, CriticPretrainSettings, PretrainSettings

_NETWORK_KWARGS = ("features_extractor_class", "features_extractor_kwargs")
"""``policy_kwargs`` of the target preset that shape the network beyond what :meth:`Hyperparams.policy_kwargs` gives."""


@dataclass(frozen=True, kw_only=True)
class PhaseCost:
    """What one pre-training phase cost.

    Attributes:
        wall_s: Wall-clock seconds.
        cpu_s: CPU seconds of this process over the phase, all threads together
            (on a shared machine wall time overstates the cost; with several
            torch threads this can exceed ``wall_s``).
        steps: The actor phase's E_pi steps (0 when a supervised learner, ``bc`` or
            ``clone``, fitted pi' without E_pi); the critic phase's E_v frames
            regressed on (every round's batch).
    """

    wall_s: float
    cpu_s: float
    steps: int

    def __post_init__(self) -> None:
        for name in ("wall_s", "cpu_s", "steps"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"PhaseCost.{name} must be 0 or more, got {getattr(self, name)}")


def _clock() -> tuple[float, float]:
    """Now, as wall-clock and process CPU seconds, for :func:`_cost_since`."""
    return time.perf_counter(), time.process_time()


def _cost_since(start: tuple[float, float], steps: int) -> PhaseCost:
    """The cost of a phase that began at ``start`` (a :func:`_clock` reading) and took ``steps``."""
    wall, cpu = _clock()
    return PhaseCost(wall_s=wall - start[0], cpu_s=cpu - start[1], steps=steps)


@dataclass(frozen=True, kw_only=True, eq=False)
class PretrainedNets:
    """The result of pre-training, ready to be loaded into a target model.

    Both are whole SB3 policies of the target model's class, so every tensor has
    a counterpart in the target model.

    Attributes:
        actor: Policy network holding pi' (its value path, or its Q-nets for SAC and
            TD3, is the discarded auxiliary critic); TD3's ``actor_target`` equals its actor.
        critic: Policy network holding v' (or Q' and an equal ``critic_target``); its
            policy path is unused.
        hyperparams: The preset both were built with.
        policy_kwargs: SB3 ``policy_kwargs`` both were built with; the target model
            must use the same so that every tensor has a home.
        critic_losses: Per critic round, the MSE of v' on its batch before and after the round.
        actor_losses: With the ``bc`` or ``clone`` actor learner, the scaled-action MSE of
            each epoch (of the final fit); empty otherwise.
        clone_report: With the ``clone`` actor learner, what it did (epochs chosen,
            held-out errors, steps); None otherwise.
        settings: The settings used (``hyperparams.algo`` names the target algorithm).
        actor_cost: Wall and CPU time and E_pi steps of the actor phase.
        critic_cost: Wall and CPU time and E_v frames of the critic phase.
    """

    actor: BasePolicy
    critic: BasePolicy
    hyperparams: Hyperparams
    policy_kwargs: dict[str, Any]
    settings: PretrainSettings
    actor_cost: PhaseCost
    critic_cost: PhaseCost
    critic_losses: list[tuple[float, float]] = field(default_factory=list)
    actor_losses: list[float] = field(default_factory=list)
    clone_report: CloneReport | None = None


def policy_kwargs_for(
    demos: Demonstrations, hyperparams: Hyperparams, *, normalize_observations: bool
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


def _action_dim(demos: Demonstrations) -> int:
    return int(np.prod(demos.action_space.shape))


def joined_policy_kwargs(
    policy_kwargs: dict[str, Any], settings: PretrainSettings, demos: Demonstrations
) -> dict[str, Any]:
    """``policy_kwargs`` with the ``net_arch`` of ``settings``' joined clones (the same dict for one clone)."""
    members = settings.clone_members
    if members is None:
        raise ValueError("clone.members is not resolved for the target (PretrainSettings.for_target)")
    if members == 1:
        return policy_kwargs
    return JOINS[settings.clone.join].joined_policy_kwargs(policy_kwargs, members, _action_dim(demos))  # type: ignore[union-attr]


def build_policy(
    demos: Demonstrations, hyperparams: Hyperparams, policy_kwargs: dict[str, Any], *, seed: int
) -> BasePolicy:
    """A fresh policy network of the target model's class and shape, seeded locally."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return hyperparams.policy_class_for(policy_kwargs)(  # type: ignore[call-arg]
            demos.observation_space,
            demos.action_space,
            lambda _: hyperparams.learning_rate,
            **policy_kwargs,
        )


class Pretrainer:
    """How one algorithm family runs the actor phase and the critic phase."""

    family: ClassVar[str] = ""
    default_learner: ClassVar[str] = "target"
    """The actor-phase learner when the settings leave it unset (see ``ActorPretrainSettings.learner``)."""

    def learn_actor(
        self,
        demos: Demonstrations,
        settings: PretrainSettings,
        hyperparams: Hyperparams,
        policy_kwargs: dict[str, Any],
        *,
        seed: int,
        progress_bar: bool,
        tensorboard_log: str | None,
    ) -> tuple[BasePolicy, list[float], CloneReport | None, int]:
        """The actor phase: pi', the per-epoch losses of a supervised learner (empty for E_pi's), the clone report, the E_pi steps."""
        if settings.actor.learner == "clone":
            # Each member has the preset's network (several: the join's member_net_arch); ``policy_kwargs``
            # names their join (joined_policy_kwargs).
            clone = settings.clone or CloneSettings()
            member_arch = hyperparams.policy_kwargs().get("net_arch", DEFAULT_NET_ARCH)
            if clone.members is not None and clone.members > 1:
                member_arch = JOINS[clone.join].member_net_arch(member_arch, _action_dim(demos))
            member_kwargs = {k: v for k, v in policy_kwargs.items() if k != "clipped_members"} | {"net_arch": member_arch}
            policy, report = clone_ensemble(
                lambda at: build_policy(demos, hyperparams, member_kwargs, seed=at),
                lambda: build_policy(demos, hyperparams, policy_kwargs, seed=seed),
                demos,
                clone,
                epochs=settings.actor.epochs,
                seed=seed,
            )
            return policy, report.train_losses, report, 0
        cloned = self._clone_actor(demos, settings, hyperparams, policy_kwargs, seed=seed)
        if cloned is not None:
            return (*cloned, None, 0)
        model = self.build_actor_model(
            demos, settings.actor, hyperparams, policy_kwargs, seed=seed, tensorboard_log=tensorboard_log
        )
        self.train_actor(model, settings.actor, progress_bar=progress_bar)
        return model.policy, [], None, model.num_timesteps

    def _clone_actor(
        self,
        demos: Demonstrations,
        settings: PretrainSettings,
        hyperparams: Hyperparams,
        policy_kwargs: dict[str, Any],
        *,
        seed: int,
    ) -> tuple[BasePolicy, list[float]] | None:
        """pi' and its losses when ``settings.actor.learner`` is a supervised one; None: learn it in E_pi."""
        if settings.actor.learner != "bc":
            return None
        # Departs from Algorithm 1, lines 2-5 (ActorPretrainSettings.learner): the
        # target's own network, its deterministic action (the Gaussian's mean, or
        # SAC's / TD3's squashed action) regressed onto the expert's; E_pi is not
        # built. The log-std keeps the preset's initial value, as for bc.
        policy = build_policy(demos, hyperparams, policy_kwargs, seed=seed)
        losses = clone_actor(policy, demos, settings.bc or BCSettings(), seed=seed)
        return policy, losses

    def build_actor_model(
        self,
        demos: Demonstrations,
        settings: ActorPretrainSettings,
        hyperparams: Hyperparams,
        policy_kwargs: dict[str, Any],
        *,
        seed: int,
        tensorboard_log: str | None,
    ) -> BaseAlgorithm:
        """The learner of pi' in E_pi."""
        raise NotImplementedError

    def train_actor(self, model: BaseAlgorithm, settings: ActorPretrainSettings, *, progress_bar: bool) -> None:
        """Run the actor phase."""
        raise NotImplementedError

    def train_critic(
        self,
        critic: BasePolicy,
        actor: BasePolicy,
        env: DemoCriticEnv,
        settings: CriticPretrainSettings,
        *,
        seed: int,
        on_epoch: Callable[[int, float], None] | None,
    ) -> list[tuple[float, float]]:
        """Fit ``critic``'s value (or Q) path; return the per-round MSE before and after."""
        raise NotImplementedError


class OnPolicyPretrainer(Pretrainer):
    """PPO, A2C, TRPO: the algorithm on E_pi, then V(s) regressed on returns-to-go."""

    family = ON_POLICY
    default_learner = "ppo"

    def build_actor_model(
        self,
        demos: Demonstrations,
        settings: ActorPretrainSettings,
        hyperparams: Hyperparams,
        policy_kwargs: dict[str, Any],
        *,
        seed: int,
        tensorboard_log: str | None,
    ) -> BaseAlgorithm:
        assert isinstance(hyperparams, OnPolicyHyperparams)
        learner, learner_kwargs = self._learner(hyperparams, policy_kwargs, settings.learner)
        return build_actor_model(demos, settings, learner, learner_kwargs, seed=seed, tensorboard_log=tensorboard_log)

    @staticmethod
    def _learner(
        hyperparams: OnPolicyHyperparams, policy_kwargs: dict[str, Any], learner: str | None
    ) -> tuple[OnPolicyHyperparams, dict[str, Any]]:
        """The hyperparameters and policy kwargs of the algorithm that learns pi' in E_pi.

        ``ppo`` (the default) for A2C and TRPO is the paper's PPO (Table A.1) on the
        target preset's network: same layers, activation, initial log-std and
        observation normaliser, so every actor tensor has the same name and shape
        and the policy loads into the target model as it is. Only the optimiser
        (and its value learning-rate split) differs, and it is not transferred.
        """
        if learner in ("target", "bc", "clone") or hyperparams.algo == "ppo":
            return hyperparams, policy_kwargs
        ppo = replace(
            get_preset("paper", "ppo"),
            net_arch=hyperparams.net_arch,
            activation=hyperparams.activation,
            log_std_init=hyperparams.log_std_init,
        )
        kwargs = ppo.policy_kwargs()
        kwargs.update({k: v for k, v in policy_kwargs.items() if k in _NETWORK_KWARGS})
        return ppo, kwargs

    def train_actor(self, model: BaseAlgorithm, settings: ActorPretrainSettings, *, progress_bar: bool) -> None:
        assert isinstance(model, OnPolicyAlgorithm)
        pretrain_actor(model, settings, progress_bar=progress_bar)

    def train_critic(
        self,
        critic: BasePolicy,
        actor: BasePolicy,
        env: DemoCriticEnv,
        settings: CriticPretrainSettings,
        *,
        seed: int,
        on_epoch: Callable[[int, float], None] | None,
    ) -> list[tuple[float, float]]:
        assert isinstance(critic, ActorCriticPolicy)
        return pretrain_critic(critic, env, settings, seed=seed, on_epoch=on_epoch)


class OffPolicyPretrainer(Pretrainer):
    """SAC, TD3: the algorithm on E_pi, then both Q(s, a^D) regressed on returns-to-go."""

    family = OFF_POLICY

    def build_actor_model(
        self,
        demos: Demonstrations,
        settings: ActorPretrainSettings,
        hyperparams: Hyperparams,
        policy_kwargs: dict[str, Any],
        *,
        seed: int,
        tensorboard_log: str | None,
    ) -> BaseAlgorithm:
        assert isinstance(hyperparams, OffPolicyHyperparams)
        return build_off_policy_actor_model(
            demos, settings, hyperparams, policy_kwargs, seed=seed, tensorboard_log=tensorboard_log
        )

    def train_actor(self, model: BaseAlgorithm, settings: ActorPretrainSettings, *, progress_bar: bool) -> None:
        assert isinstance(model, OffPolicyAlgorithm)
        pretrain_off_policy_actor(model, settings, progress_bar=progress_bar)

    def train_critic(
        self,
        critic: BasePolicy,
        actor: BasePolicy,
        env: DemoCriticEnv,
        settings: CriticPretrainSettings,
        *,
        seed: int,
        on_epoch: Callable[[int, float], None] | None,
    ) -> list[tuple[float, float]]:
        return pretrain_q_critic(critic, actor, env, settings, seed=seed, on_epoch=on_epoch)


PRETRAINERS: dict[str, type[Pretrainer]] = {cls.family: cls for cls in (OnPolicyPretrainer, OffPolicyPretrainer)}
"""Pre-trainers by algorithm family."""


def get_pretrainer(family: str) -> Pretrainer:
    """The pre-trainer of ``family`` (as a hyperparameter class declares it)."""
    try:
        return PRETRAINERS[family]()
    except KeyError:
        raise DgacError(f"internal: no pre-trainer for algorithm family {family!r}") from None


def actor_learner_hyperparams(settings: PretrainSettings, hyperparams: Hyperparams) -> Hyperparams:
    """The hyperparameters of the algorithm that learns pi' in E_pi under ``settings`` for the target ``hyperparams``.

    The target's preset, except for A2C and TRPO with the ``ppo`` learner (their
    default), where it is the paper's PPO on the target's network. These are the
    values before the actor phase's own replacements (rollout length, discount,
    KL bound, SB3's joint value step: :func:`dgac.pretraining.actor.build_actor_model`),
    which follow from ``settings.actor``; bench result files record them as such.
    """
    hyperparams = hyperparams.without_fine_tuning()
    pretrainer = get_pretrainer(hyperparams.family)
    learner = settings.actor.learner or pretrainer.default_learner
    if isinstance(pretrainer, OnPolicyPretrainer) and isinstance(hyperparams, OnPolicyHyperparams):
        return pretrainer._learner(hyperparams, {}, learner)[0]
    return hyperparams


def pretrain(
    demos: Demonstrations,
    settings: PretrainSettings,
    hyperparams: Hyperparams,
    *,
    seed: int,
    progress_bar: bool = False,
    tensorboard_log: str | None = None,
    on_critic_epoch: Callable[[int, float], None] | None = None,
) -> PretrainedNets:
    """Pre-train pi' (in E_pi, or by regression: the ``bc`` and ``clone`` learners) and v' (or Q') in E_v for ``hyperparams.algo``.

    Args:
        demos: Validated demonstrations.
        settings: How to pre-train.
        hyperparams: The target algorithm's resolved preset (``get_preset(preset, algo)``,
            or ``TrainSettings.hyperparams``): the networks are built for it.
        seed: Seed of the networks' initialisation and of both demonstration environments.
        progress_bar: Show a progress bar during the actor phase.
        tensorboard_log: Directory for the actor phase's TensorBoard logs.
        on_critic_epoch: Called with ``(epoch, mse)`` after each critic round.
    """
    # Fine-tuning's own settings (TD3's actor anchor) play no part here, and the
    # pre-trained model stays a stock one.
    settings.check_target(hyperparams)
    hyperparams = hyperparams.without_fine_tuning()
    pretrainer = get_pretrainer(hyperparams.family)
    # Resolved here, so the returned settings name the learner and the kernel width that ran.
    settings = replace(settings, actor=settings.actor.for_family(hyperparams.family))
    if settings.actor.learner is None:
        settings = replace(settings, actor=replace(settings.actor, learner=pretrainer.default_learner))
    settings = settings.for_target(hyperparams, demos.action_space)
    policy_kwargs = joined_policy_kwargs(
        policy_kwargs_for(demos, hyperparams, normalize_observations=settings.normalize_observations), settings, demos
    )
    start = _clock()
    actor, actor_losses, clone_report, actor_steps = pretrainer.learn_actor(
        demos, settings, hyperparams, policy_kwargs, seed=seed, progress_bar=progress_bar, tensorboard_log=tensorboard_log
    )
    actor_cost = _cost_since(start, actor_steps)
    start = _clock()
    critic = build_policy(demos, hyperparams, policy_kwargs, seed=seed + 1)
    critic_env = DemoCriticEnv(demos, gamma=hyperparams.gamma, order=settings.critic.order)
    losses = pretrainer.train_critic(
        critic, actor, critic_env, settings.critic, seed=seed, on_epoch=on_critic_epoch
    )
    # Every round regresses on a batch of exactly steps_per_epoch frames.
    critic_cost = _cost_since(start, settings.critic.epochs * settings.critic.steps_per_epoch)
    actor.set_training_mode(False)
    return PretrainedNets(
        actor=actor,
        critic=critic,
        hyperparams=hyperparams,
        policy_kwargs=policy_kwargs,
        settings=settings,
        actor_cost=actor_cost,
        critic_cost=critic_cost,
        critic_losses=losses,
        actor_losses=actor_losses,
        clone_report=clone_report,
    )
