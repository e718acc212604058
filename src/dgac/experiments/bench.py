"""The benchmark grid: envs x methods x algorithms x seeds, run as Ray tasks, resumable.

Each run is one Ray task (``num_cpus`` = ``cpus_per_run``) calling the same library
functions as ``dgac train`` and ``dgac teach`` (:func:`~dgac.experiments.training.train`,
:func:`~dgac.experiments.teach.pretrain_model`); Ray does all the scheduling. Locally
Ray starts on this machine with ``cpus`` CPUs (one run per core by default),
listening on 127.0.0.1 only and gone with the driver
(:mod:`~dgac.experiments.ray_local`); with ``address`` the tasks go to an existing
cluster, whose nodes must have dgac installed and see the same paths.

Files:

- ``<runs_dir>/<env>/<run>/``: the run directory (init.zip, checkpoints, model,
  TensorBoard logs, progress.csv, monitor files), not committed;
- ``<results_dir>/<env>/<run>.json``: the raw result, written atomically once the
  run is complete, and committed. A run is finished iff that file exists and holds
  the same config; finished runs are skipped, and a file with another config is an
  error rather than silently replaced (nothing recorded is ever lost).

A killed run goes on from its last checkpoint (``train``'s resume, which continues
exactly as the uninterrupted run and cuts its monitor file back to the
checkpoint), so a result does not depend on how often its run was interrupted.

Methods (identical preset and seeds): ``scratch`` (the algorithm from scratch; the
issue calls it ``ppo``, accepted as an alias), ``bc`` (actor behaviour-cloned, value
net at its initialisation, :mod:`dgac.pretraining.bc`) and ``dgac`` (E_pi + E_v
pre-training, Algorithm 1).
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import platform
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from dgac import _io
from dgac.algorithms import get_preset
from dgac.data.minari_io import dataset_digest
from dgac.errors import DgacError
from dgac.experiments.training import TrainSettings, read_progress, train
from dgac.finetuning import needs_demos
from dgac.pretraining import PretrainSettings, actor_learner_hyperparams
from dgac.pretraining.bc import BCSettings
from dgac.pretraining.settings import PAPER_EPOCHS

RESULT_SCHEMA = "dgac-bench-run/1"
"""The ``schema`` of a result file; the report reads only files that carry it."""
METHODS = ("scratch", "bc", "dgac", "paper")
"""Benchmark methods, in report order."""
PIPELINE_METHODS = ("dgac", "paper")
"""Methods pre-trained by ``dgac pretrain``: ``dgac`` with the grid's pre-training settings, ``paper`` with the
paper's method (Algorithm 1) whatever they say."""
METHOD_ALIASES = {"ppo": "scratch"}
"""Other names accepted for a method (the issue's ``ppo`` is PPO from scratch)."""
PRETRAINED = ("bc", "dgac", "paper")
"""Methods that need demonstrations."""


def canonical_method(name: str) -> str:
    """``name`` or the method it is an alias of; a one-line error if unknown."""
    method = METHOD_ALIASES.get(name, name)
    if method not in METHODS:
        choices = ", ".join([*METHODS, *METHOD_ALIASES])
        raise DgacError(f"unknown method {name!r}; choose from {choices}")
    return method


@dataclass(frozen=True, kw_only=True)
class BenchSettings:
    """A benchmark grid."""

    envs: tuple[str, ...] = ("Ant-v5", "HalfCheetah-v5", "Hopper-v5", "Humanoid-v5", "Swimmer-v5", "Walker2d-v5")
    """Gymnasium ids of the tasks (the paper's six MuJoCo tasks, section 4.1)."""
    methods: tuple[str, ...] = ("scratch", "bc", "dgac")
    """Methods: scratch (alias ppo), bc, dgac, paper (the paper's method)."""
    algos: tuple[str, ...] = ("ppo",)
    """Target algorithms (each is part of the run key)."""
    seeds: tuple[int, ...] = (0, 1, 2)
    """Seeds; every method runs every seed."""
    steps: int = 400_000
    """Target-environment steps per run (Fig. 4 zooms on the first 0.4M)."""
    eval_every: int = 10_000
    """Evaluate deterministically on a separate env every this many steps."""
    eval_episodes: int = 5
    """Episodes per evaluation."""
    preset: str | None = None
    """Hyperparameter preset of every run; None: each algorithm's default (``paper``, Table A.1, for ppo, a2c, trpo)."""
    actor_epochs: tuple[int, ...] | None = None
    """K_pi values of the dgac runs (the Table 4 ablation: 20 50 100 200 500); none: pretrain.actor.epochs."""
    demos_root: str = "data/demos"
    """Demonstrations of ENV are read from DEMOS_ROOT/ENV/dataset."""
    pretrain: PretrainSettings = field(default_factory=PretrainSettings)
    """Pre-training of the dgac runs (algorithm, preset and seed come from the run).

    ``--pretrain-actor-learner bc`` makes them dgac with a behaviour-cloned actor
    (not the paper's method; ``ActorPretrainSettings.learner``), tuned by ``--pretrain-bc-*``."""
    bc: BCSettings = field(default_factory=BCSettings)
    """Behaviour cloning of the bc runs."""
    anchors: tuple[str, ...] | None = None
    """Anchors of the dgac runs' fine-tuning (``TrainSettings.anchors``); None: the default for a taught start."""

    def __post_init__(self) -> None:
        for name in ("envs", "methods", "algos", "seeds"):
            if not getattr(self, name):
                raise DgacError(f"{name} must not be empty")
        for method in self.methods:
            canonical_method(method)
        if self.actor_epochs is not None and any(e <= 0 for e in self.actor_epochs):
            raise DgacError(f"actor_epochs must be positive, got {self.actor_epochs}")
        # Validates steps, eval_every, eval_episodes, preset and every algo.
        for algo in self.algos:
            TrainSettings(env_id=self.envs[0], steps=self.steps, algo=algo, preset=self.preset,
                          eval_every=self.eval_every, eval_episodes=self.eval_episodes)
            if "scratch" in map(canonical_method, self.methods) and get_preset(self.preset, algo).needs_start():
                raise DgacError(
                    f"preset {self.preset!r} anchors the actor to a pre-trained start, which scratch runs lack; "
                    "run --methods bc dgac and compare with another grid's scratch runs (dgac report --baseline-results)"
                )


@dataclass(frozen=True, kw_only=True)
class RunSpec:
    """One run of the grid, everything a Ray task needs (absolute paths).

    Attributes:
        name: ``<algo>-<method>[-ep<K_pi>|-bc]-seed<seed>``, unique within an env (``-bc``: dgac
            with the behaviour-cloning actor learner, to which K_pi does not apply).
        method: ``scratch``, ``bc`` or ``dgac``.
        train: The training settings (env, algo, seed, steps, evaluations).
        pretrain: Pre-training settings (dgac only).
        bc: Behaviour-cloning settings (bc only).
        demos: The dataset directory (bc and dgac only).
        run_dir: Where the run's working files go.
        result_path: The committed result file.
        config: What defines the run, as stored in the result file.
        allow_env_mismatch: Pre-train on demonstrations recorded in another env
            whose spaces match (not part of the config: the dataset's digest is).
    """

    name: str
    method: str
    train: TrainSettings
    pretrain: PretrainSettings | None
    bc: BCSettings | None
    demos: str | None
    run_dir: str
    result_path: str
    config: dict[str, Any]
    allow_env_mismatch: bool = False


def demos_path(demos_root: str | os.PathLike[str], env_id: str) -> Path:
    """Where the bench looks for ``env_id``'s demonstrations."""
    return Path(demos_root) / env_id / "dataset"


def _missing_demos(path: Path, env_id: str) -> DgacError:
    package = path.parent
    return DgacError(
        f"no demonstrations for {env_id} at {path}; make them with "
        f"'dgac expert --env {env_id} --algo sac --out data/experts/{env_id} && "
        f"dgac package --expert-dir data/experts/{env_id} --env {env_id} --out {package}'"
    )


def _demos_info(
    path: Path, env_id: str, cache: dict[str, dict[str, Any]], *, allow_env_mismatch: bool
) -> dict[str, Any]:
    """Config entry of a dataset: its path, digest, size and the expert's mean return.

    Checked against ``env_id`` (its id, spaces and bounds) here, before anything runs.
    """
    key = os.fspath(path)
    if key not in cache:
        if not (path / "data").is_dir():
            raise _missing_demos(path, env_id)
        from dgac.experiments.teach import load_for_env

        demos = load_for_env(path, env_id, allow_env_mismatch=allow_env_mismatch)
        cache[key] = {
            "path": key,
            "sha256": dataset_digest(path),
            "episodes": demos.num_episodes,
            "transitions": demos.num_transitions,
            # Stored so the report can normalise returns from the result files alone.
            "expert_mean_return": round(float(demos.episode_returns().mean()), 6),
        }
    return cache[key]


def plan(
    settings: BenchSettings,
    *,
    results_dir: str | os.PathLike[str],
    runs_dir: str | os.PathLike[str],
    allow_env_mismatch: bool = False,
) -> list[RunSpec]:
    """Every run of the grid, in a fixed order (env, algo, method, K_pi, seed), duplicates removed.

    Raises a one-line error for a missing dataset, or one recorded in another env
    (unless ``allow_env_mismatch``), before anything runs.
    """
    results = Path(results_dir).absolute()
    runs = Path(runs_dir).absolute()
    cache: dict[str, dict[str, Any]] = {}
    specs: dict[str, RunSpec] = {}
    methods = list(dict.fromkeys(canonical_method(m) for m in settings.methods))
    epochs = settings.actor_epochs or (settings.pretrain.actor.epochs,)
    paper_epochs = settings.actor_epochs or (settings.pretrain.actor.epochs or PAPER_EPOCHS,)
    for env_id in dict.fromkeys(settings.envs):
        for algo in dict.fromkeys(settings.algos):
            for method in methods:
                for k_pi in dict.fromkeys(epochs if method == "dgac" else paper_epochs if method == "paper" else (None,)):
                    for seed in dict.fromkeys(settings.seeds):
                        spec = _spec(settings, env_id, algo, method, k_pi, seed, results, runs, cache,
                                     allow_env_mismatch=allow_env_mismatch)
                        specs.setdefault(spec.result_path, spec)
    return list(specs.values())


def _spec(
    settings: BenchSettings,
    env_id: str,
    algo: str,
    method: str,
    k_pi: int | None,
    seed: int,
    results: Path,
    runs: Path,
    cache: dict[str, dict[str, Any]],
    *,
    allow_env_mismatch: bool,
) -> RunSpec:
    ts = TrainSettings(
        env_id=env_id,
        steps=settings.steps,
        seed=seed,
        algo=algo,
        preset=settings.preset,
        eval_every=settings.eval_every,
        eval_episodes=settings.eval_episodes,
        # The baselines fine-tune as they are defined: bc then the algorithm, the paper's Algorithm 1.
        anchors=settings.anchors if method == "dgac" else (),
    ).with_anchors_for(taught=method in PRETRAINED)
    clones = method == "dgac" and settings.pretrain.actor.learner == "bc"
    # K_pi does not apply to a behaviour-cloned actor, so such runs are named by their learner;
    # the clone learner's unset epochs are chosen in the run, so those runs name none.
    variant = "-bc" if clones else (f"-ep{k_pi}" if k_pi is not None else "")
    if method == "paper":
        variant = f"-ep{k_pi}"
    name = f"{algo}-{method}{variant}-seed{seed}"
    config: dict[str, Any] = {"env_id": env_id, "method": method, "algo": algo, "seed": seed, "train": asdict(ts)}
    # The preset's values, not only its name: a preset whose values change (as
    # ``paper`` did when it gained the reference PPO's value passes) makes new runs.
    config["hyperparams"] = asdict(get_preset(ts.preset, algo))
    pretrain = bc = demos = None
    if method in PRETRAINED:
        path = demos_path(settings.demos_root, env_id)
        config["demos"] = _demos_info(path, env_id, cache, allow_env_mismatch=allow_env_mismatch)
        demos = os.fspath(path.absolute())
    if method == "dgac":
        pretrain = replace(
            settings.pretrain,
            algo=algo,
            preset=settings.preset,
            seed=seed,
            actor=replace(settings.pretrain.actor, epochs=k_pi),
            # Recorded with their values, so that a change of BCSettings' defaults makes new runs.
            bc=(settings.pretrain.bc or BCSettings()) if clones else settings.pretrain.bc,
        )
        config["pretrain"] = asdict(pretrain)
        config["actor_learner_hyperparams"] = asdict(actor_learner_hyperparams(pretrain))
    if method == "paper":
        # Algorithm 1 as the paper has it: only the phases' shared settings (E_pi, E_v) come from the grid.
        pretrain = PretrainSettings(
            method="paper",
            algo=algo,
            preset=settings.preset,
            seed=seed,
            actor=replace(settings.pretrain.actor, learner=None, epochs=k_pi),
            critic=settings.pretrain.critic,
        )
        config["pretrain"] = asdict(pretrain)
        config["actor_learner_hyperparams"] = asdict(actor_learner_hyperparams(pretrain))
    if method == "bc":
        bc = settings.bc
        config["bc"] = asdict(bc)
    return RunSpec(
        name=name,
        method=method,
        train=ts,
        pretrain=pretrain,
        bc=bc,
        demos=demos,
        run_dir=os.fspath(runs / env_id / name),
        result_path=os.fspath(results / env_id / f"{name}.json"),
        # A JSON round trip, so that it compares equal to what a result file holds.
        config=json.loads(json.dumps(config)),
        allow_env_mismatch=allow_env_mismatch,
    )


def read_result(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """A result file's content, or ``None`` if there is none yet."""
    p = Path(path)
    if not p.exists():
        return None
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise DgacError(f"{p} is not valid JSON ({exc.msg}); delete it to run that run again") from None
    if not isinstance(data, dict) or data.get("schema") != RESULT_SCHEMA:
        raise DgacError(f"{p} is not a dgac bench result (schema {RESULT_SCHEMA!r})")
    return data


def is_finished(spec: RunSpec) -> bool:
    """Whether ``spec``'s result file exists with its config; a one-line error if it holds another."""
    data = read_result(spec.result_path)
    if data is None:
        return False
    if _identity(data["config"]) != _identity(spec.config):
        changed = _diff(_identity(data["config"]), _identity(spec.config))
        raise DgacError(
            f"{spec.result_path} records a run with other settings ({changed}); "
            "run the grid under another --name, or move that file away to run it again"
        )
    return True


def _identity(config: dict[str, Any]) -> dict[str, Any]:
    """What makes two configs the same run: all of it but where the dataset was read from (its digest counts).

    Settings left unset (None: resolved when the run starts) count as absent, so a
    setting added to dgac later, unset by default, matches results recorded
    before it existed.
    """
    if "demos" in config:
        config = {**config, "demos": {k: v for k, v in config["demos"].items() if k != "path"}}
    if isinstance(config.get("train"), dict) and config["train"].get("anchors") == []:
        # No anchors: as a run recorded before anchors existed.
        config = {**config, "train": {k: v for k, v in config["train"].items() if k != "anchors"}}
    if "pretrain" in config and "method" not in config["pretrain"]:
        # Recorded before pre-training had methods: every such run is the paper's.
        config = {**config, "pretrain": {**config["pretrain"], "method": "paper"}}
    if isinstance(config.get("bc"), dict) and "normalize_observations" not in config["bc"]:
        # Recorded before bc could standardise observations: it did not.
        config = {**config, "bc": {**config["bc"], "normalize_observations": False}}
    pretrain_bc = config.get("pretrain", {}).get("bc") if isinstance(config.get("pretrain"), dict) else None
    if isinstance(pretrain_bc, dict) and "normalize_observations" not in pretrain_bc:
        config = {**config, "pretrain": {**config["pretrain"], "bc": {**pretrain_bc, "normalize_observations": False}}}
    return _without_unset(config)


def _without_unset(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_unset(v) for k, v in value.items() if v is not None}
    return value


def _diff(old: Any, new: Any, prefix: str = "") -> str:
    if isinstance(old, dict) and isinstance(new, dict):
        parts = [_diff(old.get(k), new.get(k), f"{prefix}{k}.") for k in sorted(set(old) | set(new))]
        return ", ".join(p for p in parts if p)
    return "" if old == new else f"{prefix[:-1]}={old!r} (now {new!r})"


# ----------------------------------------------------------------- one run
def run_one(spec: RunSpec, *, threads: int = 1) -> dict[str, Any]:
    """Run (or resume, or just collect) one run and write its result file; return the result.

    This is what each Ray task executes; it is also callable directly. It holds the
    run directory's lock throughout, so two grids sharing a runs root never write
    one run at once (the second gets a one-line error naming the first).
    """
    import torch

    torch.set_num_threads(max(1, threads))
    if is_finished(spec):
        return read_result(spec.result_path)  # type: ignore[return-value]
    run_dir = Path(spec.run_dir)
    # Outside the try: a run another process holds is not this one's to log errors in.
    with _io.run_lock(run_dir):
        if is_finished(spec):  # by another process, between the first check and the lock
            return read_result(spec.result_path)  # type: ignore[return-value]
        try:
            init = _initial_model(spec, run_dir)
            train(spec.train, run_dir, init=init, demos=spec.demos if needs_demos(spec.train.anchors or ()) else None)
            result = {**collect(spec, run_dir), "threads": max(1, threads)}
        except BaseException:
            _io.write_text(run_dir / "error.log", traceback.format_exc())
            raise
        write_result(spec.result_path, result)
    return result


def write_result(path: str | os.PathLike[str], result: dict[str, Any]) -> None:
    """Write a result file atomically: one line per top-level key, each value compact JSON.

    Compact values keep a 400,000-step run's thousands of training episodes to a few
    lines, and the top-level layout keeps the config readable in a diff.
    """
    lines = [f"  {json.dumps(key)}: {json.dumps(result[key], sort_keys=True)}" for key in sorted(result)]
    _io.write_text(path, "{\n" + ",\n".join(lines) + "\n}\n")


def _initial_model(spec: RunSpec, run_dir: Path) -> str | None:
    """The model a pre-trained run starts from (``init.zip``), made once and timed."""
    if spec.method == "scratch":
        return None
    init = run_dir / "init.zip"
    if init.exists():
        return os.fspath(init)
    from dgac.experiments.teach import load_for_env, pretrain_model, scratch_model

    assert spec.demos is not None
    ts = spec.train
    started = time.perf_counter()
    demos = load_for_env(spec.demos, ts.env_id, allow_env_mismatch=spec.allow_env_mismatch)
    info: dict[str, Any] = {}
    if spec.method in PIPELINE_METHODS:
        assert spec.pretrain is not None
        model, nets = pretrain_model(demos, ts.env_id, spec.pretrain, algo=ts.algo, tensorboard_log=str(run_dir / "tb"))
        info["critic_losses"] = [list(pair) for pair in nets.critic_losses]
        if nets.actor_losses:
            info["bc_losses"] = nets.actor_losses
    else:
        from dgac.pretraining.bc import clone_actor

        assert spec.bc is not None
        if spec.bc.normalize_observations:
            from dgac.algorithms import get_adapter
            from dgac.experiments.evaluation import make_env
            from dgac.pretraining import policy_kwargs_for

            # The scratch model's network (same seed) behind the demonstrations' fixed
            # observation normaliser, which has no weights of its own.
            hp = get_preset(ts.preset, ts.algo).without_fine_tuning()
            kwargs = policy_kwargs_for(demos, hp, normalize_observations=True)
            model = get_adapter(ts.algo).build(make_env(ts.env_id), hp, kwargs, seed=ts.seed)
        else:
            # The very model the algorithm from scratch starts with (same seed), so bc
            # differs from scratch in the actor's weights only.
            model = scratch_model(ts.env_id, algo=ts.algo, preset=ts.preset, seed=ts.seed)
        info["bc_losses"] = clone_actor(model.policy, demos, spec.bc, seed=ts.seed)
    info["pretrain_time_s"] = time.perf_counter() - started
    _io.write_json(run_dir / "pretrain.json", info)
    _io.save_zip(init, model.save)
    return os.fspath(init)


MONITOR = "train.monitor.csv"
def _monitor_rows(path: Path) -> list[tuple[float, int]]:
    """``(return, length)`` of each episode in an SB3 monitor file.

    A fresh monitor file starts with a JSON comment line and an ``r,l,t`` header;
    one that SB3 opened to append to a missing file (after a set-aside) has neither.
    """
    lines = [line for line in path.read_text().splitlines() if line and not line.startswith("#")]
    fieldnames = None if lines and lines[0].startswith("r,") else ["r", "l", "t"]
    return [(float(row["r"]), int(row["l"])) for row in csv.DictReader(lines, fieldnames=fieldnames)]


def training_episodes(run_dir: str | os.PathLike[str]) -> dict[str, list[Any]]:
    """Every training episode of the run: the env step it ended at, its return and length."""
    path = Path(run_dir) / MONITOR
    end_steps: list[int] = []
    returns: list[float] = []
    lengths: list[int] = []
    step = 0
    for ret, length in _monitor_rows(path) if path.exists() else []:
        step += length
        end_steps.append(step)
        returns.append(ret)
        lengths.append(length)
    return {"end_step": end_steps, "return": returns, "length": lengths}


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for package in ("dgac", "stable-baselines3", "torch", "gymnasium", "mujoco", "numpy"):
        try:
            out[package] = version(package)
        except PackageNotFoundError:
            out[package] = "not installed"
    return out


def collect(spec: RunSpec, run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The result of a complete run directory: config, evaluation curve, training episodes, timings."""
    run = Path(run_dir)
    rows = read_progress(run / "progress.csv")
    if not rows or int(rows[-1]["timesteps"]) < spec.train.steps:
        raise DgacError(f"{run} holds no complete run of {spec.train.steps} steps")
    # Every column by name, so columns other runs add (eval_success_rate) come along.
    columns = list(rows[0])
    curve = {c: [int(r[c]) if c in ("timesteps", "eval_episodes") else r[c] for r in rows] for c in columns}
    pretrain_file = run / "pretrain.json"
    pretrain_info = json.loads(pretrain_file.read_text()) if pretrain_file.exists() else {}
    wall = rows[-1]["wall_time_s"]
    steps = int(rows[-1]["timesteps"])
    return {
        "schema": RESULT_SCHEMA,
        "name": spec.name,
        "config": spec.config,
        "eval": curve,
        "train_episodes": training_episodes(run),
        "wall_time_s": wall,
        "env_steps": steps,
        "env_steps_per_s": steps / wall if wall > 0 else None,
        "pretrain_time_s": pretrain_info.get("pretrain_time_s"),
        "pretrain": {k: v for k, v in pretrain_info.items() if k != "pretrain_time_s"},
        "versions": _versions(),
        "git": git_state(),
    }


def git_state() -> dict[str, Any] | None:
    """The commit of the dgac source that is running and its modified files; None outside a git checkout.

    A grid's runs must all come from one code version; the report can only check
    that if every result file names it.
    """
    import subprocess

    src = Path(__file__).resolve().parents[1]

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=src, capture_output=True, text=True, check=True, timeout=30).stdout

    try:
        commit = git("rev-parse", "HEAD").strip()
        modified = [line[3:] for line in git("status", "--porcelain", "--", ".").splitlines() if line.strip()]
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "modified": modified}


# ----------------------------------------------------------------- the grid
@dataclass(frozen=True, kw_only=True)
class BenchOutcome:
    """What :func:`run_bench` did.

    Attributes:
        skipped: Runs already finished before this call.
        completed: Runs this call finished.
        failed: ``(run, one-line reason)`` of the runs that raised.
    """

    skipped: list[str]
    completed: list[str]
    failed: list[tuple[str, str]]


def _label(spec: RunSpec) -> str:
    return f"{spec.train.env_id}/{spec.name}"


def run_bench(
    settings: BenchSettings,
    *,
    results_dir: str | os.PathLike[str],
    runs_dir: str | os.PathLike[str],
    cpus: int | None = None,
    cpus_per_run: int = 1,
    address: str | None = None,
    on_event: Callable[[str], None] | None = None,
    allow_env_mismatch: bool = False,
) -> BenchOutcome:
    """Run every unfinished run of the grid as a Ray task and wait for all of them.

    Args:
        settings: The grid.
        results_dir: Result files go to ``results_dir/<env>/<run>.json``.
        runs_dir: Run directories go to ``runs_dir/<env>/<run>/``.
        cpus: CPUs of the local Ray instance (default: all of this machine's).
        cpus_per_run: ``num_cpus`` of each run's task (and its PyTorch threads).
        address: An existing Ray cluster to submit to instead of a local instance.
        on_event: Called with a line for each run skipped, finished or failed.
        allow_env_mismatch: Accept demonstrations recorded in another env whose
            spaces match.
    """
    if cpus_per_run <= 0:
        raise DgacError(f"cpus_per_run must be positive, got {cpus_per_run}")
    if cpus is not None and cpus <= 0:
        raise DgacError(f"cpus must be positive, got {cpus}")
    if cpus is not None and address is not None:
        raise DgacError("--cpus sizes a local Ray instance; an existing cluster (--address) has its own")
    say = on_event or (lambda _line: None)
    specs = plan(settings, results_dir=results_dir, runs_dir=runs_dir, allow_env_mismatch=allow_env_mismatch)
    todo: list[RunSpec] = []
    skipped: list[str] = []
    for spec in specs:
        if is_finished(spec):
            skipped.append(_label(spec))
        else:
            todo.append(spec)
    say(f"{len(specs)} runs in the grid: {len(skipped)} finished already, {len(todo)} to run")
    if not todo:
        return BenchOutcome(skipped=skipped, completed=[], failed=[])
    completed, failed = _dispatch(todo, cpus=cpus, cpus_per_run=cpus_per_run, address=address, say=say)
    return BenchOutcome(skipped=skipped, completed=completed, failed=failed)


def _dispatch(
    todo: Sequence[RunSpec],
    *,
    cpus: int | None,
    cpus_per_run: int,
    address: str | None,
    say: Callable[[str], None],
) -> tuple[list[str], list[tuple[str, str]]]:
    """Submit one Ray task per run and wait for them as they finish (Ray schedules)."""
    import ray  # lazily: `import dgac` must not pull Ray in

    from dgac.experiments.ray_local import ray_session

    if ray.is_initialized():
        session: contextlib.AbstractContextManager[None] = contextlib.nullcontext()  # the caller's own
    else:
        env_vars = {"OMP_NUM_THREADS": str(cpus_per_run)}
        if os.environ.get("PYTHONPATH"):
            # Absolute, since Ray's workers do not start in this directory.
            paths = os.environ["PYTHONPATH"].split(os.pathsep)
            env_vars["PYTHONPATH"] = os.pathsep.join(os.path.abspath(p) for p in paths if p)
        kwargs: dict[str, Any] = {"runtime_env": {"env_vars": env_vars}, "log_to_driver": False}
        if address is None:
            kwargs["num_cpus"] = cpus or os.cpu_count() or 1
        session = ray_session(address=address, **kwargs)
    with session:
        return _wait_for_runs(ray, todo, cpus_per_run=cpus_per_run, say=say)


def _wait_for_runs(
    ray: Any, todo: Sequence[RunSpec], *, cpus_per_run: int, say: Callable[[str], None]
) -> tuple[list[str], list[tuple[str, str]]]:
    """Submit one Ray task per run and collect them as they finish."""
    task = ray.remote(num_cpus=cpus_per_run, max_retries=0)(run_one)
    pending = {task.remote(spec, threads=cpus_per_run): spec for spec in todo}
    completed: list[str] = []
    failed: list[tuple[str, str]] = []
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        spec = pending.pop(ready[0])
        try:
            result = ray.get(ready[0])
        except Exception as exc:  # noqa: BLE001  (a failed run must not stop the others)
            reason = _reason(exc)
            failed.append((_label(spec), reason))
            say(f"FAILED {_label(spec)}: {reason} (run directory: {spec.run_dir})")
            continue
        completed.append(_label(spec))
        final = result["eval"]["eval_mean_return"][-1]
        rate = result["env_steps_per_s"]
        say(
            f"done {_label(spec)}: return {final:.1f} after {result['env_steps']} steps, "
            f"{rate:.0f} env steps/s ({len(completed) + len(failed)}/{len(todo)})"
        )
    return completed, failed


def _reason(exc: BaseException) -> str:
    """The last line of a (possibly Ray-wrapped) exception."""
    cause = getattr(exc, "cause", None)
    text = str(cause if cause is not None else exc).strip().splitlines()
    return text[-1] if text else type(exc).__name__
