"""The benchmark grid: planning, run keys, skip-finished, resume after a kill, and one real Ray grid."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from subprocess import Popen

import pytest

from dgac.data import Demonstrations, save_demonstrations
from dgac.errors import DgacError
from dgac.experiments import bench
from dgac.experiments.bench import BenchSettings, plan, read_result, run_bench, run_one, training_episodes
from dgac.pretraining import ActorPretrainSettings, CriticPretrainSettings, PretrainSettings
from dgac.pretraining.bc import BCSettings
from tests.conftest import release

TINY_PRETRAIN = PretrainSettings(
    method="paper",
    actor=ActorPretrainSettings(epochs=1, steps_per_epoch=256, n_envs=2),
    critic=CriticPretrainSettings(epochs=1, steps_per_epoch=256, iterations=2),
)


def _settings(**kwargs: object) -> BenchSettings:
    base: dict[str, object] = {
        "envs": ("Pendulum-v1",),
        "methods": ("scratch",),
        "seeds": (0,),
        "steps": 512,
        "eval_every": 256,
        "eval_episodes": 1,
        "preset": "sb3",
        "pretrain": TINY_PRETRAIN,
        "bc": BCSettings(epochs=2),
    }
    base.update(kwargs)
    return BenchSettings(**base)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def demos_root(tmp_path_factory: pytest.TempPathFactory, pendulum_demos: Demonstrations) -> Path:
    root = tmp_path_factory.mktemp("demos")
    save_demonstrations(pendulum_demos, root / "Pendulum-v1" / "dataset")
    return root


def test_the_papers_method_pretrains_with_algorithm_1_whatever_the_grids_pretraining(
    tmp_path: Path, demos_root: Path
) -> None:
    from dgac.pretraining import PretrainSettings

    settings = _settings(methods=("dgac", "paper"), demos_root=str(demos_root), anchors=("critic-first",),
                         pretrain=PretrainSettings())
    dgac, paper = plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    assert (dgac.name, paper.name) == ("ppo-dgac-seed0", "ppo-paper-ep50-seed0")
    assert dgac.pretrain.method == "teach" and dgac.pretrain.actor.learner == "clone"  # type: ignore[union-attr]
    assert paper.pretrain.method == "paper" and paper.pretrain.actor.learner is None  # type: ignore[union-attr]
    assert paper.pretrain.actor.epochs == 50 and paper.pretrain.normalize_observations is False  # type: ignore[union-attr]
    # Anchors belong to the dgac method's fine-tuning only.
    assert dgac.train.anchors == ("critic-first",) and paper.train.anchors == ()
    assert paper.config["pretrain"]["method"] == "paper" and "demos" in paper.config


def test_plan_names_every_run_once_in_a_fixed_order(tmp_path: Path, demos_root: Path) -> None:
    settings = _settings(
        methods=("ppo", "bc", "dgac", "scratch"), seeds=(1, 0, 1), actor_epochs=(20, 5), demos_root=str(demos_root)
    )
    specs = plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    assert [s.name for s in specs] == [
        "ppo-scratch-seed1", "ppo-scratch-seed0", "ppo-bc-seed1", "ppo-bc-seed0",
        "ppo-dgac-ep20-seed1", "ppo-dgac-ep20-seed0", "ppo-dgac-ep5-seed1", "ppo-dgac-ep5-seed0",
    ]  # fmt: skip
    by_name = {s.name: s for s in specs}
    assert by_name["ppo-dgac-ep5-seed0"].pretrain.actor.epochs == 5  # type: ignore[union-attr]
    assert by_name["ppo-dgac-ep5-seed0"].pretrain.seed == 0 and by_name["ppo-dgac-ep5-seed0"].pretrain.preset == "sb3"  # type: ignore[union-attr]
    assert "demos" not in by_name["ppo-scratch-seed0"].config and "bc" in by_name["ppo-bc-seed0"].config
    demos = by_name["ppo-bc-seed0"].config["demos"]
    assert demos["episodes"] == 3 and demos["transitions"] == 600 and len(demos["sha256"]) == 64
    assert by_name["ppo-bc-seed0"].result_path == str(tmp_path / "res" / "Pendulum-v1" / "ppo-bc-seed0.json")
    assert by_name["ppo-bc-seed0"].run_dir == str(tmp_path / "runs" / "Pendulum-v1" / "ppo-bc-seed0")


def test_missing_demos_is_one_line_naming_the_dataset_and_the_command(tmp_path: Path) -> None:
    with pytest.raises(DgacError) as info:
        plan(_settings(methods=("dgac",), demos_root=str(tmp_path)), results_dir=tmp_path, runs_dir=tmp_path)
    message = str(info.value)
    assert "\n" not in message
    assert f"no demonstrations for Pendulum-v1 at {tmp_path}/Pendulum-v1/dataset" in message
    assert f"dgac package --expert-dir data/experts/Pendulum-v1 --env Pendulum-v1 --out {tmp_path}/Pendulum-v1" in message


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"methods": ("ppo", "sarsa")}, "unknown method 'sarsa'"),
        ({"algos": ("nope",)}, "unknown algorithm 'nope'"),
        ({"seeds": ()}, "seeds must not be empty"),
        ({"steps": 0}, "steps must be positive, got 0"),
        ({"actor_epochs": (0,)}, "actor_epochs must be positive"),
    ],
)
def test_bad_settings_are_one_line_errors(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(DgacError, match=message):
        _settings(**kwargs)


def test_finished_runs_are_skipped_and_others_settings_refused(tmp_path: Path) -> None:
    (spec,) = plan(_settings(), results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    assert not bench.is_finished(spec)
    bench.write_result(spec.result_path, {"schema": bench.RESULT_SCHEMA, "config": spec.config, "marker": 1})
    assert bench.is_finished(spec)
    # run_one returns the recorded result without touching the run directory.
    assert run_one(spec)["marker"] == 1 and not Path(spec.run_dir).exists()
    outcome = run_bench(_settings(), results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    assert outcome.skipped == ["Pendulum-v1/ppo-scratch-seed0"] and not outcome.completed
    (other,) = plan(_settings(steps=1024), results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    with pytest.raises(DgacError, match=r"records a run with other settings \(train.steps=512 \(now 1024\)\)"):
        bench.is_finished(other)


def test_a_dataset_read_from_elsewhere_is_the_same_run_but_other_data_is_not(tmp_path: Path, demos_root: Path) -> None:
    (spec,) = plan(_settings(methods=("bc",), demos_root=str(demos_root)), results_dir=tmp_path, runs_dir=tmp_path)
    moved = {**spec.config, "demos": {**spec.config["demos"], "path": "/elsewhere/Pendulum-v1/dataset"}}
    bench.write_result(spec.result_path, {"schema": bench.RESULT_SCHEMA, "config": moved})
    assert bench.is_finished(spec)
    other = {**spec.config, "demos": {**spec.config["demos"], "sha256": "0"}}
    bench.write_result(spec.result_path, {"schema": bench.RESULT_SCHEMA, "config": other})
    with pytest.raises(DgacError, match=r"demos.sha256='0'"):
        bench.is_finished(spec)


def test_a_killed_run_resumes_to_the_uninterrupted_result(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from dgac.experiments import training

    settings = _settings(steps=4096, eval_every=2048)
    (whole_spec,) = plan(settings, results_dir=tmp_path / "whole-res", runs_dir=tmp_path / "whole-runs")
    whole = run_one(whole_spec)
    (spec,) = plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    original = training.EvaluationCallback._on_step

    def killed_at_2500(self: training.EvaluationCallback) -> bool:
        if self.num_timesteps == 2500:
            raise KeyboardInterrupt  # a kill 452 steps after the 2,048-step checkpoint
        return original(self)

    monkeypatch.setattr(training.EvaluationCallback, "_on_step", killed_at_2500)
    with pytest.raises(KeyboardInterrupt):
        run_one(spec)
    run_dir = Path(spec.run_dir)
    assert [int(r["timesteps"]) for r in training.read_progress(run_dir / "progress.csv")] == [0, 2048]
    assert read_result(spec.result_path) is None
    monkeypatch.setattr(training.EvaluationCallback, "_on_step", original)

    result = run_one(spec)
    assert result["env_steps"] == 4096
    assert result["eval"] == whole["eval"] | {"wall_time_s": result["eval"]["wall_time_s"]}
    # Pendulum's episodes last 200 steps: each of the final trajectory's is counted once.
    episodes = result["train_episodes"]
    assert episodes["end_step"] == list(range(200, 4001, 200))
    assert episodes["return"] == whole["train_episodes"]["return"]
    assert training_episodes(run_dir) == episodes
    assert read_result(spec.result_path) == json.loads(json.dumps(result))


def test_importing_dgac_does_not_import_ray() -> None:
    code = "import sys, dgac, dgac.experiments.bench, dgac.experiments.report, dgac.cli.main; print('ray' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_grid_on_ray_end_to_end(tmp_path: Path, demos_root: Path) -> None:
    pytest.importorskip("ray")
    settings = _settings(methods=("ppo", "bc", "dgac"), demos_root=str(demos_root))
    events: list[str] = []
    kwargs = {"results_dir": tmp_path / "res", "runs_dir": tmp_path / "runs", "cpus": 1}
    outcome = run_bench(settings, on_event=events.append, **kwargs)  # type: ignore[arg-type]
    assert not outcome.failed and len(outcome.completed) == 3
    assert events[0] == "3 runs in the grid: 0 finished already, 3 to run"
    for name in ("ppo-scratch-seed0", "ppo-bc-seed0", "ppo-dgac-ep1-seed0"):
        result = read_result(tmp_path / "res" / "Pendulum-v1" / f"{name}.json")
        assert result is not None and result["name"] == name
        assert result["eval"]["timesteps"][0] == 0 and result["env_steps"] == 2048  # one whole sb3 rollout, trained on
        assert result["env_steps_per_s"] > 0 and set(result["versions"]) >= {"torch", "stable-baselines3"}
        assert (result["pretrain_time_s"] is None) == (name == "ppo-scratch-seed0")
        assert result["threads"] == 1
        # The code version that ran, for "one grid, one commit".
        assert result["git"] is None or len(result["git"]["commit"]) == 40
    # The bc model's value net is the scratch model's (same seed): only the actor was cloned.
    again = run_bench(replace(settings), **kwargs)  # type: ignore[arg-type]
    assert len(again.skipped) == 3 and not again.completed


def test_a_result_recorded_before_an_unset_setting_existed_is_the_same_run(tmp_path: Path, demos_root: Path) -> None:
    (spec,) = plan(_settings(methods=("dgac",), demos_root=str(demos_root)), results_dir=tmp_path, runs_dir=tmp_path)
    assert spec.config["pretrain"]["actor"]["learner"] is None
    older = json.loads(json.dumps(spec.config))
    del older["pretrain"]["actor"]["learner"]
    bench.write_result(spec.result_path, {"schema": bench.RESULT_SCHEMA, "config": older})
    assert bench.is_finished(spec)
    # A setting that was given is part of the run.
    given = replace(TINY_PRETRAIN, actor=replace(TINY_PRETRAIN.actor, learner="ppo"))
    settings = _settings(methods=("dgac",), demos_root=str(demos_root), pretrain=given)
    (ppo_learner,) = plan(settings, results_dir=tmp_path, runs_dir=tmp_path)
    with pytest.raises(DgacError, match=r"pretrain.actor.learner=None \(now 'ppo'\)"):
        bench.is_finished(ppo_learner)


def test_a_result_recorded_before_pretraining_had_methods_is_the_papers(tmp_path: Path, demos_root: Path) -> None:
    (spec,) = plan(_settings(methods=("dgac",), demos_root=str(demos_root)), results_dir=tmp_path, runs_dir=tmp_path)
    assert spec.config["pretrain"]["method"] == "paper"
    older = json.loads(json.dumps(spec.config))
    del older["pretrain"]["method"]
    bench.write_result(spec.result_path, {"schema": bench.RESULT_SCHEMA, "config": older})
    assert bench.is_finished(spec)
    # The teach method (the default) is another run, named without K_pi: its clone learner chooses its epochs.
    teach = PretrainSettings(critic=TINY_PRETRAIN.critic)
    (taught,) = plan(_settings(methods=("dgac",), demos_root=str(demos_root), pretrain=teach), results_dir=tmp_path,
                     runs_dir=tmp_path)
    assert taught.name == "ppo-dgac-seed0" and taught.pretrain.actor.epochs is None  # type: ignore[union-attr]
    assert taught.config["pretrain"]["actor"]["learner"] == "clone"
    with pytest.raises(DgacError, match=r"pretrain.method='paper' \(now 'teach'\)"):
        bench.is_finished(replace(taught, result_path=spec.result_path))


def test_a_bc_run_recorded_before_careful_bc_is_the_same_run_only_with_its_old_settings(
    tmp_path: Path, demos_root: Path
) -> None:
    old = BCSettings(epochs=100, normalize_observations=False)
    (spec,) = plan(_settings(methods=("bc",), demos_root=str(demos_root), bc=old), results_dir=tmp_path, runs_dir=tmp_path)
    recorded = json.loads(json.dumps(spec.config))
    recorded["bc"] = {"epochs": 100, "batch_size": 256, "learning_rate": 1e-3}  # as the committed grids hold it
    bench.write_result(spec.result_path, {"schema": bench.RESULT_SCHEMA, "config": recorded})
    assert bench.is_finished(spec)
    (careful,) = plan(_settings(methods=("bc",), demos_root=str(demos_root), bc=BCSettings()), results_dir=tmp_path,
                      runs_dir=tmp_path)
    assert careful.config["bc"]["steps"] == 10_000 and careful.config["bc"]["normalize_observations"] is True
    with pytest.raises(DgacError, match=r"bc.normalize_observations=False \(now True\)"):
        bench.is_finished(careful)


def test_dgac_with_a_cloned_actor_is_named_by_its_learner_and_records_its_cloning(tmp_path: Path, demos_root: Path) -> None:
    cloned = replace(TINY_PRETRAIN, actor=replace(TINY_PRETRAIN.actor, learner="bc"))
    settings = _settings(methods=("dgac", "bc"), demos_root=str(demos_root), pretrain=cloned, actor_epochs=(1, 2))
    specs = {s.name: s for s in plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")}
    assert sorted(specs) == ["ppo-bc-seed0", "ppo-dgac-bc-seed0"]
    config = specs["ppo-dgac-bc-seed0"].config
    assert config["pretrain"]["bc"] == {
        "epochs": None, "steps": 10_000, "batch_size": 256, "learning_rate": 1e-3, "normalize_observations": True,
    }
    assert config["pretrain"]["actor"]["learner"] == "bc"
    # Without the bc learner the block stays unset, as in every result recorded before it existed.
    (default,) = plan(_settings(methods=("dgac",), demos_root=str(demos_root)), results_dir=tmp_path, runs_dir=tmp_path)
    assert default.name == "ppo-dgac-ep1-seed0" and default.config["pretrain"]["bc"] is None
    # SAC and TD3 clone their squashed action the same way.
    off_policy = plan(replace(settings, algos=("sac", "td3"), preset=None), results_dir=tmp_path, runs_dir=tmp_path)
    assert sorted(s.name for s in off_policy) == ["sac-bc-seed0", "sac-dgac-bc-seed0", "td3-bc-seed0", "td3-dgac-bc-seed0"]


def test_a_grid_mixes_algorithms_each_with_its_default_preset(tmp_path: Path, demos_root: Path) -> None:
    pretrain = replace(TINY_PRETRAIN, actor=replace(TINY_PRETRAIN.actor, off_policy_steps=64, off_policy_gradient_steps=1))
    settings = _settings(algos=("ppo", "sac"), methods=("scratch", "dgac"), preset=None, steps=200, eval_every=100,
                         demos_root=str(demos_root), pretrain=pretrain)
    specs = {s.name: s for s in plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")}
    assert sorted(specs) == ["ppo-dgac-ep1-seed0", "ppo-scratch-seed0", "sac-dgac-ep1-seed0", "sac-scratch-seed0"]
    assert specs["ppo-scratch-seed0"].config["train"]["preset"] == "paper"
    sac = specs["sac-dgac-ep1-seed0"].config
    assert (sac["train"]["preset"], sac["pretrain"]["algo"], sac["pretrain"]["preset"]) == ("sb3", "sac", "sb3")
    result = run_one(specs["sac-dgac-ep1-seed0"])
    assert result["config"]["algo"] == "sac" and result["env_steps"] == 200
    assert result["eval"]["timesteps"] == [0, 100, 200]


def test_an_anchored_td3_grid_runs_from_its_pretrained_starts_only(tmp_path: Path, demos_root: Path) -> None:
    import torch
    from stable_baselines3 import TD3

    anchored = "sb3:actor_anchor_alpha=0.5,learning_starts=50"
    with pytest.raises(DgacError, match=r"anchors the actor to a pre-trained start, which scratch runs lack; run --methods bc dgac"):
        _settings(algos=("td3",), methods=("scratch", "bc"), preset=anchored)
    settings = _settings(algos=("td3",), methods=("bc",), preset=anchored, steps=200, eval_every=100,
                         demos_root=str(demos_root))
    (spec,) = plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    assert spec.config["hyperparams"]["actor_anchor_alpha"] == 0.5
    run_one(spec)
    # The cloned actor is the start, and so the anchor; the pre-trained model itself is a plain TD3's.
    start = TD3.load(Path(spec.run_dir) / "init.zip", device="cpu").policy
    final = TD3.load(Path(spec.run_dir) / "model.zip", device="cpu").policy
    assert not hasattr(start, "actor_prior")
    for key, value in start.actor.state_dict().items():
        torch.testing.assert_close(final.actor_prior.state_dict()[key], value, rtol=0, atol=0)


def test_a_run_another_process_holds_is_refused_untouched(tmp_path: Path, lock_holder: Callable[[Path], Popen[str]]) -> None:
    (spec,) = plan(_settings(), results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    holder = lock_holder(Path(spec.run_dir))
    with pytest.raises(DgacError, match=rf"is in use by pid {holder.pid} \("):
        run_one(spec)
    # Nothing written into the holder's directory: no error.log, no training files.
    assert sorted(p.name for p in Path(spec.run_dir).iterdir()) == [".lock", ".lock.holder"]
    assert release(holder) == 0


def test_demos_recorded_in_another_env_are_refused_before_anything_runs(
    tmp_path: Path, pendulum_demos: Demonstrations
) -> None:
    twin = Demonstrations(
        episodes=pendulum_demos.episodes,
        observation_space=pendulum_demos.observation_space,
        action_space=pendulum_demos.action_space,
        env_id="PendulumTwin-v0",
    )
    save_demonstrations(twin, tmp_path / "demos" / "Pendulum-v1" / "dataset")
    settings = _settings(methods=("bc",), demos_root=str(tmp_path / "demos"))
    with pytest.raises(DgacError, match=r"recorded in PendulumTwin-v0, not Pendulum-v1; .* --allow-env-mismatch"):
        run_bench(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs")
    assert not (tmp_path / "runs").exists()
    (spec,) = plan(settings, results_dir=tmp_path / "res", runs_dir=tmp_path / "runs", allow_env_mismatch=True)
    assert spec.allow_env_mismatch and "allow_env_mismatch" not in json.dumps(spec.config)


def test_git_state_names_the_running_checkouts_commit() -> None:
    import subprocess

    state = bench.git_state()
    src = Path(bench.__file__).resolve().parents[1]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=src, capture_output=True, text=True)
    if head.returncode != 0:
        assert state is None
    else:
        assert state is not None and state["commit"] == head.stdout.strip()
        assert all(isinstance(path, str) for path in state["modified"])
