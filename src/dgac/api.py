"""The notebook API: load demonstrations, pre-train a model, teach, evaluate, in a few calls.

Each function is a thin layer over the library the CLI uses (``dgac pretrain``,
``dgac teach``, ``dgac evaluate``), so a notebook and the command line give the
same models for the same settings. ``dgac`` re-exports them:
``dgac.load_demonstrations``, ``dgac.pretrain``, ``dgac.teach``, ``dgac.evaluate``.
A dataset is anything :func:`load_demonstrations` takes: a dataset directory, a
local Minari id, an open ``minari.MinariDataset`` or loaded ``Demonstrations``.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import gymnasium as gym
import numpy as np

from dgac.data import Demonstrations
from dgac.data import load_demonstrations as _load
from dgac.data.minari_io import dataset_on_disk
from dgac.errors import DgacError

if TYPE_CHECKING:
    import minari
    from stable_baselines3.common.base_class import BaseAlgorithm

    from dgac.experiments.runs.evaluation import EvaluationResult
    from dgac.experiments.runs.teach import TeachResult
    from dgac.experiments.runs.training import TrainSettings
    from dgac.pretraining import PretrainSettings

def load_demonstrations(
    source: str | os.PathLike[str] | minari.MinariDataset | Demonstrations,
    *,
    env: str | gym.Env | None = None,
) -> Demonstrations:
    """Load and validate demonstrations.

    Args:
        source: A dataset directory, a local Minari id, an open
            ``minari.MinariDataset`` (filtered ones included) or ``Demonstrations``.
        env: A Gymnasium id or environment the demonstrations must fit (spaces and
            action bounds); ``None`` checks only the dataset itself.

    Raises:
        DgacError: The dataset is missing, unreadable, invalid or does not fit ``env``.
    """
    if isinstance(env, str):
        from dgac.experiments.runs.evaluation import make_env

        made = make_env(env)
        try:
            return _load(source, env=made)
        finally:
            made.close()
    return _load(source, env=env)


def pretrain(
    demos: str | os.PathLike[str] | minari.MinariDataset | Demonstrations,
    env_id: str,
    settings: PretrainSettings | None = None,
    *,
    algo: str = "ppo",
    preset: str | None = None,
    seed: int = 0,
    progress_bar: bool = False,
) -> BaseAlgorithm:
    """Pre-train actor and critic from demonstrations (Algorithm 1): ``dgac pretrain`` in Python.

    Args:
        demos: The demonstrations (any dataset :func:`load_demonstrations` takes).
        env_id: The target environment's Gymnasium id.
        settings: Pre-training settings; ``None``: the defaults.
        algo: The target algorithm: ppo, a2c, trpo, sac or td3.
        preset: Its hyperparameter preset, as ``TrainSettings.preset``; ``None``:
            the algorithm's default (``paper`` for ppo, a2c, trpo, ``sb3`` for sac, td3).
        seed: Seed of the networks and the model.
        progress_bar: Show progress bars.

    Returns:
        A stock SB3 / sb3-contrib model on ``env_id`` holding pi' and v', ready for
        ``model.learn`` or ``model.save``; no step of ``env_id`` has been taken.
    """
    from dgac.experiments.runs.teach import pretrain_model
    from dgac.experiments.runs.training import TrainSettings
    from dgac.pretraining import PretrainSettings

    # The target as training names it, so the preset resolves as ``dgac train``'s does.
    target = TrainSettings(env_id=env_id, algo=algo, preset=preset, seed=seed)
    model, _ = pretrain_model(
        load_demonstrations(demos, env=env_id), env_id, settings or PretrainSettings(), target.hyperparams,
        seed=target.seed, progress_bar=progress_bar,
    )
    return model


def teach(
    demos: str | os.PathLike[str] | minari.MinariDataset | Demonstrations,
    env_id: str,
    out_dir: str | os.PathLike[str],
    *,
    steps: int | None = None,
    train: TrainSettings | None = None,
    pretrain: PretrainSettings | None = None,
    replay_demos: bool = False,
    progress_bar: bool = False,
) -> TeachResult:
    """Pre-train, then train in ``env_id``: ``dgac teach`` in Python; resumable.

    Args:
        demos: The demonstrations (any dataset :func:`load_demonstrations` takes).
        env_id: The target environment's Gymnasium id.
        out_dir: Run directory (``model.zip``, ``pretrained.zip``, ``progress.csv``,
            ``teach_summary.json``); calling again with the same settings resumes.
        steps: Target-environment steps; replaces ``train.steps``.
        train: Training settings (algorithm, preset, seed, evaluations); their
            ``env_id`` must be ``env_id``. ``None``: the defaults.
        pretrain: Pre-training settings (for the training's algorithm, preset and
            seed). ``None``: the defaults.
        replay_demos: Add the demonstrations to the replay buffer (sac, td3).
        progress_bar: Show progress bars.

    A run reads its dataset from disk again when it resumes, so demonstrations
    with no single place there (loaded ``Demonstrations``, a filtered
    ``minari.MinariDataset``) are first saved in ``out_dir/demonstrations``;
    calling again with other demonstrations is a one-line error.
    """
    from dgac.experiments.runs.teach import TeachSettings
    from dgac.experiments.runs.teach import teach as _teach
    from dgac.experiments.runs.training import TrainSettings
    from dgac.pretraining import PretrainSettings

    train = train if train is not None else TrainSettings(env_id=env_id)
    if train.env_id != env_id:
        raise DgacError(f"train.env_id is {train.env_id!r} but env_id is {env_id!r}; give the same environment")
    if steps is not None:
        train = replace(train, steps=steps)
    settings = TeachSettings(
        train=train, pretrain=pretrain if pretrain is not None else PretrainSettings(), replay_demos=replay_demos
    )
    return _teach(_on_disk(demos, Path(out_dir)), settings, out_dir, progress_bar=progress_bar)


def evaluate(model: BaseAlgorithm | str | os.PathLike[str], env_id: str, *, episodes: int = 5, seed: int = 0) -> EvaluationResult:
    """Mean and std of a model's deterministic return: ``dgac evaluate`` in Python.

    Args:
        model: An SB3 / sb3-contrib model, or the path of its zip.
        env_id: The environment's Gymnasium id.
        episodes: Episodes to run; episode ``i`` resets with seed ``seed + i``.
        seed: Seed of the first episode.
    """
    from dgac.experiments.runs.evaluation import evaluate as _evaluate
    from dgac.experiments.runs.evaluation import make_env

    env = make_env(env_id)
    try:
        if isinstance(model, (str, os.PathLike)):
            from dgac.algorithms.model_files import load_model

            model = load_model(model, env=env)
        return _evaluate(model, env, episodes=episodes, seed=seed)
    finally:
        env.close()


def _on_disk(
    demos: str | os.PathLike[str] | minari.MinariDataset | Demonstrations, out_dir: Path
) -> str:
    """``demos``'s place on disk, or that of a copy saved in ``out_dir/demonstrations`` (reused when equal)."""
    try:
        return dataset_on_disk(demos)
    except DgacError:
        pass
    from dgac.data import save_demonstrations

    loaded = _load(demos)
    copy = out_dir / "demonstrations"
    if copy.exists():
        if not _same_episodes(_load(copy), loaded):
            raise DgacError(
                f"{out_dir} was taught from other demonstrations (its copy: {copy}); use another out_dir "
                "or the same demonstrations"
            )
    else:
        save_demonstrations(loaded, copy)
    return os.fspath(copy)


def _same_episodes(a: Demonstrations, b: Demonstrations) -> bool:
    fields = ("observations", "actions", "rewards", "terminations", "truncations")
    return a.num_episodes == b.num_episodes and all(
        np.array_equal(getattr(x, name), getattr(y, name))
        for x, y in zip(a.episodes, b.episodes, strict=True)
        for name in fields
    )
