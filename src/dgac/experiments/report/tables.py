"""The report's markdown tables, each beside the paper's numbers (:mod:`.paper_results`).

A task or method without results is printed as "not run yet", never filled in.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence

import numpy as np

from dgac.experiments.bench.grid import METHODS, PIPELINE_METHODS, PRETRAINED
from dgac.experiments.report import paper_results as paper
from dgac.experiments.report.load import Run
from dgac.experiments.report.statistics import (
    BOOTSTRAP_REPS,
    BOOTSTRAP_SEED,
    mean_curve,
    steps_to_threshold,
    stratified_bootstrap_ci,
)
from dgac.pretraining.settings import PAPER_EPOCHS

TASKS: tuple[str, ...] = tuple(paper.PAPER_ENVS)
"""The paper's six tasks, always listed (as "not run yet" until they are)."""

METHOD_LABELS = {"scratch": "from scratch", "bc": "bc", "dgac": "dgac", "paper": "paper's method"}

SHORT_LABELS = {"scratch": "PPO", "bc": "bc", "dgac": "dgac", "paper": "paper"}
"""Method names in the summary's compact cells."""

ALWAYS_SHOWN = ("scratch", "bc", "dgac")
"""Methods every table has a column for, with or without runs (``paper`` only where a grid has its runs)."""

DEFAULT_ACTOR_EPOCHS = PAPER_EPOCHS

NOT_RUN = "not run yet"


def format_number(value: float | None, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}f}"


def format_mean_std(values: Sequence[float], digits: int = 1) -> str:
    if not values:
        return NOT_RUN
    arr = np.asarray(values, dtype=np.float64)
    std = f"{arr.std(ddof=1):.{digits}f}" if len(arr) > 1 else "n/a"
    return f"{arr.mean():.{digits}f} ± {std} (n={len(arr)})"


def _paper_pair(pair: tuple[float, float] | None) -> str:
    return "—" if pair is None else f"{pair[0]:g} ± {pair[1]:g}"


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]], align: Sequence[str] | None = None) -> list[str]:
    align = align or ["---"] + ["---:"] * (len(header) - 1)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines + [""]


class Grid:
    """The runs of one grid, grouped."""

    def __init__(self, runs: list[Run]) -> None:
        self.runs = runs
        present = sorted({r.env_id for r in runs} - set(TASKS))
        self.envs = [*TASKS, *present]
        self.algos = sorted({r.algo for r in runs}, key=lambda a: (a != "ppo", a))
        present = {r.method for r in runs}
        self.methods = tuple(m for m in METHODS if m in ALWAYS_SHOWN or m in present)

    def group(self, env_id: str, method: str, *, algo: str = "ppo", actor_epochs: int | None = None) -> list[Run]:
        runs = [r for r in self.runs if r.env_id == env_id and r.algo == algo and r.method == method]
        if method in PIPELINE_METHODS:
            k = actor_epochs if actor_epochs is not None else self.main_actor_epochs(env_id, algo, method)
            runs = [r for r in runs if r.actor_epochs == k]
        return runs

    def main_actor_epochs(self, env_id: str, algo: str, method: str = "dgac") -> int | None:
        """The variant of Tables 1-3 of a pre-trained method: the K_pi with most runs, ties to the default, then the smaller."""
        counts: dict[int, int] = {}
        for r in self.runs:
            if r.env_id == env_id and r.algo == algo and r.method == method and r.actor_epochs is not None:
                counts[r.actor_epochs] = counts.get(r.actor_epochs, 0) + 1
        if not counts:
            return None
        return min(counts, key=lambda k: (-counts[k], k != DEFAULT_ACTOR_EPOCHS, k))

    def ppo_max(self, env_id: str, algo: str = "ppo") -> float | None:
        scratch = self.group(env_id, "scratch", algo=algo)
        return float(mean_curve(scratch)[1].max()) if scratch else None

    def expert_return(self, env_id: str) -> float | None:
        values = sorted({r.expert_return for r in self.runs if r.env_id == env_id and r.expert_return is not None})
        return values[-1] if values else None


def _steps_at(grid: Grid, env_id: str, method: str, level: float, *, algo: str = "ppo") -> tuple[str, int | None]:
    """(why missing or "", steps) for a method's curve to reach ``level`` x PPO's maximum."""
    runs = grid.group(env_id, method, algo=algo)
    maximum = grid.ppo_max(env_id, algo)
    if not runs or maximum is None:
        return NOT_RUN, None
    if maximum <= 0:
        return "n/a (max ≤ 0)", None
    steps, curve, _ = mean_curve(runs)
    reached = steps_to_threshold(steps, curve, level * maximum)
    return ("not reached" if reached is None else ""), reached


def summary_section(grid: Grid) -> list[str]:
    """One row per task with runs: where dgac (and bc) help against PPO, and by how much."""
    lines = [
        "## Summary",
        "",
        ("Per task with runs (PPO as the target algorithm): the mean of each method's mean learning curve over "
        "the budget (its area divided by the budget, a measure of sample efficiency), the final return, and "
        "the env steps each mean curve needs to first reach 80 % of the maximum of PPO's (0: the pre-trained "
        "policy starts above it)."),
        "",
    ]
    rows = []
    for env_id in grid.envs:
        groups = {m: grid.group(env_id, m) for m in grid.methods}
        if not groups["scratch"] or not any(groups[m] for m in PRETRAINED if m in groups):
            continue
        area, final, reach = [], [], []
        for method in grid.methods:
            runs = groups[method]
            if not runs:
                for cells in (area, final, reach):
                    cells.append(NOT_RUN)
                continue
            _, curve, _ = mean_curve(runs)
            area.append(f"{curve.mean():.1f}")
            final.append(f"{np.mean([r.returns[-1] for r in runs]):.1f}")
            why, steps = _steps_at(grid, env_id, method, 0.8)
            reach.append(why or f"{steps:,}")
        counts = "/".join(str(len(groups[m])) for m in grid.methods)
        rows.append([env_id, counts, " / ".join(area), " / ".join(final), " / ".join(reach)])
    names = [SHORT_LABELS[m] for m in grid.methods]
    header = ["task", f"runs ({'/'.join(names)})", f"curve mean: {' / '.join(names)}", f"final: {' / '.join(names)}",
              f"steps to 80 %: {' / '.join(names)}"]
    if not rows:
        return [*lines, f"{NOT_RUN}: no task has PPO and pre-trained runs.", ""]
    return [*lines, *markdown_table(header, rows)]


def _seconds_to(runs: Sequence[Run], steps: int) -> float | None:
    """Mean over runs of the wall-clock seconds, pre-training included, until the evaluation at ``steps``."""
    times = []
    for run in runs:
        at = np.flatnonzero(run.timesteps == steps)
        if not at.size or not run.eval_wall_time_s.size:
            return None
        times.append(float(run.eval_wall_time_s[at[0]]) + (run.pretrain_time_s or 0.0))
    return float(np.mean(times))


def _algo_label(method: str, algo: str) -> str:
    """A method's label in the tables that cover every target algorithm: the algorithm named where it is not PPO."""
    return METHOD_LABELS[method] + ("" if algo == "ppo" else f" ({algo})")


def keep_and_improve_section(grid: Grid) -> list[str]:
    """Per task, target algorithm and method: does fine-tuning keep what was taught, pass the demonstrator, at what cost."""
    intro = (
        "Per task and target algorithm (PPO where the method's label names no other), over each method's mean curve: its value at step 0 (before any "
        "target-env step) and that value's standard error as a share of it (from each seed's evaluation "
        "episodes: how precisely the start, and so the 0.9 below, is known), its lowest value after step 0 "
        "as a share of the start (no forgetting: >= 0.9), the final "
        "return as a share of the demonstrator's mean over its recorded episodes, the curve mean, and the "
        "wall-clock seconds (pre-training included) until the mean curve first reaches 80 % of the maximum of "
        "the same algorithm's from-scratch curve, with their ratio to that from-scratch run's."
    )
    rows = []
    for env_id, algo in itertools.product(grid.envs, grid.algos):
        scratch = grid.group(env_id, "scratch", algo=algo)
        why, scratch_steps = _steps_at(grid, env_id, "scratch", 0.8, algo=algo)
        scratch_time = _seconds_to(scratch, scratch_steps) if scratch_steps is not None else None
        for method in grid.methods:
            runs = grid.group(env_id, method, algo=algo)
            if not runs:
                continue
            expert = runs[0].expert_return if runs[0].expert_return is not None else grid.expert_return(env_id)
            start, lowest, _, final_share, curve_mean = _curve_figures(runs, expert)
            sems = [r.start_sem for r in runs]
            sem = math.sqrt(sum(v * v for v in sems)) / len(runs) if None not in sems else None  # type: ignore[operator]
            precision = sem / start if sem is not None and start and start > 0 else None
            why, reached = _steps_at(grid, env_id, method, 0.8, algo=algo)
            seconds = _seconds_to(runs, reached) if reached is not None else None
            ratio = seconds / scratch_time if seconds is not None and scratch_time else None
            rows.append([
                env_id, _algo_label(method, algo), str(len(runs)), format_number(start), format_number(precision, 2),
                format_number(lowest, 2), format_number(final_share, 2), f"{curve_mean:.1f}",
                why or format_number(seconds, 0), why or format_number(ratio, 2),
            ])  # fmt: skip
    header = ["task", "method", "runs", "start", "s.e. / start", "lowest / start", "final / demonstrator",
              "curve mean", "seconds to 80 %", "ratio to scratch"]  # fmt: skip
    align = ["---", "---", *["---:"] * 8]
    return ["## Keep and improve", "", intro, "", *markdown_table(header, rows or [["—"] * len(header)], align)]


def keep_and_improve_per_seed_section(grid: Grid) -> list[str]:
    """Per task, pre-trained method and seed: what its own curve kept of its start and where it ended."""
    intro = (
        "Per seed of each pre-trained method (PPO where its label names no other algorithm): its evaluation at step 0, its "
        "lowest after step 0 as a share of that and the step it came at, its best and final evaluations, the "
        "final as a share of the demonstrator's mean, and the mean of its evaluations (the curve mean of one seed)."
    )
    rows = []
    for env_id, algo in itertools.product(grid.envs, grid.algos):
        for method in grid.methods:
            if method not in PRETRAINED:
                continue
            for run in grid.group(env_id, method, algo=algo):
                returns, steps = run.returns, run.timesteps
                expert = run.expert_return if run.expert_return is not None else grid.expert_return(env_id)
                start, lowest, final, final_share, curve_mean = _curve_figures([run], expert)
                after = returns[1:] if start is not None else returns
                low = int(np.argmin(after)) + (1 if start is not None else 0) if len(after) else None
                rows.append([
                    env_id, _algo_label(method, algo), str(run.seed), format_number(start), format_number(lowest, 2),
                    f"{int(steps[low]):,}" if low is not None else "n/a", format_number(float(returns.max())),
                    format_number(final), format_number(final_share, 2), f"{curve_mean:.1f}",
                ])  # fmt: skip
    header = ["task", "method", "seed", "start", "lowest / start", "lowest at step", "best", "final",
              "final / demonstrator", "curve mean"]  # fmt: skip
    align = ["---", "---", *["---:"] * 8]
    return ["## Keep and improve, per seed", "", intro, "", *markdown_table(header, rows or [["—"] * len(header)], align)]


def _curve_figures(runs: Sequence[Run], expert: float | None) -> tuple[float | None, float | None, float, float | None, float]:
    """(start, lowest / start, final, final / demonstrator, curve mean) of the mean curve of ``runs``."""
    steps, curve, _ = mean_curve(runs)
    start = float(curve[0]) if steps[0] == 0 else None
    lowest = (float(curve[1:].min()) / start) if start and start > 0 and len(curve) > 1 else None
    final = float(np.mean([r.returns[-1] for r in runs]))
    return start, lowest, final, (final / expert if expert else None), float(curve.mean())


def comparison_section(grid: Grid, other: Grid, name: str) -> list[str]:
    """Each pre-trained method of ``grid`` against ``other``'s runs of the same task, method and seeds."""
    intro = (
        "Each pre-trained method's runs against the other grid's runs of the same task, method and seed "
        "(`--compare-results`; the other grid's in brackets). First over the mean curve of the seeds both "
        "have, then per seed: the start, the lowest value after step 0 as a share of the start, the final "
        "return (over seeds: the mean of the finals) and its share of the demonstrator's mean, the curve mean."
    )
    digits = (1, 2, 1, 2, 1)
    rows = []
    for env_id in grid.envs:
        for algo in grid.algos:
            for method in grid.methods:
                if method not in PRETRAINED:
                    continue
                mine = {r.seed: r for r in grid.group(env_id, method, algo=algo)}
                theirs = {r.seed: r for r in other.group(env_id, method, algo=algo)}
                shared = sorted(set(mine) & set(theirs))
                if not shared:
                    continue
                label = _algo_label(method, algo)
                expert = mine[shared[0]].expert_return or grid.expert_return(env_id)
                for seeds in (shared, *([k] for k in shared if len(shared) > 1)):
                    a = _curve_figures([mine[k] for k in seeds], expert)
                    b = _curve_figures([theirs[k] for k in seeds], expert)
                    cells = [f"{format_number(x, d)} ({format_number(y, d)})" for x, y, d in zip(a, b, digits, strict=True)]
                    rows.append([env_id, label, ", ".join(map(str, seeds)), *cells])
    header = ["task", "method", "seeds", "start", "lowest / start", "final", "final / demonstrator", "curve mean"]
    align = ["---", "---", "---", *["---:"] * 5]
    body = markdown_table(header, rows, align) if rows else ["No run shares a task, method and seed with it.", ""]
    return [f"## Against {name}", "", intro, "", *body]


def table1_section(grid: Grid) -> list[str]:
    lines = [
        "## Table 1: steps to reach x % of PPO's maximum, as a ratio to PPO's",
        "",
        ("Ratio of the env steps a method's mean curve needs to first reach x % of the maximum of PPO's "
        "mean curve within the budget, to the steps PPO's own curve needs (below 1: fewer steps than PPO). "
        "0 means the pre-trained policy starts above the level; '—' where PPO itself starts above it."),
        "",
    ]
    compared = ("dgac", "bc", *(("paper",) if "paper" in grid.methods else ()))
    rows = []
    for env_id in grid.envs:
        ref = paper.TABLE1_STEP_RATIO.get(paper.PAPER_ENVS.get(env_id, ""), {})
        for level in paper.TABLE1_LEVELS:
            why_ppo, ppo_steps = _steps_at(grid, env_id, "scratch", level)
            cells = []
            for method in compared:
                why, steps = _steps_at(grid, env_id, method, level)
                if why_ppo:
                    cells.append(why_ppo)
                elif why:
                    cells.append(why)
                elif ppo_steps == 0:
                    cells.append("—")
                else:
                    assert steps is not None and ppo_steps is not None
                    cells.append(f"{steps / ppo_steps:.2f}")
            ppo_cell = why_ppo or f"{ppo_steps:,}"
            rows.append([env_id, f"{int(level * 100)} %", ppo_cell, *cells, format_number(ref.get(level), 2) if ref else "—"])
    ratios = [f"{SHORT_LABELS[m]} / PPO" for m in compared]
    lines += markdown_table(["task", "level", "PPO's steps", *ratios, "paper (Ours / PPO)"], rows)
    return lines


def returns_section(grid: Grid, *, final: bool) -> list[str]:
    number, title, ref_table = (3, "final return", paper.TABLE3_FINAL) if final else (2, "initial return", paper.TABLE2_INITIAL)
    if final:
        intro = (
            "Last evaluation, after the whole budget. The paper's Table 3 is after its full training "
            "(40M steps, Fig. 4's caption), ours after the budget stated above, so only the ordering compares."
        )
    else:
        intro = (
            "First evaluation, at 0 target-env steps: for bc and dgac the pre-trained policy before "
            "any interaction with the target environment."
        )
    rows = []
    for env_id in grid.envs:
        ref = ref_table.get(paper.PAPER_ENVS.get(env_id, ""), {})
        cells = []
        for method in grid.methods:
            runs = grid.group(env_id, method)
            cells.append(format_mean_std([float(r.returns[-1] if final else r.returns[0]) for r in runs]))
        rows.append([env_id, *cells, _paper_pair(ref.get("ppo")), _paper_pair(ref.get("dgac"))])
    names = {"scratch": "PPO from scratch", "bc": "bc", "dgac": "dgac", "paper": "paper's method"}
    header = ["task", *(names[m] for m in grid.methods), "paper: PPO", "paper: Ours"]
    return [f"## Table {number}: {title} (mean ± std over seeds)", "", intro, "", *markdown_table(header, rows)]


TRAIN_WINDOW = 0.1
"""Fraction of the budget at each end over which the exploration table averages training episodes."""


def _window_mean(run: Run, *, last: bool) -> float | None:
    """Mean return of the training episodes ending in the first (or last) ``TRAIN_WINDOW`` of the run's budget."""
    edge = TRAIN_WINDOW * run.budget
    chosen = run.train_end_steps >= run.budget - edge if last else run.train_end_steps <= edge
    return float(run.train_returns[chosen].mean()) if chosen.any() else None


def exploration_section(grid: Grid) -> list[str]:
    """Training (exploring) return beside the deterministic evaluation, at both ends of the budget.

    PPO optimises the return of its stochastic policy, while the tables above score the
    deterministic mean action. A pre-trained mean action can be a good gait that the
    exploration noise breaks; this table shows when fine-tuning trades one for the other.
    """
    rows = []
    for env_id in grid.envs:
        for method in grid.methods:
            runs = grid.group(env_id, method)
            if not runs:
                continue
            first = [v for v in (_window_mean(r, last=False) for r in runs) if v is not None]
            last = [v for v in (_window_mean(r, last=True) for r in runs) if v is not None]
            rows.append(
                [
                    env_id,
                    METHOD_LABELS[method],
                    format_mean_std(first) if first else "no episode",
                    format_mean_std(last) if last else "no episode",
                    format_mean_std([float(r.returns[0]) for r in runs]),
                    format_mean_std([float(r.returns[-1]) for r in runs]),
                ]
            )
    pct = f"{TRAIN_WINDOW:.0%}".replace("%", " %")
    intro = (
        f"PPO as the target algorithm. Training return: the mean return of the training episodes (the "
        f"stochastic policy that PPO optimises) ending in the first and in the last {pct} of the budget, "
        "mean ± std over seeds; evaluation: the deterministic returns of Tables 2 and 3. A pre-trained "
        "method whose training return rises while its evaluation falls has traded the demonstrated gait "
        "(the mean action) for one that tolerates its exploration noise."
    )
    header = ["task", "method", f"training return, first {pct}", f"training return, last {pct}",
              "evaluation, first", "evaluation, last"]
    body = rows or [[NOT_RUN] + [""] * 5]
    return ["## Exploring policy vs deterministic evaluation", "", intro, "", *markdown_table(header, body)]


def _mean_pretrain_time(runs: Sequence[Run]) -> str:
    times = [r.pretrain_time_s for r in runs if r.pretrain_time_s is not None]
    return format_number(float(np.mean(times)), 0) if times else "n/a"


def table4_section(grid: Grid) -> list[str]:
    env_id = "Ant-v5"
    present = {r.actor_epochs for r in grid.runs if r.env_id == env_id and r.method == "dgac" and r.algo == "ppo"}
    epochs = sorted(set(paper.TABLE4_ANT_EPOCHS) | {k for k in present if k is not None})
    rows = []
    for k in epochs:
        runs = grid.group(env_id, "dgac", actor_epochs=k)
        ref = paper.TABLE4_ANT_EPOCHS.get(k, {})
        rows.append(
            [
                str(k),
                format_mean_std([float(r.returns[0]) for r in runs]),
                _paper_pair(ref.get("early")),
                format_mean_std([float(r.returns.mean()) for r in runs]),
                format_mean_std([float(r.returns[-1]) for r in runs]),
                _paper_pair(ref.get("final")),
                _mean_pretrain_time(runs),
            ]
        )
    header = ["K_pi (actor epochs)", "early (initial) return", "paper: early", "curve mean", "final return",
              "paper: final", "pre-training (s)"]
    return [
        "## Table 4: Ant-v5, actor pre-training epochs (ablation)",
        "",
        ("dgac on Ant-v5 with K_pi actor epochs ('early' is the return before any target-env step, "
        "which is what the paper's 20-epoch column equals, Table 2; 'curve mean' is each run's mean evaluation "
        "return over the budget, the sample-efficiency measure of the summary; pre-training is the mean "
        "wall-clock time of the E_pi and E_v phases). Run with "
        "`dgac bench --envs Ant-v5 --methods dgac --actor-epochs 20 50 100 200 500`."),
        "",
        *markdown_table(header, rows),
    ]


def _normalised(grid: Grid, env_id: str, value: float) -> float | None:
    """0 = PPO's untrained policy (its mean initial return), 1 = the expert's mean demo return."""
    scratch = grid.group(env_id, "scratch")
    expert = grid.expert_return(env_id)
    if not scratch or expert is None:
        return None
    base = float(np.mean([r.returns[0] for r in scratch]))
    return (value - base) / (expert - base) if expert != base else None


def aggregate_scores(grid: Grid) -> tuple[list[str], dict[str, dict[str, list[np.ndarray]]]]:
    """The tasks every method has runs for, and per metric and method one score array per task."""
    tasks = [
        e
        for e in grid.envs
        if all(grid.group(e, m) for m in grid.methods) and grid.expert_return(e) is not None and grid.ppo_max(e)
    ]
    metrics: dict[str, dict[str, list[np.ndarray]]] = {
        "normalised initial return": {},
        "normalised final return": {},
        "fraction of budget to 50 % of PPO's max": {},
        "fraction of budget to 80 % of PPO's max": {},
    }
    for method in grid.methods:
        for name in metrics:
            metrics[name][method] = []
        for env_id in tasks:
            runs = grid.group(env_id, method)
            maximum = grid.ppo_max(env_id)
            assert maximum is not None
            metrics["normalised initial return"][method].append(
                np.array([_normalised(grid, env_id, float(r.returns[0])) for r in runs], dtype=np.float64)
            )
            metrics["normalised final return"][method].append(
                np.array([_normalised(grid, env_id, float(r.returns[-1])) for r in runs], dtype=np.float64)
            )
            for level in (0.5, 0.8):
                fractions = []
                for r in runs:
                    hit = steps_to_threshold(r.timesteps, r.returns, level * maximum) if maximum > 0 else None
                    # A run that never reaches the level is counted as needing the whole budget.
                    fractions.append(1.0 if hit is None else hit / r.steps)
                metrics[f"fraction of budget to {int(level * 100)} % of PPO's max"][method].append(np.array(fractions))
    return tasks, metrics


def aggregate_section(grid: Grid) -> list[str]:
    tasks, metrics = aggregate_scores(grid)
    lines = [
        "## Aggregate over tasks (IQM, 95 % stratified-bootstrap CI)",
        "",
        ("Interquartile mean over all runs of all tasks, with a 95 % percentile confidence interval from "
        f"{BOOTSTRAP_REPS} stratified bootstrap replicates (runs resampled within each task; seed {BOOTSTRAP_SEED}), "
        "because mean ± std over a few seeds is weak evidence (Agarwal et al., 2021). Normalised return: 0 is "
        "PPO's untrained policy (its mean initial return on the task), 1 the expert's mean demonstration "
        "return. Fractions of the budget: per run, steps until its evaluation first reaches x % of the maximum "
        "of PPO's mean curve, over the budget; runs that never get there count as 1."),
        "",
    ]
    if not tasks:
        return [*lines, f"{NOT_RUN}: no task has runs of every method.", ""]
    lines += [f"Tasks: {', '.join(tasks)}.", ""]
    rows = []
    for name, per_method in metrics.items():
        for method in per_method:
            point, low, high = stratified_bootstrap_ci(per_method[method])
            digits = 3
            rows.append([name, METHOD_LABELS[method], f"{point:.{digits}f}", f"[{low:.{digits}f}, {high:.{digits}f}]"])
    lines += markdown_table(["metric", "method", "IQM", "95 % CI"], rows, ["---", "---", "---:", "---:"])
    return lines


def timing_section(grid: Grid) -> list[str]:
    rows = []
    for env_id in grid.envs:
        for algo in grid.algos:
            for method in METHODS:
                runs = [r for r in grid.runs if r.env_id == env_id and r.algo == algo and r.method == method]
                if not runs:
                    continue
                rates = [r.steps_per_s for r in runs if r.steps_per_s is not None]
                rows.append(
                    [
                        env_id,
                        algo,
                        METHOD_LABELS[method],
                        str(len(runs)),
                        f"{runs[0].steps:,}",
                        format_number(float(np.mean([r.wall_time_s for r in runs])), 0),
                        format_number(float(np.mean(rates)) if rates else None, 0),
                        _mean_pretrain_time(runs),
                    ]
                )
    header = ["task", "algo", "method", "runs", "budget", "train time (s)", "env steps/s", "pre-training (s)"]
    intro = (
        "Means over runs (all K_pi for dgac). Training time is wall-clock and includes the evaluations; "
        "env steps/s is the env steps over it (`--cpus-per-run` threads per run, one by default)."
    )
    align = ["---", "---", "---", *["---:"] * 5]
    return ["## Runs and wall-clock time", "", intro, "", *markdown_table(header, rows or [["—"] * len(header)], align)]


def format_step_counts(steps: Iterable[int]) -> str:
    """``100,000, 400,000``: distinct step counts, ascending, with thousands separators."""
    return ", ".join(f"{b:,}" for b in sorted(set(steps)))


def per_algo_section(grid: Grid) -> list[str]:
    if grid.algos == ["ppo"] or not grid.algos:
        return []
    lines = [
        "## Per algorithm: from scratch vs dgac",
        "",
        ("For each target algorithm: initial return, env steps for the mean curve to first reach 50 % and 80 % "
        "of the maximum of the same algorithm's from-scratch curve, and final return."),
        "",
    ]
    for algo in grid.algos:
        rows, areas = [], []
        budgets: set[int] = set()
        for env_id in grid.envs:
            area = {}
            for method in ("scratch", "dgac"):
                runs = grid.group(env_id, method, algo=algo)
                if not runs:
                    continue
                budgets.update(r.budget for r in runs)
                area[method] = f"{mean_curve(runs)[1].mean():.1f}"
                cells = []
                for level in (0.5, 0.8):
                    why, steps = _steps_at(grid, env_id, method, level, algo=algo)
                    cells.append(why or f"{steps:,}")
                rows.append(
                    [
                        env_id,
                        METHOD_LABELS[method],
                        format_mean_std([float(r.returns[0]) for r in runs]),
                        *cells,
                        format_mean_std([float(r.returns[-1]) for r in runs]),
                    ]
                )
            if area:
                areas.append([env_id, area.get("scratch", NOT_RUN), area.get("dgac", NOT_RUN)])
        header = ["task", "method", "initial return", "steps to 50 %", "steps to 80 %", "final return"]
        # Off-policy runs have a smaller budget than on-policy ones in the same grid (issue 4's
        # benchmark: 100,000 against 400,000 steps), so each algorithm says its own.
        budget_line = [f"Budget: {format_step_counts(budgets)} env steps per run.", ""] if budgets else []
        lines += [f"### {algo}", "", *budget_line, *markdown_table(header, rows or [[NOT_RUN] + [""] * 5])]
        if areas:
            lines += ["Curve mean (the mean learning curve's average over the budget, as in the Summary):", "",
                      *markdown_table(["task", "from scratch", "dgac"], areas)]
    return lines
