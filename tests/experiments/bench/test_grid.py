"""The benchmark grid's plan: run names and order, settings, configs, datasets checked before anything runs."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from dgac.errors import DgacError
from dgac.experiments.bench.execution import run_one
from dgac.experiments.bench.grid import plan
from dgac.pretraining import PretrainSettings
from dgac.pretraining.bc import BCSettings
from tests.experiments.bench.conftest import TINY_PRETRAIN, make_settings


def test_the_papers_method_pretrains_with_algorithm_1_whatever_the_grids_pretraining(
    tmp_path: Path, demos_root: Path
) -> None:
    settings = make_settings(methods=("dgac", "paper"), demos_root=str(demos_root), anchors=("critic-first",),
                             pretrain=PretrainSettings())
    dgac, paper = plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    assert (dgac.name, paper.name) == ("ppo-dgac-seed0", "ppo-paper-ep50-seed0")
    assert dgac.pretrain.method == "teach" and dgac.pretrain.actor.learner == "clone"  # type: ignore[union-attr]
    assert paper.pretrain.method == "paper" and paper.pretrain.actor.learner is None  # type: ignore[union-attr]
    assert paper.pretrain.actor.epochs == 50 and paper.pretrain.normalize_observations is False  # type: ignore[union-attr]
    # Anchors belong to the dgac method's fine-tuning only.
    assert dgac.train.anchors == ("critic-first",) and paper.train.anchors == ()
    assert paper.config["pretrain"]["method"] == "paper" and "demos" in paper.config


def test_plan_names_every_run_once_in_a_fixed_order(tmp_path: Path, demos_root: Path) -> None:
    settings = make_settings(
        methods=("scratch", "bc", "dgac", "scratch"), seeds=(1, 0, 1), actor_epochs=(20, 5), demos_root=str(demos_root)
    )
    specs = plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    assert [s.name for s in specs] == [
        "ppo-scratch-seed1", "ppo-scratch-seed0", "ppo-bc-seed1", "ppo-bc-seed0",
        "ppo-dgac-ep20-seed1", "ppo-dgac-ep20-seed0", "ppo-dgac-ep5-seed1", "ppo-dgac-ep5-seed0",
    ]  # fmt: skip
    by_name = {s.name: s for s in specs}
    assert by_name["ppo-dgac-ep5-seed0"].pretrain.actor.epochs == 5  # type: ignore[union-attr]
    assert by_name["ppo-dgac-ep5-seed0"].train.seed == 0 and by_name["ppo-dgac-ep5-seed0"].train.preset == "sb3"
    assert "demos" not in by_name["ppo-scratch-seed0"].config and "bc" in by_name["ppo-bc-seed0"].config
    demos = by_name["ppo-bc-seed0"].config["demos"]
    assert demos["episodes"] == 3 and demos["transitions"] == 600 and len(demos["sha256"]) == 64
    assert by_name["ppo-bc-seed0"].result_path == str(tmp_path / "res" / "Pendulum-v1" / "ppo-bc-seed0.json")
    assert by_name["ppo-bc-seed0"].run_dir == str(tmp_path / "runs" / "Pendulum-v1" / "ppo-bc-seed0")


def test_missing_demos_is_one_line_naming_the_dataset_and_the_command(tmp_path: Path) -> None:
    with pytest.raises(DgacError) as info:
        plan(make_settings(methods=("dgac",), demos_root=str(tmp_path)), results_dir=tmp_path, runs_dir=tmp_path)
    message = str(info.value)
    assert "\n" not in message
    assert f"no demonstrations for Pendulum-v1 at {tmp_path}/Pendulum-v1/dataset" in message
    assert f"dgac package --expert-dir data/experts/Pendulum-v1 --env Pendulum-v1 --out {tmp_path}/Pendulum-v1" in message


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"methods": ("scratch", "sarsa")}, "unknown method 'sarsa'; choose from scratch, bc, dgac, paper$"),
        ({"methods": ("ppo",)}, r"unknown method 'ppo'; choose from scratch, bc, dgac, paper \(ppo is an algorithm, --algos; from scratch is the method scratch\)"),
        ({"algos": ("nope",)}, "unknown algorithm 'nope'"),
        ({"seeds": ()}, "seeds must not be empty"),
        ({"steps": 0}, "steps must be positive, got 0"),
        ({"actor_epochs": (0,)}, "actor_epochs must be positive"),
        ({"pretrain": PretrainSettings(bc=BCSettings())}, r"pretrain.bc is set; a grid's behaviour cloning \(bc runs, actor learner bc\) is bc"),
    ],
)
def test_bad_settings_are_one_line_errors(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(DgacError, match=message):
        make_settings(**kwargs)


def test_dgac_with_a_cloned_actor_is_named_by_its_learner_and_records_its_cloning(tmp_path: Path, demos_root: Path) -> None:
    cloned = replace(TINY_PRETRAIN, actor=replace(TINY_PRETRAIN.actor, learner="bc"))
    settings = make_settings(methods=("dgac", "bc"), demos_root=str(demos_root), pretrain=cloned, actor_epochs=(1, 2))
    specs = {s.name: s for s in plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")}
    assert sorted(specs) == ["ppo-bc-seed0", "ppo-dgac-bc-seed0"]
    config = specs["ppo-dgac-bc-seed0"].config
    # One behaviour cloning for the grid: the bc runs' and the cloned actor's.
    assert config["pretrain"]["bc"] == specs["ppo-bc-seed0"].config["bc"] == {
        "epochs": 2, "steps": None, "batch_size": 256, "learning_rate": 1e-3, "normalize_observations": True,
    }
    assert config["pretrain"]["actor"]["learner"] == "bc"
    # Without the bc learner the block stays unset, as in every result recorded before it existed.
    (default,) = plan(make_settings(methods=("dgac",), demos_root=str(demos_root)), results_dir=tmp_path, runs_dir=tmp_path)
    assert default.name == "ppo-dgac-ep1-seed0" and default.config["pretrain"]["bc"] is None
    # SAC and TD3 clone their squashed action the same way.
    off_policy = plan(replace(settings, algos=("sac", "td3"), preset=None), results_dir=tmp_path, runs_dir=tmp_path)
    assert sorted(s.name for s in off_policy) == ["sac-bc-seed0", "sac-dgac-bc-seed0", "td3-bc-seed0", "td3-dgac-bc-seed0"]


def test_a_grid_mixes_algorithms_each_with_its_default_preset(tmp_path: Path, demos_root: Path) -> None:
    pretrain = replace(TINY_PRETRAIN, actor=replace(TINY_PRETRAIN.actor, off_policy_steps=64, off_policy_gradient_steps=1))
    settings = make_settings(algos=("ppo", "sac"), methods=("scratch", "dgac"), preset=None, steps=200, eval_every=100,
                         demos_root=str(demos_root), pretrain=pretrain)
    specs = {s.name: s for s in plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")}
    assert sorted(specs) == ["ppo-dgac-ep1-seed0", "ppo-scratch-seed0", "sac-dgac-ep1-seed0", "sac-scratch-seed0"]
    assert specs["ppo-scratch-seed0"].config["train"]["preset"] == "paper"
    sac = specs["sac-dgac-ep1-seed0"].config
    # One source: the run's algorithm, preset and seed; the pre-training settings do not repeat them.
    assert (sac["algo"], sac["train"]["preset"], sac["seed"]) == ("sac", "sb3", 0)
    assert not {"algo", "preset", "seed"} & set(sac["pretrain"])
    result = run_one(specs["sac-dgac-ep1-seed0"])
    assert result["config"]["algo"] == "sac" and result["env_steps"] == 200
    assert result["eval"]["timesteps"] == [0, 100, 200]
