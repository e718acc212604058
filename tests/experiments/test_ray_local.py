"""The bench's local Ray instance: loopback only, and nothing of it outlives its driver."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dgac.experiments.ray_local import DRIVER_MARK, marked, reap

# A driver: a local instance running one long task; prints "ready" once the task runs.
_DRIVER = """
import sys, time
from pathlib import Path
import ray
from dgac.experiments.ray_local import ray_session

flag = Path(sys.argv[1])

@ray.remote
def long_task():
    flag.write_text("running")
    time.sleep(600)

with ray_session(num_cpus=1, log_to_driver=False):
    ref = long_task.remote()
    while not flag.exists():
        time.sleep(0.1)
    print("ready", flush=True)
    ray.get(ref)
"""


def _wait_until_gone(pids: list[int], timeout: float = 60.0) -> list[int]:
    """Poll until none of ``pids`` is alive (or a zombie); those left at the timeout."""
    deadline = time.monotonic() + timeout
    while True:
        alive = [pid for pid in pids if _alive(pid)]
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.2)


def _descendants(root: int) -> list[int]:
    """Every process below ``root`` in the process tree, found through ``/proc``."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    found, todo = [], [root]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()[:200]
    except OSError:
        return "?"


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _listening(pids: set[int]) -> list[tuple[str, str]]:
    """``(local address, process name)`` of every TCP socket the processes listen on (``ss -ltnp``)."""
    out = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, check=True).stdout
    found = []
    for line in out.splitlines():
        fields = line.split()
        for name, pid in re.findall(r'\("([^"]+)",pid=(\d+),', line):
            if int(pid) in pids:
                found.append((fields[3].rsplit(":", 1)[0], name))
    return found


@pytest.fixture
def driver(tmp_path: Path) -> subprocess.Popen[str]:
    pytest.importorskip("ray")
    if not Path("/proc/self/environ").exists():
        pytest.skip("needs /proc to find the instance's processes")
    proc = subprocess.Popen(
        [sys.executable, "-c", _DRIVER, str(tmp_path / "running")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if line != "ready\n":
        proc.kill()
        pytest.fail(f"the driver did not start: {line!r} {proc.communicate()[1][-2000:]}")
    yield proc
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    reap(proc.pid)


@pytest.mark.skipif(shutil.which("ss") is None, reason="needs ss(8) to list listening sockets")
def test_a_local_instance_listens_on_loopback_only_and_goes_with_a_terminated_driver(
    driver: subprocess.Popen[str],
) -> None:
    # The GCS server, the raylet, the agents and the task's worker, at least (and the reaper).
    instance = _descendants(driver.pid)
    assert len(instance) >= 5
    assert set(marked(driver.pid)) <= set(instance)
    sockets = _listening({driver.pid, *instance})
    names = {name for _, name in sockets}
    assert {"gcs_server", "raylet"} <= names, sockets
    assert {address for address, _ in sockets} <= {"127.0.0.1", "[::ffff:127.0.0.1]", "[::1]"}, sockets

    driver.send_signal(signal.SIGTERM)
    _, err = driver.communicate(timeout=120)
    # SIGTERM became a KeyboardInterrupt, so ray.shutdown() ran (an uncaught one ends Python as SIGINT would).
    assert driver.returncode == -signal.SIGINT and "KeyboardInterrupt" in err
    assert _wait_until_gone(instance) == []


def test_nothing_of_a_local_instance_outlives_a_killed_driver(driver: subprocess.Popen[str]) -> None:
    instance = _descendants(driver.pid)
    assert len(instance) >= 5
    driver.send_signal(signal.SIGKILL)  # no cleanup of its own runs: the reaper sweeps
    driver.wait(timeout=60)
    left = _wait_until_gone(instance)
    assert left == [], [(pid, _cmdline(pid)) for pid in left]


def test_reap_kills_only_the_processes_marked_for_its_driver() -> None:
    if not Path("/proc/self/environ").exists():
        pytest.skip("needs /proc")
    fake_driver = 2**22 + 12345  # above the usual pid_max: no real process has it
    sleep = [sys.executable, "-c", "import time; time.sleep(600)"]
    ours = subprocess.Popen(sleep, env={**os.environ, DRIVER_MARK: str(fake_driver)})
    others = subprocess.Popen(sleep, env={**os.environ, DRIVER_MARK: str(fake_driver + 1)})
    unmarked = subprocess.Popen(sleep)
    try:
        deadline = time.monotonic() + 60
        while ours.pid not in marked(fake_driver) and time.monotonic() < deadline:
            time.sleep(0.05)  # until the child has exec'd with its environment
        assert marked(fake_driver) == [ours.pid]
        assert reap(fake_driver) == [ours.pid]
        assert ours.wait(timeout=60) == -signal.SIGKILL
        assert others.poll() is None and unmarked.poll() is None
    finally:
        for proc in (ours, others, unmarked):
            proc.kill()
            proc.wait()
