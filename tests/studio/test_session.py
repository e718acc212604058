"""The live session: what the person and the teacher do is what is stepped, recorded and written."""

from __future__ import annotations

import time

import numpy as np
import pytest

from dgac.data import load_demonstrations
from dgac.errors import DgacError
from dgac.experiments.runs.evaluation import make_env
from dgac.robot.teacher import ACTION_NOISE, ActionNoise
from dgac.studio.session import LiveSession
from dgac.studio.workspace import Conflict, Workspace, save_dataset
from tests.studio.conftest import wait_for, wait_idle


def _replay(task_id: str, seed: int, actions: np.ndarray, *, action_noise: float = 0.0) -> np.ndarray:
    env = ActionNoise(make_env(task_id), action_noise) if action_noise else make_env(task_id)
    try:
        obs, _ = env.reset(seed=seed)
        observations = [obs]
        for action in actions:
            obs, *_ = env.step(action)
            observations.append(obs)
        return np.stack(observations)
    finally:
        env.close()


def test_the_teacher_button_records_the_ik_teacher(session: LiveSession, workspace: Workspace) -> None:
    status = session.reset("static", 3)
    assert (status["mode"], status["seed"], status["step"]) == ("idle", 3, 0)
    assert session.teacher()["mode"] == "teacher"
    final = wait_idle(session)
    (info,) = workspace.episodes("static")
    assert (info.source, info.seed, info.steps, info.env_id) == ("teacher", 3, 200, "dgac/InMoovReach-v1")
    assert info.action_noise == ACTION_NOISE
    # The scripted teacher reaches a static fruit (README: within 7 mm on seeds 0-29).
    assert info.success and info.final_distance < 0.03
    assert final["last_result"]["kept"] and final["last_result"]["episode"] == 1
    # The next episode starts at a fresh fruit.
    assert final["seed"] == 4
    episode = workspace.load_episode("static", 1)
    # The teacher's actions are recorded; they were executed with dgac record's recording noise.
    np.testing.assert_allclose(
        _replay("dgac/InMoovReach-v1", 3, episode.actions, action_noise=ACTION_NOISE), episode.observations, atol=1e-5
    )
    assert not np.allclose(_replay("dgac/InMoovReach-v1", 3, episode.actions), episode.observations, atol=1e-3)


def test_held_keys_move_the_hand_and_the_recorded_actions_are_the_stepped_ones(workspace: Workspace) -> None:
    # A person's pace (60 steps/s, the env's own clock), so that the keys are held from the first steps on.
    session = LiveSession(workspace, pace=60.0)
    try:
        _held_keys(session, workspace)
    finally:
        session.close()


def _held_keys(session: LiveSession, workspace: Workspace) -> None:
    session.reset("static", 0)
    start = np.array(session.status()["target"])
    session.record()
    session.set_keys(["up", "far"])
    wait_for(lambda: session.status()["step"] >= 20, "20 steps")
    session.set_keys([])
    moved = np.array(session.status()["target"]) - start
    status = session.stop()
    assert status["mode"] == "idle" and status["last_result"]["kept"]
    (info,) = workspace.episodes("static")
    assert info.source == "person" and info.seed == 0 and info.steps >= 20
    assert info.action_noise == ACTION_NOISE == session.status()["action_noise"]
    episode = workspace.load_episode("static", 1)
    assert episode.truncated and not episode.terminated
    # The hand's actions are recorded; the env executed them with the recording noise seeded by the reset seed.
    replayed = _replay("dgac/InMoovReach-v1", 0, episode.actions, action_noise=ACTION_NOISE)
    np.testing.assert_allclose(replayed, episode.observations, atol=1e-5)
    assert np.abs(episode.actions).max() > 0.1
    # 1 cm up and 1 cm farther (horizontally) per step while both keys were held.
    held_steps = round(moved[2] / 0.01)
    assert held_steps >= 10 and moved[2] == pytest.approx(0.01 * held_steps)
    assert np.linalg.norm(moved[:2]) == pytest.approx(0.01 * held_steps)


def _hold_still(workspace: Workspace, action_noise: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A person's episode whose one input is a click on the target's own pixel: actions, observations, target."""
    session = LiveSession(workspace, pace=1000.0, action_noise=action_noise)
    try:
        start = session.reset("static", seed)
        session.record()
        # The click starts the episode and leaves the target where the fingertip started (at its depth).
        session.set_pointer(*start["target_pixel"])
        wait_for(lambda: session.status()["step"] >= 30, "30 steps")
        target = np.array(session.status()["target"])
        assert target == pytest.approx(start["target"], abs=1e-9)
        session.stop()
        (info,) = [e for e in workspace.episodes("static") if e.seed == seed and e.action_noise == action_noise]
        episode = workspace.load_episode("static", info.id)
        return episode.actions, episode.observations, target
    finally:
        session.close()


def test_a_persons_recording_keeps_the_clean_ik_actions_and_executes_them_with_the_seeded_noise(
    workspace: Workspace,
) -> None:
    from dgac.robot.teleop import TeleopSettings
    from dgac.studio.session import StudioHand

    actions, observations, target = _hold_still(workspace, ACTION_NOISE, 7)
    env = make_env("dgac/InMoovReach-v1")
    try:
        with StudioHand(env, TeleopSettings(), action_noise=0.0) as hand:
            # Each recorded action is the hand's own, clean IK action toward the (unmoved) target.
            clean = np.stack([hand.action_toward(target, obs[:53]) for obs in observations[:-1]])
    finally:
        env.close()
    np.testing.assert_array_equal(actions, clean)
    # The episode is the env wrapped in ActionNoise(env, 0.3) stepped with those clean actions, seeded by the reset seed.
    np.testing.assert_array_equal(_replay("dgac/InMoovReach-v1", 7, actions, action_noise=ACTION_NOISE), observations)
    # The noise pushes the arm off the target, and the hand's actions steer it back (noiselessly, it would hold still).
    assert np.abs(actions).max() > 0.1
    quiet_actions, quiet_observations, quiet_target = _hold_still(workspace, 0.0, 7)
    np.testing.assert_array_equal(quiet_target, target)
    assert np.abs(quiet_actions).max() < 0.01
    # Noise 0 is the noiseless recording, bit for bit: the stored actions replayed in the bare env.
    np.testing.assert_array_equal(_replay("dgac/InMoovReach-v1", 7, quiet_actions), quiet_observations)
    saved = save_dataset(workspace, name="held", task="static", numbers=[1])
    assert saved["episode_action_noise"] == [ACTION_NOISE]
    assert load_demonstrations(workspace.inside("datasets", saved["name"], "dataset")).metadata["action_noise"] == ACTION_NOISE
    mixed = save_dataset(workspace, name="mixed", task="static", numbers=[1, 2])
    assert mixed["episode_action_noise"] == [ACTION_NOISE, 0.0]
    assert "action_noise" not in load_demonstrations(workspace.inside("datasets", mixed["name"], "dataset")).metadata
    with pytest.raises(DgacError, match="action_noise must be a number of 0 or more, got -0.1"):
        LiveSession(workspace, action_noise=-0.1)


def test_a_recording_waits_unstepped_for_the_persons_first_move(session: LiveSession, workspace: Workspace) -> None:
    session.reset("static", 4)
    session.record()
    time.sleep(0.2)  # 200 steps' time at the test's pace: none is stepped without a move
    waiting = session.status()
    assert (waiting["mode"], waiting["step"], waiting["awaiting_move"]) == ("recording", 0, True)
    assert session.stop()["last_result"]["kept"] is False
    session.record()
    session.set_keys(["up"])
    wait_for(lambda: session.status()["step"] >= 3, "3 steps")
    session.set_keys([])
    assert session.status()["awaiting_move"] is False
    status = session.stop()
    assert status["awaiting_move"] is False and status["last_result"]["kept"]
    (info,) = workspace.episodes("static")
    # The kept episode is the steps stepped after the move.
    episode = workspace.load_episode("static", info.id)
    assert len(episode.actions) == info.steps >= 3


def test_discard_keeps_nothing_and_commands_out_of_turn_are_refused(session: LiveSession, workspace: Workspace) -> None:
    with pytest.raises(Conflict, match="nothing is running"):
        session.stop()
    with pytest.raises(Conflict, match="nothing is running to discard"):
        session.discard()
    session.record()
    with pytest.raises(Conflict, match="while recording"):
        session.teacher()
    with pytest.raises(Conflict, match="cannot reset while recording"):
        session.reset("moving", 1)
    status = session.discard()
    assert status["mode"] == "idle" and status["message"] == "episode discarded"
    assert workspace.episodes("static") == []


def test_bad_input_is_refused(session: LiveSession) -> None:
    with pytest.raises(DgacError, match="unknown task"):
        session.reset("flying", 0)
    with pytest.raises(DgacError, match="seed must be"):
        session.reset("static", -1)
    with pytest.raises(DgacError, match="'held' must be a list"):
        session.set_keys(["jump"])
    with pytest.raises(DgacError, match="pointer u"):
        session.set_pointer(1000, 0)


def test_a_click_sends_the_target_there(session: LiveSession) -> None:
    session.reset("static", 0)
    session.record()
    session.set_pointer(200.0, 60.0)
    wait_for(lambda: session.status()["step"] >= 2, "a step")
    status = session.status()
    session.discard()
    # Kept inside the hand's box, the target lies on the clicked pixel's ray.
    assert status["target_pixel"] == pytest.approx([200.0, 60.0], abs=0.5)


def test_a_click_on_the_fruit_sends_the_target_to_its_centre(session: LiveSession) -> None:
    session.reset("static", 3)
    fruit_pixel = session.status()["fruit_pixel"]
    session.record()
    # 3 pixels off the fruit's centre is still on the fruit (radius 4 cm, about 9 pixels here).
    session.set_pointer(fruit_pixel[0] + 3.0, fruit_pixel[1])
    wait_for(lambda: session.status()["step"] >= 2, "a step")
    status = session.status()
    session.discard()
    assert status["top_view"]["target"] == pytest.approx(status["top_view"]["fruit"], abs=1e-9)
    assert status["target_pixel"] == pytest.approx(fruit_pixel, abs=1e-6)


@pytest.mark.parametrize(("env_id", "size"), [(None, 59), ("dgac/InMoovReachMoving-v0", 56)])
def test_moving_the_hand_while_a_policy_plays_takes_over_and_records_a_correction(
    session: LiveSession, workspace: Workspace, env_id: str | None, size: int
) -> None:
    seen: set[tuple[int, ...]] = set()

    def zero(obs: np.ndarray) -> np.ndarray:
        seen.add(obs.shape)
        return np.zeros(53, dtype=np.float32)

    session.reset("moving", 5)
    # A run taught on v0 plays on v0, where its observations are; its correction is recorded there.
    assert session.play(zero, "zero", env_id=env_id)["mode"] == "playing"
    assert session.status()["env_id"] == (env_id or "dgac/InMoovReachMoving-v1")
    wait_for(lambda: session.status()["step"] >= 10, "10 playing steps")
    session.set_keys(["left"])
    wait_for(lambda: session.status()["mode"] != "playing", "the take-over")
    session.set_keys([])
    final = wait_idle(session)
    (info,) = workspace.episodes("moving")
    assert info.source == "correction" and info.seed == 5 and info.env_id == (env_id or "dgac/InMoovReachMoving-v1")
    assert seen == {(size,)} and workspace.load_episode("moving", 1).observations.shape[1] == size
    # The corrected stretch executes the hand's actions with the recording noise: its stream, seeded by the reset
    # seed, starts at the take-over (the policy's steps drew none).
    assert info.action_noise == ACTION_NOISE
    episode = workspace.load_episode("moving", 1)
    noisy = ActionNoise(make_env(info.env_id), ACTION_NOISE)
    try:
        obs, _ = noisy.reset(seed=5)
        for _ in range(200):
            if np.array_equal(obs, episode.observations[0]):
                break
            obs, *_ = noisy.env.step(np.zeros(53, dtype=np.float32))  # the zero policy, stepped without noise
        replayed = np.stack([obs, *(noisy.step(action)[0] for action in episode.actions)])
    finally:
        noisy.close()
    np.testing.assert_array_equal(replayed, episode.observations)
    # The correction holds only the stretch after the take-over.
    assert 0 < info.steps < 200 - 10 + 1
    assert final["last_result"]["kept"] and final["seed"] == 6
    assert final["env_id"] == "dgac/InMoovReachMoving-v1"  # the next episode is on the task's own env
    with pytest.raises(Conflict, match="static task"):
        session.play(zero, "zero", env_id="dgac/InMoovReach-v0")
    with pytest.raises(DgacError, match="cannot play on 'Pendulum-v1'"):
        session.play(zero, "zero", env_id="Pendulum-v1")


def test_a_failing_policy_ends_its_episode_with_a_message(session: LiveSession) -> None:
    def broken(obs: np.ndarray) -> np.ndarray:
        raise DgacError("the model takes 17 values")

    session.play(broken, "broken")
    final = wait_idle(session)
    assert final["message"] == "the episode stopped: the model takes 17 values"
    assert session.teacher()["mode"] == "teacher"  # the session goes on
    session.discard()


def test_the_top_view_map_turns_with_the_camera(session: LiveSession) -> None:
    status = session.reset("static", 2)
    top = status["top_view"]
    # The target starts on the fingertip; heights are world z (the box's floor is at 1.05 m).
    assert top["target"] == pytest.approx(top["fingertip"])
    assert len(status["fruit_box"]) == 4 and all(corner[2] == pytest.approx(1.05) for corner in status["fruit_box"])
    session.record()
    session.set_keys(["far", "right"])
    wait_for(lambda: session.status()["step"] >= 5, "5 steps")
    session.set_keys([])
    moved = session.status()["top_view"]["target"]
    session.discard()
    # Q (far) moves the cross up the map and right moves it right, by the same 1 cm a step; the height stays.
    assert moved[0] - top["target"][0] == pytest.approx(moved[1] - top["target"][1])
    assert moved[0] - top["target"][0] >= 0.01 - 1e-9
    assert moved[2] == pytest.approx(top["target"][2])
