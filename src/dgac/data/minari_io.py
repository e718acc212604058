"""Reading and writing demonstrations as Minari datasets (hdf5).

The on-disk format is Minari's own, so that any Minari dataset can be used and ours
open in Minari's tools. A dataset is a directory holding ``data/main_data.hdf5`` and
``data/metadata.json``. We write through the public
``minari.create_dataset_from_buffers`` (which needs no jax) into a temporary
datasets root and then move the result into place, so that the target directory is
either the complete new dataset or untouched.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from dgac import _io
from dgac.data.demonstrations import Demonstrations, Episode
from dgac.errors import DgacError

if TYPE_CHECKING:
    import minari

_METADATA_KEY = "dgac"
# Minari's own id grammar (minari.dataset.minari_dataset.DATASET_ID_RE): no dots.
_DATASET_ID = re.compile(r"^(?:[\w-]+/)?[\w-]+-v\d+$")


def dataset_id_for(out_dir: str | os.PathLike[str]) -> str:
    """Derive a valid Minari dataset id (``name-vN``) from a directory name."""
    name = re.sub(r"[^\w-]+", "-", Path(out_dir).name).strip("-") or "demos"
    return name if _DATASET_ID.match(name) else f"{name}-v0"


@contextlib.contextmanager
def _minari_root(root: Path) -> Iterator[None]:
    # Minari picks its datasets root from this variable only; restore it afterwards.
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def save_demonstrations(
    demos: Demonstrations,
    out_dir: str | os.PathLike[str],
    *,
    dataset_id: str | None = None,
    algorithm_name: str | None = None,
    description: str | None = None,
) -> Path:
    """Write ``demos`` as a Minari dataset at ``out_dir`` (replacing it atomically).

    Args:
        demos: The demonstrations.
        out_dir: Dataset directory to create.
        dataset_id: Minari id; derived from the directory name if omitted.
        algorithm_name: Stored in Minari's metadata (e.g. ``"SB3-SAC expert"``).
        description: Stored in Minari's metadata.

    Returns:
        ``out_dir`` as a path.
    """
    import minari
    from minari.data_collector import EpisodeBuffer

    out_dir = Path(out_dir)
    dataset_id = dataset_id or dataset_id_for(out_dir)
    if not _DATASET_ID.match(dataset_id):
        raise DgacError(f"invalid dataset id {dataset_id!r}; use the form 'name-v0' or 'namespace/name-v0'")
    buffers = [
        EpisodeBuffer(
            id=i,
            observations=ep.observations.astype(demos.observation_space.dtype),
            actions=ep.actions.astype(demos.action_space.dtype),
            rewards=ep.rewards.tolist(),
            terminations=ep.terminations.tolist(),
            truncations=ep.truncations.tolist(),
        )
        for i, ep in enumerate(demos.episodes)
    ]
    env_spec: Any = None
    if demos.env_id is not None:
        try:
            env_spec = gym.spec(demos.env_id)
        except gym.error.Error:
            env_spec = None
    with _io.atomic_dir(out_dir) as tmp_root, _minari_root(tmp_root), warnings.catch_warnings():
        # Minari warns about every optional metadata field left empty (author, ...).
        warnings.simplefilter("ignore", UserWarning)
        minari.create_dataset_from_buffers(
            dataset_id=dataset_id,
            buffer=buffers,
            env=env_spec,
            observation_space=demos.observation_space,
            action_space=demos.action_space,
            algorithm_name=algorithm_name,
            description=description or f"dgac demonstrations: {json.dumps(demos.metadata, sort_keys=True)}",
        )
        built = tmp_root / dataset_id
        data_dir = tmp_root / "data"
        os.replace(built / "data", data_dir)
        # Our own facts (e.g. the expert's return) ride in Minari's metadata.json.
        metadata_file = data_dir / "metadata.json"
        metadata = json.loads(metadata_file.read_text())
        metadata[_METADATA_KEY] = {"env_id": demos.env_id, **demos.metadata}
        metadata_file.write_text(json.dumps(metadata, indent=2, sort_keys=True, default=_json_default))
        # Drop what else Minari wrote in its root (the emptied dataset directory,
        # namespace metadata): the dataset directory holds only data/.
        for leftover in tmp_root.iterdir():
            if leftover != data_dir:
                shutil.rmtree(leftover) if leftover.is_dir() else leftover.unlink()
    return out_dir


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def dataset_on_disk(source: str | os.PathLike[str] | minari.MinariDataset | Demonstrations) -> str:
    """Where a dataset lies on disk, for what reads it again later (a replay buffer, a resumed run, a digest).

    Args:
        source: A path or Minari id (returned as it is), or a ``minari.MinariDataset``
            of all its stored episodes (its ``data`` directory).

    Raises:
        DgacError: ``source`` has no single place on disk (loaded demonstrations, a
            filtered ``minari.MinariDataset``).
    """
    if isinstance(source, (str, os.PathLike)):
        return os.fspath(source)
    storage = getattr(source, "storage", None)
    indices = getattr(source, "episode_indices", None)
    if storage is not None and indices is not None and len(indices) == storage.total_episodes:
        return os.fspath(storage.data_path)
    raise DgacError(
        f"this needs the dataset on disk, and a {type(source).__name__} "
        f"{'of some of its episodes ' if storage is not None else ''}has no single place there; "
        "save it with dgac.data.save_demonstrations and pass its directory"
    )


def resolve_dataset_path(source: str | os.PathLike[str] | minari.MinariDataset) -> Path:
    """Find the ``data`` directory of a dataset given as a path, a local Minari id or an open Minari dataset.

    Args:
        source: A dataset directory (holding ``data/``), its ``data/`` directory, a
            Minari dataset id found under ``MINARI_DATASETS_PATH``, or a
            ``minari.MinariDataset`` of all its episodes (:func:`dataset_on_disk`).
    """
    source = dataset_on_disk(source)
    path = Path(source)
    candidates = [path / "data", path]
    if not path.is_absolute():
        from minari.storage.datasets_root_dir import get_dataset_path

        candidates.append(Path(get_dataset_path(str(source))) / "data")
    for candidate in candidates:
        if (candidate / "main_data.hdf5").is_file() and (candidate / "metadata.json").is_file():
            return candidate
    raise DgacError(
        f"no Minari dataset at {str(source)!r} (looked for data/main_data.hdf5 and data/metadata.json there and "
        "under MINARI_DATASETS_PATH); pass a dataset directory written by 'dgac record' or a local Minari id"
    )


def dataset_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 over a dataset directory's files (relative names and contents, sorted)."""
    path = Path(path)
    digest = hashlib.sha256()
    for file in sorted(p for p in path.rglob("*") if p.is_file()):
        digest.update(file.relative_to(path).as_posix().encode() + b"\0")
        digest.update(hashlib.sha256(file.read_bytes()).digest())
    return digest.hexdigest()


def load_demonstrations(
    source: str | os.PathLike[str] | minari.MinariDataset | Demonstrations,
    *,
    env: gym.Env | None = None,
    allow_env_mismatch: bool = False,
) -> Demonstrations:
    """Load and validate a Minari dataset.

    Args:
        source: Dataset directory or local Minari id (see :func:`resolve_dataset_path`),
            an open ``minari.MinariDataset`` (its episodes, filtered ones included),
            or demonstrations already loaded (returned as they are, checked against ``env``).
        env: If given, the dataset must match this environment's spaces and bounds,
            and have been recorded in it (where it records its env id).
        allow_env_mismatch: Accept a dataset recorded in another env whose spaces match.

    Returns:
        The validated demonstrations.

    Raises:
        DgacError: The dataset is missing, unreadable or invalid (one line saying why).
    """
    import minari

    if isinstance(source, Demonstrations):
        if env is not None:
            source.check_compatible(env, allow_env_mismatch=allow_env_mismatch)
        return source
    given = source if isinstance(source, minari.MinariDataset) else None
    if given is None and not isinstance(source, (str, os.PathLike)):
        raise DgacError(
            f"a dataset is a directory, a local Minari id, a minari.MinariDataset or Demonstrations; "
            f"got a {type(source).__name__}"
        )
    data_path = Path(given.storage.data_path) if given is not None else resolve_dataset_path(source)
    try:
        dataset = given if given is not None else minari.MinariDataset(data_path)
        raw_episodes = list(dataset.iterate_episodes())
        observation_space = dataset.observation_space
        action_space = dataset.action_space
        metadata = json.loads((data_path / "metadata.json").read_text())
    except DgacError:
        raise
    except Exception as exc:  # h5py/Minari raise many types for a damaged file
        first_line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DgacError(f"cannot read the Minari dataset at {data_path}: {first_line}") from exc
    ours = metadata.get(_METADATA_KEY, {})
    env_id = ours.pop("env_id", None) if isinstance(ours, dict) else None
    if env_id is None and metadata.get("env_spec"):
        with contextlib.suppress(Exception):
            env_id = json.loads(metadata["env_spec"]).get("id")
    if not raw_episodes:
        raise DgacError(f"the dataset at {data_path} has no episodes; record at least one episode")
    episodes = []
    for i, ep in enumerate(raw_episodes):
        if not isinstance(ep.observations, np.ndarray) or not isinstance(ep.actions, np.ndarray):
            raise DgacError(
                f"episode {i} of {data_path} has dict or tuple observations or actions; dgac needs Box spaces"
            )
        episodes.append(
            Episode(
                index=i,
                observations=ep.observations,
                actions=ep.actions,
                rewards=ep.rewards,
                terminations=ep.terminations,
                truncations=ep.truncations,
            )
        )
    demos = Demonstrations(
        episodes=tuple(episodes),
        observation_space=observation_space,
        action_space=action_space,
        env_id=env_id,
        metadata=ours if isinstance(ours, dict) else {},
    )
    if env is not None:
        demos.check_compatible(env, allow_env_mismatch=allow_env_mismatch)
    return demos
