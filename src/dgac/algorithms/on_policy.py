"""PPO as the target algorithm (the paper's, section 3.3)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from stable_baselines3.common.base_class import BaseAlgorithm

from dgac.algorithms.base import AlgorithmAdapter, merge_state_dicts, register_adapter
from dgac.pretraining import PPOHyperparams, PretrainedNets

# Where SB3's ActorCriticPolicy keeps each half (separate pi and vf networks).
ACTOR_PREFIXES = ("mlp_extractor.policy_net.", "action_net.", "log_std", "features_extractor.", "pi_features_extractor.")
CRITIC_PREFIXES = ("mlp_extractor.value_net.", "value_net.", "vf_features_extractor.")


@register_adapter
class PPOAdapter(AlgorithmAdapter):
    """SB3 ``PPO``: actor = policy layers, action head and log-std; critic = value layers."""

    name = "ppo"

    def _build(
        self,
        env: gym.Env | Any,
        hyperparams: PPOHyperparams,
        policy_kwargs: dict[str, Any],
        *,
        seed: int,
        tensorboard_log: str | None,
    ) -> BaseAlgorithm:
        return hyperparams.build_ppo(env, policy_kwargs, seed=seed, tensorboard_log=tensorboard_log)

    def _transfer(self, model: BaseAlgorithm, nets: PretrainedNets) -> None:
        merge_state_dicts(model.policy, [(nets.actor, ACTOR_PREFIXES), (nets.critic, CRITIC_PREFIXES)])
