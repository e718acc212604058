"""The bench's local Ray instance: loopback only, and nothing of it outlives its driver."""

from __future__ import annotations

import ipaddress
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dgac.experiments.bench.ray_local import DRIVER_MARK, marked, reap

# A driver: a local instance running one long task; prints "ready" once the task runs.
_DRIVER = """
import sys, time
from pathlib import Path
import ray
from dgac.experiments.bench.ray_local import ray_session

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
    """``(local address, process name)`` of every TCP socket the processes listen on (from ``/proc``)."""
    addresses: dict[str, str] = {}  # socket inode -> local address
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A":  # TCP_LISTEN
                addresses[fields[9]] = _address(fields[1].split(":")[0])
    found = []
    for pid in pids:
        try:
            name = Path(f"/proc/{pid}/comm").read_text().strip()
            links = [os.readlink(fd) for fd in Path(f"/proc/{pid}/fd").iterdir()]
        except OSError:
            continue
        for link in links:
            inode = link[len("socket:[") : -1] if link.startswith("socket:[") else None
            if inode in addresses:
                found.append((addresses[inode], name))
    return found


def _loopback(address: str) -> bool:
    ip = ipaddress.ip_address(address)
    return ip.is_loopback or (ip.version == 6 and ip.ipv4_mapped is not None and ip.ipv4_mapped.is_loopback)


def _address(hex_address: str) -> str:
    """An address as ``/proc/net/tcp*`` writes it (32-bit words in host order) in the usual notation."""
    raw = bytes.fromhex(hex_address)
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4)) if sys.byteorder == "little" else raw
    return str(ipaddress.ip_address(words))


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
    assert all(_loopback(address) for address, _ in sockets), sockets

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
