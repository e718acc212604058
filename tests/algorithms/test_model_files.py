"""The safe model loader: every model dgac saves round-trips exactly; no code from a zip runs; bad zips get one line."""

from __future__ import annotations

import base64
import io
import json
import pathlib
import zipfile
from pathlib import Path

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm

from dgac.algorithms import ALGORITHM_PRESETS, get_adapter, get_preset, stock_zip
from dgac.algorithms.model_files import MAX_DATA_BYTES, algorithm_of, load_model
from dgac.algorithms.policies import AnchoredTD3Policy, FixedObservationNormalizer
from dgac.data import Demonstrations
from dgac.errors import DgacError
from dgac.pretraining.pipeline import policy_kwargs_for

ENV = "Pendulum-v1"


def stock_class(cls: type) -> type:
    """The SB3 / sb3-contrib class ``cls`` is or extends."""
    return next(c for c in cls.__mro__ if c.__module__.split(".")[0] in ("stable_baselines3", "sb3_contrib"))
# Every preset of every algorithm, and TD3's anchored variant (its own policy class).
PRESETS = [(algo, name) for algo, presets in ALGORITHM_PRESETS.items() for name in presets] + [
    ("td3", "sb3:actor_anchor_alpha=0.5")
]


class Touch:
    """A pickle payload that creates ``marker`` when unpickled (benign: it only makes an empty file)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[pathlib.Path]]:
        return pathlib.Path.touch, (pathlib.Path(self.marker),)


def payload_record(marker: Path, **readable: object) -> dict[str, object]:
    """A ``data`` field as SB3 writes a pickled one, whose unpickling creates ``marker``."""
    serialized = base64.b64encode(cloudpickle.dumps(Touch(marker))).decode()
    return {":type:": "<class 'pathlib.PosixPath'>", ":serialized:": serialized, **readable}


def rewrite(src: Path, dst: Path, *, data: dict[str, object] | None = None, members: dict[str, bytes] | None = None,
            drop: tuple[str, ...] = ()) -> Path:
    """A copy of the zip ``src`` with its ``data`` fields updated and members added, replaced or dropped."""
    with zipfile.ZipFile(src) as archive:
        contents = {name: archive.read(name) for name in archive.namelist()}
    record = json.loads(contents["data"])
    record.update(data or {})
    contents["data"] = json.dumps(record).encode()
    contents.update(members or {})
    with zipfile.ZipFile(dst, "w") as archive:
        for name, raw in contents.items():
            if name not in drop:
                archive.writestr(name, raw)
    return dst


def plant_payload(src: Path, dst: Path, marker: Path, key: str = "note") -> Path:
    """``src`` with a cloudpickle payload under ``key`` of its ``data`` JSON (as a crafted SB3 zip carries one)."""
    return rewrite(src, dst, data={key: payload_record(marker)})


def _build(algo: str, preset: str, policy_kwargs: dict[str, object] | None = None) -> BaseAlgorithm:
    hyperparams = get_preset(preset, algo)
    kwargs = hyperparams.policy_kwargs() if policy_kwargs is None else policy_kwargs
    return get_adapter(algo).build(gym.make(ENV), hyperparams, kwargs, seed=5)


def _observations() -> np.ndarray:
    return np.random.default_rng(0).uniform(-1, 1, size=(32, 3)).astype(np.float32)


def assert_same_model(got: BaseAlgorithm, want: BaseAlgorithm) -> None:
    """Same stock class, policy class, kwargs, spaces, every weight and every prediction, to the last bit.

    The classes are compared as the stock SB3 / sb3-contrib class each is or extends: dgac builds and loads
    subclasses (PPOWithValueFit, and every model as one that saves as the stock class, stock_zip.saving_class).
    """
    assert stock_class(type(got)) is stock_class(type(want))
    assert type(got.policy) is type(want.policy)
    assert got.policy_kwargs == want.policy_kwargs
    assert got.observation_space == want.observation_space and got.action_space == want.action_space
    np.testing.assert_array_equal(got.action_space.low, want.action_space.low)
    np.testing.assert_array_equal(got.action_space.high, want.action_space.high)
    mine, theirs = got.policy.state_dict(), want.policy.state_dict()
    assert list(mine) == list(theirs)
    for key in theirs:
        assert torch.equal(mine[key], theirs[key]), key
    obs = _observations()
    np.testing.assert_array_equal(got.predict(obs, deterministic=True)[0], want.predict(obs, deterministic=True)[0])


def assert_same_stock_predictions(
    plain: BaseAlgorithm, model: BaseAlgorithm, *, exact: bool, obs: np.ndarray | None = None
) -> None:
    """``plain`` (SB3's load of ``model``'s zip) acts as ``model``, and its critic values (or Q) are ``model``'s."""
    obs = _observations() if obs is None else obs.astype(np.float32)
    close = np.testing.assert_array_equal if exact else lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5)
    close(plain.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    with torch.no_grad():
        tensor = torch.as_tensor(obs)
        if hasattr(model.policy, "predict_values"):
            close(plain.policy.predict_values(tensor).numpy(), model.policy.predict_values(tensor).numpy())
        else:
            actions = model.policy.actor(tensor)
            for mine, theirs in zip(plain.policy.critic(tensor, actions), model.policy.critic(tensor, actions), strict=True):
                close(mine.numpy(), theirs.numpy())


@pytest.mark.parametrize(("algo", "preset"), PRESETS)
def test_every_model_dgac_saves_loads_with_its_weights_and_predictions(algo: str, preset: str, tmp_path: Path) -> None:
    model = _build(algo, preset)
    model.save(tmp_path / "m.zip")
    for env in (None, gym.make(ENV)):
        loaded = load_model(tmp_path / "m.zip", env=env)
        assert stock_class(type(loaded)) is get_adapter(algo).algorithm_class
        assert_same_model(loaded, model)
    if "actor_anchor_alpha" in preset:
        assert type(loaded.policy) is AnchoredTD3Policy
    # SB3's own load reads it as the stock policy dgac's extends: the same weights (less TD3's anchor prior).
    plain = get_adapter(algo).algorithm_class.load(tmp_path / "m.zip", device="cpu")
    assert type(plain.policy) is stock_zip.stock_policy_class(type(model.policy))
    assert_same_stock_predictions(plain, model, exact=True)


@pytest.mark.parametrize("algo", sorted(ALGORITHM_PRESETS))
def test_a_pretrained_model_with_the_observation_normaliser_round_trips(
    algo: str, pendulum_demos: Demonstrations, tmp_path: Path
) -> None:
    preset = next(iter(ALGORITHM_PRESETS[algo]))  # the default: paper for the on-policy family
    kwargs = policy_kwargs_for(pendulum_demos, get_preset(preset, algo), normalize_observations=True)
    model = _build(algo, preset, kwargs)
    model.save(tmp_path / "m.zip")
    loaded = load_model(tmp_path / "m.zip", env=gym.make(ENV))
    assert loaded.policy_kwargs["features_extractor_class"] is FixedObservationNormalizer
    assert loaded.policy_kwargs["features_extractor_kwargs"] == kwargs["features_extractor_kwargs"]
    assert_same_model(loaded, model)
    # SB3's own load: the normaliser folded into the first layers, the same outputs to float rounding.
    plain = get_adapter(algo).algorithm_class.load(tmp_path / "m.zip", device="cpu")
    assert "features_extractor_class" not in plain.policy_kwargs
    assert_same_stock_predictions(plain, model, exact=False, obs=pendulum_demos.all_observations()[:64])


@pytest.mark.parametrize(("algo", "preset"), [("ppo", "sb3:n_steps=64,batch_size=32"), ("sac", "sb3:learning_starts=16")])
def test_a_trained_model_keeps_its_counters_hyperparameters_and_optimizer_states(
    algo: str, preset: str, tmp_path: Path
) -> None:
    model = _build(algo, preset)
    model.learn(64)
    model.save(tmp_path / "m.zip")
    loaded, plain = load_model(tmp_path / "m.zip"), type(model).load(tmp_path / "m.zip", device="cpu")
    assert_same_model(loaded, plain)
    data = json.loads(zipfile.ZipFile(tmp_path / "m.zip").read("data"))
    for key, value in data.items():
        if not (isinstance(value, dict) and ":serialized:" in value):
            assert getattr(loaded, key) == getattr(plain, key), key
    assert loaded.num_timesteps == 64 and loaded._n_updates == plain._n_updates > 0
    for name in ("clip_range", "lr_schedule"):
        if hasattr(plain, name):
            assert getattr(loaded, name)(0.3) == getattr(plain, name)(0.3), name
    optimizers = ["policy.optimizer"] if algo == "ppo" else ["actor.optimizer", "critic.optimizer", "ent_coef_optimizer"]
    for name in optimizers:
        mine, theirs = (eval(f"m.{name}").state_dict() for m in (loaded, plain))  # noqa: S307 (attribute paths)
        assert repr(mine) == repr(theirs), name
    if algo == "sac":
        assert torch.equal(loaded.log_ent_coef, plain.log_ent_coef)


@pytest.mark.parametrize("algo", ["sac", "td3", "tqc", "ppo", "ars"])
def test_every_expert_algorithm_loads_with_its_weights_and_predictions(algo: str, tmp_path: Path) -> None:
    from stable_baselines3.common.noise import NormalActionNoise

    from dgac.experiments.runs.experts import _algorithm_classes

    cls = _algorithm_classes()[algo]
    noise = {"action_noise": NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))} if algo == "td3" else {}
    cls("LinearPolicy" if algo == "ars" else "MlpPolicy", gym.make(ENV), seed=0, **noise).save(tmp_path / "m.zip")
    assert algorithm_of(tmp_path / "m.zip") is cls
    assert_same_model(load_model(tmp_path / "m.zip", env=gym.make(ENV)), cls.load(tmp_path / "m.zip", device="cpu"))


def test_the_algorithm_is_read_from_the_policy_reference_without_unpickling(tmp_path: Path) -> None:
    for algo, preset in PRESETS:
        _build(algo, preset).save(tmp_path / f"{algo}.zip")
        assert algorithm_of(tmp_path / f"{algo}.zip") is get_adapter(algo).algorithm_class



ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("path", sorted(ROOT.glob("data/demos/*/expert.zip")), ids=lambda p: p.parent.name)
def test_every_committed_model_zip_loads_as_sb3_loads_it(path: Path) -> None:
    loaded = load_model(path)
    want = algorithm_of(path).load(path, device="cpu")
    assert type(loaded.policy) is type(want.policy)
    obs = np.stack([loaded.observation_space.sample() for _ in range(8)])
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], want.predict(obs, deterministic=True)[0])


def _class_pickle(module: str, name: str) -> str:
    """What cloudpickle writes for a class by reference (``module.name``), built by hand so the module need not exist."""
    raw = b"\x80\x04" + b"".join(b"\x8c" + bytes([len(t)]) + t.encode() for t in (module, name)) + b"\x93."
    return base64.b64encode(raw).decode()


def _two_group_optimizer(model: BaseAlgorithm) -> bytes:
    """The policy optimizer's state as dgac's split-rate optimizer kept it in two groups: without, then with, the value net."""
    state = model.policy.optimizer.state_dict()
    (group,) = state["param_groups"]
    params = list(model.policy.parameters())
    value = {id(p) for p in model.policy.value_parameters()}
    order = [i for i, p in enumerate(params) if id(p) not in value] + [i for i, p in enumerate(params) if id(p) in value]
    n_policy = len(params) - len(value)
    groups = [
        {**group, "params": list(range(n_policy)), "lr_scale": 1.0},
        {**group, "params": list(range(n_policy, len(params))), "lr_scale": model.policy.value_lr_scale},
    ]
    buffer = io.BytesIO()
    torch.save({"state": {k: state["state"][i] for k, i in enumerate(order) if i in state["state"]}, "param_groups": groups}, buffer)
    return buffer.getvalue()


def test_a_zip_naming_dgacs_policy_classes_by_their_earlier_module_loads(
    pendulum_demos: Demonstrations, tmp_path: Path
) -> None:
    # dgac wrote its policy classes into the zip, from dgac.pretraining.policies, and kept the
    # split learning rate's optimizer in two parameter groups.
    kwargs = policy_kwargs_for(pendulum_demos, get_preset("paper", "ppo"), normalize_observations=True)
    model = _build("ppo", "paper", kwargs)
    model.learn(64)  # an optimizer with state to carry
    BaseAlgorithm.save(model, tmp_path / "m.zip")  # SB3's own save: the zip names dgac's classes
    record = json.loads(zipfile.ZipFile(tmp_path / "m.zip").read("data"))
    assert stock_zip.EXTRAS not in record
    policy = record["policy_class"]
    policy[":serialized:"] = _class_pickle("dgac.pretraining.policies", type(model.policy).__name__)
    policy_kwargs = {
        key: value.replace("dgac.algorithms.policies", "dgac.pretraining.policies") if isinstance(value, str) else value
        for key, value in record["policy_kwargs"].items()
    }
    assert "dgac.pretraining.policies" in json.dumps(policy_kwargs)
    earlier = rewrite(
        tmp_path / "m.zip", tmp_path / "earlier.zip", data={"policy_class": policy, "policy_kwargs": policy_kwargs},
        members={"policy.optimizer.pth": _two_group_optimizer(model)},
    )
    loaded = load_model(earlier)
    assert_same_model(loaded, model)
    assert repr(loaded.policy.optimizer.state_dict()) == repr(model.policy.optimizer.state_dict())


# ------------------------------------------------------------------ attacks
@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("saved") / "ppo.zip"
    _build("ppo", "sb3:n_steps=64,batch_size=64").save(path)  # its policy_kwargs are pickled (they hold a class)
    return path


@pytest.mark.parametrize("key", ["note", "policy_class", "lr_schedule", "_last_obs", "train_freq"])
def test_a_pickled_payload_never_runs_and_the_refusal_names_the_opt_in(key: str, saved: Path, tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    zip_path = plant_payload(saved, tmp_path / "evil.zip", marker, key=key)
    if key in ("note", "policy_class"):
        with pytest.raises(DgacError, match=r"which could run code, so dgac does not load it; if you trust the file, "
                                            r"pass --trust-model-file") as info:
            load_model(zip_path)
        assert "\n" not in str(info.value)
        with pytest.raises(DgacError, match="--trust-model-file"):
            algorithm_of(zip_path) if key == "policy_class" else load_model(zip_path, env=gym.make(ENV))
    else:
        # Fields dgac rebuilds or SB3 recomputes: the payload is dropped, unread.
        assert_same_model(load_model(zip_path), PPO.load(saved, device="cpu"))
    assert not marker.exists()


@pytest.mark.parametrize("key", ["observation_space", "action_space", "policy_kwargs"])
def test_a_payload_in_a_field_with_a_readable_form_is_ignored_for_that_form(key: str, saved: Path, tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    original = json.loads(zipfile.ZipFile(saved).read("data"))[key]
    readable = {k: v for k, v in original.items() if not k.startswith(":")}
    zip_path = rewrite(saved, tmp_path / "evil.zip", data={key: {**payload_record(marker, **readable), ":type:": original[":type:"]}})
    assert_same_model(load_model(zip_path), PPO.load(saved, device="cpu"))
    assert not marker.exists()


def test_a_policy_class_outside_the_allow_list_is_refused(saved: Path, tmp_path: Path) -> None:
    reference = {":type:": "<class 'type'>", ":serialized:": base64.b64encode(cloudpickle.dumps(zipfile.ZipFile)).decode()}
    zip_path = rewrite(saved, tmp_path / "other.zip", data={"policy_class": reference})
    with pytest.raises(DgacError, match=r"uses the policy class zipfile.ZipFile, which is not an SB3, sb3-contrib or dgac "
                                        r"policy; dgac does not import it; if you trust the file, pass --trust-model-file"):
        load_model(zip_path)


@pytest.mark.parametrize(("field", "value"), [
    ("activation_fn", "<class 'os.system'>"),
    ("optimizer_class", "<class 'builtins.eval'>"),
    ("features_extractor_kwargs", "{'mean': array([0., 1.])}"),
])
def test_policy_kwargs_outside_the_allow_lists_are_refused(field: str, value: str, saved: Path, tmp_path: Path) -> None:
    kwargs = {":type:": "<class 'dict'>", ":serialized:": "AAAA", "net_arch": [8], field: value}
    zip_path = rewrite(saved, tmp_path / "kwargs.zip", data={"policy_kwargs": kwargs})
    with pytest.raises(DgacError, match=rf"policy_kwargs {field} .*if you trust the file, pass --trust-model-file$"):
        load_model(zip_path)


def test_a_state_dict_that_unpickles_code_is_refused(saved: Path, tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    buffer = io.BytesIO()
    torch.save({"weights": Touch(marker)}, buffer)
    zip_path = rewrite(saved, tmp_path / "evil.zip", members={"policy.pth": buffer.getvalue()})
    with pytest.raises(DgacError, match=r"policy.pth is not a plain PyTorch state dict .*--trust-model-file"):
        load_model(zip_path)
    assert not marker.exists()


def test_trust_model_file_is_sb3s_own_load_which_runs_the_payload(saved: Path, tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    zip_path = plant_payload(saved, tmp_path / "benign.zip", marker)
    model = load_model(zip_path, trust=True)
    assert marker.exists()  # what the default refuses: the file's code ran
    assert_same_model(model, PPO.load(saved, device="cpu"))


# --------------------------------------------------------------- bad files
def test_a_space_that_is_not_the_envs_is_refused(saved: Path) -> None:
    with pytest.raises(DgacError, match=r"was saved for the observation_space Box\(.*\(3,\), float32\), the environment "
                                        r"has Box\(.*\(4,\), float32\); use the model trained on this environment$"):
        load_model(saved, env=gym.make("CartPole-v1"))


class _Boxed(gym.Env[np.ndarray, np.ndarray]):
    """An env whose observation has other bounds in each dimension (as the robot's joint limits)."""

    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, size: int) -> None:
        self.observation_space = gym.spaces.Box(-np.arange(1.0, size + 1), np.arange(1.0, size + 1), dtype=np.float32)


def test_a_refused_space_of_many_bounds_is_named_by_its_shape_in_one_line(tmp_path: Path) -> None:
    PPO("MlpPolicy", _Boxed(56), n_steps=64, batch_size=64, device="cpu").save(tmp_path / "m.zip")
    with pytest.raises(DgacError) as caught:
        load_model(tmp_path / "m.zip", env=_Boxed(59))
    assert str(caught.value) == (
        f"{tmp_path / 'm.zip'} was saved for the observation_space Box(per-dimension bounds, (56,), float32), "
        "the environment has Box(per-dimension bounds, (59,), float32); use the model trained on this environment"
    )


def _zip_of(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, raw in members.items():
            archive.writestr(name, raw)
    return path


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d, s: (d / "r.zip").write_bytes(np.random.default_rng(0).bytes(4096)) and d / "r.zip",
         r"r.zip is not a readable model zip \(File is not a zip file\); it may be truncated: copy it again"),
        (lambda d, s: (d / "t.zip").write_bytes(s.read_bytes()[: s.stat().st_size // 2]) and d / "t.zip",
         r"t.zip (is not a readable model zip \(.*\); it may be|holds '.*', which SB3 model zips do not: it is not one, "
         r"or it is) truncated"),
        (lambda d, s: _zip_of(d / "n.zip", {"notes.txt": b"hello"}),
         r"n.zip holds 'notes.txt', which SB3 model zips do not: it is not one, or it is truncated \(copy it again\)$"),
        (lambda d, s: _zip_of(d / "e.zip", {}),
         r"e.zip is a zip without 'data' or 'policy.pth'; it is not an SB3 model zip"),
        (lambda d, s: rewrite(s, d / "p.zip", drop=("policy.pth",)),
         r"p.zip is a zip without 'policy.pth'; it is not an SB3 model zip"),
        (lambda d, s: rewrite(s, d / "x.zip", members={"../../evil.pth": b""}),
         r"x.zip holds '../../evil.pth', which SB3 model zips do not"),
        (lambda d, s: rewrite(s, d / "j.zip", members={"data": b"{not json"}),
         r"j.zip has a broken 'data' record \(.*\); it is not an SB3 model zip"),
        (lambda d, s: rewrite(s, d / "b.zip", members={"data": b" " * (MAX_DATA_BYTES + 1)}),
         rf"b.zip has a 'data' record of {MAX_DATA_BYTES + 1} bytes, more than an SB3 model's; it is not one"),
        (lambda d, s: rewrite(s, d / "c.zip", members={"data": b'{"observation_space": 1}'}),
         r"c.zip stores no policy_class; it is not an SB3 model zip"),
    ],
    ids=["random-bytes", "truncated", "other-zip", "empty-zip", "no-weights", "path-traversal", "bad-json",
         "zip-bomb", "no-policy"],
)
def test_a_file_that_is_not_a_model_zip_gets_one_line(make, message: str, saved: Path, tmp_path: Path) -> None:
    path = make(tmp_path, saved)
    for load in (load_model, algorithm_of):
        with pytest.raises(DgacError, match=message) as info:
            load(path)
        assert "\n" not in str(info.value)


def test_a_checkpoint_takes_the_training_objects_of_the_runs_own_model(tmp_path: Path) -> None:
    model = _build("td3", "sb3")
    model.save(tmp_path / "m.zip")
    reference = _build("td3", "sb3:train_freq=4")
    loaded = load_model(tmp_path / "m.zip", env=gym.make(ENV), reference=reference)
    assert loaded.train_freq == reference.train_freq and loaded.train_freq.frequency == 4
    assert loaded.action_noise is reference.action_noise
    assert_same_model(loaded, model)
    with pytest.raises(DgacError, match=r"holds a TD3Policy policy, the run builds AnchoredTD3Policy; delete the run"):
        load_model(tmp_path / "m.zip", reference=_build("td3", "sb3:actor_anchor_alpha=0.5"))
    with pytest.raises(DgacError, match=r"holds a TD3 model, not a SAC one"):
        load_model(tmp_path / "m.zip", algorithm_class=SAC)
