"""The on-policy family as target algorithms: PPO (the paper's, section 3.3), A2C, TRPO.

All three keep actor and critic in one SB3 ``ActorCriticPolicy`` with separate
policy and value networks, so one mapping serves them: pi' goes into the policy
layers, action head and log-std, v' into the value layers. A3C is served by
A2C: SB3's A2C is its synchronous form (several envs stepped in parallel, one
learner), and dgac has no asynchronous trainer.
"""

from __future__ import annotations

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy

from dgac.algorithms.base import AlgorithmAdapter, merge_state_dicts, register_adapter
from dgac.algorithms.presets import ON_POLICY

# Where SB3's ActorCriticPolicy keeps each half (separate pi and vf networks).
ACTOR_PREFIXES = ("mlp_extractor.policy_net.", "action_net.", "log_std", "features_extractor.", "pi_features_extractor.")
CRITIC_PREFIXES = ("mlp_extractor.value_net.", "value_net.", "vf_features_extractor.")


@register_adapter
class OnPolicyAdapter(AlgorithmAdapter):
    """PPO, A2C, TRPO: an ``ActorCriticPolicy``; actor = policy layers, action head and log-std; critic = value layers."""

    family = ON_POLICY

    def _transfer(self, model: BaseAlgorithm, actor: BasePolicy, critic: BasePolicy) -> None:
        merge_state_dicts(model.policy, [(actor, ACTOR_PREFIXES), (critic, CRITIC_PREFIXES)])
