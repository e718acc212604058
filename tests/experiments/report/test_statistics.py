"""The report's statistics on known numbers: steps to a threshold, IQM (as rliable's), the seeded bootstrap."""

from __future__ import annotations

import numpy as np
import pytest

from dgac.experiments.report.statistics import iqm, steps_to_threshold, stratified_bootstrap_ci
from tests.experiments.report.conftest import STEPS


def test_steps_to_threshold_is_the_first_evaluation_at_or_above() -> None:
    assert steps_to_threshold(STEPS, [0, 10, 50, 100], 50) == 20
    assert steps_to_threshold(STEPS, [0, 10, 50, 100], 100) == 30
    assert steps_to_threshold(STEPS, [60, 10, 50, 100], 30) == 0
    assert steps_to_threshold(STEPS, [0, 10, 50, 100], 100.5) is None


def test_iqm_of_known_numbers() -> None:
    assert iqm(np.arange(1.0, 9.0)) == 4.5  # mean of 3, 4, 5, 6
    assert iqm(np.array([[1.0, 100.0], [2.0, 3.0]])) == 2.5


def test_iqm_matches_rliable() -> None:
    metrics = pytest.importorskip("rliable.metrics")
    scores = np.random.default_rng(3).normal(size=(7, 4))
    assert iqm(scores) == pytest.approx(float(metrics.aggregate_iqm(scores)))


def test_stratified_bootstrap_is_seeded_and_brackets_the_iqm() -> None:
    tasks = [np.array([0.1, 0.5, 0.9]), np.array([1.0, 2.0, 3.0, 4.0])]
    first = stratified_bootstrap_ci(tasks, reps=500, seed=1)
    assert first == stratified_bootstrap_ci(tasks, reps=500, seed=1)
    point, low, high = first
    assert point == iqm(np.concatenate(tasks)) and low <= point <= high and low < high
    assert stratified_bootstrap_ci([np.array([2.0, 2.0])], reps=50) == (2.0, 2.0, 2.0)
