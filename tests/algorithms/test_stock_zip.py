"""dgac's models save as stock SB3 zips: plain SB3 loads them where dgac cannot be imported; dgac restores its own."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.base_class import BaseAlgorithm

from dgac import _io
from dgac.algorithms import get_adapter, get_preset, stock_zip
from dgac.algorithms.model_files import load_model
from dgac.algorithms.policies import (
    AnchoredTD3Policy,
    ClippedMembersActorCriticPolicy,
    FixedObservationNormalizer,
    SplitLrActorCriticPolicy,
)
from dgac.data import Demonstrations, save_demonstrations
from dgac.errors import DgacError
from dgac.experiments.runs.teach import load_for_env, pretrain_model
from dgac.experiments.runs.training import TrainSettings, train
from dgac.pretraining import (
    ActorPretrainSettings,
    CloneSettings,
    CriticPretrainSettings,
    PretrainSettings,
    policy_kwargs_for,
)

ENV = "Pendulum-v1"
# The plain loader of each algorithm, as a user without dgac imports it.
LOADERS = {
    "ppo": "from stable_baselines3 import PPO as Algo",
    "a2c": "from stable_baselines3 import A2C as Algo",
    "trpo": "from sb3_contrib import TRPO as Algo",
    "sac": "from stable_baselines3 import SAC as Algo",
    "td3": "from stable_baselines3 import TD3 as Algo",
}
# Installed before anything else runs: every import of dgac fails, as where it is not installed.
BLOCKER = '''
import importlib.abc, sys

class _NoDgac(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "dgac":
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, _NoDgac())
'''
TINY_PRETRAIN = dict(
    actor=ActorPretrainSettings(epochs=1, steps_per_epoch=256, n_envs=2, off_policy_steps=160, off_policy_gradient_steps=1),
    critic=CriticPretrainSettings(epochs=1, steps_per_epoch=256, iterations=2),
)
# (algo, preset, the pre-trained model it starts from or None): both presets of the
# on-policy family, the paper's with dgac's split learning rate, and TD3's anchored
# fine-tuning; runs from a pre-trained start carry its observation normaliser.
TRAIN_RUNS = [
    ("ppo", "paper:n_steps=128,batch_size=128,n_epochs=2,value_epochs=2", "ppo"),
    ("ppo", "sb3:n_steps=128,batch_size=64", None),
    ("a2c", "paper:n_steps=128", None),
    ("a2c", "sb3", "a2c"),
    ("trpo", "paper:n_steps=128,batch_size=128,n_critic_updates=2", "trpo"),
    ("trpo", "sb3:n_steps=128", None),
    ("sac", "sb3:learning_starts=64", "sac"),
    ("td3", "sb3:learning_starts=64", None),
    ("td3", "sb3:learning_starts=64,actor_anchor_alpha=0.5", "td3"),
]


def stock_mean(policy: torch.nn.Module, obs: torch.Tensor) -> torch.Tensor:
    """The mean action the stock form of dgac's ``policy`` gives: clipped members' plain join, otherwise its own."""
    with torch.no_grad():
        if isinstance(policy, ClippedMembersActorCriticPolicy):
            features = policy.extract_features(obs, policy.pi_features_extractor)
            return policy.member_means(policy.mlp_extractor.forward_actor(features)).mean(dim=1)
        return policy.get_distribution(obs).distribution.mean


def stock_actions(model: BaseAlgorithm, obs: np.ndarray) -> np.ndarray:
    """The deterministic actions plain SB3 plays with the stock form of dgac's ``model``, clipped to the bounds."""
    if not isinstance(model.policy, ClippedMembersActorCriticPolicy):
        return model.predict(obs, deterministic=True)[0]
    space = model.action_space
    return np.clip(stock_mean(model.policy, torch.as_tensor(obs)).numpy(), space.low, space.high)


def run_without_dgac(script: str, tmp_path: Path) -> subprocess.CompletedProcess[str]:
    """Run ``script`` in a Python where ``import dgac`` fails (checked first), and check that it imported none of dgac."""
    site = tmp_path / "no-dgac"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(BLOCKER)
    head = "import sys\ntry:\n    import dgac\nexcept ModuleNotFoundError:\n    pass\nelse:\n    raise SystemExit('dgac is importable')\n"
    tail = "\nassert not [m for m in sys.modules if m.split('.')[0] == 'dgac']\n"
    return subprocess.run(
        [sys.executable, "-c", head + script + tail], check=True, cwd=tmp_path, capture_output=True, text=True,
        env={**os.environ, "PYTHONPATH": str(site)},
    )


@pytest.fixture(scope="module")
def saved(pendulum_demos: Demonstrations, tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[str, Path]]:
    """Zips as ``dgac pretrain`` and ``dgac train`` write them, by a name: (algo, path)."""
    root = tmp_path_factory.mktemp("saved")
    demos = load_for_env(save_demonstrations(pendulum_demos, root / "demos"), ENV)
    zips: dict[str, tuple[str, Path]] = {}
    for algo in LOADERS:
        # The default method (teach: a clone with the observation normaliser), as `dgac pretrain` runs it.
        model, _ = pretrain_model(demos, ENV, PretrainSettings(**TINY_PRETRAIN), get_preset(None, algo), seed=1)
        _io.save_zip(root / f"pretrain-{algo}.zip", model.save)
        zips[f"pretrain-{algo}"] = (algo, root / f"pretrain-{algo}.zip")
    model, _ = pretrain_model(demos, ENV, PretrainSettings(**TINY_PRETRAIN, method="paper"), get_preset(None, "ppo"), seed=1)
    _io.save_zip(root / "pretrain-ppo-paper-method.zip", model.save)
    zips["pretrain-ppo-paper-method"] = ("ppo", root / "pretrain-ppo-paper-method.zip")
    for index, (algo, preset, start) in enumerate(TRAIN_RUNS):
        settings = TrainSettings(env_id=ENV, algo=algo, preset=preset, steps=256, eval_every=256, eval_episodes=1, seed=2)
        init = None if start is None else zips[f"pretrain-{start}"][1]
        result = train(settings, root / f"train-{index}", init=init)
        zips[f"train-{algo}-{preset}"] = (algo, Path(result.model_path))
    return zips


def test_every_zip_dgac_saves_loads_with_plain_sb3_where_dgac_is_not_installed(
    saved: dict[str, tuple[str, Path]], pendulum_demos: Demonstrations, tmp_path: Path
) -> None:
    obs = pendulum_demos.all_observations()[:64].astype(np.float32)
    np.save(tmp_path / "obs.npy", obs)
    script = "import numpy as np\n" f"obs = np.load({str(tmp_path / 'obs.npy')!r})\n" "names = {}\n"
    for index, (name, (algo, path)) in enumerate(sorted(saved.items())):
        script += (
            f"{LOADERS[algo]}\n"
            f"m = Algo.load({str(path)!r}, device='cpu')\n"
            f"np.save({str(tmp_path / f'{index}.npy')!r}, m.predict(obs, deterministic=True)[0])\n"
            f"names[{name!r}] = type(m.policy).__module__ + '.' + type(m.policy).__name__\n"
        )
    script += f"open({str(tmp_path / 'names.json')!r}, 'w').write(__import__('json').dumps(names))\n"
    run_without_dgac(script, tmp_path)
    names = json.loads((tmp_path / "names.json").read_text())
    kinds = set()
    for index, (name, (_, path)) in enumerate(sorted(saved.items())):
        ours = load_model(path)
        kinds.add(type(ours.policy))
        kinds.update(type(m) for m in ours.policy.modules() if isinstance(m, FixedObservationNormalizer))
        plain = np.load(tmp_path / f"{index}.npy")
        # The same actions (clipped members': their plain join's); to float rounding where the normaliser is
        # folded into the first layers.
        np.testing.assert_allclose(plain, stock_actions(ours, obs), rtol=1e-5, atol=1e-5, err_msg=name)
        assert names[name] == ".".join(
            [stock_zip.stock_policy_class(type(ours.policy)).__module__, stock_zip.stock_policy_class(type(ours.policy)).__name__]
        )
    # Every piece of dgac's was among them.
    assert {SplitLrActorCriticPolicy, AnchoredTD3Policy, FixedObservationNormalizer, ClippedMembersActorCriticPolicy} <= kinds


def test_a_zip_names_only_stock_classes_outside_dgacs_own_field(saved: dict[str, tuple[str, Path]]) -> None:
    for name, (_, path) in saved.items():
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
            members = archive.namelist()
        extras = data.pop(stock_zip.EXTRAS, None)
        assert "dgac" not in json.dumps(data), name
        assert (stock_zip.STATE_MEMBER in members) == bool(extras and extras["state"]), name
        assert not [m for m in members if m.endswith(".pth") and "dgac" in m], name


def _build(algo: str, preset: str, pendulum_demos: Demonstrations) -> BaseAlgorithm:
    hyperparams = get_preset(preset, algo)
    kwargs = policy_kwargs_for(pendulum_demos, hyperparams, normalize_observations=True)
    return get_adapter(algo).build(gym.make(ENV), hyperparams, kwargs, seed=3)


@pytest.mark.parametrize(
    ("algo", "preset"),
    [("ppo", "paper"), ("sac", "sb3"), ("sac", "sb3:actor_anchor_alpha=0.5,actor_anchor_filter=twin-q"), ("td3", "sb3:actor_anchor_alpha=0.5")],
)
def test_the_stock_state_is_what_a_stock_policy_has_and_dgacs_comes_back_exactly(
    algo: str, preset: str, pendulum_demos: Demonstrations, tmp_path: Path
) -> None:
    model = _build(algo, preset, pendulum_demos)
    model.save(tmp_path / "m.zip")
    with zipfile.ZipFile(tmp_path / "m.zip") as archive:
        stock = torch.load(io.BytesIO(archive.read("policy.pth")), weights_only=True)
    plain = get_adapter(algo).algorithm_class.load(tmp_path / "m.zip", device="cpu")
    assert list(stock) == list(plain.policy.state_dict())
    assert not [k for k in stock if k.endswith((".mean", ".std")) or k.startswith("actor_prior.")]
    ours = load_model(tmp_path / "m.zip")
    for key, value in model.policy.state_dict().items():
        assert torch.equal(ours.policy.state_dict()[key], value), key


def test_a_zip_plain_sb3_saved_again_loads_as_the_stock_model_it_is(pendulum_demos: Demonstrations, tmp_path: Path) -> None:
    model = _build("ppo", "paper", pendulum_demos)
    model.save(tmp_path / "dgac.zip")
    plain = get_adapter("ppo").algorithm_class.load(tmp_path / "dgac.zip", device="cpu")
    plain.save(tmp_path / "again.zip")  # keeps the dgac field (an attribute now), not the state member
    assert stock_zip.EXTRAS in json.loads(zipfile.ZipFile(tmp_path / "again.zip").read("data"))
    loaded = load_model(tmp_path / "again.zip")
    assert type(loaded.policy) is type(plain.policy)
    obs = pendulum_demos.all_observations()[:16].astype(np.float32)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], plain.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize(
    ("record", "message"),
    [
        ("not a record", r"has a 'dgac' record dgac does not write; it is not a dgac model zip$"),
        ({"policy_class": "os.system", "policy_kwargs": {}, "state": False}, r"policy class 'os.system' is not one of dgac's"),
        ({"policy_class": None, "policy_kwargs": {"value_lr_scale": "x"}, "state": False}, r"value_lr_scale must be a number"),
        ({"policy_class": None, "policy_kwargs": {"optimizer_class": "Evil"}, "state": False}, r"policy_kwargs optimizer_class"),
        (
            {"policy_class": None, "policy_kwargs": {"actor_anchor_filter": "os.system"}, "state": False},
            r"actor_anchor_filter must be one of none, q, twin-q, got 'os.system'$",
        ),
        ({"policy_class": "AnchoredTD3Policy", "policy_kwargs": {}, "state": False}, r"records dgac's AnchoredTD3Policy on a "
                                                                                     r"ActorCriticPolicy, which it does not extend"),
    ],
)
def test_a_dgac_record_dgac_does_not_write_is_a_one_line_error(
    record: object, message: str, pendulum_demos: Demonstrations, tmp_path: Path
) -> None:
    from tests.algorithms.test_model_files import rewrite

    model = _build("ppo", "paper", pendulum_demos)
    model.save(tmp_path / "m.zip")
    bad = rewrite(tmp_path / "m.zip", tmp_path / "bad.zip", data={stock_zip.EXTRAS: record})
    with pytest.raises(DgacError, match=message) as info:
        load_model(bad)
    assert "\n" not in str(info.value)


def test_clipped_members_save_as_their_plain_join_and_come_back_exactly(
    pendulum_demos: Demonstrations, tmp_path: Path
) -> None:
    demos = load_for_env(save_demonstrations(pendulum_demos, tmp_path / "demos"), ENV)
    settings = PretrainSettings(
        clone=CloneSettings(max_steps=12, min_steps=0, members=2, join="clipped"), critic=TINY_PRETRAIN["critic"]
    )
    model, _ = pretrain_model(demos, ENV, settings, get_preset(None, "ppo"), seed=1)
    assert isinstance(model.policy, ClippedMembersActorCriticPolicy)
    _io.save_zip(tmp_path / "pretrain.zip", model.save)
    train_settings = TrainSettings(env_id=ENV, algo="ppo", preset=TRAIN_RUNS[0][1], steps=256, eval_every=256,
                                   eval_episodes=1, seed=2)
    trained = Path(train(train_settings, tmp_path / "train", init=tmp_path / "pretrain.zip").model_path)
    obs = pendulum_demos.all_observations()[:64].astype(np.float32)
    np.save(tmp_path / "obs.npy", obs)
    script = f"import numpy as np\n{LOADERS['ppo']}\nobs = np.load({str(tmp_path / 'obs.npy')!r})\n"
    for name in ("pretrain", "trained"):
        path = tmp_path / "pretrain.zip" if name == "pretrain" else trained
        script += (
            f"m = Algo.load({str(path)!r}, device='cpu')\n"
            f"assert type(m.policy).__name__ == 'ActorCriticPolicy', type(m.policy)\n"
            f"np.save({str(tmp_path / f'{name}.npy')!r}, m.predict(obs, deterministic=True)[0])\n"
        )
    run_without_dgac(script, tmp_path)
    for name, path, start in (("pretrain", tmp_path / "pretrain.zip", model), ("trained", trained, None)):
        ours = load_model(path)
        assert isinstance(ours.policy, ClippedMembersActorCriticPolicy) and ours.policy.clipped_members == 2
        if start is not None:
            for key, value in start.policy.state_dict().items():
                assert torch.equal(ours.policy.state_dict()[key], value), key
        # Plain SB3 plays the plain join: the mean of the members' unclipped means, clipped by predict.
        np.testing.assert_allclose(np.load(tmp_path / f"{name}.npy"), stock_actions(ours, obs),
                                   rtol=1e-5, atol=1e-5, err_msg=name)


@pytest.mark.parametrize("count", [1, 65, 2.0, True])
def test_a_recorded_count_of_clipped_members_is_checked(count: object, pendulum_demos: Demonstrations, tmp_path: Path) -> None:
    from tests.algorithms.test_model_files import rewrite

    model = _build("ppo", "paper", pendulum_demos)
    model.save(tmp_path / "m.zip")
    record = {"policy_class": "ClippedMembersActorCriticPolicy", "policy_kwargs": {"clipped_members": count}, "state": False}
    bad = rewrite(tmp_path / "m.zip", tmp_path / "bad.zip", data={stock_zip.EXTRAS: record})
    with pytest.raises(DgacError, match=r"clipped_members must be a whole number from 2 to 64, got") as info:
        load_model(bad)
    assert "\n" not in str(info.value)
