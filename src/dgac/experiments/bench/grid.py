"""The benchmark grid: envs x methods x algorithms x seeds, planned as one :class:`RunSpec` per run.

Each run calls the same library functions as ``dgac train`` and ``dgac teach``
(:func:`~dgac.experiments.runs.training.train`,
:func:`~dgac.experiments.runs.teach.pretrain_model`): :mod:`.execution` runs one,
:mod:`.dispatch` runs the grid's as Ray tasks, and :mod:`.results` writes and
recognises their result files.

Files:

- ``<runs_dir>/<env>/<run>/``: the run directory (init.zip, checkpoints, model,
  TensorBoard logs, progress.csv, monitor files), not committed;
- ``<results_dir>/<env>/<run>.json``: the raw result, written atomically once the
  run is complete, and committed. A run is finished iff that file exists and holds
  the same config; finished runs are skipped, and a file with another config is an
  error rather than silently replaced (nothing recorded is ever lost).

Methods (identical preset and seeds): ``scratch`` (the algorithm from scratch),
``bc`` (actor behaviour-cloned, value net at its initialisation,
:mod:`dgac.pretraining.bc`), ``dgac`` (E_pi + E_v pre-training) and ``paper``
(the paper's method, Algorithm 1).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym

from dgac.algorithms import ALGORITHM_PRESETS
from dgac.data.minari_io import dataset_digest
from dgac.errors import DgacError
from dgac.experiments.runs.training import TrainSettings
from dgac.pretraining import PretrainSettings, actor_learner_hyperparams
from dgac.pretraining.bc import BCSettings
from dgac.pretraining.settings import PAPER_EPOCHS

METHODS = ("scratch", "bc", "dgac", "paper")
"""Benchmark methods, in report order."""
PIPELINE_METHODS = ("dgac", "paper")
"""Methods pre-trained by ``dgac pretrain``: ``dgac`` with the grid's pre-training settings, ``paper`` with the
paper's method (Algorithm 1) whatever they say."""
PRETRAINED = ("bc", "dgac", "paper")
"""Methods that need demonstrations."""


def check_method(name: str) -> str:
    """``name`` if it is a method; a one-line error if not."""
    if name not in METHODS:
        hint = f" ({name} is an algorithm, --algos; from scratch is the method scratch)" if name in ALGORITHM_PRESETS else ""
        raise DgacError(f"unknown method {name!r}; choose from {', '.join(METHODS)}{hint}")
    return name


@dataclass(frozen=True, kw_only=True)
class BenchSettings:
    """A benchmark grid."""

    envs: tuple[str, ...] = ("Ant-v5", "HalfCheetah-v5", "Hopper-v5", "Humanoid-v5", "Swimmer-v5", "Walker2d-v5")
    """Gymnasium ids of the tasks (the paper's six MuJoCo tasks, section 4.1)."""
    methods: tuple[str, ...] = ("scratch", "bc", "dgac")
    """Methods: scratch (the algorithm from scratch), bc, dgac, paper (the paper's method)."""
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
    """K_pi values of the dgac and paper runs (the Table 4 ablation: 20 50 100 200 500); None: pretrain.actor.epochs."""
    demos_root: str = "data/demos"
    """Demonstrations of ENV are read from DEMOS_ROOT/ENV/dataset."""
    pretrain: PretrainSettings = field(default_factory=PretrainSettings)
    """Pre-training of the dgac runs (the run gives algorithm, preset and seed), K_pi from actor_epochs if set.

    ``--pretrain-actor-learner bc`` makes them dgac with a behaviour-cloned actor
    (not the paper's method; ``ActorPretrainSettings.learner``), cloned as ``bc`` says."""
    bc: BCSettings = field(default_factory=BCSettings)
    """Behaviour cloning of the bc runs, and of the dgac runs' actor with actor learner bc."""
    anchors: tuple[str, ...] | None = None
    """Anchors of the dgac runs' fine-tuning (``TrainSettings.anchors``); None: the default for a taught start."""

    def __post_init__(self) -> None:
        for name in ("envs", "methods", "algos", "seeds"):
            if not getattr(self, name):
                raise DgacError(f"{name} must not be empty")
        for method in self.methods:
            check_method(method)
        if self.actor_epochs is not None and any(e <= 0 for e in self.actor_epochs):
            raise DgacError(f"actor_epochs must be positive, got {self.actor_epochs}")
        # One source per setting: bc clones for the bc runs and for the dgac runs' bc learner alike.
        if self.pretrain.bc is not None:
            raise DgacError("pretrain.bc is set; a grid's behaviour cloning (bc runs, actor learner bc) is bc, leave it unset")
        # Validates steps, eval_every, eval_episodes, preset and every algo (and pre-training for it).
        for algo in self.algos:
            ts = TrainSettings(env_id=self.envs[0], steps=self.steps, algo=algo, preset=self.preset,
                               eval_every=self.eval_every, eval_episodes=self.eval_episodes)
            self.pretrain.check_target(ts.hyperparams)
            if "scratch" in self.methods and ts.hyperparams.needs_start():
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
        pretrain: Pre-training settings (dgac and paper only; the target is ``train``'s algorithm, preset and seed).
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


@dataclass(frozen=True)
class _Dataset:
    """A grid's dataset, read once: its config entry and its action space (which resolves the clones joined)."""

    config: dict[str, Any]
    action_space: gym.spaces.Space


def _demos_info(path: Path, env_id: str, cache: dict[str, _Dataset], *, allow_env_mismatch: bool) -> _Dataset:
    """A dataset's config entry (its path, digest, size and the expert's mean return) and its action space.

    Checked against ``env_id`` (its id, spaces and bounds) here, before anything runs.
    """
    key = os.fspath(path)
    if key not in cache:
        if not (path / "data").is_dir():
            raise _missing_demos(path, env_id)
        from dgac.experiments.runs.teach import load_for_env

        demos = load_for_env(path, env_id, allow_env_mismatch=allow_env_mismatch)
        config = {
            "path": key,
            "sha256": dataset_digest(path),
            "episodes": demos.num_episodes,
            "transitions": demos.num_transitions,
            # Stored so the report can normalise returns from the result files alone.
            "expert_mean_return": round(float(demos.episode_returns().mean()), 6),
        }
        cache[key] = _Dataset(config=config, action_space=demos.action_space)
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
    cache: dict[str, _Dataset] = {}
    specs: dict[str, RunSpec] = {}
    methods = list(dict.fromkeys(settings.methods))
    epochs = settings.actor_epochs or (settings.pretrain.actor.epochs,)
    paper_epochs = settings.actor_epochs or (settings.pretrain.actor.epochs or PAPER_EPOCHS,)
    for env_id in dict.fromkeys(settings.envs):
        for algo in dict.fromkeys(settings.algos):
            for method in methods:
                for actor_epochs in dict.fromkeys(epochs if method == "dgac" else paper_epochs if method == "paper" else (None,)):
                    for seed in dict.fromkeys(settings.seeds):
                        spec = _spec(settings, env_id, algo, method, actor_epochs, seed, results, runs, cache,
                                     allow_env_mismatch=allow_env_mismatch)
                        specs.setdefault(spec.result_path, spec)
    return list(specs.values())


def _spec(
    settings: BenchSettings,
    env_id: str,
    algo: str,
    method: str,
    actor_epochs: int | None,
    seed: int,
    results: Path,
    runs: Path,
    cache: dict[str, _Dataset],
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
    variant = "-bc" if clones else (f"-ep{actor_epochs}" if actor_epochs is not None else "")
    if method == "paper":
        variant = f"-ep{actor_epochs}"
    name = f"{algo}-{method}{variant}-seed{seed}"
    config: dict[str, Any] = {"env_id": env_id, "method": method, "algo": algo, "seed": seed, "train": asdict(ts)}
    # The preset's values, not only its name: a preset whose values change (as
    # ``paper`` did when it gained the reference PPO's value passes) makes new runs.
    config["hyperparams"] = asdict(ts.hyperparams)
    pretrain = bc = demos = dataset = None
    if method in PRETRAINED:
        path = demos_path(settings.demos_root, env_id)
        dataset = _demos_info(path, env_id, cache, allow_env_mismatch=allow_env_mismatch)
        config["demos"] = dataset.config
        demos = os.fspath(path.absolute())
    if method == "dgac":
        pretrain = replace(
            settings.pretrain,
            # The kernel width as it runs for this algorithm, so the config says what ran.
            actor=replace(settings.pretrain.actor, epochs=actor_epochs).for_family(ts.hyperparams.family),
            # Recorded with their values, so that a change of BCSettings' defaults makes new runs.
            bc=settings.bc if clones else None,
        ).for_target(ts.hyperparams, dataset.action_space)  # type: ignore[union-attr]  # the clones joined as they run
        config["pretrain"] = asdict(pretrain)
        config["actor_learner_hyperparams"] = asdict(actor_learner_hyperparams(pretrain, ts.hyperparams))
    if method == "paper":
        # Algorithm 1 as the paper has it: only the phases' shared settings (E_pi, E_v) come from the grid.
        pretrain = PretrainSettings(
            method="paper",
            actor=replace(settings.pretrain.actor, learner=None, epochs=actor_epochs).for_family(ts.hyperparams.family),
            critic=settings.pretrain.critic,
        )
        config["pretrain"] = asdict(pretrain)
        config["actor_learner_hyperparams"] = asdict(actor_learner_hyperparams(pretrain, ts.hyperparams))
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
