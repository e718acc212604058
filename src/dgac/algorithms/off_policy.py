"""The off-policy family as target algorithms: SB3's SAC and TD3.

Their policies keep the actor and twin Q critics apart, each with a target copy
(SAC has no actor target): ``actor.*``, ``actor_target.*`` (TD3), ``critic.*``,
``critic_target.*``. pi' (whose ``actor_target`` equals its actor after the actor
phase) fills the actor and its target, Q' (whose ``critic_target`` equals it
after the critic phase) the critic and its target. SAC's entropy coefficient
lives on the model, not in the policy, and stays at its initial value.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy

from dgac.algorithms.base import AlgorithmAdapter, merge_state_dicts, register_adapter
from dgac.algorithms.presets import OFF_POLICY
from dgac.errors import DgacError

if TYPE_CHECKING:  # data builds on algorithms; only the type is named here
    from dgac.data import Demonstrations

ACTOR_PREFIXES = ("actor.", "actor_target.")
CRITIC_PREFIXES = ("critic.", "critic_target.")


@register_adapter
class OffPolicyAdapter(AlgorithmAdapter):
    """SAC, TD3: a replay buffer, an actor (and TD3's actor target) and twin Q critics with targets."""

    family = OFF_POLICY

    def _transfer(self, model: BaseAlgorithm, actor: BasePolicy, critic: BasePolicy) -> None:
        merge_state_dicts(model.policy, [(actor, ACTOR_PREFIXES), (critic, CRITIC_PREFIXES)])

    def _seed_replay_buffer(self, model: BaseAlgorithm, demos: Demonstrations) -> int:
        """Add each demo step ``(s_t, s_{t+1}, a_t, r_t)`` as one transition.

        Actions are stored scaled to [-1, 1], as SB3 stores the agent's own. An
        episode's last step is ``done``; where the demo was cut rather than
        terminated its info says ``TimeLimit.truncated``, so SB3's buffer still
        bootstraps from ``s_T`` (as for the agent's own time-limit ends).
        """
        if not isinstance(model, OffPolicyAlgorithm):
            raise DgacError(f"internal: {type(model).__name__} has no replay buffer")
        buffer = model.replay_buffer
        if buffer.n_envs != 1:
            raise DgacError(f"replay-buffer seeding needs a model on one env, this one has {buffer.n_envs}")
        count = 0
        for episode in demos.episodes:
            actions = model.policy.scale_action(np.asarray(episode.actions, dtype=np.float32))
            last = episode.num_steps - 1
            for t in range(episode.num_steps):
                truncated = t == last and not episode.terminated
                buffer.add(
                    episode.observations[t][None],
                    episode.observations[t + 1][None],
                    actions[t][None],
                    np.array([episode.rewards[t]], dtype=np.float32),
                    np.array([t == last]),
                    [{"TimeLimit.truncated": truncated}],
                )
                count += 1
        return count

