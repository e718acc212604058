"""One run of the grid: resume after a kill, anchored starts, one writer per run directory."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from subprocess import Popen

import pytest

from dgac.errors import DgacError
from dgac.experiments.bench.execution import run_one
from dgac.experiments.bench.grid import plan
from dgac.experiments.bench.results import read_result, training_episodes
from tests.conftest import release
from tests.experiments.bench.conftest import make_settings


def test_a_killed_run_resumes_to_the_uninterrupted_result(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from dgac.experiments.runs import training

    settings = make_settings(steps=4096, eval_every=2048)
    (whole_spec,) = plan(settings, results_dir=tmp_path / "whole-res", runs_dir=tmp_path / "whole-runs")
    whole = run_one(whole_spec)
    (spec,) = plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    original = training.EvaluationCallback._on_step

    def killed_at_2500(self: training.EvaluationCallback) -> bool:
        if self.num_timesteps == 2500:
            raise KeyboardInterrupt  # a kill 452 steps after the 2,048-step checkpoint
        return original(self)

    monkeypatch.setattr(training.EvaluationCallback, "_on_step", killed_at_2500)
    with pytest.raises(KeyboardInterrupt):
        run_one(spec)
    run_dir = Path(spec.run_dir)
    assert [int(r["timesteps"]) for r in training.read_progress(run_dir / "progress.csv")] == [0, 2048]
    assert read_result(spec.result_path) is None
    monkeypatch.setattr(training.EvaluationCallback, "_on_step", original)

    result = run_one(spec)
    assert result["env_steps"] == 4096
    assert result["eval"] == whole["eval"] | {"wall_time_s": result["eval"]["wall_time_s"]}
    # Pendulum's episodes last 200 steps: each of the final trajectory's is counted once.
    episodes = result["train_episodes"]
    assert episodes["end_step"] == list(range(200, 4001, 200))
    assert episodes["return"] == whole["train_episodes"]["return"]
    assert training_episodes(run_dir) == episodes
    assert read_result(spec.result_path) == json.loads(json.dumps(result))


def test_an_anchored_td3_grid_runs_from_its_pretrained_starts_only(tmp_path: Path, demos_root: Path) -> None:
    import torch

    from dgac.algorithms.model_files import load_model

    anchored = "sb3:actor_anchor_alpha=0.5,learning_starts=50"
    with pytest.raises(DgacError, match=r"anchors the actor to a pre-trained start, which scratch runs lack; run --methods bc dgac"):
        make_settings(algos=("td3",), methods=("scratch", "bc"), preset=anchored)
    settings = make_settings(algos=("td3",), methods=("bc",), preset=anchored, steps=200, eval_every=100,
                         demos_root=str(demos_root))
    (spec,) = plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    assert spec.config["hyperparams"]["actor_anchor_alpha"] == 0.5
    run_one(spec)
    # The cloned actor is the start, and so the anchor; the pre-trained model itself is a plain TD3's.
    # dgac's loader: plain TD3.load reads the start with its normaliser folded in, and the final model without the anchor.
    start = load_model(Path(spec.run_dir) / "init.zip").policy
    final = load_model(Path(spec.run_dir) / "model.zip").policy
    assert not hasattr(start, "actor_prior")
    for key, value in start.actor.state_dict().items():
        torch.testing.assert_close(final.actor_prior.state_dict()[key], value, rtol=0, atol=0)


def test_a_run_another_process_holds_is_refused_untouched(tmp_path: Path, lock_holder: Callable[[Path], Popen[str]]) -> None:
    (spec,) = plan(make_settings(), results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    holder = lock_holder(Path(spec.run_dir))
    with pytest.raises(DgacError, match=rf"is in use by pid {holder.pid} \("):
        run_one(spec)
    # Nothing written into the holder's directory: no error.log, no training files.
    assert sorted(p.name for p in Path(spec.run_dir).iterdir()) == [".lock", ".lock.holder"]
    assert release(holder) == 0


def test_a_cloned_dgac_run_records_what_its_clone_learner_chose(tmp_path: Path, demos_root: Path) -> None:
    from dataclasses import replace

    from dgac.pretraining import CloneSettings
    from tests.experiments.bench.conftest import TINY_PRETRAIN

    cloned = replace(
        TINY_PRETRAIN,
        method="teach",
        actor=replace(TINY_PRETRAIN.actor, epochs=None),
        clone=CloneSettings(max_steps=4, min_steps=0, exploration_std="holdout"),
    )
    settings = make_settings(methods=("dgac",), pretrain=cloned, steps=256, demos_root=str(demos_root))
    (spec,) = plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    result = run_one(spec)
    clone = result["pretrain"]["clone"]
    # The held-out fit ran its whole budget of 4 Adam steps and chose one of its passes.
    assert clone["chosen"] and clone["choice_steps"] >= 4 and 1 <= clone["epochs"] <= clone["choice_steps"]
    # Pendulum has one action dimension: one held-out error, and the std set from it.
    assert len(clone["holdout_rms"]) == 1 and len(clone["exploration_std"]) == 1
    # Between the floor (0.05 of half Pendulum's range of 4) and the sb3 preset's std of 1.
    assert clone["exploration_std"][0] == min(max(clone["holdout_rms"][0], 0.1), 1.0)
