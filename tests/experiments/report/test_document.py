"""The report: exact tables on hand-made curves, "not run yet", byte-identical re-runs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from dgac.errors import DgacError
from dgac.experiments.bench.results import write_result
from dgac.experiments.report.document import write_report
from dgac.experiments.report.load import load_runs
from tests.experiments.report.conftest import make_result


def test_report_tables_are_exact_and_rerun_byte_identical(results: Path, tmp_path: Path) -> None:
    out = results.parent.parent / "REPORT.md"
    figures = out.parent / "figures"
    written = write_report(results, out, figures)
    assert written == [out, figures / "learning_curves.png"]
    text = out.read_text()
    snapshot = {p: p.read_bytes() for p in written}
    write_report(results, out, figures)
    assert {p: p.read_bytes() for p in written} == snapshot

    assert "from the 6 result files in [results/grid](results/grid)" in text
    # Table 1: PPO reaches 80/50/30 of its maximum 100 at steps 30/20/20; dgac at 10/0/0; bc at 30/30/20.
    assert "| Hopper-v5 | 80 % | 30 | 0.33 | 1.00 | 5.27 |" in text
    assert "| Hopper-v5 | 50 % | 20 | 0.00 | 1.50 | 1.50 |" in text
    assert "| Hopper-v5 | 30 % | 20 | 0.00 | 1.00 | 0.13 |" in text
    assert "| Ant-v5 | 80 % | not run yet | not run yet | not run yet | 0.71 |" in text
    # Tables 2 and 3: sample std over the two seeds.
    assert "| Hopper-v5 | 0.0 ± 0.0 (n=2) | 0.0 ± 0.0 (n=2) | 60.0 ± 14.1 (n=2) | 14.1 ± 5.48 | 243 ± 95.1 |" in text
    assert "| Hopper-v5 | 100.0 ± 14.1 (n=2) | 90.0 ± 14.1 (n=2) | 100.0 ± 0.0 (n=2) | 2785 ± 708 | 2362 ± 604 |" in text
    assert "| Swimmer-v5 | not run yet | not run yet | not run yet | -2.14 ± 17.4 | 25 ± 1.72 |" in text
    assert "| 20 | not run yet | 35.1 ± 20.4 | not run yet | not run yet | 5891 ± 130 | n/a |" in text
    # Normalised final return of dgac: (100 - 0) / (200 - 0) on both seeds.
    assert "| normalised final return | dgac | 0.500 | [0.500, 0.500] |" in text
    assert "Per algorithm" not in text
    # Summary: mean curves PPO [0, 10, 50, 100], bc [0, 0, 40, 90], dgac [60, 80, 90, 100].
    assert "| Hopper-v5 | 2/2/2 | 40.0 / 32.5 / 82.5 | 100.0 / 90.0 / 100.0 | 30 / 30 / 10 |" in text
    assert text.index("## Summary") < text.index("## Figures 3-4")
    assert "| Ant-v5 | " not in text.split("## Summary")[1].split("## Figures")[0]


def test_exploration_table_averages_training_episodes_at_both_ends_of_the_budget(results: Path, tmp_path: Path) -> None:
    # Budget 30: the first tenth is steps 0-3, the last 27-30; the episode ending at 40 is past the budget.
    for seed, episodes in enumerate(([(2, 5.0), (3, 7.0), (10, 100.0), (28, 20.0), (30, 30.0), (40, 999.0)],
                                     [(1, 9.0), (29, 40.0)])):
        data = make_result("Hopper-v5", "bc", seed, [0.0, 0.0, 30.0, 80.0])
        steps, rets = zip(*episodes, strict=True)
        data["train_episodes"] = {"end_step": list(steps), "return": list(rets), "length": [1] * len(steps)}
        write_result(results / "Hopper-v5" / f"ppo-bc-seed{seed}.json", data)
    (bc0, _bc1) = [r for r in load_runs(results) if r.method == "bc"]
    assert bc0.train_end_steps.tolist() == [2, 3, 10, 28, 30] and bc0.budget == 30
    out = tmp_path / "REPORT.md"
    write_report(results, out, tmp_path / "figures")
    text = out.read_text()
    # bc: first tenth 6.0 and 9.0 per seed, last tenth 25.0 and 40.0; evaluation 0/0 -> 80/80.
    assert "| Hopper-v5 | bc | 7.5 ± 2.1 (n=2) | 32.5 ± 10.6 (n=2) | 0.0 ± 0.0 (n=2) | 80.0 ± 0.0 (n=2) |" in text
    # The fixture's other runs have one episode, at step 30: none in the first tenth.
    assert "| Hopper-v5 | dgac | no episode | 1.0 ± 0.0 (n=2) | 60.0 ± 14.1 (n=2) | 100.0 ± 0.0 (n=2) |" in text
    assert text.index("## Table 3") < text.index("## Exploring policy") < text.index("## Table 4")


def test_per_algorithm_section_appears_with_other_algorithms(results: Path, tmp_path: Path) -> None:
    # SAC with a smaller budget (20 steps) than PPO's (30), as off-policy runs in issue 4's grid:
    # its curves stop at step 20, so scratch's maximum is 80 and its final return 80.
    for method, returns in (("scratch", [0.0, 50.0, 80.0, 100.0]), ("dgac", [60.0, 90.0, 100.0, 120.0])):
        data = make_result("Hopper-v5", method, 0, returns, algo="sac")
        data["config"]["train"]["steps"] = 20
        write_result(results / "Hopper-v5" / f"sac-{method}-seed0.json", data)
    out = tmp_path / "REPORT.md"
    write_report(results, out, tmp_path / "figures")
    text = out.read_text()
    assert "## Per algorithm: from scratch vs dgac" in text
    assert "### sac\n\nBudget: 20 env steps per run.\n" in text
    assert "| Hopper-v5 | from scratch | 0.0 ± n/a (n=1) | 10 | 20 | 80.0 ± n/a (n=1) |" in text
    assert "| Hopper-v5 | dgac | 60.0 ± n/a (n=1) | 0 | 10 | 100.0 ± n/a (n=1) |" in text
    # Curve means over SAC's own 20 steps: (0 + 50 + 80) / 3 and (60 + 90 + 100) / 3.
    assert "| task | from scratch | dgac |\n|---|---:|---:|\n| Hopper-v5 | 43.3 | 83.3 |\n" in text
    # Tables 1-3 stay PPO's.
    assert "| Hopper-v5 | 80 % | 30 | 0.33 | 1.00 | 5.27 |" in text


def test_a_grid_of_variants_reads_against_a_baseline_grid(results: Path, tmp_path: Path) -> None:
    """The variant grid's dgac against the baseline's PPO and bc, on its own tasks only."""
    variants = tmp_path / "variants"
    for seed, returns in enumerate(([10.0, 20.0, 30.0, 40.0], [30.0, 40.0, 50.0, 60.0])):
        data = make_result("Hopper-v5", "dgac", seed, returns, learner="bc")
        data["config"]["pretrain"]["actor"].update(sigma=0.5, gamma=0.0, initial_std=None)
        write_result(variants / "Hopper-v5" / f"ppo-dgac-seed{seed}.json", data)
    write_result(results / "Walker2d-v5" / "ppo-scratch-seed0.json", make_result("Walker2d-v5", "scratch", 0, [1.0] * 4))
    assert len(load_runs(variants)) == 2
    out = tmp_path / "REPORT.md"
    write_report(variants, out, tmp_path / "figures", baseline_results=results)
    text = out.read_text()
    rel = Path(os.path.relpath(results, tmp_path)).as_posix()
    assert "from the 2 result files in [variants](variants)" in text
    assert f"Baseline: 4 runs from [{rel}]({rel}), of the methods this grid has no runs of" in text
    # Table 3: PPO and bc are the baseline's (100 ± 14.1, 90 ± 14.1), dgac the variant's final 40 and 60.
    assert "| Hopper-v5 | 100.0 ± 14.1 (n=2) | 90.0 ± 14.1 (n=2) | 50.0 ± 14.1 (n=2) | 2785 ± 708 | 2362 ± 604 |" in text
    assert "| Walker2d-v5 | not run yet |" in text
    # The variant's settings that are not dgac's defaults (gamma 0 and an unset initial std are).
    assert "dgac's other settings that differ from its defaults, as the runs name them: `actor.sigma=0.5`." in text
    with pytest.raises(DgacError, match="no result directory at"):
        write_report(variants, out, tmp_path / "figures", baseline_results=tmp_path / "nowhere")


def test_ablation_table_uses_each_k_pi(results: Path, tmp_path: Path) -> None:
    for k, returns in ((20, [5.0, 6.0, 7.0, 8.0]), (500, [9.0, 9.0, 9.0, 3.0])):
        write_result(results / "Ant-v5" / f"ppo-dgac-ep{k}-seed0.json", make_result("Ant-v5", "dgac", 0, returns, actor_epochs=k))
    out = tmp_path / "REPORT.md"
    write_report(results, out, tmp_path / "figures")
    text = out.read_text()
    assert "| 20 | 5.0 ± n/a (n=1) | 35.1 ± 20.4 | 6.5 ± n/a (n=1) | 8.0 ± n/a (n=1) | 5891 ± 130 | 2 |" in text
    assert "| 500 | 9.0 ± n/a (n=1) | 623 ± 77 | 7.5 ± n/a (n=1) | 3.0 ± n/a (n=1) | 1879 ± 47 | 2 |" in text
    assert "| 50 | not run yet | 319 ± 102 | not run yet | not run yet | 5916 ± 157 | n/a |" in text


def test_robot_section_reports_returns_and_success_rates(
    tmp_path: Path, results: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # the animation's path is the repository's docs/robot.gif
    robot = tmp_path / "benchmarks" / "results" / "robot"
    env = "dgac/InMoovReach-v0"
    for method, per_seed in {"scratch": ([-100, -90, -80, -70], [-110, -90, -80, -60]), "dgac": ([-40, -30, -20, -10], [-30, -30, -20, -20])}.items():
        for seed, returns in enumerate(per_seed):
            data = make_result(env, method, seed, list(map(float, returns)))
            data["eval"]["eval_success_rate"] = [0.0, 0.0, 0.5, 1.0 if method == "dgac" else 0.0]
            write_result(robot / env / f"ppo-{method}-seed{seed}.json", data)
    out = tmp_path / "benchmarks" / "REPORT.md"
    written = write_report(results, out, tmp_path / "benchmarks" / "figures", robot_results=robot)
    text = out.read_text()
    section = text[text.index("## Robot"):]
    assert "from the 4 result files in [results/robot](results/robot)" in section
    assert "\n|---|---|---:|---:|---:|---:|---:|---:|\n" in section
    assert "| dgac/InMoovReach-v0 | from scratch | 2 | -105.0 ± 7.1 (n=2) | 0.00 ± 0.00 (n=2) | -65.0 ± 7.1 (n=2) | 0.00 ± 0.00 (n=2) | 200.0 |" in section
    assert "| dgac/InMoovReach-v0 | dgac | 2 | -35.0 ± 7.1 (n=2) | 0.00 ± 0.00 (n=2) | -15.0 ± 7.1 (n=2) | 1.00 ± 0.00 (n=2) | 200.0 |" in section
    assert "![robot learning curves](figures/robot_learning_curves.png)" in section
    assert "![robot reaching](../docs/robot.gif)" in section
    assert tmp_path / "benchmarks" / "figures" / "robot_learning_curves.png" in written
    first = [p.read_bytes() for p in written]
    write_report(results, out, tmp_path / "benchmarks" / "figures", robot_results=robot)
    assert [p.read_bytes() for p in written] == first


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_robot_section_names_the_tasks_its_results_ran_on(
    tmp_path: Path, results: Path, monkeypatch: pytest.MonkeyPatch, version: str
) -> None:
    monkeypatch.chdir(tmp_path)
    robot = tmp_path / "robot"
    for env in (f"dgac/InMoovReach-{version}", f"dgac/InMoovReachMoving-{version}"):
        write_result(robot / env / "ppo-scratch-seed0.json", make_result(env, "scratch", 0, [-100.0, -90.0, -80.0, -70.0]))
    out = tmp_path / "REPORT.md"
    write_report(results, out, tmp_path / "figures", robot_results=robot)
    assert (f"reaching for a fruit (`dgac/InMoovReach-{version}`, and `dgac/InMoovReachMoving-{version}` whose fruit "
            "moves), from the 2 result files") in out.read_text()


def test_report_names_the_presets_and_a_skipped_critic_phase(tmp_path: Path) -> None:
    """A grid run with other settings (an ablation) says so at the top of its report."""
    root = tmp_path / "results"
    write_result(root / "Hopper-v5" / "ppo-dgac-seed0.json", make_result("Hopper-v5", "dgac", 0, [1.0, 2.0, 3.0, 4.0], k_v=0))
    write_result(root / "Hopper-v5" / "ppo-scratch-seed0.json",
                 make_result("Hopper-v5", "scratch", 0, [0.0, 1.0, 2.0, 3.0], preset=None))
    write_report(root, tmp_path / "REPORT.md", tmp_path / "figures")
    text = (tmp_path / "REPORT.md").read_text()
    assert ("Presets named by the runs: `paper`, the algorithm's default. dgac's critic phase: skipped "
            "(K_v = 0: v' left at its initialisation, an ablation, not the paper's method).") in text
    write_result(root / "Hopper-v5" / "ppo-dgac-seed0.json", make_result("Hopper-v5", "dgac", 0, [1.0, 2.0, 3.0, 4.0]))
    write_report(root, tmp_path / "REPORT.md", tmp_path / "figures")
    assert "dgac's critic phase: K_v = 20 rounds." in (tmp_path / "REPORT.md").read_text()


def test_report_names_a_behaviour_cloned_actor_and_only_then_a_learner(tmp_path: Path) -> None:
    root = tmp_path / "results"
    write_result(root / "Hopper-v5" / "ppo-dgac-bc-seed0.json",
                 make_result("Hopper-v5", "dgac", 0, [1.0, 2.0, 3.0, 4.0], learner="bc"))
    write_report(root, tmp_path / "REPORT.md", tmp_path / "figures")
    assert ("dgac's critic phase: K_v = 20 rounds. dgac's actor learner, as the runs name it: `bc` (the actor "
            "behaviour-cloned as bc's is, then the critic phase: not the paper's E_pi actor phase).\n"
            ) in (tmp_path / "REPORT.md").read_text()
    write_result(root / "Hopper-v5" / "ppo-dgac-bc-seed0.json", make_result("Hopper-v5", "dgac", 0, [1.0, 2.0, 3.0, 4.0]))
    write_report(root, tmp_path / "REPORT.md", tmp_path / "figures")
    assert "dgac's critic phase: K_v = 20 rounds.\n" in (tmp_path / "REPORT.md").read_text()


def test_the_papers_method_gets_its_column_only_where_the_grid_has_its_runs(results: Path, tmp_path: Path) -> None:
    write_report(results, tmp_path / "without.md", tmp_path / "figures")
    assert "paper's method" not in (tmp_path / "without.md").read_text()
    for seed, returns in enumerate(([40, 50, 60, 70], [40, 60, 70, 90])):
        write_result(results / "Hopper-v5" / f"ppo-paper-ep50-seed{seed}.json",
                     make_result("Hopper-v5", "paper", seed, list(map(float, returns))))
    write_report(results, tmp_path / "with.md", tmp_path / "figures")
    text = (tmp_path / "with.md").read_text()
    # Table 2 (initial returns): one more column, the paper's method's mean ± std over its two seeds.
    header = "| task | PPO from scratch | bc | dgac | paper's method | paper: PPO | paper: Ours |"
    assert header in text
    lines = text.splitlines()
    row = next(line for line in lines[lines.index(header):] if line.startswith("| Hopper-v5 |"))
    assert row.split(" | ")[4] == "40.0 ± 0.0 (n=2)"
    assert "| task | runs (PPO/bc/dgac/paper) |" in text and "| Hopper-v5 | 2/2/2/2 |" in text


def test_report_names_each_methods_pre_training_and_anchors_where_the_runs_record_them(
    results: Path, tmp_path: Path
) -> None:
    write_report(results, tmp_path / "before.md", tmp_path / "figures")
    assert "Methods, as the runs record them" not in (tmp_path / "before.md").read_text()
    for seed in (0, 1):
        dgac = make_result("Hopper-v5", "dgac", seed, [50.0, 70.0, 90.0, 100.0])
        dgac["config"]["pretrain"]["method"] = "teach"
        dgac["config"]["train"]["anchors"] = ["critic-first"]
        dgac["eval"]["eval_std_return"][0] = 20.0 * (seed + 1)  # the population std of 5 episodes
        write_result(results / "Hopper-v5" / f"ppo-dgac-seed{seed}.json", dgac)
        paper = make_result("Hopper-v5", "paper", seed, [40.0, 50.0, 60.0, 70.0])
        paper["config"]["pretrain"]["method"] = "paper"
        write_result(results / "Hopper-v5" / f"ppo-paper-ep50-seed{seed}.json", paper)
    write_report(results, tmp_path / "after.md", tmp_path / "figures")
    text = (tmp_path / "after.md").read_text()
    assert (
        "Methods, as the runs record them:\n\n"
        "- from scratch: no pre-training; fine-tuning anchors none (2 runs).\n"
        "- bc: behaviour cloning (`bc`); fine-tuning anchors none (2 runs).\n"
        "- dgac: pre-training `--method teach`; fine-tuning anchors `critic-first` (2 runs).\n"
        "- paper's method: pre-training `--method paper`; fine-tuning anchors none (2 runs).\n"
    ) in text
    lines = text.splitlines()
    table = lines[lines.index("## Keep and improve") + 5:]
    # Mean curves at steps 0-30, after 1-4 s of training each: scratch [0, 10, 50, 100] (80 % of its maximum
    # first at step 30, 4 s), bc [0, 0, 40, 90] (step 30, 4 s + 2 s of pre-training), dgac [50, 70, 90, 100]
    # (step 20, 3 + 2 s), the paper's method [40, 50, 60, 70] (never); the demonstrator's mean is 200. dgac's
    # start has standard errors 20 / sqrt(4) and 40 / sqrt(4) on its seeds: sqrt(10^2 + 20^2) / 2 / 50 = 0.224.
    assert table[:6] == [
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        "| Hopper-v5 | from scratch | 2 | 0.0 | n/a | n/a | 0.50 | 40.0 | 4 | 1.00 |",
        "| Hopper-v5 | bc | 2 | 0.0 | n/a | n/a | 0.45 | 32.5 | 6 | 1.50 |",
        "| Hopper-v5 | dgac | 2 | 50.0 | 0.22 | 1.40 | 0.50 | 77.5 | 5 | 1.25 |",
        "| Hopper-v5 | paper's method | 2 | 40.0 | 0.00 | 1.25 | 0.35 | 55.0 | not reached | not reached |",
        "",
    ]
    # Per seed, the pre-trained methods only: bc [0, 0, 30, 80] / [0, 0, 50, 100] (a start of 0 has no share;
    # its lowest after step 0 is at step 10), dgac [50, 70, 90, 100] on both seeds, paper [40, 50, 60, 70].
    per_seed = lines[lines.index("## Keep and improve, per seed") + 5:]
    assert per_seed[:8] == [
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        "| Hopper-v5 | bc | 0 | 0.0 | n/a | 10 | 80.0 | 80.0 | 0.40 | 27.5 |",
        "| Hopper-v5 | bc | 1 | 0.0 | n/a | 10 | 100.0 | 100.0 | 0.50 | 37.5 |",
        "| Hopper-v5 | dgac | 0 | 50.0 | 1.40 | 10 | 100.0 | 100.0 | 0.50 | 77.5 |",
        "| Hopper-v5 | dgac | 1 | 50.0 | 1.40 | 10 | 100.0 | 100.0 | 0.50 | 77.5 |",
        "| Hopper-v5 | paper's method | 0 | 40.0 | 1.25 | 10 | 70.0 | 70.0 | 0.35 | 55.0 |",
        "| Hopper-v5 | paper's method | 1 | 40.0 | 1.25 | 10 | 70.0 | 70.0 | 0.35 | 55.0 |",
        "",
    ]


def test_report_of_some_seeds_reads_only_their_runs_of_the_grid_and_the_baseline(results: Path, tmp_path: Path) -> None:
    variants = tmp_path / "variants"
    for seed, returns in enumerate(([10.0, 20.0, 30.0, 40.0], [30.0, 20.0, 50.0, 60.0])):
        data = make_result("Hopper-v5", "dgac", seed, returns)
        data["config"]["train"]["anchors"] = ["critic-first"]
        write_result(variants / "Hopper-v5" / f"ppo-dgac-seed{seed}.json", data)
    out = tmp_path / "REPORT.md"
    write_report(variants, out, tmp_path / "figures", baseline_results=results, seeds=[1])
    text = out.read_text()
    assert "from the 1 result files of seeds 1 (`--seeds`) in [variants](variants)" in text
    assert "Baseline: 2 runs from" in text
    # Seed 1 alone: scratch [0, 20, 60, 110] (80 % of 110 first at step 30), bc [0, 0, 50, 100] (step 30),
    # dgac [30, 20, 50, 60] (never).
    assert "| Hopper-v5 | 1/1/1 | 47.5 / 37.5 / 40.0 | 110.0 / 100.0 / 60.0 | 30 / 30 / not reached |" in text
    assert "| Hopper-v5 | dgac | 1 | 30.0 | 0.67 | 10 | 60.0 | 60.0 | 0.30 | 40.0 |" in text
    assert "| Hopper-v5 | dgac | 0 |" not in text
    with pytest.raises(DgacError, match=r"no result file in .*variants is of seeds 2, 7 \(its seeds: 0, 1\); give --seeds"):
        write_report(variants, out, tmp_path / "figures", seeds=[7, 2])


def test_report_names_how_many_clones_a_teach_run_joined(tmp_path: Path) -> None:
    """A teach run names its clones: one where its settings predate ``members``, else the number and the join."""
    root = tmp_path / "results"
    for seed, clone in enumerate(({"members": 3, "join": "clipped"}, {"action_scale": "bounds"})):
        dgac = make_result("Hopper-v5", "dgac", seed, [50.0, 70.0, 90.0, 100.0])
        dgac["config"]["pretrain"]["method"] = "teach"
        dgac["config"]["pretrain"]["clone"] = clone
        dgac["config"]["train"]["anchors"] = ["critic-first"]
        write_result(root / "Hopper-v5" / f"ppo-dgac-seed{seed}.json", dgac)
    write_report(root, tmp_path / "REPORT.md", tmp_path / "figures")
    assert ("- dgac: pre-training `--method teach` (3 `clipped` members), `--method teach` (one clone); "
            "fine-tuning anchors `critic-first` (2 runs).\n") in (tmp_path / "REPORT.md").read_text()


def test_a_variant_grid_reads_beside_the_grid_it_varies_on_the_seeds_both_have(results: Path, tmp_path: Path) -> None:
    variants = tmp_path / "variants"
    for seed, returns in enumerate(([10.0, 20.0, 30.0, 40.0], [30.0, 20.0, 50.0, 60.0], [0.0] * 4)):
        write_result(variants / "Hopper-v5" / f"ppo-dgac-seed{seed}.json", make_result("Hopper-v5", "dgac", seed, returns))
    out = tmp_path / "REPORT.md"
    write_report(variants, out, tmp_path / "figures", compare_results=results)
    text = out.read_text()
    rel = Path(os.path.relpath(results, tmp_path)).as_posix()
    lines = text.splitlines()
    table = lines[lines.index(f"## Against [{rel}]({rel})") + 6:]
    # Seeds 0 and 1 in both (seed 2 only here): the variant's mean curve [20, 20, 40, 50] against the grid's
    # [60, 80, 90, 100], then each seed; the demonstrator's mean is 200.
    assert table[:4] == [
        "| Hopper-v5 | dgac | 0, 1 | 20.0 (60.0) | 1.00 (1.33) | 50.0 (100.0) | 0.25 (0.50) | 32.5 (82.5) |",
        "| Hopper-v5 | dgac | 0 | 10.0 (50.0) | 2.00 (1.40) | 40.0 (100.0) | 0.20 (0.50) | 25.0 (77.5) |",
        "| Hopper-v5 | dgac | 1 | 30.0 (70.0) | 0.67 (1.29) | 60.0 (100.0) | 0.30 (0.50) | 40.0 (87.5) |",
        "",
    ]
    write_report(variants, out, tmp_path / "figures", compare_results=results, seeds=[1])
    lines = out.read_text().splitlines()
    table = lines[lines.index(f"## Against [{rel}]({rel})") + 6:]
    assert table[:2] == ["| Hopper-v5 | dgac | 1 | 30.0 (70.0) | 0.67 (1.29) | 60.0 (100.0) | 0.30 (0.50) | 40.0 (87.5) |", ""]
    with pytest.raises(DgacError, match="no result directory at"):
        write_report(variants, out, tmp_path / "figures", compare_results=tmp_path / "nowhere")


def test_keep_and_improve_covers_each_target_algorithm_against_its_own_scratch_runs(results: Path, tmp_path: Path) -> None:
    # SAC runs beside the fixture's PPO ones: scratch [0, 40, 80, 100] (80 % of its maximum first at step 20,
    # 3 s), dgac [100, 95, 120, 150] (at step 0, 1 s + 2 s of pre-training: 3 / 3 against SAC's own scratch,
    # where PPO's would give 3 / 4); the demonstrator's mean is 200.
    for method, returns in (("scratch", [0.0, 40.0, 80.0, 100.0]), ("dgac", [100.0, 95.0, 120.0, 150.0])):
        data = make_result("Hopper-v5", method, 0, returns, algo="sac", preset="sb3")
        if method == "dgac":
            data["config"]["pretrain"]["method"] = "teach"
        write_result(results / "Hopper-v5" / f"sac-{method}-seed0.json", data)
    write_report(results, tmp_path / "REPORT.md", tmp_path / "figures")
    lines = (tmp_path / "REPORT.md").read_text().splitlines()
    table = lines[lines.index("## Keep and improve") + 5:]
    assert table[:6] == [
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        "| Hopper-v5 | from scratch | 2 | 0.0 | n/a | n/a | 0.50 | 40.0 | 4 | 1.00 |",
        "| Hopper-v5 | bc | 2 | 0.0 | n/a | n/a | 0.45 | 32.5 | 6 | 1.50 |",
        "| Hopper-v5 | dgac | 2 | 60.0 | 0.00 | 1.33 | 0.50 | 82.5 | 4 | 1.00 |",
        "| Hopper-v5 | from scratch (sac) | 1 | 0.0 | n/a | n/a | 0.50 | 55.0 | 3 | 1.00 |",
        "| Hopper-v5 | dgac (sac) | 1 | 100.0 | 0.00 | 0.95 | 0.75 | 116.2 | 3 | 1.00 |",
    ]
    per_seed = lines[lines.index("## Keep and improve, per seed") + 5:]
    assert "| Hopper-v5 | dgac (sac) | 0 | 100.0 | 0.95 | 10 | 150.0 | 150.0 | 0.75 | 116.2 |" in per_seed
