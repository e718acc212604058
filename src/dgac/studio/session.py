"""The live session: one simulated robot that the person drives, the teacher shows, or a policy plays.

All PyBullet and policy work happens in one simulation thread that the session
owns; the web server only queues commands (:meth:`LiveSession.call`, which waits
for the thread's answer so errors reach the page) and reads the latest frame and
status. The thread idles while nothing moves and, while an episode runs, steps the
env at ``pace`` steps per second, rendering and JPEG-encoding a frame after each
step.

Modes: ``idle``; ``recording`` (the person's hand target -> inverse kinematics ->
the 53 joint commands that are stepped and recorded); ``teacher`` (the scripted IK
teacher, recorded too); ``playing`` (a saved policy acts, nothing is recorded);
``correcting`` (the person took over a playing policy: from that step on the
hand acts and the rest of the episode is recorded as a ``correction``);
``batch`` (a teacher batch, :mod:`dgac.studio.batch`, records the current task
from the current seed in another process; the live view waits). A
person's recording starts at their first move (a held key or a click): until then
the robot waits and nothing is stepped. An
episode ends at the env's time limit (200 steps) or when the person stops it, and
is written to the workspace at once (:meth:`Workspace.add_episode`, atomic).

Every recording is stepped with DART action noise (:class:`~dgac.robot.teacher.ActionNoise`,
seeded by the episode's reset seed) while the episode keeps the clean action: the
person's at ``action_noise`` (:data:`~dgac.robot.teacher.ACTION_NOISE` by default,
``dgac studio --action-noise``), the teacher's at its own, as ``dgac record`` does.
Noiseless recordings all follow one path from the rest pose, and a policy taught
on them fails once its own errors take it off that path (docs/studio.md).
"""

from __future__ import annotations

import io
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from queue import Empty, Queue
from typing import Any, TypeVar

import numpy as np

from dgac.envs.inmoov import FRUIT_RADIUS
from dgac.errors import DgacError
from dgac.robot.teacher import ACTION_NOISE, ActionNoise, IKReachTeacher, IKTeacher, check_action_noise
from dgac.robot.teleop import TeleopSettings
from dgac.studio.camera import MOVES, ViewCamera
from dgac.studio.workspace import ENV_TASKS, TASKS, Conflict, EpisodeInfo, Workspace, check_task, finite_or_none

T = TypeVar("T")

RECORDING_MODES = ("recording", "teacher", "correcting")
ACTIVE_MODES = (*RECORDING_MODES, "playing")


class StudioHand(IKTeacher):
    """The person's hand: steer the fingertip toward a target that keys and clicks move.

    The same IK-following core as the scripted teacher (:class:`~dgac.robot.teacher.IKTeacher`),
    with the goal set by the page instead of read from the observation.

    Args:
        env: The reaching env.
        settings: The target's step per key (``step``) and the box it is kept in.
        action_noise: Std of the noise the person's recordings execute (see :class:`~dgac.robot.teacher.IKTeacher`).
    """

    name = "studio"

    def __init__(self, env: Any, settings: TeleopSettings, *, action_noise: float = ACTION_NOISE) -> None:
        super().__init__(env, action_noise=action_noise)
        self.settings = settings
        self.target = self.env.fingertip_position()
        self.start()

    def start(self) -> None:
        """Put the target at the fingertip, so the arm holds still until the person moves it."""
        self.target = self.clip(self.env.fingertip_position())

    def clip(self, point: np.ndarray) -> np.ndarray:
        """``point`` kept inside the target box."""
        return np.clip(np.asarray(point, dtype=np.float64), self.settings.workspace_low, self.settings.workspace_high)

    def _goal(self, observation: np.ndarray) -> np.ndarray:
        return self.target


@dataclass
class _Episode:
    """The episode being recorded."""

    source: str
    seed: int
    action_noise: float
    observations: list[np.ndarray]
    actions: list[np.ndarray]
    rewards: list[float]


def encode_jpeg(image: np.ndarray, quality: int = 80) -> bytes:
    """An ``(H, W, 3)`` uint8 image as JPEG bytes."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(buffer, format="JPEG", quality=quality)
    return buffer.getvalue()


class LiveSession:
    """The simulated robot of the live view.

    Args:
        workspace: Where finished episodes are written.
        pace: Env steps per second while an episode runs (the env's own clock is
            60 steps per simulated second, so 30 is half speed, slow enough to steer).
        width: Frame width (pixels).
        height: Frame height (pixels).
        settings: The hand's step per key press and target box.
        action_noise: Std of the DART noise the person's recordings (Record, and a
            correction's stretch) execute, as a share of half the action range; 0: none.
    """

    def __init__(
        self,
        workspace: Workspace,
        *,
        pace: float = 30.0,
        width: int = 320,
        height: int = 240,
        settings: TeleopSettings | None = None,
        action_noise: float = ACTION_NOISE,
    ) -> None:
        if not (isinstance(pace, (int, float)) and 0 < pace <= 1000):
            raise DgacError(f"pace must be in (0, 1000] steps per second, got {pace!r}")
        self.action_noise = check_action_noise(action_noise)
        self.workspace = workspace
        self.pace = float(pace)
        self.camera = ViewCamera(width, height)
        self.width, self.height = width, height
        self.settings = settings if settings is not None else TeleopSettings()
        self._commands: Queue[tuple[Callable[[], Any], Future[Any]]] = Queue()
        self._lock = threading.Lock()
        self._held: frozenset[str] = frozenset()
        self._pointer: tuple[float, float] | None = None
        self._frame_seq = 0
        self._frame = b""
        self._frame_times: deque[float] = deque(maxlen=61)
        self._status: dict[str, Any] = {}
        self._stop = threading.Event()
        self._env: Any = None
        self._hand: StudioHand | None = None
        self._teacher: IKReachTeacher | None = None
        # The env the teacher's episodes are stepped in: ``_env`` with the teacher's recording noise, so
        # that the Teacher button records what ``dgac record --teacher ik`` does.
        self._teacher_env: Any = None
        # The env the person's recordings are stepped in: ``_env`` with the hand's recording noise.
        self._person_env: Any = None
        self._policy: Callable[[np.ndarray], np.ndarray] | None = None
        self._policy_label = ""
        self.task = "static"
        self.env_id = TASKS[self.task]
        """The Gymnasium id the live view runs: its task's, or a ``-v0`` one while playing a run taught on it."""
        self.seed = 0
        self.mode = "idle"
        self._obs: np.ndarray | None = None
        self._info: dict[str, Any] = {}
        self._step = 0
        self._return = 0.0
        self._episode: _Episode | None = None
        # A person's recording starts at their first move: until then the robot waits unstepped.
        self._awaiting_move = False
        self.last_result: dict[str, Any] | None = None
        self.last_episode: EpisodeInfo | None = None
        self.message = ""
        self._thread = threading.Thread(target=self._run, name="dgac-studio-sim", daemon=True)
        self._thread.start()
        self.call(lambda: (self._open(self.task, self.seed), self._publish()))

    # -- called from the server ----------------------------------------------------
    def call(self, command: Callable[[], T], timeout: float = 60.0) -> T:
        """Run ``command`` in the simulation thread and return its result (or raise its error)."""
        if self._stop.is_set():
            raise DgacError("the studio is shutting down")
        future: Future[T] = Future()
        self._commands.put((command, future))
        return future.result(timeout=timeout)

    def set_keys(self, held: list[str]) -> None:
        """The hand moves whose keys are held down now (a subset of :data:`~dgac.studio.camera.MOVES`)."""
        if not isinstance(held, list) or not all(isinstance(k, str) and k in MOVES for k in held):
            raise DgacError(f"'held' must be a list of moves among {', '.join(MOVES)}, got {held!r}")
        with self._lock:
            self._held = frozenset(held)

    def set_pointer(self, u: float, v: float) -> None:
        """Send the hand's target to image pixel ``(u, v)``: the fruit's centre if on it, else at the target's depth."""
        # Validates now, so a malformed message is answered at once.
        self.camera.point_at(u, v, np.zeros(3))
        with self._lock:
            self._pointer = (float(u), float(v))

    def frame(self) -> tuple[int, bytes]:
        """``(sequence number, JPEG bytes)`` of the latest frame."""
        with self._lock:
            return self._frame_seq, self._frame

    def status(self) -> dict[str, Any]:
        """The latest status (mode, task, seed, step, return, distance, target pixel, frame rate, ...)."""
        with self._lock:
            return dict(self._status)

    def close(self) -> None:
        """Stop the simulation thread (an episode in progress is not saved) and free PyBullet."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=10)

    # -- commands (each runs in the simulation thread) --------------------------------
    def reset(self, task: str, seed: int) -> dict[str, Any]:
        """Show task ``task`` reset with ``seed`` (only while nothing runs)."""
        check_task(task)
        seed = _check_seed(seed)

        def command() -> dict[str, Any]:
            self._require_idle("reset")
            self._open(task, seed)
            return self._publish()

        return self.call(command)

    def record(self) -> dict[str, Any]:
        """Start recording the person's episode at the current seed."""
        return self.call(lambda: self._start("recording"))

    def teacher(self) -> dict[str, Any]:
        """Start recording the scripted IK teacher's episode at the current seed."""
        return self.call(lambda: self._start("teacher"))

    def play(self, policy: Callable[[np.ndarray], np.ndarray], label: str, env_id: str | None = None) -> dict[str, Any]:
        """Start an episode at the current seed in which ``policy`` acts (taken over by any hand move).

        Args:
            policy: Observation -> action.
            label: What the status calls the policy.
            env_id: The env the policy was taught on, of the current task (default: the
                task's). The episode, and a take-over's recording, run on it; the next
                episode is back on the task's env.
        """
        if env_id is not None and ENV_TASKS.get(env_id) is None:
            raise DgacError(f"the studio cannot play on {env_id!r}; choose one of {sorted(ENV_TASKS)}")

        def command() -> dict[str, Any]:
            self._require_idle("start playing")
            if env_id is not None and ENV_TASKS[env_id] != self.task:
                raise Conflict(f"{label} acts on the {ENV_TASKS[env_id]} task; switch the task to it and reset first")
            if env_id is not None and env_id != self.env_id:
                self._open(self.task, self.seed, env_id)
            self._policy, self._policy_label = policy, label
            return self._start("playing")

        return self.call(command)

    def begin_batch(self) -> tuple[str, int]:
        """Hand the current task and seed to a teacher batch: ``(task, seed)``; the live view waits until :meth:`end_batch`."""

        def command() -> tuple[str, int]:
            self._require_idle("start a teacher batch")
            self.mode, self.message = "batch", ""
            self._publish()
            return self.task, self.seed

        return self.call(command)

    def end_batch(self, next_seed: int) -> dict[str, Any]:
        """The teacher batch is over: show the current task reset at ``next_seed`` (past its last episode)."""
        next_seed = _check_seed(next_seed)

        def command() -> dict[str, Any]:
            if self.mode == "batch":
                self.mode = "idle"
                self._open(self.task, next_seed)
            return self._publish()

        return self.call(command)

    def stop(self) -> dict[str, Any]:
        """End the running episode now: a recording is kept (cut short), a playing policy just stops."""

        def command() -> dict[str, Any]:
            self._refuse_in_batch("stop")
            if self.mode not in ACTIVE_MODES:
                raise Conflict("nothing is running; press Record, Teacher or Play first")
            if self.mode in RECORDING_MODES and self._episode is not None and not self._episode.actions:
                self._finish(keep=False, note="stopped before the first step; nothing was recorded")
            else:
                self._finish(keep=True, truncated=True)
            return self._publish()

        return self.call(command)

    def discard(self) -> dict[str, Any]:
        """End the running episode without keeping anything."""

        def command() -> dict[str, Any]:
            self._refuse_in_batch("discard")
            if self.mode not in ACTIVE_MODES:
                raise Conflict("nothing is running to discard; the episode list deletes recorded episodes")
            self._finish(keep=False, note="episode discarded")
            return self._publish()

        return self.call(command)

    # -- the simulation thread --------------------------------------------------------
    def _run(self) -> None:
        next_tick = time.perf_counter()
        try:
            while not self._stop.is_set():
                self._drain_commands(block=self.mode not in ACTIVE_MODES)
                if self.mode in ACTIVE_MODES:
                    now = time.perf_counter()
                    if now < next_tick:
                        self._drain_commands(block=True, timeout=next_tick - now)
                        continue
                    next_tick = max(next_tick + 1.0 / self.pace, now)
                    try:
                        self._tick()
                    except Exception as exc:  # noqa: BLE001  (a policy or env error ends the episode, not the studio)
                        self._fail(exc)
                    self._publish()
                else:
                    next_tick = time.perf_counter()
        finally:
            self._close_env()
            while True:
                try:
                    _, future = self._commands.get_nowait()
                except Empty:
                    break
                future.set_exception(DgacError("the studio is shutting down"))

    def _fail(self, exc: Exception) -> None:
        """End the episode after an error, keeping nothing; if even that fails, reopen the env."""
        note = f"the episode stopped: {_one_line(exc)}"
        try:
            self._finish(keep=False, note=note)
        except Exception:  # noqa: BLE001  (the env itself is broken: start it afresh)
            self._episode, self.mode, self._policy, self.message = None, "idle", None, note
            self._close_env()
            self._open(self.task, self.seed)

    def _drain_commands(self, *, block: bool, timeout: float = 0.1) -> None:
        try:
            command, future = self._commands.get(block=block, timeout=timeout if block else None)
        except Empty:
            return
        while True:
            if future.set_running_or_notify_cancel():
                try:
                    future.set_result(command())
                except BaseException as exc:  # noqa: BLE001  (handed to the caller, who reports it)
                    future.set_exception(exc)
            try:
                command, future = self._commands.get_nowait()
            except Empty:
                return

    def _refuse_in_batch(self, what: str) -> None:
        if self.mode == "batch":
            raise Conflict(f"cannot {what} while a teacher batch records; wait for it or press Cancel batch")

    def _require_idle(self, what: str) -> None:
        self._refuse_in_batch(what)
        if self.mode != "idle":
            raise Conflict(f"cannot {what} while {self.mode}; press Stop or Discard first")

    def _close_env(self) -> None:
        for resource in (self._hand, self._teacher):
            if resource is not None:
                resource.close()
        if self._env is not None:
            self._env.close()
        self._env = self._hand = self._teacher = self._teacher_env = self._person_env = None

    def _open(self, task: str, seed: int, env_id: str | None = None) -> None:
        """Show ``task`` reset with ``seed``, on ``env_id`` (default: the task's), building that env if it is not the open one."""
        from dgac.experiments.runs.evaluation import make_env

        env_id = env_id if env_id is not None else TASKS[task]
        if self._env is None or env_id != self.env_id:
            self._close_env()
            self._env = make_env(env_id, render_mode="rgb_array", render_width=self.width, render_height=self.height)
            self._hand = StudioHand(self._env, self.settings, action_noise=self.action_noise)
            self._teacher = IKReachTeacher(self._env)
            self._teacher_env = self._teacher.recording_env(self._env)
            self._person_env = self._hand.recording_env(self._env)
        self.task, self.env_id, self.seed = task, env_id, seed
        self._reset_env()
        self._render()

    def _reset_env(self) -> None:
        assert self._env is not None and self._hand is not None and self._teacher_env is not None
        # Through the teacher's env, which resets ``_env`` and seeds its noise by the episode's seed;
        # the person's noise starts the same seed's stream (a correction draws from it at the take-over).
        self._obs, self._info = self._teacher_env.reset(seed=self.seed)
        if isinstance(self._person_env, ActionNoise):
            self._person_env.reseed(self.seed)
        self._hand.start()
        self._step, self._return = 0, 0.0
        with self._lock:
            self._held, self._pointer = frozenset(), None

    def _start(self, mode: str) -> dict[str, Any]:
        self._require_idle(f"start {mode}")
        self._reset_env()
        self.mode = mode
        self.message = ""
        self._awaiting_move = mode == "recording"
        if mode in RECORDING_MODES:
            self._begin_episode("person" if mode == "recording" else "teacher")
        self._render()
        return self._publish()

    def _begin_episode(self, source: str) -> None:
        assert self._obs is not None
        assert self._teacher is not None
        noise = self._teacher.action_noise if source == "teacher" else self.action_noise
        self._episode = _Episode(
            source=source, seed=self.seed, action_noise=noise, observations=[self._obs], actions=[], rewards=[]
        )

    def _hand_input(self) -> bool:
        """Apply the held keys and the last click to the hand's target; whether there was any input."""
        assert self._hand is not None
        with self._lock:
            held, pointer, self._pointer = self._held, self._pointer, None
        if pointer is not None:
            fruit = self._env.unwrapped.fruit_position
            if self.camera.hits(*pointer, fruit, FRUIT_RADIUS):
                # Pointing at the fruit means reaching for it. The image cannot tell its depth, and a
                # point on its surface is FRUIT_RADIUS from the centre, farther than the 3 cm of a
                # reach: a drag kept on the fruit would teach the arm to stop short of it.
                target = fruit
            else:
                target = self.camera.point_at(*pointer, self._hand.target)
            self._hand.target = self._hand.clip(target)
        if held:
            move = sum(self.camera.move(name) for name in held)
            self._hand.target = self._hand.clip(self._hand.target + self.settings.step * np.asarray(move))
        return bool(held) or pointer is not None

    def _tick(self) -> None:
        assert self._env is not None and self._hand is not None and self._teacher is not None and self._obs is not None
        touched = self._hand_input()
        if self._awaiting_move:
            if not touched:
                # The person is still finding the fruit. Stepped, these frames would show the
                # policy a hand held still at the rest pose, which it then copies there for
                # good (measured in docs/studio.md, "A scripted person on the page").
                return
            self._awaiting_move = False
        if self.mode == "playing" and touched:
            # The person takes over: from this state on, the hand acts and is recorded.
            self.mode = "correcting"
            self._begin_episode("correction")
        if self.mode in ("recording", "correcting"):
            action = self._hand(self._obs)
        elif self.mode == "teacher":
            action = self._teacher(self._obs)
        else:
            assert self._policy is not None
            action = np.asarray(self._policy(self._obs), dtype=np.float32)
            # Keep the target on the fingertip, so a take-over starts where the hand is.
            self._hand.start()
        space = self._env.action_space
        action = np.clip(np.asarray(action, dtype=np.float32), space.low, space.high)
        # The teacher's or the hand's own action is recorded; its env executes it with the recording noise.
        stepped = {"teacher": self._teacher_env, "playing": self._env}.get(self.mode, self._person_env)
        obs, reward, terminated, truncated, info = stepped.step(action)
        self._obs, self._info = obs, info
        self._step += 1
        self._return += float(reward)
        if self._episode is not None:
            self._episode.observations.append(obs)
            self._episode.actions.append(action)
            self._episode.rewards.append(float(reward))
        self._render()
        if terminated or truncated:
            self._finish(keep=True, terminated=bool(terminated), truncated=bool(truncated))

    def _finish(self, *, keep: bool, terminated: bool = False, truncated: bool = False, note: str = "") -> None:
        """End the episode: write a recording (if kept), note the result, go idle at the next seed."""
        success = bool(self._info.get("is_success", False))
        distance = finite_or_none(self._info.get("distance"))
        result = {
            "mode": self.mode,
            "policy": self._policy_label if self.mode in ("playing", "correcting") else None,
            "seed": self.seed,
            "steps": self._step,
            "return": self._return,
            "success": success,
            "final_distance": distance,
            "kept": False,
        }
        episode, self._episode = self._episode, None
        if keep and episode is not None and episode.actions:
            self.last_episode = self.workspace.add_episode(
                task=self.task,
                env_id=self.env_id,
                source=episode.source,
                seed=episode.seed,
                action_noise=episode.action_noise,
                observations=np.stack(episode.observations),
                actions=np.stack(episode.actions),
                rewards=np.asarray(episode.rewards),
                terminated=terminated,
                truncated=truncated or not terminated,
                final_distance=distance if distance is not None else float("inf"),
                success=success,
            )
            result.update(kept=True, episode=self.last_episode.id)
        self.last_result = result
        self.message = note
        self.mode = "idle"
        self._awaiting_move = False
        self._policy = None
        if episode is not None or result["mode"] == "playing":
            # Each finished episode moves on to a fresh fruit; the view shows it, on the task's own env.
            self.seed += 1
            if self.env_id != TASKS[self.task]:
                self._open(self.task, self.seed)
            else:
                self._reset_env()
                self._render()

    def _render(self) -> None:
        assert self._env is not None
        jpeg = encode_jpeg(self._env.render())
        now = time.perf_counter()
        with self._lock:
            self._frame = jpeg
            self._frame_seq += 1
            self._frame_times.append(now)

    def _top_view(self, point: np.ndarray) -> list[float]:
        """``point`` seen from above, turned as the camera looks: (across, into the screen, height), m.

        The page draws it as a map beside the view, so the depth that the image hides
        (what Q and E change) can be read off.
        """
        rel = np.asarray(point, dtype=np.float64) - self._map_centre
        return [float(rel @ self.camera.move("right")), float(rel @ self.camera.move("far")), float(point[2])]

    @property
    def _map_centre(self) -> np.ndarray:
        from dgac.envs.inmoov import FRUIT_BOX_HIGH, FRUIT_BOX_LOW

        return (np.array(FRUIT_BOX_LOW) + np.array(FRUIT_BOX_HIGH)) / 2

    @property
    def _box_corners(self) -> list[np.ndarray]:
        from dgac.envs.inmoov import FRUIT_BOX_HIGH, FRUIT_BOX_LOW

        (x0, y0, z0), (x1, y1, _) = FRUIT_BOX_LOW, FRUIT_BOX_HIGH
        return [np.array(c) for c in ((x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0))]

    def _publish(self) -> dict[str, Any]:
        assert self._env is not None and self._hand is not None
        base = self._env.unwrapped
        with self._lock:
            times = list(self._frame_times)
        rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else 0.0
        recent = self.mode in ACTIVE_MODES and len(times) > 1 and time.perf_counter() - times[-1] < 1.0
        target_pixel = self.camera.project(self._hand.target)
        status = {
            "mode": self.mode,
            "task": self.task,
            "env_id": self.env_id,
            "seed": self.seed,
            "step": self._step,
            "max_steps": int(getattr(getattr(self._env, "spec", None), "max_episode_steps", 0) or 0),
            "return": self._return,
            "distance": finite_or_none(self._info.get("distance")),
            "success": bool(self._info.get("is_success", False)),
            "target": [float(v) for v in self._hand.target],
            "target_pixel": None if target_pixel is None else [float(target_pixel[0]), float(target_pixel[1])],
            "fingertip_pixel": _pixel(self.camera.project(base.fingertip_position())),
            "fruit_pixel": _pixel(self.camera.project(base.fruit_position)),
            "top_view": {
                name: self._top_view(point)
                for name, point in (
                    ("target", self._hand.target),
                    ("fingertip", base.fingertip_position()),
                    ("fruit", base.fruit_position),
                )
            },
            "fruit_box": [self._top_view(corner) for corner in self._box_corners],
            "frame_rate": rate if recent else 0.0,
            "awaiting_move": self._awaiting_move,
            "pace": self.pace,
            "action_noise": self.action_noise,
            "policy": self._policy_label if self.mode in ("playing", "correcting") else None,
            "last_result": self.last_result,
            "message": self.message,
            "width": self.width,
            "height": self.height,
        }
        with self._lock:
            self._status = status
        return status




def _pixel(pixel: tuple[float, float] | None) -> list[float] | None:
    return None if pixel is None else [float(pixel[0]), float(pixel[1])]


def _check_seed(seed: Any) -> int:
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**31:
        raise DgacError(f"seed must be an integer from 0 to 2147483647, got {seed!r}")
    return seed


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def policy_from_model(path: Path) -> Callable[[np.ndarray], np.ndarray]:
    """A deterministic policy from an SB3 model zip written by a studio run."""
    from dgac.algorithms.model_files import load_model

    model = load_model(path)

    def act(observation: np.ndarray) -> np.ndarray:
        action, _ = model.predict(observation, deterministic=True)
        return np.asarray(action)

    return act
