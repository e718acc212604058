"""``python -m dgac`` is the ``dgac`` command."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from dgac import __version__


def _dgac(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "dgac", *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def test_python_m_dgac_runs_the_cli(tmp_path: Path) -> None:
    done = _dgac("--version", cwd=tmp_path)
    assert (done.returncode, done.stdout.strip()) == (0, f"dgac {__version__}")


def test_python_m_dgac_passes_on_the_exit_status_and_the_one_line_error(tmp_path: Path) -> None:
    done = _dgac("evaluate", str(tmp_path / "missing.zip"), "--env", "CartPole-v1", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.startswith("dgac: error: ") and done.stderr.count("\n") == 1
