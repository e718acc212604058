"""Training runs: evaluations at 0 steps and at intervals, resuming after an interruption."""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path

import pytest
import torch
from stable_baselines3 import PPO

from dgac.algorithms import get_preset
from dgac.algorithms.model_files import load_model
from dgac.algorithms.stock_zip import saving_class
from dgac.algorithms.value_fit import PPOWithValueFit
from dgac.data import Demonstrations
from dgac.errors import DgacError
from dgac.experiments.runs import training
from dgac.experiments.runs.training import TrainSettings, read_progress, train

SETTINGS = TrainSettings(env_id="Pendulum-v1", steps=4096, eval_every=1024, eval_episodes=1, preset="sb3", seed=2)


def test_progress_rows_fall_after_the_update_past_each_interval(tmp_path: Path) -> None:
    # sb3's PPO collects 2,048-step rollouts: the evaluation due at 1,024 steps waits
    # for the update on the first rollout, and scores the policy after it.
    result = train(SETTINGS, tmp_path / "run")
    steps = [int(r["timesteps"]) for r in result.progress]
    assert steps == [0, 2048, 4096]
    assert read_progress(tmp_path / "run" / "progress.csv") == result.progress
    assert (tmp_path / "run" / "model.zip").exists()
    assert (tmp_path / "run" / "train.monitor.csv").exists()
    assert any((tmp_path / "run" / "tb").iterdir())
    # Only resuming needs checkpoints: a finished run keeps none.
    assert not (tmp_path / "run" / training.CHECKPOINT).exists()
    assert not (tmp_path / "run" / training.CHECKPOINTS).exists()
    # A finished run is not trained again.
    again = train(SETTINGS, tmp_path / "run")
    assert again.progress == result.progress


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return PPO.load(path, device="cpu").policy.state_dict()


def test_a_one_rollout_run_trains_on_its_rollout(tmp_path: Path) -> None:
    from dgac.experiments.runs.teach import scratch_model

    scratch_model("Pendulum-v1", algo="ppo", preset="sb3", seed=2).save(tmp_path / "start.zip")
    one = TrainSettings(
        env_id="Pendulum-v1", steps=2048, eval_every=2048, eval_episodes=1, preset="sb3", seed=2, anchors=("none",)
    )
    result = train(one, tmp_path / "run", init=tmp_path / "start.zip")
    assert [int(r["timesteps"]) for r in result.progress] == [0, 2048]
    start, final = _weights(tmp_path / "start.zip"), _weights(result.model_path)
    changed = [k for k in start if not torch.equal(start[k], final[k])]
    assert "action_net.weight" in changed and "value_net.weight" in changed
    # The row at 2,048 scores the updated policy, not the start again.
    assert result.progress[1]["eval_mean_return"] != result.progress[0]["eval_mean_return"]
    # TensorBoard has both evaluations under EvalCallback's name, and the update's losses.
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (events,) = (tmp_path / "run" / "tb").glob("*/events.out.tfevents.*")
    scalars = EventAccumulator(str(events)).Reload()
    assert [e.step for e in scalars.Scalars("eval/mean_reward")] == [0, 2048]
    assert [e.value for e in scalars.Scalars("eval/mean_reward")] == pytest.approx(
        [r["eval_mean_return"] for r in result.progress]
    )
    assert [e.step for e in scalars.Scalars("train/value_loss")] == [2048]


def test_a_budget_is_rounded_up_to_whole_rollouts(tmp_path: Path) -> None:
    odd = TrainSettings(env_id="Pendulum-v1", steps=3000, eval_every=1024, eval_episodes=1, preset="sb3", seed=2)
    assert [int(r["timesteps"]) for r in train(odd, tmp_path / "run").progress] == [0, 2048, 4096]


def _crash_at_step(step: int, monkeypatch: pytest.MonkeyPatch, settings: TrainSettings, out: Path, **kwargs) -> None:
    """Run ``train`` until it is killed at env step ``step`` (mid-rollout), as ``kill -9`` would leave it."""

    def step_then_crash(self) -> bool:
        if self.num_timesteps == step:
            raise KeyboardInterrupt
        return True

    with monkeypatch.context() as patch:
        patch.setattr(training.EvaluationCallback, "_on_step", step_then_crash)
        with pytest.raises(KeyboardInterrupt):
            train(settings, out, **kwargs)


def _episodes(monitor: Path) -> list[tuple[str, str]]:
    """(return, length) of each episode in a monitor file (its wall times differ from run to run)."""
    return [tuple(line.split(",")[:2]) for line in monitor.read_text().splitlines()[2:]]


@pytest.mark.parametrize(
    "settings",
    [
        SETTINGS,
        TrainSettings(env_id="Pendulum-v1", steps=1200, eval_every=400, eval_episodes=1, seed=2,
                      preset="paper:n_steps=400,batch_size=400,value_epochs=3"),
        TrainSettings(env_id="Pendulum-v1", algo="sac", steps=500, eval_every=250, eval_episodes=1, seed=2,
                      preset="sb3:learning_starts=100"),
    ],
    ids=["ppo-sb3", "ppo-paper", "sac"],
)
def test_a_killed_and_resumed_run_ends_as_an_uninterrupted_one(
    settings: TrainSettings, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    whole = train(settings, tmp_path / "whole")
    second = int(whole.progress[1]["timesteps"])
    # Killed 50 steps past its first checkpoint after 0, mid-episode (Pendulum's last 200).
    _crash_at_step(second + 50, monkeypatch, settings, tmp_path / "run")
    cut = read_progress(tmp_path / "run" / "progress.csv")
    assert [int(r["timesteps"]) for r in cut] == [0, second]
    resumed = train(settings, tmp_path / "run")
    assert [(r["timesteps"], r["eval_mean_return"]) for r in resumed.progress] == [
        (r["timesteps"], r["eval_mean_return"]) for r in whole.progress
    ]
    algorithm = type(training._load_checkpoint(whole.model_path, settings))
    expected = algorithm.load(whole.model_path, device="cpu").policy.state_dict()
    got = algorithm.load(resumed.model_path, device="cpu").policy.state_dict()
    assert expected.keys() == got.keys()
    for key in expected:
        assert torch.equal(expected[key], got[key]), key
    # The episodes that ended after the checkpoint were trained again: the monitor
    # file holds each episode of the final trajectory once.
    assert _episodes(tmp_path / "run" / "train.monitor.csv") == _episodes(tmp_path / "whole" / "train.monitor.csv")


def test_a_run_killed_between_its_checkpoint_and_its_row_evaluates_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    whole = train(SETTINGS, tmp_path / "whole")
    real = training.write_progress

    def crash_before_the_second_row(path, rows):
        if len(rows) == 2:
            raise KeyboardInterrupt
        real(path, rows)

    with monkeypatch.context() as patch:
        patch.setattr(training, "write_progress", crash_before_the_second_row)
        with pytest.raises(KeyboardInterrupt):
            train(SETTINGS, tmp_path / "run")
    assert [int(r["timesteps"]) for r in read_progress(tmp_path / "run" / "progress.csv")] == [0]
    resumed = train(SETTINGS, tmp_path / "run")
    assert [r["eval_mean_return"] for r in resumed.progress] == [r["eval_mean_return"] for r in whole.progress]


def test_a_run_refused_on_its_settings_leaves_no_directory(tmp_path: Path) -> None:
    from stable_baselines3 import SAC

    SAC("MlpPolicy", "Pendulum-v1", seed=0).save(tmp_path / "sac.zip")
    with pytest.raises(DgacError, match=r"^the --init model is a SAC model"):
        train(SETTINGS, tmp_path / "run", init=tmp_path / "sac.zip")
    assert not (tmp_path / "run").exists()
    # An existing directory is kept, without a run.json.
    (tmp_path / "mine").mkdir()
    with pytest.raises(DgacError, match=r"^the --init model is a SAC model"):
        train(SETTINGS, tmp_path / "mine", init=tmp_path / "sac.zip")
    assert not (tmp_path / "mine" / "run.json").exists()


def test_a_resumed_run_keeps_the_class_its_preset_builds(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # ``paper`` builds PPOWithValueFit; its checkpoint must not come back as plain PPO
    # (which would drop the value passes for the rest of the run).
    settings = TrainSettings(env_id="Pendulum-v1", steps=800, eval_every=400, eval_episodes=1,
                             preset="paper:n_steps=400,batch_size=400,value_epochs=3", seed=2)
    _crash_at_step(450, monkeypatch, settings, tmp_path / "run")
    resumed = training._load_checkpoint(training.latest_checkpoint(tmp_path / "run"), settings)
    assert type(resumed) is saving_class(PPOWithValueFit) and resumed.value_epochs == 3
    _crash_at_step(2100, monkeypatch, SETTINGS, tmp_path / "sb3")
    assert type(training._load_checkpoint(training.latest_checkpoint(tmp_path / "sb3"), SETTINGS)) is saving_class(PPO)


def test_a_run_started_from_clipped_members_resumes_to_the_uninterrupted_result(
    pendulum_demos: Demonstrations, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The default pre-training joins clipped members, so the run's policy class is the
    # start's, not the preset's: its checkpoint must load as that class.
    from dgac import _io
    from dgac.algorithms.policies import ClippedMembersActorCriticPolicy
    from dgac.data import save_demonstrations
    from dgac.experiments.runs.teach import load_for_env, pretrain_model
    from dgac.pretraining import CloneSettings, CriticPretrainSettings, PretrainSettings

    settings = PretrainSettings(
        clone=CloneSettings(max_steps=12, min_steps=0, members=2, join="clipped"),
        critic=CriticPretrainSettings(epochs=1, steps_per_epoch=256, iterations=2),
    )
    demos = load_for_env(save_demonstrations(pendulum_demos, tmp_path / "demos"), "Pendulum-v1")
    start, _ = pretrain_model(demos, "Pendulum-v1", settings, get_preset(None, "ppo"), seed=1)
    _io.save_zip(tmp_path / "start.zip", start.save)
    run = TrainSettings(env_id="Pendulum-v1", steps=512, eval_every=256, eval_episodes=1, seed=2,
                        preset="paper:n_steps=128,batch_size=128,n_epochs=2,value_epochs=2")
    whole = train(run, tmp_path / "whole", init=tmp_path / "start.zip")
    _crash_at_step(300, monkeypatch, run, tmp_path / "run", init=tmp_path / "start.zip")
    checkpoint = training._load_checkpoint(training.latest_checkpoint(tmp_path / "run"), run)
    assert isinstance(checkpoint.policy, ClippedMembersActorCriticPolicy) and checkpoint.policy.clipped_members == 2
    resumed = train(run, tmp_path / "run", init=tmp_path / "start.zip")
    assert [(r["timesteps"], r["eval_mean_return"]) for r in resumed.progress] == [
        (r["timesteps"], r["eval_mean_return"]) for r in whole.progress
    ]
    expected = load_model(whole.model_path).policy.state_dict()
    got = load_model(resumed.model_path).policy.state_dict()
    assert expected.keys() == got.keys()
    for key in expected:
        assert torch.equal(expected[key], got[key]), key


def test_other_settings_in_the_same_directory_are_refused(tmp_path: Path) -> None:
    train(SETTINGS, tmp_path / "run")
    other = TrainSettings(env_id="Pendulum-v1", steps=4096, eval_every=1024, eval_episodes=1, preset="sb3", seed=3)
    with pytest.raises(DgacError, match=r"holds a run with other settings: seed=2 \(now 3\); use another --out"):
        train(other, tmp_path / "run")


def test_bad_settings() -> None:
    with pytest.raises(DgacError, match=r"^steps must be positive, got 0$"):
        TrainSettings(env_id="Pendulum-v1", steps=0)
    with pytest.raises(DgacError, match=r"^unknown preset 'fast'; choose one of paper, sb3$"):
        TrainSettings(env_id="Pendulum-v1", preset="fast")


def test_success_rate_column_is_written_only_when_every_row_has_it(tmp_path: Path) -> None:
    row = {"timesteps": 0.0, "eval_mean_return": -1.5, "eval_std_return": 0.5, "eval_episodes": 2.0, "wall_time_s": 0.25}
    path = tmp_path / "progress.csv"
    training.write_progress(path, [row])
    assert path.read_text().splitlines()[0] == "timesteps,eval_mean_return,eval_std_return,eval_episodes,wall_time_s"
    training.write_progress(path, [{**row, "eval_success_rate": 0.5}])
    assert path.read_text().splitlines() == [
        "timesteps,eval_mean_return,eval_std_return,eval_episodes,wall_time_s,eval_success_rate",
        "0,-1.5,0.5,2,0.25,0.5",
    ]
    assert read_progress(path) == [{**row, "eval_success_rate": 0.5}]


def test_the_preset_defaults_to_the_algorithms_own() -> None:
    assert TrainSettings(env_id="Pendulum-v1").preset == "paper"
    assert TrainSettings(env_id="Pendulum-v1", algo="td3").preset == "sb3"


def test_an_ensemble_start_trains_on_its_wider_policy_layers_and_other_shapes_are_refused(
    tmp_path: Path, pendulum_demos: object
) -> None:
    from dgac.experiments.runs.teach import pretrain_model
    from dgac.pretraining import CloneSettings, CriticPretrainSettings, PretrainSettings

    one = replace(SETTINGS, steps=2048, eval_every=2048)
    pretrain = PretrainSettings(
        clone=CloneSettings(max_steps=12, min_steps=0, members=2, join="bounded"), critic=CriticPretrainSettings(epochs=0)
    )
    model, _ = pretrain_model(pendulum_demos, "Pendulum-v1", pretrain, one.hyperparams, seed=2)  # type: ignore[arg-type]
    model.save(tmp_path / "ensemble.zip")
    result = train(one, tmp_path / "run", init=tmp_path / "ensemble.zip")
    trained = PPO.load(result.model_path, device="cpu")
    assert trained.policy_kwargs["net_arch"] == {"pi": [128, 128, 2], "vf": [64, 64]}
    # The run starts from the ensemble itself, every tensor of it.
    from dgac.experiments.runs.evaluation import make_env

    built = training.build_model(one, make_env("Pendulum-v1"), init=str(tmp_path / "ensemble.zip"), tensorboard_log=None)
    state = model.policy.state_dict()
    assert all(torch.equal(built.policy.state_dict()[key], state[key]) for key in state)
    wider = PPO("MlpPolicy", "Pendulum-v1", policy_kwargs={"net_arch": {"pi": [96, 64], "vf": [64, 64]}}, seed=0)
    wider.save(tmp_path / "other.zip")
    with pytest.raises(DgacError, match=r"^the --init model's net_arch \(\{'pi': \[96, 64\]"):
        train(one, tmp_path / "run2", init=tmp_path / "other.zip")


def test_an_init_model_of_another_algorithm_is_refused(tmp_path: Path) -> None:
    from stable_baselines3 import SAC

    SAC("MlpPolicy", "Pendulum-v1", seed=0).save(tmp_path / "sac.zip")
    with pytest.raises(DgacError, match=r"^the --init model is a SAC model, --algo is ppo; train with the algorithm"):
        train(SETTINGS, tmp_path / "run", init=tmp_path / "sac.zip")


def _train_until_a_crash_at(steps: int, settings: TrainSettings, out: Path, monkeypatch: pytest.MonkeyPatch,
                            **kwargs: object) -> None:
    """Run ``train`` until it is interrupted right after its evaluation at ``steps``, as a killed run would be."""
    real = training._Run.record

    def record_then_crash(self, model):
        real(self, model)
        if model.num_timesteps == steps:
            raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(training._Run, "record", record_then_crash)
        with pytest.raises(KeyboardInterrupt):
            train(settings, out, **kwargs)


def test_an_off_policy_checkpoint_keeps_its_replay_buffer_as_arrays(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import numpy as np

    settings = TrainSettings(env_id="Pendulum-v1", algo="sac", steps=300, eval_every=150, eval_episodes=1)
    _train_until_a_crash_at(150, settings, tmp_path / "run", monkeypatch)
    saved = tmp_path / "run" / training.CHECKPOINTS / "150" / training.REPLAY_BUFFER
    with np.load(saved, allow_pickle=False) as arrays:
        # Checkpointed between rollouts: all 150 transitions are in, and only the filled part is kept.
        assert int(arrays["pos"]) == 150 and arrays["observations"].shape == (150, 1, 3)
    result = train(settings, tmp_path / "run")
    assert int(result.progress[-1]["timesteps"]) == 300
    assert not (tmp_path / "run" / training.CHECKPOINTS).exists()


ANCHORED = TrainSettings(env_id="Pendulum-v1", algo="td3", preset="sb3:actor_anchor_alpha=0.5,learning_starts=50",
                         steps=300, eval_every=150, eval_episodes=1, seed=1)


def test_an_anchored_td3_run_needs_a_start(tmp_path: Path) -> None:
    with pytest.raises(DgacError, match=r"^preset 'sb3:actor_anchor_alpha=0.5,learning_starts=50' anchors the actor "
                                        r"to the one it starts from, so it needs a pre-trained start: give --init"):
        train(ANCHORED, tmp_path / "run")


def test_an_anchored_td3_run_keeps_its_starts_actor_as_the_anchor_across_a_resume(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import torch

    from dgac.algorithms.model_files import load_model
    from dgac.experiments.runs.teach import scratch_model

    start = scratch_model("Pendulum-v1", algo="td3", preset="sb3", seed=7)
    start.save(tmp_path / "start.zip")
    start_actor = start.policy.actor.state_dict()
    _train_until_a_crash_at(150, ANCHORED, tmp_path / "run", monkeypatch, init=tmp_path / "start.zip")
    result = train(ANCHORED, tmp_path / "run", init=tmp_path / "start.zip")
    assert [int(r["timesteps"]) for r in result.progress] == [0, 150, 300]
    final = load_model(result.model_path).policy  # plain TD3.load reads it as a TD3Policy, without the anchor
    assert final.actor_anchor_alpha == 0.5
    for key, value in start_actor.items():
        torch.testing.assert_close(final.actor_prior.state_dict()[key], value, rtol=0, atol=0)
    assert any(not torch.equal(final.actor.state_dict()[k], v) for k, v in start_actor.items())


def test_a_run_directory_another_process_holds_is_refused(tmp_path: Path, lock_holder) -> None:
    from tests.conftest import release

    holder = lock_holder(tmp_path / "run")
    with pytest.raises(DgacError, match=rf"^{tmp_path / 'run'} is in use by pid {holder.pid} \("):
        train(SETTINGS, tmp_path / "run")
    assert not (tmp_path / "run" / "run.json").exists() and not (tmp_path / "run" / "progress.csv").exists()
    assert release(holder) == 0


def test_the_preset_is_resolved_once_and_recorded_by_name() -> None:
    settings = TrainSettings(env_id="Pendulum-v1", algo="td3", preset="sb3:learning_starts=50")
    assert settings.hyperparams == get_preset("sb3:learning_starts=50", "td3") and settings.hyperparams.learning_starts == 50
    assert replace(settings, preset="sb3").hyperparams == get_preset("sb3", "td3")
    # run.json and bench configs record the settings' fields only: the preset by name.
    assert set(asdict(settings)) == {"env_id", "steps", "seed", "algo", "preset", "eval_every", "eval_episodes", "anchors"}


@pytest.mark.parametrize("anchors", [None, ("actor-anchor:steps=200",)])
def test_a_run_anchored_by_actor_anchor_resumes_exactly(
    anchors: tuple[str, ...] | None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import torch

    from dgac.algorithms.model_files import load_model
    from dgac.experiments.runs.teach import scratch_model

    start = scratch_model("Pendulum-v1", algo="sac", preset="sb3", seed=7)
    start.save(tmp_path / "start.zip")
    settings = TrainSettings(env_id="Pendulum-v1", algo="sac", preset="sb3:learning_starts=50", steps=300,
                             eval_every=150, eval_episodes=1, seed=2, anchors=anchors)
    _train_until_a_crash_at(150, settings, tmp_path / "resumed", monkeypatch, init=tmp_path / "start.zip")
    resumed = train(settings, tmp_path / "resumed", init=tmp_path / "start.zip")
    whole = train(settings, tmp_path / "whole", init=tmp_path / "start.zip")
    assert [r["eval_mean_return"] for r in resumed.progress] == [r["eval_mean_return"] for r in whole.progress]
    ours, theirs = load_model(resumed.model_path).policy, load_model(whole.model_path).policy
    # The default for a taught SAC start (or one let go over 200 steps), kept across the resume with the start as its anchor.
    assert (ours.actor_anchor_alpha, ours.actor_anchor_filter) == (0.1, "twin-q")
    for key, value in theirs.state_dict().items():
        torch.testing.assert_close(ours.state_dict()[key], value, rtol=0, atol=0)
    for key, value in start.policy.actor.state_dict().items():
        torch.testing.assert_close(ours.actor_prior.state_dict()[key], value, rtol=0, atol=0)
