"""Pre-training end to end: what each phase cost (its time and its steps of E_pi or E_v)."""

from __future__ import annotations

import pytest

from dgac.algorithms import get_preset
from dgac.data import Demonstrations
from dgac.pretraining import (
    ActorPretrainSettings,
    CriticPretrainSettings,
    PhaseCost,
    PretrainSettings,
    pretrain,
)


def test_each_phase_reports_its_steps_and_time(pendulum_demos: Demonstrations) -> None:
    settings = PretrainSettings(
        method="paper",
        actor=ActorPretrainSettings(epochs=2, steps_per_epoch=400, n_envs=2),
        critic=CriticPretrainSettings(epochs=3, steps_per_epoch=50, iterations=1),
    )
    nets = pretrain(pendulum_demos, settings, get_preset(None, "ppo"), seed=0)
    # Two epochs of 400 E_pi steps (two copies of 200); three rounds of 50 E_v frames.
    assert nets.actor_cost.steps == 800
    assert nets.critic_cost.steps == 150
    for cost in (nets.actor_cost, nets.critic_cost):
        assert cost.wall_s > 0 and cost.cpu_s > 0


def test_a_supervised_actor_takes_no_step_of_e_pi(pendulum_demos: Demonstrations) -> None:
    settings = PretrainSettings(actor=ActorPretrainSettings(epochs=1), critic=CriticPretrainSettings(epochs=0))
    nets = pretrain(pendulum_demos, settings, get_preset(None, "ppo"), seed=0)
    assert nets.settings.actor.learner == "clone"
    assert nets.actor_cost.steps == 0
    assert nets.critic_cost.steps == 0


@pytest.mark.parametrize("field", ["wall_s", "cpu_s", "steps"])
def test_phase_cost_is_validated(field: str) -> None:
    values = {"wall_s": 1.0, "cpu_s": 1.0, "steps": 1, field: -1}
    with pytest.raises(ValueError, match=f"PhaseCost.{field} must be 0 or more, got -1"):
        PhaseCost(**values)
