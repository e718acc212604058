"""The benchmark grid on Ray: one task per unfinished run (``num_cpus`` = ``cpus_per_run``), resumable.

Ray does all the scheduling. Locally Ray starts on this machine with ``cpus``
CPUs (one run per core by default), listening on 127.0.0.1 only and gone with the
driver (:mod:`~dgac.experiments.bench.ray_local`); with ``address`` the tasks go
to an existing cluster, whose nodes must have dgac installed and see the same paths.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from dgac.errors import DgacError
from dgac.experiments.bench.execution import run_one
from dgac.experiments.bench.grid import BenchSettings, RunSpec, plan
from dgac.experiments.bench.results import is_finished


@dataclass(frozen=True, kw_only=True)
class BenchOutcome:
    """What :func:`run_bench` did.

    Attributes:
        skipped: Runs already finished before this call.
        completed: Runs this call finished.
        failed: ``(run, one-line reason)`` of the runs that raised.
    """

    skipped: list[str]
    completed: list[str]
    failed: list[tuple[str, str]]


def _label(spec: RunSpec) -> str:
    return f"{spec.train.env_id}/{spec.name}"


def run_bench(
    settings: BenchSettings,
    *,
    results_dir: str | os.PathLike[str],
    runs_dir: str | os.PathLike[str],
    cpus: int | None = None,
    cpus_per_run: int = 1,
    address: str | None = None,
    on_event: Callable[[str], None] | None = None,
    allow_env_mismatch: bool = False,
) -> BenchOutcome:
    """Run every unfinished run of the grid as a Ray task and wait for all of them.

    Args:
        settings: The grid.
        results_dir: Result files go to ``results_dir/<env>/<run>.json``.
        runs_dir: Run directories go to ``runs_dir/<env>/<run>/``.
        cpus: CPUs of the local Ray instance (default: all of this machine's).
        cpus_per_run: ``num_cpus`` of each run's task (and its PyTorch threads).
        address: An existing Ray cluster to submit to instead of a local instance.
        on_event: Called with a line for each run skipped, finished or failed.
        allow_env_mismatch: Accept demonstrations recorded in another env whose
            spaces match.
    """
    if cpus_per_run <= 0:
        raise DgacError(f"cpus_per_run must be positive, got {cpus_per_run}")
    if cpus is not None and cpus <= 0:
        raise DgacError(f"cpus must be positive, got {cpus}")
    if cpus is not None and address is not None:
        raise DgacError("--cpus sizes a local Ray instance; an existing cluster (--address) has its own")
    say = on_event or (lambda _line: None)
    specs = plan(settings, results_dir=results_dir, runs_dir=runs_dir, allow_env_mismatch=allow_env_mismatch)
    todo: list[RunSpec] = []
    skipped: list[str] = []
    for spec in specs:
        if is_finished(spec):
            skipped.append(_label(spec))
        else:
            todo.append(spec)
    say(f"{len(specs)} runs in the grid: {len(skipped)} finished already, {len(todo)} to run")
    if not todo:
        return BenchOutcome(skipped=skipped, completed=[], failed=[])
    completed, failed = _dispatch(todo, cpus=cpus, cpus_per_run=cpus_per_run, address=address, say=say)
    return BenchOutcome(skipped=skipped, completed=completed, failed=failed)


def _dispatch(
    todo: Sequence[RunSpec],
    *,
    cpus: int | None,
    cpus_per_run: int,
    address: str | None,
    say: Callable[[str], None],
) -> tuple[list[str], list[tuple[str, str]]]:
    """Submit one Ray task per run and wait for them as they finish (Ray schedules)."""
    import ray  # lazily: `import dgac` must not pull Ray in

    from dgac.experiments.bench.ray_local import ray_session

    if ray.is_initialized():
        session: contextlib.AbstractContextManager[None] = contextlib.nullcontext()  # the caller's own
    else:
        env_vars = {"OMP_NUM_THREADS": str(cpus_per_run)}
        if os.environ.get("PYTHONPATH"):
            # Absolute, since Ray's workers do not start in this directory.
            paths = os.environ["PYTHONPATH"].split(os.pathsep)
            env_vars["PYTHONPATH"] = os.pathsep.join(os.path.abspath(p) for p in paths if p)
        kwargs: dict[str, Any] = {"runtime_env": {"env_vars": env_vars}, "log_to_driver": False}
        if address is None:
            kwargs["num_cpus"] = cpus or os.cpu_count() or 1
        session = ray_session(address=address, **kwargs)
    with session:
        return _wait_for_runs(ray, todo, cpus_per_run=cpus_per_run, say=say)


def _wait_for_runs(
    ray: Any, todo: Sequence[RunSpec], *, cpus_per_run: int, say: Callable[[str], None]
) -> tuple[list[str], list[tuple[str, str]]]:
    """Submit one Ray task per run and collect them as they finish."""
    task = ray.remote(num_cpus=cpus_per_run, max_retries=0)(run_one)
    pending = {task.remote(spec, threads=cpus_per_run): spec for spec in todo}
    completed: list[str] = []
    failed: list[tuple[str, str]] = []
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        spec = pending.pop(ready[0])
        try:
            result = ray.get(ready[0])
        except Exception as exc:  # noqa: BLE001  (a failed run must not stop the others)
            reason = _reason(exc)
            failed.append((_label(spec), reason))
            say(f"FAILED {_label(spec)}: {reason} (run directory: {spec.run_dir})")
            continue
        completed.append(_label(spec))
        final = result["eval"]["eval_mean_return"][-1]
        rate = result["env_steps_per_s"]
        say(
            f"done {_label(spec)}: return {final:.1f} after {result['env_steps']} steps, "
            f"{rate:.0f} env steps/s ({len(completed) + len(failed)}/{len(todo)})"
        )
    return completed, failed


def _reason(exc: BaseException) -> str:
    """The last line of a (possibly Ray-wrapped) exception."""
    cause = getattr(exc, "cause", None)
    text = str(cause if cause is not None else exc).strip().splitlines()
    return text[-1] if text else type(exc).__name__
