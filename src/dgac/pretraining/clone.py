"""Close imitation of the actor: the ``clone`` learner of the ``teach`` pre-training method.

Supervised regression of the policy's deterministic action onto the expert's,
done as carefully as plain behaviour cloning can be, with its two choices that
depend on the data made from the data:

- **action scale** (:data:`ACTION_SCALES`, by name): each action dimension's
  error is divided by a scale before squaring. ``bounds`` (the default) is half
  the action range (the ``bc`` learner's and E_pi's kernel's scale); ``spread``
  is the demonstrations' own standard deviation of that dimension, so that a
  joint the expert moves little counts as much as one it swings across its
  range. ``spread`` imitated worse where measured (Ant-v5 and the robot's
  static reach, docs/teach-closely.md): the joints the expert hardly moves get
  the largest weights, and on the robot their held-out error stopped the fit
  after a few hundred steps.
- **epochs** (passes over the demonstration frames): chosen against overfitting
  on held-out episodes (:func:`holdout_fit`): some whole episodes (their
  number derived from the dataset's size, :func:`holdout_count`) are set
  aside, the policy is fitted on the rest while its error on them is measured
  after every pass for ``max_steps`` Adam steps, and the pass with the lowest
  held-out error is chosen among those that make at least ``min_steps`` Adam
  steps in the final fit (capped at the last pass). The floor is careful plain
  BC's 10,000 steps: on a small dataset a few held-out episodes are a noisy
  judge (Reacher-v5's 1,000 frames: lowest after 54-138 passes, where 2,500
  passes returned more, docs/teach-closely.md). The fit does not stop early by
  default: held-out curves fall, rise for a hundred passes and fall again (the
  robot's reach), so a patience ends the choice in the bump; ``patience_steps``
  stops it after that many Adam steps without a lower error. The policy is then
  fitted afresh on every episode for the chosen passes. An explicit number of
  epochs skips the choice.
- **held-out error** (:data:`HOLDOUT_STATISTICS`, by name): how the held-out
  frames' errors make the one number the choice minimises, the ``median``
  (default) or the ``mean`` of the per-frame scaled-action MSE
  (docs/teach-closely.md measures both).

- **exploration std** (:data:`EXPLORATION_STDS`, by name): the std of the
  Gaussian policy that fine-tuning starts exploring with. ``holdout`` (the
  default) sets each action dimension's std to the clone's root-mean-square
  error on the held-out episodes, in the env's units: the maximum-likelihood std of the expert's
  action around the clone's mean on states it was not fitted to, so the policy
  explores about as far as its imitation is unsure (docs/fine-tuning.md,
  "Pilot: Walker2d-v5's early fall", measures why the preset's std loses a
  taught gait, and "Pilot: the exploration std from the held-out error" this
  rule). It lies between
  ``exploration_std_floor`` of half the action range and the preset's std.
  ``preset`` keeps the preset's initial log-std. SAC's std is an output of its
  actor (a log-std layer, before the tanh that squashes the Gaussian onto the
  [-1, 1]-scaled action); ``holdout`` makes that layer give every state the same
  std, the held-out error divided by half the range, between the floor and 1 (the
  typical std of SB3's initialisation). TD3's exploration is the preset's action
  noise, and for it (and gSDE policies) the rule fits nothing.

- **members**: ``CloneSettings.members`` clones at their own seeds (:func:`member_seed`),
  joined exactly into one policy that averages their actions (:func:`clone_ensemble`), in
  one of the ways of :data:`JOINS` (``CloneSettings.join``, by name): ``bounded``, each
  member bounded by a tanh layer onto the action bounds and the join a stock policy; or
  ``clipped``, members of the preset's own network whose mean actions are clipped to the
  bounds before the mean (:class:`dgac.algorithms.policies.ClippedMembersActorCriticPolicy`).

Observations are standardised by the demonstrations' mean and std through the
network's fixed normaliser (``PretrainSettings.normalize_observations``, which
the ``teach`` method turns on), so the normaliser travels into fine-tuning.
Only the actor's parameters move (:func:`dgac.pretraining.bc.actor_parameters`):
the regression leaves the log-std as it is, for the reasons
:mod:`dgac.pretraining.bc` gives; only the exploration std above sets it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.policies import BasePolicy

from dgac.algorithms.ensembles import (
    DEFAULT_NET_ARCH,
    bounded_member_net_arch,
    ensemble_net_arch,
    joined_net_arch,
    load_joined,
    load_stacked,
)
from dgac.data import Demonstrations
from dgac.errors import DgacError
from dgac.pretraining.bc import (
    actor_parameters,
    deterministic_action,
    space_action_scale,
    squashed_log_std_head,
    state_independent_log_std,
)

DEFAULT_MEMBERS = 3
"""Clones joined where ``CloneSettings.members`` is None and the target's actor can join them.

Three clipped members returned more of the demonstrator's return than one clone on most of
the six MuJoCo tasks and reached the robot's static fruit as often, at about twice one
clone's cost (docs/teach-closely.md, "Clipped members, at one commit")."""

HOLDOUT_FRACTION = 0.1
"""Share of the episodes held out to choose the epochs (at least one, and at least one left to fit)."""

SPREAD_FLOOR = 0.01
"""Smallest ``spread`` scale, as a share of half a bounded dimension's range.

A joint the expert never moves has no spread; without a floor its error would
be divided by zero."""


def _bounds(demos: Demonstrations) -> np.ndarray:
    """Half of each dimension's action range (1 where unbounded): the ``bc`` learner's scale."""
    return 1.0 / space_action_scale(demos.action_space)


def _spread(demos: Demonstrations) -> np.ndarray:
    """The demonstrations' per-dimension action std, floored at ``SPREAD_FLOOR`` of half the range."""
    actions = demos.all_actions().reshape(demos.num_transitions, -1)
    std = actions.std(axis=0)
    floor = SPREAD_FLOOR * _bounds(demos).reshape(-1)
    return np.maximum(std, floor).reshape(demos.action_space.shape)


ACTION_SCALES: dict[str, Callable[[Demonstrations], np.ndarray]] = {"bounds": _bounds, "spread": _spread}
"""Per-dimension action scales by name: each maps the demonstrations to the divisor of every dimension's error."""


def _mean_error(squared: torch.Tensor) -> float:
    """The mean over every frame and dimension: the training loss, on the held-out frames."""
    return float(torch.mean(squared))


def _median_error(squared: torch.Tensor) -> float:
    """The median over frames of each frame's mean over dimensions (the lower middle one of an even count).

    Held-out frames in states the fitted episodes never reach are extrapolations
    whose error can grow without bound as the fit sharpens, while the typical
    frame's still falls; their mean then rises from the first pass and stops the
    choice there (Ant-v5 on a 256x256 network: one pass, docs/teach-closely.md).
    The median measures the typical frame.
    """
    return float(torch.median(squared.reshape(len(squared), -1).mean(dim=1)))


HOLDOUT_STATISTICS: dict[str, Callable[[torch.Tensor], float]] = {"mean": _mean_error, "median": _median_error}
"""Held-out errors by name: each maps the held-out frames' squared scaled errors (frames first) to one number."""


def _preset_std(held_out_rms: np.ndarray, preset_std: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """The preset's own initial std, unchanged."""
    return preset_std


def _holdout_std(held_out_rms: np.ndarray, preset_std: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """The held-out root-mean-square error per dimension, between ``floor`` and the preset's std."""
    return np.clip(held_out_rms, floor, np.maximum(preset_std, floor))


EXPLORATION_STDS: dict[str, Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]] = {
    "preset": _preset_std,
    "holdout": _holdout_std,
}
"""Exploration stds by name: each maps (held-out RMS error, preset std, floor), per dimension in the env's
units, to the std the policy starts fine-tuning with."""


class MemberJoin:
    """How several clones become one policy that averages their actions (``CloneSettings.join``, by name)."""

    def member_net_arch(self, net_arch: Any, action_dim: int) -> Any:
        """The ``net_arch`` each member is fitted with, from the preset's."""
        return net_arch

    def joined_policy_kwargs(self, policy_kwargs: dict[str, Any], members: int, action_dim: int) -> dict[str, Any]:
        """``policy_kwargs`` of the joined policy, from the preset's (whose ``net_arch`` is one member's of the preset)."""
        raise NotImplementedError

    def prepare(self, policy: BasePolicy, demos: Demonstrations) -> BasePolicy:
        """A fresh member, made ready to be fitted (in place)."""
        return policy

    def release(self, policy: BasePolicy) -> BasePolicy:
        """A fitted member, made ready to be joined and fine-tuned (in place)."""
        return policy

    def load(self, joined: BasePolicy, members: Sequence[BasePolicy]) -> None:
        """Give ``joined`` (built with :meth:`joined_policy_kwargs`) the fitted members' weights.

        Raises:
            ValueError: The members cannot be joined.
        """
        raise NotImplementedError


class BoundedJoin(MemberJoin):
    """Members end in a tanh layer onto the action bounds; their join is a stock policy averaging their means."""

    def member_net_arch(self, net_arch: Any, action_dim: int) -> Any:
        return bounded_member_net_arch(net_arch, action_dim)

    def joined_policy_kwargs(self, policy_kwargs: dict[str, Any], members: int, action_dim: int) -> dict[str, Any]:
        arch = ensemble_net_arch(policy_kwargs.get("net_arch", DEFAULT_NET_ARCH), members, action_dim)
        return {**policy_kwargs, "net_arch": arch}

    def prepare(self, policy: BasePolicy, demos: Demonstrations) -> BasePolicy:
        return hold_on_bounds(policy, demos)

    def release(self, policy: BasePolicy) -> BasePolicy:
        return release_head(policy)

    def load(self, joined: BasePolicy, members: Sequence[BasePolicy]) -> None:
        load_joined(joined, members)  # type: ignore[arg-type]


class ClippedJoin(MemberJoin):
    """Members of the preset's network; the join clips each member's mean action to the bounds before the mean.

    Each member keeps the linear head it is fitted with (the one clone's), and the
    mean is of what the members would each send the env. The join is dgac's
    :class:`~dgac.algorithms.policies.ClippedMembersActorCriticPolicy`, saved in its stock
    form (:mod:`dgac.algorithms.stock_zip`)."""

    def joined_policy_kwargs(self, policy_kwargs: dict[str, Any], members: int, action_dim: int) -> dict[str, Any]:
        arch = joined_net_arch(policy_kwargs.get("net_arch", DEFAULT_NET_ARCH), members)
        return {**policy_kwargs, "net_arch": arch, "clipped_members": members}

    def prepare(self, policy: BasePolicy, demos: Demonstrations) -> BasePolicy:
        _finite_bounds(demos)
        return policy

    def load(self, joined: BasePolicy, members: Sequence[BasePolicy]) -> None:
        load_stacked(joined, members)  # type: ignore[arg-type]


JOINS: dict[str, MemberJoin] = {"bounded": BoundedJoin(), "clipped": ClippedJoin()}
"""How several clones are joined, by name (``CloneSettings.join``)."""


@dataclass(frozen=True, kw_only=True)
class CloneSettings:
    """Close imitation of the actor (the ``clone`` learner); the number of epochs is ``actor.epochs``."""

    action_scale: str = "bounds"
    """Divisor of each action dimension's error: ``bounds`` (half the range) or ``spread`` (the demonstrations' std)."""
    batch_size: int = 256
    """Frames per Adam step."""
    learning_rate: float = 1e-3
    """Adam learning rate."""
    max_steps: int = 20_000
    """Most Adam steps on the fitted episodes while the epochs are chosen (then the choice is the best pass so far)."""
    patience_steps: int | None = None
    """Adam steps without a lower held-out error after which the choice stops; None: it never stops early."""
    min_steps: int = 10_000
    """Fewest Adam steps of the final fit that the chosen passes make (capped at the last pass); 0: any pass."""
    holdout_statistic: str = "median"
    """How the held-out frames' errors make the number the epoch choice minimises: ``mean`` or ``median``."""
    observation_noise: float = 0.0
    """Std of Gaussian noise added to the fitted observations, in units of each dimension's demonstration std.

    A regulariser against covariate shift: the policy is asked to act as the expert
    did also slightly off the demonstrated states. 0: none."""
    exploration_std: str = "holdout"
    """The std fine-tuning starts exploring with: ``holdout`` (the held-out error) or ``preset`` (the preset's)."""
    exploration_std_floor: float = 0.1
    """Smallest ``holdout`` exploration std, as a share of half each action dimension's range.

    A clone that fits its held-out episodes almost exactly would otherwise leave PPO a
    policy with next to no noise, whose likelihood ratios one Adam step of the preset's
    learning rate moves far past its clip range."""
    members: int | None = None
    """Clones fitted at their own seeds, joined into one policy averaging their actions; unset: 3 where the target can join them, else 1.

    None is ``DEFAULT_MEMBERS`` where the target's actor can join them, 1 otherwise (resolved for the
    target, ``PretrainSettings.for_target``). Only a Gaussian actor-critic policy (PPO, A2C, TRPO without
    gSDE) on bounded actions can be joined."""
    join: str = "clipped"
    """How several members are joined: ``bounded`` (each ends in tanh onto the bounds) or ``clipped`` (each clipped, then averaged)."""

    def __post_init__(self) -> None:
        if self.action_scale not in ACTION_SCALES:
            raise DgacError(
                f"clone.action_scale must be one of {', '.join(ACTION_SCALES)}, got {self.action_scale!r}"
            )
        if self.exploration_std not in EXPLORATION_STDS:
            raise DgacError(
                f"clone.exploration_std must be one of {', '.join(EXPLORATION_STDS)}, got {self.exploration_std!r}"
            )
        if not self.exploration_std_floor > 0:
            raise DgacError(f"clone.exploration_std_floor must be positive, got {self.exploration_std_floor}")
        if self.holdout_statistic not in HOLDOUT_STATISTICS:
            raise DgacError(
                f"clone.holdout_statistic must be one of {', '.join(HOLDOUT_STATISTICS)}, "
                f"got {self.holdout_statistic!r}"
            )
        for name in ("batch_size", "learning_rate", "max_steps"):
            if not getattr(self, name) > 0:
                raise DgacError(f"clone.{name} must be positive, got {getattr(self, name)}")
        if not self.min_steps >= 0:
            raise DgacError(f"clone.min_steps must be 0 or more, got {self.min_steps}")
        if self.patience_steps is not None and not self.patience_steps > 0:
            raise DgacError(f"clone.patience_steps must be positive or None, got {self.patience_steps}")
        if self.join not in JOINS:
            raise DgacError(f"clone.join must be one of {', '.join(JOINS)}, got {self.join!r}")
        if self.members is not None and not (isinstance(self.members, int) and self.members >= 1):
            raise DgacError(f"clone.members must be a whole number, 1 or more, got {self.members}")
        if not self.observation_noise >= 0:
            raise DgacError(f"clone.observation_noise must be 0 or more, got {self.observation_noise}")


@dataclass(frozen=True, kw_only=True)
class CloneReport:
    """What the ``clone`` learner did.

    Attributes:
        epochs: Passes over every demonstration frame of the final fit.
        chosen: Whether ``epochs`` was chosen on held-out episodes (False: given).
        steps: Adam steps of the final fit.
        choice_steps: Adam steps of the held-out fit (0 when none ran).
        train_losses: Per pass of the final fit, its mean minibatch loss.
        final_loss: The scaled-action MSE over every demonstration frame after the final fit.
        holdout_episodes: Indices of the held-out episodes (empty when no held-out fit ran).
        holdout_losses: Per pass of the held-out fit, the held-out error (``CloneSettings.holdout_statistic``).
        holdout_rms: Per action dimension, the root-mean-square error on the held-out episodes in the env's
            units after the chosen passes (empty when no held-out fit ran).
        exploration_std: Per action dimension, the std the policy was given (``CloneSettings.exploration_std``),
            in the env's units (SAC's: its std before the tanh times half the range); empty when the policy
            kept its own (``preset``, or a policy with neither a state-independent std nor SAC's log-std layer).
        member_epochs: With ``CloneSettings.members`` above 1, each member's ``epochs`` (member 0 chooses them, the
            others take its number); empty for one clone. ``steps`` and ``choice_steps`` are then the members' sums,
            ``final_loss`` the joined policy's, and every other field member 0's.
        member_final_losses: With several members, each member's own ``final_loss``; empty for one clone.
    """

    epochs: int
    chosen: bool
    steps: int
    choice_steps: int
    train_losses: list[float]
    final_loss: float
    holdout_episodes: list[int] = field(default_factory=list)
    holdout_losses: list[float] = field(default_factory=list)
    holdout_rms: list[float] = field(default_factory=list)
    exploration_std: list[float] = field(default_factory=list)
    member_epochs: list[int] = field(default_factory=list)
    member_final_losses: list[float] = field(default_factory=list)


def holdout_count(num_episodes: int) -> int:
    """Episodes held out to choose the epochs: ``HOLDOUT_FRACTION`` of them, rounded, at least 1, leaving at least 1."""
    if num_episodes < 2:
        raise DgacError(
            f"choosing the actor's epochs needs at least 2 demonstration episodes to hold one out, got {num_episodes}; "
            "give --actor-epochs"
        )
    return min(num_episodes - 1, max(1, round(HOLDOUT_FRACTION * num_episodes)))


def best_epoch(losses: Sequence[float], *, first: int = 1) -> int:
    """The pass (1-based, ``first`` or later) with the lowest held-out loss; the earliest among equals."""
    if len(losses) < first:
        raise ValueError(f"{len(losses)} held-out losses, none from pass {first} on")
    return int(np.argmin(np.asarray(losses[first - 1 :]))) + first


def should_stop(losses: Sequence[float], *, patience: int, first: int = 1) -> bool:
    """Whether ``first`` passes are done and the last ``patience`` all failed to lower the best held-out loss."""
    return len(losses) >= first and len(losses) - best_epoch(losses, first=first) >= patience


class _Regression:
    """Minibatch regression of a policy's deterministic action onto scaled expert actions."""

    def __init__(self, policy: BasePolicy, demos: Demonstrations, settings: CloneSettings, *, seed: int) -> None:
        self.policy = policy
        self.settings = settings
        scale = ACTION_SCALES[settings.action_scale](demos)
        observations = demos.all_observations()
        self.noise_std = torch.as_tensor(
            settings.observation_noise * np.sqrt(observations.var(axis=0) + 1e-8), dtype=torch.float32
        )
        self.generator = torch.Generator().manual_seed(seed)
        self.params = list(actor_parameters(policy))
        self.factor = torch.as_tensor(1.0 / scale, dtype=torch.float32)
        self.optimizer = torch.optim.Adam(self.params, lr=settings.learning_rate)

    def squared_errors(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Each frame's squared scaled-action errors, shaped like ``actions``."""
        return ((deterministic_action(self.policy, observations) - actions) * self.factor) ** 2

    def loss(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return torch.mean(self.squared_errors(observations, actions))

    def epoch(self, observations: torch.Tensor, actions: torch.Tensor, rng: np.random.Generator) -> tuple[float, int]:
        """One pass in a seeded shuffled order: its mean minibatch loss and its number of steps."""
        n = len(observations)
        order = torch.as_tensor(rng.permutation(n))
        total, steps = 0.0, 0
        self.policy.set_training_mode(True)
        for start in range(0, n, self.settings.batch_size):
            index = order[start : start + self.settings.batch_size]
            batch = observations[index]
            if self.settings.observation_noise > 0:
                batch = batch + self.noise_std * torch.randn(batch.shape, generator=self.generator)
            loss = self.loss(batch, actions[index])
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            total += float(loss.detach())
            steps += 1
        self.policy.set_training_mode(False)
        return total / steps, steps

    def evaluate(self, observations: torch.Tensor, actions: torch.Tensor) -> float:
        """The mean scaled-action MSE over the frames given."""
        with torch.no_grad():
            return float(self.loss(observations, actions))

    def holdout_errors(self, observations: torch.Tensor, actions: torch.Tensor) -> tuple[float, np.ndarray]:
        """The frames' errors, from one forward pass.

        Returns:
            The held-out error the epoch choice minimises (``settings.holdout_statistic``), and per action
            dimension (flattened, float64) the root-mean-square error in the env's units.
        """
        with torch.no_grad():
            error = deterministic_action(self.policy, observations) - actions
        statistic = HOLDOUT_STATISTICS[self.settings.holdout_statistic]((error * self.factor) ** 2)
        return statistic, np.sqrt(error.double().pow(2).reshape(len(error), -1).mean(dim=0).numpy())


def _frames(demos: Demonstrations, episodes: Sequence[int]) -> tuple[torch.Tensor, torch.Tensor]:
    chosen = [demos.episodes[i] for i in episodes]
    obs = np.concatenate([e.observations[:-1] for e in chosen])
    act = np.concatenate([e.actions for e in chosen])
    return torch.as_tensor(obs, dtype=torch.float32), torch.as_tensor(act, dtype=torch.float32)


def passes_for(steps: int, frames: int, batch_size: int) -> int:
    """Passes over ``frames`` frames that make at least ``steps`` Adam steps of ``batch_size``."""
    return max(1, math.ceil(steps / math.ceil(frames / batch_size)))


@dataclass(frozen=True, kw_only=True)
class HoldoutFit:
    """A fit on all but the held-out episodes, measured on them after every pass.

    Attributes:
        epochs: The chosen pass (1-based), or the given number of passes.
        held: The held-out episode indices, ascending.
        losses: Per pass, the held-out error (``CloneSettings.holdout_statistic``).
        steps: Adam steps taken.
        rms: Per action dimension, float64 of the action space's shape: the root-mean-square error on the
            held-out frames in the env's units, after pass ``epochs``.
    """

    epochs: int
    held: list[int]
    losses: list[float]
    steps: int
    rms: np.ndarray

    def __post_init__(self) -> None:
        if not 1 <= self.epochs <= len(self.losses):
            raise ValueError(f"HoldoutFit.epochs must be a pass of the {len(self.losses)} measured, got {self.epochs}")
        if not np.all(self.rms >= 0):
            raise ValueError(f"HoldoutFit.rms must be non-negative, got {self.rms}")


def holdout_fit(
    make_policy: Callable[[], BasePolicy],
    demos: Demonstrations,
    settings: CloneSettings,
    *,
    seed: int,
    passes: int | None = None,
) -> HoldoutFit:
    """Fit a fresh policy on all but the held-out episodes, measuring it on them after every pass.

    Args:
        make_policy: Builds the same freshly initialised policy each call (seeded).
        demos: The demonstrations.
        settings: Action scale, batch size, learning rate, and the limits of the choice.
        seed: Seed of the held-out choice and of the minibatch order.
        passes: Fit exactly this many passes; None chooses the pass with the lowest held-out error.
    """
    rng = np.random.default_rng(seed)
    held = sorted(int(i) for i in rng.choice(demos.num_episodes, holdout_count(demos.num_episodes), replace=False))
    fitted = [i for i in range(demos.num_episodes) if i not in held]
    train_obs, train_act = _frames(demos, fitted)
    held_obs, held_act = _frames(demos, held)
    policy = make_policy()
    regression = _Regression(policy, demos, settings, seed=seed)
    per_pass = math.ceil(len(train_obs) / settings.batch_size)
    if passes is None:
        most = passes_for(settings.max_steps, len(train_obs), settings.batch_size)
        # No patience: a patience as long as the whole budget never ends the fit early.
        patience = most if settings.patience_steps is None else passes_for(
            settings.patience_steps, len(train_obs), settings.batch_size
        )
        # The floor counts Adam steps of the final fit on every episode, whose passes are longer.
        floor = passes_for(settings.min_steps, len(train_obs) + len(held_obs), settings.batch_size)
        first = min(most, floor)
    else:
        most, patience, first = passes, passes, passes
    losses: list[float] = []
    rms: list[np.ndarray] = []
    while len(losses) < most:
        regression.epoch(train_obs, train_act, rng)
        loss, per_dimension = regression.holdout_errors(held_obs, held_act)
        losses.append(loss)
        rms.append(per_dimension)
        if should_stop(losses, patience=patience, first=first):
            break
    epochs = best_epoch(losses, first=first)
    return HoldoutFit(
        epochs=epochs,
        held=held,
        losses=losses,
        steps=len(losses) * per_pass,
        rms=rms[epochs - 1].reshape(demos.action_space.shape),
    )


def _set_exploration_std(
    policy: BasePolicy, demos: Demonstrations, settings: CloneSettings, rms: np.ndarray
) -> list[float]:
    """Give ``policy`` the std ``settings.exploration_std`` makes of the held-out ``rms``; the std set (empty: none)."""
    log_std, head = state_independent_log_std(policy), squashed_log_std_head(policy)
    rule = settings.exploration_std
    # ``preset`` leaves the parameters untouched, bit for bit (exp then log would not).
    if rule == "preset" or (log_std is None and head is None):
        return []
    half = _bounds(demos).astype(np.float64)
    floor = settings.exploration_std_floor * half
    if log_std is not None:
        preset = log_std.detach().double().exp().numpy().reshape(floor.shape)
    else:
        # SAC: the Gaussian lives before the tanh, in the [-1, 1]-scaled action, where a std s spreads the action
        # by about s * half the range near the middle (tanh' = 1 at 0) and less towards the bounds. Its cap is
        # std 1 there (log-std 0, what SB3's initialised layer gives on average), its floor the PPO rule's.
        preset = half
    std = EXPLORATION_STDS[rule](rms, preset, floor)
    with torch.no_grad():
        if log_std is not None:
            log_std.copy_(torch.as_tensor(np.log(std).reshape(log_std.shape), dtype=log_std.dtype))
        else:
            assert head is not None
            head.weight.zero_()
            head.bias.copy_(torch.as_tensor(np.log(std / half).reshape(-1), dtype=head.bias.dtype))
    return [float(x) for x in std.reshape(-1)]


def _has_exploration_std(policy: BasePolicy) -> bool:
    """Whether ``policy`` has a std the exploration-std rule can set: a state-independent one, or SAC's log-std layer."""
    return state_independent_log_std(policy) is not None or squashed_log_std_head(policy) is not None


def _check_an_episode_can_be_held_out(demos: Demonstrations, *, choose_epochs: bool, std_from_holdout: bool) -> None:
    """Refuse, naming every setting that would avoid it, a held-out fit of demonstrations with one episode."""
    if demos.num_episodes >= 2:
        return
    uses = [("choose the actor's epochs", "--actor-epochs N"), ("set the exploration std", "--clone-exploration-std preset")]
    needed = [use for use, wanted in zip(uses, (choose_epochs, std_from_holdout), strict=True) if wanted]
    raise DgacError(
        f"pre-training holds out a demonstration episode to {' and to '.join(use for use, _ in needed)}, but the "
        f"demonstrations have {demos.num_episodes}; record at least 2 episodes, or give "
        f"{' and '.join(fix for _, fix in needed)}"
    )


def clone_policy(
    make_policy: Callable[[], BasePolicy],
    demos: Demonstrations,
    settings: CloneSettings,
    *,
    epochs: int | None,
    seed: int,
) -> tuple[BasePolicy, CloneReport]:
    """A policy from ``make_policy`` fitted to every demonstration frame for ``epochs`` passes (None: chosen).

    Args:
        make_policy: Builds the same freshly initialised policy each call (seeded).
        demos: The demonstrations.
        settings: Action scale, batch size, learning rate, and the limits of the choice.
        epochs: Passes over every frame; None chooses them on held-out episodes (:func:`holdout_fit`).
        seed: Seed of the held-out choice and of the minibatch order.
    """
    chosen = epochs is None
    if epochs is not None and epochs <= 0:
        raise DgacError(f"actor.epochs must be positive, got {epochs}")
    # The policy to fit; ``make_policy`` builds the same one each call, so building it before the held-out fit
    # changes nothing. Only a policy with a state-independent std, or SAC's log-std layer, has one to set; for
    # the others the rule has nothing to do.
    policy = make_policy()
    std_from_holdout = settings.exploration_std != "preset" and _has_exploration_std(policy)
    fit: HoldoutFit | None = None
    if chosen or std_from_holdout:
        _check_an_episode_can_be_held_out(demos, choose_epochs=chosen, std_from_holdout=std_from_holdout)
        # Given epochs skip the choice; an exploration std from the held-out error still needs a held-out fit
        # of as many passes.
        fit = holdout_fit(make_policy, demos, settings, seed=seed, passes=epochs)
        epochs = fit.epochs
    assert epochs is not None
    regression = _Regression(policy, demos, settings, seed=seed + 1)
    obs, act = _frames(demos, range(demos.num_episodes))
    rng = np.random.default_rng(seed + 1)
    train_losses: list[float] = []
    steps = 0
    for _ in range(epochs):
        loss, n = regression.epoch(obs, act, rng)
        train_losses.append(loss)
        steps += n
    exploration_std = [] if fit is None else _set_exploration_std(policy, demos, settings, fit.rms)
    actor_target = getattr(policy, "actor_target", None)
    if actor_target is not None:
        actor_target.load_state_dict(policy.actor.state_dict())  # type: ignore[union-attr]
    return policy, CloneReport(
        epochs=epochs,
        chosen=chosen,
        steps=steps,
        choice_steps=0 if fit is None else fit.steps,
        train_losses=train_losses,
        final_loss=regression.evaluate(obs, act),
        holdout_episodes=[] if fit is None else fit.held,
        holdout_losses=[] if fit is None else fit.losses,
        holdout_rms=[] if fit is None else [float(x) for x in fit.rms.reshape(-1)],
        exploration_std=exploration_std,
    )


def member_seed(seed: int, member: int) -> int:
    """The seed member ``member`` of an ensemble is fitted at: member 0 at ``seed`` (one clone's), the others far off.

    Member 0 is then the single clone of the same seed, and no other member shares
    a seed (its initialisation, held-out episodes and minibatch order) with a run at
    another seed below 1,000."""
    return seed if member == 0 else seed + 1000 * (member + 1)


def _finite_bounds(demos: Demonstrations) -> tuple[np.ndarray, np.ndarray]:
    """The action space's bounds, flat, in float64.

    Raises:
        DgacError: A bound is infinite (the join keeps every member's action within them).
    """
    space = demos.action_space
    low, high = np.asarray(space.low, dtype=np.float64).reshape(-1), np.asarray(space.high, dtype=np.float64).reshape(-1)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise DgacError("clone.members above 1 keeps each member's actions within the action bounds, and this action "
                        "space has none; use clone.members 1")
    return low, high


def hold_on_bounds(policy: BasePolicy, demos: Demonstrations) -> BasePolicy:
    """Point a bounded member's head onto the action bounds and hold it there while the member is fitted.

    The member's policy path ends in a tanh layer of the action's width
    (:func:`dgac.algorithms.ensembles.bounded_member_net_arch`); its head becomes
    ``(high - low) / 2 * x + (high + low) / 2``, so every mean action lies within the
    bounds, and stops taking gradients (Adam skips it) until :func:`release_head`.

    Raises:
        DgacError: The action space is unbounded, or the policy path does not end in tanh of the action's width.
    """
    low, high = _finite_bounds(demos)
    last = list(policy.mlp_extractor.policy_net)[-1:]  # type: ignore[union-attr]
    head = policy.action_net  # type: ignore[union-attr]
    if not (last and isinstance(last[0], torch.nn.Tanh) and head.in_features == low.size):
        raise DgacError("clone.members above 1 needs a tanh network (the preset's activation_fn) to join bounded "
                        "members; use clone.join clipped or clone.members 1")
    with torch.no_grad():
        head.weight.copy_(torch.diag(torch.as_tensor((high - low) / 2, dtype=head.weight.dtype)))
        head.bias.copy_(torch.as_tensor((high + low) / 2, dtype=head.bias.dtype))
    head.requires_grad_(False)
    return policy


def release_head(policy: BasePolicy) -> BasePolicy:
    """Let the head that :func:`hold_on_bounds` held take gradients again, for fine-tuning."""
    policy.action_net.requires_grad_(True)  # type: ignore[union-attr]
    return policy


def clone_ensemble(
    make_member: Callable[[int], BasePolicy],
    make_joined: Callable[[], BasePolicy],
    demos: Demonstrations,
    settings: CloneSettings,
    *,
    epochs: int | None,
    seed: int,
) -> tuple[BasePolicy, CloneReport]:
    """``settings.members`` clones (:func:`clone_policy`, each at :func:`member_seed`) joined into one policy.

    Independently initialised clones fall in different states the demonstrations do
    not cover, and the mean of their actions imitates more closely than a typical
    member (docs/teach-closely.md, "An ensemble of clones"). The join
    (``settings.join``, :data:`JOINS`) keeps each member's action within the bounds,
    so the mean is of actions, not of means past the bounds; it is exact
    (:mod:`dgac.algorithms.ensembles`), so fine-tuning starts from the average itself.
    One member is the plain clone.

    Args:
        make_member: Builds a fresh member policy, seeded by its argument: with several members, the
            network of the join's :meth:`MemberJoin.member_net_arch`; with one, the preset's.
        make_joined: Builds a fresh policy with the join's :meth:`MemberJoin.joined_policy_kwargs`
            (unused for one member).
        demos: The demonstrations.
        settings: The clone settings, ``members`` among them.
        epochs: Passes over every frame for each member; None: member 0 chooses them on its held-out episodes,
            and every member is fitted for as many.
        seed: Seed of member 0, from which the others' follow.

    Raises:
        DgacError: The members cannot be joined (not a Gaussian actor-critic policy, or gSDE).
    """
    if settings.members is None:
        raise ValueError("clone.members is not resolved for the target (PretrainSettings.for_target)")
    if settings.members == 1:
        return clone_policy(lambda: make_member(seed), demos, settings, epochs=epochs, seed=seed)
    policies, reports = [], []
    # Only member 0 chooses the epochs (and the exploration std, which the join takes from it); the others
    # are fitted for as many passes. The choice is the held-out fit's 20,000 Adam steps, so choosing it once
    # keeps three members near twice one clone's cost (pre-training's budget, docs/teach-closely.md).
    later = replace(settings, exploration_std="preset")
    join = JOINS[settings.join]
    for member in range(settings.members):
        at = member_seed(seed, member)
        policy, member_report = clone_policy(
            lambda at=at: join.prepare(make_member(at), demos),
            demos,
            settings if member == 0 else later,
            epochs=epochs if member == 0 else reports[0].epochs,
            seed=at,
        )
        policies.append(join.release(policy))
        reports.append(member_report)
    report = reports[0]
    joined = make_joined()
    try:
        join.load(joined, policies)
    except ValueError as error:
        raise DgacError(f"clone.members {settings.members}: {error}; use clone.members 1") from None
    joined.set_training_mode(False)
    obs, act = _frames(demos, range(demos.num_episodes))
    return joined, replace(
        report,
        steps=sum(r.steps for r in reports),
        choice_steps=sum(r.choice_steps for r in reports),
        final_loss=_Regression(joined, demos, settings, seed=seed).evaluate(obs, act),
        member_epochs=[r.epochs for r in reports],
        member_final_losses=[r.final_loss for r in reports],
    )
