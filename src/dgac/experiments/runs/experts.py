"""Training expert agents with SB3, resumable from checkpoints.

The paper obtains each expert "by training an SAC algorithm until the convergence"
(section 4.1). An expert takes an hour or more here (SB3 SAC runs about 110 env
steps/s on one core), so training checkpoints the model *and* its replay buffer
every ``checkpoint_every`` steps and, when run again on the same directory, resumes
from the last checkpoint instead of starting over.

SAC's deterministic return swings by a third from one checkpoint to the next on
some tasks (Ant-v5 around 500,000 steps), so ``eval_every`` evaluates the policy
as ``dgac package`` will record it (deterministic, episode ``i`` reset with seed
``i``) and keeps the best-scoring model as ``best.zip``; ``dgac package --model
best`` packages that one.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from dgac import _io
from dgac.algorithms.model_files import load_model
from dgac.errors import DgacError
from dgac.experiments.runs import resume
from dgac.experiments.runs.evaluation import evaluate, make_env

BEST = "best.zip"
BEST_STATE = "best.json"
CHECKPOINT = "checkpoint.zip"
REPLAY_BUFFER = "replay_buffer.npz"
EXPERT = "expert.zip"
STATE = "expert_state.json"


def _algorithm_classes() -> dict[str, type[BaseAlgorithm]]:
    # Imported lazily: sb3-contrib is only needed for TQC and ARS.
    from sb3_contrib import ARS, TQC
    from stable_baselines3 import PPO, SAC, TD3

    return {"sac": SAC, "td3": TD3, "tqc": TQC, "ppo": PPO, "ars": ARS}


@dataclass(frozen=True, kw_only=True)
class ExpertSettings:
    """Settings for training one expert."""

    env_id: str
    """Gymnasium id of the task, e.g. ``Hopper-v5``."""
    algo: str = "sac"
    """SB3 algorithm: ``sac`` (the paper's), ``td3``, ``tqc`` or ``ars`` (sb3-contrib) or ``ppo``."""
    policy: str = "MlpPolicy"
    """SB3 policy name: ``MlpPolicy``, or ``LinearPolicy`` for ARS (the ARS paper's linear policy)."""
    steps: int = 300_000
    """Total environment steps to train for (resumed runs count what was done)."""
    seed: int = 0
    """Seed of the algorithm and of the training env."""
    checkpoint_every: int = 25_000
    """Save model and replay buffer every this many env steps."""
    hyperparams: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments for the algorithm's constructor (e.g. ``{"gamma": 0.9999}``)."""
    action_noise: float = 0.0
    """Std of Gaussian exploration noise on actions (TD3 needs it; SB3's default is none)."""
    eval_every: int = 0
    """Evaluate the deterministic policy every this many env steps and keep the best as ``best.zip`` (0: never)."""
    eval_episodes: int = 20
    """Episodes per evaluation; episode ``i`` resets with seed ``i``, as ``dgac package`` records by default."""

    def __post_init__(self) -> None:
        if self.algo not in _algorithm_classes():
            raise DgacError(f"unknown expert algorithm {self.algo!r}; use one of {sorted(_algorithm_classes())}")
        if self.steps <= 0:
            raise DgacError(f"steps must be positive, got {self.steps}")
        if self.checkpoint_every <= 0:
            raise DgacError(f"checkpoint_every must be positive, got {self.checkpoint_every}")
        if self.eval_every < 0:
            raise DgacError(f"eval_every must be 0 (no evaluation) or positive, got {self.eval_every}")
        if self.eval_episodes <= 0:
            raise DgacError(f"eval_episodes must be positive, got {self.eval_episodes}")


class _PeriodicCallback(BaseCallback):
    """Calls :meth:`_fire` once every ``every`` steps.

    At the start of a rollout, the first one at or past each multiple of ``every``:
    there the model is between updates (ARS, for one, evaluates perturbed weights
    inside a rollout), and an algorithm whose steps come in batches cannot skip a
    multiple. (SB3's ``EveryNTimesteps`` fires inside a rollout.)
    """

    def __init__(self, every: int, *, done: int) -> None:
        super().__init__()
        self._every = every
        self._next = (done // every + 1) * every

    def _on_rollout_start(self) -> None:
        if self.num_timesteps >= self._next:
            self._fire()
            self._next = (self.num_timesteps // self._every + 1) * self._every

    def _on_step(self) -> bool:
        return True

    def _fire(self) -> None:
        raise NotImplementedError


class _CheckpointCallback(_PeriodicCallback):
    """Saves model, replay buffer and progress atomically once every ``every`` steps."""

    def __init__(self, out_dir: Path, every: int, settings: ExpertSettings, *, done: int) -> None:
        super().__init__(every, done=done)
        self._out_dir = out_dir
        self._settings = settings

    def _fire(self) -> None:
        save_checkpoint(self.model, self._out_dir, self._settings)


class _BestModelCallback(_PeriodicCallback):
    """Evaluates the policy once every ``eval_every`` steps and keeps the best model.

    Not SB3's ``EvalCallback``: that one keeps its best score in memory and saves in
    place, so a resumed run would replace a better ``best.zip`` with its first
    evaluation, and a kill while saving would leave a broken one. Here the score
    lives in ``best.json`` beside the model, both written atomically, and every
    evaluation is appended to its ``history``.
    """

    def __init__(self, out_dir: Path, settings: ExpertSettings, *, done: int) -> None:
        super().__init__(settings.eval_every, done=done)
        self._out_dir = out_dir
        self._settings = settings
        self._env = make_env(settings.env_id)
        state = _read_best(out_dir)
        # Evaluations past the checkpoint being resumed from are of steps about to be
        # trained again: drop them from the history. A best model among them stays,
        # since it is a model this run did train.
        self._history = [h for h in state.get("history", []) if h["num_timesteps"] <= done]
        self._best = state.get("best")

    def _fire(self) -> None:
        mean = self.evaluate_model(self.model)
        if mean is not None:
            self.model.logger.record("eval/mean_return", mean)

    def evaluate_model(self, model: BaseAlgorithm) -> float | None:
        """Evaluate ``model``, save it as ``best.zip`` if it beats the best so far; its mean return.

        ``None`` (and nothing evaluated) where the history already has its step.
        """
        steps = int(model.num_timesteps)
        if self._history and self._history[-1]["num_timesteps"] == steps:
            return None
        result = evaluate(model, self._env, episodes=self._settings.eval_episodes, seed=0)
        entry = {"num_timesteps": steps, "mean_return": result.mean, "std_return": result.std}
        self._history.append(entry)
        if self._best is None or result.mean > self._best["mean_return"]:
            _io.save_zip(self._out_dir / BEST, model.save)
            self._best = entry
        _io.write_json(
            self._out_dir / BEST_STATE,
            {"episodes": self._settings.eval_episodes, "seed": 0, "best": self._best, "history": self._history},
        )
        return result.mean

    def close(self) -> None:
        self._env.close()


def _read_best(out_dir: Path) -> dict[str, Any]:
    path = out_dir / BEST_STATE
    return json.loads(path.read_text()) if path.exists() else {}


def read_best(out_dir: str | Path) -> dict[str, Any] | None:
    """``best.json`` of an expert directory (the best evaluation and the history), or ``None`` without one."""
    state = _read_best(Path(out_dir))
    return state if state.get("best") is not None and (Path(out_dir) / BEST).exists() else None


def save_checkpoint(model: BaseAlgorithm, out_dir: Path, settings: ExpertSettings) -> None:
    """Write model, replay buffer (off-policy) and a progress file, each atomically."""
    _io.save_zip(out_dir / CHECKPOINT, model.save)
    if isinstance(model, OffPolicyAlgorithm):
        resume.save_replay_buffer(model, out_dir / REPLAY_BUFFER)
    _io.write_json(out_dir / STATE, {"num_timesteps": int(model.num_timesteps), "settings": asdict(settings)})


def train_expert(settings: ExpertSettings, out_dir: str | Path, *, progress_bar: bool = False) -> Path:
    """Train (or resume training) an expert and save it as ``out_dir/expert.zip``.

    Args:
        settings: What to train.
        out_dir: Directory for checkpoints, TensorBoard logs and the final model.
        progress_bar: Show SB3's progress bar.

    Returns:
        Path of the saved expert model.

    Raises:
        DgacError: Another process is writing to ``out_dir``.
    """
    out_dir = Path(out_dir)
    with _io.run_lock(out_dir):
        return _train_expert(settings, out_dir, progress_bar=progress_bar)


def _train_expert(settings: ExpertSettings, out_dir: Path, *, progress_bar: bool) -> Path:
    algo_cls = _algorithm_classes()[settings.algo]
    env = Monitor(gym.make(settings.env_id))
    done = 0
    extra: dict[str, Any] = {}
    if settings.action_noise > 0:
        from stable_baselines3.common.noise import NormalActionNoise

        dim = int(np.prod(env.action_space.shape))
        extra["action_noise"] = NormalActionNoise(np.zeros(dim), settings.action_noise * np.ones(dim))
    model = algo_cls(
        settings.policy,
        env,
        seed=settings.seed,
        tensorboard_log=str(out_dir / "tb"),
        **extra,
        **settings.hyperparams,
    )
    if (out_dir / CHECKPOINT).exists():
        state = json.loads((out_dir / STATE).read_text())
        if state["settings"]["env_id"] != settings.env_id or state["settings"]["algo"] != settings.algo:
            raise DgacError(
                f"{out_dir} holds a checkpoint of {state['settings']['algo']} on {state['settings']['env_id']}; "
                "use another --out directory"
            )
        # Without running code from the zip: the model the settings build supplies
        # what it keeps as pickled objects (schedules, train_freq, action noise).
        model = load_model(out_dir / CHECKPOINT, env=env, algorithm_class=algo_cls, reference=model)
        model.set_env(env)
        model.tensorboard_log = str(out_dir / "tb")
        if isinstance(model, OffPolicyAlgorithm) and (out_dir / REPLAY_BUFFER).exists():
            resume.load_replay_buffer(model, out_dir / REPLAY_BUFFER)
        done = int(model.num_timesteps)
    remaining = settings.steps - done
    best = _BestModelCallback(out_dir, settings, done=done) if settings.eval_every else None
    try:
        if remaining > 0:
            # Evaluation first: a kill between the two then repeats an evaluation, not a checkpoint.
            checkpoint = _CheckpointCallback(out_dir, settings.checkpoint_every, settings, done=done)
            callbacks: list[BaseCallback] = [checkpoint] if best is None else [best, checkpoint]
            model.learn(
                total_timesteps=remaining,
                callback=CallbackList(callbacks),
                reset_num_timesteps=done == 0,
                progress_bar=progress_bar,
                tb_log_name=settings.algo,
            )
            save_checkpoint(model, out_dir, settings)
        if best is not None:
            best.evaluate_model(model)  # the final model too
    finally:
        if best is not None:
            best.close()
    _io.save_zip(out_dir / EXPERT, model.save)
    env.close()
    return out_dir / EXPERT
