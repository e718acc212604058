"""The demonstrations shipped in ``data/demos``: intact, consistent with their manifests, above issue 3's bars."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from dgac.data import load_demonstrations
from dgac.errors import DgacError
from dgac.experiments.runs.evaluation import make_env

DEMOS = Path(__file__).resolve().parents[2] / "data" / "demos"
# Issue 3's bar on the expert's mean return over its 20 recorded episodes.
EXPERT_BARS = {
    "Ant-v5": 2500.0, "HalfCheetah-v5": 5000.0, "Hopper-v5": 2500.0,
    "Humanoid-v5": 2500.0, "Swimmer-v5": 100.0, "Walker2d-v5": 3000.0,
}  # fmt: skip
MANIFESTS = sorted(DEMOS.rglob("manifest.json"))


def test_every_mujoco_task_ships_demonstrations() -> None:
    shipped = {json.loads(p.read_text())["env_id"] for p in MANIFESTS}
    assert set(EXPERT_BARS) <= shipped


@pytest.mark.parametrize("manifest", MANIFESTS, ids=lambda p: str(p.parent.relative_to(DEMOS)))
def test_shipped_demonstrations_match_their_manifest(manifest: Path) -> None:
    info = json.loads(manifest.read_text())
    for name, digest in info["sha256"].items():
        assert hashlib.sha256((manifest.parent / name).read_bytes()).hexdigest() == digest, name
    # Checked against the env the manifest names: its spaces, bounds and the id the dataset records.
    demos = load_demonstrations(manifest.parent / "dataset", env=make_env(info["env_id"]))
    assert demos.env_id == info["env_id"]
    returns = np.asarray(info["episode_returns"])
    assert demos.num_episodes == info["recorded_episodes"] == len(returns) == 20
    assert demos.num_transitions == info["recorded_steps"]
    # The manifest lists each episode's return rounded to 3 decimals.
    assert returns.mean() == pytest.approx(info["expert_mean_return"], abs=1e-3)
    assert returns.std() == pytest.approx(info["expert_std_return"], abs=1e-2)
    if info["env_id"] in EXPERT_BARS:
        assert info["expert_mean_return"] >= EXPERT_BARS[info["env_id"]]


def test_shipped_datasets_list_and_load_in_minari_once_linked_at_their_ids(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import minari

    from dgac.data.minari_io import parse_dataset_id

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    ids = {}
    for manifest in MANIFESTS:
        dataset = manifest.parent / "dataset"
        dataset_id = json.loads((dataset / "data" / "metadata.json").read_text())["dataset_id"]
        parse_dataset_id(dataset_id)
        (tmp_path / dataset_id).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / dataset_id).symlink_to(dataset, target_is_directory=True)
        ids[dataset_id] = json.loads(manifest.read_text())["recorded_episodes"]
    listed = minari.list_local_datasets()
    assert {key: value["total_episodes"] for key, value in listed.items()} == ids
    assert load_demonstrations("dgac/hopper-v5-expert-v0").env_id == "Hopper-v5"


@pytest.mark.parametrize("task", ["InMoovReach", "InMoovReachMoving"])
def test_the_robots_v1_demonstrations_observe_fruit_minus_fingertip(task: str) -> None:
    v0 = load_demonstrations(DEMOS / "dgac" / f"{task}-v0" / "dataset", env=make_env(f"dgac/{task}-v0"))
    v1 = load_demonstrations(DEMOS / "dgac" / f"{task}-v1" / "dataset", env=make_env(f"dgac/{task}-v1"))
    assert v0.observation_space.shape == (56,) and v1.observation_space.shape == (59,)
    assert v1.metadata["teacher"] == "ik" and v1.metadata["action_noise"] == 0.3
    for episode in v1.episodes:
        # Each step's reward is minus the distance its next observation's last three values span.
        distances = np.linalg.norm(episode.observations[1:, 56:].astype(np.float64), axis=1)
        np.testing.assert_allclose(distances, -episode.rewards, rtol=0, atol=1e-6)
    # A v0 dataset offered to v1 is refused in one line that names the env it was recorded in.
    with pytest.raises(DgacError, match=rf"does not match dgac/{task}-v1's \(59,\); .*recorded in dgac/{task}-v0: pass that env"):
        load_demonstrations(DEMOS / "dgac" / f"{task}-v0" / "dataset", env=make_env(f"dgac/{task}-v1"))
