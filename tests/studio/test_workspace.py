"""The workspace: names that cannot escape it, episodes written atomically, versioned Minari datasets."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dgac.data import load_demonstrations
from dgac.errors import DgacError
from dgac.experiments.demos.packaging import sha256
from dgac.experiments.runs.evaluation import make_env
from dgac.studio.workspace import TASKS, NotFound, Workspace, check_name, save_dataset

V0, V1 = "dgac/InMoovReach-v0", "dgac/InMoovReach-v1"


@pytest.mark.parametrize("name", ["demos", "run-1", "A_b-9", "x" * 48])
def test_check_name_accepts_plain_names(name: str) -> None:
    assert check_name("dataset", name) == name


@pytest.mark.parametrize("name", ["", "..", ".", "../x", "a/b", "a\\b", "/etc", "-x", "_x", "x" * 49, "a b", "é", 3, None])
def test_check_name_refuses_anything_else(name: object) -> None:
    with pytest.raises(DgacError, match="not allowed"):
        check_name("run", name)


def test_inside_refuses_paths_that_leave_the_workspace(workspace: Workspace) -> None:
    assert workspace.inside("runs", "a") == workspace.root / "runs" / "a"
    for parts in (("..", "x"), ("runs", "..", "..", "x"), ("/etc",)):
        with pytest.raises(DgacError, match="outside the studio's workspace"):
            workspace.inside(*parts)


def _episode(
    workspace: Workspace, steps: int, *, source: str = "person", seed: int = 0, success: bool = False, env_id: str = V1
):
    rng = np.random.default_rng(steps)
    arrays = {
        "observations": rng.uniform(-1, 1, (steps + 1, 59 if env_id == V1 else 56)).astype(np.float32),
        "actions": rng.uniform(-1, 1, (steps, 53)).astype(np.float32),
        "rewards": -rng.uniform(0, 1, steps),
    }
    info = workspace.add_episode(
        task="static", env_id=env_id, source=source, seed=seed, terminated=False, truncated=True,
        final_distance=0.02 if success else 0.2, success=success, **arrays,
    )
    return info, arrays


def _unlabelled_episode(workspace: Workspace, number: int, steps: int) -> np.ndarray:
    """An episode file as studios wrote them before episodes named their env (they all ran -v0)."""
    observations = np.random.default_rng(number).uniform(-1, 1, (steps + 1, 56)).astype(np.float32)
    meta = {"id": number, "task": "static", "source": "person", "seed": number, "steps": steps, "return": -1.0,
            "success": False, "final_distance": 0.2, "terminated": False, "truncated": True}
    workspace.episode_dir("static").mkdir(parents=True, exist_ok=True)
    np.savez(workspace.episode_dir("static") / f"{number:06d}.npz", observations=observations,
             actions=np.zeros((steps, 53), np.float32), rewards=np.full(steps, -1.0 / steps), meta=np.array(json.dumps(meta)))
    return observations


def test_episodes_round_trip_and_are_numbered(workspace: Workspace) -> None:
    first, arrays = _episode(workspace, 5, seed=7)
    second, _ = _episode(workspace, 3, source="teacher", success=True)
    assert (first.id, second.id) == (1, 2)
    loaded = workspace.load_episode("static", 1)
    np.testing.assert_array_equal(loaded.observations, arrays["observations"])
    np.testing.assert_array_equal(loaded.actions, arrays["actions"])
    np.testing.assert_array_equal(loaded.rewards, arrays["rewards"])
    assert loaded.info == first
    assert first.episode_return == pytest.approx(float(arrays["rewards"].sum()))
    assert first.env_id == TASKS["static"] == V1 and first.as_dict()["env_id"] == V1
    assert [e.id for e in workspace.episodes("static")] == [1, 2]
    assert workspace.episodes("moving") == []
    # No temporary files are left beside the episodes.
    assert sorted(p.name for p in workspace.episode_dir("static").iterdir()) == ["000001.npz", "000002.npz"]
    workspace.delete_episode("static", 1)
    assert [e.id for e in workspace.episodes("static")] == [2]
    with pytest.raises(NotFound, match="no static episode 1"):
        workspace.load_episode("static", 1)
    # The next number follows the highest one kept, so numbers are never reused while it stands.
    assert _episode(workspace, 2)[0].id == 3


@pytest.mark.parametrize("number", [0, -1, 1.5, "1", True, 10**6])
def test_episode_numbers_are_validated(workspace: Workspace, number: object) -> None:
    with pytest.raises(DgacError, match="episode number must be"):
        workspace.load_episode("static", number)  # type: ignore[arg-type]


def test_unknown_task_is_refused(workspace: Workspace) -> None:
    with pytest.raises(DgacError, match="unknown task 'flying'"):
        workspace.episodes("flying")


def test_save_dataset_writes_versioned_minari_datasets_that_teach_reads(workspace: Workspace) -> None:
    _episode(workspace, 4, seed=3)
    _episode(workspace, 6, source="teacher", seed=4, success=True)
    _episode(workspace, 2, seed=5)
    saved = save_dataset(workspace, name="demos", task="static", numbers=[1, 2])
    again = save_dataset(workspace, name="demos", task="static", numbers=[3])
    assert (saved["name"], saved["dataset_id"], again["name"]) == ("demos-v0", "studio/demos-v0", "demos-v1")
    folder = workspace.dataset_dir("demos-v0")
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["recorded_episodes"] == 2 and manifest["recorded_steps"] == 10
    assert manifest["sources"] == {"person": 1, "teacher": 1}
    assert manifest["episode_seeds"] == [3, 4] and manifest["successes"] == 1
    for relative, digest in manifest["sha256"].items():
        assert sha256(folder / relative) == digest
    assert manifest["env_id"] == V1 and manifest["task"] == "static"
    env = make_env(V1)
    demos = load_demonstrations(folder / "dataset", env=env)
    env.close()
    assert demos.env_id == V1 and demos.observation_space.shape == (59,)
    assert [e.num_steps for e in demos.episodes] == [4, 6]
    np.testing.assert_allclose(demos.episodes[0].actions, workspace.load_episode("static", 1).actions)
    assert demos.episodes[0].truncations[-1] and not demos.episodes[0].terminations[-1]
    assert [d["name"] for d in workspace.datasets()] == ["demos-v1", "demos-v0"]


def test_save_dataset_refuses_bad_requests(workspace: Workspace) -> None:
    _episode(workspace, 2)
    with pytest.raises(DgacError, match="not allowed"):
        save_dataset(workspace, name="../../x", task="static", numbers=[1])
    with pytest.raises(DgacError, match="at least one episode"):
        save_dataset(workspace, name="d", task="static", numbers=[])
    with pytest.raises(DgacError, match="repeat"):
        save_dataset(workspace, name="d", task="static", numbers=[1, 1])
    with pytest.raises(NotFound, match="no static episode 9"):
        save_dataset(workspace, name="d", task="static", numbers=[9])
    assert workspace.datasets() == []


def test_episodes_keep_their_env_and_a_dataset_is_on_one(workspace: Workspace) -> None:
    old = _unlabelled_episode(workspace, 1, 3)
    _episode(workspace, 2, env_id=V0)
    _episode(workspace, 4)
    assert [(e.id, e.env_id) for e in workspace.episodes("static")] == [(1, V0), (2, V0), (3, V1)]
    saved = save_dataset(workspace, name="old", task="static", numbers=[1, 2])
    assert saved["env_id"] == V0
    env = make_env(V0)
    demos = load_demonstrations(workspace.dataset_dir(saved["name"]) / "dataset", env=env)
    env.close()
    assert demos.env_id == V0 and demos.observation_space.shape == (56,)
    np.testing.assert_array_equal(demos.episodes[0].observations, old)
    with pytest.raises(DgacError, match=rf"1, 2 on {V0}; 3 on {V1}\); a dataset holds one: untick one group"):
        save_dataset(workspace, name="mixed", task="static", numbers=[1, 2, 3])
    with pytest.raises(DgacError, match="not one of"):
        _episode(workspace, 2, env_id="dgac/InMoovReachMoving-v1")  # a moving env for a static episode


@pytest.mark.parametrize("name", ["../x-v0", "x", "demos-v0/..", "nope-v3"])
def test_dataset_dir_refuses_unknown_or_escaping_names(workspace: Workspace, name: str) -> None:
    with pytest.raises(DgacError):
        workspace.dataset_dir(name)
