"""Teleoperation driven programmatically: the target arithmetic, the key sources, recording by keys."""

from __future__ import annotations

import io
import os
import pty
import termios
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

from dgac.envs.inmoov import InMoovReachEnv
from dgac.errors import DgacError
from dgac.robot.teleop import (
    KEY_MOVES,
    ScriptedKeys,
    Teleoperator,
    TeleopSettings,
    TeleopStatus,
    TerminalKeys,
    move_target,
    terminal_display,
)

SETTINGS = TeleopSettings(step=0.02, key_timeout=0.0)



def _record(env: gym.Env, teleop: Teleoperator, **kwargs: Any) -> Any:
    """Record teleoperated episodes as ``dgac record --teacher keyboard`` does."""
    from dgac.data.recording import record_episodes

    return record_episodes(teleop, teleop.wrap(env), metadata=teleop.metadata, stop=lambda: teleop.stop_requested,
                           **kwargs)


def test_move_target_is_one_step_along_the_key_axis() -> None:
    start = np.array([0.4, -0.2, 1.2])
    expected = {
        "w": [0.4 + 0.02, -0.2, 1.2],
        "s": [0.4 - 0.02, -0.2, 1.2],
        "a": [0.4, -0.2 + 0.02, 1.2],
        "d": [0.4, -0.2 - 0.02, 1.2],
        "r": [0.4, -0.2, 1.2 + 0.02],
        "f": [0.4, -0.2, 1.2 - 0.02],
    }
    assert set(expected) == set(KEY_MOVES)
    for key, target in expected.items():
        assert move_target(start, key, SETTINGS).tolist() == target, key
    for key in (None, " ", "\r", "\n", "x", "q", "Q"):
        assert move_target(start, key, SETTINGS).tolist() == start.tolist(), key
    # The workspace clips: from its upper corner, moving out stays on the corner.
    corner = np.array(SETTINGS.workspace_high)
    for key in ("w", "a", "r"):
        assert move_target(corner, key, SETTINGS).tolist() == list(SETTINGS.workspace_high)
    assert move_target(np.array(SETTINGS.workspace_low), "s", SETTINGS).tolist() == list(SETTINGS.workspace_low)


@pytest.mark.parametrize(
    "kwargs",
    [{"step": 0.0}, {"step": 0.5}, {"key_timeout": -1}, {"workspace_low": (1.0, 0.0, 2.0)}, {"view_path": "x.jpg"}, {"view_every": 0}],
)
def test_settings_reject_bad_values(kwargs: dict) -> None:
    with pytest.raises(DgacError):
        TeleopSettings(**kwargs)


def keys_to(start: np.ndarray, goal: np.ndarray, step: float) -> list[str]:
    """The key presses that move a target from ``start`` to the grid point nearest ``goal``."""
    counts = np.rint((goal - start) / step).astype(int)
    keys: list[str] = []
    for count, (plus, minus) in zip(counts, (("w", "s"), ("a", "d"), ("r", "f")), strict=True):
        keys += [plus if count > 0 else minus] * abs(int(count))
    return keys


def test_scripted_keys_steer_the_fingertip_onto_the_fruit() -> None:
    env = gym.wrappers.TimeLimit(InMoovReachEnv(), max_episode_steps=200)
    try:
        script: list[str | None] = []
        lengths = []
        for seed in (0, 1):
            obs, _ = env.reset(seed=seed)
            start = env.unwrapped.fingertip_position()
            # Steer there, hold 40 steps for the arm to settle, end the episode.
            episode = [*keys_to(start, obs[53:], SETTINGS.step), *[None] * 40, "q"]
            script += episode
            lengths.append(len(episode))
        statuses: list[TeleopStatus] = []
        with Teleoperator(env, keys=ScriptedKeys(script), settings=SETTINGS, display=statuses.append) as teleop:
            demos = _record(env, teleop, episodes=2, seed=0, env_id="dgac/InMoovReach-v0")
    finally:
        env.close()
    assert demos.num_episodes == 2 and [len(e.actions) for e in demos.episodes] == lengths
    for episode in demos.episodes:
        assert episode.truncations[-1] and not episode.terminations.any()  # "q" cut the episode
        assert -episode.rewards[-1] < 0.03  # the fingertip ended within the success distance
        assert np.all(np.abs(episode.actions) <= 1) and episode.actions.shape[1] == 53
    assert demos.metadata["teacher"] == "keyboard" and demos.metadata["teleop_step_m"] == 0.02
    assert [s.step for s in statuses[: lengths[0] + 1]] == list(range(lengths[0] + 1))
    assert statuses[-1].success and statuses[-1].key == "q"


def test_the_recording_env_keeps_the_persons_clean_actions_and_executes_them_with_the_seeded_noise() -> None:
    from dgac.data.recording import record_episodes
    from dgac.robot.teacher import ACTION_NOISE, ActionNoise

    env = gym.wrappers.TimeLimit(InMoovReachEnv(), max_episode_steps=200)
    try:
        obs, _ = env.reset(seed=4)
        start = env.unwrapped.fingertip_position()
        script = [*keys_to(start, obs[53:], SETTINGS.step), *[None] * 10, "q"]
        with Teleoperator(env, keys=ScriptedKeys(script), settings=SETTINGS, display=None) as teleop:
            assert teleop.action_noise == ACTION_NOISE
            demos = record_episodes(teleop, teleop.recording_env(env), metadata=teleop.metadata, episodes=1, seed=4)
            episode = demos.episodes[0]
            # The recorded actions are the clean IK actions toward the key-moved target.
            target = np.clip(start, SETTINGS.workspace_low, SETTINGS.workspace_high)
            clean = []
            for key, observation in zip(script, episode.observations[:-1], strict=True):
                target = move_target(target, key, SETTINGS)
                clean.append(teleop.action_toward(target, observation[:53]))
        np.testing.assert_array_equal(episode.actions, np.stack(clean))
        # The env executed them through ActionNoise(env, 0.3) seeded by the reset seed.
        noisy = ActionNoise(env, ACTION_NOISE)
        replayed = [noisy.reset(seed=4)[0], *(noisy.step(action)[0] for action in episode.actions)]
        np.testing.assert_array_equal(np.stack(replayed), episode.observations)
        bare = [env.reset(seed=4)[0], *(env.step(action)[0] for action in episode.actions)]
        assert np.abs(np.stack(bare) - episode.observations).max() > 1e-3
    finally:
        env.close()
    assert demos.metadata["action_noise"] == ACTION_NOISE and demos.metadata["teacher"] == "keyboard"
    with pytest.raises(DgacError, match="action_noise must be a number of 0 or more"):
        Teleoperator(env, keys=ScriptedKeys([]), display=None, action_noise=float("nan"))


def test_no_key_holds_the_robot_still_and_Q_stops_recording() -> None:
    env = gym.wrappers.TimeLimit(InMoovReachEnv(), max_episode_steps=200)
    script = [None, None, " ", None, "\r", "Q"]
    try:
        with Teleoperator(env, keys=ScriptedKeys(script), settings=SETTINGS, display=None) as teleop:
            demos = _record(env, teleop, episodes=5, seed=3)
        without_wait = TeleopSettings(step=0.02, key_timeout=0.0, wait_for_first_key=False)
        with Teleoperator(env, keys=ScriptedKeys(script), settings=without_wait, display=None) as teleop:
            stepped = _record(env, teleop, episodes=5, seed=3)
    finally:
        env.close()
    # The target starts at the fingertip, so the IK pose is the current one: zero actions at the rest pose (to float32 rounding),
    # then only the corrections of the joints' sag under gravity (the teacher steers the observed angles).
    assert demos.num_episodes == 1 and demos.metadata["episodes"] == 1
    actions = demos.episodes[0].actions
    # The two Nones before the first key are no steps: the episode starts at " ".
    assert len(actions) == 4 and np.max(np.abs(actions[0])) < 1e-5 and np.max(np.abs(actions)) < 0.01
    assert [len(e.actions) for e in stepped.episodes] == [6]


def test_an_episode_waits_for_the_first_key_and_ends_holding_if_none_can_come() -> None:
    keys = ScriptedKeys([None, None, None, "w", None])
    assert keys.wait_key(0.0) == "w" and keys.remaining == 1
    assert keys.wait_key(0.0) is None and keys.remaining == 0  # at the script's end, no key can come
    shown = io.StringIO()
    display = terminal_display(shown)
    status = TeleopStatus(episode=0, step=0, key=None, target=(0.0, 0.0, 1.0), fingertip=(0.0, 0.0, 1.0),
                          distance=0.5, success=False)
    display(status)
    assert "the episode starts at your first key" in shown.getvalue()
    shown = io.StringIO()
    terminal_display(shown, waits=False)(status)
    assert "first key" not in shown.getvalue()


def test_view_image_is_written_every_n_steps(tmp_path: Path) -> None:
    view = tmp_path / "view.png"
    env = gym.wrappers.TimeLimit(InMoovReachEnv(render_mode="rgb_array", render_width=40, render_height=30), max_episode_steps=3)
    try:
        settings = TeleopSettings(key_timeout=0.0, view_path=str(view), view_every=2)
        with Teleoperator(env, keys=ScriptedKeys("w"), settings=settings, display=None) as teleop:
            _record(env, teleop, episodes=1, seed=0)
    finally:
        env.close()
    with Image.open(view) as image:
        assert image.size == (40, 30) and image.format == "PNG"


def test_view_needs_rendering() -> None:
    env = InMoovReachEnv()
    try:
        with pytest.raises(DgacError, match="render_mode"):
            Teleoperator(env, keys=ScriptedKeys(""), settings=TeleopSettings(view_path="v.png"))
    finally:
        env.close()


def test_terminal_keys_refuse_a_non_tty() -> None:
    read_end, write_end = os.pipe()
    try:
        with os.fdopen(read_end) as pipe:
            for stream in (io.StringIO(), pipe):
                with pytest.raises(DgacError, match="not a TTY"):
                    TerminalKeys(stream).open()
    finally:
        os.close(write_end)


def test_terminal_keys_read_a_pty_and_restore_it() -> None:
    master, slave = pty.openpty()
    try:
        with os.fdopen(slave, "r", closefd=False) as stream:
            before = termios.tcgetattr(slave)
            keys = TerminalKeys(stream)
            keys.open()
            assert termios.tcgetattr(slave) != before  # cbreak: no echo, no line buffering
            assert keys.read_key(0.0) is None
            os.write(master, b"w")
            assert keys.read_key(1.0) == "w"  # no enter needed
            os.write(master, b"aaaq d")
            assert keys.read_key(1.0) == "q"  # an end request wins over keys typed with it
            os.write(master, b"rrf")
            assert keys.read_key(1.0) == "f"  # only the latest of a burst: no queued moves
            keys.close()
            assert termios.tcgetattr(slave) == before
    finally:
        os.close(master)
        os.close(slave)
