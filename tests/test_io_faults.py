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

from dgac.algorithms import get_adapter
from dgac.algorithms.model_files import load_model
from dgac.pretraining import get_preset
from tests.algorithms.test_algorithms import same_dgac_env

PRESET = "sb3:n_steps=64,batch_size=64"
LIMIT = 20_000
"""The file-size limit of the full-disk runs (bytes): a PPO 64x64 zip is larger, a run.json smaller."""


def _model(seed: int):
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
import gymnasium as gym
from dgac import _io
from dgac.errors import DgacError
from tests.test_io_faults import _model

target, kind = Path(sys.argv[1]), sys.argv[2]
try:
    if kind == "zip":
        _io.save_zip(target, _model(seed=2).save)
    elif kind == "text":
        _io.write_text(target, "x" * 50_000)
    else:
        with _io.atomic_dir(target) as tmp:
            (tmp / "data.bin").write_bytes(bytes(50_000))
except DgacError as exc:
    print(exc)
    sys.exit(2)
"""


@pytest.mark.parametrize("kind", ["zip", "text", "dir"])
def test_a_full_disk_leaves_the_previous_file_and_says_so_in_one_line(
    kind: str, checkpoint: tuple[Path, bytes, np.ndarray], tmp_path: Path
) -> None:
    path, before, actions = checkpoint
    if kind == "dir":
        path = tmp_path / "run" / "dataset"
        path.mkdir()
        (path / "data.bin").write_bytes(b"previous")
    elif kind == "text":
        path = tmp_path / "run" / "progress.csv"
        path.write_text("previous\n")
    listing = sorted(p.name for p in path.parent.iterdir())
    done = subprocess.run(
        [sys.executable, "-c", _FULL_DISK, str(path), kind], capture_output=True, text=True,
        preexec_fn=_limit_file_size, env=same_dgac_env(), cwd=Path(__file__).parents[1], timeout=300,
    )
    assert done.returncode == 2, done.stderr
    assert done.stdout == (
        f"disk full or file too large writing {path}: File too large; {path.name} was left as it was: free some space "
        "(or raise the file-size limit) and run again\n"
    )
    assert sorted(p.name for p in path.parent.iterdir()) == listing  # no temporary file left behind
    if kind == "zip":
        assert path.read_bytes() == before
        np.testing.assert_array_equal(_actions(path), actions)
    elif kind == "text":
        assert path.read_text() == "previous\n"
    else:
        assert (path / "data.bin").read_bytes() == b"previous"


_KILLED_MID_WRITE = """
import sys, time, warnings
warnings.filterwarnings("ignore")
from pathlib import Path
from dgac import _io
from tests.test_io_faults import _model

def save(tmp):
    _model(seed=2).save(tmp)
    with open(tmp, "r+b") as handle:  # half of the new zip is on disk when the kill comes
        handle.truncate(tmp.stat().st_size // 2)
    print("mid-write", flush=True)
    time.sleep(600)

_io.save_zip(Path(sys.argv[1]), save)
"""


def test_a_kill_during_a_checkpoint_write_leaves_the_previous_checkpoint_loadable(
    checkpoint: tuple[Path, bytes, np.ndarray],
) -> None:
    path, before, actions = checkpoint
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED_MID_WRITE, str(path)], stdout=subprocess.PIPE, text=True,
        env=same_dgac_env(), cwd=Path(__file__).parents[1],
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "mid-write\n"
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    half_written = [p for p in path.parent.iterdir() if p.name.startswith(".checkpoint.zip.")]
    assert len(half_written) == 1 and 0 < half_written[0].stat().st_size  # the write was under way
    assert path.read_bytes() == before
    np.testing.assert_array_equal(_actions(path), actions)


def test_the_cli_turns_a_full_disk_into_one_line(tmp_path: Path) -> None:
    run = tmp_path / "run"
    argv = ["train", "--env", "Pendulum-v1", "--preset", PRESET, "--steps", "64", "--eval-every", "64",
            "--eval-episodes", "1", "--out", str(run)]
    done = subprocess.run(
        [sys.executable, "-m", "dgac.cli.main", *argv], capture_output=True, text=True, preexec_fn=_limit_file_size,
        env={**same_dgac_env(), "PYTHONWARNINGS": "ignore"}, cwd=tmp_path, timeout=300,
    )
    assert done.returncode == 2, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("dgac: error: disk full or file too large writing ") and "File too large" in last, done.stderr
    assert "Traceback" not in done.stderr
