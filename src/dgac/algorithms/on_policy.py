"""The on-policy family as target algorithms: PPO (the paper's, section 3.3), A2C, TRPO.

All three keep actor and critic in one SB3 ``ActorCriticPolicy`` with separate
policy and value networks, so one mapping serves them: pi' goes into the policy
layers, action head and log-std, v' into the value layers. A3C is served by
A2C: SB3's A2C is its synchronous form (several envs stepped in parallel, one
learner), and dgac has no asynchronous trainer.
"""

from __future__ import annotations

from stable_baselines3.common.base_class import BaseAlgorithm

from dgac.algorithms.base import AlgorithmAdapter, merge_state_dicts, register_adapter
from dgac.pretraining import PretrainedNets

# Where SB3's ActorCriticPolicy keeps each half (separate pi and vf networks).
ACTOR_PREFIXES = ("mlp_extractor.policy_net.", "action_net.", "log_std", "features_extractor.", "pi_features_extractor.")
CRITIC_PREFIXES = ("mlp_extractor.value_net.", "value_net.", "vf_features_extractor.")


class OnPolicyAdapter(AlgorithmAdapter):
    """An algorithm with an ``ActorCriticPolicy``: actor = policy layers, action head and log-std; critic = value layers."""

    def _transfer(self, model: BaseAlgorithm, nets: PretrainedNets) -> None:
        merge_state_dicts(model.policy, [(nets.actor, ACTOR_PREFIXES), (nets.critic, CRITIC_PREFIXES)])


@register_adapter
class PPOAdapter(OnPolicyAdapter):
    """SB3 ``PPO``."""

    name = "ppo"


@register_adapter
class A2CAdapter(OnPolicyAdapter):
    """SB3 ``A2C`` (and so the synchronous form of A3C)."""

    name = "a2c"


@register_adapter
class TRPOAdapter(OnPolicyAdapter):
    """sb3-contrib ``TRPO``."""

    name = "trpo"
