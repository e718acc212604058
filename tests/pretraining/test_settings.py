"""Pre-training settings say how to pre-train; the target (algorithm, preset, seed) is pretrain()'s argument."""

from __future__ import annotations

import dataclasses
import inspect

import gymnasium as gym
import numpy as np
import pytest

from dgac.algorithms import get_preset
from dgac.errors import DgacError
from dgac.pretraining import ActorPretrainSettings, CloneSettings, PretrainSettings, pretrain
from dgac.pretraining.settings import SIGMA, recorded_actor_settings


def test_the_settings_name_no_target() -> None:
    # One source per setting: the algorithm, preset and seed are the training's (TrainSettings).
    names = {f.name for f in dataclasses.fields(PretrainSettings)}
    assert names == {"actor", "critic", "method", "normalize_observations", "bc", "clone"}


def test_pretrain_takes_the_resolved_preset_and_the_seed() -> None:
    parameters = inspect.signature(pretrain).parameters
    assert list(parameters)[:3] == ["demos", "settings", "hyperparams"]
    assert parameters["hyperparams"].kind is inspect.Parameter.POSITIONAL_OR_KEYWORD
    assert parameters["seed"].kind is inspect.Parameter.KEYWORD_ONLY
    assert parameters["seed"].default is inspect.Parameter.empty


def test_a_target_the_learner_cannot_pre_train_is_refused() -> None:
    settings = PretrainSettings(actor=ActorPretrainSettings(learner="ppo"))
    settings.check_target(get_preset(None, "trpo"))
    with pytest.raises(DgacError, match=r"^actor.learner 'ppo' cannot pre-train sac's actor .*use 'target'$"):
        settings.check_target(get_preset(None, "sac"))


def test_the_kernel_width_is_one_setting_resolved_by_the_algorithm_family() -> None:
    assert ActorPretrainSettings().sigma is None
    assert SIGMA == {"on_policy": 0.2, "off_policy": 0.5}
    assert ActorPretrainSettings().for_family("on_policy").sigma == 0.2
    assert ActorPretrainSettings().for_family("off_policy").sigma == 0.5
    given = ActorPretrainSettings(sigma=0.3)
    assert given.for_family("off_policy") is given


@pytest.mark.parametrize(
    ("family", "recorded", "expected"),
    [
        ("on_policy", {"sigma": 0.2, "off_policy_sigma": None}, {"sigma": 0.2}),
        ("on_policy", {"sigma": 0.5, "off_policy_sigma": None}, {"sigma": 0.5}),
        ("off_policy", {"sigma": 0.2, "off_policy_sigma": None}, {"sigma": 0.5}),
        ("off_policy", {"sigma": 0.2, "off_policy_sigma": 0.35}, {"sigma": 0.35}),
        ("off_policy", {"sigma": 0.5}, {"sigma": 0.5}),
    ],
)
def test_a_recorded_off_policy_width_becomes_sigma(family: str, recorded: dict, expected: dict) -> None:
    assert recorded_actor_settings({**recorded, "gamma": 0.0}, family) == {**expected, "gamma": 0.0}


def test_clone_members_resolve_to_three_clipped_members_where_the_target_can_join_them() -> None:
    bounded = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    unbounded = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    ppo, sac = get_preset(None, "ppo"), get_preset(None, "sac")
    relu = get_preset("paper:activation=relu", "ppo")
    settings = PretrainSettings()
    assert settings.clone is not None and settings.clone.members is None and settings.clone.join == "clipped"
    assert settings.clone_members is None
    resolved = settings.for_target(ppo, bounded)
    assert resolved.clone is not None and (resolved.clone.members, resolved.clone.join) == (3, "clipped")
    assert resolved.clone_members == 3 and resolved.for_target(ppo, bounded) == resolved
    for hyperparams, space in ((sac, bounded), (ppo, unbounded)):
        assert settings.for_target(hyperparams, space).clone_members == 1
    assert settings.for_target(relu, bounded).clone_members == 3  # the clipped join needs no tanh
    bounded_join = PretrainSettings(clone=CloneSettings(join="bounded"))
    assert bounded_join.for_target(relu, bounded).clone_members == 1
    assert bounded_join.for_target(ppo, bounded).clone_members == 3
    # Given explicitly, several clones the target cannot join are an error, not one clone.
    two = PretrainSettings(clone=CloneSettings(members=2))
    with pytest.raises(DgacError, match=r"^clone.members 2 joins clones into one policy, and sac's actor is not a "
                                        r"Gaussian actor-critic policy \(PPO, A2C, TRPO\); use clone.members 1$"):
        two.for_target(sac, bounded)
    with pytest.raises(DgacError, match=r"and the action space has no finite bounds"):
        two.for_target(ppo, unbounded)
    with pytest.raises(DgacError, match=r"^clone.members 2 joins clones into one policy, and sac's actor"):
        two.check_target(sac)
    settings.check_target(sac)  # unresolved: one clone there
    one = PretrainSettings(clone=CloneSettings(members=1))
    assert one.for_target(sac, unbounded) == one
    paper = PretrainSettings(method="paper")
    assert paper.for_target(ppo, bounded) == paper and paper.clone_members == 1
