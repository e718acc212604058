"""Fixtures of the studio tests: a workspace, a studio fast enough for tests, and waiting for an episode."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from dgac.studio.session import LiveSession
from dgac.studio.workspace import Workspace

FAST_PACE = 1000.0
"""Steps per second for tests: as fast as the machine goes (the page's pace is a person's)."""
WAIT_SECONDS = 120.0
"""A guard against a hung test, not a timing assertion."""


def wait_for(condition: Callable[[], bool], what: str, timeout: float = WAIT_SECONDS) -> None:
    """Poll ``condition`` until it holds; fail naming ``what`` if it never does."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.02)


@pytest.fixture
def workspace(tmp_path: Path) -> Workspace:
    return Workspace(tmp_path / "studio")


@pytest.fixture
def session(workspace: Workspace) -> Iterator[LiveSession]:
    live = LiveSession(workspace, pace=FAST_PACE)
    yield live
    live.close()


def wait_idle(session: LiveSession) -> dict:
    """Wait until the running episode ends; the final status."""
    wait_for(lambda: session.status().get("mode") == "idle", "the episode to end")
    return session.status()
