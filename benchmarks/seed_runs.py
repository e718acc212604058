"""Shared by the per-seed CLI benchmarks (``teach_seeds.py``, ``fine_tuning.py``): options, logged runs, the report.

Imported from scripts run from the repository root (this folder is on ``sys.path``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from dgac.io import write_text


def dgac_command() -> str:
    """The ``dgac`` entry point beside the running interpreter (the project's venv)."""
    return str(Path(sys.executable).with_name("dgac"))


def seed_parser(description: str, *, jobs: int) -> argparse.ArgumentParser:
    """The options every per-seed benchmark takes: demos, env, seeds, steps, jobs, out."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--demos", required=True)
    parser.add_argument("--env", required=True)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--jobs", type=int, default=jobs)
    parser.add_argument("--out", required=True)
    return parser


def run_logged(cmd: list[str], done: Path, log: Path) -> None:
    """Run ``cmd`` with its output in ``log``, unless ``done`` exists (a finished run is skipped)."""
    if done.exists():
        return
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("w") as handle:
        subprocess.run(cmd, check=True, stdout=handle, stderr=subprocess.STDOUT)


def run_seeds(seeds: Iterable[int], jobs: int, run_seed: Callable[[int], None]) -> None:
    """``run_seed`` for every seed, ``jobs`` at a time."""
    with ThreadPoolExecutor(jobs) as pool:
        list(pool.map(run_seed, seeds))


def write_report(out: str | Path, text: str) -> None:
    """Write ``out/REPORT.md`` atomically (temp file, then rename) and print it."""
    write_text(Path(out) / "REPORT.md", text)
    print(text)


def command_line(script: str) -> str:
    """The command that ran this benchmark, for its report."""
    return " ".join([f"python benchmarks/{script}", *sys.argv[1:]])
