"""``dgac report``: benchmark result files -> ``REPORT.md`` and plots, deterministically.

Everything comes from the result files written by :mod:`dgac.experiments.bench`
(nothing from run directories), every table sits beside the paper's numbers
(:mod:`dgac.experiments.report.paper_results`), and a task or method without results is
printed as "not run yet", never filled in. Re-running on the same files gives the
same bytes: files are read in sorted order, the bootstrap has a fixed seed, and
the plots are PNGs written by matplotlib's Agg backend without a timestamp or
software tag.

Definitions (per task, over the runs of one grid):

- *curve* of a group of runs: the mean over seeds of the deterministic evaluation
  return at each evaluation step;
- *PPO's maximum*: the maximum of PPO-from-scratch's curve within the budget;
- *steps to x %*: the first evaluation step at which a curve reaches x times PPO's
  maximum (Table 1 divides a method's by PPO's, as the paper's Table 1 does);
- every curve stops at its first evaluation at or past the run's budget (a run
  resumed after a kill may have trained a little past it);
- *initial return*: the first evaluation, at 0 target-env steps (for bc and dgac:
  the pre-trained policy before any target-env interaction); *final*: the last;
- mean +- std over seeds uses the sample std (ddof 1).

The pieces: :mod:`.load` reads the result files, :mod:`.statistics` holds the
statistics, :mod:`.tables` the markdown tables and :mod:`.plots` the figures.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from dgac import _io
from dgac.envs import INMOOV_REACH_ID, INMOOV_REACH_MOVING_ID, INMOOV_REACH_MOVING_V0_ID
from dgac.experiments.bench.grid import METHODS, PIPELINE_METHODS
from dgac.experiments.report.load import Run, load_runs, of_seeds, with_baseline
from dgac.experiments.report.plots import ROBOT_ANIMATION, plot_curves, plot_robot
from dgac.experiments.report.tables import (
    METHOD_LABELS,
    NOT_RUN,
    Grid,
    aggregate_section,
    comparison_section,
    exploration_section,
    format_mean_std,
    format_number,
    format_step_counts,
    keep_and_improve_per_seed_section,
    keep_and_improve_section,
    markdown_table,
    per_algo_section,
    returns_section,
    summary_section,
    table1_section,
    table4_section,
    timing_section,
)

_MOVING_FRUIT = (INMOOV_REACH_MOVING_ID, INMOOV_REACH_MOVING_V0_ID)
"""The robot tasks whose fruit moves."""


def _robot_section(results_dir: Path, out_path: Path, figures: Path) -> tuple[list[str], list[Path]]:
    """Section "Robot" (the paper's section 4.2, Fig. 6): PPO from scratch vs dgac on the reaching tasks."""
    runs = load_runs(results_dir)

    def rel(path: str | os.PathLike[str]) -> str:
        return Path(os.path.relpath(Path(path).absolute(), out_path.absolute().parent)).as_posix()

    # The tasks the result files were run on (a grid on the -v0 ids names those), else the current ones.
    env_ids = sorted({r.env_id for r in runs}) or [INMOOV_REACH_ID, INMOOV_REACH_MOVING_ID]
    moving = [e for e in env_ids if e in _MOVING_FRUIT]
    tasks = ", ".join(f"`{e}`" for e in env_ids if e not in _MOVING_FRUIT)
    if moving:
        tasks += f"{', and ' if tasks else ''}{', '.join(f'`{e}`' for e in moving)} whose fruit moves"
    lines = [
        "## Robot",
        "",
        (f"The 53-joint humanoid reaching for a fruit ({tasks}), from the {len(runs)} result files in [{rel(results_dir)}]({rel(results_dir)}). "
         "Return = sum over the 200-step episode of minus the fingertip-to-fruit distance (m); success = the "
         "fingertip within 3 cm of the fruit at the episode's last step. dgac and bc learn from the demonstrations "
         "each result file names (`config.demos.path`; the shipped ones are the scripted IK teacher's 20, "
         "`data/demos/dgac/<task>/`)."),
        "",
    ]
    if not runs:
        return [*lines, f"{NOT_RUN}.", ""], []
    budgets = sorted({r.steps for r in runs})
    episodes = sorted({r.seed for r in runs})
    lines += [f"Budget: {format_step_counts(budgets)} env steps per run; seeds: {', '.join(map(str, episodes))}.", ""]
    rows = []
    for env_id in sorted({r.env_id for r in runs}):
        teacher = next((r.expert_return for r in runs if r.env_id == env_id and r.expert_return is not None), None)
        for method in METHODS:
            group = [r for r in runs if r.env_id == env_id and r.method == method]
            if not group:
                continue
            success = [r.success_rates for r in group if r.success_rates is not None]
            rows.append(
                [
                    env_id,
                    METHOD_LABELS[method],
                    str(len(group)),
                    format_mean_std([float(r.returns[0]) for r in group]),
                    format_mean_std([float(s[0]) for s in success], 2) if success else "n/a",
                    format_mean_std([float(r.returns[-1]) for r in group]),
                    format_mean_std([float(s[-1]) for s in success], 2) if success else "n/a",
                    format_number(teacher),
                ]
            )
    lines += markdown_table(
        ["task", "method", "seeds", "initial return", "initial success", "final return", "final success",
         "teacher's return"],
        rows,
        ["---", "---", *["---:"] * 6],
    )
    path = figures / "robot_learning_curves.png"
    plot_robot(runs, path)
    lines += [
        "Learning curves (like the paper's Fig. 6), mean over seeds with a ±1 std band:",
        "",
        f"![robot learning curves]({rel(path)})",
        "",
        f"The IK teacher reaching, rendered by `dgac robot render` (see the README's Robot section): "
        f"![robot reaching]({rel(ROBOT_ANIMATION)})",
        "",
    ]
    return lines, [path]


def build_report(
    results_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    figures_dir: str | os.PathLike[str],
    *,
    robot_results: str | os.PathLike[str] | None = None,
    baseline_results: str | os.PathLike[str] | None = None,
    seeds: Sequence[int] | None = None,
    compare_results: str | os.PathLike[str] | None = None,
) -> tuple[str, list[Path]]:
    """The report's markdown and the plots it links (the plots are written; the markdown is returned).

    Args:
        results_dir: The MuJoCo grid's result files.
        out: The markdown file the report is for (links are relative to it).
        figures_dir: Where the plots go.
        robot_results: The robot grid's result files, for the section "Robot"; none if ``None``.
        baseline_results: Another grid's result files, to compare a grid of variants
            with: see :func:`with_baseline`. None: the grid's own runs only.
        seeds: Report only the runs of these seeds, of the grid and of the baseline (a
            pilot on a few seeds against the same seeds of a larger grid). None: every seed.
        compare_results: Another grid's result files, whose runs of the same task, method and
            seed the section "Against" sets beside this grid's (a variant of dgac against the
            grid it varies). None: no such section.
    """
    runs = of_seeds(load_runs(results_dir), seeds, results_dir)
    own = len(runs)
    if baseline_results is not None:
        runs = with_baseline(runs, of_seeds(load_runs(baseline_results), seeds, baseline_results))
    compared = None if compare_results is None else of_seeds(load_runs(compare_results), seeds, compare_results)
    if robot_results is not None:
        load_runs(robot_results)  # a bad directory is an error before any plot is written
    out_path = Path(out)
    figures = Path(figures_dir)
    grid = Grid(runs)
    rel_results = Path(os.path.relpath(Path(results_dir).absolute(), out_path.absolute().parent)).as_posix()
    budgets = sorted({r.steps for r in runs})
    of_which = "" if seeds is None else f" of seeds {', '.join(map(str, sorted(set(seeds))))} (`--seeds`)"
    seeds = sorted({r.seed for r in runs})
    lines = [
        "# dgac benchmark report",
        "",
        (f"Generated by `dgac report` from the {own} result files{of_which} in [{rel_results}]({rel_results}) "
        "(one per run, written by `dgac bench`); do not edit by hand, re-run `dgac report` instead."),
        "",
    ]
    if baseline_results is not None:
        rel_base = Path(os.path.relpath(Path(baseline_results).absolute(), out_path.absolute().parent)).as_posix()
        lines += [
            (f"Baseline: {len(runs) - own} runs from [{rel_base}]({rel_base}), of the methods this grid has no runs "
            "of on a task and algorithm it has runs of (`--baseline-results`)."),
            "",
        ]
    # A grid whose runs record their pre-training names it below; one recorded before they did used Algorithm 1.
    dgac_is = "dgac pretrain's pre-training, as named below" if _records_methods(runs) else (
        "E_pi + E_v pre-training, Algorithm 1")
    lines += [
        (f"Budget: {format_step_counts(budgets) or NOT_RUN} env steps per run; seeds: "
        f"{', '.join(map(str, seeds)) or NOT_RUN}. Methods, with the same PPO preset and seeds: PPO from "
        "scratch; bc (actor behaviour-cloned on the demonstrations, value net at its initialisation); dgac "
        f"({dgac_is}). The paper's numbers are for the -v2 tasks, 10 seeds "
        "(Table 4: 5), PPO trained for far longer; they are context, not the same experiment."),
        "",
        *_settings_lines(runs),
    ]
    lines += summary_section(grid)
    if _records_methods(runs):
        lines += keep_and_improve_section(grid)
        lines += keep_and_improve_per_seed_section(grid)
    if compared is not None:
        rel_compared = Path(os.path.relpath(Path(compare_results).absolute(), out_path.absolute().parent)).as_posix()
        lines += comparison_section(grid, Grid(compared), f"[{rel_compared}]({rel_compared})")
    written: list[Path] = []
    curves = figures / "learning_curves.png"
    if plot_curves(grid, curves):
        written.append(curves)
        rel = Path(os.path.relpath(curves.absolute(), out_path.absolute().parent)).as_posix()
        lines += [
            "## Figures 3-4: learning curves",
            "",
            "Deterministic evaluation return against env steps, mean over seeds with a ±1 std band.",
            "",
            f"![learning curves]({rel})",
            "",
        ]
    else:
        lines += ["## Figures 3-4: learning curves", "", f"{NOT_RUN}.", ""]
    lines += table1_section(grid)
    lines += returns_section(grid, final=False)
    lines += returns_section(grid, final=True)
    lines += exploration_section(grid)
    lines += table4_section(grid)
    lines += aggregate_section(grid)
    lines += per_algo_section(grid)
    lines += timing_section(grid)
    if robot_results is not None:
        robot_lines, robot_written = _robot_section(Path(robot_results), out_path, figures)
        lines += robot_lines
        written += robot_written
    text = "\n".join(lines).rstrip("\n") + "\n"
    return text, written


def _settings_lines(runs: Sequence[Run]) -> list[str]:
    """The presets the runs name, dgac's K_v and its actor learner, so that a grid run with other settings says so."""
    if not runs:
        return []
    presets = sorted({f"`{r.preset}`" if r.preset else "the algorithm's default" for r in runs})
    text = f"Presets named by the runs: {', '.join(presets)}."
    k_v = sorted({r.critic_epochs for r in runs if r.critic_epochs is not None})
    if k_v:
        text += " dgac's critic phase: " + ", ".join(
            "skipped (K_v = 0: v' left at its initialisation, an ablation, not the paper's method)" if k == 0
            else f"K_v = {k} rounds" for k in k_v
        ) + "."
    learners = sorted({r.actor_learner for r in runs if r.actor_learner is not None})
    if learners:
        # Named only when a run named one, so reports of runs that left it unset read as before.
        text += " dgac's actor learner, as the runs name it: " + ", ".join(
            "`bc` (the actor behaviour-cloned as bc's is, then the critic phase: not the paper's E_pi actor phase)"
            if learner == "bc" else f"`{learner}`" for learner in learners
        ) + "."
    changes = sorted({change for r in runs for change in r.pretrain_changes})
    if changes:
        text += " dgac's other settings that differ from its defaults, as the runs name them: " + ", ".join(
            f"`{change}`" for change in changes
        ) + "."
    return [text, "", *_method_lines(runs)]


def _records_methods(runs: Sequence[Run]) -> bool:
    """Whether any run records its pre-training method or anchors (grids recorded before they existed do not)."""
    return any(r.pretrain_method is not None or r.anchors for r in runs)


def _method_lines(runs: Sequence[Run]) -> list[str]:
    """Per method, the pre-training method and fine-tuning anchors its runs recorded.

    Only for grids whose runs record either: a grid recorded before they existed
    used the paper's pre-training and no anchor, as its settings line says.
    """
    if not _records_methods(runs):
        return []
    lines = ["Methods, as the runs record them:", ""]
    for method in METHODS:
        group = [r for r in runs if r.method == method]
        if not group:
            continue
        parts = []
        if method in PIPELINE_METHODS:
            pretraining = sorted({(r.pretrain_method or "paper", _clone_label(r)) for r in group})
            parts.append("pre-training " + ", ".join(f"`--method {m}`{label}" for m, label in pretraining))
        elif method == "bc":
            parts.append("behaviour cloning (`bc`)")
        else:
            parts.append("no pre-training")
        anchors = sorted({" + ".join(r.anchors) if r.anchors else "none" for r in group})
        parts.append("fine-tuning anchors " + ", ".join("none" if a == "none" else f"`{a}`" for a in anchors))
        lines.append(f"- {METHOD_LABELS[method]}: " + "; ".join(parts) + f" ({len(group)} runs).")
    return [*lines, ""]


def _clone_label(run: Run) -> str:
    """How many clones a ``teach`` run joined, and how, as `` (3 `clipped` members)``; empty for other methods."""
    if run.pretrain_method != "teach" or run.clone_members is None:
        return ""
    if run.clone_members == 1:
        return " (one clone)"
    join = f" `{run.clone_join}`" if run.clone_join else ""
    return f" ({run.clone_members}{join} members)"


def write_report(
    results_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    figures_dir: str | os.PathLike[str],
    *,
    robot_results: str | os.PathLike[str] | None = None,
    baseline_results: str | os.PathLike[str] | None = None,
    seeds: Sequence[int] | None = None,
    compare_results: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Write ``out`` (markdown) and its plots from the result files alone; return the paths written."""
    text, written = build_report(
        results_dir, out, figures_dir, robot_results=robot_results, baseline_results=baseline_results, seeds=seeds,
        compare_results=compare_results,
    )
    _io.write_text(out, text)
    return [Path(out), *written]
