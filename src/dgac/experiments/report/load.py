"""The report's input: every bench result file under a directory, as :class:`Run` objects.

Everything comes from the result files written by :mod:`dgac.experiments.bench`
(nothing from run directories), read in sorted order.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dgac.algorithms import get_adapter
from dgac.errors import DgacError
from dgac.experiments.bench.grid import METHODS, PIPELINE_METHODS
from dgac.experiments.bench.results import RESULT_SCHEMA
from dgac.pretraining import ActorPretrainSettings, CriticPretrainSettings
from dgac.pretraining.settings import recorded_actor_settings


@dataclass(frozen=True, kw_only=True)
class Run:
    """One result file, as the report uses it.

    Attributes:
        env_id: Task.
        algo: Target algorithm.
        method: ``scratch``, ``bc`` or ``dgac``.
        seed: Seed.
        actor_epochs: K_pi, the actor phase's epochs (dgac and paper only).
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
        clone_members: The clones a pre-trained run fitted and joined, as it recorded
            them (a run recorded before several clones existed fitted one); ``None``
            where the run recorded no clone settings and for the other methods.
        clone_join: How those clones were joined (``clipped``, ``bounded``); ``None``
            where the run recorded no join.
        eval_wall_time_s: Training wall-clock time at each evaluation (pre-training
            not included), shape ``(len(timesteps),)``, float64; empty if not recorded.
        start_sem: Standard error of the first evaluation's mean return over its episodes
            (their sample std / sqrt(episodes)); ``None`` where not recorded or of one episode.
    """

    env_id: str
    algo: str
    method: str
    seed: int
    actor_epochs: int | None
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
    clone_members: int | None = None
    clone_join: str | None = None
    eval_wall_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float64))
    start_sem: float | None = None


_NAMED_SETTINGS = {"actor.epochs", "actor.learner", "critic.epochs"}
"""Pre-training settings the report names through their own ``Run`` fields."""


def _pretrain_changes(pretrain: dict[str, Any], algo: str) -> tuple[str, ...]:
    """The phase settings a dgac run of ``algo`` recorded with values other than dgac's defaults for it.

    Settings the run did not record (it predates them) are not changes.
    """
    changes = []
    family = get_adapter(algo).family
    recorded = {"actor": recorded_actor_settings(pretrain.get("actor") or {}, family), "critic": pretrain.get("critic")}
    actor_defaults = asdict(ActorPretrainSettings().for_family(family))
    for phase, defaults in (("actor", actor_defaults), ("critic", asdict(CriticPretrainSettings()))):
        for name, value in sorted((recorded[phase] or {}).items()):
            key = f"{phase}.{name}"
            if key not in _NAMED_SETTINGS and name in defaults and value != defaults[name]:
                changes.append(f"{key}={value}")
    return tuple(changes)


def _clone_members(config: dict[str, Any]) -> int | None:
    """The clones a pre-trained run joined; 1 for a run whose clone settings predate ``members``."""
    clone = config["pretrain"].get("clone")
    if not isinstance(clone, dict):
        return None
    members = clone.get("members")
    return 1 if members is None else int(members)


def _actor_epochs(config: dict[str, Any]) -> int | None:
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
                actor_epochs=_actor_epochs(config),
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
                pretrain_changes=_pretrain_changes(config["pretrain"], config["algo"]) if pipeline else (),
                pretrain_method=config["pretrain"].get("method") if pipeline else None,
                anchors=tuple(config["train"].get("anchors") or ()),
                clone_members=_clone_members(config) if pipeline else None,
                clone_join=(config["pretrain"].get("clone") or {}).get("join") if pipeline else None,
                eval_wall_time_s=eval_wall,
                start_sem=_start_sem(data["eval"]),
            )
        )
    return sorted(runs, key=_run_order)


def _start_sem(evaluations: dict[str, Any]) -> float | None:
    """The first evaluation's standard error; the file holds its episodes' population std (numpy's ddof 0)."""
    stds, episodes = evaluations.get("eval_std_return"), evaluations.get("eval_episodes")
    if not stds or not episodes or int(episodes[0]) < 2:
        return None
    return float(stds[0]) / float(np.sqrt(int(episodes[0]) - 1))


def _run_order(run: Run) -> tuple[str, str, int, int, int]:
    return (run.env_id, run.algo, METHODS.index(run.method), run.actor_epochs or 0, run.seed)


def of_seeds(runs: Sequence[Run], seeds: Sequence[int] | None, results_dir: str | os.PathLike[str]) -> list[Run]:
    """The runs of ``seeds`` (all of them for None); a one-line error if none of ``results_dir``'s runs has one."""
    if seeds is None:
        return list(runs)
    wanted = set(seeds)
    kept = [r for r in runs if r.seed in wanted]
    if not kept:
        have = ", ".join(map(str, sorted({r.seed for r in runs}))) or "none"
        raise DgacError(
            f"no result file in {results_dir} is of seeds {', '.join(map(str, sorted(wanted)))} "
            f"(its seeds: {have}); give --seeds from those"
        )
    return kept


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
