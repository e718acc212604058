"""Result files: a finished run is recognised by its config (also one recorded before a setting existed), another's refused."""

from __future__ import annotations

import json
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest

from dgac.errors import DgacError
from dgac.experiments.bench import results
from dgac.experiments.bench.dispatch import run_bench
from dgac.experiments.bench.execution import run_one
from dgac.experiments.bench.grid import plan
from dgac.pretraining import PretrainSettings
from dgac.pretraining.bc import BCSettings
from tests.experiments.bench.conftest import TINY_PRETRAIN, make_settings


def test_finished_runs_are_skipped_and_others_settings_refused(tmp_path: Path) -> None:
    (spec,) = plan(make_settings(), results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    assert not results.is_finished(spec)
    results.write_result(spec.result_path, {"schema": results.RESULT_SCHEMA, "config": spec.config, "marker": 1})
    assert results.is_finished(spec)
    # run_one returns the recorded result without touching the run directory.
    assert run_one(spec)["marker"] == 1 and not Path(spec.run_dir).exists()
    outcome = run_bench(make_settings(), results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    assert outcome.skipped == ["Pendulum-v1/ppo-scratch-seed0"] and not outcome.completed
    (other,) = plan(make_settings(steps=1024), results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    with pytest.raises(DgacError, match=r"records a run with other settings \(train.steps=512 \(now 1024\)\)"):
        results.is_finished(other)


def test_a_dataset_read_from_elsewhere_is_the_same_run_but_other_data_is_not(tmp_path: Path, demos_root: Path) -> None:
    (spec,) = plan(make_settings(methods=("bc",), demos_root=str(demos_root)), results_dir=tmp_path, runs_dir=tmp_path)
    moved = {**spec.config, "demos": {**spec.config["demos"], "path": "/elsewhere/Pendulum-v1/dataset"}}
    results.write_result(spec.result_path, {"schema": results.RESULT_SCHEMA, "config": moved})
    assert results.is_finished(spec)
    other = {**spec.config, "demos": {**spec.config["demos"], "sha256": "0"}}
    results.write_result(spec.result_path, {"schema": results.RESULT_SCHEMA, "config": other})
    with pytest.raises(DgacError, match=r"demos.sha256='0'"):
        results.is_finished(spec)


def test_a_result_recorded_before_an_unset_setting_existed_is_the_same_run(tmp_path: Path, demos_root: Path) -> None:
    (spec,) = plan(make_settings(methods=("dgac",), demos_root=str(demos_root)), results_dir=tmp_path, runs_dir=tmp_path)
    assert spec.config["pretrain"]["actor"]["learner"] is None
    older = json.loads(json.dumps(spec.config))
    del older["pretrain"]["actor"]["learner"]
    results.write_result(spec.result_path, {"schema": results.RESULT_SCHEMA, "config": older})
    assert results.is_finished(spec)
    # A setting that was given is part of the run.
    given = replace(TINY_PRETRAIN, actor=replace(TINY_PRETRAIN.actor, learner="ppo"))
    settings = make_settings(methods=("dgac",), demos_root=str(demos_root), pretrain=given)
    (ppo_learner,) = plan(settings, results_dir=tmp_path, runs_dir=tmp_path)
    with pytest.raises(DgacError, match=r"pretrain.actor.learner=None \(now 'ppo'\)"):
        results.is_finished(ppo_learner)


def test_a_result_recorded_before_pretraining_had_methods_is_the_papers(tmp_path: Path, demos_root: Path) -> None:
    (spec,) = plan(make_settings(methods=("dgac",), demos_root=str(demos_root)), results_dir=tmp_path, runs_dir=tmp_path)
    assert spec.config["pretrain"]["method"] == "paper"
    older = json.loads(json.dumps(spec.config))
    del older["pretrain"]["method"]
    results.write_result(spec.result_path, {"schema": results.RESULT_SCHEMA, "config": older})
    assert results.is_finished(spec)
    # The teach method (the default) is another run, named without K_pi: its clone learner chooses its epochs.
    teach = PretrainSettings(critic=TINY_PRETRAIN.critic)
    (taught,) = plan(make_settings(methods=("dgac",), demos_root=str(demos_root), pretrain=teach), results_dir=tmp_path,
                     runs_dir=tmp_path)
    assert taught.name == "ppo-dgac-seed0" and taught.pretrain.actor.epochs is None  # type: ignore[union-attr]
    assert taught.config["pretrain"]["actor"]["learner"] == "clone"
    with pytest.raises(DgacError, match=r"pretrain.method='paper' \(now 'teach'\)"):
        results.is_finished(replace(taught, result_path=spec.result_path))


@pytest.mark.parametrize("method", ["dgac", "paper"])
def test_a_result_whose_pretraining_settings_named_the_target_is_the_same_run(
    tmp_path: Path, demos_root: Path, method: str
) -> None:
    """Committed configs hold ``pretrain.algo``, ``.preset`` and ``.seed``: the run's own ``algo``, preset and seed."""
    settings = make_settings(methods=(method,), algos=("sac",), preset=None, demos_root=str(demos_root), seeds=(2,))
    (spec,) = plan(settings, results_dir=tmp_path, runs_dir=tmp_path)
    assert not {"algo", "preset", "seed"} & set(spec.config["pretrain"])
    recorded = json.loads(json.dumps(spec.config))
    recorded["pretrain"].update(algo="sac", preset="sb3", seed=2)
    assert results._identity(recorded) == results._identity(spec.config)
    assert results._identity(recorded)["pretrain"] == results._identity(spec.config)["pretrain"]
    results.write_result(spec.result_path, {"schema": results.RESULT_SCHEMA, "config": recorded})
    assert results.is_finished(spec)
    # The run's own algorithm, preset and seed still count.
    (other,) = plan(replace(settings, seeds=(3,)), results_dir=tmp_path, runs_dir=tmp_path)
    with pytest.raises(DgacError, match=r"records a run with other settings \(seed=2 \(now 3\), train.seed=2 \(now 3\)\)"):
        results.is_finished(replace(other, result_path=spec.result_path))


@pytest.mark.parametrize(("algo", "off_policy_sigma", "sigma"), [("sac", None, 0.5), ("td3", 0.35, 0.35), ("ppo", None, 0.2)])
def test_a_result_that_kept_the_off_policy_width_apart_is_the_same_run(
    tmp_path: Path, demos_root: Path, algo: str, off_policy_sigma: float | None, sigma: float
) -> None:
    """Committed configs record ``actor.sigma`` 0.2 and SAC's and TD3's width as ``off_policy_sigma`` (None: 0.5)."""
    pretrain = replace(TINY_PRETRAIN, actor=replace(TINY_PRETRAIN.actor, sigma=None if off_policy_sigma is None else sigma))
    settings = make_settings(methods=("dgac",), algos=(algo,), preset=None, demos_root=str(demos_root), pretrain=pretrain)
    (spec,) = plan(settings, results_dir=tmp_path, runs_dir=tmp_path)
    assert spec.config["pretrain"]["actor"]["sigma"] == sigma and "off_policy_sigma" not in spec.config["pretrain"]["actor"]
    recorded = json.loads(json.dumps(spec.config))
    recorded["pretrain"]["actor"].update(sigma=0.2, off_policy_sigma=off_policy_sigma)
    assert results._identity(recorded) == results._identity(spec.config)
    # Another width is another run.
    recorded["pretrain"]["actor"].update(sigma=0.3 if algo == "ppo" else 0.2, off_policy_sigma=0.3)
    assert results._identity(recorded)["pretrain"]["actor"]["sigma"] == 0.3 != sigma


def test_a_bc_run_recorded_before_careful_bc_is_the_same_run_only_with_its_old_settings(
    tmp_path: Path, demos_root: Path
) -> None:
    old = BCSettings(epochs=100, normalize_observations=False)
    (spec,) = plan(make_settings(methods=("bc",), demos_root=str(demos_root), bc=old), results_dir=tmp_path, runs_dir=tmp_path)
    recorded = json.loads(json.dumps(spec.config))
    recorded["bc"] = {"epochs": 100, "batch_size": 256, "learning_rate": 1e-3}  # as the committed grids hold it
    results.write_result(spec.result_path, {"schema": results.RESULT_SCHEMA, "config": recorded})
    assert results.is_finished(spec)
    (careful,) = plan(make_settings(methods=("bc",), demos_root=str(demos_root), bc=BCSettings()), results_dir=tmp_path,
                      runs_dir=tmp_path)
    assert careful.config["bc"]["steps"] == 10_000 and careful.config["bc"]["normalize_observations"] is True
    with pytest.raises(DgacError, match=r"bc.normalize_observations=False \(now True\)"):
        results.is_finished(careful)


def test_git_state_names_the_running_checkouts_commit() -> None:
    state = results.git_state()
    src = Path(results.__file__).resolve().parents[2]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=src, capture_output=True, text=True)
    if head.returncode != 0:
        assert state is None
    else:
        assert state is not None and state["commit"] == head.stdout.strip()
        assert all(isinstance(path, str) for path in state["modified"])


def test_a_result_names_the_code_its_run_started_with_and_any_it_was_resumed_under(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first, second = {"commit": "a" * 40, "modified": []}, {"commit": "b" * 40, "modified": ["src/x.py"]}
    monkeypatch.setattr(results, "git_state", lambda: first)
    results.record_code_state(tmp_path)
    results.record_code_state(tmp_path)  # resumed under the same code
    assert results._code_states(tmp_path) == {"git": first}
    monkeypatch.setattr(results, "git_state", lambda: second)  # the checkout moved on
    results.record_code_state(tmp_path)
    results.record_code_state(tmp_path)
    assert results._code_states(tmp_path) == {"git": first, "git_resumed": [second]}
    (tmp_path / results.CODE_FILE).write_text("{not json")
    assert results._code_states(tmp_path) == {"git": second}  # unreadable: the version checked out now
