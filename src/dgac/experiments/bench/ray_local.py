"""A Ray session for the bench: a local instance on loopback only, gone with its driver.

``ray.init()`` without an address starts a Ray instance on this machine: a GCS
server, a raylet, agents and worker processes, each listening on TCP ports.
:func:`ray_session` starts it so that

- every one of those ports is on 127.0.0.1, not on every interface (see
  :func:`_loopback_only` for how);
- it does not outlive its driver: ``ray.shutdown()`` runs on a normal exit, an
  exception, Ctrl-C, SIGTERM and SIGHUP; and a small reaper process, which the
  driver's death wakes even by SIGKILL, kills whatever of the instance is left
  (Ray's agents otherwise linger for a minute or more, retrying a dead GCS).

With an address it only connects to that cluster, which is someone else's to run.
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

from dgac.errors import DgacError

LOOPBACK_SWITCH = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
"""Ray's switch between a multi-node cluster and one machine on loopback (``0``: loopback)."""

DRIVER_MARK = "DGAC_RAY_DRIVER"
"""Set to the driver's pid in the environment of every process of a local instance, for the reaper."""


@contextlib.contextmanager
def ray_session(*, address: str | None = None, **init_kwargs: Any) -> Iterator[None]:
    """``ray.init`` for the block, ``ray.shutdown`` after it, whatever ends it.

    Args:
        address: An existing Ray cluster to connect to; ``None`` starts a local
            instance, on loopback only and reaped with this process.
        init_kwargs: Further ``ray.init`` arguments (``num_cpus``, ``runtime_env``, ...).

    Raises:
        DgacError: The local instance came up on an address other machines can reach.
    """
    import ray  # lazily: `import dgac` must not pull Ray in

    with contextlib.ExitStack() as stack:
        # Before ray.init, so that a SIGTERM while Ray starts still shuts it down.
        rearm = stack.enter_context(_interrupted_by_terminate())
        if address is not None:
            stack.callback(ray.shutdown)
            ray.init(address=address, **init_kwargs)
        else:
            stack.enter_context(_reaper(os.getpid()))
            stack.callback(ray.shutdown)  # runs first on the way out, then the reaper sweeps
            # SPT_NOENV: Ray's setproctitle otherwise overwrites the start of each
            # process's environment with its title, and the mark with it.
            with _loopback_only(), _environ({DRIVER_MARK: str(os.getpid()), "SPT_NOENV": "1"}):
                ray.init(include_dashboard=False, **init_kwargs)
            _check_loopback(ray.util.get_node_ip_address())
        # ray.init installs its own SIGTERM handler, which aborts the process
        # without running any cleanup: put ours back.
        rearm()
        yield


@contextlib.contextmanager
def _environ(values: dict[str, str]) -> Iterator[None]:
    """``os.environ.update(values)`` for the block (the processes started in it keep them)."""
    old = {name: os.environ.get(name) for name in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for name, value in old.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


@contextlib.contextmanager
def _loopback_only() -> Iterator[None]:
    """While Ray starts here, make 127.0.0.1 its node address, so that it listens on loopback only.

    Ray binds its servers (GCS, raylet, the workers' gRPC servers, the runtime-env
    agent) to the node address. On Linux it takes the machine's outward address,
    even when ``ray.init`` is given ``_node_ip_address="127.0.0.1"`` (which it
    resolves away from loopback), and its gRPC servers then listen on every
    interface. Its one switch to loopback is the one it sets by default on macOS
    and Windows, read into ``ray._private.ray_constants`` when Ray is imported and
    from the environment by every process that ``ray.init`` starts: both are set
    while it starts, then restored. :func:`_check_loopback` checks the outcome.
    """
    from ray._private import ray_constants

    old_constant = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        with _environ({LOOPBACK_SWITCH: "0"}):
            yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = old_constant


def _check_loopback(node_ip: str) -> None:
    """Refuse a local Ray instance that came up on an outward address (a Ray that ignores the switch)."""
    if not ipaddress.ip_address(node_ip).is_loopback:
        raise DgacError(
            f"the local Ray instance came up on {node_ip}, not on loopback, so other machines could reach it; "
            "this Ray version ignores its loopback switch: use the ray version pyproject.toml names, or give --address"
        )


@contextlib.contextmanager
def _interrupted_by_terminate() -> Iterator[Callable[[], None]]:
    """Turn SIGTERM and SIGHUP into KeyboardInterrupt for the block, so that its cleanup runs.

    Python's default for both is to exit at once, without running ``finally``
    blocks. Yields a function that installs the handlers again (after a library
    replaced them); the block's end restores the ones found at its start.
    """
    signals = (signal.SIGTERM, signal.SIGHUP)
    if threading.current_thread() is not threading.main_thread():
        yield lambda: None  # handlers can only be set from the main thread
        return

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)

    def arm() -> None:
        for sig in signals:
            signal.signal(sig, interrupt)

    previous = {sig: signal.getsignal(sig) for sig in signals}
    arm()
    try:
        yield arm
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def _reaper(driver_pid: int) -> Iterator[None]:
    """A process that, once the block ends or this process dies, kills what is left of its Ray instance.

    It waits on a pipe whose only writer is this process, so the kernel wakes it
    when this process exits however it exits (SIGKILL included); it then kills
    every process whose environment marks it as started for ``driver_pid``
    (:data:`DRIVER_MARK`). In its own session, so that a Ctrl-C meant for the
    driver does not stop it before it has swept.
    """
    reaper = subprocess.Popen(
        [sys.executable, "-m", "dgac.experiments.bench.ray_local", str(driver_pid)],
        stdin=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        yield
    finally:
        assert reaper.stdin is not None
        reaper.stdin.close()
        reaper.wait()


def marked(driver_pid: int) -> list[int]:
    """The processes whose environment marks them as started for ``driver_pid``, but the driver.

    Linux only (``/proc``); elsewhere none are found.
    """
    mark = f"{DRIVER_MARK}={driver_pid}".encode()
    try:
        pids = [int(name) for name in os.listdir("/proc") if name.isdigit()]
    except OSError:
        return []
    found = []
    for pid in pids:
        if pid in (os.getpid(), driver_pid):
            continue
        try:
            with open(f"/proc/{pid}/environ", "rb") as handle:
                if mark in handle.read().split(b"\0"):
                    found.append(pid)
        except OSError:
            continue  # gone meanwhile, or not ours to read
    return found


def reap(driver_pid: int) -> list[int]:
    """Kill (SIGKILL) every process :func:`marked` for ``driver_pid``; their pids."""
    killed = []
    for pid in marked(driver_pid):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
    return killed


if __name__ == "__main__":
    # The reaper: wait until the driver closes the pipe or dies, then sweep.
    sys.stdin.buffer.read()
    reap(int(sys.argv[1]))
