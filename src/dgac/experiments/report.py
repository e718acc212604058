"""``dgac report``: benchmark result files -> ``REPORT.md`` and plots, deterministically.

Everything comes from the result files written by :mod:`dgac.experiments.bench`
(nothing from run directories), every table sits beside the paper's numbers
(:mod:`dgac.experiments.paper_results`), and a task or method without results is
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

Aggregate over tasks: the interquartile mean (IQM) with 95 % stratified-bootstrap
confidence intervals, as recommended by Agarwal et al. (2021, "Deep RL at the edge
of the statistical precipice") and implemented by their ``rliable`` library. We
compute them here with numpy and ``scipy.stats.trim_mean`` (the function rliable's
``aggregate_iqm`` calls) rather than through rliable itself: rliable 1.2 needs
``arch<8`` (whose 7.x breaks on pandas 3) and its stratified bootstrap draws from
numpy's *global* random state, ignoring its ``random_state`` argument, so it could
only be made reproducible by global seeding. The test suite checks our IQM against
rliable's where rliable is installed.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dgac import _io
from dgac.errors import DgacError
from dgac.experiments import paper_results as paper
from dgac.experiments.bench import METHODS, PIPELINE_METHODS, PRETRAINED, RESULT_SCHEMA
from dgac.pretraining import ActorPretrainSettings, CriticPretrainSettings
from dgac.pretraining.settings import PAPER_EPOCHS

TASKS: tuple[str, ...] = tuple(paper.PAPER_ENVS)
"""The paper's six tasks, always listed (as "not run yet" until they are)."""
METHOD_LABELS = {"scratch": "from scratch", "bc": "bc", "dgac": "dgac", "paper": "paper's method"}
SHORT_LABELS = {"scratch": "PPO", "bc": "bc", "dgac": "dgac", "paper": "paper"}
"""Method names in the summary's compact cells."""
ALWAYS_SHOWN = ("scratch", "bc", "dgac")
"""Methods every table has a column for, with or without runs (``paper`` only where a grid has its runs)."""
BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0
DEFAULT_K_PI = PAPER_EPOCHS
NOT_RUN = "not run yet"


@dataclass(frozen=True, kw_only=True)
class Run:
    """One result file, as the report uses it.

    Attributes:
        env_id: Task.
        algo: Target algorithm.
        method: ``scratch``, ``bc`` or ``dgac``.
        seed: Seed.
        k_pi: Actor pre-training epochs (dgac only).
        steps: The steps of its last evaluation within the budget (the budget, or a rollout past it).
        timesteps: Evaluation steps, up to the first at or past the budget.
        returns: Mean evaluation return at each of them.
        expert_return: Mean return of the demonstrations (bc and dgac only).
        wall_time_s: Training wall-clock time (with evaluations).
        steps_per_s: Env steps per second of wall-clock training time.
        pretrain_time_s: Pre-training wall-clock time (bc and dgac).
        success_rates: Fraction of evaluation episodes ending in success at each
            evaluation, for tasks that report ``is_success`` (the robot); else ``None``.
        train_end_steps: Env step at which each training episode ended, shape
            ``(n_episodes,)``, int64, up to the budget.
        train_returns: Return of each of those training episodes (the exploring,
            stochastic policy), shape ``(n_episodes,)``, float64.
        budget: The run's budget of env steps.
        preset: The target algorithm's preset as named in the run (``None``: the
            algorithm's default).
        critic_epochs: K_v of the dgac runs (0: the critic phase skipped); ``None``
            for the other methods.
        actor_learner: The actor learner a dgac run named (``None``: unset, the
            algorithm's default; ``bc``: behaviour cloning); ``None`` for the other methods.
        pretrain_changes: A dgac run's other actor- and critic-phase settings that
            differ from dgac's defaults, as ``"actor.sigma=0.5"``, sorted; empty for
            the other methods. K_pi, K_v and the learner are the fields above.
        pretrain_method: The pre-training method a pre-trained run recorded (``teach``,
            ``paper``); ``None`` for runs that recorded none and for the other methods.
        anchors: The fine-tuning anchors the run recorded; empty for none.
        eval_wall_time_s: Training wall-clock time at each evaluation (pre-training
            not included), shape ``(len(timesteps),)``, float64; empty if not recorded.
    """

    env_id: str
    algo: str
    method: str
    seed: int
    k_pi: int | None
    steps: int
    timesteps: np.ndarray
    returns: np.ndarray
    expert_return: float | None
    wall_time_s: float
    steps_per_s: float | None
    pretrain_time_s: float | None
    success_rates: np.ndarray | None = None
    train_end_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    train_returns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float64))
    budget: int = 0
    preset: str | None = None
    critic_epochs: int | None = None
    actor_learner: str | None = None
    pretrain_changes: tuple[str, ...] = ()
    pretrain_method: str | None = None
    anchors: tuple[str, ...] = ()
    eval_wall_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float64))


_NAMED_SETTINGS = {"actor.epochs", "actor.learner", "critic.epochs"}
"""Pre-training settings the report names through their own ``Run`` fields."""


def _pretrain_changes(pretrain: dict[str, Any]) -> tuple[str, ...]:
    """The phase settings a dgac run recorded with values other than dgac's defaults.

    Settings the run did not record (it predates them) are not changes.
    """
    changes = []
    for phase, defaults in (("actor", asdict(ActorPretrainSettings())), ("critic", asdict(CriticPretrainSettings()))):
        for name, value in sorted((pretrain.get(phase) or {}).items()):
            key = f"{phase}.{name}"
            if key not in _NAMED_SETTINGS and name in defaults and value != defaults[name]:
                changes.append(f"{key}={value}")
    return tuple(changes)


def _k_pi(config: dict[str, Any]) -> int | None:
    """A dgac run's recorded actor epochs; None for other methods and for epochs the run chose."""
    epochs = config["pretrain"]["actor"].get("epochs") if config["method"] in PIPELINE_METHODS else None
    return None if epochs is None else int(epochs)


def load_runs(results_dir: str | os.PathLike[str]) -> list[Run]:
    """Every bench result file under ``results_dir``, sorted by (env, algo, method, K_pi, seed)."""
    root = Path(results_dir)
    if not root.is_dir():
        raise DgacError(f"no result directory at {root}; run 'dgac bench' first")
    runs = []
    for path in sorted(root.rglob("*.json")):
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise DgacError(f"{path} is not valid JSON ({exc.msg})") from None
        if not isinstance(data, dict) or data.get("schema") != RESULT_SCHEMA:
            continue
        config = data["config"]
        timesteps = np.asarray(data["eval"]["timesteps"], dtype=np.int64)
        returns = np.asarray(data["eval"]["eval_mean_return"], dtype=np.float64)
        # A resumed run may end past its budget (the resumed learn() rounds up to
        # whole rollouts): cut every curve at its first evaluation at or past the
        # budget, so that all runs are compared over the same steps.
        budget = int(config["train"]["steps"])
        past = np.flatnonzero(timesteps >= budget)
        success = data["eval"].get("eval_success_rate")
        success = None if success is None else np.asarray(success, dtype=np.float64)
        eval_wall = np.asarray(data["eval"].get("wall_time_s", []), dtype=np.float64)
        if eval_wall.shape != timesteps.shape:
            eval_wall = np.zeros(0, dtype=np.float64)
        if past.size:
            timesteps, returns = timesteps[: past[0] + 1], returns[: past[0] + 1]
            success = None if success is None else success[: past[0] + 1]
            eval_wall = eval_wall[: past[0] + 1]
        episodes = data.get("train_episodes") or {}
        end_steps = np.asarray(episodes.get("end_step", []), dtype=np.int64)
        train_returns = np.asarray(episodes.get("return", []), dtype=np.float64)
        within = end_steps <= budget
        pipeline = config["method"] in PIPELINE_METHODS
        runs.append(
            Run(
                env_id=config["env_id"],
                algo=config["algo"],
                method=config["method"],
                seed=int(config["seed"]),
                # None: epochs chosen by the run (the clone learner's), not a K_pi.
                k_pi=_k_pi(config),
                steps=int(timesteps[-1]),
                timesteps=timesteps,
                returns=returns,
                expert_return=config.get("demos", {}).get("expert_mean_return"),
                wall_time_s=float(data["wall_time_s"]),
                steps_per_s=data.get("env_steps_per_s"),
                pretrain_time_s=data.get("pretrain_time_s"),
                success_rates=success,
                train_end_steps=end_steps[within],
                train_returns=train_returns[within],
                budget=budget,
                preset=config["train"].get("preset"),
                critic_epochs=int(config["pretrain"]["critic"]["epochs"]) if pipeline else None,
                actor_learner=config["pretrain"]["actor"].get("learner") if pipeline else None,
                pretrain_changes=_pretrain_changes(config["pretrain"]) if pipeline else (),
                pretrain_method=config["pretrain"].get("method") if pipeline else None,
                anchors=tuple(config["train"].get("anchors") or ()),
                eval_wall_time_s=eval_wall,
            )
        )
    return sorted(runs, key=_run_order)


# ------------------------------------------------------------------ metrics
def _run_order(run: Run) -> tuple[str, str, int, int, int]:
    return (run.env_id, run.algo, METHODS.index(run.method), run.k_pi or 0, run.seed)


def steps_to_threshold(timesteps: Sequence[int] | np.ndarray, curve: Sequence[float] | np.ndarray, threshold: float) -> int | None:
    """The first evaluation step at which ``curve`` reaches ``threshold``; ``None`` if it never does."""
    hits = np.flatnonzero(np.asarray(curve, dtype=np.float64) >= threshold)
    return int(np.asarray(timesteps)[hits[0]]) if hits.size else None


def mean_curve(runs: Sequence[Run]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(timesteps, mean, std)`` over seeds, on the evaluation steps every run has."""
    common = set(runs[0].timesteps.tolist())
    for run in runs[1:]:
        common &= set(run.timesteps.tolist())
    steps = np.array(sorted(common), dtype=np.int64)
    values = np.stack([r.returns[np.searchsorted(r.timesteps, steps)] for r in runs])
    std = values.std(axis=0, ddof=1) if len(runs) > 1 else np.full(len(steps), np.nan)
    return steps, values.mean(axis=0), std


def iqm(values: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50 % (rliable's ``aggregate_iqm``)."""
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(values, dtype=np.float64).ravel(), proportiontocut=0.25))


def stratified_bootstrap_ci(
    per_task: Sequence[np.ndarray], *, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED, level: float = 0.95
) -> tuple[float, float, float]:
    """IQM of all scores with a percentile confidence interval from a stratified bootstrap.

    Each replicate resamples the runs of every task with replacement (keeping each
    task's run count), as rliable's ``StratifiedBootstrap`` does.

    Args:
        per_task: One array of per-run scores for each task.
        reps: Bootstrap replicates.
        seed: Seed of the replicates' draws.
        level: Confidence level.

    Returns:
        ``(iqm, low, high)``.
    """
    from scipy.stats import trim_mean

    rng = np.random.default_rng(seed)
    arrays = [np.asarray(a, dtype=np.float64) for a in per_task]
    point = iqm(np.concatenate(arrays))
    # All replicates at once: row i is replicate i's resampled runs of every task.
    resampled = np.concatenate([a[rng.integers(len(a), size=(reps, len(a)))] for a in arrays], axis=1)
    samples = trim_mean(resampled, proportiontocut=0.25, axis=1)
    alpha = (1.0 - level) / 2.0
    low, high = np.quantile(samples, [alpha, 1.0 - alpha])
    return point, float(low), float(high)


# ------------------------------------------------------------------ formatting
def _num(value: float | None, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}f}"


def _mean_std(values: Sequence[float], digits: int = 1) -> str:
    if not values:
        return NOT_RUN
    arr = np.asarray(values, dtype=np.float64)
    std = f"{arr.std(ddof=1):.{digits}f}" if len(arr) > 1 else "n/a"
    return f"{arr.mean():.{digits}f} ± {std} (n={len(arr)})"


def _paper_pair(pair: tuple[float, float] | None) -> str:
    return "—" if pair is None else f"{pair[0]:g} ± {pair[1]:g}"


def _table(header: Sequence[str], rows: Iterable[Sequence[str]], align: Sequence[str] | None = None) -> list[str]:
    align = align or ["---"] + ["---:"] * (len(header) - 1)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines + [""]


# ------------------------------------------------------------------ the report
class _Grid:
    """The runs of one grid, grouped."""

    def __init__(self, runs: list[Run]) -> None:
        self.runs = runs
        present = sorted({r.env_id for r in runs} - set(TASKS))
        self.envs = [*TASKS, *present]
        self.algos = sorted({r.algo for r in runs}, key=lambda a: (a != "ppo", a))
        present = {r.method for r in runs}
        self.methods = tuple(m for m in METHODS if m in ALWAYS_SHOWN or m in present)

    def group(self, env_id: str, method: str, *, algo: str = "ppo", k_pi: int | None = None) -> list[Run]:
        runs = [r for r in self.runs if r.env_id == env_id and r.algo == algo and r.method == method]
        if method in PIPELINE_METHODS:
            k = k_pi if k_pi is not None else self.main_k_pi(env_id, algo, method)
            runs = [r for r in runs if r.k_pi == k]
        return runs

    def main_k_pi(self, env_id: str, algo: str, method: str = "dgac") -> int | None:
        """The variant of Tables 1-3 of a pre-trained method: the K_pi with most runs, ties to the default, then the smaller."""
        counts: dict[int, int] = {}
        for r in self.runs:
            if r.env_id == env_id and r.algo == algo and r.method == method and r.k_pi is not None:
                counts[r.k_pi] = counts.get(r.k_pi, 0) + 1
        if not counts:
            return None
        return min(counts, key=lambda k: (-counts[k], k != DEFAULT_K_PI, k))

    def ppo_max(self, env_id: str, algo: str = "ppo") -> float | None:
        scratch = self.group(env_id, "scratch", algo=algo)
        return float(mean_curve(scratch)[1].max()) if scratch else None

    def expert_return(self, env_id: str) -> float | None:
        values = sorted({r.expert_return for r in self.runs if r.env_id == env_id and r.expert_return is not None})
        return values[-1] if values else None


def _steps_at(grid: _Grid, env_id: str, method: str, level: float, *, algo: str = "ppo") -> tuple[str, int | None]:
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


def _summary(grid: _Grid) -> list[str]:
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
    return [*lines, *_table(header, rows)]


def _seconds_to(runs: Sequence[Run], steps: int) -> float | None:
    """Mean over runs of the wall-clock seconds, pre-training included, until the evaluation at ``steps``."""
    times = []
    for run in runs:
        at = np.flatnonzero(run.timesteps == steps)
        if not at.size or not run.eval_wall_time_s.size:
            return None
        times.append(float(run.eval_wall_time_s[at[0]]) + (run.pretrain_time_s or 0.0))
    return float(np.mean(times))


def _keep_and_improve(grid: _Grid) -> list[str]:
    """Per task and method: does fine-tuning keep what was taught, pass the demonstrator, and at what wall-clock cost."""
    intro = (
        "Per task (PPO as the target algorithm), over each method's mean curve: its value at step 0 (before any "
        "target-env step), its lowest value after step 0 as a share of that (no forgetting: >= 0.9), the final "
        "return as a share of the demonstrator's mean over its recorded episodes, the curve mean, and the "
        "wall-clock seconds (pre-training included) until the mean curve first reaches 80 % of the maximum of "
        "PPO-from-scratch's, with their ratio to PPO from scratch's."
    )
    rows = []
    for env_id in grid.envs:
        scratch = grid.group(env_id, "scratch")
        why, scratch_steps = _steps_at(grid, env_id, "scratch", 0.8)
        scratch_time = _seconds_to(scratch, scratch_steps) if scratch_steps is not None else None
        for method in grid.methods:
            runs = grid.group(env_id, method)
            if not runs:
                continue
            steps, curve, _ = mean_curve(runs)
            start = float(curve[0]) if steps[0] == 0 else None
            lowest = (float(curve[1:].min()) / start) if start and start > 0 and len(curve) > 1 else None
            expert = runs[0].expert_return if runs[0].expert_return is not None else grid.expert_return(env_id)
            final = float(np.mean([r.returns[-1] for r in runs]))
            why, reached = _steps_at(grid, env_id, method, 0.8)
            seconds = _seconds_to(runs, reached) if reached is not None else None
            ratio = seconds / scratch_time if seconds is not None and scratch_time else None
            rows.append([
                env_id, METHOD_LABELS[method], str(len(runs)), _num(start), _num(lowest, 2),
                _num(final / expert if expert else None, 2), f"{curve.mean():.1f}",
                why or _num(seconds, 0), why or _num(ratio, 2),
            ])  # fmt: skip
    header = ["task", "method", "runs", "start", "lowest / start", "final / demonstrator", "curve mean",
              "seconds to 80 %", "ratio to scratch"]  # fmt: skip
    align = ["---", "---", *["---:"] * 7]
    return ["## Keep and improve", "", intro, "", *_table(header, rows or [["—"] * len(header)], align)]


def _table1(grid: _Grid) -> list[str]:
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
            rows.append([env_id, f"{int(level * 100)} %", ppo_cell, *cells, _num(ref.get(level), 2) if ref else "—"])
    ratios = [f"{SHORT_LABELS[m]} / PPO" for m in compared]
    lines += _table(["task", "level", "PPO's steps", *ratios, "paper (Ours / PPO)"], rows)
    return lines


def _returns_table(grid: _Grid, *, final: bool) -> list[str]:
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
            cells.append(_mean_std([float(r.returns[-1] if final else r.returns[0]) for r in runs]))
        rows.append([env_id, *cells, _paper_pair(ref.get("ppo")), _paper_pair(ref.get("dgac"))])
    names = {"scratch": "PPO from scratch", "bc": "bc", "dgac": "dgac", "paper": "paper's method"}
    header = ["task", *(names[m] for m in grid.methods), "paper: PPO", "paper: Ours"]
    return [f"## Table {number}: {title} (mean ± std over seeds)", "", intro, "", *_table(header, rows)]


TRAIN_WINDOW = 0.1
"""Fraction of the budget at each end over which the exploration table averages training episodes."""


def _window_mean(run: Run, *, last: bool) -> float | None:
    """Mean return of the training episodes ending in the first (or last) ``TRAIN_WINDOW`` of the run's budget."""
    edge = TRAIN_WINDOW * run.budget
    chosen = run.train_end_steps >= run.budget - edge if last else run.train_end_steps <= edge
    return float(run.train_returns[chosen].mean()) if chosen.any() else None


def _exploration_table(grid: _Grid) -> list[str]:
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
                    _mean_std(first) if first else "no episode",
                    _mean_std(last) if last else "no episode",
                    _mean_std([float(r.returns[0]) for r in runs]),
                    _mean_std([float(r.returns[-1]) for r in runs]),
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
    return ["## Exploring policy vs deterministic evaluation", "", intro, "", *_table(header, body)]


def _mean_pretrain_time(runs: Sequence[Run]) -> str:
    times = [r.pretrain_time_s for r in runs if r.pretrain_time_s is not None]
    return _num(float(np.mean(times)), 0) if times else "n/a"


def _table4(grid: _Grid) -> list[str]:
    env_id = "Ant-v5"
    present = {r.k_pi for r in grid.runs if r.env_id == env_id and r.method == "dgac" and r.algo == "ppo"}
    epochs = sorted(set(paper.TABLE4_ANT_EPOCHS) | {k for k in present if k is not None})
    rows = []
    for k in epochs:
        runs = grid.group(env_id, "dgac", k_pi=k)
        ref = paper.TABLE4_ANT_EPOCHS.get(k, {})
        rows.append(
            [
                str(k),
                _mean_std([float(r.returns[0]) for r in runs]),
                _paper_pair(ref.get("early")),
                _mean_std([float(r.returns.mean()) for r in runs]),
                _mean_std([float(r.returns[-1]) for r in runs]),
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
        *_table(header, rows),
    ]


def _normalised(grid: _Grid, env_id: str, value: float) -> float | None:
    """0 = PPO's untrained policy (its mean initial return), 1 = the expert's mean demo return."""
    scratch = grid.group(env_id, "scratch")
    expert = grid.expert_return(env_id)
    if not scratch or expert is None:
        return None
    base = float(np.mean([r.returns[0] for r in scratch]))
    return (value - base) / (expert - base) if expert != base else None


def aggregate_scores(grid: _Grid) -> tuple[list[str], dict[str, dict[str, list[np.ndarray]]]]:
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


def _aggregate(grid: _Grid) -> list[str]:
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
    lines += _table(["metric", "method", "IQM", "95 % CI"], rows, ["---", "---", "---:", "---:"])
    return lines


def _timing(grid: _Grid) -> list[str]:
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
                        _num(float(np.mean([r.wall_time_s for r in runs])), 0),
                        _num(float(np.mean(rates)) if rates else None, 0),
                        _mean_pretrain_time(runs),
                    ]
                )
    header = ["task", "algo", "method", "runs", "budget", "train time (s)", "env steps/s", "pre-training (s)"]
    intro = (
        "Means over runs (all K_pi for dgac). Training time is wall-clock and includes the evaluations; "
        "env steps/s is the env steps over it (`--cpus-per-run` threads per run, one by default)."
    )
    align = ["---", "---", "---", *["---:"] * 5]
    return ["## Runs and wall-clock time", "", intro, "", *_table(header, rows or [["—"] * len(header)], align)]


def _step_counts(steps: Iterable[int]) -> str:
    """``100,000, 400,000``: distinct step counts, ascending, with thousands separators."""
    return ", ".join(f"{b:,}" for b in sorted(set(steps)))


def _per_algo(grid: _Grid) -> list[str]:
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
                        _mean_std([float(r.returns[0]) for r in runs]),
                        *cells,
                        _mean_std([float(r.returns[-1]) for r in runs]),
                    ]
                )
            if area:
                areas.append([env_id, area.get("scratch", NOT_RUN), area.get("dgac", NOT_RUN)])
        header = ["task", "method", "initial return", "steps to 50 %", "steps to 80 %", "final return"]
        # Off-policy runs have a smaller budget than on-policy ones in the same grid (issue 4's
        # benchmark: 100,000 against 400,000 steps), so each algorithm says its own.
        budget_line = [f"Budget: {_step_counts(budgets)} env steps per run.", ""] if budgets else []
        lines += [f"### {algo}", "", *budget_line, *_table(header, rows or [[NOT_RUN] + [""] * 5])]
        if areas:
            lines += ["Curve mean (the mean learning curve's average over the budget, as in the Summary):", "",
                      *_table(["task", "from scratch", "dgac"], areas)]
    return lines


def _plot_curves(grid: _Grid, path: Path) -> bool:
    """Figures 3-4: a learning curve per task, every method, mean and ±1 std band over seeds."""
    envs = [e for e in grid.envs if any(r.env_id == e and r.algo == "ppo" for r in grid.runs)]
    if not envs:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"scratch": "tab:gray", "bc": "tab:orange", "dgac": "tab:blue", "paper": "tab:green"}
    ncols = min(3, len(envs))
    nrows = math.ceil(len(envs) / ncols)
    with matplotlib.rc_context({"svg.hashsalt": "dgac", "font.size": 9}):
        fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.2 * nrows), squeeze=False)
        for ax, env_id in zip(axes.flat, envs, strict=False):
            for method in METHODS:
                runs = grid.group(env_id, method)
                if not runs:
                    continue
                steps, mean, std = mean_curve(runs)
                label = f"{METHOD_LABELS[method]} (n={len(runs)})"
                ax.plot(steps, mean, color=colors[method], label=label, linewidth=1.5)
                if len(runs) > 1:
                    ax.fill_between(steps, mean - std, mean + std, color=colors[method], alpha=0.2, linewidth=0)
            ax.set_title(env_id)
            ax.set_xlabel("env steps")
            ax.set_ylabel("evaluation return")
            ax.grid(alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        for ax in list(axes.flat)[len(envs) :]:
            ax.axis("off")
        fig.tight_layout()
        with _io.atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, format="png", dpi=100, metadata={"Software": None})
        plt.close(fig)
    return True


# -------------------------------------------------------------------- robot
ROBOT_ANIMATION = "docs/robot.gif"
"""The rendered reaching episode the Robot section shows (made by ``dgac robot render``)."""


def _plot_robot(runs: list[Run], path: Path) -> None:
    """Fig. 6: the robot's learning curves per task, mean and ±1 std band over seeds, teacher's return dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = sorted({r.env_id for r in runs})
    colors = {"scratch": "tab:gray", "bc": "tab:orange", "dgac": "tab:blue", "paper": "tab:green"}
    with matplotlib.rc_context({"svg.hashsalt": "dgac", "font.size": 9}):
        fig, axes = plt.subplots(1, len(envs), figsize=(5 * len(envs), 3.4), squeeze=False)
        for ax, env_id in zip(axes.flat, envs, strict=True):
            for method in METHODS:
                group = [r for r in runs if r.env_id == env_id and r.method == method]
                if not group:
                    continue
                steps, mean, std = mean_curve(group)
                ax.plot(steps, mean, color=colors[method], label=f"{METHOD_LABELS[method]} (n={len(group)})")
                if len(group) > 1:
                    ax.fill_between(steps, mean - std, mean + std, color=colors[method], alpha=0.2, linewidth=0)
            teacher = [r.expert_return for r in runs if r.env_id == env_id and r.expert_return is not None]
            if teacher:
                ax.axhline(teacher[0], color="black", linestyle="--", linewidth=1, label="teacher's demonstrations")
            ax.set_title(env_id)
            ax.set_xlabel("env steps")
            ax.set_ylabel("evaluation return (minus distance, summed)")
            ax.grid(alpha=0.3)
            ax.legend(loc="lower right", fontsize=8)
        fig.tight_layout()
        with _io.atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, format="png", dpi=100, metadata={"Software": None})
        plt.close(fig)


def _robot_section(results_dir: Path, out_path: Path, figures: Path) -> tuple[list[str], list[Path]]:
    """Section "Robot" (the paper's section 4.2, Fig. 6): PPO from scratch vs dgac on the reaching tasks."""
    runs = load_runs(results_dir)

    def rel(path: str | os.PathLike[str]) -> str:
        return Path(os.path.relpath(Path(path).absolute(), out_path.absolute().parent)).as_posix()

    lines = [
        "## Robot",
        "",
        (f"The 53-joint humanoid reaching for a fruit (`dgac/InMoovReach-v0`, and `dgac/InMoovReachMoving-v0` "
         f"whose fruit moves), from the {len(runs)} result files in [{rel(results_dir)}]({rel(results_dir)}). "
         "Return = sum over the 200-step episode of minus the fingertip-to-fruit distance (m); success = the "
         "fingertip within 3 cm of the fruit at the episode's last step. dgac pre-trains on the scripted IK "
         "teacher's 20 demonstrations (`data/demos/dgac/<task>/`)."),
        "",
    ]
    if not runs:
        return [*lines, f"{NOT_RUN}.", ""], []
    budgets = sorted({r.steps for r in runs})
    episodes = sorted({r.seed for r in runs})
    lines += [f"Budget: {_step_counts(budgets)} env steps per run; seeds: {', '.join(map(str, episodes))}.", ""]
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
                    _mean_std([float(r.returns[0]) for r in group]),
                    _mean_std([float(s[0]) for s in success], 2) if success else "n/a",
                    _mean_std([float(r.returns[-1]) for r in group]),
                    _mean_std([float(s[-1]) for s in success], 2) if success else "n/a",
                    _num(teacher),
                ]
            )
    lines += _table(
        ["task", "method", "seeds", "initial return", "initial success", "final return", "final success",
         "teacher's return"],
        rows,
        ["---", "---", *["---:"] * 6],
    )
    path = figures / "robot_learning_curves.png"
    _plot_robot(runs, path)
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


def with_baseline(runs: Sequence[Run], baseline: Sequence[Run]) -> list[Run]:
    """``runs`` and, for each (task, algorithm) they cover, the ``baseline`` runs of the methods they lack there.

    A grid of dgac variants (another actor learner, other E_pi settings) then reads
    against the main grid's PPO from scratch and bc without running them again.
    Tasks the grid has no runs of take nothing from the baseline, so no baseline
    dgac run stands in for a variant the grid has not run.
    """
    have = {(r.env_id, r.algo, r.method) for r in runs}
    covered = {(r.env_id, r.algo) for r in runs}
    extra = [r for r in baseline if (r.env_id, r.algo) in covered and (r.env_id, r.algo, r.method) not in have]
    return sorted([*runs, *extra], key=_run_order)


def build_report(
    results_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    figures_dir: str | os.PathLike[str],
    *,
    robot_results: str | os.PathLike[str] | None = None,
    baseline_results: str | os.PathLike[str] | None = None,
) -> tuple[str, list[Path]]:
    """The report's markdown and the plots it links (the plots are written; the markdown is returned).

    Args:
        results_dir: The MuJoCo grid's result files.
        out: The markdown file the report is for (links are relative to it).
        figures_dir: Where the plots go.
        robot_results: The robot grid's result files, for the section "Robot"; none if ``None``.
        baseline_results: Another grid's result files, to compare a grid of variants
            with: see :func:`with_baseline`. None: the grid's own runs only.
    """
    runs = load_runs(results_dir)
    own = len(runs)
    if baseline_results is not None:
        runs = with_baseline(runs, load_runs(baseline_results))
    if robot_results is not None:
        load_runs(robot_results)  # a bad directory is an error before any plot is written
    out_path = Path(out)
    figures = Path(figures_dir)
    grid = _Grid(runs)
    rel_results = Path(os.path.relpath(Path(results_dir).absolute(), out_path.absolute().parent)).as_posix()
    budgets = sorted({r.steps for r in runs})
    seeds = sorted({r.seed for r in runs})
    lines = [
        "# dgac benchmark report",
        "",
        (f"Generated by `dgac report` from the {own} result files in [{rel_results}]({rel_results}) "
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
    lines += [
        (f"Budget: {_step_counts(budgets) or NOT_RUN} env steps per run; seeds: "
        f"{', '.join(map(str, seeds)) or NOT_RUN}. Methods, with the same PPO preset and seeds: PPO from "
        "scratch; bc (actor behaviour-cloned on the demonstrations, value net at its initialisation); dgac "
        "(E_pi + E_v pre-training, Algorithm 1). The paper's numbers are for the -v2 tasks, 10 seeds "
        "(Table 4: 5), PPO trained for far longer; they are context, not the same experiment."),
        "",
        *_settings_lines(runs),
    ]
    lines += _summary(grid)
    if _records_methods(runs):
        lines += _keep_and_improve(grid)
    written: list[Path] = []
    curves = figures / "learning_curves.png"
    if _plot_curves(grid, curves):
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
    lines += _table1(grid)
    lines += _returns_table(grid, final=False)
    lines += _returns_table(grid, final=True)
    lines += _exploration_table(grid)
    lines += _table4(grid)
    lines += _aggregate(grid)
    lines += _per_algo(grid)
    lines += _timing(grid)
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
            pretraining = sorted({r.pretrain_method or "paper" for r in group})
            parts.append("pre-training " + ", ".join(f"`--method {m}`" for m in pretraining))
        elif method == "bc":
            parts.append("behaviour cloning (`bc`)")
        else:
            parts.append("no pre-training")
        anchors = sorted({" + ".join(r.anchors) if r.anchors else "none" for r in group})
        parts.append("fine-tuning anchors " + ", ".join("none" if a == "none" else f"`{a}`" for a in anchors))
        lines.append(f"- {METHOD_LABELS[method]}: " + "; ".join(parts) + f" ({len(group)} runs).")
    return [*lines, ""]


def write_report(
    results_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    figures_dir: str | os.PathLike[str],
    *,
    robot_results: str | os.PathLike[str] | None = None,
    baseline_results: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Write ``out`` (markdown) and its plots from the result files alone; return the paths written."""
    text, written = build_report(
        results_dir, out, figures_dir, robot_results=robot_results, baseline_results=baseline_results
    )
    _io.write_text(out, text)
    return [Path(out), *written]
