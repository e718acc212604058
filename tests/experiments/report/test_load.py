"""Loading result files: only bench results are read, curves are cut at the budget, runs sorted."""

from __future__ import annotations

from pathlib import Path

from dgac.experiments.bench.results import write_result
from dgac.experiments.report.load import load_runs
from tests.experiments.report.conftest import make_result


def test_load_runs_reads_only_result_files_and_cuts_curves_at_the_budget(results: Path) -> None:
    late = make_result("Walker2d-v5", "scratch", 7, [1.0, 2.0, 3.0, 4.0])
    late["eval"]["timesteps"] = [0, 10, 25, 35]
    late["config"]["train"]["steps"] = 20
    write_result(results / "Walker2d-v5" / "ppo-scratch-seed7.json", late)
    (last,) = [r for r in load_runs(results) if r.env_id == "Walker2d-v5"]
    assert last.timesteps.tolist() == [0, 10, 25] and last.returns.tolist() == [1.0, 2.0, 3.0] and last.steps == 25
    runs = [r for r in load_runs(results) if r.env_id == "Hopper-v5"]
    assert [(r.method, r.seed) for r in runs] == [(m, s) for m in ("scratch", "bc", "dgac") for s in (0, 1)]
    assert runs[0].returns.tolist() == [0.0, 0.0, 40.0, 90.0] and runs[-1].actor_epochs == 50


def test_settings_changes_are_read_against_the_algorithms_defaults_old_records_included() -> None:
    from dgac.experiments.report.load import _pretrain_changes

    # The kernel width's default is the family's: 0.2 on-policy, 0.5 for SAC and TD3.
    assert _pretrain_changes({"actor": {"sigma": 0.2}}, "ppo") == ()
    assert _pretrain_changes({"actor": {"sigma": 0.5}}, "ppo") == ("actor.sigma=0.5",)
    assert _pretrain_changes({"actor": {"sigma": 0.5}}, "sac") == ()
    # Records that kept SAC's and TD3's width apart, as off_policy_sigma (None: 0.5).
    assert _pretrain_changes({"actor": {"sigma": 0.2, "off_policy_sigma": None}}, "td3") == ()
    assert _pretrain_changes({"actor": {"sigma": 0.2, "off_policy_sigma": 0.35}}, "td3") == ("actor.sigma=0.35",)
    assert _pretrain_changes({"actor": {"sigma": 0.5, "off_policy_sigma": None}}, "a2c") == ("actor.sigma=0.5",)
