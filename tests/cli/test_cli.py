"""The command line end to end (record, pretrain, train, teach, evaluate) on a tiny budget."""

from __future__ import annotations

import csv
from pathlib import Path

import gymnasium as gym
import pytest
from stable_baselines3 import PPO

from dgac.cli.main import main
from dgac.data import load_demonstrations

TINY_PRETRAIN = [
    "--actor-epochs", "1", "--actor-steps-per-epoch", "256", "--actor-n-envs", "2",
    "--critic-epochs", "1", "--critic-steps-per-epoch", "256", "--critic-iterations", "2",
]
TINY_TRAIN = ["--steps", "512", "--eval-every", "256", "--eval-episodes", "1", "--preset", "sb3"]


@pytest.fixture(scope="module")
def expert(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("expert") / "expert.zip"
    PPO("MlpPolicy", gym.make("Pendulum-v1"), seed=0, n_steps=256).save(path)
    return path


def test_record_pretrain_train_evaluate(tmp_path: Path, expert: Path, capsys: pytest.CaptureFixture[str]) -> None:
    demos = tmp_path / "demos"
    assert main(["record", "--expert", str(expert), "--env", "Pendulum-v1", "--episodes", "2", "--out", str(demos)]) == 0
    loaded = load_demonstrations(demos)
    assert loaded.num_episodes == 2 and loaded.num_transitions == 400
    assert "expert_mean_return" in loaded.metadata

    model = tmp_path / "pre.zip"
    args = ["pretrain", "--demos", str(demos), "--env", "Pendulum-v1", "--preset", "sb3", "--out", str(model)]
    assert main([*args, *TINY_PRETRAIN]) == 0
    assert model.exists()

    run = tmp_path / "run"
    assert main(["train", "--env", "Pendulum-v1", "--init", str(model), "--out", str(run), *TINY_TRAIN]) == 0
    with (run / "progress.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["timesteps"]) for r in rows][:3] == [0, 256, 512]

    assert main(["evaluate", str(run / "model.zip"), "--env", "Pendulum-v1", "--episodes", "2"]) == 0
    assert "Pendulum-v1: return" in capsys.readouterr().out


def test_teach_prints_both_initial_returns(tmp_path: Path, expert: Path, capsys: pytest.CaptureFixture[str]) -> None:
    demos = tmp_path / "demos"
    main(["record", "--expert", str(expert), "--env", "Pendulum-v1", "--episodes", "1", "--out", str(demos)])
    out = tmp_path / "teach"
    argv = ["teach", "--demos", str(demos), "--env", "Pendulum-v1", "--out", str(out), *TINY_TRAIN, *TINY_PRETRAIN]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "dgac pre-trained" in text and "ppo from scratch" in text
    assert (out / "pretrained.zip").exists() and (out / "model.zip").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evaluate", "missing.zip", "--env", "Pendulum-v1"], "dgac: error: no model file at missing.zip"),
        (["train", "--env", "NoSuchEnv-v0", "--out", "x"], "dgac: error: cannot make environment 'NoSuchEnv-v0'"),
        (["pretrain", "--demos", "nowhere", "--env", "Pendulum-v1", "--out", "m.zip"], "dgac: error: no Minari dataset at 'nowhere'"),
        (["train", "--env", "Pendulum-v1", "--out", "x", "--steps", "-5"], "dgac: error: steps must be positive, got -5"),
    ],
)
def test_user_errors_are_one_line(
    argv: list[str], message: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(message)
    assert err.count("\n") == 1 and "Traceback" not in err


def test_demos_for_another_env_are_refused(tmp_path: Path, expert: Path, capsys: pytest.CaptureFixture[str]) -> None:
    demos = tmp_path / "demos"
    main(["record", "--expert", str(expert), "--env", "Pendulum-v1", "--episodes", "1", "--out", str(demos)])
    capsys.readouterr()
    assert main(["pretrain", "--demos", str(demos), "--env", "Hopper-v5", "--out", str(tmp_path / "m.zip")]) == 2
    assert "does not match Hopper-v5's (11,)" in capsys.readouterr().err
