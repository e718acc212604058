"""Loading SB3 / sb3-contrib model zips without running code from them.

An SB3 zip (``stable_baselines3.common.save_util.save_to_zip_file``) holds a
``data`` JSON of the model's attributes, the state dicts as ``<name>.pth`` files
and two text files. Attributes JSON cannot hold (classes, spaces, schedules,
numpy arrays) are stored as base64 cloudpickle under ``":serialized:"``, beside
a readable form of the object's first-level attributes (``data_to_json``), and
SB3's ``load`` unpickles them (``json_to_data``): a crafted zip runs any code it
likes there. :func:`load_model` never unpickles them. It

- checks the archive's members and their sizes before reading any of them;
- rebuilds what the model needs from allow-lists and readable data: the policy
  class (the pickle must be one bare reference to an allow-listed class, which
  :func:`_global_reference` reads from the opcodes, never executing them), the
  observation and action spaces (from their readable form), ``policy_kwargs``
  (classes only from allow-lists of torch activations, optimizers and feature
  extractors), constant and linear schedules;
- leaves run state to SB3 to recompute (the last observation, the episode-info
  buffers, ARS's weight vector) and takes training-only objects it cannot rebuild
  (other schedules, ``train_freq``, action noise) from a ``reference`` model built
  from dgac's own settings, or else the algorithm's defaults;
- refuses every other pickled field with a one-line error naming
  ``--trust-model-file``;
- loads the weights with ``torch.load(..., weights_only=True)``.

The result is then built by SB3's own ``load``, given a copy of the archive whose
``data`` holds only plain JSON and the rebuilt objects as ``custom_objects`` (SB3's
documented way to replace stored objects), so that SB3 keeps doing what it knows
best (set-up order, version fixes, exact weight loading). ``trust=True`` is SB3's
plain ``load``, for files the user vouches for.

dgac saves its policies as the stock ones they extend, with what it adds beside
(:mod:`dgac.algorithms.stock_zip`); both loaders put dgac's policy class, its
keyword arguments and its tensors back. Zips that name dgac's policy classes
themselves (:data:`SAVED_MODULES`) load too.
"""

from __future__ import annotations

import base64
import binascii
import io
import json
import os
import pickle
import pickletools
import re
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm

from dgac.algorithms import stock_zip
from dgac.errors import DgacError

TRUST_FLAG = "--trust-model-file"
"""The command-line opt-in to SB3's own (code-running) loader."""

MAX_FILE_BYTES = 2**30
"""Largest model zip read (1 GiB; dgac's models are a few MB)."""
MAX_DATA_BYTES = 16 * 2**20
"""Largest ``data`` JSON read (dgac's are about 10 KB)."""
MAX_MEMBERS = 64
"""Most archive members (SB3 writes at most about ten)."""

_TEXT_MEMBERS = ("data", "_stable_baselines3_version", "system_info.txt", stock_zip.STATE_MEMBER)
# SB3 names each state dict after the attribute it restores ("policy",
# "actor.optimizer", "pytorch_variables"): dotted identifiers, no directories.
_PTH_MEMBER = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*\.pth", re.ASCII)

# Pickled fields by what is done with them, besides those rebuilt from readable
# data (policy_class, observation_space, action_space, policy_kwargs).
_SCHEDULES = ("learning_rate", "lr_schedule", "clip_range", "clip_range_vf", "delta_std_schedule")
_TRAINING_OBJECTS = ("train_freq", "action_noise", "target_entropy", "replay_buffer_class", "rollout_buffer_class")
# SB3 recomputes these on load or on the next learn(): the last observation and
# episode starts (a resumed env is reset or replayed), the episode-info buffers
# (logging only), ARS's weight vector (_setup_model takes it from the policy).
# Dropped even where JSON holds them (ARS keeps a plain list of episode infos),
# since SB3 recreates the two buffers only together.
_RUN_STATE = ("_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer", "weights")
# A plain field never applied: SB3's load builds an env from a string (gym.make,
# which imports any "module:Env" it names) when it is given none.
_IGNORED_PLAIN = ("env",)


@dataclass(frozen=True)
class ModelFile:
    """A model zip's contents, checked but not unpickled.

    Attributes:
        path: Where it was read from.
        data: The ``data`` JSON (pickled fields still as their JSON wrappers).
        members: Every archive member's bytes by name.
    """

    path: str
    data: dict[str, Any]
    members: dict[str, bytes]

    def pickled(self, key: str) -> dict[str, Any] | None:
        """The JSON wrapper of a pickled field, or None if ``key`` is plain JSON or absent."""
        value = self.data.get(key)
        return value if isinstance(value, dict) and ":serialized:" in value else None


def read_model_file(path: str | os.PathLike[str]) -> ModelFile:
    """Read a model zip, checking its members and their sizes first; nothing is unpickled.

    Raises:
        DgacError: One line, if it is missing, too large, not a zip, truncated or
            not an SB3 model.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise DgacError(f"no model file at {path}; pass the .zip written by SB3's model.save or 'dgac pretrain'")
    size = os.path.getsize(path)
    if size > MAX_FILE_BYTES:
        raise DgacError(f"{path} is {size} bytes, more than a model zip dgac reads ({MAX_FILE_BYTES}); check the path")
    with open(path, "rb") as handle:
        raw = handle.read(MAX_FILE_BYTES + 1)
    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as archive:
            infos = archive.infolist()
            _check_members(path, infos)
            members = {info.filename: archive.read(info) for info in infos}
    except DgacError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, NotImplementedError, ValueError, OSError) as exc:
        raise DgacError(f"{path} is not a readable model zip ({_one_line(exc)}); it may be truncated: copy it again") from None
    try:
        data = json.loads(members["data"].decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise DgacError(f"{path} has a broken 'data' record ({_one_line(exc)}); it is not an SB3 model zip") from None
    if not isinstance(data, dict):
        raise DgacError(f"{path} has a 'data' record that is not a JSON object; it is not an SB3 model zip")
    return ModelFile(path=path, data=data, members=members)


def policy_kwargs_of(path: str | os.PathLike[str] | ModelFile) -> dict[str, Any]:
    """The ``policy_kwargs`` a model zip builds its policy with (dgac's on top of SB3's), read without unpickling.

    Raises:
        DgacError: One line, as :func:`read_model_file`, or for kwargs that hold
            objects dgac does not rebuild.
    """
    file = path if isinstance(path, ModelFile) else read_model_file(path)
    wrapper = file.pickled("policy_kwargs")
    stored = _policy_kwargs(file.path, wrapper) if wrapper is not None else {}
    extras = stock_zip.read_extras(file.path, file.data, file.members)
    return {**stored, **(extras.policy_kwargs if extras is not None else {})}


def _check_members(path: str, infos: list[zipfile.ZipInfo]) -> None:
    names = [info.filename for info in infos]
    if len(names) > MAX_MEMBERS:
        raise DgacError(f"{path} has {len(names)} archive members, more than an SB3 model's; it is not one")
    if len(set(names)) != len(names):
        raise DgacError(f"{path} names an archive member twice; it is not an SB3 model zip")
    strange = [n for n in names if n not in _TEXT_MEMBERS and not _PTH_MEMBER.fullmatch(n)]
    if strange:
        # A truncated SB3 zip lands here too: zipfile then finds the directory of a
        # state dict (itself a zip, stored uncompressed) and lists its members.
        raise DgacError(
            f"{path} holds {strange[0]!r}, which SB3 model zips do not: it is not one, or it is truncated (copy it again)"
        )
    missing = [n for n in ("data", "policy.pth") if n not in names]
    if missing:
        raise DgacError(
            f"{path} is a zip without {' or '.join(repr(m) for m in missing)}; it is not an SB3 model zip "
            "(pass the .zip written by SB3's model.save or 'dgac pretrain')"
        )
    data = next(info for info in infos if info.filename == "data")
    if data.file_size > MAX_DATA_BYTES:
        raise DgacError(f"{path} has a 'data' record of {data.file_size} bytes, more than an SB3 model's; it is not one")
    total = sum(info.file_size for info in infos)
    if total > MAX_FILE_BYTES:
        raise DgacError(f"{path} unpacks to {total} bytes, more than a model zip dgac reads ({MAX_FILE_BYTES})")


def algorithm_of(path: str | os.PathLike[str] | ModelFile) -> type[BaseAlgorithm]:
    """The stock SB3 / sb3-contrib class that saved a model zip (read from the archive, nothing unpickled)."""
    file = path if isinstance(path, ModelFile) else read_model_file(path)
    module, name = _class_reference(file, "policy_class")
    policy = _allowed_policies().get((module, name))
    modules = [c.__module__ for c in policy.__mro__] if policy is not None else [module]
    return _algorithm_from(modules, file.data, file.path)


def _algorithm_from(policy_modules: list[str], data: Mapping[str, Any], path: str) -> type[BaseAlgorithm]:
    import sb3_contrib
    import stable_baselines3

    # SB3 archives do not name their algorithm. Off-policy policies live in the
    # algorithm's own module (stable_baselines3.sac.policies); on-policy ones share
    # ActorCriticPolicy, so we tell them apart by the hyperparameters each stores.
    # A policy subclass (dgac's AnchoredSACPolicy) counts as the SB3 policy it extends.
    module = next((m for m in policy_modules if m.split(".")[0] in ("stable_baselines3", "sb3_contrib")), "")
    parts = module.split(".")
    name = parts[1] if len(parts) > 2 and parts[1] != "common" else None
    if name is None:
        if "cg_max_steps" in data:
            name = "trpo"
        elif "clip_range" in data:
            name = "ppo"
        elif "n_steps" in data and "n_epochs" not in data:
            # A2C keeps no setting of its own (not even rms_prop_eps); it is the
            # on-policy algorithm with rollouts but neither PPO's epochs nor TRPO's CG.
            name = "a2c"
    for package in (stable_baselines3, sb3_contrib):
        for attr in dir(package):
            if name and attr.lower() == name.lower():
                return getattr(package, attr)
    raise DgacError(f"cannot tell which SB3 algorithm saved {path}; load it with that algorithm's .load")


def load_model(
    path: str | os.PathLike[str],
    *,
    env: gym.Env | None = None,
    algorithm_class: type[BaseAlgorithm] | None = None,
    reference: BaseAlgorithm | None = None,
    trust: bool = False,
) -> BaseAlgorithm:
    """Load a model zip on the CPU without running code stored in it (unless ``trust``).

    The model acts exactly as saved (same weights, same predictions). Settings
    that only steer training and that the file stores as pickled objects it cannot
    rebuild come from ``reference``, or else are the algorithm's defaults.

    Args:
        path: The zip.
        env: The environment the model will act in: its spaces, which must match the
            file's, become the model's (exact bounds; the file's readable form of
            them is rounded). The model is not attached to it.
        algorithm_class: The class to load as (a subclass of the one that saved
            it, e.g. the class a preset builds); None: the saving class.
        reference: A model built from the run's own settings: its schedules,
            ``train_freq`` and action noise replace the file's, and its policy class
            must be the file's.
        trust: Use SB3's own ``load``, which unpickles (runs) whatever the file
            holds: only for files you trust.

    Raises:
        DgacError: One line, for a file that is not an SB3 model, is broken, holds
            code dgac does not run (naming ``--trust-model-file``), or does not fit
            ``env`` or ``algorithm_class``.
    """
    file = read_model_file(path)
    saved_by = algorithm_of(file)
    cls = algorithm_class or saved_by
    if not issubclass(cls, saved_by):
        raise DgacError(f"{file.path} holds a {saved_by.__name__} model, not a {cls.__name__} one")
    cls = stock_zip.saving_class(cls)
    extras = stock_zip.read_extras(file.path, file.data, file.members)
    if trust:
        if extras is None:
            return _sb3_load(cls, file.path, file.path, {})
        # SB3 unpickles the stock fields; dgac's policy class and kwargs go on top of them.
        from stable_baselines3.common.save_util import json_to_data

        stored = json_to_data(json.dumps({k: file.data[k] for k in ("policy_class", "policy_kwargs") if k in file.data}))
        custom = {
            "policy_class": extras.policy_class or stored["policy_class"],
            "policy_kwargs": {**stored.get("policy_kwargs", {}), **extras.policy_kwargs},
        }
        plain = {k: v for k, v in file.data.items() if k != stock_zip.EXTRAS}
        return _sb3_load(cls, _archive(file, plain, extras, {}), file.path, custom)
    for name, raw in file.members.items():
        if name.endswith(".pth") or name == stock_zip.STATE_MEMBER:
            _check_weights(file.path, name, raw)
    plain, custom = _sanitise(file, cls, extras, env=env, reference=reference)
    replaced = _one_group_optimizer(file, custom)
    return _sb3_load(cls, _archive(file, plain, extras, replaced), file.path, custom)


def _sb3_load(cls: type[BaseAlgorithm], source: Any, path: str, custom: dict[str, Any]) -> BaseAlgorithm:
    try:
        return cls.load(source, device="cpu", custom_objects=custom)
    except DgacError:
        raise
    except (ValueError, KeyError, RuntimeError, TypeError, AttributeError, AssertionError, IndexError,
            pickle.UnpicklingError, EOFError, zipfile.BadZipFile, ModuleNotFoundError) as exc:
        raise DgacError(f"cannot load the model at {path}: {type(exc).__name__}: {_one_line(exc)}") from None


def _check_weights(path: str, name: str, raw: bytes) -> None:
    """Refuse a state dict that is more than tensors and plain containers (torch's weights-only unpickler)."""
    try:
        torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError or others for a bad file
        raise DgacError(
            f"{path}: {name} is not a plain PyTorch state dict ({_one_line(exc)}); dgac does not load it "
            f"(pass {TRUST_FLAG} only if you trust the file)"
        ) from None


def _archive(
    file: ModelFile, plain: dict[str, Any], extras: stock_zip.Extras | None, replaced: dict[str, bytes]
) -> io.BytesIO:
    """A copy of the archive with ``plain`` as its ``data`` and dgac's policy state (SB3's layout: save_util.save_to_zip_file)."""
    members = dict(file.members)
    if extras is not None:
        members["policy.pth"] = stock_zip.dgac_state(file.path, file.members, extras)
    members.update(replaced)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("data", json.dumps(plain))
        for name, raw in members.items():
            if name not in ("data", stock_zip.STATE_MEMBER):
                archive.writestr(name, raw)
    buffer.seek(0)
    return buffer


def _one_group_optimizer(file: ModelFile, custom: dict[str, Any]) -> dict[str, bytes]:
    """For a zip of a split-learning-rate policy whose optimizer had two parameter groups: its state as one group.

    Its groups listed the policy's parameters without, then with, the value net's;
    dgac's optimizer (:class:`~dgac.algorithms.policies.ValueScaledAdam`) keeps them
    in one group in the policy's order, as the stock optimizer does.
    """
    from dgac.algorithms.policies import SplitLrActorCriticPolicy

    raw = file.members.get("policy.optimizer.pth")
    policy_class = custom.get("policy_class")
    if raw is None or not (isinstance(policy_class, type) and issubclass(policy_class, SplitLrActorCriticPolicy)):
        return {}
    state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    groups = state.get("param_groups", []) if isinstance(state, dict) else []
    if len(groups) != 2:
        return {}
    with torch.random.fork_rng(devices=[]):  # a throw-away policy, for its parameters' order only
        policy = policy_class(
            custom["observation_space"], custom["action_space"], lambda _: 0.0, **custom.get("policy_kwargs", {})
        )
    params = list(policy.parameters())
    value = {id(p) for p in policy.value_parameters()}
    order = [i for i, p in enumerate(params) if id(p) not in value] + [i for i, p in enumerate(params) if id(p) in value]
    saved = [*groups[0]["params"], *groups[1]["params"]]
    if len(saved) != len(params):
        raise DgacError(f"{file.path}: its optimizer holds {len(saved)} parameters, its policy {len(params)}; it is broken")
    index = dict(zip(saved, order, strict=True))
    group = {k: v for k, v in groups[0].items() if k not in ("params", "lr_scale")}
    merged = {"state": {index[i]: s for i, s in state["state"].items()}, "param_groups": [{**group, "params": list(range(len(params)))}]}
    buffer = io.BytesIO()
    torch.save(merged, buffer)
    return {"policy.optimizer.pth": buffer.getvalue()}


def _sanitise(
    file: ModelFile,
    cls: type[BaseAlgorithm],
    extras: stock_zip.Extras | None,
    *,
    env: gym.Env | None,
    reference: BaseAlgorithm | None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The plain fields SB3 may apply, and the objects rebuilt for the pickled ones (None placeholders in ``plain``)."""
    policy_class = _policy_class(file, extras)
    if reference is not None and policy_class is not reference.policy_class:
        raise DgacError(
            f"{file.path} holds a {policy_class.__name__} policy, the run builds {reference.policy_class.__name__}; "
            "delete the run directory to start over"
        )
    # SB3's load copies every field onto the model. Plain JSON is data, but a field
    # named after a method or class attribute (``_setup_model``, ``policy_aliases``)
    # would shadow it; only instance attributes and names the class lacks may be set.
    probe = vars(cls(policy=policy_class, env=None, device="cpu", _init_setup_model=False))
    plain: dict[str, Any] = {}
    custom: dict[str, Any] = {}
    for key, value in file.data.items():
        wrapper = file.pickled(key)
        if wrapper is None:
            settable = key.isidentifier() and not key.startswith("__") and (key in probe or not hasattr(cls, key))
            if settable and key not in _IGNORED_PLAIN and key not in _RUN_STATE and key != stock_zip.EXTRAS:
                plain[key] = value
            continue
        rebuilt = _rebuild(file, key, wrapper, policy_class=policy_class, env=env, reference=reference)
        if rebuilt is not _DROP:
            plain[key] = None  # replaced by custom_objects, which SB3 applies to keys present only
            custom[key] = rebuilt
    if extras is not None and extras.policy_kwargs:
        stored = custom.get("policy_kwargs", plain.get("policy_kwargs"))
        plain["policy_kwargs"] = None
        custom["policy_kwargs"] = {**(stored if isinstance(stored, dict) else {}), **extras.policy_kwargs}
    for key in ("observation_space", "action_space"):
        if key not in custom:
            raise DgacError(f"{file.path} stores no readable {key}; it is not an SB3 model zip dgac can rebuild")
    if file.pickled("target_entropy") is not None and "target_entropy" not in custom:
        # A numpy scalar (TQC's); its default, "auto", is minus the action dimension,
        # which the algorithm would compute from an env that a loaded model lacks.
        plain["target_entropy"] = None
        custom["target_entropy"] = -np.prod(custom["action_space"].shape).astype(np.float32)
    return plain, custom


_DROP = object()


def _rebuild(
    file: ModelFile,
    key: str,
    wrapper: dict[str, Any],
    *,
    policy_class: type,
    env: gym.Env | None,
    reference: BaseAlgorithm | None,
) -> Any:
    if key == "policy_class":
        return policy_class
    if key in ("observation_space", "action_space"):
        return _space(file.path, key, wrapper, None if env is None else getattr(env, key))
    if key == "policy_kwargs":
        return _policy_kwargs(file.path, wrapper)
    if key in _RUN_STATE:
        return _DROP
    if key in _SCHEDULES or key in _TRAINING_OBJECTS:
        if reference is not None and hasattr(reference, key):
            return getattr(reference, key)
        schedule = _schedule(wrapper) if key in _SCHEDULES else None
        return _DROP if schedule is None else schedule
    raise DgacError(
        f"{file.path} stores {key!r} as pickled Python ({wrapper.get(':type:', 'unknown type')}), which could run "
        f"code, so dgac does not load it; if you trust the file, pass {TRUST_FLAG} (SB3's own loader runs it)"
    )


# -------------------------------------------------------------- allow-lists
@cache
def _allowed_policies() -> dict[tuple[str, str], type]:
    """Every policy an SB3 / sb3-contrib algorithm names (its ``policy_aliases``), and dgac's own."""
    import sb3_contrib
    import stable_baselines3

    from dgac.algorithms.policies import ANCHORED_POLICIES, SplitLrActorCriticPolicy

    classes: set[type] = {*ANCHORED_POLICIES, SplitLrActorCriticPolicy}
    for package in (stable_baselines3, sb3_contrib):
        for attr in dir(package):
            algo = getattr(package, attr)
            if isinstance(algo, type) and issubclass(algo, BaseAlgorithm):
                classes.update(c for c in algo.policy_aliases.values() if isinstance(c, type))
    return _by_reference(classes)


@cache
def _allowed_kwarg_classes() -> dict[str, dict[tuple[str, str], type]]:
    """Classes ``policy_kwargs`` may name, by key: element-wise activations, optimizers, feature extractors."""
    from stable_baselines3.common.torch_layers import CombinedExtractor, FlattenExtractor, NatureCNN

    from dgac.algorithms.policies import FixedObservationNormalizer

    nn, optim = torch.nn, torch.optim
    activations = {
        nn.ReLU, nn.Tanh, nn.ELU, nn.LeakyReLU, nn.GELU, nn.SiLU, nn.Mish, nn.Sigmoid, nn.Softplus, nn.SELU,
        nn.CELU, nn.Hardtanh, nn.ReLU6, nn.Hardswish, nn.Hardsigmoid, nn.Softsign, nn.Tanhshrink, nn.PReLU,
        nn.LogSigmoid, nn.Identity,
    }
    optimizers = {
        optim.Adam, optim.AdamW, optim.RMSprop, optim.SGD, optim.Adamax, optim.NAdam, optim.RAdam, optim.Adagrad,
        optim.Adadelta,
    }
    extractors = {FlattenExtractor, NatureCNN, CombinedExtractor, FixedObservationNormalizer}
    return {
        "activation_fn": _by_reference(activations),
        "optimizer_class": _by_reference(optimizers),
        "features_extractor_class": _by_reference(extractors),
    }


SAVED_MODULES: dict[str, tuple[str, ...]] = {"dgac.algorithms.policies": ("dgac.pretraining.policies",)}
"""Other modules by which zips may name dgac's policy classes (where dgac defined them before), by their module."""


def _by_reference(classes: set[type]) -> dict[tuple[str, str], type]:
    """Each class by ``(module, qualname)``, and dgac's also by the modules zips saved earlier name (:data:`SAVED_MODULES`)."""
    references: dict[tuple[str, str], type] = {}
    for c in classes:
        for module in (c.__module__, *SAVED_MODULES.get(c.__module__, ())):
            references[(module, c.__qualname__)] = c
    return references


# ------------------------------------------------------------------ rebuilders
def _class_reference(file: ModelFile, key: str) -> tuple[str, str]:
    """The ``(module, name)`` a pickled class field refers to, read from its opcodes."""
    wrapper = file.pickled(key)
    if wrapper is None:
        raise DgacError(f"{file.path} stores no {key}; it is not an SB3 model zip")
    try:
        payload = base64.b64decode(str(wrapper[":serialized:"]).encode("ascii"), validate=True)
    except (binascii.Error, UnicodeEncodeError) as exc:
        raise DgacError(f"{file.path} has a broken {key} record ({_one_line(exc)}); it is not an SB3 model zip") from None
    reference = _global_reference(payload)
    if reference is None:
        raise DgacError(
            f"{file.path} stores {key} as pickled Python that is more than a reference to a class, which could run "
            f"code, so dgac does not load it; if you trust the file, pass {TRUST_FLAG} (SB3's own loader runs it)"
        )
    return reference


def _global_reference(payload: bytes) -> tuple[str, str] | None:
    """``(module, name)`` if ``payload`` is a pickle of one bare global (a class by reference), else None.

    cloudpickle pickles an importable class by reference: two strings and
    STACK_GLOBAL (or GLOBAL), with framing and memo bookkeeping around them.
    ``pickletools.genops`` only parses; any other opcode (calls, object
    construction) makes this None, so nothing is ever executed.
    """
    pushes = {"SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE"}
    bookkeeping = {"PROTO", "FRAME", "MEMOIZE", "BINPUT", "LONG_BINPUT", "PUT"}
    stack: list[Any] = []
    memo: list[Any] = []
    try:
        for opcode, arg, _ in pickletools.genops(payload):
            name = opcode.name
            if name in pushes:
                stack.append(str(arg))
            elif name == "MEMOIZE":
                if not stack:
                    return None
                memo.append(stack[-1])
            elif name in bookkeeping:
                continue
            elif name == "STACK_GLOBAL":
                if len(stack) < 2 or not all(isinstance(s, str) for s in stack[-2:]):
                    return None
                module, qualname = stack.pop(-2), stack.pop()
                stack.append((module, qualname))
            elif name == "GLOBAL":
                module, _, qualname = str(arg).partition(" ")
                stack.append((module, qualname))
            elif name == "STOP":
                break
            else:
                return None
    except (ValueError, EOFError):
        return None
    if len(stack) != 1 or not isinstance(stack[0], tuple):
        return None
    return stack[0]


def _policy_class(file: ModelFile, extras: stock_zip.Extras | None = None) -> type:
    """The policy class the file names, or dgac's that extends it where :data:`~dgac.algorithms.stock_zip.EXTRAS` says so."""
    module, name = _class_reference(file, "policy_class")
    policy = _allowed_policies().get((module, name))
    if policy is None:
        raise DgacError(
            f"{file.path} uses the policy class {module}.{name}, which is not an SB3, sb3-contrib or dgac policy; "
            f"dgac does not import it; if you trust the file, pass {TRUST_FLAG}"
        )
    if extras is None or extras.policy_class is None:
        return policy
    if stock_zip.stock_policy_class(extras.policy_class) is not policy:
        raise DgacError(
            f"{file.path} records dgac's {extras.policy_class.__name__} on a {policy.__name__}, which it does not "
            "extend; it is not a dgac model zip"
        )
    return extras.policy_class


_CLASS_REPR = re.compile(r"<class '([\w.]+)\.(\w+)'>")


def _policy_kwargs(path: str, wrapper: dict[str, Any]) -> dict[str, Any]:
    """``policy_kwargs`` from its readable form: JSON values as they are, classes from the allow-lists."""
    allowed = _allowed_kwarg_classes()
    kwargs: dict[str, Any] = {}
    for key, value in wrapper.items():
        if key.startswith(":"):
            continue
        if key in allowed:
            match = _CLASS_REPR.fullmatch(value) if isinstance(value, str) else None
            cls = allowed[key].get((match.group(1), match.group(2))) if match else None
            if cls is None:
                raise DgacError(
                    f"{path}: policy_kwargs {key} is {value!r}, not one dgac rebuilds "
                    f"({', '.join(sorted(n for _, n in allowed[key]))}); if you trust the file, pass {TRUST_FLAG}"
                )
            kwargs[key] = cls
        elif isinstance(value, str):
            # SB3's readable form turns every value JSON cannot hold into its str();
            # no SB3 or dgac policy takes a string, so this one was an object.
            raise DgacError(
                f"{path}: policy_kwargs {key} holds a Python object ({value[:60]!r}) that dgac does not rebuild; "
                f"if you trust the file, pass {TRUST_FLAG}"
            )
        else:
            kwargs[key] = value
    return kwargs


def _space(path: str, key: str, wrapper: dict[str, Any], env_space: gym.Space | None) -> gym.Space:
    """A space rebuilt from its readable form; ``env_space``'s bounds where the env's space is the same."""
    kind = wrapper.get(":type:")
    try:
        if kind == "<class 'gymnasium.spaces.box.Box'>":
            dtype = np.dtype(str(wrapper["dtype"]))
            if dtype.kind not in "fiub":
                raise ValueError(f"dtype {dtype}")
            shape = tuple(int(n) for n in wrapper["_shape"])
            low, high = (_array(str(wrapper[k]), shape, dtype) for k in ("low", "high"))
            if env_space is not None:
                return _same_box(path, key, shape, dtype, low, high, env_space)
            return gym.spaces.Box(low=low, high=high, shape=shape, dtype=dtype)
        if kind == "<class 'gymnasium.spaces.discrete.Discrete'>":
            space = gym.spaces.Discrete(int(str(wrapper["n"])), start=int(str(wrapper.get("start", 0))))
            if env_space is not None and env_space != space:
                raise DgacError(f"{path} was saved for the {key} {space}, the environment has {env_space}")
            return space
    except DgacError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise DgacError(f"{path} has an unreadable {key} ({_one_line(exc)}); it is not an SB3 model zip dgac can rebuild") from None
    raise DgacError(
        f"{path} has a {key} of type {kind}, which dgac does not rebuild (Box and Discrete only); "
        f"if you trust the file, pass {TRUST_FLAG}"
    )


def _array(text: str, shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray | None:
    """A numpy array from its ``str()``; None where numpy abbreviated it (``...``)."""
    if "..." in text:
        return None
    tokens = text.replace("[", " ").replace("]", " ").split()
    values = np.array([float(t) for t in tokens], dtype=np.float64)
    if values.size != int(np.prod(shape)):
        raise ValueError(f"{values.size} bounds for shape {shape}")
    return values.astype(dtype).reshape(shape)


def _short_space(space: gym.Space) -> str:
    """``str(space)`` if it fits on a short line, else a Box's shape and dtype (a message stays one line)."""
    text = str(space)
    if "\n" not in text and len(text) <= 100:
        return text
    if isinstance(space, gym.spaces.Box):
        return f"Box(per-dimension bounds, {space.shape}, {space.dtype})"
    return type(space).__name__


def _same_box(
    path: str, key: str, shape: tuple[int, ...], dtype: np.dtype, low: np.ndarray | None, high: np.ndarray | None,
    env_space: gym.Space,
) -> gym.spaces.Box:
    """The env's Box (a copy) if the file's is the same to its printed precision, else a one-line error."""
    same = (
        isinstance(env_space, gym.spaces.Box)
        and env_space.shape == shape
        and env_space.dtype == dtype
        and all(b is None or np.allclose(b, e, equal_nan=True) for b, e in ((low, env_space.low), (high, env_space.high)))
    )
    if not same:
        saved = f"Box(shape {shape}, {dtype})" if low is None else _short_space(gym.spaces.Box(low, high, shape, dtype))
        raise DgacError(
            f"{path} was saved for the {key} {saved}, the environment has {_short_space(env_space)}; "
            "use the model trained on this environment"
        )
    assert isinstance(env_space, gym.spaces.Box)
    return gym.spaces.Box(low=env_space.low.copy(), high=env_space.high.copy(), shape=shape, dtype=dtype)


_NUMBER = r"([-+]?(?:\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?|inf|nan))"
_CONSTANT = re.compile(rf"ConstantSchedule\(val={_NUMBER}\)")
_LINEAR = re.compile(rf"LinearSchedule\(start={_NUMBER}, end={_NUMBER}, end_fraction={_NUMBER}\)")


def _schedule(wrapper: dict[str, Any]) -> Any:
    """SB3's constant and linear schedules from their readable form; None for any other (a function)."""
    from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

    kind = wrapper.get(":type:")
    if kind == "<class 'stable_baselines3.common.utils.FloatSchedule'>":
        inner = str(wrapper.get("value_schedule", ""))
        if match := _CONSTANT.fullmatch(inner):
            return FloatSchedule(ConstantSchedule(float(match.group(1))))
        if match := _LINEAR.fullmatch(inner):
            return FloatSchedule(LinearSchedule(*(float(g) for g in match.groups())))
        return None
    numbers = {k: v for k, v in wrapper.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
    if kind == "<class 'stable_baselines3.common.utils.ConstantSchedule'>" and "val" in numbers:
        return ConstantSchedule(float(numbers["val"]))
    if kind == "<class 'stable_baselines3.common.utils.LinearSchedule'>" and {"start", "end", "end_fraction"} <= set(numbers):
        return LinearSchedule(float(numbers["start"]), float(numbers["end"]), float(numbers["end_fraction"]))
    return None


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 300 else text[:297] + "..."
