"""A model zip carrying a pickle payload: refused with one line by every command that loads one, loaded on opt-in."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest

from dgac.algorithms import get_adapter, get_preset
from dgac.cli.main import main
from tests.algorithms.test_model_files import plant_payload

PRESET = "sb3:n_steps=64,batch_size=64"
TRAIN = ["--env", "Pendulum-v1", "--algo", "ppo", "--preset", PRESET, "--steps", "64", "--eval-every", "64",
         "--eval-episodes", "1"]


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("model") / "model.zip"
    hyperparams = get_preset(PRESET, "ppo")
    get_adapter("ppo").build(gym.make("Pendulum-v1"), hyperparams, hyperparams.policy_kwargs(), seed=0).save(path)
    return path


def _commands(zip_path: Path, tmp_path: Path) -> dict[str, list[str]]:
    return {
        "evaluate": ["evaluate", str(zip_path), "--env", "Pendulum-v1", "--episodes", "1"],
        "train --init": ["train", *TRAIN, "--init", str(zip_path), "--out", str(tmp_path / "run")],
        "record --expert": ["record", "--expert", str(zip_path), "--env", "Pendulum-v1", "--episodes", "1",
                            "--out", str(tmp_path / "demos")],
    }


@pytest.mark.parametrize("command", ["evaluate", "train --init", "record --expert"])
def test_a_payload_does_not_run_and_the_error_is_one_line_naming_the_opt_in(
    command: str, model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    marker = tmp_path / "payload-ran"
    argv = _commands(plant_payload(model, tmp_path / "evil.zip", marker), tmp_path)[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("dgac: error: ")
    assert "stores 'note' as pickled Python" in err and "pass --trust-model-file" in err
    assert not marker.exists()
    assert not (tmp_path / "run").exists() and not (tmp_path / "demos").exists()


def test_a_payload_does_not_run_even_where_the_model_does_not_fit_the_env(
    model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    marker = tmp_path / "payload-ran"
    evil = plant_payload(model, tmp_path / "evil.zip", marker)
    assert main(["evaluate", str(evil), "--env", "CartPole-v1", "--episodes", "1"]) == 2
    assert "the environment has Box" in capsys.readouterr().err
    assert not marker.exists()


@pytest.mark.parametrize("command", ["evaluate", "train --init", "record --expert"])
def test_trust_model_file_loads_it_with_sb3s_loader(command: str, model: Path, tmp_path: Path) -> None:
    marker = tmp_path / "payload-ran"  # the benign payload only creates this file
    argv = _commands(plant_payload(model, tmp_path / "benign.zip", marker), tmp_path)[command]
    assert main([*argv, "--trust-model-file"]) == 0
    assert marker.exists()


@pytest.mark.parametrize("command", ["evaluate", "train --init", "record --expert"])
@pytest.mark.parametrize("damage", ["truncated", "not-a-model"])
def test_a_broken_or_foreign_zip_gets_one_line(
    command: str, damage: str, model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import zipfile

    bad = tmp_path / "bad.zip"
    if damage == "truncated":
        bad.write_bytes(model.read_bytes()[: model.stat().st_size // 3])
    else:
        with zipfile.ZipFile(bad, "w") as archive:
            archive.writestr("readme.txt", "not a model")
    assert main(_commands(bad, tmp_path)[command]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"dgac: error: {bad} ")
    assert "Traceback" not in err and "NoneType" not in err
