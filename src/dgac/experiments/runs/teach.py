"""Pre-training into a target model, and ``teach``: pre-train, then train, in one go."""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

from dgac import _io
from dgac.algorithms import ADAPTERS, Hyperparams, get_adapter, get_preset
from dgac.algorithms.model_files import load_model
from dgac.data import Demonstrations, load_demonstrations
from dgac.data.minari_io import dataset_digest, dataset_on_disk, resolve_dataset_path
from dgac.errors import DgacError
from dgac.experiments.runs.evaluation import EvaluationResult, evaluate, make_env
from dgac.experiments.runs.training import EVAL_SEED_OFFSET, TrainResult, TrainSettings, latest_checkpoint, train
from dgac.finetuning import needs_demos
from dgac.pretraining import PretrainedNets, PretrainSettings, pretrain
from dgac.pretraining.settings import recorded_actor_settings


def load_for_env(
    demos_source: str | os.PathLike[str], env_id: str, *, allow_env_mismatch: bool = False
) -> Demonstrations:
    """Load demonstrations and check them against ``env_id``: its id, spaces and action bounds.

    Args:
        demos_source: Dataset directory or local Minari id.
        env_id: The target environment.
        allow_env_mismatch: Accept demonstrations recorded in another environment
            whose spaces and bounds match.
    """
    env = make_env(env_id)
    try:
        return load_demonstrations(demos_source, env=env, allow_env_mismatch=allow_env_mismatch)
    finally:
        env.close()


def pretrain_model(
    demos: Demonstrations,
    env_id: str,
    settings: PretrainSettings,
    hyperparams: Hyperparams,
    *,
    seed: int,
    progress_bar: bool = False,
    tensorboard_log: str | None = None,
) -> tuple[BaseAlgorithm, PretrainedNets]:
    """Pre-train and return a target-env model initialised with pi' and v' (Algorithm 1, line 10).

    Args:
        demos: Validated demonstrations.
        env_id: The target environment.
        settings: Pre-training settings.
        hyperparams: The target algorithm's resolved preset (``TrainSettings.hyperparams``).
        seed: Seed of the networks and the model (``TrainSettings.seed``).
        progress_bar: Show progress bars.
        tensorboard_log: Directory for the actor phase's TensorBoard logs.
    """
    bar = _CriticProgress(settings.critic.epochs) if progress_bar else None
    try:
        nets = pretrain(
            demos, settings, hyperparams, seed=seed, progress_bar=progress_bar, tensorboard_log=tensorboard_log,
            on_critic_epoch=bar,
        )
    finally:
        if bar is not None:
            bar.close()
    adapter = get_adapter(hyperparams.algo)
    env = make_env(env_id)
    model = adapter.build(env, nets.hyperparams, nets.policy_kwargs, seed=seed)
    adapter.transfer(model, nets)
    return model, nets


class _CriticProgress:
    """A progress bar for the critic phase, started lazily so it never overlaps SB3's actor-phase bar."""

    def __init__(self, total: int) -> None:
        self._total = total
        self._progress: Any = None
        self._task: Any = None

    def __call__(self, epoch: int, mse: float) -> None:
        if self._progress is None:
            from rich.progress import Progress

            self._progress = Progress(transient=True)
            self._progress.start()
            self._task = self._progress.add_task("critic pre-training", total=self._total)
        self._progress.update(self._task, completed=epoch + 1, description=f"critic pre-training, MSE {mse:.4g}")

    def close(self) -> None:
        if self._progress is not None:
            self._progress.stop()


def scratch_model(env_id: str, *, algo: str, preset: str | None, seed: int) -> BaseAlgorithm:
    """The untrained model that training from scratch would start with (``preset`` None: the algorithm's default).

    Built without the preset's fine-tuning-only settings (TD3's actor anchor), which
    act on a start and so have none to act on here; the networks are the same.
    """
    hyperparams = get_preset(preset, algo).without_fine_tuning()
    return get_adapter(algo).build(make_env(env_id), hyperparams, hyperparams.policy_kwargs(), seed=seed)


PRETRAINED = "pretrained.zip"
"""``teach``'s pre-trained model in its run directory."""
PRETRAINED_RECORD = "pretrained.json"
"""What :data:`PRETRAINED` was pre-trained with (the settings and the dataset's digest), its cost, and the clone learner's choices."""


def pretrain_record(
    settings: PretrainSettings, train: TrainSettings, demos_source: str | os.PathLike[str], demos: Demonstrations
) -> dict[str, Any]:
    """What identifies a pre-trained model: the settings, the target (env, algorithm, preset, seed) and the dataset's SHA-256.

    The digest is over the dataset directory (the one holding ``data/``), as the
    bench records it, so the same files read from elsewhere are the same dataset;
    ``demos`` are its demonstrations, loaded.
    """
    data_dir = resolve_dataset_path(demos_source)
    # The kernel width and the clones joined as they run for the target, as pre-training resolves them.
    settings = replace(settings, actor=settings.actor.for_family(train.hyperparams.family))
    settings = settings.for_target(train.hyperparams, demos.action_space)
    return {
        "settings": {
            "env_id": train.env_id,
            "algo": train.algo,
            "preset": train.preset,
            "seed": train.seed,
            **json.loads(json.dumps(asdict(settings))),
        },
        "demos_sha256": dataset_digest(data_dir.parent),
        "demos": os.fspath(data_dir.parent.absolute()),
    }


def pretrain_cost(nets: PretrainedNets) -> dict[str, dict[str, float]]:
    """Each pre-training phase's wall and CPU seconds and steps (E_pi steps, E_v frames), as JSON."""
    return {"actor": asdict(nets.actor_cost), "critic": asdict(nets.critic_cost)}


def clone_summary(nets: PretrainedNets) -> dict[str, Any] | None:
    """What the ``clone`` learner chose, as JSON (None for another learner): epochs, steps, final and held-out
    errors, the exploration std it set. The per-pass losses are left out; ``bc_losses`` has the final fit's."""
    report = nets.clone_report
    if report is None:
        return None
    return {k: v for k, v in asdict(report).items() if k not in ("train_losses", "holdout_losses")}


def check_pretrained(out: Path, record: dict[str, Any]) -> None:
    """Refuse ``out``'s pre-trained model unless it was made with ``record``'s settings and data.

    Raises:
        DgacError: It has no record, or another one (the message names what differs).
    """
    path = out / PRETRAINED_RECORD
    try:
        previous = json.loads(path.read_text())
    except FileNotFoundError:
        raise DgacError(
            f"{out / PRETRAINED} has no record of what it was pre-trained with ({PRETRAINED_RECORD}); "
            "use another --out directory, or delete it to start over"
        ) from None
    except ValueError:
        raise DgacError(f"{path} is not valid JSON; use another --out directory, or delete it to start over") from None
    changes = _changes(_recorded(previous.get("settings")), record["settings"])
    if previous.get("demos_sha256") != record["demos_sha256"]:
        old, now = str(previous.get("demos_sha256"))[:12], record["demos_sha256"][:12]
        changes.append(f"another dataset (sha256 {old}..., now {now}...)")
    if changes:
        raise DgacError(
            f"{out / PRETRAINED} was pre-trained with other settings: {', '.join(changes)}; "
            "use another --out directory, or delete it to start over"
        )


def _recorded(settings: Any) -> Any:
    """A record's settings in the fields the settings have now (``recorded_actor_settings``)."""
    if not (isinstance(settings, dict) and isinstance(settings.get("actor"), dict) and settings.get("algo") in ADAPTERS):
        return settings
    actor = recorded_actor_settings(settings["actor"], get_adapter(settings["algo"]).family)
    return {**settings, "actor": actor}


def _changes(old: Any, new: Any, prefix: str = "") -> list[str]:
    """``name=old (now new)`` for each leaf that differs, nested names joined by dots."""
    if isinstance(old, dict) and isinstance(new, dict):
        return [c for k in sorted(set(old) | set(new)) for c in _changes(old.get(k), new.get(k), f"{prefix}{k}.")]
    return [] if old == new else [f"{prefix[:-1]}={old!r} (now {new!r})"]


@dataclass(frozen=True, kw_only=True)
class TeachResult:
    """What ``teach`` measured.

    Attributes:
        pretrained_initial: Return of the pre-trained policy before any target-env step.
        scratch_initial: Return of the same algorithm's untrained policy (same seed).
        train: The fine-tuning run.
        pretrained_path: The pre-trained model zip.
    """

    pretrained_initial: EvaluationResult
    scratch_initial: EvaluationResult
    train: TrainResult
    pretrained_path: Path


@dataclass(frozen=True, kw_only=True)
class TeachSettings:
    """Pre-training followed by training."""

    pretrain: PretrainSettings = field(default_factory=PretrainSettings)
    """Pre-training settings; the algorithm, preset and seed are ``train``'s."""
    train: TrainSettings
    """Training settings."""
    replay_demos: bool = False
    """Add the demonstrations' transitions to the replay buffer before training (sac, td3)."""


def teach(
    demos_source: str | os.PathLike[str],
    settings: TeachSettings,
    out_dir: str | os.PathLike[str],
    *,
    progress_bar: bool = False,
    allow_env_mismatch: bool = False,
    trust_model_file: bool = False,
) -> TeachResult:
    """Pre-train from ``demos_source``, then train in the target env; resumable.

    ``out_dir/pretrained.zip`` is the pre-trained model (kept, so a rerun skips
    pre-training; ``pretrained.json`` beside it records its settings and dataset
    digest, and a rerun with other ones is refused), ``out_dir`` is also the run
    directory of the training phase, and
    ``out_dir/teach_summary.json`` records the returns that ``teach`` reports.
    With ``settings.replay_demos`` the training phase starts with the
    demonstrations in its replay buffer. Demonstrations recorded in another
    environment are refused unless ``allow_env_mismatch``. One process at a time: a second one on
    ``out_dir`` gets a one-line error naming the first. The model zips in ``out_dir``
    load without running code from them, unless ``trust_model_file``.

    Raises:
        DgacError: ``out_dir`` is a file or not writable, another process holds it,
            or it holds a run with other settings (checked before any work).
    """
    out = _io.check_out_dir(out_dir)
    created = not out.exists()
    # Held across train(), which takes the same (re-entrant) lock.
    with _io.run_lock(out):
        try:
            return _teach(
                demos_source, settings, out, progress_bar=progress_bar, allow_env_mismatch=allow_env_mismatch,
                trust_model_file=trust_model_file,
            )
        except BaseException:
            # A teach that fails before it has a pre-trained model (bad demonstrations,
            # an interrupted pre-training) leaves no directory behind. Removed under
            # the lock, so that no other process can have started in it.
            if created and not (out / PRETRAINED).exists():
                shutil.rmtree(out, ignore_errors=True)
            raise


def _teach(
    demos_source: str | os.PathLike[str],
    settings: TeachSettings,
    out: Path,
    *,
    progress_bar: bool,
    allow_env_mismatch: bool,
    trust_model_file: bool = False,
) -> TeachResult:
    ts = settings.train.with_anchors_for(taught=True)
    pretrained_path = out / PRETRAINED
    # Checked on every run, resumed ones too: a dataset for another env is refused before any work.
    demos = load_for_env(demos_source, ts.env_id, allow_env_mismatch=allow_env_mismatch)
    record = pretrain_record(settings.pretrain, ts, demos_source, demos)
    if pretrained_path.exists():
        check_pretrained(out, record)
    else:
        if (out / "progress.csv").exists() or latest_checkpoint(out) is not None:
            raise DgacError(
                f"{out} holds a training run but not the {PRETRAINED} it started from; "
                "use another --out directory, or delete it to start over"
            )
        model, nets = pretrain_model(
            demos, ts.env_id, settings.pretrain, ts.hyperparams, seed=ts.seed, progress_bar=progress_bar,
            tensorboard_log=str(out / "tb"),
        )
        # The record first: the model's arrival is what makes the pair count, so a
        # kill in between leaves no model, and a rerun pre-trains (and records) again.
        # The cost rides in the record, so that a resumed run still reports it.
        _io.write_json(out / PRETRAINED_RECORD, {**record, "cost": pretrain_cost(nets), "clone": clone_summary(nets)})
        _io.save_zip(pretrained_path, model.save)
    replay = dataset_on_disk(demos_source) if settings.replay_demos else None
    # Anchors that clone the demonstrations take the ones the policy was taught from.
    anchor_demos = dataset_on_disk(demos_source) if needs_demos(ts.anchors or ()) else None
    result = train(
        ts, out, init=pretrained_path, progress_bar=progress_bar, replay_demos=replay, demos=anchor_demos,
        trust_model_file=trust_model_file, allow_env_mismatch=allow_env_mismatch,
    )
    seed = ts.seed + EVAL_SEED_OFFSET
    env = make_env(ts.env_id)
    scratch = evaluate(
        scratch_model(ts.env_id, algo=ts.algo, preset=ts.preset, seed=ts.seed),
        env,
        episodes=ts.eval_episodes,
        seed=seed,
    )
    pretrained_model = load_model(pretrained_path, env=env, trust=trust_model_file)
    pretrained = evaluate(pretrained_model, env, episodes=ts.eval_episodes, seed=seed)
    final = result.progress[-1]
    _io.write_json(
        out / "teach_summary.json",
        {
            "env_id": ts.env_id,
            "seed": ts.seed,
            "algo": ts.algo,
            "preset": ts.preset,
            "replay_demos": settings.replay_demos,
            "steps": int(final["timesteps"]),
            "pretrained_initial_returns": pretrained.returns.tolist(),
            "scratch_initial_returns": scratch.returns.tolist(),
            "final_mean_return": final["eval_mean_return"],
            "final_std_return": final["eval_std_return"],
            "wall_time_s": final["wall_time_s"],
            "pretrain_cost": json.loads((out / PRETRAINED_RECORD).read_text()).get("cost"),
        },
    )
    return TeachResult(
        pretrained_initial=pretrained, scratch_initial=scratch, train=result, pretrained_path=pretrained_path
    )
