"""``dgac bench`` and ``dgac report`` from the command line (no training: errors and the report)."""

from __future__ import annotations

from pathlib import Path

import pytest

from dgac.cli.main import main
from dgac.experiments.bench.results import RESULT_SCHEMA, write_result


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    return err


def test_bench_names_the_missing_dataset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench", "--envs", "Ant-v5", "--methods", "scratch", "dgac", "--demos-root", str(tmp_path / "demos"),
            "--results-root", str(tmp_path / "res"), "--runs-root", str(tmp_path / "runs")]  # fmt: skip
    assert main(argv) == 2
    err = _one_line_error(capsys)
    assert err.startswith(f"dgac: error: no demonstrations for Ant-v5 at {tmp_path}/demos/Ant-v5/dataset; make them with")
    assert not (tmp_path / "res").exists()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--methods", "sarsa"], "dgac: error: unknown method 'sarsa'"),
        (["--algos", "nope"], "dgac: error: unknown algorithm 'nope'"),
        (["--cpus-per-run", "0"], "dgac: error: cpus_per_run must be positive, got 0"),
        (["--cpus", "2", "--address", "auto"], "dgac: error: --cpus sizes a local Ray instance"),
    ],
)
def test_bench_user_errors(extra: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench", "--envs", "Pendulum-v1", "--methods", "scratch", "--results-root", str(tmp_path), *extra]
    assert main(argv) == 2
    assert _one_line_error(capsys).startswith(message)


def test_report_writes_markdown_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = {"env_id": "Hopper-v5", "method": "scratch", "algo": "ppo", "seed": 0, "train": {"steps": 10}}
    result = {"schema": RESULT_SCHEMA, "config": config, "wall_time_s": 1.0, "env_steps_per_s": 10.0,
              "eval": {"timesteps": [0, 10], "eval_mean_return": [1.0, 2.0]}}  # fmt: skip
    write_result(tmp_path / "res" / "Hopper-v5" / "ppo-scratch-seed0.json", result)
    out = tmp_path / "REPORT.md"
    assert main(["report", "--results", str(tmp_path / "res"), "--out", str(out)]) == 0
    assert (tmp_path / "figures" / "learning_curves.png").exists()
    assert "| Hopper-v5 | 1.0 ± n/a (n=1) | not run yet | not run yet |" in out.read_text()
    assert main(["report", "--results", str(tmp_path / "res"), "--out", str(out), "--seeds", "0"]) == 0
    assert "from the 1 result files of seeds 0 (`--seeds`)" in out.read_text()
    assert main(["report", "--results", str(tmp_path / "res"), "--out", str(out), "--compare-results", str(tmp_path / "res")]) == 0
    assert "## Against" in out.read_text()
    assert main(["report", "--results", str(tmp_path / "res"), "--out", str(out), "--seeds", "3", "4"]) == 2
    assert _one_line_error(capsys).startswith("dgac: error: no result file in ")
    assert main(["report", "--results", str(tmp_path / "none"), "--out", str(out)]) == 2
    assert _one_line_error(capsys).startswith(f"dgac: error: no result directory at {tmp_path}/none")


def test_report_without_robot_section_and_bad_robot_dir_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    config = {"env_id": "Hopper-v5", "method": "scratch", "algo": "ppo", "seed": 0, "train": {"steps": 10}}
    result = {"schema": RESULT_SCHEMA, "config": config, "wall_time_s": 1.0, "env_steps_per_s": 10.0,
              "eval": {"timesteps": [0, 10], "eval_mean_return": [1.0, 2.0]}}  # fmt: skip
    write_result(tmp_path / "res" / "Hopper-v5" / "ppo-scratch-seed0.json", result)
    robot = tmp_path / "benchmarks" / "results" / "robot"  # the default robot grid exists here
    write_result(robot / "dgac" / "InMoovReach-v0" / "ppo-scratch-seed0.json", {**result, "config": {**config, "env_id": "dgac/InMoovReach-v0"}})
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "a" / "REPORT.md"
    assert main(["report", "--results", "res", "--out", str(out), "--robot-results", "none"]) == 0
    assert "## Robot" not in out.read_text()
    assert main(["report", "--results", "res", "--out", str(out)]) == 0
    assert "## Robot" in out.read_text()
    bad = tmp_path / "b" / "REPORT.md"
    assert main(["report", "--results", "res", "--out", str(bad), "--robot-results", "nowhere"]) == 2
    assert _one_line_error(capsys).startswith("dgac: error: no result directory at nowhere")
    assert not (tmp_path / "b").exists()
