"""Pre-training settings say how to pre-train; the target (algorithm, preset, seed) is pretrain()'s argument."""

from __future__ import annotations

import dataclasses
import inspect

import pytest

from dgac.algorithms import get_preset
from dgac.errors import DgacError
from dgac.pretraining import ActorPretrainSettings, PretrainSettings, pretrain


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
