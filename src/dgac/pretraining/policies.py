"""SB3 policy pieces shared by pre-training and fine-tuning.

Both are used through SB3's public extension points (``policy_class``,
``features_extractor_class``), so every model stays a stock SB3 / sb3-contrib
model that the algorithm's own ``load`` restores.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from dgac.errors import DgacError


class _GroupScaled:
    """Mixin for a torch optimizer whose parameter groups may carry an ``lr_scale``.

    Written by hand because SB3 resets *every* group's ``lr`` to the one schedule
    value before each update (``update_learning_rate``), which would erase separate
    learning rates for the policy and the value net (Table A.1: 3e-4 and 1e-3). We
    keep the schedule as the policy's rate and apply each group's scale at step time.
    """

    param_groups: list[dict[str, Any]]

    def step(self, closure: Callable[[], float] | None = None) -> Any:
        base = [group["lr"] for group in self.param_groups]
        for group in self.param_groups:
            group["lr"] = group["lr"] * group.get("lr_scale", 1.0)
        try:
            return super().step(closure)  # type: ignore[misc]
        finally:
            for group, lr in zip(self.param_groups, base, strict=True):
                group["lr"] = lr


class GroupScaledAdam(_GroupScaled, torch.optim.Adam):
    """Adam with per-group ``lr_scale`` (PPO's and TRPO's optimizer)."""


class GroupScaledRMSprop(_GroupScaled, torch.optim.RMSprop):
    """RMSprop with per-group ``lr_scale`` (A2C's default optimizer)."""


GROUP_SCALED: dict[type[torch.optim.Optimizer], type[torch.optim.Optimizer]] = {
    torch.optim.Adam: GroupScaledAdam,
    torch.optim.RMSprop: GroupScaledRMSprop,
}
"""The group-scaled version of each optimizer SB3's on-policy algorithms use."""


class SplitLrActorCriticPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` with a separate learning rate for the value net.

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
        value_params = {id(p) for p in self.value_parameters()}
        groups = [
            {"params": [p for p in self.parameters() if id(p) not in value_params], "lr_scale": 1.0},
            {"params": [p for p in self.parameters() if id(p) in value_params], "lr_scale": self.value_lr_scale},
        ]
        try:
            optimizer_class = GROUP_SCALED[self.optimizer_class]
        except KeyError:
            raise DgacError(
                f"a separate value learning rate needs Adam or RMSprop, got {self.optimizer_class.__name__}"
            ) from None
        self.optimizer = optimizer_class(groups, lr=lr_schedule(1), **self.optimizer_kwargs)

    def value_parameters(self) -> Iterable[torch.nn.Parameter]:
        """Parameters that only the value estimate depends on."""
        yield from self.mlp_extractor.value_net.parameters()
        yield from self.value_net.parameters()
        if not self.share_features_extractor:
            yield from self.vf_features_extractor.parameters()

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["value_lr_scale"] = self.value_lr_scale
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
