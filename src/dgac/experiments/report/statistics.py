"""The report's statistics: steps to a threshold, mean curves over seeds, IQM and its bootstrap CI.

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

from collections.abc import Sequence

import numpy as np

from dgac.experiments.report.load import Run

BOOTSTRAP_REPS = 2000

BOOTSTRAP_SEED = 0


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
