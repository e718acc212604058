"""PyBullet is imported and connected without its console banners."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest


def test_no_pybullet_banners_on_import_and_connect(tmp_path: Path) -> None:
    code = (
        "import dgac.envs, gymnasium as gym\n"
        "env = gym.make('dgac/InMoovReach-v0'); env.reset(seed=0); env.close()\n"
        "print('done')\n"
    )
    env = {**os.environ, "DGAC_CACHE_DIR": str(tmp_path)}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert result.stdout == "done\n"
    assert "pybullet build time" not in result.stderr and "argv[0]" not in result.stderr


def test_the_block_discards_fd_output_restores_the_descriptors_and_lets_errors_through(
    capfd: pytest.CaptureFixture[str],
) -> None:
    from dgac.robot.bullet import silenced_c_output

    try:
        with silenced_c_output():
            os.write(1, b"hidden out\n")
            os.write(2, b"hidden err\n")
            raise ValueError("visible")
    except ValueError as exc:
        assert str(exc) == "visible"
    os.write(1, b"after\n")
    os.write(2, b"after err\n")
    assert capfd.readouterr() == ("after\n", "after err\n")
