"""PyBullet, imported and connected without its console banners.

PyBullet's C code prints "pybullet build time: ..." (to file descriptor 2) when it
is imported and "argv[0]=" (to fd 1) when a client connects, bypassing Python's
``sys.stdout``/``sys.stderr``. They would end up in every ``dgac`` command's output
and in recorded logs, so we point both descriptors at the null device around those
two calls and flush C's stdio buffers before restoring them. A Python exception
raised inside is not lost: it propagates and is printed after the block.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


def _flush_c_stdio() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C library handle (e.g. Windows): nothing buffered to drop
        pass


@contextlib.contextmanager
def silenced_c_output() -> Iterator[None]:
    """Discard what C code writes to file descriptors 1 and 2 inside the block."""
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no such descriptors (a detached process): nothing to silence
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    _flush_c_stdio()
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        _flush_c_stdio()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (devnull, *saved):
            os.close(fd)


with silenced_c_output():
    import pybullet
    from pybullet_utils import bullet_client


def direct_client() -> bullet_client.BulletClient:
    """A new PyBullet client in DIRECT mode (no GUI), connected quietly."""
    with silenced_c_output():
        return bullet_client.BulletClient(connection_mode=pybullet.DIRECT)


__all__ = ["bullet_client", "direct_client", "pybullet", "silenced_c_output"]
