"""Expert training resumes from its checkpoint; packaging writes a faithful manifest."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from subprocess import Popen

import pytest
import torch
from sb3_contrib import ARS
from stable_baselines3 import SAC

from dgac.data import load_demonstrations
from dgac.errors import DgacError
from dgac.experiments.demos.packaging import package_demos, package_teacher_demos, sha256
from dgac.experiments.runs import experts
from dgac.experiments.runs.experts import ExpertSettings, train_expert
from tests.conftest import release

SETTINGS = ExpertSettings(
    env_id="Pendulum-v1",
    algo="sac",
    steps=300,
    seed=0,
    checkpoint_every=100,
    hyperparams={"learning_starts": 50, "batch_size": 32, "buffer_size": 1000},
)


def test_expert_resumes_from_last_checkpoint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "expert"
    real = experts.save_checkpoint
    saved: list[int] = []

    def save_then_stop(model, out_dir, settings):
        real(model, out_dir, settings)
        saved.append(model.num_timesteps)
        if model.num_timesteps == 200:
            raise KeyboardInterrupt

    monkeypatch.setattr(experts, "save_checkpoint", save_then_stop)
    with pytest.raises(KeyboardInterrupt):
        train_expert(SETTINGS, out)
    assert saved == [100, 200]
    assert json.loads((out / experts.STATE).read_text())["num_timesteps"] == 200
    monkeypatch.setattr(experts, "save_checkpoint", real)
    path = train_expert(SETTINGS, out)
    model = SAC.load(path)
    assert model.num_timesteps == 300
    assert (out / experts.REPLAY_BUFFER).exists()


def test_best_model_is_kept_across_a_resume_and_packaged_with_its_score(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "expert"
    settings = replace(SETTINGS, eval_every=100, eval_episodes=2)
    real = experts.save_checkpoint

    def stop_at_200(model, out_dir, s):
        real(model, out_dir, s)
        if model.num_timesteps == 200:
            raise KeyboardInterrupt

    monkeypatch.setattr(experts, "save_checkpoint", stop_at_200)
    with pytest.raises(KeyboardInterrupt):
        train_expert(settings, out)
    assert [h["num_timesteps"] for h in experts.read_best(out)["history"]] == [100, 200]
    monkeypatch.setattr(experts, "save_checkpoint", real)
    train_expert(settings, out)
    state = experts.read_best(out)
    history = state["history"]
    # 300 is both the last rollout start's evaluation and the final model's: evaluated once.
    assert [h["num_timesteps"] for h in history] == [100, 200, 300]
    best = max(history, key=lambda h: h["mean_return"])
    assert state["best"] == best and (state["episodes"], state["seed"]) == (2, 0)
    assert SAC.load(out / experts.BEST).num_timesteps == best["num_timesteps"]

    manifest = package_demos(expert_dir=out, env_id="Pendulum-v1", out_dir=tmp_path / "pkg", episodes=2, model="best")
    # The evaluation is the recording's: same seeds, same deterministic actions.
    assert manifest["expert_mean_return"] == pytest.approx(best["mean_return"], abs=1e-6)
    assert manifest["training_steps"] == best["num_timesteps"]
    assert manifest["selected"] == "best of 3 deterministic evaluations of 2 episodes (seeds 0..1)"
    assert sha256(tmp_path / "pkg" / "expert.zip") == sha256(out / experts.BEST)


def test_packaging_the_best_model_needs_evaluations(tmp_path: Path) -> None:
    train_expert(replace(SETTINGS, steps=60, checkpoint_every=60), tmp_path / "e")
    with pytest.raises(DgacError, match=r"no best.zip with its best.json in .*; train with 'dgac expert --eval-every N'"):
        package_demos(expert_dir=tmp_path / "e", env_id="Pendulum-v1", out_dir=tmp_path / "pkg", model="best")


def test_checkpoint_of_another_task_is_refused(tmp_path: Path) -> None:
    train_expert(SETTINGS, tmp_path / "e")
    other = ExpertSettings(env_id="MountainCarContinuous-v0", algo="sac", steps=10)
    with pytest.raises(DgacError, match=r"holds a checkpoint of sac on Pendulum-v1; use another --out directory"):
        train_expert(other, tmp_path / "e")


def test_package_writes_manifest_with_hashes(tmp_path: Path) -> None:
    expert_dir = tmp_path / "expert"
    train_expert(ExpertSettings(env_id="Pendulum-v1", algo="sac", steps=60, checkpoint_every=60,
                                hyperparams={"learning_starts": 50}), expert_dir)
    manifest = package_demos(expert_dir=expert_dir, env_id="Pendulum-v1", out_dir=tmp_path / "pkg", episodes=2,
                             commands=["dgac expert ...", "dgac package ..."], note="SAC does badly here")
    written = json.loads((tmp_path / "pkg" / "manifest.json").read_text())
    assert written == json.loads(json.dumps(manifest))
    assert written["algorithm"] == "sac" and written["training_steps"] == 60
    assert written["hyperparameters"] == {"learning_starts": 50}
    assert written["recorded_episodes"] == 2 and len(written["episode_returns"]) == 2
    assert written["note"] == "SAC does badly here"
    demos = load_demonstrations(tmp_path / "pkg" / "dataset")
    assert written["expert_mean_return"] == pytest.approx(demos.episode_returns().mean())
    assert set(written["sha256"]) == {"expert.zip", "dataset/data/main_data.hdf5", "dataset/data/metadata.json"}
    for name, digest in written["sha256"].items():
        assert sha256(tmp_path / "pkg" / name) == digest


def test_package_teacher_demos_writes_dataset_and_manifest(tmp_path: Path) -> None:
    manifest = package_teacher_demos(
        teacher="ik", env_id="dgac/InMoovReach-v0", out_dir=tmp_path / "pkg", episodes=1, commands=["dgac package ..."]
    )
    assert json.loads((tmp_path / "pkg" / "manifest.json").read_text()) == json.loads(json.dumps(manifest))
    assert manifest["teacher"] == "ik" and manifest["recorded_steps"] == 200 and manifest["commands"] == ["dgac package ..."]
    demos = load_demonstrations(tmp_path / "pkg" / "dataset")
    assert demos.metadata["teacher"] == "ik"
    assert manifest["expert_mean_return"] == pytest.approx(demos.episode_returns().mean())
    assert set(manifest["sha256"]) == {"dataset/data/main_data.hdf5", "dataset/data/metadata.json"}
    assert "note" not in manifest


def test_unknown_expert_algorithm() -> None:
    with pytest.raises(DgacError, match=r"^unknown expert algorithm 'dqn'; use one of \['ars', 'ppo', 'sac', 'td3', 'tqc'\]$"):
        ExpertSettings(env_id="Pendulum-v1", algo="dqn")


def test_ars_expert_checkpoints_between_updates_and_resumes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # ARS evaluates perturbed weights inside a rollout: checkpoints come at the start
    # of one, where the policy holds the current weights, once past each multiple.
    settings = ExpertSettings(env_id="Pendulum-v1", algo="ars", policy="LinearPolicy", steps=1000,
                              checkpoint_every=300, hyperparams={"n_delta": 1, "n_top": 1})
    out = tmp_path / "ars"
    real = experts.save_checkpoint
    saved: list[tuple[int, bool]] = []

    def save_and_check(model, out_dir, settings, *, stop: bool = False):
        current = torch.nn.utils.parameters_to_vector(model.policy.parameters())
        saved.append((model.num_timesteps, bool(torch.equal(current, model.weights))))
        real(model, out_dir, settings)
        if stop:
            raise KeyboardInterrupt

    monkeypatch.setattr(experts, "save_checkpoint", lambda m, o, s: save_and_check(m, o, s, stop=True))
    with pytest.raises(KeyboardInterrupt):
        train_expert(settings, out)
    monkeypatch.setattr(experts, "save_checkpoint", save_and_check)
    path = train_expert(settings, out)
    # Pendulum episodes are 200 steps and an ARS update evaluates 2 of them.
    assert saved == [(400, True), (800, True), (1200, True)]
    assert ARS.load(path).num_timesteps == 1200


def test_an_expert_directory_has_one_writer(tmp_path: Path, lock_holder: Callable[[Path], Popen[str]]) -> None:
    holder = lock_holder(tmp_path / "expert")
    with pytest.raises(DgacError, match=rf"expert is in use by pid {holder.pid} \(.*\); wait for it to finish or use another --out$"):
        train_expert(SETTINGS, tmp_path / "expert")
    assert sorted(p.name for p in (tmp_path / "expert").iterdir()) == [".lock", ".lock.holder"]
    assert release(holder) == 0
