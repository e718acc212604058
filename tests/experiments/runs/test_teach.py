"""teach: one writer per run directory, and a pre-trained model reused only with its own settings and data."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from subprocess import Popen

import pytest

from dgac.data import Demonstrations, save_demonstrations
from dgac.errors import DgacError
from dgac.experiments.runs.teach import (
    PRETRAINED,
    PRETRAINED_RECORD,
    TeachSettings,
    check_pretrained,
    load_for_env,
    pretrain_record,
    teach,
)
from dgac.experiments.runs.training import TrainSettings
from dgac.pretraining import ActorPretrainSettings, CriticPretrainSettings, PretrainSettings
from tests.conftest import release

SETTINGS = TeachSettings(
    pretrain=PretrainSettings(
        actor=ActorPretrainSettings(epochs=1, steps_per_epoch=256, n_envs=2),
        critic=CriticPretrainSettings(epochs=1, steps_per_epoch=256, iterations=2),
    ),
    train=TrainSettings(env_id="Pendulum-v1", steps=256, eval_every=256, eval_episodes=1, preset="sb3"),
)


@pytest.fixture
def demos(tmp_path: Path, pendulum_demos: Demonstrations) -> Path:
    return save_demonstrations(pendulum_demos, tmp_path / "demos")


def test_a_teach_directory_has_one_writer(tmp_path: Path, demos: Path, lock_holder: Callable[[Path], Popen[str]]) -> None:
    holder = lock_holder(tmp_path / "run")
    with pytest.raises(DgacError, match=rf"run is in use by pid {holder.pid} \(.*\); wait for it to finish or use another --out$"):
        teach(demos, SETTINGS, tmp_path / "run")
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == [".lock", ".lock.holder"]
    assert release(holder) == 0


def test_a_pretrained_model_is_reused_only_with_its_settings_and_dataset(
    tmp_path: Path, demos: Path, pendulum_demos: Demonstrations
) -> None:
    out = tmp_path / "run"
    first = teach(demos, SETTINGS, out).train.progress
    record = json.loads((out / PRETRAINED_RECORD).read_text())
    assert record["settings"]["actor"]["epochs"] == 1 and record["settings"]["preset"] == "sb3"
    assert len(record["demos_sha256"]) == 64
    # Each phase's cost: the clone learner steps no E_pi; the critic regressed 1 epoch of 256 frames.
    assert record["cost"]["actor"]["steps"] == 0 and record["cost"]["critic"]["steps"] == 256
    assert record["cost"]["actor"]["wall_s"] > 0 and record["cost"]["critic"]["wall_s"] > 0  # measured, not left at 0
    # What the clone learner did: three clones joined (the default, resolved and recorded), each the given
    # epoch (one pass of 3 steps over 600 frames); member 0's held-out fit of as many passes (2 steps over the
    # 400 frames of the 2 episodes not held out) only sets the exploration std (the default, ``holdout``).
    assert record["settings"]["clone"]["members"] == 3 and record["clone"]["member_epochs"] == [1, 1, 1]
    assert record["clone"]["epochs"] == 1 and not record["clone"]["chosen"] and record["clone"]["steps"] == 9
    assert record["clone"]["choice_steps"] == 2 and len(record["clone"]["exploration_std"]) == 1
    assert "train_losses" not in record["clone"] and "holdout_losses" not in record["clone"]
    summary = json.loads((out / "teach_summary.json").read_text())
    assert summary["pretrain_cost"] == record["cost"]
    model_bytes = (out / PRETRAINED).read_bytes()
    # The same settings and data: the finished run is simply returned.
    assert teach(demos, SETTINGS, out).train.progress == first

    more_epochs = replace(SETTINGS, pretrain=replace(SETTINGS.pretrain, actor=replace(SETTINGS.pretrain.actor, epochs=2)))
    with pytest.raises(DgacError, match=r"pretrained.zip was pre-trained with other settings: actor.epochs=1 \(now 2\); "
                       r"use another --out directory, or delete it to start over$"):
        teach(demos, more_epochs, out)
    other_seed = replace(SETTINGS, train=replace(SETTINGS.train, seed=3))
    with pytest.raises(DgacError, match=r"other settings: seed=0 \(now 3\)"):
        teach(demos, other_seed, out)

    # The same files read from elsewhere are the same data; other episodes are not.
    copy = Path(shutil.copytree(demos, tmp_path / "copy"))
    assert teach(copy, SETTINGS, out).train.progress == first
    fewer = Demonstrations(
        episodes=pendulum_demos.episodes[:2],
        observation_space=pendulum_demos.observation_space,
        action_space=pendulum_demos.action_space,
        env_id=pendulum_demos.env_id,
    )
    save_demonstrations(fewer, demos)
    with pytest.raises(DgacError, match=r"other settings: another dataset \(sha256 [0-9a-f]{12}\.\.\., now [0-9a-f]{12}\.\.\.\)"):
        teach(demos, SETTINGS, out)
    assert (out / PRETRAINED).read_bytes() == model_bytes  # refused, not redone


def test_the_record_names_the_target_beside_the_pretraining_settings(demos: Path) -> None:
    """As ``pretrained.json`` files hold it: env, algorithm, preset and seed beside the pre-training settings."""
    train = TrainSettings(env_id="Pendulum-v1", algo="sac", seed=4)
    record = pretrain_record(SETTINGS.pretrain, train, demos, load_for_env(demos, "Pendulum-v1"))
    settings = record["settings"]
    assert (settings["env_id"], settings["algo"], settings["preset"], settings["seed"]) == ("Pendulum-v1", "sac", "sb3", 4)
    assert set(settings) == {"env_id", "algo", "preset", "seed", *json.loads(json.dumps(asdict(SETTINGS.pretrain)))}
    assert set(record) == {"settings", "demos_sha256", "demos"}


def test_a_record_that_kept_the_off_policy_width_apart_is_accepted(tmp_path: Path, demos: Path) -> None:
    """``pretrained.json`` files record SAC's and TD3's kernel width as ``off_policy_sigma`` (None: 0.5)."""
    record = pretrain_record(
        SETTINGS.pretrain, TrainSettings(env_id="Pendulum-v1", algo="sac"), demos, load_for_env(demos, "Pendulum-v1")
    )
    assert record["settings"]["actor"]["sigma"] == 0.5
    old = json.loads(json.dumps(record))
    old["settings"]["actor"].update(sigma=0.2, off_policy_sigma=None)
    (tmp_path / PRETRAINED_RECORD).write_text(json.dumps(old))
    check_pretrained(tmp_path, record)
    old["settings"]["actor"].update(off_policy_sigma=0.3)
    (tmp_path / PRETRAINED_RECORD).write_text(json.dumps(old))
    with pytest.raises(DgacError, match=r"pre-trained with other settings: actor.sigma=0.3 \(now 0.5\); use another --out"):
        check_pretrained(tmp_path, record)


def test_a_pretrained_model_without_its_record_is_refused(tmp_path: Path, demos: Path) -> None:
    out = tmp_path / "run"
    teach(demos, SETTINGS, out)
    (out / PRETRAINED_RECORD).unlink()
    with pytest.raises(DgacError, match=r"pretrained.zip has no record of what it was pre-trained with \(pretrained.json\)"):
        teach(demos, SETTINGS, out)


def test_a_training_run_without_its_pretrained_model_is_refused(tmp_path: Path, demos: Path) -> None:
    out = tmp_path / "run"
    teach(demos, SETTINGS, out)
    (out / PRETRAINED).unlink()
    with pytest.raises(DgacError, match=r"holds a training run but not the pretrained.zip it started from"):
        teach(demos, SETTINGS, out)
