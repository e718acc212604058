"""Teach runs: ``dgac teach`` (and PPO from scratch at the same budget) in separate processes.

A run ``runs/<name>/`` holds ``studio_run.json`` (the request, the steps done, the
state), ``dgac/`` (the ``dgac teach`` run directory: ``pretrained.zip``,
``progress.csv``, ``model.zip``), ``scratch/`` (a ``dgac train`` run from scratch
with the same algorithm, steps and seed), ``comparison.json`` (every model's
success rate and return over the same N reset seeds, :mod:`dgac.studio.compare`)
and one log per step. Each step is the ordinary CLI in a child process with one
torch thread and a lower CPU priority, so the web server and the live view keep
running; progress is read from the files the steps write. Cancel interrupts the
child (SIGINT, as Ctrl-C would); resume runs the steps not done yet again, and
``dgac teach`` / ``dgac train`` resume their own run directories, so a cancelled
run, or one that a studio restart cut off, loses at most the steps since its last
evaluation. One run goes at a time.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from dgac import _io
from dgac.errors import DgacError
from dgac.studio.workspace import ENV_TASKS, Conflict, NotFound, Workspace, check_name

RUN_FILE = "studio_run.json"
TEACH_DIR = "dgac"
SCRATCH_DIR = "scratch"
COMPARISON = "comparison.json"
STEPS = ("teach", "scratch", "compare")
"""A run's steps, in order (``scratch`` only when the comparison is asked for)."""
POLICIES = {
    "taught": (TEACH_DIR, "model.zip"),
    "pretrained": (TEACH_DIR, "pretrained.zip"),
    "scratch": (SCRATCH_DIR, "model.zip"),
}
"""What the Watch panel can play: label -> file in the run."""
_STOP_SECONDS = 20.0
_PRESET = re.compile(r"^[A-Za-z0-9_]+(:[A-Za-z0-9_.=,+-]+)?$")


def _positive(name: str, value: Any, *, limit: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= limit:
        raise DgacError(f"{name} must be an integer from 1 to {limit}, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class TeachRequest:
    """What the Teach panel asks for; the fields left None take ``dgac teach``'s defaults."""

    run: str
    """Run name (a folder under ``runs/``)."""
    dataset: str
    """Dataset to teach from (``<name>-v<N>``)."""
    steps: int = 20_000
    """Target-env steps of fine-tuning (and of PPO from scratch)."""
    eval_every: int | None = None
    """Steps between two evaluations (a point of the curve); None: a tenth of ``steps``."""
    eval_episodes: int = 5
    """Episodes per evaluation."""
    actor_epochs: int | None = None
    """Actor pre-training epochs (``--actor-epochs``); None: dgac's default."""
    actor_steps_per_epoch: int | None = None
    """Steps per actor epoch (``--actor-steps-per-epoch``); None: dgac's default."""
    critic_epochs: int | None = None
    """Critic pre-training epochs (``--critic-epochs``); None: dgac's default."""
    preset: str | None = None
    """PPO hyperparameter preset with overrides (``--preset``, e.g. ``paper:n_steps=512``); None: dgac's default."""
    compare: bool = True
    """Also train PPO from scratch with the same budget (and preset), and compare the two."""
    seeds: int = 10
    """Reset seeds of the comparison's success rates."""
    seed: int = 0
    """Seed of the models and the training envs."""

    def __post_init__(self) -> None:
        check_name("run", self.run)
        if not isinstance(self.dataset, str):
            raise DgacError(f"dataset must be a dataset name, got {self.dataset!r}")
        _positive("steps", self.steps, limit=10_000_000)
        _positive("eval_episodes", self.eval_episodes, limit=1000)
        _positive("seeds", self.seeds, limit=1000)
        for name in ("eval_every", "actor_epochs", "actor_steps_per_epoch", "critic_epochs"):
            value = getattr(self, name)
            if value is not None:
                _positive(name, value, limit=10_000_000)
        if self.preset is not None and not (isinstance(self.preset, str) and _PRESET.match(self.preset)):
            raise DgacError(
                f"preset must be a preset name with optional overrides such as 'paper:n_steps=512', got {self.preset!r}"
            )
        if not isinstance(self.compare, bool):
            raise DgacError(f"compare must be true or false, got {self.compare!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or not 0 <= self.seed < 2**31:
            raise DgacError(f"seed must be an integer from 0 to 2147483647, got {self.seed!r}")

    @classmethod
    def from_json(cls, data: Any) -> TeachRequest:
        """Build from the page's JSON object (unknown keys refused)."""
        if not isinstance(data, dict):
            raise DgacError("the teach request must be a JSON object")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise DgacError(f"unknown teach settings {unknown}; the settings are {sorted(known)}")
        return cls(**data)

    @property
    def every(self) -> int:
        """Steps between evaluations."""
        return self.eval_every if self.eval_every is not None else max(1, self.steps // 10)


def step_commands(request: TeachRequest, *, env_id: str, demos: Path, run_dir: Path) -> dict[str, list[str]]:
    """The command line of each step of a run (paths as given; the steps run with the workspace as cwd)."""
    cli = [sys.executable, "-m", "dgac.cli.main", "--threads", "1"]
    budget = [
        "--env", env_id, "--steps", str(request.steps), "--seed", str(request.seed),
        "--eval-every", str(request.every), "--eval-episodes", str(request.eval_episodes),
        *(["--preset", request.preset] if request.preset is not None else []),
    ]
    pretrain = []
    for flag, value in (
        ("--actor-epochs", request.actor_epochs),
        ("--actor-steps-per-epoch", request.actor_steps_per_epoch),
        ("--critic-epochs", request.critic_epochs),
    ):
        if value is not None:
            pretrain += [flag, str(value)]
    commands = {"teach": [*cli, "teach", "--demos", str(demos), "--out", str(run_dir / TEACH_DIR), *budget, *pretrain]}
    models = [f"pretrained={run_dir / TEACH_DIR / 'pretrained.zip'}", f"taught={run_dir / TEACH_DIR / 'model.zip'}"]
    if request.compare:
        commands["scratch"] = [*cli, "train", "--out", str(run_dir / SCRATCH_DIR), *budget]
        models.append(f"scratch={run_dir / SCRATCH_DIR / 'model.zip'}")
    commands["compare"] = [
        sys.executable, "-m", "dgac.studio.compare", "--env", env_id, "--episodes", str(request.seeds),
        "--out", str(run_dir / COMPARISON), *(arg for model in models for arg in ("--model", model)),
    ]
    return commands


class Jobs:
    """The one teach run that may go at a time, and what the workspace's runs show.

    Args:
        workspace: The studio's workspace.
        command_factory: Builds each step's command line (tests swap in small scripts).
    """

    def __init__(
        self,
        workspace: Workspace,
        *,
        command_factory: Callable[..., dict[str, list[str]]] = step_commands,
    ) -> None:
        self.workspace = workspace
        self._commands = command_factory
        self._lock = threading.Lock()
        self._active: str | None = None
        self._process: subprocess.Popen[bytes] | None = None
        self._cancelled = False
        self._thread: threading.Thread | None = None
        # A run left "running" by a studio that is gone was cut off; say so.
        runs = self.workspace.inside("runs")
        for path in sorted(runs.glob(f"*/{RUN_FILE}")) if runs.is_dir() else []:
            record = _read_json(path)
            if record.get("state") == "running":
                _io.write_json(path, {**record, "state": "interrupted", "message": "the studio stopped during this run; press Resume"})

    # -- starting and stopping ----------------------------------------------------------
    def start(self, request: TeachRequest) -> dict[str, Any]:
        """Start a new run (Conflict if one is running or the name is taken)."""
        dataset = self.workspace.dataset_dir(request.dataset)
        manifest = _read_json(dataset / "manifest.json")
        env_id = manifest.get("env_id")
        if env_id not in ENV_TASKS:
            raise DgacError(f"dataset {request.dataset!r} has no studio task in its manifest; save it again")
        episodes = manifest.get("recorded_episodes", len(manifest.get("studio_episodes") or []))
        if not isinstance(episodes, int) or episodes < 2:
            # ``dgac teach``'s default pre-training holds an episode out (the exploration std, and the actor's
            # epochs unless given), which the studio does not turn off; say so before a child process fails on it.
            raise DgacError(
                f"dataset {request.dataset!r} has {episodes} episode(s); teaching holds one episode out to measure "
                "how closely the taught policy imitates: save a dataset of at least 2 episodes"
            )
        run_dir = self.workspace.run_dir(request.run)
        with self._lock:
            self._check_free()
            if (run_dir / RUN_FILE).exists():
                raise Conflict(f"a run called {request.run!r} exists; pick another name, or Resume that one")
            record = {
                "request": asdict(request),
                "env_id": env_id,
                "task": manifest.get("task"),
                "done": [],
                "state": "running",
                "message": "",
                "created": time.time(),
                "started": time.time(),
            }
            _io.write_json(run_dir / RUN_FILE, record)
            self._launch(request.run)
        return self.run_status(request.run)

    def resume(self, name: str) -> dict[str, Any]:
        """Run the steps of run ``name`` not done yet (Conflict if a run is going)."""
        record = self._record(name)
        with self._lock:
            self._check_free()
            if record.get("state") == "done":
                raise Conflict(f"run {name!r} is complete; there is nothing to resume")
            _io.write_json(self.workspace.run_dir(name) / RUN_FILE, {**record, "state": "running", "message": "", "started": time.time()})
            self._launch(name)
        return self.run_status(name)

    def evaluate(self, name: str, seeds: int) -> dict[str, Any]:
        """Compare run ``name``'s models again over ``seeds`` reset seeds."""
        _positive("seeds", seeds, limit=1000)
        record = self._record(name)
        if "teach" not in record.get("done", []):
            raise Conflict(f"run {name!r} has not finished teaching; evaluate it once it has")
        with self._lock:
            self._check_free()
            record["request"] = {**record["request"], "seeds": seeds}
            record["done"] = [step for step in record["done"] if step != "compare"]
            _io.write_json(self.workspace.run_dir(name) / RUN_FILE, {**record, "state": "running", "message": "", "started": time.time()})
            self._launch(name)
        return self.run_status(name)

    def cancel(self, name: str) -> dict[str, Any]:
        """Interrupt run ``name`` (Conflict if it is not the one running); it can be resumed."""
        self._record(name)
        with self._lock:
            if self._active != name:
                raise Conflict(f"run {name!r} is not running; nothing to cancel")
            self._cancelled = True
            process = self._process
        if process is not None:
            interrupt_child(process)
        thread = self._thread
        if thread is not None:
            thread.join(timeout=_STOP_SECONDS + 5)
        return self.run_status(name)

    def close(self) -> None:
        """Interrupt the running run, if any (the studio is stopping); it shows as interrupted."""
        with self._lock:
            name, process = self._active, self._process
        if name is None:
            return
        if process is not None:
            interrupt_child(process)
        if self._thread is not None:
            self._thread.join(timeout=_STOP_SECONDS + 5)
        path = self.workspace.run_dir(name) / RUN_FILE
        record = _read_json(path)
        if record.get("state") in ("running", "cancelled"):
            _io.write_json(path, {**record, "state": "interrupted", "message": "the studio stopped during this run; press Resume"})

    @property
    def active(self) -> str | None:
        """The name of the run going now, or None."""
        return self._active

    def _check_free(self) -> None:
        if self._active is not None:
            raise Conflict(f"run {self._active!r} is still going; wait for it or cancel it before starting another")

    def _launch(self, name: str) -> None:
        self._active, self._cancelled, self._process = name, False, None
        self._thread = threading.Thread(target=self._work, args=(name,), name=f"dgac-studio-run-{name}", daemon=True)
        self._thread.start()

    def _work(self, name: str) -> None:
        run_dir = self.workspace.run_dir(name)
        path = run_dir / RUN_FILE
        state, message = "done", ""
        try:
            record = _read_json(path)
            request = TeachRequest(**record["request"])
            demos = self.workspace.dataset_dir(request.dataset) / "dataset"
            root = self.workspace.root
            commands = self._commands(
                request, env_id=record["env_id"], demos=demos.relative_to(root), run_dir=run_dir.relative_to(root)
            )
            for step, command in commands.items():
                if step in record["done"]:
                    continue
                code = self._run_step(command, run_dir / f"{step}.log")
                if self._cancelled:
                    state, message = "cancelled", f"cancelled during {step}; press Resume to go on"
                    break
                if code in (130, -signal.SIGINT):
                    # Ctrl-C reached the child (the studio's terminal, or the studio stopping).
                    state, message = "interrupted", f"interrupted during {step}; press Resume to go on"
                    break
                if code != 0:
                    state, message = "failed", f"{step} failed: {last_error_line(run_dir / f'{step}.log')}"
                    break
                record["done"].append(step)
                _io.write_json(path, {**record, "state": "running"})
        except Exception as exc:  # noqa: BLE001  (reported in the page; the run can be resumed)
            state, message = "failed", str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        finally:
            record = _read_json(path)
            _io.write_json(path, {**record, "state": state, "message": message, "finished": time.time()})
            with self._lock:
                self._active, self._process = None, None

    def _run_step(self, command: list[str], log: Path) -> int:
        environment = {**os.environ, "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        with self._lock:
            if self._cancelled:
                return 130
            with log.open("ab") as out:
                out.write(f"$ {' '.join(command)}\n".encode())
                out.flush()
                process = subprocess.Popen(
                    command, cwd=self.workspace.root, stdout=out, stderr=subprocess.STDOUT, env=environment
                )
            self._process = process
        # Training is background work: the live view must stay smooth beside it.
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, process.pid, 10)
        return process.wait()

    # -- what the page shows ----------------------------------------------------------
    def _record(self, name: str) -> dict[str, Any]:
        path = self.workspace.run_dir(name) / RUN_FILE
        if not path.is_file():
            raise NotFound(f"there is no run {name!r} in the workspace")
        return _read_json(path)

    def runs(self) -> list[dict[str, Any]]:
        """Every run's status, newest first."""
        root = self.workspace.inside("runs")
        names = [p.parent.name for p in root.glob(f"*/{RUN_FILE}")] if root.is_dir() else []
        statuses = [self.run_status(name) for name in names]
        return sorted(statuses, key=lambda s: s.get("created", 0), reverse=True)

    def run_status(self, name: str) -> dict[str, Any]:
        """Run ``name``'s state, phase, steps, curves and comparison."""
        from dgac.experiments.runs.training import read_progress

        record = self._record(name)
        run_dir = self.workspace.run_dir(name)
        request = record["request"]
        teach_dir, scratch_dir = run_dir / TEACH_DIR, run_dir / SCRATCH_DIR
        done = list(record.get("done", []))
        state = record.get("state", "interrupted")
        if state == "running":
            if "teach" not in done:
                phase = "fine-tuning" if (teach_dir / "pretrained.zip").exists() else "pre-training"
            elif request.get("compare", True) and "scratch" not in done:
                phase = "PPO from scratch"
            elif "compare" not in done:
                phase = "comparing"
            else:
                phase = "finishing"
        else:
            phase = state
        curves = {
            label: [
                {
                    "timesteps": int(row["timesteps"]),
                    "return": row["eval_mean_return"],
                    "success": row.get("eval_success_rate"),
                }
                for row in _progress(read_progress, directory / "progress.csv")
            ]
            for label, directory in (("dgac", teach_dir), ("scratch", scratch_dir))
        }
        training_dir = scratch_dir if phase == "PPO from scratch" else teach_dir
        comparison = _read_json(run_dir / COMPARISON) if (run_dir / COMPARISON).is_file() else None
        return {
            "name": name,
            "state": state,
            "phase": phase,
            "message": record.get("message", ""),
            "dataset": request.get("dataset"),
            "request": request,
            "task": record.get("task"),
            "env_id": record.get("env_id"),
            "budget": request.get("steps"),
            # Finished training episodes count between evaluations; the last evaluation counts at the end.
            "steps": max(
                _monitor_steps(training_dir / "train.monitor.csv"),
                max((p["timesteps"] for p in curves["scratch" if training_dir == scratch_dir else "dgac"]), default=0),
            ),
            "done": done,
            "curves": curves,
            "comparison": comparison,
            "policies": sorted(label for label, parts in POLICIES.items() if run_dir.joinpath(*parts).is_file()),
            "created": record.get("created", 0),
            # Seconds since this stretch of the run started (to its end, once it stopped).
            "elapsed_s": round(
                (time.time() if state == "running" else record.get("finished", time.time())) - record.get("started", time.time())
            ),
            "active": self._active == name,
        }

    def policy_path(self, name: str, policy: str) -> Path:
        """The model file of ``policy`` (``taught``, ``pretrained``, ``scratch``) in run ``name``."""
        self._record(name)
        if policy not in POLICIES:
            raise DgacError(f"unknown policy {policy!r}; choose one of {sorted(POLICIES)}")
        path = self.workspace.run_dir(name).joinpath(*POLICIES[policy])
        if not path.is_file():
            raise NotFound(f"run {name!r} has no {policy} policy yet; wait until that step of the run is done")
        return path


def _progress(read: Callable[[Path], list[dict[str, float]]], path: Path) -> list[dict[str, float]]:
    try:
        return read(path)
    except (OSError, ValueError):
        # Rewritten atomically, so this is a file from elsewhere; show no curve rather than fail.
        return []


def _monitor_steps(path: Path) -> int:
    """Env steps of the finished training episodes in an SB3 monitor file (0 if none)."""
    if not path.is_file():
        return 0
    total = 0
    with contextlib.suppress(OSError):
        for line in path.read_text().splitlines()[2:]:
            parts = line.split(",")
            if len(parts) >= 2 and parts[1].isdigit():
                total += int(parts[1])
    return total


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DgacError(f"cannot read {path.name} of {path.parent.name}: {exc}") from exc
    if not isinstance(data, dict):
        raise DgacError(f"{path.name} of {path.parent.name} is not a JSON object")
    return data


def interrupt_child(process: subprocess.Popen[bytes]) -> None:
    """Ctrl-C for the child (it saves nothing half-written), then kill it if it does not stop."""
    if process.poll() is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=_STOP_SECONDS)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def last_error_line(log: Path) -> str:
    """The ``dgac: error:`` line of a step's log, else its last line."""
    try:
        lines = [line.strip() for line in log.read_text(errors="replace").splitlines() if line.strip()]
    except OSError:
        return "no log"
    errors = [line for line in lines if line.startswith("dgac: error:")]
    return (errors or lines or ["no output"])[-1][:300]
