"""Atomic file writes and run-directory locks shared by every package.

Every file the library writes goes through here, so that an interrupted run never
leaves a half-written model, dataset or CSV behind: we write to a temporary file in
the same directory and ``os.replace`` it over the target (atomic on POSIX). A run
directory has one writer at a time: :func:`run_lock`.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shlex
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import filelock

from dgac.errors import DgacError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# mkstemp creates files readable by their owner only; finished files get the usual
# permissions (0666 less the umask), as a plain open() would give them.
_FILE_MODE = 0o666 & ~_umask()


NO_SPACE_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})
"""``errno`` values of a write that found no room: a full disk, a file-size limit, a quota."""


def no_space_error(exc: BaseException) -> OSError | None:
    """The out-of-space ``OSError`` behind ``exc`` (itself, or what it was raised from or during), if any."""
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        if isinstance(current, OSError) and current.errno in NO_SPACE_ERRNOS:
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


@contextlib.contextmanager
def _no_space_is_one_line(target: Path) -> Iterator[None]:
    """Turn a write that ran out of room into a one-line :class:`DgacError` (the target is untouched)."""
    try:
        yield
    except Exception as exc:
        full = no_space_error(exc)
        if full is None:
            raise
        raise DgacError(
            f"disk full or file too large writing {target}: {full.strerror or full}; {target.name} was left as it "
            "was: free some space (or raise the file-size limit) and run again"
        ) from exc


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path next to ``target``; rename it onto ``target`` on success.

    A write that runs out of room (full disk, file-size limit, quota) leaves
    ``target`` as it was and raises a one-line :class:`DgacError`.

    Args:
        target: The final path.
        suffix: Suffix for the temporary file (some writers, such as SB3's ``save``,
            append ``.zip`` unless the name already ends with it).
    """
    target = Path(target)
    with _no_space_is_one_line(target):
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix or ".tmp", dir=target.parent)
        os.close(fd)
        tmp = Path(tmp_name)
        try:
            yield tmp
            os.chmod(tmp, _FILE_MODE)
            os.replace(tmp, target)
        finally:
            if tmp.exists():
                tmp.unlink()


def write_text(target: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json(target: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``target`` atomically."""
    write_text(target, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def save_zip(target: str | os.PathLike[str], save: Callable[[Path], None]) -> None:
    """Call ``save(tmp)`` for a temporary ``.zip`` path, then move it onto ``target``.

    Args:
        target: Final path of the archive (SB3 models and replay buffers).
        save: A writer such as ``model.save``.
    """
    with atomic_path(target, suffix=".zip") as tmp:
        save(tmp)


@contextlib.contextmanager
def atomic_dir(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a fresh temporary directory; on success it replaces ``target`` whole.

    Used for Minari datasets, which are directories.
    """
    target = Path(target).absolute()
    with _no_space_is_one_line(target):
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
        try:
            yield tmp
            os.chmod(tmp, 0o777 & ~_umask())
            if target.exists():
                old = target.with_name(f".{target.name}.old")
                if old.exists():
                    shutil.rmtree(old)
                os.replace(target, old)
                os.replace(tmp, target)
                shutil.rmtree(old)
            else:
                os.replace(tmp, target)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp)


def _check_writable(directory: Path, target: Path, option: str, what: str) -> None:
    """Refuse ``target`` unless ``directory``, or its nearest existing ancestor, is a directory we can write in."""
    ancestor = directory
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise DgacError(f"cannot create {what} {target}: {ancestor} is a file; pass another {option}")
    try:
        # Unnamed where the OS allows it (O_TMPFILE), and removed on close anyway.
        with tempfile.TemporaryFile(dir=ancestor):
            pass
    except OSError as error:
        raise DgacError(f"cannot write {what} {target}: {ancestor}: {error.strerror}; pass another {option}") from None


def check_out_dir(path: str | os.PathLike[str], *, option: str = "--out", what: str | None = None) -> Path:
    """Refuse, before any work, a run directory that cannot be written; create nothing.

    Args:
        path: The directory (new, or an existing one to resume in).
        option: The command-line option it came from, for the message.
        what: What ``path`` is, for the message, where it is not ``option``'s value itself.

    Returns:
        ``path`` as an absolute path.

    Raises:
        DgacError: ``path`` is a file, lies under a file, or is on a read-only
            filesystem or in a directory we may not write in.
    """
    path = Path(path).absolute()
    what = what or option
    if path.exists() and not path.is_dir():
        raise DgacError(f"{what} {path} is a file, not a directory; pass another {option}")
    _check_writable(path, path, option, what)
    return path


def check_out_file(path: str | os.PathLike[str], *, overwrite: bool = False, option: str = "--out") -> Path:
    """Refuse, before any work, an output file that cannot be written, or exists (unless ``overwrite``).

    Args:
        path: The file to write.
        overwrite: Whether an existing file may be replaced.
        option: The command-line option it came from, for the message.

    Returns:
        ``path`` as an absolute path.

    Raises:
        DgacError: ``path`` is a directory, exists without ``overwrite``, or cannot
            be created (its directory is a file, read-only, or not ours to write).
    """
    path = Path(path).absolute()
    if path.is_dir():
        raise DgacError(f"{option} {path} is a directory; pass a file path, e.g. {path / 'model.zip'}")
    if path.exists() and not overwrite:
        raise DgacError(f"{option} {path} exists; pass --overwrite to replace it, or another {option}")
    _check_writable(path.parent, path, option, option)
    return path


LOCK_NAME = ".lock"
"""The lock file :func:`run_lock` holds in a run directory."""

HOLDER_NAME = ".lock.holder"
"""JSON beside the lock naming the process that holds it (pid and command line)."""


def _command_line() -> str:
    argv = [Path(sys.argv[0]).name, *sys.argv[1:]] if sys.argv and sys.argv[0] else ["python"]
    line = shlex.join(argv)
    return line if len(line) <= 200 else line[:197] + "..."


def _holder(directory: Path) -> str:
    try:
        info = json.loads((directory / HOLDER_NAME).read_text(encoding="utf-8"))
        return f"pid {int(info['pid'])} ({info['command']})"
    except (OSError, ValueError, KeyError, TypeError):
        # The holder has taken the lock but not yet written its name: the lock
        # itself is what counts.
        return "another process"


@contextlib.contextmanager
def run_lock(directory: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold ``directory``'s lock for the block: one writer per run directory.

    The lock is an OS file lock on ``directory/.lock`` (via ``filelock``), so the
    kernel drops it when its process dies, even by ``kill -9``; nothing stale is left
    to clean up. It does not wait: if another process holds it this raises at once.
    It is re-entrant within a thread of one process, so ``teach`` can hold it and
    call ``train`` on the same directory, which takes it again.

    Args:
        directory: The run directory; checked with :func:`check_out_dir`, then
            created if missing (validate settings first).

    Yields:
        The directory, as an absolute path.

    Raises:
        DgacError: ``directory`` cannot be a run directory (a file, read-only), or
            another process holds the lock; the message names its pid and command line.
    """
    directory = check_out_dir(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise DgacError(f"cannot create {directory}: {error.strerror}; pass another --out") from None
    # One instance per lock path (is_singleton), so that nested run_lock calls share a
    # re-entrant counter; every call passes the same arguments, as filelock requires.
    lock = filelock.FileLock(directory / LOCK_NAME, timeout=0, is_singleton=True)
    try:
        lock.acquire()
    except filelock.Timeout:
        raise DgacError(
            f"{directory} is in use by {_holder(directory)}; wait for it to finish or use another --out"
        ) from None
    except OSError as error:
        raise DgacError(f"cannot lock {directory}: {error.strerror}; pass another --out") from None
    outermost = lock.lock_counter == 1
    try:
        if outermost:
            write_json(directory / HOLDER_NAME, {"pid": os.getpid(), "command": _command_line()})
        yield directory
    finally:
        if outermost:
            with contextlib.suppress(OSError):
                (directory / HOLDER_NAME).unlink()
        lock.release()
