"""Packaging an expert and its demonstrations with a manifest that says how they were made.

A packaged directory holds ``expert.zip`` (the SB3 model), ``dataset/`` (the Minari
dataset recorded from it) and ``manifest.json``: environment, algorithm, training
steps and hyperparameters, the expert's mean and std return over the recorded
episodes, the commands that made it, a free-text ``note`` where one was given (why
an algorithm other than the paper's SAC was used, say), and a sha256 of every file.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym

from dgac import _io
from dgac.data import Demonstrations, save_demonstrations
from dgac.data.minari_io import dataset_location
from dgac.data.recording import record_episodes, sb3_policy
from dgac.errors import DgacError
from dgac.experiments.demos.teachers import record_demonstrations
from dgac.experiments.runs.experts import BEST, BEST_STATE, EXPERT, STATE, read_best


def sha256(path: Path) -> str:
    """Hex sha256 of a file."""
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def package_demos(
    *,
    expert_dir: str | Path,
    env_id: str,
    out_dir: str | Path,
    episodes: int = 20,
    seed: int = 0,
    commands: list[str] | None = None,
    note: str | None = None,
    model: str = "final",
    trust_model_file: bool = False,
) -> dict[str, Any]:
    """Record ``episodes`` from ``expert_dir/expert.zip`` and package them in ``out_dir``.

    Args:
        expert_dir: Directory written by ``dgac expert`` (``expert.zip`` and its state).
        env_id: The environment.
        out_dir: Package directory to (re)write.
        episodes: Episodes to record.
        seed: Episode ``i`` resets with seed ``seed + i``.
        commands: The commands that made the package, for the manifest.
        note: A remark for the manifest (e.g. why this algorithm); none if ``None``.
        model: ``final`` (``expert.zip``, the model at the end of training) or ``best``
            (``best.zip``, the best-scoring of ``dgac expert --eval-every``'s evaluations).
        trust_model_file: Load the model with SB3's own loader, which runs code the
            file holds (``--trust-model-file``).

    Returns:
        The manifest.
    """
    expert_dir, out = Path(expert_dir), Path(out_dir)
    if model not in ("final", "best"):
        raise DgacError(f"model must be 'final' or 'best', got {model!r}")
    state = json.loads((expert_dir / STATE).read_text()) if (expert_dir / STATE).exists() else {}
    selection: dict[str, Any] = {}
    if model == "best":
        best = read_best(expert_dir)
        if best is None:
            raise DgacError(
                f"no {BEST} with its {BEST_STATE} in {expert_dir}; train with 'dgac expert --eval-every N' "
                "or package the final model"
            )
        expert = expert_dir / BEST
        selection = {
            "selected": (f"best of {len(best['history'])} deterministic evaluations of {best['episodes']} "
                         f"episodes (seeds {best['seed']}..{best['seed'] + best['episodes'] - 1})"),
            "selected_evaluations": best["history"],
        }
        state = {**state, "num_timesteps": best["best"]["num_timesteps"]}
    else:
        expert = expert_dir / EXPERT
        if not expert.exists():
            raise DgacError(f"no {EXPERT} in {expert_dir}; train one with 'dgac expert --out {expert_dir}'")
    dataset_id = f"dgac/{env_id.lower().replace('-', '_').replace('_v', '-v')}-expert-v0"
    # A package inside Minari's datasets root is refused here, before any episode is recorded.
    dataset_location(out / "dataset", dataset_id)
    env = gym.make(env_id)
    demos = record_episodes(
        sb3_policy(expert, env, trust_model_file=trust_model_file),
        env,
        episodes=episodes,
        seed=seed,
        env_id=env_id,
        metadata={"expert": EXPERT},
    )
    out.mkdir(parents=True, exist_ok=True)
    with _io.atomic_path(out / EXPERT, suffix=".zip") as tmp:
        shutil.copyfile(expert, tmp)
    save_demonstrations(
        demos,
        out / "dataset",
        dataset_id=dataset_id,
        algorithm_name=f"SB3 {state.get('settings', {}).get('algo', 'expert')}",
    )
    settings = state.get("settings", {})
    return _write_manifest(
        out,
        demos,
        env_id=env_id,
        seed=seed,
        commands=commands,
        note=note,
        source={
            "algorithm": settings.get("algo"),
            "training_steps": state.get("num_timesteps"),
            "hyperparameters": settings.get("hyperparams", {}),
            "training_seed": settings.get("seed"),
            **selection,
        },
    )


def package_teacher_demos(
    *,
    teacher: str,
    env_id: str,
    out_dir: str | Path,
    episodes: int = 20,
    seed: int = 0,
    commands: list[str] | None = None,
    note: str | None = None,
) -> dict[str, Any]:
    """Record ``episodes`` by a registered teacher (e.g. the robot's ``ik``) and package them in ``out_dir``.

    The package is ``dataset/`` and ``manifest.json`` (no model: the teacher is code).

    Args:
        teacher: A name in :data:`dgac.experiments.demos.teachers.TEACHERS`.
        env_id: The environment.
        out_dir: Package directory to (re)write.
        episodes: Episodes to record.
        seed: Episode ``i`` resets with seed ``seed + i``.
        commands: The commands that made the package, for the manifest.
        note: A remark for the manifest; none if ``None``.

    Returns:
        The manifest.
    """
    out = Path(out_dir)
    dataset_id = f"dgac/{env_id.split('/')[-1].lower()}-{teacher}-v0"
    dataset_location(out / "dataset", dataset_id)  # refused inside Minari's datasets root before anything is made
    out.mkdir(parents=True, exist_ok=True)
    demos = record_demonstrations(
        env_id, out / "dataset", teacher=teacher, episodes=episodes, seed=seed, dataset_id=dataset_id
    )
    return _write_manifest(out, demos, env_id=env_id, seed=seed, commands=commands, note=note, source={"teacher": teacher})


def _write_manifest(
    out: Path,
    demos: Demonstrations,
    *,
    env_id: str,
    seed: int,
    commands: list[str] | None,
    note: str | None,
    source: dict[str, Any],
) -> dict[str, Any]:
    """Write ``out/manifest.json``: who made the demonstrations, their returns, the commands, every file's sha256."""
    files = sorted(p for p in out.rglob("*") if p.is_file() and p.name != "manifest.json")
    manifest = {
        "env_id": env_id,
        **source,
        "recorded_episodes": demos.num_episodes,
        "recording_seed": seed,
        "recorded_steps": demos.num_transitions,
        "expert_mean_return": demos.metadata["expert_mean_return"],
        "expert_std_return": demos.metadata["expert_std_return"],
        "episode_returns": [round(float(r), 3) for r in demos.episode_returns()],
        "commands": commands or [" ".join(["dgac", *sys.argv[1:]])],
        # Only when given, so the manifests written before the field existed stay as they are.
        **({"note": note} if note is not None else {}),
        "sha256": {str(p.relative_to(out)): sha256(p) for p in files},
    }
    _io.write_json(out / "manifest.json", manifest)
    return manifest
