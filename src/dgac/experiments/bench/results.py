"""Result files of the benchmark grid: written once a run is complete, recognised as finished by their config.

A run is finished iff ``<results_dir>/<env>/<run>.json`` exists and holds the
run's config (as :func:`_identity` compares them: configs recorded before a
setting existed still match); a file with another config is an error rather
than silently replaced.
"""

from __future__ import annotations

import csv
import json
import os
import platform
from pathlib import Path
from typing import Any

from dgac import _io
from dgac.algorithms import get_adapter
from dgac.errors import DgacError
from dgac.experiments.bench.grid import RunSpec
from dgac.experiments.runs.training import read_progress
from dgac.pretraining.settings import recorded_actor_settings

RESULT_SCHEMA = "dgac-bench-run/1"
"""The ``schema`` of a result file; the report reads only files that carry it."""


_PRETRAIN_TARGET = frozenset({"algo", "preset", "seed"})
"""Keys of a config's ``pretrain`` in result files that recorded the target there; :func:`_identity` drops them."""


def read_result(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """A result file's content, or ``None`` if there is none yet."""
    p = Path(path)
    if not p.exists():
        return None
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise DgacError(f"{p} is not valid JSON ({exc.msg}); delete it to run that run again") from None
    if not isinstance(data, dict) or data.get("schema") != RESULT_SCHEMA:
        raise DgacError(f"{p} is not a dgac bench result (schema {RESULT_SCHEMA!r})")
    return data


def is_finished(spec: RunSpec) -> bool:
    """Whether ``spec``'s result file exists with its config; a one-line error if it holds another."""
    data = read_result(spec.result_path)
    if data is None:
        return False
    if _identity(data["config"]) != _identity(spec.config):
        changed = _diff(_identity(data["config"]), _identity(spec.config))
        raise DgacError(
            f"{spec.result_path} records a run with other settings ({changed}); "
            "run the grid under another --name, or move that file away to run it again"
        )
    return True


def _identity(config: dict[str, Any]) -> dict[str, Any]:
    """What makes two configs the same run: all of it but where the dataset was read from (its digest counts).

    Settings left unset (None: resolved when the run starts) count as absent, so a
    setting added to dgac later, unset by default, matches results recorded
    before it existed.
    """
    if "demos" in config:
        config = {**config, "demos": {k: v for k, v in config["demos"].items() if k != "path"}}
    if isinstance(config.get("train"), dict) and config["train"].get("anchors") == []:
        # No anchors: as a run recorded before anchors existed.
        config = {**config, "train": {k: v for k, v in config["train"].items() if k != "anchors"}}
    if isinstance(config.get("pretrain"), dict) and _PRETRAIN_TARGET & config["pretrain"].keys():
        # Recorded when the pre-training settings named the target too: the same
        # values as ``algo``, ``train.preset`` and ``seed``, which still count.
        config = {**config, "pretrain": {k: v for k, v in config["pretrain"].items() if k not in _PRETRAIN_TARGET}}
    actor = config["pretrain"].get("actor") if isinstance(config.get("pretrain"), dict) else None
    if isinstance(actor, dict) and "off_policy_sigma" in actor:
        family = get_adapter(config["algo"]).family
        config = {**config, "pretrain": {**config["pretrain"], "actor": recorded_actor_settings(actor, family)}}
    if "pretrain" in config and "method" not in config["pretrain"]:
        # Recorded before pre-training had methods: every such run is the paper's.
        config = {**config, "pretrain": {**config["pretrain"], "method": "paper"}}
    if isinstance(config.get("bc"), dict) and "normalize_observations" not in config["bc"]:
        # Recorded before bc could standardise observations: it did not.
        config = {**config, "bc": {**config["bc"], "normalize_observations": False}}
    pretrain_bc = config.get("pretrain", {}).get("bc") if isinstance(config.get("pretrain"), dict) else None
    if isinstance(pretrain_bc, dict) and "normalize_observations" not in pretrain_bc:
        config = {**config, "pretrain": {**config["pretrain"], "bc": {**pretrain_bc, "normalize_observations": False}}}
    return _without_unset(config)


def _without_unset(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_unset(v) for k, v in value.items() if v is not None}
    return value


def _diff(old: Any, new: Any, prefix: str = "") -> str:
    if isinstance(old, dict) and isinstance(new, dict):
        parts = [_diff(old.get(k), new.get(k), f"{prefix}{k}.") for k in sorted(set(old) | set(new))]
        return ", ".join(p for p in parts if p)
    return "" if old == new else f"{prefix[:-1]}={old!r} (now {new!r})"


def write_result(path: str | os.PathLike[str], result: dict[str, Any]) -> None:
    """Write a result file atomically: one line per top-level key, each value compact JSON.

    Compact values keep a 400,000-step run's thousands of training episodes to a few
    lines, and the top-level layout keeps the config readable in a diff.
    """
    lines = [f"  {json.dumps(key)}: {json.dumps(result[key], sort_keys=True)}" for key in sorted(result)]
    _io.write_text(path, "{\n" + ",\n".join(lines) + "\n}\n")


MONITOR = "train.monitor.csv"
"""The SB3 monitor file of a run's training env, in its run directory."""


def _monitor_rows(path: Path) -> list[tuple[float, int]]:
    """``(return, length)`` of each episode in an SB3 monitor file.

    A fresh monitor file starts with a JSON comment line and an ``r,l,t`` header;
    one that SB3 opened to append to a missing file (after a set-aside) has neither.
    """
    lines = [line for line in path.read_text().splitlines() if line and not line.startswith("#")]
    fieldnames = None if lines and lines[0].startswith("r,") else ["r", "l", "t"]
    return [(float(row["r"]), int(row["l"])) for row in csv.DictReader(lines, fieldnames=fieldnames)]


def training_episodes(run_dir: str | os.PathLike[str]) -> dict[str, list[Any]]:
    """Every training episode of the run: the env step it ended at, its return and length."""
    path = Path(run_dir) / MONITOR
    end_steps: list[int] = []
    returns: list[float] = []
    lengths: list[int] = []
    step = 0
    for ret, length in _monitor_rows(path) if path.exists() else []:
        step += length
        end_steps.append(step)
        returns.append(ret)
        lengths.append(length)
    return {"end_step": end_steps, "return": returns, "length": lengths}


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for package in ("dgac", "stable-baselines3", "torch", "gymnasium", "mujoco", "numpy"):
        try:
            out[package] = version(package)
        except PackageNotFoundError:
            out[package] = "not installed"
    return out


def collect(spec: RunSpec, run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The result of a complete run directory: config, evaluation curve, training episodes, timings."""
    run = Path(run_dir)
    rows = read_progress(run / "progress.csv")
    if not rows or int(rows[-1]["timesteps"]) < spec.train.steps:
        raise DgacError(f"{run} holds no complete run of {spec.train.steps} steps")
    # Every column by name, so columns other runs add (eval_success_rate) come along.
    columns = list(rows[0])
    curve = {c: [int(r[c]) if c in ("timesteps", "eval_episodes") else r[c] for r in rows] for c in columns}
    pretrain_file = run / "pretrain.json"
    pretrain_info = json.loads(pretrain_file.read_text()) if pretrain_file.exists() else {}
    wall = rows[-1]["wall_time_s"]
    steps = int(rows[-1]["timesteps"])
    return {
        "schema": RESULT_SCHEMA,
        "name": spec.name,
        "config": spec.config,
        "eval": curve,
        "train_episodes": training_episodes(run),
        "wall_time_s": wall,
        "env_steps": steps,
        "env_steps_per_s": steps / wall if wall > 0 else None,
        "pretrain_time_s": pretrain_info.get("pretrain_time_s"),
        "pretrain": {k: v for k, v in pretrain_info.items() if k != "pretrain_time_s"},
        "versions": _versions(),
        **_code_states(run),
    }


CODE_FILE = "code.json"
"""The run directory's record of the code version each start of the run executed."""


def record_code_state(run_dir: str | os.PathLike[str]) -> None:
    """Note the code version this start of the run executes, in ``run_dir/code.json``.

    The first start's is kept as ``started``; a resume under another version adds
    it to ``resumed``. The result file names them, not the version checked out when
    the run ends: a grid run from a checkout that moves on while it trains must name
    the code it was trained with.
    """
    path = Path(run_dir) / CODE_FILE
    state = git_state()
    recorded = _read_code_file(path) or {"started": state, "resumed": []}
    if state != recorded["started"] and state not in recorded["resumed"]:
        recorded["resumed"].append(state)
    _io.write_json(path, recorded)


def _read_code_file(path: Path) -> dict[str, Any] | None:
    try:
        recorded = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not (isinstance(recorded, dict) and "started" in recorded and isinstance(recorded.get("resumed"), list)):
        return None
    return recorded


def _code_states(run_dir: Path) -> dict[str, Any]:
    """``git`` (the version the run started with) and, if it was resumed under others, ``git_resumed``."""
    recorded = _read_code_file(run_dir / CODE_FILE)
    if recorded is None:
        # Without the file the run's start is unknown: the version checked out now.
        return {"git": git_state()}
    return {"git": recorded["started"], **({"git_resumed": recorded["resumed"]} if recorded["resumed"] else {})}


def git_state() -> dict[str, Any] | None:
    """The commit of the dgac source that is running and its modified files; None outside a git checkout.

    A grid's runs must all come from one code version; the report can only check
    that if every result file names it.
    """
    import subprocess

    src = Path(__file__).resolve().parents[2]

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=src, capture_output=True, text=True, check=True, timeout=30).stdout

    try:
        commit = git("rev-parse", "HEAD").strip()
        modified = [line[3:] for line in git("status", "--porcelain", "--", ".").splitlines() if line.strip()]
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "modified": modified}
