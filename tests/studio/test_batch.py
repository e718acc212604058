"""Teacher batches: N teacher episodes recorded in a child process land in the episode list, as the button's would."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from dgac.errors import DgacError
from dgac.studio.batch import BATCH_DIR, TeacherBatch, main, record_teacher_episodes
from dgac.studio.session import LiveSession
from dgac.studio.workspace import Conflict, Workspace
from tests.studio.conftest import wait_for, wait_idle


@pytest.fixture
def batch(workspace: Workspace, session: LiveSession) -> Iterator[TeacherBatch]:
    made = TeacherBatch(workspace, session)
    yield made
    made.close()


def _waiting_child(**_: object) -> list[str]:
    """A child that records nothing and waits until it is interrupted."""
    return [sys.executable, "-c", "import time\nwhile True: time.sleep(0.05)"]


def _failing_child(**_: object) -> list[str]:
    return [sys.executable, "-c", "import sys; print('dgac: error: the env is broken'); sys.exit(2)"]


def _wait_batch(batch: TeacherBatch) -> dict:
    wait_for(lambda: batch.status()["state"] != "running", "the teacher batch to end")
    return batch.status()


def test_a_batch_records_exactly_what_the_teacher_button_records(
    batch: TeacherBatch, session: LiveSession, workspace: Workspace
) -> None:
    session.reset("static", 4)
    session.teacher()
    wait_idle(session)
    session.reset("static", 3)
    started = batch.start(2)
    assert (started["state"], started["task"], started["seed"], started["episodes"]) == ("running", "static", 3, 2)
    assert session.status()["mode"] == "batch"
    final = _wait_batch(batch)
    assert (final["state"], final["done"], final["episode_ids"], final["message"]) == ("done", 2, [2, 3], "")
    button, first, second = (workspace.load_episode("static", n) for n in (1, 2, 3))
    assert [(e.info.source, e.info.seed) for e in (button, first, second)] == [("teacher", 4), ("teacher", 3), ("teacher", 4)]
    # The batch's episode at seed 4 is the button's, array for array: same teacher, same noise, same env.
    for name in ("observations", "actions", "rewards"):
        np.testing.assert_array_equal(getattr(second, name), getattr(button, name))
    assert (second.terminated, second.truncated) == (button.terminated, button.truncated)
    assert {**second.info.as_dict(), "id": 1} == button.info.as_dict()
    assert not np.array_equal(first.actions, second.actions)
    # The live view is free again, at the seed after the batch's last episode; the staging folder is gone.
    status = session.status()
    assert (status["mode"], status["task"], status["seed"]) == ("idle", "static", 5)
    assert list((workspace.root / BATCH_DIR).iterdir()) == []


def test_cancel_keeps_the_finished_episodes_and_moves_the_seed_past_them(
    batch: TeacherBatch, session: LiveSession, workspace: Workspace
) -> None:
    session.reset("moving", 10)
    batch.start(1000)
    wait_for(lambda: batch.status()["done"] >= 1, "the first episode of the batch")
    cancelled = batch.cancel()
    done = cancelled["done"]
    assert cancelled["state"] == "cancelled" and 1 <= done < 1000
    assert cancelled["message"] == f"cancelled after {done} of 1000 episodes; they stay in the list"
    episodes = workspace.episodes("moving")
    assert [(e.id, e.source, e.seed, e.steps) for e in episodes] == [(i + 1, "teacher", 10 + i, 200) for i in range(done)]
    assert cancelled["episode_ids"] == [e.id for e in episodes]
    assert (session.status()["mode"], session.status()["seed"]) == ("idle", 10 + done)
    assert list((workspace.root / BATCH_DIR).iterdir()) == []
    with pytest.raises(Conflict, match="no teacher batch is recording; nothing to cancel"):
        batch.cancel()


def test_while_a_batch_records_the_live_view_and_a_second_batch_are_refused(
    workspace: Workspace, session: LiveSession
) -> None:
    batch = TeacherBatch(workspace, session, command_factory=_waiting_child)
    try:
        session.reset("static", 7)
        batch.start(5)
        with pytest.raises(Conflict) as second:
            batch.start(3)
        assert str(second.value) == "a teacher batch is recording (0 of 5); wait for it or cancel it before starting another"
        for action in (session.record, session.teacher, lambda: session.reset("static", 1), session.stop, session.discard):
            with pytest.raises(Conflict, match="while a teacher batch records; wait for it or press Cancel batch"):
                action()
        cancelled = batch.cancel()
        assert (cancelled["state"], cancelled["done"]) == ("cancelled", 0)
        # Nothing recorded: the seed stays where the batch would have started.
        assert (session.status()["mode"], session.status()["seed"]) == ("idle", 7)
        assert workspace.episodes("static") == []
    finally:
        batch.close()


def test_a_batch_is_refused_while_the_live_view_records_and_for_a_bad_count(workspace: Workspace) -> None:
    # One step a second, so the recording is still going when the batch is asked for.
    session = LiveSession(workspace, pace=1.0)
    batch = TeacherBatch(workspace, session)
    try:
        session.record()
        with pytest.raises(Conflict, match="^cannot start a teacher batch while recording; press Stop or Discard first$"):
            batch.start(2)
        session.discard()
        for bad in (0, 1001, -3, True, 2.5, "20", None):
            with pytest.raises(DgacError, match=f"^episodes must be an integer from 1 to 1000, got {bad!r}$"):
                batch.start(bad)
        assert batch.status() == {"state": "none", "message": ""}
        assert session.status()["mode"] == "idle" and workspace.episodes("static") == []
    finally:
        batch.close()
        session.close()


def test_a_failing_child_is_reported_in_one_line_and_frees_the_live_view(workspace: Workspace, session: LiveSession) -> None:
    batch = TeacherBatch(workspace, session, command_factory=_failing_child)
    try:
        session.reset("static", 2)
        batch.start(3)
        final = _wait_batch(batch)
        assert (final["state"], final["done"]) == ("failed", 0)
        assert final["message"] == "the teacher batch stopped: dgac: error: the env is broken"
        assert (session.status()["mode"], session.status()["seed"]) == ("idle", 2)
    finally:
        batch.close()


def _staged_teacher_episodes(workspace: Workspace, *, env_id: str, width: int, steps: int) -> Workspace:
    """A batch's staging folder holding static episodes of seeds 5 and 6 (observations filled with the seed, rewards -0.5)."""
    staging = Workspace(workspace.inside(BATCH_DIR, "static-5-1"))
    for seed in (5, 6):
        staging.add_episode(
            task="static", env_id=env_id, source="teacher", seed=seed,
            observations=np.full((steps + 1, width), seed, np.float32),
            actions=np.zeros((steps, 53), np.float32), rewards=np.full(steps, -0.5), terminated=False,
            truncated=True, final_distance=0.01, success=True,
        )
    return staging


def test_episodes_a_stopped_studio_left_in_staging_are_added_at_the_next_start(
    workspace: Workspace, session: LiveSession
) -> None:
    # Recorded on v0 by an older studio: the episode keeps its env when it moves to the list.
    staging = _staged_teacher_episodes(workspace, env_id="dgac/InMoovReach-v0", width=56, steps=3)
    staging.delete_episode("static", 1)  # moved already, before the studio stopped
    batch = TeacherBatch(workspace, session)
    assert batch.status() == {
        "state": "recovered",
        "message": "1 teacher episodes of a batch the studio stopped during were added to the list",
        "imported": 1,
    }
    (moved,) = workspace.episodes("static")
    assert (moved.id, moved.source, moved.seed, moved.steps, moved.episode_return) == (1, "teacher", 6, 3, -1.5)
    assert moved.env_id == "dgac/InMoovReach-v0"
    np.testing.assert_array_equal(workspace.load_episode("static", 1).observations, np.full((4, 56), 6, np.float32))
    assert list((workspace.root / BATCH_DIR).iterdir()) == []


def test_an_episode_whose_move_was_cut_short_is_not_added_twice(
    workspace: Workspace, session: LiveSession, monkeypatch: pytest.MonkeyPatch
) -> None:
    running = TeacherBatch(workspace, session)
    staging = _staged_teacher_episodes(workspace, env_id="dgac/InMoovReach-v1", width=59, steps=2)

    def stopped(self: Workspace, task: str, number: int) -> None:
        raise KeyboardInterrupt  # the studio is stopped after the list's copy is written

    with monkeypatch.context() as patched:
        patched.setattr(Workspace, "delete_episode", stopped)
        with pytest.raises(KeyboardInterrupt):
            running._move(staging, "static", 1)
    running.close()
    assert [e.seed for e in workspace.episodes("static")] == [5]
    assert workspace.origins("static") == {"static-5-1/static/000001"}
    batch = TeacherBatch(workspace, session)
    assert batch.status()["imported"] == 1
    assert [(e.id, e.seed) for e in workspace.episodes("static")] == [(1, 5), (2, 6)]
    assert workspace.origins("static") == {"static-5-1/static/000001", "static-5-1/static/000002"}
    assert list((workspace.root / BATCH_DIR).iterdir()) == []
    batch.close()


def test_the_child_writes_each_episode_and_an_orphan_stops(tmp_path: Path) -> None:
    out = Workspace(tmp_path / "staging")
    asked = []

    def keep_going() -> bool:
        asked.append(True)
        return len(asked) <= 1

    assert record_teacher_episodes("static", 0, 3, out, keep_going=keep_going) == 1
    assert [(e.id, e.seed, e.source, e.steps) for e in out.episodes("static")] == [(1, 0, "teacher", 200)]
    # A child whose parent is not the one it was told of (the studio was killed) records nothing.
    orphan = tmp_path / "orphan"
    gone = str(os.getppid() + 1)
    assert main(["--task", "static", "--seed", "0", "--episodes", "2", "--out", str(orphan), "--parent", gone]) == 0
    assert Workspace(orphan).episodes("static") == []
    with pytest.raises(DgacError, match="unknown task 'flying'"):
        record_teacher_episodes("flying", 0, 1, out)
