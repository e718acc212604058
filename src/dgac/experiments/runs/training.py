"""Training in the target environment (Algorithm 1, line 11), resumable, with evaluations.

A run directory holds:

- ``progress.csv``: one row per evaluation (``timesteps, eval_mean_return,
  eval_std_return, eval_episodes, wall_time_s``, and ``eval_success_rate`` where
  the environment reports ``info["is_success"]``), the first at 0 steps, i.e. the
  policy's return before any interaction with the target environment;
- ``train.monitor.csv``: SB3's record of every training episode;
- ``tb/``: TensorBoard logs;
- ``run.json``: the settings, which a rerun must match;
- ``checkpoint.json`` and ``checkpoints/<steps>/``: the state to resume from
  (the model zip, an off-policy model's replay buffer as arrays, and in the JSON
  the random generators and the training episode in progress), written at each
  evaluation;
- ``model.zip``: the final model, once the run is complete.

Evaluations and checkpoints fall between rollouts, after the update on the rollout
just collected, so every collected step is trained on. Running the same command
again resumes from the last checkpoint and continues exactly as the uninterrupted
run would have: the same evaluations, the same final weights (on one machine).
Rows and monitor episodes recorded after the checkpoint are cut back, never
duplicated.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import os
import pickle
import shutil
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy

from dgac import _io
from dgac.algorithms import ADAPTERS, Hyperparams, default_preset, get_adapter, get_preset, model_files
from dgac.algorithms.ensembles import DEFAULT_NET_ARCH, ensemble_members, ensemble_net_arch, joined_net_arch
from dgac.algorithms.policies import ClippedMembersActorCriticPolicy
from dgac.data import load_demonstrations
from dgac.data.minari_io import dataset_on_disk
from dgac.errors import DgacError
from dgac.experiments.runs import resume
from dgac.experiments.runs.evaluation import evaluate, make_env
from dgac.finetuning.anchors import (
    NO_ANCHORS,
    AnchorContext,
    anchored_hyperparams,
    anchors_need_start,
    build_anchors,
    default_anchors,
    needs_taught,
    parse_anchor,
)

PROGRESS_FIELDS = ("timesteps", "eval_mean_return", "eval_std_return", "eval_episodes", "wall_time_s")
SUCCESS_FIELD = "eval_success_rate"
"""Extra ``progress.csv`` column, written only for environments that report ``is_success``."""
EVAL_SEED_OFFSET = 1_000_000
"""Evaluation episodes reset with seeds ``seed + EVAL_SEED_OFFSET + i``, apart from training's."""


@dataclass(frozen=True, kw_only=True)
class TrainSettings:
    """Training in the target environment."""

    env_id: str
    """Gymnasium id of the target environment."""
    steps: int = 100_000
    """Target-environment steps to train for (rounded up to whole rollouts: every collected step is trained on)."""
    seed: int = 0
    """Seed of the model, the training env and the evaluation episodes."""
    algo: str = "ppo"
    """Target algorithm: ppo, a2c (A3C's synchronous form), trpo (sb3-contrib), sac or td3."""
    preset: str | None = None
    """Hyperparameter preset, ``paper`` (Table A.1) or ``sb3``, fields changed after a colon (``sb3:tau=0.01``); None: ``paper`` for ppo, a2c, trpo, ``sb3`` for sac, td3."""
    eval_every: int = 10_000
    """Evaluate (deterministically, on a separate env) and checkpoint after the first update past each multiple."""
    eval_episodes: int = 5
    """Episodes per evaluation."""
    anchors: tuple[str, ...] | None = None
    """Anchors holding the taught policy in fine-tuning, ``critic-first``, ``demo-bc``, ``keep-taught``, ``widen-std``, ``lr-by-std`` (on-policy), ``actor-anchor`` (sac, td3) (``name:field=value``) or ``none``; None: ``critic-first`` for a taught ppo, a2c, trpo start, ``actor-anchor`` for a taught sac, td3 one."""

    def __post_init__(self) -> None:
        for name in ("steps", "eval_every", "eval_episodes"):
            if getattr(self, name) <= 0:
                raise DgacError(f"{name} must be positive, got {getattr(self, name)}")
        get_adapter(self.algo)
        if self.preset is None:
            # Resolved here, so run.json always names the preset the run used.
            object.__setattr__(self, "preset", default_preset(self.algo))
        # Resolved once (not a field: run.json and bench configs record the preset's name and values as they were).
        object.__setattr__(self, "_hyperparams", get_preset(self.preset, self.algo))
        if self.anchors is not None:
            anchors = tuple(self.anchors)
            if NO_ANCHORS in anchors:
                if len(anchors) > 1:
                    raise DgacError(f"anchors: {NO_ANCHORS!r} names no anchor, so it stands alone; got {anchors}")
                anchors = ()
            object.__setattr__(self, "anchors", anchors)
            for spec in anchors:
                parse_anchor(spec)

    @property
    def hyperparams(self) -> Hyperparams:
        """The hyperparameters ``preset`` names for ``algo``, resolved when the settings were made."""
        return self.__dict__["_hyperparams"]

    def model_hyperparams(self) -> Hyperparams:
        """The hyperparameters the model is built with: the preset's, as the anchors change them (``actor-anchor``)."""
        return anchored_hyperparams(self.anchors or (), self.hyperparams)

    def with_anchors_for(self, *, taught: bool) -> TrainSettings:
        """These settings with the anchors resolved (None: the default for a start that is ``taught`` or not)."""
        if self.anchors is not None:
            return self
        on_policy = get_adapter(self.algo).family == "on_policy"
        # A preset that anchors the actor to its start itself (actor_anchor_alpha) is the run's anchor already.
        return replace(self, anchors=default_anchors(on_policy=on_policy, taught=taught and not self.hyperparams.needs_start()))


@dataclass(frozen=True, kw_only=True)
class TrainResult:
    """What a finished run produced.

    Attributes:
        model_path: The final model.
        progress: The evaluation rows of ``progress.csv``.
        seconds: Wall-clock time of this invocation.
    """

    model_path: Path
    progress: list[dict[str, float]]
    seconds: float


def read_progress(path: Path) -> list[dict[str, float]]:
    """Read ``progress.csv`` rows (empty if there is none)."""
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def write_progress(path: Path, rows: list[dict[str, float]]) -> None:
    """Write ``progress.csv`` atomically."""
    fields = PROGRESS_FIELDS + ((SUCCESS_FIELD,) if rows and all(SUCCESS_FIELD in r for r in rows) else ())
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (int(row[k]) if k in ("timesteps", "eval_episodes") else row[k]) for k in fields})
    _io.write_text(path, buffer.getvalue())


class EvaluationCallback(BaseCallback):
    """Evaluates and checkpoints at 0 steps and after the first update past each multiple of ``eval_every``.

    SB3 calls ``on_rollout_start`` after the update on the previous rollout (both
    loops, on- and off-policy), so an evaluation there scores a policy that has
    trained on every step counted, and a checkpoint there needs no half-collected
    rollout. The budget is left to SB3's loop, which stops between rollouts.
    """

    def __init__(self, run: _Run) -> None:
        super().__init__()
        self._run = run
        self._next = run.next_evaluation(run.done)

    def _on_training_start(self) -> None:
        # At 0 steps, and on a resume whose checkpoint was written but not its row.
        self._run.record(self.model)

    def _on_rollout_start(self) -> None:
        if self.num_timesteps >= self._next:
            self._run.record(self.model)
            self._next = self._run.next_evaluation(self.num_timesteps)

    def _on_step(self) -> bool:
        return True


class _Run:
    """The mutable state of one run directory."""

    def __init__(self, settings: TrainSettings, out_dir: Path, init: str | None) -> None:
        self.settings = settings
        self.out_dir = out_dir
        self.init = init
        self.eval_env = make_env(settings.env_id)
        self.rows = read_progress(out_dir / "progress.csv")
        self.done = int(self.rows[-1]["timesteps"]) if self.rows else 0
        self.monitor_episodes_before = 0
        self.monitor: Monitor | None = None
        self._started = time.perf_counter()
        self._elapsed_before = self.rows[-1]["wall_time_s"] if self.rows else 0.0

    def next_evaluation(self, timesteps: int) -> int:
        """The first multiple of ``eval_every`` past ``timesteps``."""
        return (timesteps // self.settings.eval_every + 1) * self.settings.eval_every

    def cut_back_to(self, timesteps: int) -> None:
        """Drop the rows after ``timesteps``: the steps they scored are about to be trained again."""
        self.rows = [row for row in self.rows if int(row["timesteps"]) <= timesteps]
        self.done = timesteps
        self._elapsed_before = self.rows[-1]["wall_time_s"] if self.rows else 0.0

    def record(self, model: BaseAlgorithm) -> None:
        """Evaluate ``model`` now, checkpoint and append a row (once per step count)."""
        if self.rows and int(self.rows[-1]["timesteps"]) == model.num_timesteps:
            return
        result = evaluate(
            model, self.eval_env, episodes=self.settings.eval_episodes, seed=self.settings.seed + EVAL_SEED_OFFSET
        )
        row = {
            "timesteps": float(model.num_timesteps),
            "eval_mean_return": result.mean,
            "eval_std_return": result.std,
            "eval_episodes": float(self.settings.eval_episodes),
            "wall_time_s": self._elapsed_before + time.perf_counter() - self._started,
        }
        if result.success_rate is not None:
            row[SUCCESS_FIELD] = result.success_rate
        self.rows.append(row)
        _log_evaluation(model, result.mean, result.success_rate)
        # Checkpoint first, then the rows that it covers: a crash in between leaves a
        # checkpoint without its row, which resuming evaluates again (evaluations draw
        # from no generator the training uses, so the row comes out the same).
        if self.monitor is not None:
            episodes = self.monitor_episodes_before + len(self.monitor.get_episode_rewards())
            save_checkpoint(self.out_dir, model, monitor_episodes=episodes)
        write_progress(self.out_dir / "progress.csv", self.rows)


def _log_evaluation(model: BaseAlgorithm, mean_return: float, success_rate: float | None) -> None:
    """Write the evaluation to TensorBoard under SB3 EvalCallback's names, with the latest update's losses."""
    logger = getattr(model, "_logger", None)  # set by learn(); a finished run resumed has none
    if logger is None:
        return
    logger.record("eval/mean_reward", mean_return)
    if success_rate is not None:
        logger.record("eval/success_rate", success_rate)
    # Dumped now, so a run of one rollout shows its update too.
    logger.dump(model.num_timesteps)


def _state(
    settings: TrainSettings, init: str | None, replay_demos: str | None = None, demos: str | None = None
) -> dict[str, Any]:
    recorded = _without_none(asdict(settings))
    if not recorded.get("anchors"):
        # No anchors is recorded as the run.json of a run from before anchors existed.
        recorded.pop("anchors", None)
    state: dict[str, Any] = {"settings": recorded, "init": init}
    # Only when used, so the run.json of every other run stays as it was.
    if replay_demos is not None:
        state["replay_demos"] = replay_demos
    if demos is not None:
        state["demos"] = demos
    return state


def _without_none(settings: dict[str, Any]) -> dict[str, Any]:
    """Settings less those left unset (None) that newer versions added: older run.json files stay valid."""
    return {k: v for k, v in settings.items() if v is not None}


CHECKPOINT = "checkpoint.json"
"""The latest checkpoint: its step count, the folder holding its files, and the state of :mod:`resume`."""
CHECKPOINTS = "checkpoints"
"""Folder of the checkpoints' files, one subfolder per step count (only the latest is kept)."""
REPLAY_BUFFER = "replay_buffer.npz"
"""An off-policy checkpoint's replay buffer, beside its model zip."""


def latest_checkpoint(run_dir: str | os.PathLike[str]) -> Path | None:
    """The model zip of ``run_dir``'s latest checkpoint, or None if it has none."""
    pointer = Path(run_dir) / CHECKPOINT
    if not pointer.exists():
        return None
    state = _read_checkpoint_state(pointer)
    return Path(run_dir) / CHECKPOINTS / str(state["timesteps"]) / "model.zip"


def _read_checkpoint_state(pointer: Path) -> dict[str, Any]:
    try:
        state = json.loads(pointer.read_text())
        int(state["timesteps"])
    except (ValueError, KeyError, TypeError) as exc:
        raise DgacError(f"{pointer} is not a dgac checkpoint ({exc}); delete the run directory to start over") from None
    return state


def save_checkpoint(out_dir: Path, model: BaseAlgorithm, *, monitor_episodes: int) -> None:
    """Write a checkpoint of ``model`` at its step count, then point ``checkpoint.json`` at it.

    The files go into a new folder and the pointer is replaced last (atomically),
    so a crash or a full disk at any moment leaves the previous checkpoint whole
    and in use; older folders are removed only after.
    """
    pointer = out_dir / CHECKPOINT
    if pointer.exists() and _read_checkpoint_state(pointer)["timesteps"] == model.num_timesteps:
        return  # the checkpoint a resume started from
    folder = out_dir / CHECKPOINTS / str(model.num_timesteps)
    if folder.exists():
        shutil.rmtree(folder)  # a leftover of a write that was interrupted
    _io.save_zip(folder / "model.zip", model.save)
    if isinstance(model, OffPolicyAlgorithm):
        resume.save_replay_buffer(model, folder / REPLAY_BUFFER)
    _io.write_json(out_dir / CHECKPOINT, resume.capture(model, monitor_episodes=monitor_episodes))
    _remove_checkpoints_other_than(out_dir, model.num_timesteps)


def _remove_checkpoints_other_than(out_dir: Path, timesteps: int) -> None:
    for folder in (out_dir / CHECKPOINTS).iterdir():
        if folder.name != str(timesteps):
            shutil.rmtree(folder, ignore_errors=True)


# The policy kwargs a run takes from the model it started from (build_model), not from its preset.
_START_NETWORK = ("net_arch", "clipped_members", "features_extractor_class", "features_extractor_kwargs")


def _load_checkpoint(path: Path, settings: TrainSettings, *, trust_model_file: bool = False) -> BaseAlgorithm:
    """A run's checkpoint as an instance of the class its preset builds (one-line error for another algorithm's).

    Loaded without running code from the file (:func:`~dgac.algorithms.model_files.load_model`):
    the model the preset builds supplies what the zip keeps as pickled objects
    (schedules, ``train_freq``, action noise), and the env its spaces.
    """
    hyperparams = settings.model_hyperparams()
    built = hyperparams.algorithm_class()
    file = model_files.read_model_file(path)
    saved_by = model_files.algorithm_of(file)  # also checks that the file is an SB3 model
    if not issubclass(built, saved_by):
        raise DgacError(
            f"{path} holds a {saved_by.__name__} model, the run is {settings.algo}; delete it to start over"
        )
    if trust_model_file:
        return model_files.load_model(path, algorithm_class=built, trust=True)
    # The run's policy class follows the network it started from (clipped members
    # name themselves in their kwargs), so the reference is built with that network.
    stored = model_files.policy_kwargs_of(file)
    policy_kwargs = hyperparams.policy_kwargs() | {k: stored[k] for k in _START_NETWORK if k in stored}
    env = make_env(settings.env_id)
    try:
        reference = get_adapter(settings.algo).build(env, hyperparams, policy_kwargs, seed=settings.seed)
        return model_files.load_model(path, env=env, algorithm_class=built, reference=reference)
    finally:
        env.close()


def _cut_monitor(path: Path, episodes: int) -> None:
    """Keep the first ``episodes`` episodes of a monitor file (and its two header lines), atomically."""
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    header = sum(1 for line in lines[:2] if line.startswith("#") or line.startswith("r,"))
    _io.write_text(path, "".join(lines[: header + episodes]))


TAUGHT_POLICY = "taught-policy.pth"
"""The run directory's copy of the policy's weights as it was taught, for the anchors that hold it."""


def _taught_policy(out: Path, model: BaseAlgorithm, *, at_start: bool) -> ActorCriticPolicy:
    """A frozen copy of the policy as the run started: written beside the run at its start, read back on a resume.

    Kept in the run directory, so that a resumed run holds the same policy even if
    its ``--init`` file has changed or gone since.
    """
    path = out / TAUGHT_POLICY
    taught = copy.deepcopy(model.policy)
    if at_start:
        with _io.atomic_path(path) as tmp:
            torch.save(taught.state_dict(), tmp)
    elif not path.is_file():
        raise DgacError(f"{out} has no {TAUGHT_POLICY} for its keep-taught anchor; delete the run directory to start over")
    else:
        try:
            taught.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
        except (RuntimeError, ValueError, KeyError, EOFError, pickle.UnpicklingError) as exc:
            raise DgacError(f"{path} is not the taught policy's weights ({exc}); delete the run directory to start over") from None
    taught.set_training_mode(False)
    for parameter in taught.parameters():
        parameter.requires_grad_(False)
    return taught


def build_model(
    settings: TrainSettings, env: Any, *, init: str | None, tensorboard_log: str | None, trust_model_file: bool = False
) -> BaseAlgorithm:
    """Create the target model, initialised from a pre-trained model zip if ``init`` is given.

    The hyperparameters are always the preset's; the network (shape and any fixed
    observation normaliser) comes from ``init``, whose weights are loaded whole (an
    anchored TD3 policy takes the loaded actor as its anchor). ``init`` is loaded
    without running code from it, unless ``trust_model_file``.
    """
    adapter = get_adapter(settings.algo)
    anchors = settings.anchors or ()
    if init is None and settings.hyperparams.needs_start():
        raise DgacError(
            f"preset {settings.preset!r} anchors the actor to the one it starts from, so it needs a pre-trained "
            "start: give --init MODEL.zip (from dgac pretrain), or drop actor_anchor_alpha"
        )
    if init is None and anchors_need_start(anchors):
        raise DgacError(
            "anchor 'actor-anchor' holds the actor the run starts from, and a run from scratch has none: "
            "give --init MODEL.zip (from dgac pretrain), or --anchors none"
        )
    hyperparams = settings.model_hyperparams()
    policy_kwargs = hyperparams.policy_kwargs()
    source = None
    if init is not None:
        source = model_files.load_model(init, trust=trust_model_file)
        if not isinstance(source, adapter.algorithm_class):
            raise DgacError(
                f"the --init model is a {type(source).__name__} model, --algo is {settings.algo}; "
                "train with the algorithm it was pre-trained for"
            )
        for key in ("features_extractor_class", "features_extractor_kwargs"):
            if key in source.policy_kwargs:
                policy_kwargs[key] = source.policy_kwargs[key]
        # K members of the preset's network joined (clone.members): policy layers K times as wide, and for
        # bounded members one more of K times the action's width; clipped members name themselves.
        preset_arch = policy_kwargs.get("net_arch", DEFAULT_NET_ARCH)
        action_dim = int(np.prod(source.action_space.shape or (1,)))
        clipped = source.policy_kwargs.get("clipped_members")
        members = ensemble_members(source.policy_kwargs.get("net_arch"), preset_arch, action_dim)
        if clipped is not None and isinstance(source.policy, ClippedMembersActorCriticPolicy):
            policy_kwargs["net_arch"] = joined_net_arch(preset_arch, clipped)
            policy_kwargs["clipped_members"] = clipped
        elif members is not None and members > 1 and isinstance(source.policy, ActorCriticPolicy):
            policy_kwargs["net_arch"] = ensemble_net_arch(preset_arch, members, action_dim)
        for key in ("net_arch", "activation_fn"):
            if source.policy_kwargs.get(key) != policy_kwargs.get(key):
                raise DgacError(
                    f"the --init model's {key} ({source.policy_kwargs.get(key)}) differs from preset "
                    f"{settings.preset!r}'s ({policy_kwargs.get(key)}); train with the preset it was pre-trained with"
                )
    model = adapter.build(env, hyperparams, policy_kwargs, seed=settings.seed, tensorboard_log=tensorboard_log)
    if source is not None:
        if source.observation_space.shape != model.observation_space.shape:
            raise DgacError(
                f"the --init model takes observations of shape {source.observation_space.shape}, "
                f"{settings.env_id} gives {model.observation_space.shape}; pre-train on demonstrations of this env"
            )
        adapter.load_start(model, source)
    return model


def train(
    settings: TrainSettings,
    out_dir: str | os.PathLike[str],
    *,
    init: str | os.PathLike[str] | None = None,
    progress_bar: bool = False,
    replay_demos: str | os.PathLike[str] | None = None,
    demos: str | os.PathLike[str] | None = None,
    trust_model_file: bool = False,
    allow_env_mismatch: bool = False,
) -> TrainResult:
    """Train (or resume) a run in ``out_dir``.

    Args:
        settings: What to train.
        out_dir: Run directory (created if needed).
        init: A pre-trained model zip (from ``dgac pretrain``) to start from; from
            scratch if ``None``.
        progress_bar: Show a progress bar.
        replay_demos: Demonstrations (dataset directory or Minari id) whose
            transitions are added to the replay buffer before learning (off-policy
            algorithms only); none if ``None``.
        demos: The demonstrations the policy was taught from, for the anchors
            that use them (``demo-bc``); none if ``None``.
        allow_env_mismatch: Accept ``replay_demos`` and ``demos`` recorded in another
            environment whose spaces match ``settings.env_id``'s (``--allow-env-mismatch``).
        trust_model_file: Load ``init`` and the run's checkpoint with SB3's own
            loader, which runs code the files hold (``--trust-model-file``).
    """
    started = time.perf_counter()
    settings = settings.with_anchors_for(taught=init is not None)
    out = Path(out_dir)
    init_str = os.fspath(init) if init is not None else None
    replay_str = dataset_on_disk(replay_demos) if replay_demos is not None else None
    demos_str = os.fspath(demos) if demos is not None else None
    if replay_str is not None and get_adapter(settings.algo).family != "off_policy":
        raise DgacError(
            f"{settings.algo} has no replay buffer to seed with demonstrations; "
            f"use one of {', '.join(a for a in sorted(ADAPTERS) if get_adapter(a).family == 'off_policy')}"
        )
    created = not out.exists()
    with _io.run_lock(out):
        try:
            return _train_locked(
                settings, out, init_str, replay_str, demos_str, progress_bar=progress_bar, started=started,
                trust_model_file=trust_model_file, allow_env_mismatch=allow_env_mismatch,
            )
        except BaseException:
            # A run that fails before its first checkpoint (bad settings, a model that
            # does not fit) leaves nothing behind, not an empty run directory; removed
            # under the lock, so no other process can have started in it.
            if created and out.is_dir() and not (out / CHECKPOINT).exists() and not (out / "model.zip").exists():
                shutil.rmtree(out, ignore_errors=True)
            raise


def _train_locked(
    settings: TrainSettings, out: Path, init_str: str | None, replay_str: str | None, demos_str: str | None, *,
    progress_bar: bool, started: float, trust_model_file: bool = False, allow_env_mismatch: bool = False,
) -> TrainResult:
    state_file = out / "run.json"
    state = _state(settings, init_str, replay_str, demos_str)
    pointer = out / CHECKPOINT
    started_before = (out / "progress.csv").exists() or pointer.exists()
    if state_file.exists() and started_before:
        previous = json.loads(state_file.read_text())
        current = json.loads(json.dumps(state))
        if previous != current:
            differ = {**previous["settings"], **{k: previous.get(k) for k in ("init", "replay_demos", "demos")}}
            now = {**current["settings"], **{k: current.get(k) for k in ("init", "replay_demos", "demos")}}
            now.update({k: None for k in differ if k not in now})
            changed = ", ".join(f"{k}={differ.get(k)!r} (now {now.get(k)!r})" for k in now if differ.get(k) != now[k])
            raise DgacError(
                f"{out} holds a run with other settings: {changed}; "
                "use another --out directory, or delete it to start over"
            )
    run = _Run(settings, out, init_str)
    if (out / "model.zip").exists():
        return TrainResult(model_path=out / "model.zip", progress=run.rows, seconds=time.perf_counter() - started)
    checkpoint = _read_checkpoint_state(pointer) if pointer.exists() else None
    monitor_file = out / "train.monitor.csv"
    if checkpoint is not None:
        run.cut_back_to(int(checkpoint["timesteps"]))
        _cut_monitor(monitor_file, int(checkpoint["monitor_episodes"]))
        run.monitor_episodes_before = int(checkpoint["monitor_episodes"])
    run.monitor = Monitor(make_env(settings.env_id), filename=str(out / "train"), override_existing=checkpoint is None)
    env = resume.EpisodeLog(run.monitor)
    if checkpoint is not None:
        folder = out / CHECKPOINTS / str(checkpoint["timesteps"])
        # Loaded by the class the preset builds (a stock class's load would drop,
        # e.g., PPOWithValueFit's value passes for the rest of the run).
        model = _load_checkpoint(folder / "model.zip", settings, trust_model_file=trust_model_file)
        if isinstance(model, OffPolicyAlgorithm):
            resume.load_replay_buffer(model, folder / REPLAY_BUFFER)
        model.set_env(env)
        model.tensorboard_log = str(out / "tb")
        resume.restore(model, checkpoint)
    else:
        run.rows.clear()
        run.done = 0
        model = build_model(
            settings, env, init=init_str, tensorboard_log=str(out / "tb"), trust_model_file=trust_model_file
        )
        if replay_str is not None:
            get_adapter(settings.algo).seed_replay_buffer(model, load_demonstrations(replay_str, env=env, allow_env_mismatch=allow_env_mismatch))
        # Written once the model is built: a run refused on its settings leaves no run.json.
        _io.write_json(state_file, state)
    anchor_demos = (
        None if demos_str is None else load_demonstrations(demos_str, env=env, allow_env_mismatch=allow_env_mismatch)
    )
    taught = (
        _taught_policy(out, model, at_start=checkpoint is None)
        if init_str is not None and needs_taught(settings.anchors or ())
        else None
    )
    context = AnchorContext(demos=anchor_demos, taught=taught)
    # Anchors first: their step after an update belongs to it, before it is evaluated and checkpointed.
    anchors = build_anchors(settings.anchors or (), context, model)
    remaining = settings.steps - run.done
    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=CallbackList([*anchors, EvaluationCallback(run)]),
            reset_num_timesteps=checkpoint is None,
            progress_bar=progress_bar,
            tb_log_name=settings.algo,
        )
    run.record(model)
    _io.save_zip(out / "model.zip", model.save)
    # Only resuming needs the checkpoints, and an off-policy one can be large.
    shutil.rmtree(out / CHECKPOINTS, ignore_errors=True)
    pointer.unlink(missing_ok=True)
    env.close()
    return TrainResult(model_path=out / "model.zip", progress=run.rows, seconds=time.perf_counter() - started)
