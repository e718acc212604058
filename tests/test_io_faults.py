"""Faults during writes: a full disk (a small file-size limit) and a kill mid-write leave the previous file loadable."""

from __future__ import annotations

import resource
import signal
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.base_class import BaseAlgorithm

from dgac.algorithms import get_adapter, get_preset
from dgac.algorithms.model_files import load_model
from dgac.experiments.runs.training import TrainSettings, _load_checkpoint, latest_checkpoint, train
from tests.algorithms.test_algorithms import same_dgac_env

PRESET = "sb3:n_steps=64,batch_size=64"
LIMIT = 20_000
"""The file-size limit of the full-disk runs (bytes): a PPO 64x64 zip is larger, a run.json smaller."""


def _model(seed: int) -> BaseAlgorithm:
    hyperparams = get_preset(PRESET, "ppo")
    return get_adapter("ppo").build(gym.make("Pendulum-v1"), hyperparams, hyperparams.policy_kwargs(), seed=seed)


@pytest.fixture
def checkpoint(tmp_path: Path) -> tuple[Path, bytes, np.ndarray]:
    """A run directory's checkpoint written before the fault: its path, bytes and actions on fixed observations."""
    path = tmp_path / "run" / "checkpoint.zip"
    path.parent.mkdir()
    model = _model(seed=1)
    model.save(path)
    return path, path.read_bytes(), _actions(path)


def _actions(path: Path) -> np.ndarray:
    obs = np.linspace(-1, 1, 30, dtype=np.float32).reshape(10, 3)
    return load_model(path, env=gym.make("Pendulum-v1")).predict(obs, deterministic=True)[0]


def _limit_file_size() -> None:
    # As `ulimit -f`: writes past LIMIT bytes fail. SIGXFSZ is ignored so that they
    # fail with EFBIG rather than kill the process (what dgac's CLI does too).
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))


_FULL_DISK = """
import sys, warnings
warnings.filterwarnings("ignore")
from pathlib import Path
from dgac import _io
from dgac.errors import DgacError
from tests.test_io_faults import _model

for target, kind in zip(sys.argv[1::2], sys.argv[2::2]):
    target = Path(target)
    try:
        if kind == "zip":
            _io.save_zip(target, _model(seed=2).save)
        elif kind == "text":
            _io.write_text(target, "x" * 50_000)
        else:
            with _io.atomic_dir(target) as tmp:
                (tmp / "data.bin").write_bytes(bytes(50_000))
        print("written")
    except DgacError as exc:
        print(exc)
"""


def test_a_full_disk_leaves_the_previous_files_and_says_so_in_one_line(
    checkpoint: tuple[Path, bytes, np.ndarray], tmp_path: Path
) -> None:
    zip_path, before, actions = checkpoint
    text = tmp_path / "run" / "progress.csv"
    text.write_text("previous\n")
    dataset = tmp_path / "run" / "dataset"
    dataset.mkdir()
    (dataset / "data.bin").write_bytes(b"previous")
    listing = sorted(p.name for p in zip_path.parent.iterdir())
    writes = [(zip_path, "zip"), (text, "text"), (dataset, "dir")]
    done = subprocess.run(
        [sys.executable, "-c", _FULL_DISK, *(str(a) for pair in writes for a in pair)], capture_output=True,
        text=True, preexec_fn=_limit_file_size, env=same_dgac_env(), cwd=Path(__file__).parents[1], timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == [
        f"disk full or file too large writing {path}: File too large; {path.name} was left as it was: free some space "
        "(or raise the file-size limit) and run again"
        for path, _ in writes
    ]
    assert sorted(p.name for p in zip_path.parent.iterdir()) == listing  # no temporary file left behind
    assert zip_path.read_bytes() == before
    np.testing.assert_array_equal(_actions(zip_path), actions)  # the previous checkpoint loads and acts as before
    assert text.read_text() == "previous\n"
    assert [p.name for p in dataset.iterdir()] == ["data.bin"] and (dataset / "data.bin").read_bytes() == b"previous"


def test_the_cli_turns_a_full_disk_into_one_line(tmp_path: Path) -> None:
    argv = ["train", "--env", "Pendulum-v1", "--preset", PRESET, "--steps", "64", "--eval-every", "64",
            "--eval-episodes", "1", "--out", str(tmp_path / "run")]
    done = subprocess.run(
        [sys.executable, "-m", "dgac.cli.main", *argv], capture_output=True, text=True, preexec_fn=_limit_file_size,
        env={**same_dgac_env(), "PYTHONWARNINGS": "ignore"}, cwd=tmp_path, timeout=300,
    )
    assert done.returncode == 2, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("dgac: error: disk full or file too large writing ") and "File too large" in last, done.stderr
    assert "Traceback" not in done.stderr


# Kills a run while it writes its second checkpoint (with half of the model zip on disk).
_KILLED_MID_CHECKPOINT = """
import sys, time, warnings
warnings.filterwarnings("ignore")
from pathlib import Path
from dgac import _io
import torch
from tests.test_io_faults import _run_settings
from dgac.experiments.runs.training import train

torch.set_num_threads(1)  # as this test process: float sums, and so the runs, depend on the thread count

real, checkpoints = _io.save_zip, []

def save_zip(target, save):
    if Path(target).parent.parent.name == "checkpoints":
        checkpoints.append(target)
    if len(checkpoints) != 2:
        return real(target, save)

    def half(tmp):  # the second checkpoint: killed with half of its model zip written
        save(tmp)
        with open(tmp, "r+b") as handle:
            handle.truncate(tmp.stat().st_size // 2)
        print("mid-write", flush=True)
        time.sleep(600)

    return real(target, half)

_io.save_zip = save_zip
train(_run_settings(), sys.argv[1])
"""


def _run_settings() -> TrainSettings:
    return TrainSettings(env_id="Pendulum-v1", algo="ppo", preset=PRESET, steps=192, eval_every=64, eval_episodes=1)


def test_a_run_killed_while_writing_a_checkpoint_resumes_from_the_previous_one(tmp_path: Path) -> None:
    run = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED_MID_CHECKPOINT, str(run)], stdout=subprocess.PIPE, text=True,
        env=same_dgac_env(), cwd=Path(__file__).parents[1],
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "mid-write\n"
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert any(p.name.startswith(".model.zip.") for p in (run / "checkpoints" / "64").iterdir())  # killed mid-write
    previous = latest_checkpoint(run)
    assert previous is not None and previous.parent.name == "0"  # the checkpoint before the one being written
    assert _load_checkpoint(previous, _run_settings()).num_timesteps == 0
    resumed = train(_run_settings(), run)
    uninterrupted = train(_run_settings(), tmp_path / "uninterrupted")
    assert [r["timesteps"] for r in resumed.progress] == [0, 64, 128, 192]
    assert [r["eval_mean_return"] for r in resumed.progress] == [r["eval_mean_return"] for r in uninterrupted.progress]
    got, want = (load_model(r.model_path).policy.state_dict() for r in (resumed, uninterrupted))
    for key, value in want.items():
        assert torch.equal(got[key], value), key
