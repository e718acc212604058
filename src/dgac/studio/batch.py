"""Teacher batches: N episodes of the scripted IK teacher, recorded headless in a child process.

The Teacher button records one teacher episode in the live view, rendered at a
person's pace. A batch records ``N`` of them at once for the live view's task,
at seeds ``seed, seed + 1, ...`` from the live view's seed: each episode is the
one the Teacher button records at that seed (the same :class:`IKReachTeacher`,
stepped in its recording env with the DART action noise seeded by the reset
seed), but stepped as fast as the machine goes and never rendered.

The recording runs in a child process (``python -m dgac.studio.batch``, one
thread, lower CPU priority), so the web server and the live view keep running.
The child writes each finished episode atomically into a staging folder
``batches/<id>/`` (itself laid out as a :class:`Workspace`); the studio moves
each one into the task's episode list as it lands, where live recordings and the
Teacher button go, so Save makes one dataset of them all. Cancel interrupts the
child: the episodes finished so far stay. Episodes that a stopped studio had not
moved yet are moved when the studio starts again. While a batch runs the live
view records nothing (:meth:`LiveSession.begin_batch`); at its end the live
view's seed moves on past the last episode recorded.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dgac import _io
from dgac.errors import DgacError
from dgac.studio.jobs import interrupt_child, last_error_line
from dgac.studio.workspace import TASKS, Conflict, Workspace, check_task, finite_or_none

if TYPE_CHECKING:
    from dgac.studio.session import LiveSession

MAX_EPISODES = 1000
"""The most episodes one batch records."""
BATCH_DIR = "batches"
"""The workspace folder holding each running batch's staging folder."""
BATCH_FILE = "batch.json"
_POLL_SECONDS = 0.25


def check_episodes(episodes: Any) -> int:
    """``episodes`` if it is a whole number from 1 to :data:`MAX_EPISODES`, else a one-line DgacError."""
    if not isinstance(episodes, int) or isinstance(episodes, bool) or not 1 <= episodes <= MAX_EPISODES:
        raise DgacError(f"episodes must be an integer from 1 to {MAX_EPISODES}, got {episodes!r}")
    return episodes


def record_teacher_episodes(
    task: str,
    seed: int,
    episodes: int,
    out: Workspace,
    *,
    keep_going: Callable[[], bool] = lambda: True,
) -> int:
    """Record ``episodes`` IK-teacher episodes of ``task`` at seeds ``seed, seed + 1, ...`` into ``out``.

    Each episode is written atomically (:meth:`Workspace.add_episode`, source
    ``teacher``) as soon as it ends, so an interrupted batch keeps the finished ones.

    Args:
        task: ``static`` or ``moving``.
        seed: Seed of the first episode's reset.
        episodes: How many to record.
        out: Where to write them.
        keep_going: Asked before each episode; False stops the batch there.

    Returns:
        The number of episodes written.
    """
    from dgac.experiments.runs.evaluation import make_env
    from dgac.robot.teacher import IKReachTeacher

    env_id = check_task(task)
    check_episodes(episodes)
    env = make_env(env_id)
    written = 0
    try:
        with IKReachTeacher(env) as teacher:
            # The Teacher button's env: the teacher's action is recorded, the env executes it with the noise.
            stepped = teacher.recording_env(env)
            low, high = env.action_space.low, env.action_space.high
            for episode_seed in range(seed, seed + episodes):
                if not keep_going():
                    break
                obs, info = stepped.reset(seed=episode_seed)
                observations, actions, rewards = [obs], [], []
                terminated = truncated = False
                while not (terminated or truncated):
                    action = np.clip(np.asarray(teacher(obs), dtype=np.float32), low, high)
                    obs, reward, terminated, truncated, info = stepped.step(action)
                    observations.append(obs)
                    actions.append(action)
                    rewards.append(float(reward))
                distance = finite_or_none(info.get("distance"))
                out.add_episode(
                    task=task,
                    env_id=env_id,
                    source="teacher",
                    seed=episode_seed,
                    observations=np.stack(observations),
                    actions=np.stack(actions),
                    rewards=np.asarray(rewards),
                    terminated=bool(terminated),
                    truncated=bool(truncated) or not terminated,
                    final_distance=distance if distance is not None else float("inf"),
                    success=bool(info.get("is_success", False)),
                    action_noise=teacher.action_noise,
                )
                written += 1
    finally:
        env.close()
    return written


def batch_command(*, task: str, seed: int, episodes: int, out: Path) -> list[str]:
    """The child's command line (``out`` relative to the workspace, the child's cwd)."""
    return [
        sys.executable, "-m", "dgac.studio.batch", "--task", task, "--seed", str(seed),
        "--episodes", str(episodes), "--out", str(out), "--parent", str(os.getpid()),
    ]


class TeacherBatch:
    """The one teacher batch that may record at a time, and the progress the page shows.

    Args:
        workspace: The studio's workspace.
        session: The live session: the batch takes its task and seed and holds it meanwhile.
        command_factory: Builds the child's command line (tests swap in others).
    """

    def __init__(
        self,
        workspace: Workspace,
        session: LiveSession,
        *,
        command_factory: Callable[..., list[str]] = batch_command,
    ) -> None:
        self.workspace = workspace
        self.session = session
        self._command = command_factory
        self._lock = threading.Lock()
        self._process: subprocess.Popen[bytes] | None = None
        self._thread: threading.Thread | None = None
        self._cancelled = False
        self._status: dict[str, Any] = {"state": "none", "message": ""}
        recovered = self._recover()
        if recovered:
            self._status = {
                "state": "recovered",
                "message": f"{recovered} teacher episodes of a batch the studio stopped during were added to the list",
                "imported": recovered,
            }

    # -- what the server calls --------------------------------------------------------
    def start(self, episodes: Any) -> dict[str, Any]:
        """Record ``episodes`` teacher episodes at the live view's task and seed (Conflict if one is recording)."""
        check_episodes(episodes)
        with self._lock:
            if self.active:
                raise Conflict(
                    f"a teacher batch is recording ({self._status['done']} of {self._status['episodes']}); "
                    "wait for it or cancel it before starting another"
                )
            # Refused (Conflict) unless the live view is idle; from here on it records nothing until the end.
            task, seed = self.session.begin_batch()
            try:
                staging = self.workspace.inside(BATCH_DIR, f"{task}-{seed}-{time.time_ns()}")
                _io.write_json(staging / BATCH_FILE, {"task": task, "seed": seed, "episodes": episodes, "created": time.time()})
                self._status = {
                    "state": "running", "message": "", "task": task, "seed": seed, "episodes": episodes,
                    "done": 0, "episode_ids": [], "started": time.time(),
                }
                self._cancelled = False
                self._process = self._launch(task, seed, episodes, staging)
            except BaseException:
                self.session.end_batch(seed)
                raise
            self._thread = threading.Thread(
                target=self._work, args=(staging, task, seed), name="dgac-studio-teacher-batch", daemon=True
            )
            self._thread.start()
        return self.status()

    def cancel(self) -> dict[str, Any]:
        """Stop the running batch (Conflict if none is); the episodes finished so far stay."""
        with self._lock:
            if not self.active:
                raise Conflict("no teacher batch is recording; nothing to cancel")
            self._cancelled = True
            process = self._process
        if process is not None:
            interrupt_child(process)
        self._join()
        return self.status()

    def close(self) -> None:
        """Stop a running batch (the studio is stopping); what it finished is in the episode list."""
        with self._lock:
            process = self._process if self.active else None
            self._cancelled = True
        if process is not None:
            interrupt_child(process)
        self._join()

    def status(self) -> dict[str, Any]:
        """State (``none``, ``running``, ``done``, ``cancelled``, ``failed``, ``recovered``), progress and message."""
        with self._lock:
            status = dict(self._status)
        if "started" in status:
            status["elapsed_s"] = round(status.get("finished", time.time()) - status.pop("started"), 1)
            status.pop("finished", None)
        if "episode_ids" in status:
            status["episode_ids"] = list(status["episode_ids"])
        return status

    @property
    def active(self) -> bool:
        """Whether a batch is recording now."""
        return self._status.get("state") == "running"

    # -- the batch's thread -----------------------------------------------------------
    def _launch(self, task: str, seed: int, episodes: int, staging: Path) -> subprocess.Popen[bytes]:
        root = self.workspace.root
        command = self._command(task=task, seed=seed, episodes=episodes, out=staging.relative_to(root))
        environment = {**os.environ, "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        with (staging / "batch.log").open("ab") as log:
            log.write(f"$ {' '.join(command)}\n".encode())
            log.flush()
            process = subprocess.Popen(command, cwd=root, stdout=log, stderr=subprocess.STDOUT, env=environment)
        # Background work: the live view must stay smooth beside it.
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, process.pid, 10)
        return process

    def _work(self, staging: Path, task: str, seed: int) -> None:
        state, message = "done", ""
        try:
            assert self._process is not None
            while True:
                try:
                    code: int | None = self._process.wait(timeout=_POLL_SECONDS)
                except subprocess.TimeoutExpired:
                    code = None
                self._import(staging, task)
                if code is not None:
                    break
            if self._cancelled:
                state = "cancelled"
            elif code in (130, -signal.SIGINT):
                # Ctrl-C reached the child too (the studio's terminal).
                state, message = "cancelled", ""
            elif code != 0:
                state = "failed"
                message = f"the teacher batch stopped: {last_error_line(staging / 'batch.log')}"
        except Exception as exc:  # noqa: BLE001  (reported in the page; the finished episodes stay)
            state, message = "failed", f"the teacher batch stopped: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
        finally:
            if self._process is not None and self._process.poll() is None:
                # The studio could not take its episodes (say, a full disk): stop it recording more.
                interrupt_child(self._process)
            done = self._status.get("done", 0)
            if not self._staged(staging, task):
                shutil.rmtree(staging, ignore_errors=True)
            if state == "cancelled":
                message = f"cancelled after {done} of {self._status.get('episodes')} episodes; they stay in the list"
            with contextlib.suppress(DgacError):
                # Past the last episode recorded, so the next Record or batch shows a fresh fruit.
                self.session.end_batch(seed + done)
            with self._lock:
                self._status = {**self._status, "state": state, "message": message, "finished": time.time()}
                self._process = None

    def _import(self, staging: Path, task: str) -> int:
        """Move the episodes the child finished into the task's list, oldest first; how many moved."""
        moved = 0
        for number in self._staged(staging, task):
            info = self._move(Workspace(staging), task, number)
            moved += 1
            with self._lock:
                self._status["done"] = self._status.get("done", 0) + 1
                self._status.setdefault("episode_ids", []).append(info)
        return moved

    @staticmethod
    def _origin(staging: Workspace, task: str, number: int) -> str:
        """What the list's copy of a staged episode names as its origin (unique: the folder ends in its start time)."""
        return f"{staging.root.name}/{task}/{number:06d}"

    def _move(self, staging: Workspace, task: str, number: int) -> int:
        """Move one staged episode into the list; its new number."""
        episode = staging.load_episode(task, number)
        info = self.workspace.add_episode(
            task=task,
            env_id=episode.info.env_id,
            source=episode.info.source,
            seed=episode.info.seed,
            observations=episode.observations,
            actions=episode.actions,
            rewards=episode.rewards,
            terminated=episode.terminated,
            truncated=episode.truncated,
            final_distance=episode.info.final_distance,
            success=episode.info.success,
            action_noise=episode.info.action_noise,
            origin=self._origin(staging, task, number),
        )
        staging.delete_episode(task, number)
        return info.id

    @staticmethod
    def _staged(staging: Path, task: str) -> list[int]:
        directory = staging / "episodes" / task
        if not directory.is_dir():
            return []
        return sorted(int(p.stem) for p in directory.glob("*.npz") if p.stem.isdigit())

    def _recover(self) -> int:
        """Move the episodes of batches that a stopped studio left in staging; how many moved."""
        root = self.workspace.inside(BATCH_DIR)
        moved = 0
        stagings = sorted(root.iterdir(), key=lambda p: p.name.rsplit("-", 1)[-1]) if root.is_dir() else []
        # A studio stopped between a move's write and the staging file's removal left an
        # episode that is in the list already: its copy there names it, and it is not added twice.
        moved_already = {task: self.workspace.origins(task) for task in TASKS} if stagings else {}
        # Oldest batch first (the folder names end in their start time).
        for staging in stagings:
            if not staging.is_dir():
                continue
            staged = Workspace(staging)
            for task in TASKS:
                for number in self._staged(staging, task):
                    try:
                        if self._origin(staged, task, number) in moved_already[task]:
                            staged.delete_episode(task, number)
                        else:
                            self._move(staged, task, number)
                            moved += 1
                    except DgacError:
                        continue  # a damaged file stays in staging, where it harms nothing
            if not any(self._staged(staging, task) for task in TASKS):
                shutil.rmtree(staging, ignore_errors=True)
        return moved

    def _join(self) -> None:
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=60)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m dgac.studio.batch``: the batch's child process (the studio starts it)."""
    parser = argparse.ArgumentParser(prog="python -m dgac.studio.batch", description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True, choices=sorted(TASKS), help="the live view's task")
    parser.add_argument("--seed", type=int, required=True, help="seed of the first episode's reset")
    parser.add_argument("--episodes", type=int, required=True, help=f"episodes to record (1 to {MAX_EPISODES})")
    parser.add_argument("--out", required=True, help="staging folder (a workspace) to write the episodes into")
    parser.add_argument("--parent", type=int, default=None, help="stop once this process (the studio) is gone")
    args = parser.parse_args(argv)
    parent = args.parent

    def keep_going() -> bool:
        # An orphan (the studio was killed) stops: the next studio moves what it finished.
        return parent is None or os.getppid() == parent

    try:
        record_teacher_episodes(args.task, args.seed, args.episodes, Workspace(args.out), keep_going=keep_going)
    except DgacError as exc:
        print(f"dgac: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
