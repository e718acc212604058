"""Shared fixtures: a hand-made 3-step demonstration set and small real environments."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from dgac.data import Demonstrations

# Small networks run fastest on one thread, and CI has two cores for everything.
torch.set_num_threads(1)

OBS_SPACE = gym.spaces.Box(-np.inf, np.inf, (2,), np.float64)
ACT_SPACE = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)


def three_step_episode(
    *, terminated: bool, rewards: tuple[float, ...] = (1.0, 2.0, 3.0), offset: float = 0.0
) -> dict[str, np.ndarray]:
    """s_t = (t + offset, 10 t + offset), a_t = 0.5 t, rewards as given, ending terminal or truncated."""
    t = np.arange(4, dtype=np.float64)
    return {
        "observations": np.stack([t, 10 * t], axis=1) + offset,
        "actions": (0.5 * t[:3])[:, None],
        "rewards": np.asarray(rewards, dtype=np.float64),
        "terminations": np.array([False, False, terminated]),
        "truncations": np.array([False, False, not terminated]),
    }


@pytest.fixture(scope="session", autouse=True)
def private_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Keep the generated robot URDF out of the user's cache directory."""
    from dgac.robot.urdf import CACHE_ENV_VAR

    with pytest.MonkeyPatch.context() as patch:
        path = tmp_path_factory.mktemp("dgac_cache")
        patch.setenv(CACHE_ENV_VAR, str(path))
        yield path


@pytest.fixture
def tiny_demos() -> Demonstrations:
    """Two 3-step episodes: the first terminal, the second truncated."""
    return Demonstrations.from_arrays(
        episodes=[three_step_episode(terminated=True), three_step_episode(terminated=False, rewards=(-1.0, 0.0, 5.0), offset=0.5)],
        observation_space=OBS_SPACE,
        action_space=ACT_SPACE,
    )


@pytest.fixture(scope="session")
def pendulum_demos() -> Demonstrations:
    """Three Pendulum-v1 episodes (600 steps) of a fixed, seeded linear controller."""
    from dgac.data.recording import record_episodes

    env = gym.make("Pendulum-v1")
    return record_episodes(
        lambda obs: np.clip(np.array([-2.0 * obs[1] - 0.5 * obs[2]]), -2, 2),
        env,
        episodes=3,
        seed=0,
        env_id="Pendulum-v1",
    )


# Holds run_lock(argv[1]) until it reads a line on stdin, then writes a marker file
# inside the locked block (so a test can check it was not disturbed) and exits 0.
_LOCK_HOLDER = """
import sys
from dgac._io import run_lock

with run_lock(sys.argv[1]) as d:
    print("locked", flush=True)
    sys.stdin.readline()
    (d / "holder-done").write_text("ok")
"""


@pytest.fixture
def lock_holder() -> Iterator[Callable[[Path], subprocess.Popen[str]]]:
    """Start another process holding a directory's run lock; feed it a line to let it finish."""
    procs: list[subprocess.Popen[str]] = []

    def hold(directory: Path) -> subprocess.Popen[str]:
        proc = subprocess.Popen(
            [sys.executable, "-c", _LOCK_HOLDER, str(directory)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        procs.append(proc)
        assert proc.stdout is not None and proc.stdout.readline() == "locked\n"
        return proc

    yield hold
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def release(proc: subprocess.Popen[str]) -> int:
    """Let a ``lock_holder`` process finish its block; its exit status."""
    assert proc.stdin is not None
    proc.stdin.write("go\n")
    proc.stdin.flush()
    return proc.wait(timeout=60)


def on_readonly_fs(argv: list[str], tmp_path: Path, name: str = "readonly") -> subprocess.CompletedProcess[str]:
    """Run ``argv`` with ``{ro}`` in it replaced by ``tmp_path / name``, a read-only filesystem.

    A read-only tmpfs mounted in a private user and mount namespace (``unshare``),
    so that the write really fails with EROFS, even for root, whom permission bits
    do not stop. Skips the test where such namespaces are not available.
    """
    import shlex
    import shutil

    if shutil.which("unshare") is None:
        pytest.skip("needs unshare(1) for a read-only mount")
    ro = tmp_path / name
    ro.mkdir()
    command = " ".join(shlex.quote(a.replace("{ro}", str(ro))) for a in argv)
    script = f"mount -t tmpfs -o ro tmpfs {shlex.quote(str(ro))} || exit 99; exec {command}"
    done = subprocess.run(
        ["unshare", "--user", "--map-root-user", "--mount", "sh", "-c", script], capture_output=True, text=True
    )
    if done.returncode == 99 or "unshare failed" in done.stderr:
        pytest.skip(f"cannot mount a read-only tmpfs here: {done.stderr.strip()}")
    return done
