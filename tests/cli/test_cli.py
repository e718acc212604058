"""The command line end to end (record, pretrain, train, teach, evaluate) on a tiny budget."""

from __future__ import annotations

import csv
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO

from dgac.cli.main import main
from dgac.data import load_demonstrations
from tests.conftest import on_readonly_fs

TINY_PRETRAIN = [
    "--actor-epochs", "1", "--actor-steps-per-epoch", "256", "--actor-n-envs", "2",
    "--critic-epochs", "1", "--critic-steps-per-epoch", "256", "--critic-iterations", "2",
    "--clone-exploration-std", "preset",
]
TINY_TRAIN = ["--steps", "512", "--eval-every", "256", "--eval-episodes", "1", "--preset", "sb3:n_steps=256,batch_size=64"]


@pytest.fixture(scope="module")
def expert(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("expert") / "expert.zip"
    PPO("MlpPolicy", gym.make("Pendulum-v1"), seed=0, n_steps=256).save(path)
    return path


def test_record_pretrain_train_evaluate(tmp_path: Path, expert: Path, capsys: pytest.CaptureFixture[str]) -> None:
    demos = tmp_path / "demos"
    assert main(["record", "--expert", str(expert), "--env", "Pendulum-v1", "--episodes", "2", "--out", str(demos)]) == 0
    loaded = load_demonstrations(demos)
    assert loaded.num_episodes == 2 and loaded.num_transitions == 400
    assert "expert_mean_return" in loaded.metadata

    model = tmp_path / "pre.zip"
    args = ["pretrain", "--demos", str(demos), "--env", "Pendulum-v1", "--preset", "sb3", "--out", str(model)]
    assert main([*args, *TINY_PRETRAIN]) == 0
    assert model.exists()

    run = tmp_path / "run"
    assert main(["train", "--env", "Pendulum-v1", "--init", str(model), "--out", str(run), *TINY_TRAIN]) == 0
    with (run / "progress.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["timesteps"]) for r in rows][:3] == [0, 256, 512]

    assert main(["evaluate", str(run / "model.zip"), "--env", "Pendulum-v1", "--episodes", "2"]) == 0
    assert "Pendulum-v1: return" in capsys.readouterr().out


def test_an_expert_records_with_action_noise_and_the_dataset_keeps_its_clean_actions(
    tmp_path: Path, expert: Path
) -> None:
    from dgac.robot.teacher import ActionNoise

    demos = tmp_path / "noisy"
    argv = ["record", "--expert", str(expert), "--env", "Pendulum-v1", "--episodes", "1", "--seed", "7",
            "--out", str(demos), "--action-noise", "0.2"]  # fmt: skip
    assert main(argv) == 0
    loaded = load_demonstrations(demos)
    assert loaded.metadata["teacher"] == "expert" and loaded.metadata["action_noise"] == 0.2
    episode = loaded.episodes[0]
    model = PPO.load(expert)
    clean = [model.predict(obs, deterministic=True)[0] for obs in episode.observations[:-1]]
    np.testing.assert_allclose(episode.actions, np.clip(np.stack(clean), -2.0, 2.0), atol=1e-6)
    # The env executed them with the noise seeded by the reset seed: replayed so, they give the observations.
    noisy = ActionNoise(gym.make("Pendulum-v1"), 0.2)
    replayed = [noisy.reset(seed=7)[0], *(noisy.step(action)[0] for action in episode.actions)]
    np.testing.assert_allclose(np.stack(replayed), episode.observations, atol=1e-6)
    quiet = tmp_path / "quiet"
    assert main(["record", "--expert", str(expert), "--env", "Pendulum-v1", "--episodes", "1", "--seed", "7",
                 "--out", str(quiet)]) == 0  # fmt: skip
    plain = load_demonstrations(quiet)
    assert plain.metadata["action_noise"] == 0.0
    assert np.abs(plain.episodes[0].observations - episode.observations).max() > 1e-3


def test_teach_prints_both_initial_returns(tmp_path: Path, expert: Path, capsys: pytest.CaptureFixture[str]) -> None:
    demos = tmp_path / "demos"
    main(["record", "--expert", str(expert), "--env", "Pendulum-v1", "--episodes", "1", "--out", str(demos)])
    out = tmp_path / "teach"
    argv = ["teach", "--demos", str(demos), "--env", "Pendulum-v1", "--out", str(out), *TINY_TRAIN, *TINY_PRETRAIN]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "dgac pre-trained" in text and "ppo from scratch" in text
    assert (out / "pretrained.zip").exists() and (out / "model.zip").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evaluate", "missing.zip", "--env", "Pendulum-v1"], "dgac: error: no model file at missing.zip"),
        (["train", "--env", "NoSuchEnv-v0", "--out", "x"], "dgac: error: cannot make environment 'NoSuchEnv-v0'"),
        (["pretrain", "--demos", "nowhere", "--env", "Pendulum-v1", "--out", "m.zip"], "dgac: error: no Minari dataset at 'nowhere'"),
        (["train", "--env", "Pendulum-v1", "--out", "x", "--steps", "-5"], "dgac: error: steps must be positive, got -5"),
        (["train", "--env", "Pendulum-v1", "--out", "x", "--algo", "sac", "--preset", "paper"],
         "dgac: error: preset 'paper' does not apply to sac; choose one of sb3"),
        (["train", "--env", "Pendulum-v1", "--out", "x", "--replay-demos", "d"],
         "dgac: error: ppo has no replay buffer to seed with demonstrations; use one of sac, td3"),
        (["expert", "--env", "Pendulum-v1", "--out", "x", "--eval-every", "-1"],
         "dgac: error: eval_every must be 0 (no evaluation) or positive, got -1"),
        (["package", "--teacher", "ik", "--env", "dgac/InMoovReach-v0", "--out", "x", "--model", "best"],
         "dgac: error: --model applies to --expert-dir only; a teacher has no saved models"),
    ],
)
def test_user_errors_are_one_line(
    argv: list[str], message: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(message)
    assert err.count("\n") == 1 and "Traceback" not in err


def test_demos_for_another_env_are_refused(tmp_path: Path, expert: Path, capsys: pytest.CaptureFixture[str]) -> None:
    demos = tmp_path / "demos"
    main(["record", "--expert", str(expert), "--env", "Pendulum-v1", "--episodes", "1", "--out", str(demos)])
    capsys.readouterr()
    assert main(["pretrain", "--demos", str(demos), "--env", "Hopper-v5", "--out", str(tmp_path / "m.zip")]) == 2
    assert "does not match Hopper-v5's (11,)" in capsys.readouterr().err


TINY_OFF_POLICY = ["--actor-off-policy-steps", "128", "--actor-off-policy-gradient-steps", "1"]


@pytest.mark.parametrize("algo", ["a2c", "trpo", "sac", "td3"])
def test_pretrain_and_train_every_algorithm(
    algo: str, tmp_path: Path, expert: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    demos = tmp_path / "demos"
    main(["record", "--expert", str(expert), "--env", "Pendulum-v1", "--episodes", "1", "--out", str(demos)])
    model = tmp_path / "pre.zip"
    preset = ["--preset", "sb3"] if algo in ("a2c", "trpo") else []
    args = ["pretrain", "--demos", str(demos), "--env", "Pendulum-v1", "--algo", algo, "--out", str(model), *preset]
    assert main([*args, *TINY_PRETRAIN, *TINY_OFF_POLICY]) == 0
    printed = " ".join(capsys.readouterr().out.split())  # rich wraps long lines
    assert f"pre-trained {algo} on 1 demonstrations" in printed
    # The default actor learner (clone) never builds E_pi; one critic round of 256 frames.
    assert "action MSE on the demonstrations" in printed and "E_pi steps" not in printed
    assert "critic phase" in printed and "(256 E_v frames)" in printed
    run = tmp_path / "run"
    # sac / td3 have only sb3 presets, their default; a2c / trpo take the sb3 one for shorter rollouts.
    preset = ["--preset", "sb3"] if algo in ("a2c", "trpo") else []
    train = ["train", "--env", "Pendulum-v1", "--algo", algo, "--init", str(model), "--out", str(run), *preset]
    assert main([*train, "--steps", "256", "--eval-every", "128", "--eval-episodes", "1"]) == 0
    with (run / "progress.csv").open() as handle:
        assert [int(r["timesteps"]) for r in csv.DictReader(handle)][:1] == [0]
    assert (run / "model.zip").exists() and not (run / "checkpoints").exists()


def test_teach_sac_with_a_seeded_replay_buffer(tmp_path: Path, expert: Path, capsys: pytest.CaptureFixture[str]) -> None:
    demos = tmp_path / "demos"
    main(["record", "--expert", str(expert), "--env", "Pendulum-v1", "--episodes", "1", "--out", str(demos)])
    out = tmp_path / "teach"
    argv = ["teach", "--demos", str(demos), "--env", "Pendulum-v1", "--algo", "sac", "--out", str(out), "--replay-demos",
            "--steps", "128", "--eval-every", "128", "--eval-episodes", "1", *TINY_PRETRAIN, *TINY_OFF_POLICY]
    assert main(argv) == 0
    assert "sac from scratch" in capsys.readouterr().out
    assert '"replay_demos"' in (out / "run.json").read_text()


def test_algorithm_choices_are_the_registered_adapters(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    assert "one of a2c, ppo, sac, td3, trpo" in " ".join(capsys.readouterr().out.split())


@pytest.mark.parametrize(
    ("argv", "target", "message"),
    [
        (["train", "--env", "Pendulum-v1", "--out", "run"], "dgac.experiments.runs.training.train",
         "dgac: interrupted; run the same command again to resume\n"),
        (["pretrain", "--demos", "d", "--env", "Pendulum-v1", "--out", "m.zip"], "dgac.experiments.runs.teach.load_for_env",
         "dgac: interrupted before it finished; run it again to start over\n"),
    ],
)  # fmt: skip
def test_interruption_says_whether_a_rerun_resumes(
    argv: list[str], target: str, message: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(target, interrupted)
    assert main(argv) == 130
    assert capsys.readouterr().err == message


def test_dgac_warnings_print_as_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    from dgac.cli import main as cli_main
    from dgac.errors import DgacWarning

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = cli_main._show_warning
        warnings.warn("the kernel will pay almost nothing; set --actor-initial-std 0.6", DgacWarning, stacklevel=1)
    assert capsys.readouterr().err == "dgac: warning: the kernel will pay almost nothing; set --actor-initial-std 0.6\n"


def _no_work(*args: object, **kwargs: object) -> None:
    raise AssertionError("the command started working before it checked --out")


@pytest.mark.parametrize(
    ("command", "make", "out", "message"),
    [
        ("pretrain", "dir", "m.zip", "--out {t}/m.zip is a directory; pass a file path, e.g. {t}/m.zip/model.zip"),
        ("pretrain", "file", "m.zip", "--out {t}/m.zip exists; pass --overwrite to replace it, or another --out"),
        ("pretrain", "file", "m.zip/x.zip", "cannot create --out {t}/m.zip/x.zip: {t}/m.zip is a file; pass another --out"),
        ("pretrain", "tb-file", "m.zip",
         "the TensorBoard directory of --out {t}/m_tb is a file, not a directory; pass another --out"),
        ("teach", "file", "m.zip", "--out {t}/m.zip is a file, not a directory; pass another --out"),
        ("teach", "file", "m.zip/run", "cannot create --out {t}/m.zip/run: {t}/m.zip is a file; pass another --out"),
        ("train", "file", "m.zip", "--out {t}/m.zip is a file, not a directory; pass another --out"),
    ],
)  # fmt: skip
def test_a_bad_out_is_refused_before_any_work(
    command: str, make: str, out: str, message: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    if make == "dir":
        (tmp_path / "m.zip").mkdir()
    elif make == "file":
        (tmp_path / "m.zip").write_text("keep")
    else:
        (tmp_path / "m_tb").write_text("keep")
    for work in ("dgac.experiments.runs.teach.load_for_env", "dgac.experiments.runs.teach.pretrain_model",
                 "dgac.experiments.runs.training.make_env"):
        monkeypatch.setattr(work, _no_work)
    argv = {
        "pretrain": ["pretrain", "--demos", "d", "--env", "Pendulum-v1"],
        "teach": ["teach", "--demos", "d", "--env", "Pendulum-v1"],
        "train": ["train", "--env", "Pendulum-v1"],
    }[command]
    assert main([*argv, "--out", str(tmp_path / out)]) == 2
    err = capsys.readouterr().err
    assert err == f"dgac: error: {message.format(t=tmp_path)}\n"
    assert (tmp_path / "m.zip").is_dir() if make == "dir" else (tmp_path / ("m.zip" if make == "file" else "m_tb")).read_text() == "keep"


def test_pretrain_overwrites_only_with_overwrite(tmp_path: Path, expert: Path, capsys: pytest.CaptureFixture[str]) -> None:
    demos = tmp_path / "demos"
    main(["record", "--expert", str(expert), "--env", "Pendulum-v1", "--episodes", "1", "--out", str(demos)])
    model = tmp_path / "m.zip"
    model.write_text("old")
    args = ["pretrain", "--demos", str(demos), "--env", "Pendulum-v1", "--preset", "sb3", "--out", str(model), *TINY_PRETRAIN]
    assert main(args) == 2 and model.read_text() == "old"
    assert main([*args, "--overwrite"]) == 0
    assert PPO.load(model).observation_space.shape == (3,)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "--env", "Pendulum-v1", "--out", "{ro}/run"],
         "cannot write --out {ro}/run: {ro}: Read-only file system; pass another --out"),
        (["teach", "--demos", "d", "--env", "Pendulum-v1", "--out", "{ro}/run"],
         "cannot write --out {ro}/run: {ro}: Read-only file system; pass another --out"),
        (["pretrain", "--demos", "d", "--env", "Pendulum-v1", "--out", "{ro}/m.zip"],
         "cannot write --out {ro}/m.zip: {ro}: Read-only file system; pass another --out"),
        # The model's directory is writable, its TensorBoard directory ({ro} = .../m_tb) is not.
        (["pretrain", "--demos", "d", "--env", "Pendulum-v1", "--out", "{t}/m.zip"],
         "cannot write the TensorBoard directory of --out {ro}: {ro}: Read-only file system; pass another --out"),
    ],
)  # fmt: skip
def test_an_out_on_a_read_only_filesystem_is_one_line(argv: list[str], message: str, tmp_path: Path) -> None:
    argv = [a.replace("{t}", str(tmp_path)) for a in argv]
    done = on_readonly_fs([sys.executable, "-m", "dgac.cli.main", *argv], tmp_path, name="m_tb")
    assert done.returncode == 2, done.stderr
    assert done.stderr == f"dgac: error: {message.format(ro=tmp_path / 'm_tb')}\n"


WALKER = Path(__file__).resolve().parents[2] / "data" / "demos" / "Walker2d-v5" / "dataset"


@pytest.mark.parametrize(
    "argv",
    [
        ["pretrain", "--out", "{t}/m.zip"],
        ["teach", "--out", "{t}/run"],
        ["train", "--algo", "sac", "--replay-demos", str(WALKER), "--out", "{t}/run"],
    ],
)
def test_demos_recorded_in_another_env_are_refused_unless_allowed(
    argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Walker2d-v5 and HalfCheetah-v5 have the same spaces (17 observations, 6 actions in [-1, 1]): only the id differs.
    def reached(*args: object, **kwargs: object) -> None:
        from dgac.errors import DgacError

        raise DgacError("reached pre-training")

    monkeypatch.setattr("dgac.experiments.runs.teach.pretrain_model", reached)
    from dgac.experiments.runs import training

    real_load = training.load_demonstrations

    def loaded_then_reached(*args: object, **kwargs: object) -> None:
        real_load(*args, **kwargs)  # type: ignore[arg-type]
        reached()

    monkeypatch.setattr(training, "load_demonstrations", loaded_then_reached)
    demos = [] if argv[0] == "train" else ["--demos", str(WALKER)]
    args = [a.replace("{t}", str(tmp_path)) for a in [*argv, *demos, "--env", "HalfCheetah-v5"]]
    assert main(args) == 2
    assert capsys.readouterr().err == (
        "dgac: error: the demonstrations were recorded in Walker2d-v5, not HalfCheetah-v5; use demonstrations "
        "recorded in HalfCheetah-v5, or pass --allow-env-mismatch to use them anyway\n"
    )
    assert not (tmp_path / "run").exists() and not (tmp_path / "m.zip").exists()
    assert main([*args, "--allow-env-mismatch"]) == 2
    assert capsys.readouterr().err == "dgac: error: reached pre-training\n"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--threads", "0", "train", "--env", "Pendulum-v1", "--out", "run"], "--threads must be positive, got 0"),
        (["train", "--env", "Pendulum-v1", "--out", "run", "--preset", "paper:learning_rate=nan"],
         "learning_rate must be a number, got nan"),
        (["train", "--env", "Pendulum-v1", "--out", "run", "--preset", "paper:learning_rate=-1"],
         "learning_rate must be a positive number, got -1.0"),
        (["teach", "--demos", "d", "--env", "Pendulum-v1", "--out", "run", "--preset", "paper:net_arch=0x0"],
         "net_arch sizes must be positive, got 0x0; write e.g. 64x64"),
        (["pretrain", "--demos", "d", "--env", "Pendulum-v1", "--out", "m.zip", "--preset", "paper:net_arch=0x0"],
         "net_arch sizes must be positive, got 0x0; write e.g. 64x64"),
    ],
)  # fmt: skip
def test_meaningless_settings_are_one_line_errors_before_any_work(
    argv: list[str], message: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert capsys.readouterr().err == f"dgac: error: {message}\n"
    assert list(tmp_path.iterdir()) == []


def test_record_by_a_minari_id_and_read_it_back_by_that_id(
    tmp_path: Path, expert: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import minari

    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    record = ["record", "--expert", str(expert), "--env", "Pendulum-v1", "--episodes", "2"]
    assert main([*record, "--dataset-id", "test/pendulum/expert-v0"]) == 0
    assert (root / "test" / "pendulum" / "expert-v0" / "data" / "main_data.hdf5").is_file()
    assert list(minari.list_local_datasets()) == ["test/pendulum/expert-v0"]
    assert minari.load_dataset("test/pendulum/expert-v0").total_episodes == 2
    model = tmp_path / "pre.zip"
    pretrain = ["pretrain", "--env", "Pendulum-v1", "--preset", "sb3", "--out", str(model), *TINY_PRETRAIN]
    assert main([*pretrain, "--demos", "test/pendulum/expert-v0"]) == 0 and model.exists()
    # A three-level id also names a dataset written outside the root.
    assert main([*record, "--episodes", "1", "--out", str(tmp_path / "d"), "--dataset-id", "a/b/c-v0"]) == 0
    assert minari.MinariDataset(tmp_path / "d" / "data").spec.dataset_id == "a/b/c-v0"
    capsys.readouterr()
    assert main([*pretrain, "--demos", "mujoco/hopper/expert-v0", "--overwrite"]) == 2
    assert capsys.readouterr().err == (
        f"dgac: error: no dataset 'mujoco/hopper/expert-v0': no such directory, nor a local Minari dataset in {root}; "
        "if it is a remote Minari dataset, download it first with 'minari download mujoco/hopper/expert-v0'\n"
    )


def test_record_settles_where_the_dataset_goes_before_recording(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    # The expert does not exist: these fail on the place, before loading it.
    record = ["record", "--expert", str(tmp_path / "missing.zip"), "--env", "Pendulum-v1"]
    assert main(record) == 2
    assert capsys.readouterr().err.startswith("dgac: error: say where the dataset goes: a dataset directory (--out DIR)")
    assert main([*record, "--out", str(root / "demos")]) == 2
    assert capsys.readouterr().err.startswith(f"dgac: error: {root / 'demos'} lies in Minari's datasets root {root}")
    assert main([*record, "--dataset-id", "hopper"]) == 2
    assert capsys.readouterr().err.startswith("dgac: error: invalid dataset id 'hopper'; use the form")
    # A package holds its dataset in 'dataset/', which is no id, so it goes outside the root.
    assert main(["package", "--teacher", "ik", "--env", "dgac/InMoovReach-v0", "--out", str(root / "robot")]) == 2
    assert capsys.readouterr().err == (
        f"dgac: error: {root / 'robot' / 'dataset'} lies in Minari's datasets root {root}, where the dataset "
        f"'dgac/inmoovreach-v0-ik-v0' belongs at {root / 'dgac' / 'inmoovreach-v0-ik-v0'}; write it there "
        "('dgac record --dataset-id dgac/inmoovreach-v0-ik-v0' without --out) or outside the root\n"
    )
    assert not root.exists() or list(root.iterdir()) == []


def test_pretrain_passes_its_target_as_training_resolves_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--algo``, ``--preset`` and ``--seed`` are the target's (``TrainSettings``'), passed as the resolved preset."""
    from dgac.algorithms import get_preset
    from dgac.errors import DgacError
    from dgac.pretraining import CriticPretrainSettings, PretrainSettings

    seen: dict[str, object] = {}

    def reached(demos: object, env_id: str, settings: object, hyperparams: object, *, seed: int, **kwargs: object) -> None:
        seen.update(env_id=env_id, settings=settings, hyperparams=hyperparams, seed=seed)
        raise DgacError("reached pre-training")

    monkeypatch.setattr("dgac.experiments.runs.teach.load_for_env", lambda *args, **kwargs: None)
    monkeypatch.setattr("dgac.experiments.runs.teach.pretrain_model", reached)
    argv = ["pretrain", "--demos", "d", "--env", "Pendulum-v1", "--out", str(tmp_path / "m.zip"), "--algo", "sac",
            "--preset", "sb3:tau=0.01", "--seed", "7", "--critic-epochs", "0"]
    assert main(argv) == 2
    assert capsys.readouterr().err == "dgac: error: reached pre-training\n"
    assert seen == {
        "env_id": "Pendulum-v1",
        "settings": PretrainSettings(critic=CriticPretrainSettings(epochs=0)),
        "hyperparams": get_preset("sb3:tau=0.01", "sac"),
        "seed": 7,
    }
