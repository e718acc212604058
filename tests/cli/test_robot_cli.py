"""The robot's commands: record with each kind of teacher, write the URDF, render PNG and GIF."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image
from stable_baselines3 import PPO

import dgac.envs  # noqa: F401  (registers the robot envs)
from dgac.cli.main import main
from dgac.data import load_demonstrations
from dgac.robot import humanoid_urdf
from dgac.robot.teacher import ACTION_NOISE

ENV = "dgac/InMoovReach-v1"


def test_record_with_the_ik_teacher(tmp_path: Path) -> None:
    out = tmp_path / "ik"
    assert main(["record", "--teacher", "ik", "--env", ENV, "--episodes", "1", "--out", str(out)]) == 0
    demos = load_demonstrations(out)
    assert demos.num_episodes == 1 and demos.num_transitions == 200
    assert demos.metadata["teacher"] == "ik" and demos.env_id == ENV
    assert demos.metadata["action_noise"] == ACTION_NOISE
    assert -demos.episodes[0].rewards[-1] < 0.03  # the teacher reached the fruit
    # The env executed the teacher's action plus noise: the stored action, replayed alone, lands elsewhere.
    env = gym.make(ENV)
    try:
        env.reset(seed=demos.metadata["seed"])
        replayed, *_ = env.step(demos.episodes[0].actions[0])
    finally:
        env.close()
    assert np.max(np.abs(replayed - demos.episodes[0].observations[1])) > 1e-4


def test_record_with_the_ik_teacher_without_noise(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ik0"
    argv = ["record", "--teacher", "ik", "--env", ENV, "--episodes", "1", "--out", str(out), "--action-noise", "0"]
    assert main(argv) == 0
    demos = load_demonstrations(out)
    assert demos.metadata["action_noise"] == 0.0
    # Without noise the stored actions are the executed ones: replayed, they give the recorded observations.
    env = gym.make(ENV)
    try:
        env.reset(seed=demos.metadata["seed"])
        replayed = np.stack([env.step(a)[0] for a in demos.episodes[0].actions])
    finally:
        env.close()
    np.testing.assert_allclose(replayed, demos.episodes[0].observations[1:], atol=1e-5)
    with pytest.raises(SystemExit):
        main(["record", "--help"])
    assert f"(default: {ACTION_NOISE} for --teacher ik or keyboard, 0 for an --expert;" in " ".join(
        capsys.readouterr().out.split()
    )


def test_record_with_an_rl_expert_of_the_robot(tmp_path: Path) -> None:
    # The paper's RL expert path, with a tiny budget: 'dgac expert --algo ppo', then 'dgac record --expert'.
    expert_dir = tmp_path / "expert-run"
    hyperparams = '{"n_steps": 64, "batch_size": 64}'
    argv = ["expert", "--env", ENV, "--algo", "ppo", "--steps", "64", "--checkpoint-every", "64",
            "--hyperparams", hyperparams, "--out", str(expert_dir)]  # fmt: skip
    assert main(argv) == 0
    assert PPO.load(expert_dir / "expert.zip").num_timesteps == 64
    out = tmp_path / "expert"
    argv = ["record", "--expert", str(expert_dir / "expert.zip"), "--env", ENV, "--episodes", "1", "--out", str(out)]
    assert main(argv) == 0
    demos = load_demonstrations(out)
    assert demos.metadata["teacher"] == "expert" and demos.metadata["expert"] == "expert.zip"
    assert demos.num_transitions == 200


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["record", "--teacher", "ik", "--env", "Pendulum-v1", "--out", "x"], "dgac: error: teacher 'ik' needs a robot reaching env"),
        (["record", "--teacher", "nope", "--env", ENV, "--out", "x"], "dgac: error: unknown teacher 'nope'"),
        (["record", "--teacher", "keyboard", "--env", ENV, "--out", "x"], "dgac: error: the keyboard teacher needs an interactive terminal"),
        (["record", "--teacher", "keyboard", "--env", ENV, "--out", "x", "--teleop-step", "0"], "dgac: error: step must be in (0, 0.1]"),
        (["robot", "render", "--env", "Pendulum-v1", "--out", "x.png"], "dgac: error: dgac robot render needs a robot reaching env"),
        (["robot", "render", "--out", "x.jpg"], "dgac: error: cannot write x.jpg"),
    ],
)
def test_user_errors_are_one_line(
    argv: list[str], message: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)  # pytest's stdin is no TTY
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(message), err
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("extra", [[], ["--expert", "e.zip", "--teacher", "ik"]])
def test_record_needs_exactly_one_teacher(extra: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["record", "--env", ENV, "--out", "x", *extra])
    assert exit_info.value.code == 2 and "--expert" in capsys.readouterr().err


def test_robot_urdf(tmp_path: Path) -> None:
    assert main(["robot", "urdf", "--out", str(tmp_path / "robot.urdf")]) == 0
    assert (tmp_path / "robot.urdf").read_text(encoding="utf-8") == humanoid_urdf()


def test_robot_render_gif_is_deterministic_and_png_is_a_still(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    small = ["--width", "64", "--height", "48", "--seed", "1"]
    for name in ("a.gif", "b.gif"):
        argv = ["robot", "render", "--teacher", "ik", "--out", str(tmp_path / name), "--steps", "8", "--every", "4", *small]
        assert main(argv) == 0
    assert (tmp_path / "a.gif").read_bytes() == (tmp_path / "b.gif").read_bytes()
    with Image.open(tmp_path / "a.gif") as image:
        assert image.n_frames == 3 and image.size == (64, 48)
    capsys.readouterr()
    assert main(["robot", "render", "--out", str(tmp_path / "rest.png"), "--steps", "0", *small]) == 0
    assert f"({ENV}, rest pose, 0 steps)" in " ".join(capsys.readouterr().out.split())  # the default env
    with Image.open(tmp_path / "rest.png") as image:
        assert image.format == "PNG" and image.size == (64, 48)


def test_keyboard_teacher_through_the_registry(tmp_path: Path) -> None:
    from dgac.experiments.demos.teachers import TEACHERS, record_demonstrations
    from dgac.robot.teleop import ScriptedKeys, TeleopSettings

    assert sorted(TEACHERS) == ["ik", "keyboard"]
    keys = ScriptedKeys(["r", "r", "w", "q", "f", "Q"])  # episode 0: 4 steps; episode 1: 2 steps, then stop
    demos = record_demonstrations(
        ENV,
        tmp_path / "hand",
        teacher="keyboard",
        episodes=5,
        seed=0,
        teleop=TeleopSettings(key_timeout=0.0),
        teacher_options={"keys": keys, "display": None},
    )
    assert [len(e.actions) for e in demos.episodes] == [4, 2]
    loaded = load_demonstrations(tmp_path / "hand")
    assert loaded.metadata["teacher"] == "keyboard" and loaded.metadata["episodes"] == 2
    assert loaded.metadata["teleop_step_m"] == 0.01


def test_keyboard_options_are_refused_for_other_teachers(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["record", "--teacher", "ik", "--env", ENV, "--out", str(tmp_path / "x"), "--view", "v.png"]
    assert main(argv) == 2
    assert "are for --teacher keyboard" in capsys.readouterr().err
