"""The CLI options are generated from the settings dataclasses."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from dgac.cli.settings_args import DataclassArguments, field_docs
from dgac.experiments.runs.training import TrainSettings
from dgac.pretraining import ActorPretrainSettings, PretrainSettings
from dgac.pretraining.bc import BCSettings


def test_field_docs_are_the_attribute_docstrings() -> None:
    docs = field_docs(ActorPretrainSettings)
    assert docs["epochs"].startswith("K_pi: iterations on E_pi, or the clone learner's passes over the demonstrations")
    assert set(docs) == {
        "epochs", "steps_per_epoch", "n_envs", "initial_std", "similarity", "sigma", "reward_transform", "gamma", "learner", "target_kl", "value_loop",
        "off_policy_steps", "off_policy_gradient_steps", "off_policy_ent_coef",
    }


def test_nested_settings_round_trip() -> None:
    parser = argparse.ArgumentParser()
    spec = DataclassArguments(PretrainSettings)
    spec.add_to(parser)
    built = spec.build(parser.parse_args(["--actor-epochs", "7", "--critic-order", "sequential",
                                          "--normalize-observations", "--clone-max-steps", "40"]))
    assert built.actor.epochs == 7 and built.critic.order == "sequential"
    assert built.normalize_observations is True and built.clone.max_steps == 40
    assert built.actor.sigma == ActorPretrainSettings().sigma


def test_defaults_build_the_default_settings() -> None:
    parser = argparse.ArgumentParser()
    spec = DataclassArguments(PretrainSettings)
    spec.add_to(parser)
    assert spec.build(parser.parse_args([])) == PretrainSettings()


def test_required_and_renamed_fields() -> None:
    parser = argparse.ArgumentParser()
    spec = DataclassArguments(TrainSettings, renames={"env_id": "env"})
    spec.add_to(parser)
    with pytest.raises(SystemExit):
        parser.parse_args([])
    assert spec.build(parser.parse_args(["--env", "Hopper-v5"])).env_id == "Hopper-v5"


def test_an_optional_block_left_at_its_defaults_stays_none() -> None:
    parser = argparse.ArgumentParser()
    spec = DataclassArguments(PretrainSettings)
    spec.add_to(parser)
    assert spec.build(parser.parse_args([])).bc is None
    assert spec.build(parser.parse_args(["--bc-steps", "10000"])).bc is None
    assert spec.build(parser.parse_args(["--bc-epochs", "7"])).bc == BCSettings(epochs=7)


@dataclasses.dataclass(frozen=True, kw_only=True)
class _Documented:
    """Settings whose docstrings have a reference line and notes."""

    width: float = 0.5
    """Kernel width.

    Notes for readers of the code: why 0.5, measured where."""
    seeds: tuple[int, ...] = (0, 1, 2)
    """Seeds."""


def test_help_is_the_first_paragraph_and_tuples_show_as_typed() -> None:
    assert field_docs(_Documented) == {"width": "Kernel width.", "seeds": "Seeds."}
    parser = argparse.ArgumentParser()
    DataclassArguments(_Documented).add_to(parser)
    text = " ".join(parser.format_help().split())
    assert "--width WIDTH Kernel width. (default: 0.5)" in text
    assert "Seeds. (default: 0 1 2)" in text
    assert "Notes for readers" not in text


@dataclasses.dataclass(frozen=True)
class _Unset:
    level: float | None = None
    """Level; None: the preset's."""
    other: int | None = None
    """Other."""


def test_an_unset_default_the_help_explains_is_not_shown_as_none() -> None:
    parser = argparse.ArgumentParser()
    DataclassArguments(_Unset).add_to(parser)
    text = " ".join(parser.format_help().split())
    assert "--level LEVEL Level; None: the preset's. --other" in text
    assert "--other OTHER Other. (default: None)" in text
