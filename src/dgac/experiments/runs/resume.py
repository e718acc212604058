"""What a checkpoint needs beyond the model zip, so that a resumed run continues exactly.

SB3's ``save`` keeps the weights, the optimisers and the counters. A run resumed
from that alone differs from the uninterrupted one: the random generators start
over, the training env starts a new episode and an off-policy model's replay
buffer is gone. This module captures the rest as plain data (JSON and ``npz``
arrays, never pickle, so a run directory holds no code):

- the global random generators that SB3 draws from (torch for the policy's
  actions, numpy for minibatches and replay samples, ``random``) and the action
  space's (off-policy warm-up actions);
- the training env's episode in progress, as the generator state and seed of its
  reset and the actions taken since: replaying them on a fresh env rebuilds its
  exact state, whatever the env (MuJoCo, PyBullet, classic control), because
  stepping an env is deterministic given its reset and its actions;
- SB3's per-rollout flags (``_last_episode_starts``, ``_episode_num``) and the
  number of episodes in the monitor file, which the resume cuts back to.
"""

from __future__ import annotations

import base64
import random
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from dgac import _io
from dgac.errors import DgacError


class EpisodeLog(gym.Wrapper):
    """Remembers how the episode in progress started and the actions taken since, so it can be replayed.

    The outermost wrapper of the training env, so that a replay passes through SB3's
    Monitor and the time limit as the original steps did.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.reset_seed: int | None = None
        self.rng_before_reset: dict[str, Any] | None = None
        self.actions: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        generator = self.env.unwrapped._np_random  # None until the env's first seeding
        self.rng_before_reset = None if generator is None else generator.bit_generator.state
        self.reset_seed = seed
        self.actions = []
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        self.actions.append(np.array(action, copy=True))
        return self.env.step(action)

    def state(self) -> dict[str, Any]:
        """The episode in progress as JSON-able data."""
        return {
            "reset_seed": self.reset_seed,
            "rng_before_reset": self.rng_before_reset,
            "actions": [a.tolist() for a in self.actions],
            "action_dtype": str(self.actions[0].dtype) if self.actions else None,
        }

    def replay(self, state: dict[str, Any]) -> Any:
        """Rebuild the episode ``state`` describes on this (fresh) env; returns its current observation."""
        if state["reset_seed"] is None:
            if state["rng_before_reset"] is None:
                raise DgacError("the checkpoint's training episode started unseeded and cannot be replayed")
            self.env.unwrapped.np_random = _generator(state["rng_before_reset"])
        obs, _ = self.reset(seed=state["reset_seed"])
        for action in state["actions"]:
            obs, _, terminated, truncated, _ = self.step(np.asarray(action, dtype=state["action_dtype"]))
            if terminated or truncated:
                raise DgacError(
                    "replaying the checkpoint's training episode ended it early: the env is not deterministic"
                )
        return obs


def _generator(state: dict[str, Any]) -> np.random.Generator:
    bit_generator = getattr(np.random, state["bit_generator"], None)
    if bit_generator is None:
        raise DgacError(f"unknown numpy bit generator {state['bit_generator']!r} in the checkpoint")
    generator = np.random.Generator(bit_generator())
    generator.bit_generator.state = state
    return generator


def _episode_log(model: BaseAlgorithm) -> EpisodeLog:
    env = model.get_env()
    if env is None or env.num_envs != 1 or not hasattr(env, "envs") or not isinstance(env.envs[0], EpisodeLog):
        raise DgacError("a resumable run trains on one env wrapped in EpisodeLog")
    return env.envs[0]


def capture(model: BaseAlgorithm, *, monitor_episodes: int) -> dict[str, Any]:
    """The state beyond ``model.save`` that resuming at ``model.num_timesteps`` needs, as JSON-able data."""
    numpy_state = np.random.get_state()
    python_state = random.getstate()
    space_rng = model.action_space._np_random
    state: dict[str, Any] = {
        "timesteps": int(model.num_timesteps),
        "torch_rng": base64.b64encode(torch.get_rng_state().numpy().tobytes()).decode("ascii"),
        "numpy_rng": [numpy_state[0], numpy_state[1].tolist(), *numpy_state[2:]],
        "python_rng": [python_state[0], list(python_state[1]), python_state[2]],
        "action_space_rng": None if space_rng is None else space_rng.bit_generator.state,
        "episode": _episode_log(model).state(),
        "episode_num": int(model._episode_num),
        "monitor_episodes": monitor_episodes,
    }
    if model._last_episode_starts is not None:
        state["last_episode_starts"] = np.asarray(model._last_episode_starts, dtype=bool).tolist()
    return state


def restore(model: BaseAlgorithm, state: dict[str, Any]) -> None:
    """Put ``model`` (loaded from the checkpoint, its env set) where the run was when ``state`` was captured.

    Replays the training episode, so the next ``learn(reset_num_timesteps=False)``
    goes on from its last observation instead of resetting the env.
    """
    if int(model.num_timesteps) != state["timesteps"]:
        raise DgacError(
            f"the checkpoint's model is at {model.num_timesteps} steps, its state at {state['timesteps']}; "
            "delete the run directory to start over"
        )
    obs = _episode_log(model).replay(state["episode"])
    model._last_obs = np.asarray(obs)[None]
    if "last_episode_starts" in state:
        model._last_episode_starts = np.asarray(state["last_episode_starts"], dtype=bool)
    model._episode_num = state["episode_num"]
    # The generators last, after everything above that may draw from them.
    torch.set_rng_state(torch.from_numpy(np.frombuffer(base64.b64decode(state["torch_rng"]), dtype=np.uint8).copy()))
    kind, keys, pos, has_gauss, cached = state["numpy_rng"]
    np.random.set_state((kind, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached))
    version, internal, gauss = state["python_rng"]
    random.setstate((version, tuple(internal), gauss))
    if state["action_space_rng"] is not None:
        model.action_space._np_random = _generator(state["action_space_rng"])


REPLAY_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
"""The arrays of SB3's ``ReplayBuffer`` that a checkpoint keeps (with ``pos`` and ``full``)."""


def save_replay_buffer(model: OffPolicyAlgorithm, path: Path) -> None:
    """Write ``model``'s replay buffer as plain arrays (``npz``, no pickle), atomically.

    Only the filled part is written, so an early checkpoint of a 1,000,000-transition
    buffer stays small.
    """
    buffer = _plain_buffer(model)
    filled = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {name: getattr(buffer, name)[:filled] for name in REPLAY_FIELDS if getattr(buffer, name) is not None}
    arrays["pos"] = np.asarray(buffer.pos)
    arrays["full"] = np.asarray(buffer.full)
    with _io.atomic_path(path, suffix=".npz") as tmp:
        with tmp.open("wb") as handle:
            np.savez(handle, **arrays)


def load_replay_buffer(model: OffPolicyAlgorithm, path: Path) -> None:
    """Fill ``model``'s (empty) replay buffer from :func:`save_replay_buffer`'s file, checking every array."""
    buffer = _plain_buffer(model)
    try:
        with np.load(path, allow_pickle=False) as saved:
            arrays = {name: saved[name] for name in saved.files}
    except (OSError, ValueError) as exc:
        raise DgacError(
            f"cannot read the replay buffer {path}: {exc}; delete the run directory to start over"
        ) from None
    pos, full = int(arrays.pop("pos", -1)), bool(arrays.pop("full", False))
    filled = buffer.buffer_size if full else pos
    if not 0 <= pos <= buffer.buffer_size:
        raise DgacError(f"the replay buffer {path} has position {pos}, outside 0..{buffer.buffer_size}")
    for name in REPLAY_FIELDS:
        target = getattr(buffer, name)
        if target is None:
            continue
        array = arrays.get(name)
        if array is None or array.shape != (filled, *target.shape[1:]) or array.dtype != target.dtype:
            got = None if array is None else f"{array.shape} {array.dtype}"
            raise DgacError(
                f"the replay buffer {path} has {name} {got}, the model needs {(filled, *target.shape[1:])} "
                f"{target.dtype}; delete the run directory to start over"
            )
        target[:filled] = array
    buffer.pos, buffer.full = pos, full


def _plain_buffer(model: OffPolicyAlgorithm) -> ReplayBuffer:
    buffer = model.replay_buffer
    if type(buffer) is not ReplayBuffer:
        raise DgacError(f"checkpoints keep SB3's ReplayBuffer only, this model has a {type(buffer).__name__}")
    return buffer
