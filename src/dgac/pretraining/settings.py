"""Settings of the two pre-training phases (Algorithm 1, lines 2-9)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import gymnasium as gym

from dgac.algorithms.presets import OFF_POLICY, ON_POLICY, Hyperparams, check_ent_coef
from dgac.errors import DgacError
from dgac.pretraining.bc import BCSettings
from dgac.pretraining.clone import DEFAULT_MEMBERS, CloneSettings

LEARNERS = ("ppo", "target", "bc", "clone")
"""Values of :attr:`ActorPretrainSettings.learner`."""

PAPER_EPOCHS = 50
"""K_pi of the learners that learn pi' in E_pi when :attr:`ActorPretrainSettings.epochs` is unset."""


@dataclass(frozen=True, kw_only=True)
class PretrainMethod:
    """A named pre-training method: what it sets where the settings leave a choice open (None)."""

    learner: str | None
    """The actor learner (None: the algorithm family's, ``ppo`` or ``target``)."""
    normalize_observations: bool
    """Whether the networks standardise observations by the demonstrations' mean and std."""
    description: str
    """One line for ``--help`` and reports."""


METHODS: dict[str, PretrainMethod] = {
    "teach": PretrainMethod(
        learner="clone",
        normalize_observations=True,
        description=(
            "close imitation: pi' regressed on the demonstrations (observations standardised, actions scaled "
            "to [-1, 1], epochs chosen on held-out episodes), then v' in E_v"
        ),
    ),
    "paper": PretrainMethod(
        learner=None,
        normalize_observations=False,
        description="Algorithm 1 of the paper: pi' learned by the target algorithm's family in E_pi, then v' in E_v",
    ),
}
"""Pre-training methods by name (:attr:`PretrainSettings.method`); the first is the default."""

SIGMA: dict[str, float] = {ON_POLICY: 0.2, OFF_POLICY: 0.5}
"""E_pi's kernel width by algorithm family when :attr:`ActorPretrainSettings.sigma` is unset."""

OFF_POLICY_ENT_COEF = "auto_0.01"
"""SAC's entropy coefficient in E_pi when :attr:`ActorPretrainSettings.off_policy_ent_coef` is unset."""


def _positive(owner: str, name: str, value: float) -> None:
    if not value > 0:
        raise DgacError(f"{owner}.{name} must be positive, got {value}")


@dataclass(frozen=True, kw_only=True)
class ActorPretrainSettings:
    """The actor phase: the target algorithm itself on E_pi (Algorithm 1, lines 2-5).

    On-policy algorithms (PPO, the paper's, A2C, TRPO) learn pi' with an auxiliary
    value net v'_pi'; off-policy ones (SAC, TD3) learn pi' with an auxiliary Q'
    from a replay buffer of E_pi steps. Both auxiliary critics are discarded.
    """

    epochs: int | None = None
    """K_pi: iterations on E_pi, or the ``clone`` learner's passes over the demonstrations; None: the learner's choice.

    Unset, the ``clone`` learner chooses its passes on held-out demonstration
    episodes (``dgac.pretraining.clone``) and the E_pi learners run 50
    (``PAPER_EPOCHS``; the paper finds 20-50 robust, Table 4): on Hopper-v5 the
    pre-trained policy only holds the expert's gait once it imitates it closely,
    which took 50 epochs (benchmarks/results). On-policy E_pi learners only."""
    steps_per_epoch: int = 4000
    """E_pi steps per iteration (the paper's epoch is 4,000 steps); on-policy algorithms only.

    PPO and TRPO update once per iteration; A2C updates every ``n_steps`` of its
    preset, when that is shorter, so an iteration is several A2C updates."""
    n_envs: int = 8
    """Copies of E_pi stepped together; the epoch's steps are split among them.

    E_pi costs no simulation, so the time goes into per-step policy calls; batching
    them over several copies makes pre-training several times faster and leaves
    the number of demonstration frames per epoch unchanged."""
    initial_std: float | None = None
    """Std of pi' when E_pi starts, in normalised action units (times half the action range); None: the preset's.

    On-policy algorithms only. The Gaussian kernel compares actions normalised to
    [-1, 1], so the exploring policy is paid only when its noise there is not far
    wider than ``sigma``. The presets set the std in the env's units (0.61 with
    ``paper``): 0.61 normalised units on the five tasks with actions in [-1, 1], but
    1.5 on Humanoid-v5, whose actions lie in [-0.4, 0.4]. There the kernel pays
    almost nothing and 50 epochs leave pi' further from the expert than the zero
    action; 0.6 (the other tasks' start) fixes part of it (README, "Benchmarks",
    Humanoid-v5). The pre-trained std, wherever it started, carries into the target
    model."""
    similarity: str = "gaussian"
    """How E_pi scores the agent's action: ``gaussian`` kernel or exact ``likelihood`` (eq. 1)."""
    sigma: float | None = None
    """Width of the Gaussian kernel, per normalised action dimension; None: 0.2 for PPO, A2C, TRPO, 0.5 for SAC, TD3 (``SIGMA``).

    Wider for SAC and TD3 because these learners see the kernel's raw value: PPO
    normalises its advantages, so even the kernel's far tail gives it a gradient,
    but SAC and TD3 fit Q' to the reward itself, and at 0.2 a random action in
    HalfCheetah-v5's 6 dimensions scores 0.004 on average (0.18 at 0.5). There,
    over seeds 0-2, TD3's pi' reached an action MSE of 0.086 at 0.5 against 1.15
    at 0.2 (two seeds diverged; acting 0 gives 0.69), and SAC's stayed at the
    zero action at 0.2 (0.655). On Hopper-v5 0.5 imitates a little more closely,
    but TD3's pre-trained actor falls sooner (README, "Algorithms")."""
    reward_transform: str = "minmax"
    """g in eq. 1: ``minmax`` (expert rewards mapped to [0, 1]) or ``raw`` (the paper's)."""
    gamma: float = 0.0
    """Discount of E_pi's rewards in the GAE of eq. 5 (the paper uses the target's 0.99).

    E_pi's next state does not depend on the action, so an action's true advantage
    is its immediate reward minus the baseline whatever the discount: 0 gives the
    same expected policy gradient as 0.99 without the variance of all the future
    rewards, and imitates the expert several times faster (README, "Choices").
    The same holds for the off-policy Q' of SAC and TD3: with 0 it is the
    immediate reward, a plain regression."""
    target_kl: float | None = 0.05
    """KL bound of the learner's policy updates in E_pi (PPO's early stop, TRPO's trust region); None: the preset's.

    0.05, not Table A.1's 0.01 (kept for fine-tuning): E_pi is an imitation problem
    whose policy std shrinks as it imitates, and a KL bound of 0.01 lets the mean
    move less and less per update. On Hopper-v5 (3 seeds, 50 epochs) 0.05 imitated
    the expert more closely (action MSE 0.019 against 0.032) and every seed's
    pre-trained policy hopped (2858 ± 391 against 1334 ± 1330; README, "Choices")."""
    value_loop: bool = False
    """Fit PPO's auxiliary critic in E_pi with the preset's separate value loop (``value_epochs``).

    Off by default: the PPO learner takes SB3's joint policy-and-value step
    (``value_epochs=0``, ``vf_coef=0.5``) in E_pi, while fine-tuning keeps the
    preset's loop. On Hopper-v5 (5 seeds, 50 epochs) the joint step gave
    pre-trained policies that all hopped (3031 ± 194 before any Hopper step),
    the value loop 3 of 5 (266 and 660 on the others; README, "Choices"). Only
    the PPO learner has the loop; other learners ignore this."""
    learner: str | None = None
    """Algorithm that learns pi': ``ppo`` (the paper's, Algorithm 1 line 4), ``target`` (the target itself), ``bc`` or ``clone``.

    None: the method's (``PretrainSettings.method``): ``clone`` for ``teach``; for
    ``paper``, ``ppo`` for the on-policy family and ``target`` for SAC and TD3. PPO,
    A2C and TRPO share SB3's ActorCriticPolicy, so PPO's pi' (trained with the
    ``paper`` preset on the target preset's network) loads into A2C and TRPO as
    it is; their own actor phases imitated the Hopper-v5 expert far less closely
    in the same 200,000 E_pi steps (README, "Algorithms"). SAC's and TD3's actors
    are not PPO's, so ``ppo`` does not apply to them.

    ``bc`` is not the paper's method: pi' is behaviour-cloned on the demonstrations
    (the ``bc`` benchmark method's regression, ``PretrainSettings.bc``) instead of
    learned in E_pi, and the critic phase fits v' (or Q') as usual; for SAC and
    TD3 the actor's squashed action is regressed. It tests the two findings of
    the benchmark together: supervised regression imitates the expert more closely than E_pi (HalfCheetah-v5), and
    the pre-trained v' is what keeps a demonstrated gait through PPO's
    fine-tuning (Hopper-v5; README, "Benchmarks"). The actor epochs and the other
    E_pi settings do not apply.

    ``clone`` is the ``teach`` method's close imitation
    (:mod:`dgac.pretraining.clone`, tuned by ``PretrainSettings.clone``): the same
    regression on standardised observations, with the passes (``epochs``) chosen on
    held-out episodes and the policy then fitted afresh on every episode. The E_pi settings do not
    apply to it either."""
    off_policy_steps: int = 40_000
    """E_pi steps of the actor phase of SAC and TD3 (all copies together).

    They learn from a replay buffer, so the on-policy iterations do not apply.
    40,000 steps visit each of the 20,000 frames of 20 Hopper demonstrations about
    twice (README, "Algorithms")."""
    off_policy_gradient_steps: int = 2
    """Gradient steps of SAC and TD3 after each step of the n_envs copies of E_pi.

    With 8 copies, 2 steps is one gradient step per 4 E_pi steps (SB3's default is
    one per step): a gradient step of 256x256 nets costs far more than an E_pi step,
    and 10,000 of them imitate the expert (README, "Algorithms")."""
    off_policy_ent_coef: str | None = None
    """SAC's entropy coefficient in E_pi (``auto_X``: learned from X, or a number); None: ``auto_0.01``.

    Not the target preset's (SB3's ``auto``, learned from 1), which fine-tuning
    keeps: E_pi pays at most 1 per step (kernel times the [0, 1] expert reward),
    so an entropy bonus weighted 1 outweighs the imitation until the coefficient
    has decayed. With the 0.5 kernel alone SAC's pi' reached an action MSE of 0.12
    on HalfCheetah-v5 (seed 0); with both, over seeds 0-2, 0.055 and a return of
    1417 ± 275 before any step (Hopper-v5: 0.012 and 1064 ± 257, against 0.037 and
    217 before; README, "Algorithms"). TD3 has no entropy term and ignores this."""

    def resolved_off_policy_ent_coef(self) -> str:
        """SAC's entropy coefficient in E_pi: ``off_policy_ent_coef``, or ``OFF_POLICY_ENT_COEF``."""
        return OFF_POLICY_ENT_COEF if self.off_policy_ent_coef is None else self.off_policy_ent_coef

    def for_family(self, family: str) -> ActorPretrainSettings:
        """These settings for an algorithm ``family`` (as a hyperparameter class names it): ``sigma`` resolved."""
        return self if self.sigma is not None else replace(self, sigma=SIGMA[family])

    def __post_init__(self) -> None:
        for name in ("steps_per_epoch", "n_envs", "off_policy_steps", "off_policy_gradient_steps"):
            _positive("actor", name, getattr(self, name))
        if self.epochs is not None and not self.epochs > 0:
            raise DgacError(f"actor.epochs must be positive (or none for the learner's choice), got {self.epochs}")
        if self.initial_std is not None and not self.initial_std > 0:
            raise DgacError(f"actor.initial_std must be positive (or none for the preset's), got {self.initial_std}")
        if self.sigma is not None and not self.sigma > 0:
            raise DgacError(f"actor.sigma must be positive (or none for the algorithm family's), got {self.sigma}")
        if self.off_policy_ent_coef is not None:
            check_ent_coef(self.off_policy_ent_coef, "actor.off_policy_ent_coef")
        if self.target_kl is not None and not self.target_kl > 0:
            raise DgacError(f"actor.target_kl must be positive (or none for the preset's), got {self.target_kl}")
        if self.learner not in LEARNERS + (None,):
            raise DgacError(f"actor.learner must be one of {', '.join(LEARNERS)} (or unset), got {self.learner!r}")
        if not 0.0 <= self.gamma <= 1.0:
            raise DgacError(f"actor.gamma must be in [0, 1], got {self.gamma}")
        if self.steps_per_epoch % self.n_envs:
            raise DgacError(
                f"actor.steps_per_epoch ({self.steps_per_epoch}) must be a multiple of actor.n_envs ({self.n_envs})"
            )
        if self.off_policy_steps % self.n_envs:
            raise DgacError(
                f"actor.off_policy_steps ({self.off_policy_steps}) must be a multiple of actor.n_envs ({self.n_envs})"
            )


def recorded_actor_settings(actor: dict[str, Any], family: str) -> dict[str, Any]:
    """A recorded actor phase (``asdict(ActorPretrainSettings)``) in the fields these settings have.

    Records made while SAC's and TD3's kernel width was a setting of its own,
    ``off_policy_sigma`` (None: 0.5), name the width they ran with as ``sigma``;
    other records are returned as they are.
    """
    if "off_policy_sigma" not in actor:
        return actor
    off_policy_sigma = actor["off_policy_sigma"]
    actor = {k: v for k, v in actor.items() if k != "off_policy_sigma"}
    if family == OFF_POLICY:
        # The width SAC and TD3 ran with; 0.5 was the default then.
        actor["sigma"] = 0.5 if off_policy_sigma is None else off_policy_sigma
    return actor


@dataclass(frozen=True, kw_only=True)
class CriticPretrainSettings:
    """The critic phase: v' regressed on discounted returns-to-go from E_v (eq. 6, lines 6-9).

    For SAC and TD3 the critic is Q(s, a): both Q-nets are regressed at the expert's
    action, Q(s^D_t, a^D_t) -> G_t, with the same settings."""

    epochs: int = 20
    """K_v: regression rounds, each on a fresh batch of E_v frames.

    0 skips the critic phase: v' (or Q') keeps its initialisation, as bc's value
    net does. Not the paper's method: an ablation, to tell what the actor phase
    alone gives."""
    steps_per_epoch: int = 4000
    """E_v frames per round."""
    iterations: int = 80
    """Gradient steps per round (the reference PPO's 80 value iterations)."""
    learning_rate: float = 1e-3
    """Adam learning rate of v' (Table A.1)."""
    batch_size: int = 256
    """Minibatch size; 0 means full batch, as in the reference PPO.

    Minibatches by default: full-batch Adam steps of 1e-3 move v' too little in
    K_v x 80 steps to reach the scale of MuJoCo returns-to-go (hundreds)."""
    order: str = "shuffled"
    """Frame order of E_v: ``sequential`` episodes or ``shuffled`` frames."""

    def __post_init__(self) -> None:
        if self.epochs < 0:
            raise DgacError(f"critic.epochs must be 0 (skip the critic phase) or positive, got {self.epochs}")
        for name in ("steps_per_epoch", "iterations", "learning_rate"):
            _positive("critic", name, getattr(self, name))
        if self.batch_size < 0:
            raise DgacError(f"critic.batch_size must be 0 (full batch) or positive, got {self.batch_size}")


def join_obstacle(hyperparams: Hyperparams, action_space: gym.spaces.Space | None, join: str) -> str | None:
    """Why clones of ``hyperparams``' actor cannot be joined into one policy by ``join``; None: they can.

    A join (``clone.JOINS``) needs a Gaussian actor-critic policy on an action space with finite
    bounds, which keep each member's actions, and the ``bounded`` join also a tanh network.
    ``action_space`` None (not known yet) is taken to be bounded.
    """
    if hyperparams.family == OFF_POLICY:
        return f"{hyperparams.algo}'s actor is not a Gaussian actor-critic policy (PPO, A2C, TRPO)"
    if action_space is not None and not (isinstance(action_space, gym.spaces.Box) and action_space.is_bounded()):
        return "the action space has no finite bounds to keep each clone's actions within"
    if join == "bounded" and hyperparams.activation != "tanh":
        return f"the preset's {hyperparams.activation} network has no tanh layer to hold each clone's actions on the bounds"
    return None


@dataclass(frozen=True, kw_only=True)
class PretrainSettings:
    """How to pre-train; the data and the target (algorithm, preset, seed) are :func:`~dgac.pretraining.pretrain`'s arguments."""

    actor: ActorPretrainSettings = field(default_factory=ActorPretrainSettings)
    """The actor phase."""
    critic: CriticPretrainSettings = field(default_factory=CriticPretrainSettings)
    """The critic phase."""
    method: str = "teach"
    """Pre-training method: ``teach`` (close imitation, then v') or ``paper`` (Algorithm 1); see ``METHODS``.

    It chooses what ``actor.learner``, ``actor.epochs`` and
    ``normalize_observations`` leave unset; set, they win."""
    normalize_observations: bool | None = None
    """Normalise observations with the demonstrations' mean and std (kept fixed in fine-tuning); None: the method's.

    On for ``teach``, off for ``paper``."""
    bc: BCSettings | None = None
    """Behaviour cloning of pi' with ``actor.learner`` ``bc`` (None: :class:`BCSettings`' defaults); unused otherwise.

    None rather than the defaults' values, so that the settings recorded by runs
    that do not clone (every bench result made before this option) stay the same."""
    clone: CloneSettings | None = None
    """Close imitation of pi' with ``actor.learner`` ``clone`` (None: :class:`CloneSettings`' defaults, recorded
    as such once the learner is resolved); unused otherwise."""

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise DgacError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        method = METHODS[self.method]
        # The method's choices are resolved here, so that recorded settings say what ran.
        if self.normalize_observations is None:
            object.__setattr__(self, "normalize_observations", method.normalize_observations)
        actor = self.actor
        if actor.learner is None and method.learner is not None:
            actor = replace(actor, learner=method.learner)
        if actor.epochs is None and actor.learner != "clone":
            actor = replace(actor, epochs=PAPER_EPOCHS)
        object.__setattr__(self, "actor", actor)
        if actor.learner == "clone" and self.clone is None:
            object.__setattr__(self, "clone", CloneSettings())

    @property
    def clone_members(self) -> int | None:
        """Clones the actor phase joins: ``clone.members`` with the ``clone`` learner (None until
        :meth:`for_target` resolves it), 1 otherwise."""
        return self.clone.members if self.actor.learner == "clone" and self.clone is not None else 1

    def for_target(self, hyperparams: Hyperparams, action_space: gym.spaces.Space) -> PretrainSettings:
        """These settings with ``clone.members`` resolved for the target model, so that recorded settings say what ran.

        None becomes ``DEFAULT_MEMBERS`` where the clones can be joined (:func:`join_obstacle`), 1 otherwise.

        Args:
            hyperparams: The target algorithm's resolved preset.
            action_space: The demonstrations' action space.

        Raises:
            DgacError: ``clone.members`` above 1 is given and the clones cannot be joined.
        """
        if self.actor.learner != "clone":
            return self
        clone = self.clone or CloneSettings()
        if clone.members is None:
            obstacle = join_obstacle(hyperparams, action_space, clone.join)
            return replace(self, clone=replace(clone, members=DEFAULT_MEMBERS if obstacle is None else 1))
        self._check_join(hyperparams, action_space)
        return self

    def _check_join(self, hyperparams: Hyperparams, action_space: gym.spaces.Space | None) -> None:
        """Refuse several clones given explicitly where the target cannot join them."""
        members = self.clone_members
        if members is not None and members > 1:
            obstacle = join_obstacle(hyperparams, action_space, self.clone.join)  # type: ignore[union-attr]
            if obstacle is not None:
                raise DgacError(f"clone.members {members} joins clones into one policy, and {obstacle}; use clone.members 1")

    def check_target(self, hyperparams: Hyperparams) -> None:
        """Refuse a target algorithm (``hyperparams.algo``) these settings cannot pre-train.

        Raises:
            DgacError: ``actor.learner`` is ``ppo`` and the target is off-policy, or several clones are given and
                its actor cannot join them (:func:`join_obstacle`, the action space not known yet).
        """
        self._check_join(hyperparams, None)
        if self.actor.learner == "ppo" and hyperparams.family == OFF_POLICY:
            raise DgacError(
                f"actor.learner 'ppo' cannot pre-train {hyperparams.algo}'s actor (it is not an SB3 ActorCriticPolicy); "
                "leave it unset or use 'target'"
            )
