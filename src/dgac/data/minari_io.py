"""Reading and writing demonstrations as Minari datasets (hdf5).

The on-disk format is Minari's own, so that any Minari dataset can be used and ours
open in Minari's tools. A dataset is a directory holding ``data/main_data.hdf5`` and
``data/metadata.json``. We write through the public
``minari.create_dataset_from_buffers`` (which needs no jax, unlike
``minari.DataCollector``) into a temporary datasets root and then move the result
into place, so that the target directory is either the complete new dataset or
untouched.

Minari's local datasets root (``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``)
holds each dataset at ``ROOT/<id>``, its id being ``namespace/name-vN`` (the
namespace optional, and of any depth, as in ``mujoco/hopper/expert-v0``).
``minari.list_local_datasets`` takes every folder there that holds ``data/`` for a
dataset named by its path, and fails on one whose path is no such id, so a dataset
we write inside the root always sits at its id (:func:`dataset_location`).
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
# Minari's id grammar (minari.dataset.minari_dataset.DATASET_ID_RE) with the version
# required: Minari's listing and sorting fail on an id without one. Its namespace is
# one segment of two or more characters, or several segments.
_DATASET_ID = re.compile(
    r"^(?:(?P<namespace>[\w-]+(?:/[\w-]+)+|[\w-]{2,})/)?(?P<name>[\w-]+?)-v(?P<version>\d+)$"
)
_ID_FORM = "use the form 'name-v0' or 'namespace/name-v0' (letters, digits, '_', '-'; a namespace may have levels, as in 'mujoco/hopper/expert-v0')"


def parse_dataset_id(dataset_id: str) -> tuple[str | None, str, int]:
    """Split a Minari dataset id ``[namespace/]name-vN`` into its namespace, name and version.

    Raises:
        DgacError: ``dataset_id`` is no such id.
    """
    match = _DATASET_ID.match(dataset_id)
    if match is None:
        raise DgacError(f"invalid dataset id {dataset_id!r}; {_ID_FORM}")
    return match["namespace"], match["name"], int(match["version"])


def is_dataset_id(text: str) -> bool:
    """Whether ``text`` has the form of a Minari dataset id (:func:`parse_dataset_id`)."""
    return _DATASET_ID.match(text) is not None


def dataset_id_for(out_dir: str | os.PathLike[str]) -> str:
    """Derive a valid Minari dataset id (``name-vN``) from a directory name."""
    name = re.sub(r"[^\w-]+", "-", Path(out_dir).name).strip("-") or "demos"
    return name if _DATASET_ID.match(name) else f"{name}-v0"


def datasets_root() -> Path:
    """Minari's local datasets root: ``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``.

    The rule of ``minari.storage.get_dataset_path``, which also creates the root; this
    only names it, so that reading or checking a path leaves the home directory alone.
    """
    configured = os.environ.get("MINARI_DATASETS_PATH")
    return Path(configured if configured is not None else os.path.join(os.path.expanduser("~"), ".minari", "datasets"))


def dataset_location(
    out_dir: str | os.PathLike[str] | None, dataset_id: str | None
) -> tuple[Path, str]:
    """Where a new dataset goes and the id it gets, from an output directory, an id, or both.

    An id alone places the dataset in Minari's datasets root, at ``ROOT/<id>``, where
    ``minari.load_dataset(id)`` finds it. A directory outside the root is used as it
    is, its id derived from its name unless given. A directory inside the root must be
    ``ROOT/<id>``, the only place Minari reads a dataset from (elsewhere there,
    ``minari.list_local_datasets`` skips it or fails).

    Args:
        out_dir: Dataset directory to write, or ``None`` for ``ROOT/<dataset_id>``.
        dataset_id: Minari id ``[namespace/]name-vN``, or ``None`` to derive it from ``out_dir``.

    Returns:
        The dataset directory and its id.

    Raises:
        DgacError: Neither is given, the id is invalid, or a directory inside the
            root is not at its id.
    """
    if dataset_id is not None:
        parse_dataset_id(dataset_id)
    root = datasets_root()
    if out_dir is None:
        if dataset_id is None:
            raise DgacError(
                "say where the dataset goes: a dataset directory (--out DIR), or a Minari id "
                f"(--dataset-id namespace/name-v0), which writes it to Minari's datasets root {root}"
            )
        return root / dataset_id, dataset_id
    out = Path(out_dir)
    try:
        inside = out.resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return out, dataset_id or dataset_id_for(out)
    if dataset_id is None:
        if not is_dataset_id(inside):
            raise DgacError(
                f"{out} lies in Minari's datasets root {root}, where a dataset's folder is its id "
                f"(namespace/name-vN) and {inside!r} is none; write to {root / dataset_id_for(out)}, "
                "or give the id alone ('dgac record --dataset-id ID' without --out) to place it there"
            )
        return out, inside
    if inside != dataset_id:
        raise DgacError(
            f"{out} lies in Minari's datasets root {root}, where the dataset {dataset_id!r} belongs at "
            f"{root / dataset_id}; write it there ('dgac record --dataset-id {dataset_id}' without --out) "
            "or outside the root"
        )
    return out, dataset_id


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
    out_dir: str | os.PathLike[str] | None = None,
    *,
    dataset_id: str | None = None,
    algorithm_name: str | None = None,
    description: str | None = None,
) -> Path:
    """Write ``demos`` as a Minari dataset at ``out_dir`` (replacing it atomically).

    Args:
        demos: The demonstrations.
        out_dir: Dataset directory to create; ``None`` for Minari's datasets root,
            ``ROOT/<dataset_id>`` (:func:`dataset_location`).
        dataset_id: Minari id ``[namespace/]name-vN``; derived from the directory
            name if omitted.
        algorithm_name: Stored in Minari's metadata (e.g. ``"SB3-SAC expert"``).
        description: Stored in Minari's metadata.

    Returns:
        The dataset directory.
    """
    import minari
    from minari.data_collector import EpisodeBuffer

    out_dir, dataset_id = dataset_location(out_dir, dataset_id)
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
            Minari dataset id ``[namespace/]name-vN`` found in Minari's datasets root
            (:func:`datasets_root`; a path that exists is taken first), or a
            ``minari.MinariDataset`` of all its episodes (:func:`dataset_on_disk`).

    Raises:
        DgacError: None of these holds a dataset; for an id that is not local, the
            message says to download it first (``minari download ID``).
    """
    source = dataset_on_disk(source)
    path = Path(source)
    text = str(source)
    candidates = [path / "data", path]
    if not path.is_absolute():
        candidates.append(datasets_root() / text / "data")
    for candidate in candidates:
        if (candidate / "main_data.hdf5").is_file() and (candidate / "metadata.json").is_file():
            return candidate
    if is_dataset_id(text) and not path.exists():
        raise DgacError(
            f"no dataset {text!r}: no such directory, nor a local Minari dataset in {datasets_root()}; "
            f"if it is a remote Minari dataset, download it first with 'minari download {text}'"
        )
    packaged = path / "dataset" / "data"
    hint = f"; did you mean {path / 'dataset'} (a packaged dataset)?" if (packaged / "main_data.hdf5").is_file() else (
        "; pass a dataset directory written by 'dgac record' or a local Minari id"
    )
    raise DgacError(
        f"no Minari dataset at {text!r} (looked for data/main_data.hdf5 and data/metadata.json there and "
        f"in Minari's datasets root){hint}"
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
