"""Anchors: callbacks that hold a pre-trained policy near what it was taught while RL fine-tunes it.

Each anchor is an SB3 ``BaseCallback`` registered by name in :data:`ANCHORS`. Its
work happens right after each of the algorithm's updates: SB3 calls
``on_rollout_start`` after ``train()`` on the previous rollout, and
``on_training_end`` after the last one, so an anchor's step is part of that
update as far as the next rollout and any evaluation are concerned. Anchors keep
no state of their own: what they do at an update depends on its index, which is
derived from ``num_timesteps``, and on the global random generators, so a resumed
run (see :mod:`dgac.experiments.runs.resume`) anchors exactly as the uninterrupted one.

Written ``name`` or ``name:field=value,...`` (e.g. ``demo-bc:weight=0.5``) in
``TrainSettings.anchors``. Most apply to the on-policy algorithms; ``actor-anchor``
(SAC, TD3) acts inside the algorithm's actor loss instead, through the policy
class it chooses (:meth:`Anchor.hyperparams_for`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch
from sb3_contrib import TRPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy

from dgac.algorithms.policies import ANCHORED_POLICIES, check_anchor_filter, give_actor_its_own_rate
from dgac.algorithms.presets import Hyperparams, OffPolicyHyperparams
from dgac.data import Demonstrations
from dgac.errors import DgacError
from dgac.pretraining.bc import actor_parameters, deterministic_action, space_action_scale, state_independent_log_std


@dataclass(frozen=True, kw_only=True)
class AnchorContext:
    """What an anchor may draw on besides the model.

    Attributes:
        demos: The demonstrations the policy was taught from, or None if the run has none.
        start_timesteps: The step count the policy was taught at (0: the run's start).
        taught: A frozen copy of the policy as it was taught (the run's start), or None
            for a run from scratch or one whose anchors do not need it.
    """

    demos: Demonstrations | None
    start_timesteps: int = 0
    taught: ActorCriticPolicy | None = None


class Anchor(BaseCallback):
    """A named component of fine-tuning; subclasses implement :meth:`_after_update`.

    Class attributes:
        name: The registry key.
        needs_demos: Whether the run must have demonstrations.
        needs_taught: Whether the run must keep a copy of the policy as it was taught.
        on_policy: Whether it applies to the on-policy algorithms (ppo, a2c, trpo)
            or else to the off-policy ones (sac, td3).
        needs_start: Whether it holds the actor the run starts from, so the run needs a pre-trained start.
        Parameters: The frozen dataclass of its settings (fields changed after a colon).
    """

    name: ClassVar[str] = ""
    needs_demos: ClassVar[bool] = False
    needs_taught: ClassVar[bool] = False
    on_policy: ClassVar[bool] = True
    needs_start: ClassVar[bool] = False

    @dataclass(frozen=True, kw_only=True)
    class Parameters:
        """No settings."""

    def __init__(self, parameters: Any, context: AnchorContext) -> None:
        super().__init__()
        self.parameters = parameters
        self.context = context
        self._anchored_at = -1

    @classmethod
    def hyperparams_for(cls, hyperparams: Hyperparams, parameters: Any) -> Hyperparams:
        """The hyperparameters the model is built with under this anchor (most anchors leave them as they are)."""
        return cls._hyperparams(hyperparams, parameters)

    @classmethod
    def _hyperparams(cls, hyperparams: Hyperparams, parameters: Any) -> Hyperparams:
        return hyperparams

    def _on_training_start(self) -> None:
        self._anchored_at = self.num_timesteps  # no update has happened at the step learn() starts from
        self._on_learn_start()

    def _on_rollout_start(self) -> None:
        self._after_update_if_new()

    def _on_rollout_end(self) -> None:
        self._before_update()

    def _on_training_end(self) -> None:
        self._after_update_if_new()

    def _on_step(self) -> bool:
        return True

    def steps_since_taught(self) -> int:
        """Env steps since the policy was taught (0 before it)."""
        return max(0, self.num_timesteps - self.context.start_timesteps)

    def update_index(self) -> int:
        """k of the k-th update since the policy was taught: the one just made, or the one due on the new rollout."""
        model = self.model
        assert isinstance(model, OnPolicyAlgorithm)
        return self.steps_since_taught() // (model.n_steps * model.n_envs)

    def _after_update_if_new(self) -> None:
        if self.num_timesteps > self._anchored_at:
            self._anchored_at = self.num_timesteps
            self._after_update()

    def _on_learn_start(self) -> None:
        """Called once when ``learn`` starts (also on a resume)."""

    def _before_update(self) -> None:
        """Called once a rollout is collected, right before the algorithm's update on it."""

    def _after_update(self) -> None:
        """Called right after each update of the algorithm, with :meth:`update_index` counting it."""


@dataclass(frozen=True, kw_only=True)
class CloningParameters:
    """Settings of an anchor that clones target actions in plain SGD steps after each update."""

    label: ClassVar[str] = ""

    learning_rate: float = 0.1
    """SGD step size at the first update (DAPG's lambda_0, on the cloning loss)."""
    decay: float = 0.95
    """Factor the step size is multiplied by at each update (DAPG's lambda_1)."""
    steps: int = 8
    """Gradient steps on the cloning loss after each update."""
    batch_size: int = 256
    """Frames per step."""

    def __post_init__(self) -> None:
        for name in ("learning_rate", "steps", "batch_size"):
            if not getattr(self, name) > 0:
                raise DgacError(f"{self.label}: {name} must be positive, got {getattr(self, name)}")
        if not 0 < self.decay <= 1:
            raise DgacError(f"{self.label}: decay must be in (0, 1], got {self.decay}")


class _ActionCloning(Anchor):
    """Plain SGD steps on a cloning loss after each update, with a step size that decays per update.

    DAPG (Rajeswaran et al. 2018) adds the demonstrations' log-likelihood to the
    policy gradient with the weight ``lambda_0 lambda_1^k``. These anchors keep that
    schedule but take the clone's own loss (squared error of the mean action,
    each dimension scaled by half its range, as :mod:`dgac.pretraining.bc`) in
    separate plain gradient steps after the algorithm's update: the log-std is
    left to RL (a likelihood term would shrink it, and exploration with it), and
    the algorithm's loss and loop stay SB3's.

    The steps are SGD's, on an optimiser of their own, for two reasons. A step of
    the policy's Adam would also re-apply the momentum of the algorithm's last
    update, and Adam's steps have about the same size whatever the gradient's, so
    they would move a policy that still matches its target as much as one that has
    drifted. A gradient step is zero where the clone still fits and grows with the
    drift, which is what an anchor should do. Subclasses say what is cloned
    (:meth:`_targets`).
    """

    def _on_learn_start(self) -> None:
        policy = self.model.policy
        if not isinstance(policy, ActorCriticPolicy):
            raise DgacError(f"anchor {self.name!r} needs an actor-critic policy")
        self._scale = torch.as_tensor(space_action_scale(policy.action_space), dtype=torch.float32)
        self._parameters = list(actor_parameters(policy))
        # Plain SGD keeps no state, so a resumed run steps exactly as the uninterrupted one.
        self._optimizer = torch.optim.SGD(self._parameters, lr=self.parameters.learning_rate)

    def _targets(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The observations ``(n, *obs_shape)`` and the mean actions ``(n, action_dim)`` to clone, float32."""
        raise NotImplementedError

    def step_size(self) -> float:
        """The step size at the current update: ``learning_rate * decay^(k - 1)`` for the k-th update."""
        p = self.parameters
        return p.learning_rate * p.decay ** max(0, self.update_index() - 1)

    def _after_update(self) -> None:
        observations, actions = self._targets()
        step_size = self.step_size()
        policy = self.model.policy
        for group in self._optimizer.param_groups:
            group["lr"] = step_size
        policy.set_training_mode(True)
        loss = torch.zeros(())
        for _ in range(self.parameters.steps):
            index = torch.as_tensor(np.random.randint(0, len(observations), size=self.parameters.batch_size))
            obs = policy.obs_to_tensor(observations[index].numpy())[0]
            error = (deterministic_action(policy, obs) - actions[index]) * self._scale
            loss = error.pow(2).mean()
            self._optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self._optimizer.step()
        # Left without gradients, so the algorithm's next update starts as it would have.
        self._optimizer.zero_grad(set_to_none=True)
        policy.set_training_mode(False)
        key = self.name.replace("-", "_")
        self.logger.record(f"anchor/{key}_step_size", step_size)
        self.logger.record(f"anchor/{key}_loss", float(loss.item()))


class DemoCloning(_ActionCloning):
    """Behaviour cloning on the demonstrations after each update (DAPG's decaying weight; see the base class)."""

    name = "demo-bc"
    needs_demos = True

    @dataclass(frozen=True, kw_only=True)
    class Parameters(CloningParameters):
        """Settings of ``demo-bc``."""

        label: ClassVar[str] = "demo-bc"

    def _on_learn_start(self) -> None:
        super()._on_learn_start()
        demos = self.context.demos
        assert demos is not None
        self._observations = torch.as_tensor(demos.all_observations(), dtype=torch.float32)
        self._actions = torch.as_tensor(demos.all_actions(), dtype=torch.float32)

    def _targets(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self._observations, self._actions


class TaughtPolicyCloning(_ActionCloning):
    """Cloning the taught policy's own mean actions on the last rollout's states, after each update.

    The "BC term toward the pre-trained policy, with a decaying coefficient" of
    fine-tuning's literature. ``demo-bc`` pulls the policy back on the
    demonstrations' states only, but a taught gait is lost on the states the
    policy visits and the demonstrations miss, where nothing holds it. This anchor
    clones, on the states of the rollout just trained on, the actions of a frozen
    copy of the policy as it was taught (:attr:`AnchorContext.taught`); the loss,
    SGD steps and schedule are ``demo-bc``'s.
    """

    name = "keep-taught"
    needs_taught = True

    @dataclass(frozen=True, kw_only=True)
    class Parameters(CloningParameters):
        """Settings of ``keep-taught``."""

        label: ClassVar[str] = "keep-taught"

    def _on_learn_start(self) -> None:
        super()._on_learn_start()
        if not isinstance(self.model.rollout_buffer.observations, np.ndarray):
            raise DgacError("anchor 'keep-taught' needs a Box observation space (not a Dict one)")
        self._rollout: tuple[torch.Tensor, torch.Tensor] | None = None

    def _before_update(self) -> None:
        taught = self.context.taught
        assert taught is not None
        buffer = self.model.rollout_buffer
        observations = buffer.observations.reshape(-1, *buffer.obs_shape)
        with torch.no_grad():
            actions = deterministic_action(taught, taught.obs_to_tensor(observations)[0])
        self._rollout = (torch.as_tensor(observations, dtype=torch.float32), actions.float())

    def _targets(self) -> tuple[torch.Tensor, torch.Tensor]:
        # Set by the rollout's end, which comes before each update; a checkpoint is
        # written only after the anchor's step, so a resume never needs it.
        assert self._rollout is not None
        return self._rollout


class FrozenActorWarmup(Anchor):
    """The critic first: the first updates change the value net only, the actor stays as taught.

    The pre-trained v' was fitted to the demonstrations' returns, not to the
    stochastic policy's returns in the target env. Its first policy gradients then
    follow advantages of the wrong baseline, which is where a taught gait is lost
    in one or two updates. This anchor lets the algorithm's update run as usual and
    puts the actor's parameters (mean-action path and log-std) and their optimiser
    state back afterwards, for the first ``updates`` updates.
    """

    name = "critic-first"

    @dataclass(frozen=True, kw_only=True)
    class Parameters:
        """Settings of ``critic-first``."""

        updates: int = 2
        """Updates during which only the value net moves."""

        def __post_init__(self) -> None:
            if self.updates <= 0:
                raise DgacError(f"critic-first: updates must be positive, got {self.updates}")

    def _frozen_parameters(self) -> list[torch.nn.Parameter]:
        policy = self.model.policy
        params = list(actor_parameters(policy))
        log_std = getattr(policy, "log_std", None)
        if isinstance(log_std, torch.nn.Parameter):
            params.append(log_std)
        return params

    def __init__(self, parameters: Any, context: AnchorContext) -> None:
        super().__init__(parameters, context)
        self._saved: list[tuple[torch.Tensor, dict[str, Any] | None]] | None = None

    def _before_update(self) -> None:
        if self.update_index() > self.parameters.updates:
            self._saved = None
            return
        optimizer = self.model.policy.optimizer
        self._saved = [
            (p.detach().clone(), copy.deepcopy(optimizer.state[p]) if p in optimizer.state else None)
            for p in self._frozen_parameters()
        ]

    def _after_update(self) -> None:
        saved = self._saved
        if not saved:
            return
        optimizer = self.model.policy.optimizer
        with torch.no_grad():
            for param, (value, state) in zip(self._frozen_parameters(), saved, strict=True):
                param.copy_(value)
                if state is None:
                    optimizer.state.pop(param, None)
                else:
                    optimizer.state[param] = state
        self._saved = None
        self.logger.record("anchor/actor_frozen", 1.0)


class ExplorationStdWidening(Anchor):
    """The exploration std widens back to the preset's: a lower bound on the std that rises with the steps.

    A policy taught to explore at a small std (``--clone-exploration-std
    holdout``) keeps its start longer, but PPO hardly moves a state-independent
    log-std (Table A.1 has no entropy bonus): the std it starts with is the std it
    ends with, and PPO's clipped step in the mean action is about the clip range
    times the std, so a small std also slows the climb past the teacher. This
    anchor lifts each dimension's std, after each update, to at least
    ``target * k / steps`` at ``k`` env steps since the policy was taught, and lets
    go once ``k`` reaches ``steps``. The bound depends on ``k`` alone (not on the
    std the run started with), so a resumed run widens exactly as the
    uninterrupted one. A departure from the paper, whose std starts at the preset's.
    """

    name = "widen-std"

    @dataclass(frozen=True, kw_only=True)
    class Parameters:
        """Settings of ``widen-std``."""

        steps: int = 200_000
        """Env steps since the policy was taught over which the bound rises to the target; no bound after."""
        target: float | None = None
        """The std the bound rises to, in the env's action units; None: the preset's (its ``log_std_init``)."""

        def __post_init__(self) -> None:
            if self.steps <= 0:
                raise DgacError(f"widen-std: steps must be positive, got {self.steps}")
            if self.target is not None and not self.target > 0:
                raise DgacError(f"widen-std: target must be positive, got {self.target}")

    def _on_learn_start(self) -> None:
        log_std = state_independent_log_std(self.model.policy)
        if log_std is None:
            raise DgacError("anchor 'widen-std' needs a Gaussian policy with a state-independent std (not gSDE)")
        self._log_std = log_std
        target = self.parameters.target
        # The preset's std is the one the policy was built with: SB3 keeps it on the policy.
        self._target = math.exp(self.model.policy.log_std_init) if target is None else target

    def std_bound(self) -> float | None:
        """The std's lower bound after the update at the current step; None once ``steps`` have passed."""
        since_taught = self.steps_since_taught()
        if since_taught >= self.parameters.steps:
            return None
        return self._target * since_taught / self.parameters.steps

    def _after_update(self) -> None:
        bound = self.std_bound()
        if bound is None or bound <= 0:
            return
        with torch.no_grad():
            self._log_std.clamp_(min=math.log(bound))
        self.logger.record("anchor/std_bound", bound)


def std_lr_scale(stds: np.ndarray, reference: float) -> float:
    """The actor's learning-rate factor for exploration stds ``stds`` ``(action_dim,)``: ``(mean_i (reference / std_i)^2)^(-1/2)``, at most 1."""
    ratios = reference / np.asarray(stds, dtype=np.float64)
    return float(min(1.0, np.mean(ratios**2) ** -0.5))


class StdScaledLearningRate(Anchor):
    """The actor's learning rate follows its exploration std, so an update keeps the preset's size in the likelihood.

    PPO's clip and KL stop measure a step in the mean action against the std: a
    shift d of one dimension's mean moves a sample's log-likelihood by about
    d / std and adds d^2 / (2 std^2) to the KL. Adam's step in the parameters, and
    so in d, is about the learning rate whatever the std. Table A.1's 3e-4 was set
    for its std of 0.61; at the held-out std of a taught policy (often 0.1) one
    minibatch step already passes the KL stop several times over (the teach grid's
    runs: approximate KL 0.06-0.2 on the first updates against ``target_kl`` 0.01),
    so each update is one large step on 64 samples. Before each update this
    multiplies the learning rate of the actor (not the value net's) by
    :func:`std_lr_scale` of the current stds: the factor at which an equal shift in
    every dimension has the KL it has at ``reference`` in every dimension (SB3's own
    policy is given the value-scaled version of its optimizer for it, which steps as
    its own did). It depends on the policy's std alone, so a resumed run steps exactly as the
    uninterrupted one. A departure from the paper, which trains at the preset's std.
    """

    name = "lr-by-std"

    @dataclass(frozen=True, kw_only=True)
    class Parameters:
        """Settings of ``lr-by-std``."""

        reference: float | None = None
        """The std the preset's learning rate is meant for, in the env's action units; None: the preset's (its ``log_std_init``)."""
        steps: int | None = None
        """Env steps since the policy was taught over which the factor rises linearly to 1; None: it stays."""

        def __post_init__(self) -> None:
            if self.reference is not None and not self.reference > 0:
                raise DgacError(f"lr-by-std: reference must be positive, got {self.reference}")
            if self.steps is not None and self.steps <= 0:
                raise DgacError(f"lr-by-std: steps must be positive, got {self.steps}")

    def _on_learn_start(self) -> None:
        policy = self.model.policy
        log_std = state_independent_log_std(policy)
        if log_std is None:
            raise DgacError("anchor 'lr-by-std' needs a Gaussian policy with a state-independent std (not gSDE)")
        if isinstance(self.model, TRPO):
            raise DgacError("anchor 'lr-by-std' applies to ppo and a2c: trpo bounds each step by its KL already")
        give_actor_its_own_rate(policy)
        self._log_std = log_std
        reference = self.parameters.reference
        self._reference = math.exp(policy.log_std_init) if reference is None else reference

    def lr_scale(self) -> float:
        """The factor on the actor's learning rate: :func:`std_lr_scale` of the current std, let go over ``steps``."""
        scale = std_lr_scale(self._log_std.detach().exp().cpu().numpy(), self._reference)
        steps = self.parameters.steps
        if steps is None:
            return scale
        # Depends on the step count alone besides the std, so a resumed run lets go exactly as the uninterrupted one.
        gone = min(1.0, self.steps_since_taught() / steps)
        return scale + (1.0 - scale) * gone

    def _before_update(self) -> None:
        scale = self.lr_scale()
        self.model.policy.optimizer.actor_lr_scale = scale
        self.logger.record("anchor/actor_lr_scale", scale)


class OffPolicyActorAnchor(Anchor):
    """SAC's or TD3's actor loss anchored to the taught actor (TD3+BC's term, Fujimoto & Gu 2021; not in the paper).

    SB3's off-policy fine-tuning discards a taught actor within 1,000-10,000 steps
    (docs/algorithms.md): the critic's action gradient, from Q-nets fitted at the
    expert's actions only, pulls it away. This anchor builds the model with
    dgac's anchored policy (``actor_anchor_alpha``, ``actor_anchor_filter`` of the
    off-policy presets, :class:`~dgac.algorithms.policies.AnchoredSACPolicy`,
    ``AnchoredTD3Policy``): the actor loss pays ``(mean|Q| / alpha) mean((a -
    a_0(s))^2)`` toward a frozen copy ``a_0`` of the start on the replay states the
    filter holds. The frozen copy is part of the policy's state, so a resumed run
    anchors exactly as the uninterrupted one. With ``steps``, the term's weight
    falls linearly from 1 to 0 over that many env steps since the policy was taught
    (TD3+BC's term decaying, so that RL can take the actor past its start); it is
    set on the critic before every update from the step count alone.
    """

    name = "actor-anchor"
    on_policy = False
    needs_start = True

    @dataclass(frozen=True, kw_only=True)
    class Parameters:
        """Settings of ``actor-anchor``."""

        alpha: float = 0.1
        """TD3+BC's alpha (smaller holds the actor closer to its start; TD3+BC's own is 2.5)."""
        filter: str = "twin-q"
        """Which replay states it holds: ``none`` (all), ``q`` or ``twin-q`` (docs/presets.md)."""
        steps: int | None = None
        """Env steps since the policy was taught over which the term's weight falls linearly to 0; None: it stays."""

        def __post_init__(self) -> None:
            if not self.alpha > 0:
                raise DgacError(f"actor-anchor: alpha must be positive, got {self.alpha}")
            check_anchor_filter(self.filter, "actor-anchor: filter")
            if self.steps is not None and self.steps <= 0:
                raise DgacError(f"actor-anchor: steps must be positive, got {self.steps}")

    @classmethod
    def _hyperparams(cls, hyperparams: Hyperparams, parameters: Any) -> Hyperparams:
        if not isinstance(hyperparams, OffPolicyHyperparams):
            raise DgacError(f"anchor {cls.name!r} applies to off-policy algorithms (sac, td3)")
        if hyperparams.actor_anchor_alpha is not None:
            raise DgacError(
                f"the preset sets actor_anchor_alpha and the anchors name {cls.name!r}: anchor the actor once, "
                "by one or the other"
            )
        return dataclasses.replace(hyperparams, actor_anchor_alpha=parameters.alpha, actor_anchor_filter=parameters.filter)

    def _on_learn_start(self) -> None:
        # The model was built from hyperparams_for's hyperparameters; a model built otherwise would not be anchored.
        if not isinstance(self.model.policy, ANCHORED_POLICIES):
            raise DgacError(f"anchor {self.name!r} needs the model built with anchored_hyperparams()")
        self._before_update()

    def weight(self) -> float:
        """The factor on the anchor term at this step: 1, falling linearly to 0 over ``steps`` since the policy was taught."""
        steps = self.parameters.steps
        if steps is None:
            return 1.0
        return max(0.0, 1.0 - self.steps_since_taught() / steps)

    def _before_update(self) -> None:
        # Derived from the step count before every gradient step, so a resumed run lets go as the uninterrupted one.
        self.model.policy.critic.anchor_weight = self.weight()


ANCHORS: dict[str, type[Anchor]] = {
    cls.name: cls
    for cls in (
        DemoCloning,
        TaughtPolicyCloning,
        FrozenActorWarmup,
        ExplorationStdWidening,
        StdScaledLearningRate,
        OffPolicyActorAnchor,
    )
}
"""The registered anchors by name."""

TAUGHT_ON_POLICY_ANCHORS: tuple[str, ...] = ("critic-first",)
"""The anchors an on-policy algorithm fine-tunes a taught policy with when none are named.

Chosen by the fine-tuning benchmark (docs/fine-tuning.md): of the registered
anchors, ``critic-first`` held the taught start best at no cost to the final return.
"""

TAUGHT_OFF_POLICY_ANCHORS: tuple[str, ...] = ("actor-anchor",)
"""The anchors SAC and TD3 fine-tune a taught policy with when none are named (and the preset anchors none).

SB3's own off-policy fine-tuning discards a taught actor within 1,000 steps on
HalfCheetah-v5 and Hopper-v5; ``actor-anchor`` held it on both (docs/fine-tuning.md).
"""

NO_ANCHORS = "none"
"""The anchor list that names no anchor (``--anchors none``)."""


def default_anchors(*, on_policy: bool, taught: bool) -> tuple[str, ...]:
    """The anchors a run uses when it names none: :data:`TAUGHT_ON_POLICY_ANCHORS` or :data:`TAUGHT_OFF_POLICY_ANCHORS` for a taught start."""
    if not taught:
        return ()
    return TAUGHT_ON_POLICY_ANCHORS if on_policy else TAUGHT_OFF_POLICY_ANCHORS


def parse_anchor(spec: str) -> tuple[type[Anchor], Any]:
    """``name`` or ``name:field=value,...`` as its class and parameters (one-line error otherwise)."""
    name, _, changes = spec.partition(":")
    cls = ANCHORS.get(name.strip())
    if cls is None:
        raise DgacError(f"unknown anchor {name!r}; choose from {', '.join(sorted(ANCHORS))}")
    fields = {f.name: f for f in dataclasses.fields(cls.Parameters)}
    values: dict[str, Any] = {}
    for item in filter(None, (part.strip() for part in changes.split(","))):
        key, eq, text = (part.strip() for part in item.partition("="))
        if not eq or key not in fields:
            raise DgacError(f"anchor {spec!r}: write field=value with a field of {', '.join(fields)}, got {item!r}")
        kind = fields[key].type
        if kind in (str, "str"):
            values[key] = text
            continue
        try:
            value = int(text) if kind in (int, "int", "int | None") else float(text)
        except ValueError:
            raise DgacError(f"anchor {spec!r}: {key} must be a number, got {text!r}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise DgacError(f"anchor {spec!r}: {key} must be finite, got {text!r}")
        values[key] = value
    return cls, cls.Parameters(**values)


def needs_demos(specs: tuple[str, ...]) -> bool:
    """Whether any of the anchors ``specs`` name draws on the demonstrations."""
    return any(parse_anchor(spec)[0].needs_demos for spec in specs)


def needs_taught(specs: tuple[str, ...]) -> bool:
    """Whether any of the anchors ``specs`` name draws on a copy of the policy as it was taught."""
    return any(parse_anchor(spec)[0].needs_taught for spec in specs)


def build_anchors(specs: tuple[str, ...], context: AnchorContext, model: BaseAlgorithm) -> list[Anchor]:
    """The anchors ``specs`` name, for ``model``; one-line errors for what cannot apply."""
    anchors = []
    for spec in specs:
        cls, parameters = parse_anchor(spec)
        if cls.needs_demos and context.demos is None:
            raise DgacError(f"anchor {cls.name!r} needs the demonstrations: give --demos (teach passes its own)")
        if cls.needs_taught and context.taught is None:
            raise DgacError(f"anchor {cls.name!r} holds a taught policy, and a run from scratch has none: give --init")
        if cls.on_policy and not isinstance(model, OnPolicyAlgorithm):
            raise DgacError(f"anchor {cls.name!r} applies to on-policy algorithms (ppo, a2c, trpo)")
        if not cls.on_policy and not isinstance(model, OffPolicyAlgorithm):
            raise DgacError(f"anchor {cls.name!r} applies to off-policy algorithms (sac, td3)")
        anchors.append(cls(parameters, context))
    return anchors


def anchored_hyperparams(specs: tuple[str, ...], hyperparams: Hyperparams) -> Hyperparams:
    """The hyperparameters a model is built with under the anchors ``specs`` (:meth:`Anchor.hyperparams_for`)."""
    for spec in specs:
        cls, parameters = parse_anchor(spec)
        hyperparams = cls.hyperparams_for(hyperparams, parameters)
    return hyperparams


def anchors_need_start(specs: tuple[str, ...]) -> bool:
    """Whether any of the anchors ``specs`` name holds the actor the run starts from (so it needs a pre-trained one)."""
    return any(parse_anchor(spec)[0].needs_start for spec in specs)
