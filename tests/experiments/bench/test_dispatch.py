"""The grid on Ray: a real grid end to end, errors before anything runs, Ray imported only when a grid runs."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from dgac.data import Demonstrations, save_demonstrations
from dgac.errors import DgacError
from dgac.experiments.bench.dispatch import run_bench
from dgac.experiments.bench.grid import plan
from dgac.experiments.bench.results import read_result
from tests.experiments.bench.conftest import make_settings


def test_importing_dgac_does_not_import_ray() -> None:
    code = "import sys, dgac, dgac.experiments.bench.dispatch, dgac.experiments.report.document, dgac.cli.main; print('ray' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_grid_on_ray_end_to_end(tmp_path: Path, demos_root: Path) -> None:
    pytest.importorskip("ray")
    settings = make_settings(methods=("scratch", "bc", "dgac"), demos_root=str(demos_root))
    events: list[str] = []
    kwargs = {"results_dir": tmp_path / "res", "runs_dir": tmp_path / "runs", "cpus": 1}
    outcome = run_bench(settings, on_event=events.append, **kwargs)  # type: ignore[arg-type]
    assert not outcome.failed and len(outcome.completed) == 3
    assert events[0] == "3 runs in the grid: 0 finished already, 3 to run"
    for name in ("ppo-scratch-seed0", "ppo-bc-seed0", "ppo-dgac-ep1-seed0"):
        result = read_result(tmp_path / "res" / "Pendulum-v1" / f"{name}.json")
        assert result is not None and result["name"] == name
        assert result["eval"]["timesteps"][0] == 0 and result["env_steps"] == 2048  # one whole sb3 rollout, trained on
        assert result["env_steps_per_s"] > 0 and set(result["versions"]) >= {"torch", "stable-baselines3"}
        assert (result["pretrain_time_s"] is None) == (name == "ppo-scratch-seed0")
        assert result["threads"] == 1
        if name == "ppo-dgac-ep1-seed0":
            # The pre-training cost per phase: 1 epoch of 256 E_pi steps, 1 epoch of 256 E_v frames.
            cost = result["pretrain"]["cost"]
            assert (cost["actor"]["steps"], cost["critic"]["steps"]) == (256, 256)
            assert set(cost["actor"]) == set(cost["critic"]) == {"wall_s", "cpu_s", "steps"}
            assert "clone" not in result["pretrain"]  # learned in E_pi: no clone report
        # The code version that ran, for "one grid, one commit".
        assert result["git"] is None or len(result["git"]["commit"]) == 40
    # The bc model's value net is the scratch model's (same seed): only the actor was cloned.
    again = run_bench(replace(settings), **kwargs)  # type: ignore[arg-type]
    assert len(again.skipped) == 3 and not again.completed


def test_demos_recorded_in_another_env_are_refused_before_anything_runs(
    tmp_path: Path, pendulum_demos: Demonstrations
) -> None:
    twin = Demonstrations(
        episodes=pendulum_demos.episodes,
        observation_space=pendulum_demos.observation_space,
        action_space=pendulum_demos.action_space,
        env_id="PendulumTwin-v0",
    )
    save_demonstrations(twin, tmp_path / "demos" / "Pendulum-v1" / "dataset")
    settings = make_settings(methods=("bc",), demos_root=str(tmp_path / "demos"))
    with pytest.raises(DgacError, match=r"recorded in PendulumTwin-v0, not Pendulum-v1; .* --allow-env-mismatch"):
        run_bench(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    assert not (tmp_path / "runs").exists()
    (spec,) = plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs", allow_env_mismatch=True)
    assert spec.allow_env_mismatch and "allow_env_mismatch" not in json.dumps(spec.config)
