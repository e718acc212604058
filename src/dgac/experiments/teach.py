"""Pre-training into a target model, and ``teach``: pre-train, then train, in one go."""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

from stable_baselines3.common.base_class import BaseAlgorithm

from dgac import _io
from dgac.algorithms import get_adapter
from dgac.data import Demonstrations, load_demonstrations
from dgac.data.recording import load_sb3_model
from dgac.experiments.evaluation import EvaluationResult, evaluate, make_env
from dgac.experiments.training import EVAL_SEED_OFFSET, TrainResult, TrainSettings, train
from dgac.pretraining import PretrainedNets, PretrainSettings, get_preset, pretrain


def load_for_env(demos_source: str | os.PathLike[str], env_id: str) -> Demonstrations:
    """Load demonstrations and check them against ``env_id``'s spaces and action bounds."""
    env = make_env(env_id)
    try:
        return load_demonstrations(demos_source, env=env)
    finally:
        env.close()


def pretrain_model(
    demos: Demonstrations,
    env_id: str,
    settings: PretrainSettings,
    *,
    algo: str = "ppo",
    progress_bar: bool = False,
    tensorboard_log: str | None = None,
) -> tuple[BaseAlgorithm, PretrainedNets]:
    """Pre-train and return a target-env model initialised with pi' and v' (Algorithm 1, line 10)."""
    nets = pretrain(demos, settings, progress_bar=progress_bar, tensorboard_log=tensorboard_log)
    adapter = get_adapter(algo)
    env = make_env(env_id)
    model = adapter.build(env, nets.hyperparams, nets.policy_kwargs, seed=settings.seed)
    adapter.transfer(model, nets)
    return model, nets


def scratch_model(env_id: str, *, algo: str, preset: str, seed: int) -> BaseAlgorithm:
    """The untrained model that training from scratch would start with."""
    hyperparams = get_preset(preset)
    return get_adapter(algo).build(make_env(env_id), hyperparams, hyperparams.policy_kwargs(), seed=seed)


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
    """Pre-training settings (their ``preset`` and ``seed`` are taken from ``train``)."""
    train: TrainSettings
    """Training settings."""


def teach(
    demos_source: str | os.PathLike[str],
    settings: TeachSettings,
    out_dir: str | os.PathLike[str],
    *,
    progress_bar: bool = False,
) -> TeachResult:
    """Pre-train from ``demos_source``, then train in the target env; resumable.

    ``out_dir/pretrained.zip`` is the pre-trained model (kept, so a rerun skips
    pre-training) and ``out_dir`` is also the run directory of the training phase.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ts = settings.train
    pretrained_path = out / "pretrained.zip"
    if not pretrained_path.exists():
        demos = load_for_env(demos_source, ts.env_id)
        model, _ = pretrain_model(
            demos,
            ts.env_id,
            replace(settings.pretrain, preset=ts.preset, seed=ts.seed),
            algo=ts.algo,
            progress_bar=progress_bar,
            tensorboard_log=str(out / "tb"),
        )
        _io.save_zip(pretrained_path, model.save)
    result = train(ts, out, init=pretrained_path, progress_bar=progress_bar)
    seed = ts.seed + EVAL_SEED_OFFSET
    env = make_env(ts.env_id)
    scratch = evaluate(
        scratch_model(ts.env_id, algo=ts.algo, preset=ts.preset, seed=ts.seed),
        env,
        episodes=ts.eval_episodes,
        seed=seed,
    )
    pretrained = evaluate(load_sb3_model(pretrained_path), env, episodes=ts.eval_episodes, seed=seed)
    return TeachResult(
        pretrained_initial=pretrained, scratch_initial=scratch, train=result, pretrained_path=pretrained_path
    )
