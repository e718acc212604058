"""Plain behaviour cloning of the actor: the baseline the paper contrasts with.

Section 1 of the paper calls pre-training the policy by supervised learning on the
demonstrations "the most common way" of using them, and argues that it leaves the
critic untrained. The ``bc`` benchmark method is exactly that, done carefully: the
actor's mean action is regressed onto the expert's actions (observations
standardised by the demonstrations' mean and std, 10,000 minibatches: plain
behaviour cloning at its strongest, so that it is a fair baseline), the value net
is left at its initialisation, and PPO fine-tunes from there with the same preset,
network and seed as ``dgac``, so that only the pre-training differs.

Loss: mean squared error between the policy's mean action and the expert's, both
mapped from the action bounds onto ``[-1, 1]`` as E_pi's Gaussian kernel maps them
(``dgac.envs.rewards.GaussianKernel``), so that every joint counts alike whatever
its range. We chose MSE over the Gaussian negative log-likelihood because the
deterministic evaluation (Table 2's initial return) acts with the mean, which is
what MSE fits, and because the NLL would also shrink the log-std towards the
residual of 20 near-deterministic expert episodes, collapsing the exploration that
PPO starts fine-tuning with; the log-std stays at the preset's initial value, as
it does for PPO from scratch.

SAC's and TD3's actors squash their action with tanh; the same loss is taken on
the squashed action (SAC's tanh of its Gaussian mean), so that the regression
saturates tanh only where the expert's actions sit at the bounds. SAC's log-std
head is left out, as the Gaussian's log-std is, though it reads the same hidden
layers, which move.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.sac.policies import Actor as SACActor
from stable_baselines3.td3.policies import Actor as TD3Actor

from dgac.algorithms.policies import ClippedMembersActorCriticPolicy
from dgac.data import Demonstrations
from dgac.errors import DgacError

BC_STEPS = 10_000
"""Adam steps of behaviour cloning when neither :attr:`BCSettings.epochs` nor ``steps`` is given."""


@dataclass(frozen=True, kw_only=True)
class BCSettings:
    """Behaviour cloning of the actor's mean action.

    The defaults are plain behaviour cloning done carefully: observations
    standardised by the demonstrations' mean and std, 10,000 minibatches of 256,
    Adam 1e-3. The ``bc`` bench runs of the committed grids used
    ``--bc-epochs 100 --no-bc-normalize-observations``.
    """

    epochs: int | None = None
    """Passes over every demonstration frame; None: as many whole passes as make ``steps`` Adam steps."""
    steps: int | None = None
    """Adam steps, rounded up to whole passes; None: ``BC_STEPS`` (10,000) unless ``epochs`` is given."""
    batch_size: int = 256
    """Frames per Adam step."""
    learning_rate: float = 1e-3
    """Adam learning rate (the usual supervised-learning rate for 64x64 networks)."""
    normalize_observations: bool = True
    """The ``bc`` bench method's network standardises observations by the demonstrations' mean and std.

    The ``bc`` actor learner inside pre-training follows
    ``PretrainSettings.normalize_observations`` instead."""

    def __post_init__(self) -> None:
        if self.epochs is not None and self.steps is not None:
            raise DgacError(f"give bc.epochs ({self.epochs}) or bc.steps ({self.steps}), not both")
        if self.epochs is None and self.steps is None:
            # Resolved here, so recorded settings name the steps that ran.
            object.__setattr__(self, "steps", BC_STEPS)
        for name in ("epochs", "steps"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise DgacError(f"bc.{name} must be positive, got {value}")
        for name in ("batch_size", "learning_rate"):
            if not getattr(self, name) > 0:
                raise DgacError(f"bc.{name} must be positive, got {getattr(self, name)}")

    def passes(self, frames: int) -> int:
        """Passes over ``frames`` frames: ``epochs``, or the fewest whole passes that make ``steps`` Adam steps."""
        if self.epochs is not None:
            return self.epochs
        assert self.steps is not None
        per_pass = -(-frames // self.batch_size)
        return max(1, -(-self.steps // per_pass))


def actor_parameters(policy: BasePolicy) -> Iterator[torch.nn.Parameter]:
    """The parameters the cloned action depends on, and only those (no value net or Q-nets, no log-std).

    An ``ActorCriticPolicy``'s mean-action path, or an SB3 SAC / TD3 policy's
    ``actor`` without SAC's log-std head.
    """
    if not isinstance(policy, ActorCriticPolicy):
        actor = _off_policy_actor(policy)
        # SAC's log-std head (a layer, or gSDE's parameter) stays, as the Gaussian's log-std does.
        log_std = getattr(actor, "log_std", None)
        if isinstance(log_std, torch.nn.Module):
            skip = {id(p) for p in log_std.parameters()}
        else:
            skip = set() if log_std is None else {id(log_std)}
        yield from (p for p in actor.parameters() if id(p) not in skip)
        return
    if not policy.share_features_extractor:
        yield from policy.pi_features_extractor.parameters()
    elif any(True for _ in policy.features_extractor.parameters()):
        # A trainable shared extractor would move the value net too; ours have none
        # (flatten, or the fixed observation normaliser whose statistics are buffers).
        raise DgacError("behaviour cloning needs separate or parameter-free feature extractors")
    yield from policy.mlp_extractor.policy_net.parameters()
    yield from policy.action_net.parameters()


def _off_policy_actor(policy: BasePolicy) -> torch.nn.Module:
    actor = getattr(policy, "actor", None)
    if not isinstance(actor, (SACActor, TD3Actor)):
        raise DgacError(
            f"behaviour cloning fits an SB3 ActorCriticPolicy (ppo, a2c, trpo) or a SAC / TD3 policy, "
            f"got {type(policy).__name__}"
        )
    return actor


def action_scale(policy: BasePolicy) -> np.ndarray:
    """Per-dimension factor mapping an action difference onto the ``[-1, 1]`` scale."""
    return space_action_scale(policy.action_space)


def space_action_scale(space: gym.spaces.Box) -> np.ndarray:
    """:func:`action_scale` of a ``Box`` action space: ``2 / (high - low)``, 1 where unbounded."""
    low = space.low.astype(np.float64)
    high = space.high.astype(np.float64)
    bounded = np.isfinite(low) & np.isfinite(high) & (high > low)
    # Unbounded dimensions are compared unscaled, as in E_pi's kernel.
    return np.where(bounded, 2.0 / np.where(bounded, high - low, 1.0), 1.0)


def state_independent_log_std(policy: BasePolicy) -> torch.nn.Parameter | None:
    """The Gaussian policy's state-independent ``log_std`` (PPO, A2C, TRPO); None without one (gSDE, SAC, TD3)."""
    log_std = getattr(policy, "log_std", None)
    if not isinstance(log_std, torch.nn.Parameter) or getattr(policy, "use_sde", False):
        return None
    return log_std


def squashed_log_std_head(policy: BasePolicy) -> torch.nn.Linear | None:
    """SAC's actor's state-dependent log-std layer (of the Gaussian before its tanh); None without one (gSDE, others)."""
    actor = getattr(policy, "actor", None)
    head = getattr(actor, "log_std", None)
    if not isinstance(head, torch.nn.Linear) or getattr(actor, "use_sde", False):
        return None
    return head


def mean_action(policy: ActorCriticPolicy, observations: torch.Tensor) -> torch.Tensor:
    """The Gaussian policy's mean action (what deterministic evaluation plays, before clipping)."""
    features = policy.extract_features(observations, policy.pi_features_extractor)
    latent = policy.mlp_extractor.forward_actor(features)
    if isinstance(policy, ClippedMembersActorCriticPolicy):
        return policy.mean_actions(latent)
    return policy.action_net(latent)


def deterministic_action(policy: BasePolicy, observations: torch.Tensor) -> torch.Tensor:
    """The action deterministic evaluation plays, in the env's units (before clipping).

    An ``ActorCriticPolicy``'s mean action; a SAC / TD3 actor's squashed action
    (SAC's tanh of its Gaussian mean, TD3's tanh output) mapped from [-1, 1]
    onto the action bounds, as SB3 maps it.
    """
    if isinstance(policy, ActorCriticPolicy):
        return mean_action(policy, observations)
    actor = _off_policy_actor(policy)
    squashed = actor(observations, deterministic=True) if isinstance(actor, SACActor) else actor(observations)
    # SB3's ``unscale_action`` is NumPy's; the same map in torch keeps the gradient.
    low = torch.as_tensor(policy.action_space.low, dtype=torch.float32)
    high = torch.as_tensor(policy.action_space.high, dtype=torch.float32)
    return low + (squashed + 1.0) * 0.5 * (high - low)


def clone_actor(policy: BasePolicy, demos: Demonstrations, settings: BCSettings, *, seed: int) -> list[float]:
    """Fit ``policy``'s deterministic action to the demonstrations' actions, in place.

    Only :func:`actor_parameters` are updated; the value net (or Q-nets) and the
    log-std keep their values. TD3's actor target is then copied from its actor,
    as SB3 starts them equal.

    Args:
        policy: An SB3 actor-critic policy, or a SAC / TD3 policy, with a Box action space.
        demos: The demonstrations (every frame is used, in a seeded shuffled order).
        settings: Epochs, batch size, learning rate.
        seed: Seed of the minibatch order.

    Returns:
        The mean normalised-action MSE of each epoch (over its minibatches).
    """
    params = list(actor_parameters(policy))  # first: it refuses a policy it cannot clone
    observations = torch.as_tensor(demos.all_observations(), dtype=torch.float32)
    actions = torch.as_tensor(demos.all_actions(), dtype=torch.float32)
    scale = torch.as_tensor(action_scale(policy), dtype=torch.float32)
    optimizer = torch.optim.Adam(params, lr=settings.learning_rate)
    rng = np.random.default_rng(seed)
    n = len(observations)
    losses: list[float] = []
    policy.set_training_mode(True)
    try:
        for _ in range(settings.passes(n)):
            order = torch.as_tensor(rng.permutation(n))
            total = 0.0
            batches = 0
            for start in range(0, n, settings.batch_size):
                index = order[start : start + settings.batch_size]
                error = (deterministic_action(policy, observations[index]) - actions[index]) * scale
                loss = torch.mean(error**2)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                total += float(loss.detach())
                batches += 1
            losses.append(total / batches)
    finally:
        policy.set_training_mode(False)
    actor_target = getattr(policy, "actor_target", None)
    if actor_target is not None:
        actor_target.load_state_dict(policy.actor.state_dict())  # type: ignore[union-attr]
    return losses
