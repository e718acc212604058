"""Loading and validation of Minari datasets: one test per kind of bad input."""

from __future__ import annotations

import os
import shutil
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import h5py
import minari
import numpy as np
import pytest
from minari.data_collector import EpisodeBuffer

from dgac.data import Demonstrations, load_demonstrations, save_demonstrations
from dgac.data.minari_io import _minari_root, dataset_on_disk, resolve_dataset_path
from dgac.errors import DgacError
from tests.conftest import ACT_SPACE, OBS_SPACE


def write_raw(root: Path, buffers: list[EpisodeBuffer], name: str = "raw-v0") -> Path:
    """Write a dataset with Minari directly, bypassing dgac's validation."""
    with _minari_root(root), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        minari.create_dataset_from_buffers(
            dataset_id=name, buffer=buffers, observation_space=OBS_SPACE, action_space=ACT_SPACE
        )
    return root / name


def episode(i: int = 0, *, rewards: list[float] | None = None, actions: np.ndarray | None = None) -> EpisodeBuffer:
    return EpisodeBuffer(
        id=i,
        observations=np.arange(6, dtype=np.float64).reshape(3, 2),
        actions=np.zeros((2, 1), np.float32) if actions is None else actions,
        rewards=[0.0, 1.0] if rewards is None else rewards,
        terminations=[False, True],
        truncations=[False, False],
    )


def test_round_trip_keeps_everything(tmp_path: Path, tiny_demos: Demonstrations) -> None:
    out = save_demonstrations(tiny_demos, tmp_path / "demos")
    loaded = load_demonstrations(out)
    assert loaded.num_episodes == 2
    for a, b in zip(loaded.episodes, tiny_demos.episodes, strict=True):
        np.testing.assert_array_equal(a.observations, b.observations)
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.rewards, b.rewards)
        np.testing.assert_array_equal(a.terminations, b.terminations)
        np.testing.assert_array_equal(a.truncations, b.truncations)
    # Minari's own reader opens it too.
    assert minari.MinariDataset(out / "data").total_episodes == 2


def test_metadata_and_env_id_survive(tmp_path: Path, pendulum_demos: Demonstrations) -> None:
    loaded = load_demonstrations(save_demonstrations(pendulum_demos, tmp_path / "pendulum"))
    assert loaded.env_id == "Pendulum-v1"
    assert loaded.metadata["expert_mean_return"] == pytest.approx(pendulum_demos.metadata["expert_mean_return"])


def test_loads_by_minari_id(tmp_path: Path, tiny_demos: Demonstrations, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    save_demonstrations(tiny_demos, tmp_path / "mine-v1")
    assert load_demonstrations("mine-v1").num_episodes == 2


def test_dataset_ids_follow_minari_grammar(tmp_path: Path, tiny_demos: Demonstrations) -> None:
    from dgac.data.minari_io import dataset_id_for

    assert dataset_id_for(tmp_path / "demos gain 0.3") == "demos-gain-0-3-v0"
    assert dataset_id_for(tmp_path / "hopper-v2") == "hopper-v2"
    assert load_demonstrations(save_demonstrations(tiny_demos, tmp_path / "gain-0.3")).num_episodes == 2
    with pytest.raises(DgacError, match=r"^invalid dataset id 'a\.b-v0'; use the form"):
        save_demonstrations(tiny_demos, tmp_path / "x", dataset_id="a.b-v0")


def test_save_replaces_atomically(tmp_path: Path, tiny_demos: Demonstrations) -> None:
    save_demonstrations(tiny_demos, tmp_path / "d")
    save_demonstrations(tiny_demos, tmp_path / "d")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]


def test_missing_dataset(tmp_path: Path) -> None:
    with pytest.raises(DgacError, match=r"^no Minari dataset at .*nowhere.*pass a dataset directory"):
        load_demonstrations(tmp_path / "nowhere")


def test_unreadable_dataset(tmp_path: Path) -> None:
    path = write_raw(tmp_path, [episode()])
    (path / "data" / "main_data.hdf5").write_bytes(b"this is not hdf5")
    with pytest.raises(DgacError, match=r"^cannot read the Minari dataset at .*raw-v0/data: "):
        load_demonstrations(path)


def test_no_episodes(tmp_path: Path) -> None:
    path = write_raw(tmp_path, [])
    with pytest.raises(DgacError, match=r"has no episodes; record at least one episode$"):
        load_demonstrations(path)


def test_episode_without_transitions(tmp_path: Path) -> None:
    path = write_raw(tmp_path, [episode(0), episode(1)])
    # Minari's writer refuses empty episodes, but other tools can write them.
    with h5py.File(path / "data" / "main_data.hdf5", "a") as f:
        group = f["episode_1"]
        for key in ("actions", "rewards", "terminations", "truncations", "observations"):
            old = group[key]
            shape = (1, *old.shape[1:]) if key == "observations" else (0, *old.shape[1:])
            del group[key]
            group.create_dataset(key, data=np.zeros(shape, dtype=old.dtype))
        group.attrs["total_steps"] = 0
    with pytest.raises(DgacError, match=r"^episode 1 has no transitions; drop empty episodes"):
        load_demonstrations(path)


def test_nan_in_rewards(tmp_path: Path) -> None:
    path = write_raw(tmp_path, [episode(rewards=[0.0, float("nan")])])
    with pytest.raises(DgacError, match=r"^episode 0: rewards contains NaN or inf \(first at index \(1,\)\)"):
        load_demonstrations(path)


def test_inf_in_observations() -> None:
    obs = np.zeros((3, 2))
    obs[2, 1] = np.inf
    with pytest.raises(DgacError, match=r"^episode 0: observations contains NaN or inf \(first at index \(2, 1\)\)"):
        Demonstrations.from_arrays(
            episodes=[{"observations": obs, "actions": np.zeros((2, 1)), "rewards": [0, 0],
                       "terminations": [0, 1], "truncations": [0, 0]}],
            observation_space=OBS_SPACE,
            action_space=ACT_SPACE,
        )


def test_action_outside_bounds(tmp_path: Path) -> None:
    path = write_raw(tmp_path, [episode(actions=np.array([[0.0], [2.5]], np.float32))])
    with pytest.raises(DgacError, match=r"^episode 0: action 2.5 at step 1, dimension \(0,\) is outside the action bounds \[-2, 2\]"):
        load_demonstrations(path)


def test_observation_shape_mismatch_with_env(tmp_path: Path) -> None:
    path = write_raw(tmp_path, [episode()])
    env = gym.make("Hopper-v5")
    with pytest.raises(DgacError, match=r"^the demonstrations' observation shape \(2,\) does not match Hopper-v5's \(11,\)"):
        load_demonstrations(path, env=env)


def test_action_shape_mismatch_with_env(tmp_path: Path) -> None:
    path = write_raw(tmp_path, [episode()])
    env = gym.make("MountainCarContinuous-v0")  # observation (2,) matches, action (1,) in [-1, 1]
    with pytest.raises(DgacError, match=r"^the demonstrations' action bounds differ from MountainCarContinuous-v0's"):
        load_demonstrations(path, env=env)
    env = gym.make("Reacher-v5")
    with pytest.raises(DgacError, match=r"observation shape \(2,\) does not match Reacher-v5's \(10,\)"):
        load_demonstrations(path, env=env)


def test_action_shape_mismatch_in_episode() -> None:
    with pytest.raises(DgacError, match=r"^episode 0: action shape \(2,\) does not match the environment's \(1,\)"):
        Demonstrations.from_arrays(
            episodes=[{"observations": np.zeros((3, 2)), "actions": np.zeros((2, 2)), "rewards": [0, 0],
                       "terminations": [0, 1], "truncations": [0, 0]}],
            observation_space=OBS_SPACE,
            action_space=ACT_SPACE,
        )


def test_termination_before_the_end() -> None:
    with pytest.raises(DgacError, match=r"^episode 0: terminations is true at step 0 before the last of 2 steps"):
        Demonstrations.from_arrays(
            episodes=[{"observations": np.zeros((3, 2)), "actions": np.zeros((2, 1)), "rewards": [0, 0],
                       "terminations": [1, 0], "truncations": [0, 0]}],
            observation_space=OBS_SPACE,
            action_space=ACT_SPACE,
        )


def test_an_open_minari_dataset_loads_as_its_directory_does(tmp_path: Path, pendulum_demos: Demonstrations) -> None:
    out = save_demonstrations(pendulum_demos, tmp_path / "pendulum")
    from_dir = load_demonstrations(out)
    from_object = load_demonstrations(minari.MinariDataset(out / "data"), env=gym.make("Pendulum-v1"))
    assert (from_object.env_id, from_object.metadata) == (from_dir.env_id, from_dir.metadata)
    assert from_object.num_episodes == from_dir.num_episodes
    for a, b in zip(from_object.episodes, from_dir.episodes, strict=True):
        np.testing.assert_array_equal(a.observations, b.observations)
        np.testing.assert_array_equal(a.actions, b.actions)


def test_a_filtered_minari_dataset_loads_only_its_episodes(tmp_path: Path, pendulum_demos: Demonstrations) -> None:
    out = save_demonstrations(pendulum_demos, tmp_path / "pendulum")
    dataset = minari.MinariDataset(out / "data")
    last = dataset.filter_episodes(lambda ep: ep.id == dataset.total_episodes - 1)
    loaded = load_demonstrations(last)
    assert loaded.num_episodes == 1
    np.testing.assert_array_equal(loaded.episodes[0].actions, pendulum_demos.episodes[-1].actions)


def test_loaded_demonstrations_pass_through_and_are_checked(tiny_demos: Demonstrations) -> None:
    assert load_demonstrations(tiny_demos) is tiny_demos
    with pytest.raises(DgacError, match="shape"):
        load_demonstrations(tiny_demos, env=gym.make("Pendulum-v1"))


def test_an_object_that_is_no_dataset_is_a_one_line_error() -> None:
    with pytest.raises(DgacError, match="a dataset is a directory, a local Minari id, a minari.MinariDataset or Demonstrations; got a int"):
        load_demonstrations(42)  # type: ignore[arg-type]


def _relabelled(demos: Demonstrations, env_id: str | None) -> Demonstrations:
    return Demonstrations(
        episodes=demos.episodes,
        observation_space=demos.observation_space,
        action_space=demos.action_space,
        env_id=env_id,
        metadata=demos.metadata,
    )


def test_demos_recorded_in_another_env_are_refused_unless_allowed(tmp_path: Path, pendulum_demos: Demonstrations) -> None:
    # Pendulum-v1's very spaces and bounds, recorded (says the dataset) in another env.
    path = save_demonstrations(_relabelled(pendulum_demos, "PendulumTwin-v0"), tmp_path / "twin")
    env = gym.make("Pendulum-v1")
    with pytest.raises(DgacError, match=r"^the demonstrations were recorded in PendulumTwin-v0, not Pendulum-v1; use "
                       r"demonstrations recorded in Pendulum-v1, or pass --allow-env-mismatch to use them anyway$"):
        load_demonstrations(path, env=env)
    assert load_demonstrations(path, env=env, allow_env_mismatch=True).env_id == "PendulumTwin-v0"
    # Their own env, and a dataset that records no env id (nothing to compare), pass.
    assert load_demonstrations(save_demonstrations(pendulum_demos, tmp_path / "own"), env=env).env_id == "Pendulum-v1"
    assert load_demonstrations(save_demonstrations(_relabelled(pendulum_demos, None), tmp_path / "none"), env=env)
    # Spaces are checked even when the env id may differ.
    with pytest.raises(DgacError, match=r"observation shape \(3,\) does not match Hopper-v5's \(11,\)"):
        load_demonstrations(path, env=gym.make("Hopper-v5"), allow_env_mismatch=True)


def test_a_whole_minari_dataset_is_on_disk_where_it_lies_and_a_filtered_one_nowhere(
    tmp_path: Path, pendulum_demos: Demonstrations
) -> None:
    out = save_demonstrations(pendulum_demos, tmp_path / "pendulum")
    dataset = minari.MinariDataset(out / "data")
    assert dataset_on_disk(dataset) == os.fspath(out / "data") and dataset_on_disk("some/dir") == "some/dir"
    assert resolve_dataset_path(dataset) == out / "data"
    with pytest.raises(DgacError, match="MinariDataset of some of its episodes has no single place"):
        resolve_dataset_path(dataset.filter_episodes(lambda episode: episode.id < 2))
    with pytest.raises(DgacError, match="a Demonstrations has no single place"):
        dataset_on_disk(pendulum_demos)


# ------------------------------------------------------------- Minari's ids and its datasets root
@pytest.mark.parametrize(
    ("dataset_id", "parts"),
    [
        ("hopper-v0", (None, "hopper", 0)),
        ("dgac/hopper-expert-v0", ("dgac", "hopper-expert", 0)),
        ("mujoco/hopper/expert-v12", ("mujoco/hopper", "expert", 12)),
        ("dgac/hopper-v5-expert-v0", ("dgac", "hopper-v5-expert", 0)),
        ("a/b/c_d-v3", ("a/b", "c_d", 3)),
    ],
)
def test_dataset_ids_parse_as_minari_parses_them(dataset_id: str, parts: tuple[str | None, str, int]) -> None:
    from minari.dataset.minari_dataset import parse_dataset_id as minari_parse

    from dgac.data.minari_io import parse_dataset_id

    assert parse_dataset_id(dataset_id) == parts
    assert minari_parse(dataset_id) == parts


@pytest.mark.parametrize("dataset_id", ["hopper", "mujoco/hopper/expert", "a.b-v0", "a/x-v0", "/x-v0", "ns//x-v0", "x-v0/", ""])
def test_ids_minari_cannot_list_are_refused(dataset_id: str) -> None:
    from dgac.data.minari_io import parse_dataset_id

    with pytest.raises(DgacError) as error:
        parse_dataset_id(dataset_id)
    assert str(error.value) == (
        f"invalid dataset id {dataset_id!r}; use the form 'name-v0' or 'namespace/name-v0' (letters, digits, '_', "
        "'-'; a namespace may have levels, as in 'mujoco/hopper/expert-v0')"
    )


@pytest.fixture
def minari_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "minari-root"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def test_an_id_alone_writes_the_dataset_where_minari_loads_it(minari_root: Path, tiny_demos: Demonstrations) -> None:
    out = save_demonstrations(tiny_demos, dataset_id="mujoco/tiny/expert-v0")
    assert out == minari_root / "mujoco" / "tiny" / "expert-v0"
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == [
        "data", "data/main_data.hdf5", "data/metadata.json"
    ]
    assert minari.load_dataset("mujoco/tiny/expert-v0").total_episodes == 2
    assert load_demonstrations("mujoco/tiny/expert-v0").num_transitions == 6


def test_list_local_datasets_reads_a_root_of_dgac_datasets(minari_root: Path, tiny_demos: Demonstrations) -> None:
    save_demonstrations(tiny_demos, dataset_id="dgac/tiny-v0")
    save_demonstrations(tiny_demos, minari_root / "mine-v1")  # the id comes from the folder inside the root
    save_demonstrations(tiny_demos, minari_root / "ns" / "deep" / "c-v2", dataset_id="ns/deep/c-v2")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # Minari warns about, and skips, a dataset whose folder is not its id
        listed = minari.list_local_datasets()
    assert sorted(listed) == ["dgac/tiny-v0", "mine-v1", "ns/deep/c-v2"]
    assert {key: value["total_episodes"] for key, value in listed.items()} == dict.fromkeys(listed, 2)


def test_a_folder_in_the_root_that_is_no_id_is_refused_as_minari_cannot_list_it(
    tmp_path: Path, minari_root: Path, tiny_demos: Demonstrations
) -> None:
    # A dataset folder whose path is no id, as a package's 'dataset/' or a plain name, breaks Minari's listing.
    outside = save_demonstrations(tiny_demos, tmp_path / "Hopper-v5" / "dataset")
    shutil.copytree(outside.parent, minari_root / "Hopper-v5")
    with pytest.raises(TypeError):
        minari.list_local_datasets()
    shutil.rmtree(minari_root / "Hopper-v5")
    with pytest.raises(DgacError) as error:
        save_demonstrations(tiny_demos, minari_root / "demos")
    assert str(error.value) == (
        f"{minari_root / 'demos'} lies in Minari's datasets root {minari_root}, where a dataset's folder is its id "
        f"(namespace/name-vN) and 'demos' is none; write to {minari_root / 'demos-v0'}, or give the id alone "
        "('dgac record --dataset-id ID' without --out) to place it there"
    )
    with pytest.raises(DgacError) as error:
        save_demonstrations(tiny_demos, minari_root / "x-v0", dataset_id="y-v0")
    assert str(error.value) == (
        f"{minari_root / 'x-v0'} lies in Minari's datasets root {minari_root}, where the dataset 'y-v0' belongs at "
        f"{minari_root / 'y-v0'}; write it there ('dgac record --dataset-id y-v0' without --out) or outside the root"
    )
    assert sorted(p.name for p in minari_root.iterdir()) == []
    minari.list_local_datasets()


def test_a_dataset_needs_a_place_or_an_id(minari_root: Path, tiny_demos: Demonstrations) -> None:
    with pytest.raises(DgacError) as error:
        save_demonstrations(tiny_demos)
    assert str(error.value) == (
        "say where the dataset goes: a dataset directory (--out DIR), or a Minari id (--dataset-id namespace/name-v0), "
        f"which writes it to Minari's datasets root {minari_root}"
    )


def test_a_remote_minari_id_is_a_hint_to_download_it_first(minari_root: Path) -> None:
    with pytest.raises(DgacError) as error:
        load_demonstrations("mujoco/hopper/expert-v0")
    assert str(error.value) == (
        f"no dataset 'mujoco/hopper/expert-v0': no such directory, nor a local Minari dataset in {minari_root}; "
        "if it is a remote Minari dataset, download it first with 'minari download mujoco/hopper/expert-v0'"
    )


def test_a_package_directory_points_to_its_dataset(tmp_path: Path, tiny_demos: Demonstrations) -> None:
    save_demonstrations(tiny_demos, tmp_path / "Hopper-v5" / "dataset")
    with pytest.raises(DgacError, match=r"; did you mean .*Hopper-v5/dataset \(a packaged dataset\)\?$"):
        load_demonstrations(tmp_path / "Hopper-v5")


def test_dgac_writes_datasets_without_jax(tmp_path: Path, tiny_demos: Demonstrations, monkeypatch: pytest.MonkeyPatch) -> None:
    # minari.DataCollector needs jax (minari[create]); create_dataset_from_buffers does not.
    monkeypatch.setitem(sys.modules, "jax", None)
    with pytest.raises(ImportError):
        import jax  # noqa: F401
    assert load_demonstrations(save_demonstrations(tiny_demos, tmp_path / "d", dataset_id="a/b/c-v0")).num_episodes == 2


def test_a_dataset_recorded_by_minaris_data_collector_loads_by_its_id(minari_root: Path) -> None:
    # minari.DataCollector needs jax, which dgac's 'create' and 'test' extras install.
    env = minari.DataCollector(gym.make("Pendulum-v1"))
    for seed in (0, 1):
        env.reset(seed=seed)
        truncated = False
        while not truncated:
            _, _, _, truncated, _ = env.step(np.array([0.5], np.float32))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        env.create_dataset(dataset_id="test/pendulum/constant-v0", algorithm_name="constant action")
    assert list(minari.list_local_datasets()) == ["test/pendulum/constant-v0"]
    demos = load_demonstrations("test/pendulum/constant-v0", env=gym.make("Pendulum-v1"))
    assert demos.num_episodes == 2 and demos.num_transitions == 400 and demos.env_id == "Pendulum-v1"
