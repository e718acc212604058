"""The studio's workspace: every file the studio reads or writes lives under one directory.

The browser never names a path. It names episodes by number, and datasets and runs
by short names that :func:`check_name` accepts (letters, digits, ``-``, ``_``);
:meth:`Workspace.inside` resolves each under the workspace and refuses anything that
would land outside it. Layout::

    WORKSPACE/episodes/<task>/000001.npz     one recorded episode, written atomically
    WORKSPACE/datasets/<name>-v<N>/          dataset/ (Minari) and manifest.json
    WORKSPACE/runs/<name>/                   a teach run (see dgac.studio.jobs)
"""

from __future__ import annotations

import json
import re
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dgac import _io
from dgac.envs import INMOOV_REACH_ID, INMOOV_REACH_MOVING_ID, INMOOV_REACH_MOVING_V0_ID, INMOOV_REACH_V0_ID
from dgac.errors import DgacError
from dgac.robot.teacher import check_action_noise

TASKS: dict[str, str] = {"static": INMOOV_REACH_ID, "moving": INMOOV_REACH_MOVING_ID}
"""Task name shown in the page -> the Gymnasium id the live view runs and new episodes are recorded on."""

ENV_TASKS: dict[str, str] = {
    INMOOV_REACH_ID: "static",
    INMOOV_REACH_MOVING_ID: "moving",
    INMOOV_REACH_V0_ID: "static",
    INMOOV_REACH_MOVING_V0_ID: "moving",
}
"""Every Gymnasium id a studio episode, dataset or run may be on -> its task.

The ``-v0`` ids observe no fingertip; episodes, datasets and runs a studio made on
them keep their id: they are saved, taught, compared and played on it."""

UNLABELLED_ENV: dict[str, str] = {"static": INMOOV_REACH_V0_ID, "moving": INMOOV_REACH_MOVING_V0_ID}
"""The env id of an episode file that names none: the studio recorded only on these before episodes named theirs."""

NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,47}$")
"""What a dataset or run name may be: it names one folder directly inside the workspace."""
_VERSIONED = re.compile(r"^(?P<name>[A-Za-z0-9][A-Za-z0-9_-]{0,47})-v(?P<version>\d{1,6})$")
DATASET_NAMESPACE = "studio"
"""The Minari namespace of the studio's datasets (``studio/<name>-v<N>``)."""


class NotFound(DgacError):
    """A name the client gave that the workspace does not hold (HTTP 404)."""


class Conflict(DgacError):
    """A request that the current state forbids, such as a second teach while one runs (HTTP 409)."""


def check_name(kind: str, name: Any) -> str:
    """``name`` if it is a valid dataset or run name, else a one-line DgacError.

    Args:
        kind: What the name is of, for the message (``"dataset"``, ``"run"``).
        name: The client's value.
    """
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise DgacError(
            f"{kind} name {name!r} is not allowed: use 1-48 letters, digits, '-' or '_', starting with a letter or "
            "digit (it names a folder inside the studio's workspace)"
        )
    return name


def check_task(task: Any) -> str:
    """The Gymnasium id of task ``task`` (``static`` or ``moving``), else a one-line DgacError."""
    if task not in TASKS:
        raise DgacError(f"unknown task {task!r}; choose one of {sorted(TASKS)}")
    return TASKS[task]


@dataclass(frozen=True, kw_only=True)
class EpisodeInfo:
    """What the episode list shows about one recorded episode."""

    id: int
    """Episode number within its task (from 1)."""
    task: str
    """``static`` or ``moving``."""
    env_id: str
    """The Gymnasium id it was recorded on (a key of :data:`ENV_TASKS` whose task is ``task``)."""
    source: str
    """Who acted: ``person``, ``teacher`` (the scripted IK teacher) or ``correction`` (a take-over)."""
    seed: int
    """Seed of the episode's reset."""
    steps: int
    """Transitions recorded."""
    episode_return: float
    """Sum of rewards (minus the fingertip-fruit distance at each step, m)."""
    success: bool
    """Whether the fingertip was within the success distance at the last step."""
    final_distance: float
    """Fingertip-fruit distance at the last step (m)."""
    action_noise: float | None = None
    """Std of the DART noise the env executed the recorded actions with (share of half the action range); None: not stored."""

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise DgacError(f"unknown task {self.task!r} in an episode record")
        if ENV_TASKS.get(self.env_id) != self.task:
            raise DgacError(f"env {self.env_id!r} of a {self.task} episode is not one of {sorted(ENV_TASKS)} for that task")
        if self.source not in ("person", "teacher", "correction"):
            raise DgacError(f"unknown episode source {self.source!r}")
        if self.steps < 1:
            raise DgacError(f"an episode needs at least one step, got {self.steps}")
        if self.action_noise is not None:
            check_action_noise(self.action_noise)

    def as_dict(self) -> dict[str, Any]:
        """The JSON form sent to the page."""
        return {
            "id": self.id,
            "task": self.task,
            "env_id": self.env_id,
            "source": self.source,
            "seed": self.seed,
            "steps": self.steps,
            "return": self.episode_return,
            "success": self.success,
            "final_distance": self.final_distance,
            "action_noise": self.action_noise,
        }


@dataclass(frozen=True, kw_only=True, eq=False)
class RecordedEpisode:
    """One episode's arrays (Minari's layout: ``T + 1`` observations, ``T`` of the rest) and its facts."""

    info: EpisodeInfo
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminated: bool
    truncated: bool


def _read_episode_file(path: Path, arrays: tuple[str, ...]) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """An episode file's metadata and the named arrays (OSError, ValueError or KeyError if it is damaged)."""
    # No pickles: the metadata is a JSON string stored as a plain unicode array.
    with np.load(path, allow_pickle=False) as data:
        return json.loads(str(data["meta"])), {key: np.asarray(data[key]) for key in arrays}


class Workspace:
    """The directory the studio owns.

    Args:
        root: The workspace directory (created if missing).
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).resolve()
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()

    def inside(self, *parts: str) -> Path:
        """``root/parts...``, refused (one-line DgacError) if it resolves outside the workspace."""
        path = self.root.joinpath(*parts).resolve()
        if not path.is_relative_to(self.root):
            raise DgacError(f"{'/'.join(parts)!r} is outside the studio's workspace; name a dataset or run instead")
        return path

    # -- episodes -----------------------------------------------------------------
    def episode_dir(self, task: str) -> Path:
        """Where the episodes of ``task`` are kept."""
        check_task(task)
        return self.inside("episodes", task)

    def add_episode(
        self,
        *,
        task: str,
        env_id: str,
        source: str,
        seed: int,
        observations: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        terminated: bool,
        truncated: bool,
        final_distance: float,
        success: bool,
        action_noise: float | None = None,
        origin: str | None = None,
    ) -> EpisodeInfo:
        """Write one finished episode atomically under the next free number; its :class:`EpisodeInfo`.

        Args:
            task: ``static`` or ``moving``.
            env_id: The Gymnasium id it was recorded on (see :data:`ENV_TASKS`).
            source: ``person``, ``teacher`` or ``correction``.
            seed: Seed of the episode's reset.
            observations: ``T + 1`` observations.
            actions: ``T`` actions.
            rewards: ``T`` rewards.
            terminated: Whether the env ended the episode.
            truncated: Whether it was cut (time limit or Stop).
            final_distance: Fingertip-fruit distance at the last step (m).
            success: Whether that distance was under the success distance.
            action_noise: Std of the DART noise the env executed ``actions`` with (None: not known).
            origin: Where the episode was moved from (a teacher batch's staging file), so that a move
                interrupted after this write is not made twice (:meth:`origins`); None: recorded here.
        """
        directory = self.episode_dir(task)
        with self._lock:
            taken = [int(p.stem) for p in directory.glob("*.npz") if p.stem.isdigit()] if directory.is_dir() else []
            number = max(taken, default=0) + 1
            info = EpisodeInfo(
                id=number,
                task=task,
                env_id=env_id,
                source=source,
                seed=int(seed),
                steps=len(rewards),
                episode_return=float(np.sum(rewards)),
                success=bool(success),
                final_distance=float(final_distance),
                action_noise=None if action_noise is None else float(action_noise),
            )
            meta = {**info.as_dict(), "terminated": bool(terminated), "truncated": bool(truncated)}
            if origin is not None:
                meta["origin"] = origin
            with _io.atomic_path(directory / f"{number:06d}.npz", suffix=".npz") as tmp:
                np.savez(
                    tmp,
                    observations=np.asarray(observations, dtype=np.float32),
                    actions=np.asarray(actions, dtype=np.float32),
                    rewards=np.asarray(rewards, dtype=np.float64),
                    meta=np.array(json.dumps(meta)),
                )
        return info

    def _episode_path(self, task: str, number: Any) -> Path:
        if not isinstance(number, int) or isinstance(number, bool) or not 1 <= number <= 999_999:
            raise DgacError(f"episode number must be an integer from 1 to 999999, got {number!r}")
        path = self.episode_dir(task) / f"{number:06d}.npz"
        if not path.is_file():
            raise NotFound(f"there is no {task} episode {number}; pick one from the episode list")
        return path

    def load_episode(self, task: str, number: int) -> RecordedEpisode:
        """The episode ``number`` of ``task`` (NotFound if there is none)."""
        path = self._episode_path(task, number)
        try:
            meta, arrays = _read_episode_file(path, ("observations", "actions", "rewards"))
        except (OSError, ValueError, KeyError) as exc:
            raise DgacError(f"the episode file {path.name} of task {task} is damaged ({exc}); delete it") from exc
        info = EpisodeInfo(
            id=int(meta["id"]),
            task=meta["task"],
            env_id=meta.get("env_id", UNLABELLED_ENV.get(meta["task"], "")),
            source=meta["source"],
            seed=int(meta["seed"]),
            steps=int(meta["steps"]),
            episode_return=float(meta["return"]),
            success=bool(meta["success"]),
            final_distance=float(meta["final_distance"]),
            action_noise=None if meta.get("action_noise") is None else float(meta["action_noise"]),
        )
        return RecordedEpisode(
            info=info,
            terminated=bool(meta["terminated"]),
            truncated=bool(meta["truncated"]),
            **arrays,
        )

    def episodes(self, task: str) -> list[EpisodeInfo]:
        """The recorded episodes of ``task``, oldest first."""
        directory = self.episode_dir(task)
        if not directory.is_dir():
            return []
        numbers = sorted(int(p.stem) for p in directory.glob("*.npz") if p.stem.isdigit())
        return [self.load_episode(task, number).info for number in numbers]

    def origins(self, task: str) -> set[str]:
        """The ``origin`` of every episode of ``task`` that was moved in with one (see :meth:`add_episode`)."""
        directory = self.episode_dir(task)
        found: set[str] = set()
        for path in directory.glob("*.npz") if directory.is_dir() else []:
            try:
                origin = _read_episode_file(path, ())[0].get("origin")
            except (OSError, ValueError, KeyError):
                continue  # a damaged file is reported where it is listed
            if isinstance(origin, str):
                found.add(origin)
        return found

    def delete_episode(self, task: str, number: int) -> None:
        """Remove one recorded episode."""
        self._episode_path(task, number).unlink()

    # -- datasets -----------------------------------------------------------------
    def dataset_dir(self, versioned: Any) -> Path:
        """The folder of dataset ``name-vN`` (NotFound if it does not exist)."""
        if not isinstance(versioned, str) or not _VERSIONED.match(versioned):
            raise DgacError(
                f"dataset {versioned!r} is not a studio dataset name; pick one of the saved datasets (NAME-vN)"
            )
        path = self.inside("datasets", versioned)
        if not (path / "manifest.json").is_file():
            raise NotFound(f"there is no dataset {versioned!r} in the workspace; save one first")
        return path

    def next_dataset_version(self, name: str) -> int:
        """The version the next dataset called ``name`` gets (0 for the first)."""
        check_name("dataset", name)
        versions = [
            int(match["version"])
            for path in self.inside("datasets").glob(f"{name}-v*")
            if (match := _VERSIONED.match(path.name)) and match["name"] == name
        ] if self.inside("datasets").is_dir() else []
        return max(versions, default=-1) + 1

    def datasets(self) -> list[dict[str, Any]]:
        """The saved datasets' manifests (with their ``name``), newest first."""
        root = self.inside("datasets")
        if not root.is_dir():
            return []
        found = []
        for path in root.iterdir():
            manifest = path / "manifest.json"
            if _VERSIONED.match(path.name) and manifest.is_file():
                try:
                    found.append({"name": path.name, **json.loads(manifest.read_text())})
                except ValueError:
                    continue
        return sorted(found, key=lambda m: m.get("created", 0), reverse=True)

    # -- runs ---------------------------------------------------------------------
    def run_dir(self, name: Any) -> Path:
        """The folder of run ``name`` (may not exist yet)."""
        return self.inside("runs", check_name("run", name))


def save_dataset(workspace: Workspace, *, name: str, task: str, numbers: list[int]) -> dict[str, Any]:
    """Write the chosen episodes of ``task`` as the Minari dataset ``studio/<name>-v<N>`` with a manifest.

    The dataset is on the env the episodes were recorded on (all must share it).
    The dataset folder is ``datasets/<name>-v<N>/`` holding ``dataset/`` (what
    ``dgac teach --demos`` reads) and ``manifest.json`` (who acted, the returns, a
    sha256 of every file). Each save takes the next free version, so a dataset once
    written never changes.

    Args:
        workspace: The studio's workspace.
        name: Dataset name (see :func:`check_name`).
        task: ``static`` or ``moving``.
        numbers: The episodes to include, at least one.

    Returns:
        The manifest, with ``name`` (``<name>-v<N>``).
    """
    import time

    from dgac.data import Demonstrations, Episode, save_demonstrations
    from dgac.experiments.demos.packaging import sha256
    from dgac.experiments.runs.evaluation import make_env

    check_name("dataset", name)
    check_task(task)
    if not isinstance(numbers, list) or not numbers:
        raise DgacError("choose at least one episode to save (tick it in the episode list)")
    if len(set(numbers)) != len(numbers):
        raise DgacError(f"episode numbers repeat in {numbers}; choose each episode once")
    recorded = [workspace.load_episode(task, number) for number in numbers]
    env_ids = sorted({ep.info.env_id for ep in recorded})
    if len(env_ids) > 1:
        groups = "; ".join(
            f"{', '.join(str(ep.info.id) for ep in recorded if ep.info.env_id == e)} on {e}" for e in env_ids
        )
        raise DgacError(
            f"the chosen episodes were recorded on {len(env_ids)} envs whose observations differ ({groups}); "
            "a dataset holds one: untick one group"
        )
    env_id = env_ids[0]
    env = make_env(env_id)
    try:
        observation_space, action_space = env.observation_space, env.action_space
    finally:
        env.close()
    episodes = tuple(
        Episode(
            index=i,
            observations=ep.observations,
            actions=ep.actions,
            rewards=ep.rewards,
            terminations=np.concatenate([np.zeros(len(ep.rewards) - 1, bool), [ep.terminated]]),
            truncations=np.concatenate([np.zeros(len(ep.rewards) - 1, bool), [ep.truncated and not ep.terminated]]),
        )
        for i, ep in enumerate(recorded)
    )
    returns = np.array([ep.info.episode_return for ep in recorded])
    sources = sorted({ep.info.source for ep in recorded})
    noises = {ep.info.action_noise for ep in recorded}
    # One value, as ``dgac record`` stores it, when the episodes share it; each episode's is in the manifest.
    noise_meta = {"action_noise": noises.pop()} if len(noises) == 1 and None not in noises else {}
    demos = Demonstrations(
        episodes=episodes,
        observation_space=observation_space,
        action_space=action_space,
        env_id=env_id,
        metadata={
            "teacher": "studio",
            "sources": sources,
            "studio_episodes": numbers,
            "expert_mean_return": float(returns.mean()),
            "expert_std_return": float(returns.std()),
            "episodes": len(episodes),
            **noise_meta,
        },
    )
    with workspace._lock:
        version = workspace.next_dataset_version(name)
        versioned = f"{name}-v{version}"
        out = workspace.inside("datasets", versioned)
        # Claim the version at once so that a concurrent save takes the next one.
        out.mkdir(parents=True)
    dataset_id = f"{DATASET_NAMESPACE}/{versioned}"
    try:
        save_demonstrations(demos, out / "dataset", dataset_id=dataset_id, algorithm_name="dgac studio demonstrations")
    except BaseException:
        import shutil

        shutil.rmtree(out, ignore_errors=True)
        raise
    files = sorted(p for p in out.rglob("*") if p.is_file())
    manifest = {
        "dataset_id": dataset_id,
        "env_id": env_id,
        "task": task,
        "teacher": "studio",
        "sources": {source: sum(ep.info.source == source for ep in recorded) for source in sources},
        "studio_episodes": numbers,
        "recorded_episodes": len(episodes),
        "recorded_steps": int(sum(len(ep.rewards) for ep in recorded)),
        "successes": int(sum(ep.info.success for ep in recorded)),
        "expert_mean_return": float(returns.mean()),
        "expert_std_return": float(returns.std()),
        "episode_returns": [round(float(r), 3) for r in returns],
        "episode_seeds": [ep.info.seed for ep in recorded],
        "episode_action_noise": [ep.info.action_noise for ep in recorded],
        "created": time.time(),
        "sha256": {str(p.relative_to(out)): sha256(p) for p in files},
    }
    _io.write_json(out / "manifest.json", manifest)
    return {"name": versioned, **manifest}


def finite_or_none(value: Any) -> float | None:
    """``value`` as a float, or None where it is missing or not finite (JSON has no NaN)."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if np.isfinite(number) else None
