"""Teleoperation: a person steers the fingertip with the keyboard and the robot follows by inverse kinematics.

The person moves a *target* point; at every environment step the
:class:`Teleoperator` reads at most one key, moves the target by one step along
an axis (or holds it), and returns the action that steers the right arm toward
the target — the same IK-following core as the scripted
:class:`~dgac.robot.teacher.IKReachTeacher`, which follows the fruit instead. The
actions are the environment's own 53-dim joint-target changes, so a recording
(``dgac record --teacher keyboard``, through
:func:`dgac.data.recording.record_episodes`) is a dataset like any other.
As for the scripted teacher, the recording env executes each action plus seeded
DART noise (:class:`~dgac.robot.teacher.ActionNoise`) and the dataset keeps the
person's clean action: the arm wobbles a little off the person's path and the
recording shows how the IK steers back, which a policy needs to learn.

Keys (``KEY_HELP``): ``w``/``s`` move the target forward/back (+x/-x), ``a``/``d``
left/right (+y/-y), ``r``/``f`` up/down (+z/-z); space or enter holds (so does no
key); ``q`` ends the episode; ``Q`` ends it and stops recording (the episodes so
far are kept); Ctrl-C aborts. Each episode's first step waits for a key
(``TeleopSettings.wait_for_first_key``): a person who first looks where the fruit
is would otherwise record the hand held at the rest pose, and a policy taught on
that copies the wait (the studio's recording waits for the first move likewise).
The key source is injectable: :class:`TerminalKeys` reads the terminal,
:class:`ScriptedKeys` replays a sequence (tests, scripts).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, TextIO

import gymnasium as gym
import numpy as np

from dgac.errors import DgacError
from dgac.robot.teacher import IKTeacher

KEY_MOVES: dict[str, tuple[int, int, int]] = {
    "w": (1, 0, 0),
    "s": (-1, 0, 0),
    "a": (0, 1, 0),
    "d": (0, -1, 0),
    "r": (0, 0, 1),
    "f": (0, 0, -1),
}
"""Key -> unit move of the target along the world axes (+x front, +y the robot's left, +z up)."""

HOLD_KEYS = frozenset({" ", "\r", "\n"})
END_EPISODE_KEY = "q"
STOP_KEY = "Q"
KEY_HELP = "w/s: x+/-  a/d: y+/-  r/f: z+/-  space: hold  q: end episode  Q: end and stop recording  Ctrl-C: abort"


def _box(name: str, value: Any) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise DgacError(f"{name} must be three finite numbers (x, y, z), got {value!r}")
    return array


@dataclass(frozen=True, kw_only=True)
class TeleopSettings:
    """How the keyboard steers the target."""

    step: float = 0.01
    """Distance (m) the target moves per key press."""
    key_timeout: float = 0.05
    """Seconds each environment step waits for a key before holding (about real time for the 60 Hz env)."""
    workspace_low: tuple[float, float, float] = (0.10, -0.60, 0.70)
    """Lower corner (m) of the box the target is kept in: the fruit box with 15-20 cm to spare, down to the resting fingertip."""
    workspace_high: tuple[float, float, float] = (0.65, 0.15, 1.60)
    """Upper corner (m) of that box."""
    view_path: str | None = None
    """Write the camera image (PNG) here every ``view_every`` steps, for watching; None writes nothing."""
    view_every: int = 10
    """Steps between two view images."""
    wait_for_first_key: bool = True
    """Each episode's first step waits for a key, so the recording starts at the person's first move."""

    def __post_init__(self) -> None:
        if not (isinstance(self.step, (int, float)) and 0 < self.step <= 0.1):
            raise DgacError(f"step must be in (0, 0.1] m, got {self.step!r}")
        if not (isinstance(self.key_timeout, (int, float)) and 0 <= self.key_timeout <= 10):
            raise DgacError(f"key_timeout must be in [0, 10] s, got {self.key_timeout!r}")
        low, high = _box("workspace_low", self.workspace_low), _box("workspace_high", self.workspace_high)
        if not np.all(low < high):
            raise DgacError(f"workspace_low {self.workspace_low} must be below workspace_high {self.workspace_high}")
        if self.view_path is not None and not str(self.view_path).lower().endswith(".png"):
            raise DgacError(f"view_path must end in .png, got {self.view_path!r}")
        if not (isinstance(self.view_every, int) and self.view_every >= 1):
            raise DgacError(f"view_every must be a positive integer, got {self.view_every!r}")


def move_target(target: np.ndarray, key: str | None, settings: TeleopSettings) -> np.ndarray:
    """The target after ``key``: one ``step`` along the key's axis, clipped to the workspace; else unchanged.

    Args:
        target: Current target (m).
        key: The key read this step, or None.
        settings: Step size and workspace.

    Returns:
        A new array.
    """
    move = KEY_MOVES.get(key or "")
    target = np.asarray(target, dtype=np.float64)
    if move is None:
        return target.copy()
    return np.clip(target + settings.step * np.asarray(move, dtype=np.float64), settings.workspace_low, settings.workspace_high)


# ------------------------------------------------------------------ key sources
class KeySource:
    """Where keys come from. Subclasses implement :meth:`_read`; :meth:`open`/:meth:`close` bracket use."""

    def open(self) -> None:
        """Prepare to read (the terminal source switches the terminal mode here)."""

    def close(self) -> None:
        """Undo :meth:`open` (idempotent)."""

    def read_key(self, timeout: float) -> str | None:
        """One key pressed within ``timeout`` seconds, or None if there was none."""
        return self._read(timeout)

    def wait_key(self, poll: float) -> str | None:
        """The next key pressed, however long it takes (checked every ``poll`` seconds); None if none can come."""
        while (key := self._read(poll)) is None:
            if self._exhausted():
                return None
        return key

    def _exhausted(self) -> bool:
        """Whether no key can come any more (a scripted source at its end)."""
        return False

    def _read(self, timeout: float) -> str | None:
        raise NotImplementedError


class ScriptedKeys(KeySource):
    """Replay a fixed sequence of keys, one per step (None = no key), then hold forever.

    Args:
        keys: The keys; a string is taken character by character.
    """

    def __init__(self, keys: Iterable[str | None]) -> None:
        self._keys = list(keys)
        self._next = 0

    def _read(self, timeout: float) -> str | None:
        if self._next >= len(self._keys):
            return None
        key = self._keys[self._next]
        self._next += 1
        return key

    def _exhausted(self) -> bool:
        return self._next >= len(self._keys)

    @property
    def remaining(self) -> int:
        """Keys not read yet."""
        return len(self._keys) - self._next


class TerminalKeys(KeySource):
    """Read single key presses from a terminal without waiting for enter.

    :meth:`open` puts the terminal in cbreak mode (no line buffering, no echo; Ctrl-C
    still interrupts) and :meth:`close` restores the saved mode, so the terminal is
    left as found on a normal end, an error or Ctrl-C.

    Args:
        stream: The terminal to read (standard input by default).
    """

    def __init__(self, stream: TextIO | None = None) -> None:
        self._stream = stream
        self._fd: int | None = None
        self._saved: Any = None

    def open(self) -> None:
        import termios
        import tty

        if self._fd is not None:
            return
        stream = self._stream if self._stream is not None else sys.stdin
        try:
            fd = stream.fileno()
            is_tty = os.isatty(fd)
        except (AttributeError, OSError, ValueError):
            is_tty = False
        if not is_tty:
            raise DgacError("the keyboard teacher needs an interactive terminal: standard input is not a TTY")
        self._saved = termios.tcgetattr(fd)
        self._fd = fd
        tty.setcbreak(fd)

    def close(self) -> None:
        import termios

        if self._fd is not None:
            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
            self._fd = None

    def _read(self, timeout: float) -> str | None:
        import select

        if self._fd is None:
            self.open()
        assert self._fd is not None
        ready, _, _ = select.select([self._fd], [], [], timeout)
        if not ready:
            return None
        # Take everything typed since the last step, so held-down keys (auto-repeat faster
        # than the simulation) do not queue up and keep moving the target after release.
        pending = os.read(self._fd, 64).decode(errors="ignore")
        for key in (STOP_KEY, END_EPISODE_KEY):
            if key in pending:
                return key
        return pending[-1] if pending else None


# ------------------------------------------------------------------ the teacher
@dataclass(frozen=True, kw_only=True)
class TeleopStatus:
    """What the person sees after each step."""

    episode: int
    """Episode number, from 0."""
    step: int
    """Steps taken in this episode."""
    key: str | None
    """The key read for this step."""
    target: tuple[float, float, float]
    """The fingertip target (m)."""
    fingertip: tuple[float, float, float]
    """Where the fingertip is (m)."""
    distance: float
    """Fingertip-fruit distance (m)."""
    success: bool
    """Whether the fingertip is within the env's success distance."""

    def line(self) -> str:
        """The status as one terminal line."""
        x, y, z = self.target
        mark = "  REACHED" if self.success else ""
        return (
            f"episode {self.episode} step {self.step:3d}  target x {x:+.3f} y {y:+.3f} z {z:+.3f}  "
            f"fingertip-fruit {self.distance:.3f} m{mark}"
        )


def terminal_display(stream: TextIO | None = None, *, waits: bool = True) -> Callable[[TeleopStatus], None]:
    """A display that rewrites one status line in place (and prints the keys at each episode's start).

    Args:
        stream: Where to write (standard error by default).
        waits: Whether episodes wait for the first key (the start says so).
    """
    start = f"\n{KEY_HELP}\n" + ("the episode starts at your first key\n" if waits else "")

    def show(status: TeleopStatus) -> None:
        out = stream if stream is not None else sys.stderr
        if status.step == 0:
            out.write(start)
        out.write("\r\x1b[K" + status.line())
        out.flush()

    return show


class Teleoperator(IKTeacher):
    """The keyboard teacher (registered as ``keyboard``): follow a target the person moves.

    Each call reads one key (waiting up to ``settings.key_timeout``; an episode's
    first call waits for a key however long it takes, unless
    ``settings.wait_for_first_key`` is off), updates the target with
    :func:`move_target` and returns the action toward it. The target starts each
    episode at the fingertip, so the robot holds still until a key moves it. Record
    through :meth:`wrap`'s environment, which starts the target at each reset, ends
    the episode on ``q``, shows the status and writes the view image.

    Args:
        env: The reaching environment (wrappers are looked through).
        keys: Where keys come from; the terminal by default.
        settings: Step size, workspace, key timeout, view image.
        display: Called with a :class:`TeleopStatus` after reset and each step; the
            default rewrites a status line on standard error; None shows nothing.
        **ik: ``action_noise`` (the recording's DART noise, default
            :data:`~dgac.robot.teacher.ACTION_NOISE`), ``chain``, ``gain``, ``ik_rounds`` of
            :class:`~dgac.robot.teacher.IKTeacher`.
    """

    name = "keyboard"

    def __init__(
        self,
        env: Any,
        *,
        keys: KeySource | None = None,
        settings: TeleopSettings | None = None,
        display: Callable[[TeleopStatus], None] | None | str = "terminal",
        **ik: Any,
    ) -> None:
        super().__init__(env, **ik)
        self.keys = keys if keys is not None else TerminalKeys()
        self.settings = settings if settings is not None else TeleopSettings()
        self._terminal_display = display == "terminal"
        self.display = terminal_display(waits=self.settings.wait_for_first_key) if display == "terminal" else display
        if self.settings.view_path is not None and getattr(self.env, "render_mode", None) != "rgb_array":
            raise DgacError("a view image needs the environment made with render_mode='rgb_array'")
        self.target = np.clip(self.env.fingertip_position(), self.settings.workspace_low, self.settings.workspace_high)
        self.last_key: str | None = None
        self.end_requested = False
        self._stop = False
        self._opened = False
        self._awaiting_first_key = False

    @property
    def stop_requested(self) -> bool:
        """Whether the person pressed ``Q`` (stop recording after this episode)."""
        return self._stop

    @property
    def metadata(self) -> dict[str, object]:
        """``teacher: keyboard``, the recording's ``action_noise`` and the step size (``teleop_step_m``)."""
        return {**super().metadata, "teleop_step_m": self.settings.step}

    def start_episode(self) -> None:
        """Put the target at the fingertip (call after each reset; :meth:`wrap` does)."""
        if not self._opened:
            # Switch the terminal mode only once there is something to steer.
            self.keys.open()
            self._opened = True
        self.target = np.clip(self.env.fingertip_position(), self.settings.workspace_low, self.settings.workspace_high)
        self.end_requested = False
        self.last_key = None
        self._awaiting_first_key = self.settings.wait_for_first_key

    def press(self, key: str | None) -> None:
        """Apply one key: move or hold the target, or note an end / stop request."""
        self.last_key = key
        if key == STOP_KEY:
            self._stop = True
        if key in (END_EPISODE_KEY, STOP_KEY):
            self.end_requested = True
        self.target = move_target(self.target, key, self.settings)

    def _goal(self, observation: np.ndarray) -> np.ndarray:
        if self._awaiting_first_key:
            self._awaiting_first_key = False
            # A poll of at least 50 ms: the wait needs no real-time pace, only not to spin.
            self.press(self.keys.wait_key(max(self.settings.key_timeout, 0.05)))
        else:
            self.press(self.keys.read_key(self.settings.key_timeout))
        return self.target

    def wrap(self, env: gym.Env) -> gym.Env:
        """``env`` with the teleoperation events: target at reset, ``q`` truncates, status, view image."""
        return TeleopEpisodes(env, self)

    def close(self) -> None:
        """Restore the terminal and release the kinematics client."""
        try:
            self.keys.close()
            if self._terminal_display and self._opened:
                sys.stderr.write("\n")  # leave the status line standing
        finally:
            super().close()


class TeleopEpisodes(gym.Wrapper):
    """The environment as the person experiences it (made by :meth:`Teleoperator.wrap`).

    ``reset`` starts the target at the fingertip; ``step`` truncates the episode when
    the person asked to end it, reports a :class:`TeleopStatus` and every
    ``view_every`` steps writes the camera image to ``view_path``.
    """

    def __init__(self, env: gym.Env, teleop: Teleoperator) -> None:
        super().__init__(env)
        self.teleop = teleop
        self.episode = -1
        self.steps = 0

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self.teleop.start_episode()
        self.episode += 1
        self.steps = 0
        self._report(info)
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        if self.teleop.end_requested and not terminated:
            truncated = True
        self._report(info)
        return obs, reward, terminated, truncated, info

    def _report(self, info: dict[str, Any]) -> None:
        teleop = self.teleop
        if teleop.display is not None:
            teleop.display(
                TeleopStatus(
                    episode=self.episode,
                    step=self.steps,
                    key=teleop.last_key,
                    target=tuple(float(v) for v in teleop.target),  # type: ignore[arg-type]
                    fingertip=tuple(float(v) for v in teleop.env.fingertip_position()),  # type: ignore[arg-type]
                    distance=float(info["distance"]),
                    success=bool(info["is_success"]),
                )
            )
        view = teleop.settings.view_path
        if view is not None and self.steps % teleop.settings.view_every == 0:
            from dgac.robot.viewer import save_frames

            save_frames([self.env.render()], view)
