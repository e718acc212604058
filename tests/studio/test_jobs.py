"""Teach runs: one at a time, in child processes, with progress from their files, cancel and resume."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest

from dgac.errors import DgacError
from dgac.studio.jobs import RUN_FILE, Jobs, TeachRequest, step_commands
from dgac.studio.workspace import Conflict, NotFound, Workspace, save_dataset
from tests.studio.conftest import wait_for
from tests.studio.test_workspace import _episode

# Stands in for one step: notes that it ran, writes ROWS evaluation rows to OUT/progress.csv,
# then finishes, waits to be interrupted, or fails like a dgac command.
_FAKE_STEP = """
import pathlib, sys, time
out, marker, step, rows, how = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2]), sys.argv[3], int(sys.argv[4]), sys.argv[5]
out.mkdir(parents=True, exist_ok=True)
with marker.open("a") as handle:
    handle.write(step + "\\n")
header = "timesteps,eval_mean_return,eval_std_return,eval_episodes,wall_time_s,eval_success_rate\\n"
(out / "progress.csv").write_text(header + "".join(f"{100 * i},{i - 50},0,1,0,0.5\\n" for i in range(rows)))
if how == "wait":
    print("waiting", flush=True)
    time.sleep(120)
if how == "fail":
    print("dgac: error: the demonstrations are empty; record some", file=sys.stderr)
    sys.exit(2)
"""


class FakeSteps:
    """A command factory whose steps are :data:`_FAKE_STEP`; ``how[step]`` says what each does."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker
        self.how: dict[str, str] = {}

    def __call__(self, request: TeachRequest, *, env_id: str, demos: Path, run_dir: Path) -> dict[str, list[str]]:
        real = step_commands(request, env_id=env_id, demos=demos, run_dir=run_dir)
        outs = {"teach": run_dir / "dgac", "scratch": run_dir / "scratch", "compare": run_dir / "compared"}
        return {
            step: [sys.executable, "-c", _FAKE_STEP, str(outs[step]), str(self.marker), step, "3", self.how.get(step, "ok")]
            for step in real
        }

    def ran(self) -> list[str]:
        return self.marker.read_text().split() if self.marker.exists() else []


@pytest.fixture
def dataset(workspace: Workspace) -> str:
    _episode(workspace, 3)
    _episode(workspace, 4)
    return save_dataset(workspace, name="demos", task="static", numbers=[1, 2])["name"]


@pytest.fixture
def fake(tmp_path: Path) -> FakeSteps:
    return FakeSteps(tmp_path / "marker.txt")


def _finished(jobs: Jobs, name: str) -> dict[str, Any]:
    wait_for(lambda: jobs.active is None, f"run {name} to stop")
    return jobs.run_status(name)


def test_a_run_goes_through_its_steps_and_shows_its_curves(workspace: Workspace, dataset: str, fake: FakeSteps) -> None:
    jobs = Jobs(workspace, command_factory=fake)
    started = jobs.start(TeachRequest(run="r1", dataset=dataset, steps=300))
    assert started["state"] == "running" and started["active"]
    status = _finished(jobs, "r1")
    assert (status["state"], status["phase"], status["done"]) == ("done", "done", ["teach", "scratch", "compare"])
    assert fake.ran() == ["teach", "scratch", "compare"]
    expected = [{"timesteps": 100 * i, "return": i - 50.0, "success": 0.5} for i in range(3)]
    assert status["curves"] == {"dgac": expected, "scratch": expected}
    assert (status["task"], status["env_id"], status["dataset"]) == ("static", "dgac/InMoovReach-v1", dataset)
    assert status["steps"] == 200  # the last evaluation's steps (no monitor file here)
    assert isinstance(status["elapsed_s"], int) and status["elapsed_s"] >= 0
    assert status["request"]["steps"] == 300
    with pytest.raises(Conflict, match="a run called 'r1' exists"):
        jobs.start(TeachRequest(run="r1", dataset=dataset))
    with pytest.raises(Conflict, match="complete"):
        jobs.resume("r1")


def test_without_the_comparison_there_is_no_scratch_step(workspace: Workspace, dataset: str, fake: FakeSteps) -> None:
    jobs = Jobs(workspace, command_factory=fake)
    jobs.start(TeachRequest(run="r1", dataset=dataset, compare=False))
    assert _finished(jobs, "r1")["done"] == ["teach", "compare"]


def test_one_run_at_a_time_cancel_and_resume(workspace: Workspace, dataset: str, fake: FakeSteps) -> None:
    jobs = Jobs(workspace, command_factory=fake)
    fake.how["scratch"] = "wait"
    jobs.start(TeachRequest(run="r1", dataset=dataset))
    log = workspace.run_dir("r1") / "scratch.log"
    wait_for(lambda: log.exists() and "\nwaiting\n" in log.read_text(), "the scratch step to start")
    assert jobs.run_status("r1")["phase"] == "PPO from scratch"
    with pytest.raises(Conflict, match="run 'r1' is still going"):
        jobs.start(TeachRequest(run="r2", dataset=dataset))
    with pytest.raises(Conflict, match="run 'r1' is still going"):
        jobs.resume("r1")
    status = jobs.cancel("r1")
    assert (status["state"], status["done"], status["active"]) == ("cancelled", ["teach"], False)
    assert "cancelled during scratch" in status["message"]
    with pytest.raises(Conflict, match="not running"):
        jobs.cancel("r1")
    fake.how["scratch"] = "ok"
    jobs.resume("r1")
    status = _finished(jobs, "r1")
    assert status["state"] == "done"
    # The finished teach step is not run again.
    assert fake.ran() == ["teach", "scratch", "scratch", "compare"]


def test_a_failing_step_shows_its_error_line(workspace: Workspace, dataset: str, fake: FakeSteps) -> None:
    jobs = Jobs(workspace, command_factory=fake)
    fake.how["teach"] = "fail"
    jobs.start(TeachRequest(run="r1", dataset=dataset))
    status = _finished(jobs, "r1")
    assert status["state"] == "failed"
    assert status["message"] == "teach failed: dgac: error: the demonstrations are empty; record some"


def test_a_run_cut_off_by_a_restart_shows_as_interrupted_and_resumes(
    workspace: Workspace, dataset: str, fake: FakeSteps
) -> None:
    run_dir = workspace.run_dir("r1")
    run_dir.mkdir(parents=True)
    record = {"request": {"run": "r1", "dataset": dataset}, "env_id": "dgac/InMoovReach-v0", "task": "static",
              "done": ["teach"], "state": "running", "message": "", "created": 0}
    (run_dir / RUN_FILE).write_text(json.dumps(record))
    jobs = Jobs(workspace, command_factory=fake)
    assert jobs.run_status("r1")["state"] == "interrupted"
    jobs.resume("r1")
    assert _finished(jobs, "r1")["state"] == "done"
    assert fake.ran() == ["scratch", "compare"]


def test_requests_are_validated(workspace: Workspace, dataset: str) -> None:
    jobs = Jobs(workspace)
    with pytest.raises(DgacError, match="run name '../up' is not allowed"):
        TeachRequest.from_json({"run": "../up", "dataset": dataset})
    with pytest.raises(DgacError, match=r"unknown teach settings \['path'\]"):
        TeachRequest.from_json({"run": "r", "dataset": dataset, "path": "/etc"})
    with pytest.raises(DgacError, match="preset must be a preset name"):
        TeachRequest.from_json({"run": "r", "dataset": dataset, "preset": "paper; rm -rf /"})
    with pytest.raises(DgacError, match="steps must be an integer from 1"):
        TeachRequest.from_json({"run": "r", "dataset": dataset, "steps": 0})
    with pytest.raises(NotFound, match="no dataset 'other-v0'"):
        jobs.start(TeachRequest(run="r", dataset="other-v0"))
    with pytest.raises(DgacError, match="not a studio dataset name"):
        jobs.start(TeachRequest(run="r", dataset="../../demos-v0"))
    with pytest.raises(NotFound, match="no run 'ghost'"):
        jobs.run_status("ghost")
    one = save_dataset(workspace, name="one", task="static", numbers=[1])["name"]
    with pytest.raises(DgacError, match=(
        r"^dataset 'one-v0' has 1 episode\(s\); teaching holds one episode out to measure how closely the taught "
        r"policy imitates: save a dataset of at least 2 episodes$"
    )):
        jobs.start(TeachRequest(run="r", dataset=one))
    assert not workspace.run_dir("r").exists()


def test_the_commands_are_dgac_teach_train_and_compare(tmp_path: Path) -> None:
    request = TeachRequest(
        run="r", dataset="d-v0", steps=4000, actor_epochs=3, critic_epochs=2, seeds=7, preset="paper:n_steps=512"
    )
    commands = step_commands(request, env_id="dgac/InMoovReach-v1", demos=Path("datasets/d-v0/dataset"), run_dir=Path("runs/r"))
    assert commands["teach"][1:] == [
        "-m", "dgac.cli.main", "--threads", "1", "teach", "--demos", "datasets/d-v0/dataset", "--out", "runs/r/dgac",
        "--env", "dgac/InMoovReach-v1", "--steps", "4000", "--seed", "0", "--eval-every", "400", "--eval-episodes", "5",
        "--preset", "paper:n_steps=512", "--actor-epochs", "3", "--critic-epochs", "2",
    ]
    assert commands["scratch"][-2:] == ["--preset", "paper:n_steps=512"]
    assert commands["scratch"][5:8] == ["train", "--out", "runs/r/scratch"]
    assert commands["compare"][1:] == [
        "-m", "dgac.studio.compare", "--env", "dgac/InMoovReach-v1", "--episodes", "7", "--out", "runs/r/comparison.json",
        "--model", "pretrained=runs/r/dgac/pretrained.zip", "--model", "taught=runs/r/dgac/model.zip",
        "--model", "scratch=runs/r/scratch/model.zip",
    ]


def test_evaluate_again_reruns_only_the_comparison_with_the_new_seeds(
    workspace: Workspace, dataset: str, fake: FakeSteps
) -> None:
    jobs = Jobs(workspace, command_factory=fake)
    fake.how["teach"] = "fail"
    jobs.start(TeachRequest(run="r1", dataset=dataset, seeds=3))
    _finished(jobs, "r1")
    with pytest.raises(Conflict, match="has not finished teaching"):
        jobs.evaluate("r1", 5)
    fake.how["teach"] = "ok"
    jobs.resume("r1")
    _finished(jobs, "r1")
    jobs.evaluate("r1", 7)
    status = _finished(jobs, "r1")
    assert status["state"] == "done" and status["request"]["seeds"] == 7
    assert fake.ran() == ["teach", "teach", "scratch", "compare", "compare"]
    with pytest.raises(DgacError, match="seeds must be an integer from 1 to 1000"):
        jobs.evaluate("r1", 0)
