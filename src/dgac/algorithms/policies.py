"""SB3 policy pieces shared by pre-training and fine-tuning.

All are used through SB3's public extension points (``policy_class``,
``features_extractor_class``); dgac saves their models as the stock SB3 /
sb3-contrib policy they extend, which the algorithm's own ``load`` restores
without dgac (:mod:`dgac.algorithms.stock_zip`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from functools import partial
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy, ContinuousCritic
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import TD3Policy

from dgac.errors import DgacError


class _ValueScaled:
    """Mixin for a torch optimizer whose value-net parameters step at ``value_lr_scale`` x its learning rate.

    Written by hand because SB3 sets every parameter group's ``lr`` to its one
    schedule's value before each update (``update_learning_rate``), which would
    erase separate learning rates for the policy and the value net (Table A.1:
    3e-4 and 1e-3). The optimizer keeps one parameter group, as SB3's own has, so
    its state dict is the one a stock optimizer of the same policy loads; each
    step splits that group into the policy's and the value net's (the value
    net's at the scaled rate) and joins them again after.

    Args:
        params: The policy's parameters, in its order.
        value_params: Those of them that only the value estimate depends on.
        value_lr_scale: Value learning rate divided by the policy learning rate.
        **kwargs: As for the optimizer.

    Attributes:
        actor_lr_scale: Factor on the learning rate of every parameter but the value
            net's (1: the schedule's rate). Not part of the state dict; set by
            fine-tuning's ``lr-by-std`` before each update.
    """

    param_groups: list[dict[str, Any]]

    def __init__(
        self,
        params: Iterable[torch.nn.Parameter],
        *,
        value_params: Iterable[torch.nn.Parameter],
        value_lr_scale: float,
        **kwargs: Any,
    ) -> None:
        super().__init__(params, **kwargs)  # type: ignore[call-arg]
        self.value_lr_scale = float(value_lr_scale)
        self.actor_lr_scale = 1.0
        self._value_ids = frozenset(id(p) for p in value_params)

    def step(self, closure: Callable[[], float] | None = None) -> Any:
        (group,) = self.param_groups
        self.param_groups = [
            {
                **group,
                "params": [p for p in group["params"] if id(p) not in self._value_ids],
                "lr": group["lr"] * self.actor_lr_scale,
            },
            {
                **group,
                "params": [p for p in group["params"] if id(p) in self._value_ids],
                "lr": group["lr"] * self.value_lr_scale,
            },
        ]
        try:
            return super().step(closure)  # type: ignore[misc]
        finally:
            self.param_groups = [group]


class ValueScaledAdam(_ValueScaled, torch.optim.Adam):
    """Adam with the value net at a scaled learning rate (PPO's optimizer)."""


class ValueScaledRMSprop(_ValueScaled, torch.optim.RMSprop):
    """RMSprop with the value net at a scaled learning rate (A2C's default optimizer)."""


VALUE_SCALED: dict[type[torch.optim.Optimizer], type[torch.optim.Optimizer]] = {
    torch.optim.Adam: ValueScaledAdam,
    torch.optim.RMSprop: ValueScaledRMSprop,
}
"""The value-scaled version of each optimizer SB3's on-policy algorithms use."""


def value_parameters(policy: ActorCriticPolicy) -> Iterable[torch.nn.Parameter]:
    """The parameters of an actor-critic policy that only its value estimate depends on."""
    yield from policy.mlp_extractor.value_net.parameters()
    yield from policy.value_net.parameters()
    if not policy.share_features_extractor:
        yield from policy.vf_features_extractor.parameters()


def give_actor_its_own_rate(policy: ActorCriticPolicy) -> None:
    """Give ``policy`` an optimizer with an ``actor_lr_scale`` (see :class:`_ValueScaled`), keeping its steps.

    A policy dgac built has one already. For SB3's own policy (a stock zip, or a
    preset without ``value_learning_rate``) its Adam or RMSprop is replaced by the
    value-scaled version with scale 1, over the same parameters, settings and state,
    so its steps are the stock optimizer's until the scale is changed.
    """
    optimizer = policy.optimizer
    if hasattr(optimizer, "actor_lr_scale"):
        return
    cls = VALUE_SCALED.get(type(optimizer))
    if cls is None:
        raise DgacError(f"an actor learning rate of its own needs Adam or RMSprop, got {type(optimizer).__name__}")
    (group,) = optimizer.param_groups  # SB3 builds one group over every parameter
    settings = {k: v for k, v in group.items() if k != "params"}
    replacement = cls(group["params"], value_params=value_parameters(policy), value_lr_scale=1.0, **settings)
    replacement.load_state_dict(optimizer.state_dict())
    policy.optimizer = replacement


class SplitLrActorCriticPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` with a separate learning rate for the value net.

    Its weights and its optimizer's state are a stock ``ActorCriticPolicy``'s;
    dgac's zips name the stock class (:mod:`dgac.algorithms.stock_zip`).

    Args:
        value_lr_scale: Value learning rate divided by the policy learning rate
            (1e-3 / 3e-4 for the paper's preset).
        *args, **kwargs: As for ``ActorCriticPolicy``.
    """

    def __init__(self, *args: Any, value_lr_scale: float = 1.0, **kwargs: Any) -> None:
        self.value_lr_scale = float(value_lr_scale)
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule: Callable[[float], float]) -> None:
        super()._build(lr_schedule)
        self._build_optimizer(lr_schedule)

    def _build_optimizer(self, lr_schedule: Callable[[float], float]) -> None:
        """Give the policy the value-scaled version of its optimizer over every parameter it has."""
        try:
            optimizer_class = VALUE_SCALED[self.optimizer_class]
        except KeyError:
            raise DgacError(
                f"a separate value learning rate needs Adam or RMSprop, got {self.optimizer_class.__name__}"
            ) from None
        self.optimizer = optimizer_class(
            self.parameters(),
            value_params=self.value_parameters(),
            value_lr_scale=self.value_lr_scale,
            lr=lr_schedule(1),
            **self.optimizer_kwargs,
        )

    def value_parameters(self) -> Iterable[torch.nn.Parameter]:
        """Parameters that only the value estimate depends on."""
        return value_parameters(self)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["value_lr_scale"] = self.value_lr_scale
        return data


class ClippedMembersActorCriticPolicy(SplitLrActorCriticPolicy):
    """An actor-critic policy whose mean action is the mean of several members' mean actions, each clipped to the bounds.

    The policy path is ``clipped_members`` actors side by side (their layers
    :func:`dgac.algorithms.ensembles.joined_net_arch` wide, later ones block-diagonal),
    and the action head gives every member's own mean action, shape
    ``(batch, clipped_members * action_dim)``. Each is clipped to the action bounds
    before the mean: the mean of the actions the members would send the env (SB3
    clips an action to the bounds when the env steps), so one member far past a
    bound moves the mean no further than the bound. Everything else is an
    ``ActorCriticPolicy``'s (one state-independent log-std, the value path).

    Its stock form (:mod:`dgac.algorithms.stock_zip`) is the plain join
    (:func:`dgac.algorithms.ensembles.load_joined`): one head averaging the members'
    *unclipped* means, the same policy wherever no member's mean is beyond a bound.

    Args:
        clipped_members: How many members (2 or more).
        *args, **kwargs: As for :class:`SplitLrActorCriticPolicy`; the action space must be a ``Box`` with
            finite bounds, and gSDE is refused (its noise reads the last hidden layer, not one member's).
    """

    def __init__(self, observation_space: gym.spaces.Space, action_space: gym.spaces.Space, *args: Any,
                 clipped_members: int, **kwargs: Any) -> None:
        if isinstance(clipped_members, bool) or not isinstance(clipped_members, int) or clipped_members < 2:
            raise DgacError(f"clipped_members must be a whole number, 2 or more, got {clipped_members!r}")
        if not (isinstance(action_space, gym.spaces.Box) and action_space.is_bounded()):
            raise DgacError(f"clipped members need an action space with finite bounds, got {action_space}")
        if kwargs.get("use_sde"):
            raise DgacError("clipped members cannot use gSDE: its noise reads the last hidden layer of every member")
        self.clipped_members = clipped_members
        super().__init__(observation_space, action_space, *args, **kwargs)

    def _build(self, lr_schedule: Callable[[float], float]) -> None:
        super()._build(lr_schedule)
        action_dim = int(np.prod(self.action_space.shape))
        self.action_net = torch.nn.Linear(self.mlp_extractor.latent_dim_pi, self.clipped_members * action_dim)
        if self.ortho_init:
            self.action_net.apply(partial(self.init_weights, gain=0.01))  # SB3's gain for the action head
        # Not in the state dict: the bounds are the action space's, which the model stores itself.
        space = self.action_space
        self.register_buffer("action_low", torch.as_tensor(space.low, dtype=torch.float32).flatten(), persistent=False)
        self.register_buffer("action_high", torch.as_tensor(space.high, dtype=torch.float32).flatten(), persistent=False)
        self._build_optimizer(lr_schedule)  # over the new head's parameters, not the one SB3 built

    def member_means(self, latent_pi: torch.Tensor) -> torch.Tensor:
        """Every member's unclipped mean action, shape ``(batch, clipped_members, action_dim)``."""
        return self.action_net(latent_pi).unflatten(-1, (self.clipped_members, -1))

    def mean_actions(self, latent_pi: torch.Tensor) -> torch.Tensor:
        """The policy's mean action, shape ``(batch, action_dim)``: the mean of the members' clipped means."""
        return torch.clamp(self.member_means(latent_pi), self.action_low, self.action_high).mean(dim=-2)

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor) -> Distribution:
        return self.action_dist.proba_distribution(self.mean_actions(latent_pi), self.log_std)  # type: ignore[call-arg]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["clipped_members"] = self.clipped_members
        return data


class FixedObservationNormalizer(BaseFeaturesExtractor):
    """``clip((obs - mean) / std, -clip, clip)`` with statistics fixed at construction.

    The statistics come from the demonstrations and are stored in the policy's
    state dict, so they travel unchanged from pre-training into fine-tuning (a
    running normaliser such as ``VecNormalize`` would drift away from the statistics
    the pre-trained weights were fitted to).

    Args:
        observation_space: A flat ``Box``.
        mean: Per-dimension mean.
        std: Per-dimension standard deviation (positive).
        clip: Bound on the normalised values.
    """

    def __init__(
        self,
        observation_space: gym.spaces.Box,
        mean: Sequence[float],
        std: Sequence[float],
        clip: float = 10.0,
    ) -> None:
        super().__init__(observation_space, features_dim=int(np.prod(observation_space.shape)))
        self.register_buffer("mean", torch.as_tensor(np.asarray(mean, dtype=np.float32)))
        self.register_buffer("std", torch.as_tensor(np.asarray(std, dtype=np.float32)))
        self.clip = float(clip)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        flat = torch.flatten(observations, start_dim=1)
        return torch.clamp((flat - self.mean) / self.std, -self.clip, self.clip)




def _actor_anchor(
    q: torch.Tensor, actions: torch.Tensor, target: torch.Tensor, held: torch.Tensor | None, alpha: float
) -> torch.Tensor:
    """TD3+BC's anchor term per state, shape (batch, 1): only ``actions`` carries a gradient.

    ``(mean|q| / alpha) mean_dims((actions - target)^2)``, where ``q`` is the value the
    actor's loss maximises at ``actions``; with ``held`` (bool, shape (batch, 1)), only
    the states it marks pay, the weight staying the whole batch's.
    """
    with torch.no_grad():
        weight = q.abs().mean() / alpha
        if held is not None:
            weight = weight * held.to(q.dtype)
    return weight * torch.mean((actions - target) ** 2, dim=-1, keepdim=True)


class _AnchoredCritic(ContinuousCritic):
    """SB3's twin Q critic that can add an anchor toward a prior actor to the actor's loss.

    ``actor_anchor_filter`` says which replay states the anchor holds: ``none``, every
    one; ``q``, those where the critic rates the prior's action above the actor's
    (Nair et al. 2018's Q-filter, with the prior's actions in place of the
    demonstrations'); ``twin-q``, all but those where every Q-net rates the actor's
    action above every Q-net's rating of the prior's, so a state is let go only
    once the twin critics agree, beyond their disagreement, that the actor's action
    is the better one.

    Args:
        actor_anchor_alpha: TD3+BC's alpha (smaller: closer to the prior).
        actor_anchor_filter: One of :data:`ANCHOR_FILTERS`.
        *args, **kwargs: As for ``ContinuousCritic``.
    """

    def __init__(self, *args: Any, actor_anchor_alpha: float, actor_anchor_filter: str = "none", **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.actor_anchor_alpha = float(actor_anchor_alpha)
        self.actor_anchor_filter = actor_anchor_filter
        # A callable, not a submodule: the prior's weights belong to the policy,
        # and the critic's parameters (its optimizer's, its Polyak pairs) stay SB3's.
        self.prior: Callable[[torch.Tensor], torch.Tensor] | None = None
        # Not part of the state: whoever lets the anchor go (the ``actor-anchor``
        # callback) sets it before every update from the step count alone.
        self.anchor_weight = 1.0
        """Factor on the anchor term, in [0, 1] (0: the algorithm's own actor loss)."""

    def _heads(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Every Q-net's value, unanchored, shape (batch, n_critics)."""
        return torch.cat(ContinuousCritic.forward(self, obs, actions), dim=1)

    def _actor_value(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """What the algorithm's actor loss maximises at ``actions``, unanchored, shape (batch, 1)."""
        raise NotImplementedError

    def _anchor(self, obs: torch.Tensor, actions: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """The anchor term per state: it pulls the actor's ``actions`` (with their gradient); ``q`` sets its scale."""
        assert self.prior is not None
        if self.anchor_weight == 0.0:
            return torch.zeros_like(q)  # let go: no prior or filter to evaluate
        with torch.no_grad():
            target = self.prior(obs)
            held = ANCHOR_FILTERS[self.actor_anchor_filter](self, obs, target, actions.detach())
        return _actor_anchor(q, actions, target, held, self.actor_anchor_alpha / self.anchor_weight)


def _every_state(critic: _AnchoredCritic, obs: torch.Tensor, target: torch.Tensor, own: torch.Tensor) -> None:
    """Filter ``none``: the anchor holds every replay state."""
    return None


def _q_filter(critic: _AnchoredCritic, obs: torch.Tensor, target: torch.Tensor, own: torch.Tensor) -> torch.Tensor:
    """Filter ``q``: held where the critic rates the prior's action above the actor's own."""
    return critic._actor_value(obs, target) > critic._actor_value(obs, own)


def _twin_q_filter(critic: _AnchoredCritic, obs: torch.Tensor, target: torch.Tensor, own: torch.Tensor) -> torch.Tensor:
    """Filter ``twin-q``: held unless every Q-net rates the actor's action above every Q-net's rating of the prior's."""
    return critic._heads(obs, target).max(dim=1, keepdim=True).values >= critic._heads(obs, own).min(dim=1, keepdim=True).values


ANCHOR_FILTERS: dict[str, Callable[[_AnchoredCritic, torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor | None]] = {
    "none": _every_state,
    "q": _q_filter,
    "twin-q": _twin_q_filter,
}
"""Which replay states the off-policy actor anchor holds, by name: each gives a bool mask of shape (batch, 1), or None for all."""


def check_anchor_filter(name: object, what: str = "actor_anchor_filter") -> str:
    """``name`` if it names one of :data:`ANCHOR_FILTERS`; a one-line error calling it ``what`` otherwise."""
    if not isinstance(name, str) or name not in ANCHOR_FILTERS:
        raise DgacError(f"{what} must be one of {', '.join(ANCHOR_FILTERS)}, got {name!r}")
    return name


class AnchoredContinuousCritic(_AnchoredCritic):
    """TD3's twin Q critic whose ``q1_forward`` adds TD3+BC's anchor to the actor loss.

    SB3's TD3 calls ``critic.q1_forward(s, actor(s))`` for its actor loss and for
    nothing else (its critic loss and targets call ``forward``), so this is where
    the actor loss can change without touching TD3's training loop. With a
    ``prior`` set, it returns ``Q1(s, a) - (mean|Q1| / alpha) mean((a - prior(s))^2)``
    (the mean of the squares over action dimensions, the weight over the batch,
    neither with a gradient), which makes TD3's loss ``-mean(Q1) + (mean|Q1| /
    alpha) mean((a - prior(s))^2)``: TD3+BC's actor loss (Fujimoto & Gu 2021) divided
    by its lambda = alpha / mean|Q|, with the prior's actions in place of the
    dataset's. Without a prior (the critic target's), it is ``ContinuousCritic``'s.
    """

    def q1_forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        q = self._actor_value(obs, actions)
        if self.prior is None:
            return q
        return q - self._anchor(obs, actions, q)

    def _actor_value(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return ContinuousCritic.q1_forward(self, obs, actions)


class AnchoredSACCritic(_AnchoredCritic):
    """SAC's twin Q critic whose ``forward`` adds TD3+BC's anchor where the actor's loss calls it.

    SB3's SAC calls ``critic(s, a)`` both for its critic loss, at the replay
    buffer's actions, and for its actor loss, at ``actor(s)``'s reparameterised
    sample; only the latter carries a gradient, which is how the two are told
    apart without touching SAC's training loop (its targets use the critic
    target, which has no prior). There every Q-net's value is lowered by the same
    term, scaled by their minimum (what SAC's actor maximises), so the minimum is
    ``min_i Q_i(s, a) - (mean|min Q| / alpha) mean((mu(s) - prior(s))^2)``.

    The term pulls the actor's squashed mean ``mu(s)`` (``mean``, recomputed with
    its gradient), not the sample: pulling the sample would also shrink the
    policy's spread, against SAC's entropy target, whose learned coefficient then
    rises and pulls the other way (measured on Hopper-v5: the sample's anchor let
    the mean action's error grow tenfold and the hopper fall within 1,000 steps).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.mean: Callable[[torch.Tensor], torch.Tensor] | None = None

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        values = super().forward(obs, actions)
        if self.prior is None or not actions.requires_grad:
            return values
        assert self.mean is not None
        lowest = torch.min(torch.cat(values, dim=1), dim=1, keepdim=True).values
        term = self._anchor(obs, self.mean(obs), lowest)
        return tuple(value - term for value in values)

    def _actor_value(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self._heads(obs, actions).min(dim=1, keepdim=True).values


class _AnchoredActorPolicy:
    """Mixin for an SB3 off-policy policy whose actor loss is anchored to the actor it starts from (not in the paper).

    A frozen copy of the actor, ``actor_prior``, is kept in the policy's state dict
    (so a saved run resumes with the same anchor) and is what the critic anchors
    the actor to. Loading a state dict without one (a pre-trained, unanchored
    model's) sets it to that state's actor: the anchor is the start, not the
    initialisation.

    Args:
        actor_anchor_alpha: TD3+BC's alpha (positive; smaller: closer to the start).
        actor_anchor_filter: Which replay states the anchor holds (:data:`ANCHOR_FILTERS`,
            :class:`_AnchoredCritic`).
        *args, **kwargs: As for the SB3 policy.
    """

    critic_class: ClassVar[type[_AnchoredCritic]]
    DERIVED_STATE: ClassVar[tuple[str, ...]] = ("actor_prior.",)
    """State :meth:`load_state_dict` derives from the actor where a state lacks it (``merge_state_dicts`` leaves it out)."""
    actor: Any
    critic: _AnchoredCritic
    critic_kwargs: dict[str, Any]

    def __init__(self, *args: Any, actor_anchor_alpha: float, actor_anchor_filter: str = "none", **kwargs: Any) -> None:
        if not actor_anchor_alpha > 0:
            raise DgacError(f"actor_anchor_alpha must be positive, got {actor_anchor_alpha}")
        self.actor_anchor_alpha = float(actor_anchor_alpha)
        self.actor_anchor_filter = check_anchor_filter(actor_anchor_filter)
        super().__init__(*args, **kwargs)  # type: ignore[call-arg]

    def _build(self, lr_schedule: Callable[[float], float]) -> None:
        super()._build(lr_schedule)  # type: ignore[misc]
        # Built under a forked RNG, so that the anchor leaves the run's random
        # stream (later layers, noise, minibatches) as it is without one.
        with torch.random.fork_rng(devices=[]):
            self.actor_prior = self.make_actor(features_extractor=None)  # type: ignore[attr-defined]
        self.actor_prior.load_state_dict(self.actor.state_dict())
        self.actor_prior.requires_grad_(False)
        self.actor_prior.set_training_mode(False)
        self.critic.prior = self._prior_action

    def _prior_action(self, obs: torch.Tensor) -> torch.Tensor:
        """The start's action at ``obs`` (SAC's: its squashed Gaussian mean)."""
        return self.actor_prior(obs)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> _AnchoredCritic:
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)  # type: ignore[attr-defined]
        return self.critic_class(
            **critic_kwargs,
            actor_anchor_alpha=self.actor_anchor_alpha,
            actor_anchor_filter=self.actor_anchor_filter,
        ).to(self.device)  # type: ignore[attr-defined]

    def load_state_dict(self, state_dict: Any, strict: bool = True, assign: bool = False) -> Any:
        """``torch.nn.Module.load_state_dict``; a state without ``actor_prior`` anchors to its own actor."""
        return super().load_state_dict(self._with_prior(state_dict), strict=strict, assign=assign)  # type: ignore[misc]

    @staticmethod
    def _with_prior(state_dict: Any) -> Any:
        if any(key.startswith("actor_prior.") for key in state_dict):
            return state_dict
        prior = {
            "actor_prior." + key[len("actor."):]: value for key, value in state_dict.items() if key.startswith("actor.")
        }
        return {**state_dict, **prior}

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()  # type: ignore[misc]
        data["actor_anchor_alpha"] = self.actor_anchor_alpha
        data["actor_anchor_filter"] = self.actor_anchor_filter
        return data


class AnchoredTD3Policy(_AnchoredActorPolicy, TD3Policy):
    """``TD3Policy`` whose actor loss is anchored to the actor it starts from (:class:`_AnchoredActorPolicy`).

    Measured on HalfCheetah-v5 from a behaviour-cloned start, alpha 0.5 held the
    start where TD3's own loss lost it within 1,000 steps (docs/algorithms.md).
    """

    critic_class = AnchoredContinuousCritic
    critic: AnchoredContinuousCritic
    critic_target: AnchoredContinuousCritic


class AnchoredSACPolicy(_AnchoredActorPolicy, SACPolicy):
    """``SACPolicy`` whose actor loss is anchored to the actor it starts from (:class:`_AnchoredActorPolicy`).

    The anchor pulls the actor's squashed mean toward the start's
    (:class:`AnchoredSACCritic`); SAC's entropy term and its coefficient's loss
    are SB3's.
    """

    critic_class = AnchoredSACCritic
    critic: AnchoredSACCritic
    critic_target: AnchoredSACCritic

    def _build(self, lr_schedule: Callable[[float], float]) -> None:
        super()._build(lr_schedule)
        self.critic.mean = self._mean_action

    def _prior_action(self, obs: torch.Tensor) -> torch.Tensor:
        return self.actor_prior(obs, deterministic=True)

    def _mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        """The actor's squashed mean at ``obs``, with its gradient."""
        return self.actor(obs, deterministic=True)


ANCHORED_POLICIES: tuple[type[BasePolicy], ...] = (AnchoredTD3Policy, AnchoredSACPolicy)
"""dgac's off-policy policies with an anchored actor loss."""
