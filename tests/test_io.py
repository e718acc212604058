"""Output checks before any work, and the one-writer-per-run-directory lock."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from dgac._io import HOLDER_NAME, _command_line, check_out_dir, check_out_file, run_lock
from dgac.errors import DgacError
from tests.conftest import on_readonly_fs, release

# Tries the lock once and prints the one-line error (or "locked").
_TRY = """
import sys
from dgac._io import run_lock
from dgac.errors import DgacError

try:
    with run_lock(sys.argv[1]):
        print("locked")
except DgacError as error:
    print(error)
"""


@pytest.fixture
def holder(tmp_path: Path, lock_holder: Callable[[Path], subprocess.Popen[str]]) -> subprocess.Popen[str]:
    """Another process holding ``tmp_path / 'run'``'s lock until released."""
    return lock_holder(tmp_path / "run")


def _try_in_other_process(directory: Path) -> str:
    return subprocess.run(
        [sys.executable, "-c", _TRY, str(directory)], capture_output=True, text=True, check=True
    ).stdout.strip()


def test_second_process_gets_one_line_error_naming_the_holder(tmp_path: Path, holder: subprocess.Popen[str]) -> None:
    run = tmp_path / "run"
    with pytest.raises(DgacError) as caught:
        with run_lock(run):
            pytest.fail("took a lock another process holds")
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"{run} is in use by pid {holder.pid} (")
    assert "-c" in message and message.endswith("; wait for it to finish or use another --out")
    # The holder is unaffected: it finishes its block and exits cleanly.
    assert release(holder) == 0
    assert (run / "holder-done").read_text() == "ok"
    assert not (run / HOLDER_NAME).exists()
    with run_lock(run):
        assert json.loads((run / HOLDER_NAME).read_text())["pid"] == os.getpid()


def test_lock_is_dropped_when_its_holder_is_killed(tmp_path: Path, holder: subprocess.Popen[str]) -> None:
    holder.send_signal(signal.SIGKILL)
    holder.wait(timeout=60)
    # The killed holder's name is still on disk, but the OS dropped its lock.
    assert (tmp_path / "run" / HOLDER_NAME).exists()
    with run_lock(tmp_path / "run"):
        assert json.loads((tmp_path / "run" / HOLDER_NAME).read_text())["pid"] == os.getpid()


def test_reentrant_in_one_process_and_exclusive_across_processes(tmp_path: Path) -> None:
    run = tmp_path / "run"
    with run_lock(run):
        with run_lock(run):
            assert "is in use by pid" in _try_in_other_process(run)
        # Leaving the inner block keeps the outer one's lock and holder record.
        expected = f"{run} is in use by pid {os.getpid()} ({_command_line()}); wait for it to finish or use another --out"
        assert _try_in_other_process(run) == expected
    assert _try_in_other_process(run) == "locked"


def test_directory_is_created_and_a_file_is_refused(tmp_path: Path) -> None:
    with run_lock(tmp_path / "a" / "b") as directory:
        assert directory == tmp_path / "a" / "b" and directory.is_dir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(DgacError, match=rf"^--out {tmp_path}/file is a file, not a directory; pass another --out$"):
        with run_lock(tmp_path / "file"):
            pass


def test_check_out_dir_accepts_new_and_existing_directories_and_creates_nothing(tmp_path: Path) -> None:
    assert check_out_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()
    assert check_out_dir(tmp_path) == tmp_path
    assert list(tmp_path.iterdir()) == []  # the write probe leaves nothing behind


def test_check_out_dir_refuses_a_file_and_a_path_under_a_file(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(DgacError, match=rf"^--out {tmp_path}/file is a file, not a directory; pass another --out$"):
        check_out_dir(tmp_path / "file")
    with pytest.raises(DgacError, match=rf"^cannot create --out {tmp_path}/file/run: {tmp_path}/file is a file; pass another --out$"):
        check_out_dir(tmp_path / "file" / "run")


def test_check_out_file_refuses_a_directory_an_existing_file_and_a_path_under_a_file(tmp_path: Path) -> None:
    with pytest.raises(DgacError, match=rf"^--out {tmp_path} is a directory; pass a file path, e.g. {tmp_path}/model.zip$"):
        check_out_file(tmp_path)
    (tmp_path / "m.zip").write_text("old")
    with pytest.raises(DgacError, match=r"m.zip exists; pass --overwrite to replace it, or another --out$"):
        check_out_file(tmp_path / "m.zip")
    assert check_out_file(tmp_path / "m.zip", overwrite=True) == tmp_path / "m.zip"
    assert (tmp_path / "m.zip").read_text() == "old"
    with pytest.raises(DgacError, match=r"m.zip is a file; pass another --out$"):
        check_out_file(tmp_path / "m.zip" / "x.zip", overwrite=True)


_CHECK_RO = """
import sys
from dgac._io import check_out_dir, check_out_file, run_lock
from dgac.errors import DgacError

for check in (check_out_dir, check_out_file, run_lock):
    try:
        result = check(sys.argv[1] + "/run")
        if check is run_lock:
            result.__enter__()
        print("accepted")
    except DgacError as error:
        print(error)
"""


def test_a_read_only_filesystem_is_refused_in_one_line(tmp_path: Path) -> None:
    done = on_readonly_fs([sys.executable, "-c", _CHECK_RO, "{ro}"], tmp_path)
    assert done.returncode == 0, done.stderr
    ro = tmp_path / "readonly"
    assert done.stdout.splitlines() == [
        f"cannot write --out {ro}/run: {ro}: Read-only file system; pass another --out",
        f"cannot write --out {ro}/run: {ro}: Read-only file system; pass another --out",
        f"cannot write --out {ro}/run: {ro}: Read-only file system; pass another --out",
    ]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes in any directory, whatever its mode")
def test_a_directory_without_write_permission_is_refused(tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    with pytest.raises(DgacError, match=r"Permission denied; pass another --out$"):
        check_out_dir(locked / "run")


def test_the_public_writers_replace_a_file_whole_or_not_at_all(tmp_path: Path) -> None:
    from dgac.io import atomic_path, write_json, write_text

    target = tmp_path / "results" / "seed0.json"
    write_json(target, {"seed": 0, "env_id": "Hopper-v5"})
    assert target.read_text() == '{\n  "env_id": "Hopper-v5",\n  "seed": 0\n}\n'
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed mid-write")
    assert json.loads(target.read_text()) == {"env_id": "Hopper-v5", "seed": 0}
    write_text(target, "done\n")
    assert target.read_text() == "done\n"
    assert sorted(p.name for p in target.parent.iterdir()) == ["seed0.json"]
