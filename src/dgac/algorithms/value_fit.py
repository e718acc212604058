"""SB3's PPO with the reference PPO's separate value fitting (Spinning Up's ``train_v_iters``).

SB3's PPO takes one joint gradient step for policy and value per minibatch, and
its early stop at 1.5 x the target KL ends both. With the paper's full-batch
updates and target KL 0.01 (Table A.1) the stop comes after one or two epochs,
so the value net gets one or two gradient steps per 4,000-step rollout, where the
reference PPO the paper follows fits it 80 times whatever the KL does. On
Hopper-v5 with SB3's joint step, PPO from scratch had an explained variance of 0
for its first 80,000-120,000 steps. With these passes it was ahead early (318-328
after 80,000 steps on 3 seeds against 202-254) but level over 400,000 steps
(README, "Presets"); whether a pre-trained gait survives fine-tuning is measured
by ``benchmarks/fine_tuning.py``.

:class:`PPOWithValueFit` keeps SB3's training loop and adds, after it, the
reference's value loop: ``value_epochs`` passes over the rollout regressing
V(s) on the rollout's returns. It is a subclass used through SB3's public
``train`` hook; its models save and load like any PPO (``PPO.load`` reads them,
without the extra value passes).
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from stable_baselines3 import PPO


class PPOWithValueFit(PPO):
    """SB3 ``PPO`` that fits the value net ``value_epochs`` more passes after each update.

    Args:
        *args, **kwargs: As for ``PPO``.
        value_epochs: Value-only passes over each rollout (minibatches of
            ``batch_size``), after PPO's joint update; 0 makes this plain PPO.
    """

    def __init__(self, *args: Any, value_epochs: int = 80, **kwargs: Any) -> None:
        self.value_epochs = int(value_epochs)
        super().__init__(*args, **kwargs)

    def train(self) -> None:
        """PPO's update, then the value passes."""
        super().train()
        if self.value_epochs > 0:
            self._fit_value()

    def _fit_value(self) -> None:
        # The rollout's returns (GAE advantages + the values at collection) are the
        # targets, as SB3's value loss uses; the reference regresses on rewards-to-go,
        # which are the same returns with lambda = 1.
        self.policy.set_training_mode(True)
        loss = torch.zeros(())
        for _ in range(self.value_epochs):
            for batch in self.rollout_buffer.get(self.batch_size):
                values = self.policy.predict_values(batch.observations).flatten()
                loss = F.mse_loss(batch.returns, values)
                # Only the value net gets gradients; the policy's stay None, so the
                # optimizer leaves the policy (and its Adam state) as PPO left them.
                self.policy.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
        self.logger.record("train/value_loss_fitted", float(loss.item()))
