"""Training runs: evaluations at 0 steps and at intervals, resuming after an interruption."""

from __future__ import annotations

from pathlib import Path

import pytest
from stable_baselines3 import PPO

from dgac.errors import DgacError
from dgac.experiments import training
from dgac.experiments.training import TrainSettings, read_progress, train
from dgac.pretraining.value_fit import PPOWithValueFit

SETTINGS = TrainSettings(env_id="Pendulum-v1", steps=4096, eval_every=1024, eval_episodes=1, preset="sb3", seed=2)


def test_progress_rows_start_at_zero_and_follow_the_interval(tmp_path: Path) -> None:
    result = train(SETTINGS, tmp_path / "run")
    steps = [int(r["timesteps"]) for r in result.progress]
    assert steps == [0, 1024, 2048, 3072, 4096]
    assert read_progress(tmp_path / "run" / "progress.csv") == result.progress
    assert (tmp_path / "run" / "model.zip").exists()
    assert (tmp_path / "run" / "train.monitor.csv").exists()
    assert any((tmp_path / "run" / "tb").iterdir())
    # A finished run is not trained again.
    again = train(SETTINGS, tmp_path / "run")
    assert again.progress == result.progress


def test_interrupted_run_resumes_without_duplicates(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = {"n": 0}
    real = training._Run.record

    def record_then_crash(self, model):
        real(self, model)
        calls["n"] += 1
        if calls["n"] == 2:  # after the evaluations at 0 and 1024 steps, mid-rollout
            raise KeyboardInterrupt

    monkeypatch.setattr(training._Run, "record", record_then_crash)
    with pytest.raises(KeyboardInterrupt):
        train(SETTINGS, tmp_path / "run")
    assert [int(r["timesteps"]) for r in read_progress(tmp_path / "run" / "progress.csv")] == [0, 1024]
    assert not (tmp_path / "run" / "model.zip").exists()
    monkeypatch.setattr(training._Run, "record", real)
    result = train(SETTINGS, tmp_path / "run")
    # The 3,072 remaining steps are one and a half 2,048-step rollouts: the run
    # still stops at its budget.
    assert [int(r["timesteps"]) for r in result.progress] == [0, 1024, 2048, 3072, 4096]
    walls = [r["wall_time_s"] for r in result.progress]
    assert walls == sorted(walls)


def test_a_resumed_run_keeps_the_class_its_preset_builds(tmp_path: Path) -> None:
    # ``paper`` builds PPOWithValueFit; its checkpoint must not come back as plain PPO
    # (which would drop the value passes for the rest of the run).
    settings = TrainSettings(env_id="Pendulum-v1", steps=400, eval_every=400, eval_episodes=1,
                             preset="paper:n_steps=400,batch_size=400,value_epochs=3", seed=2)
    train(settings, tmp_path / "run")
    resumed = training._load_checkpoint(tmp_path / "run" / "checkpoint.zip", settings)
    assert type(resumed) is PPOWithValueFit and resumed.value_epochs == 3
    train(SETTINGS, tmp_path / "sb3")
    assert type(training._load_checkpoint(tmp_path / "sb3" / "checkpoint.zip", SETTINGS)) is PPO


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


def test_an_off_policy_run_resumes_with_its_replay_buffer(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    settings = TrainSettings(env_id="Pendulum-v1", algo="sac", steps=300, eval_every=150, eval_episodes=1)
    sizes = []
    _train_until_a_crash_at(150, settings, tmp_path / "run", monkeypatch)
    assert (tmp_path / "run" / "replay_buffer.pkl").exists()
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    real_load = OffPolicyAlgorithm.load_replay_buffer

    def load_and_note(self, path, **kwargs):
        real_load(self, path, **kwargs)
        sizes.append(self.replay_buffer.pos)

    monkeypatch.setattr(OffPolicyAlgorithm, "load_replay_buffer", load_and_note)
    result = train(settings, tmp_path / "run")
    # The resumed model starts with the transitions it had (SB3 calls back before storing the 150th).
    assert sizes == [149]
    assert int(result.progress[-1]["timesteps"]) == 300
    assert not (tmp_path / "run" / "replay_buffer.pkl").exists()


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
    from stable_baselines3 import TD3

    from dgac.experiments.teach import scratch_model

    start = scratch_model("Pendulum-v1", algo="td3", preset="sb3", seed=7)
    start.save(tmp_path / "start.zip")
    start_actor = start.policy.actor.state_dict()
    _train_until_a_crash_at(150, ANCHORED, tmp_path / "run", monkeypatch, init=tmp_path / "start.zip")
    result = train(ANCHORED, tmp_path / "run", init=tmp_path / "start.zip")
    assert [int(r["timesteps"]) for r in result.progress] == [0, 150, 300]
    final = TD3.load(result.model_path, device="cpu").policy
    assert final.actor_anchor_alpha == 0.5
    for key, value in start_actor.items():
        torch.testing.assert_close(final.actor_prior.state_dict()[key], value, rtol=0, atol=0)
    assert any(not torch.equal(final.actor.state_dict()[k], v) for k, v in start_actor.items())
