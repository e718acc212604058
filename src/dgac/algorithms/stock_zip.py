"""dgac's models as stock SB3 zips, and dgac's policies read back from them.

dgac's policies extend SB3's (:mod:`dgac.algorithms.policies`: a separate value
learning rate, a fixed observation normaliser, TD3's anchored actor loss). A zip
that named them would need dgac to load, so a model dgac builds or loads (an
instance of :func:`saving_class`) saves as the stock policy it extends, which the
algorithm's own ``load`` (``PPO.load``, ``sb3_contrib.TRPO.load``, ...) restores
where dgac is not installed:

- ``policy_class`` is the stock class (``ActorCriticPolicy``, ``TD3Policy``, ...)
  and ``policy_kwargs`` are the stock ones, less dgac's;
- the separate value learning rate needs nothing more: dgac's optimizer keeps the
  stock optimizer's one parameter group and state;
- a fixed observation normaliser is folded into the first layer of every network
  that reads it (``W / std`` and ``b - W mean / std``), so the stock policy gives
  the same outputs to float rounding wherever the normaliser does not clip
  (within ``clip``, 10, standard deviations of the demonstrations' mean in every
  dimension; beyond, dgac's policy clips and the stock one does not);
- TD3's anchor prior (a frozen copy of the actor fine-tuning started from) is left
  out: the stock policy acts as the anchored one and trains as plain TD3;
- clipped members (:class:`~dgac.algorithms.policies.ClippedMembersActorCriticPolicy`)
  become their plain join, one head averaging the members' mean actions
  (:func:`~dgac.algorithms.ensembles.average_stacked_head`): the same policy wherever
  no member's mean is beyond an action bound; beyond, dgac's policy clips each
  member's mean before the mean and the stock one does not.

What dgac adds is kept beside, where SB3 does not look: the readable JSON field
:data:`EXTRAS` of the ``data`` record (dgac's policy class and keyword arguments)
and the archive member :data:`STATE_MEMBER` (the tensors the stock form lacks or
changes: the normaliser's statistics, the layers before folding, the prior).
:func:`read_extras` and :func:`dgac_state` turn them back, so dgac's own loader
(:func:`dgac.algorithms.model_files.load_model`) restores its policy bit for bit:
a resumed run and ``train --init`` continue exactly. A zip that plain SB3 saved
again has no :data:`STATE_MEMBER`; dgac then loads it as the stock model it is.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.save_util import data_to_json, open_path

from dgac.algorithms.ensembles import average_stacked_head
from dgac.algorithms.policies import (
    ANCHOR_FILTERS,
    ANCHORED_POLICIES,
    AnchoredSACPolicy,
    AnchoredTD3Policy,
    ClippedMembersActorCriticPolicy,
    FixedObservationNormalizer,
    SplitLrActorCriticPolicy,
)
from dgac.errors import DgacError

EXTRAS = "dgac"
"""The ``data`` field that records what dgac's policy adds to the stock one (plain JSON)."""
STATE_MEMBER = "dgac_state.pt"
"""The archive member with the tensors dgac's policy has beyond or in place of the stock one's (SB3 reads only ``*.pth``)."""

DGAC_POLICIES: dict[str, type[BasePolicy]] = {
    cls.__name__: cls
    for cls in (SplitLrActorCriticPolicy, AnchoredTD3Policy, AnchoredSACPolicy, ClippedMembersActorCriticPolicy)
}
"""dgac's policy classes, by the name :data:`EXTRAS` records."""
_NUMBER_KWARGS = ("value_lr_scale", "actor_anchor_alpha")
_COUNT_KWARGS = ("clipped_members",)
_CHOICE_KWARGS: dict[str, tuple[str, ...]] = {"actor_anchor_filter": tuple(ANCHOR_FILTERS)}
_MAX_MEMBERS = 64
"""The most clipped members a zip may record (an untrusted count sizes the head dgac builds)."""
_NORMALIZER = FixedObservationNormalizer.__name__


@dataclass(frozen=True)
class Extras:
    """What a zip records of dgac's policy (validated :data:`EXTRAS`).

    Attributes:
        policy_class: dgac's policy class; None where the stock class is dgac's too.
        policy_kwargs: dgac's ``policy_kwargs`` beyond the stock ones, classes as classes.
        has_state: Whether :data:`STATE_MEMBER` holds tensors of dgac's policy.
    """

    policy_class: type[BasePolicy] | None
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    has_state: bool = False


# ------------------------------------------------------------------ saving
class SavesStockZip:
    """Mixin for an SB3 algorithm: :meth:`save` writes the stock zip of the module docstring."""

    policy: BasePolicy
    policy_kwargs: dict[str, Any]

    def save(
        self,
        path: str | os.PathLike[str] | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """SB3's ``save`` (same arguments), with dgac's policy written as the stock one it extends."""
        buffer = io.BytesIO()
        super().save(buffer, exclude=exclude, include=include)  # type: ignore[misc]
        raw = stock_archive(self, buffer.getvalue())  # type: ignore[arg-type]
        handle = open_path(path, "w", verbose=0, suffix="zip")
        try:
            handle.write(raw)
        finally:
            if isinstance(path, (str, os.PathLike)):  # a file object stays open, as SB3 leaves it
                handle.close()


@cache
def saving_class(cls: type[BaseAlgorithm]) -> type[BaseAlgorithm]:
    """``cls`` with :class:`SavesStockZip`'s ``save`` (``cls`` itself if it has it); its zips load as ``cls``'s."""
    if issubclass(cls, SavesStockZip):
        return cls
    return type(cls.__name__, (SavesStockZip, cls), {"__module__": __name__, "__qualname__": cls.__name__})


def stock_archive(model: BaseAlgorithm, raw: bytes) -> bytes:
    """The zip ``raw`` (SB3's ``save`` of ``model``) with ``model``'s policy as the stock policy it extends."""
    policy = model.policy
    dgac_class = type(policy).__name__ if type(policy) in DGAC_POLICIES.values() else None
    extra_kwargs = {key: model.policy_kwargs[key] for key in (*_NUMBER_KWARGS, *_COUNT_KWARGS, *_CHOICE_KWARGS) if key in model.policy_kwargs}
    normalised = model.policy_kwargs.get("features_extractor_class") is FixedObservationNormalizer
    if normalised:
        extra_kwargs["features_extractor_class"] = _NORMALIZER
        extra_kwargs["features_extractor_kwargs"] = dict(model.policy_kwargs.get("features_extractor_kwargs") or {})
    with zipfile.ZipFile(io.BytesIO(raw)) as archive:
        infos = archive.infolist()
        members = {info.filename: archive.read(info) for info in infos}
    data = json.loads(members["data"])
    if dgac_class is None and not extra_kwargs and EXTRAS not in data:
        return raw  # a stock model: SB3's zip as it is
    data.pop(EXTRAS, None)  # written afresh below, never carried over from an attribute of that name
    if dgac_class is not None or extra_kwargs:
        stock_kwargs = {k: v for k, v in model.policy_kwargs.items() if k not in extra_kwargs}
        data.update(json.loads(data_to_json({"policy_class": stock_policy_class(type(policy)), "policy_kwargs": stock_kwargs})))
        state = torch.load(io.BytesIO(members["policy.pth"]), map_location="cpu", weights_only=True)
        stock_state = _stock_state(policy, state, normalised=normalised)
        extra_state = {k: v for k, v in state.items() if k not in stock_state or not torch.equal(v, stock_state[k])}
        data[EXTRAS] = {"policy_class": dgac_class, "policy_kwargs": extra_kwargs, "state": bool(extra_state)}
        members["policy.pth"] = _saved(stock_state)
        if extra_state:
            members[STATE_MEMBER] = _saved(extra_state)
    members["data"] = json.dumps(data, indent=4).encode()
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    return out.getvalue()


def stock_policy_class(cls: type[BasePolicy]) -> type[BasePolicy]:
    """The SB3 / sb3-contrib policy class ``cls`` is or extends."""
    return next(c for c in cls.__mro__ if c.__module__.split(".")[0] in ("stable_baselines3", "sb3_contrib"))


def _saved(state: Mapping[str, torch.Tensor]) -> bytes:
    buffer = io.BytesIO()
    torch.save(dict(state), buffer)
    return buffer.getvalue()


def _stock_state(policy: BasePolicy, state: dict[str, torch.Tensor], *, normalised: bool) -> dict[str, torch.Tensor]:
    """``policy``'s state as the stock policy's: normalisers folded into the layers reading them, dgac's modules out."""
    dropped = tuple(
        f"{name}." for name, module in policy.named_modules(remove_duplicate=False)
        if isinstance(module, FixedObservationNormalizer) or (name == "actor_prior" and isinstance(policy, ANCHORED_POLICIES))
    )
    stock = {k: v for k, v in state.items() if not k.startswith(dropped)} if dropped else dict(state)
    if isinstance(policy, ClippedMembersActorCriticPolicy):
        stock["action_net.weight"], stock["action_net.bias"] = average_stacked_head(
            state["action_net.weight"], state["action_net.bias"], policy.clipped_members
        )
    if normalised:
        for layer, extractor in _feature_layers(policy).items():
            _fold(stock, state, layer, extractor)
    return stock


def _feature_layers(policy: BasePolicy) -> dict[str, str]:
    """Every linear layer that reads a normaliser's output, by the prefix of its tensors: the prefix of that normaliser."""
    layers: dict[str, str] = {}
    if isinstance(policy, ActorCriticPolicy):
        for net, head, extractor in (
            ("mlp_extractor.policy_net", "action_net", "pi_features_extractor"),
            ("mlp_extractor.value_net", "value_net", "vf_features_extractor"),
        ):
            for layer in _first_linear(policy, net) or [head]:
                layers[layer] = extractor
        return layers
    for name in ("actor", "actor_target"):
        actor = getattr(policy, name, None)
        if actor is None:
            continue
        # SAC's actor: latent_pi then the mean and log-std heads; TD3's: one mu network.
        found = _first_linear(policy, f"{name}.latent_pi") if hasattr(actor, "latent_pi") else _first_linear(policy, f"{name}.mu")
        if not found and hasattr(actor, "latent_pi"):
            found = [f"{name}.mu", f"{name}.log_std"]
        for layer in found:
            layers[layer] = f"{name}.features_extractor"
    for name in ("critic", "critic_target"):
        critic = getattr(policy, name, None)
        for index in range(len(getattr(critic, "q_networks", []))):
            for layer in _first_linear(policy, f"{name}.qf{index}"):
                layers[layer] = f"{name}.features_extractor"
    if not layers:
        raise DgacError(f"internal: cannot find where {type(policy).__name__} reads its observation normaliser")
    return layers


def _first_linear(policy: BasePolicy, path: str) -> list[str]:
    """``[path.N]`` for the first ``Linear`` child of the module at ``path``, ``[]`` if it has none."""
    module = policy.get_submodule(path)
    return next(([f"{path}.{n}"] for n, child in module.named_children() if isinstance(child, torch.nn.Linear)), [])


def _fold(stock: dict[str, torch.Tensor], state: Mapping[str, torch.Tensor], layer: str, extractor: str) -> None:
    """Fold the normaliser at ``extractor`` into ``layer``'s weight columns for the observation and its bias (in float64)."""
    mean = state[f"{extractor}.mean"].double().flatten()
    std = state[f"{extractor}.std"].double().flatten()
    weight, bias = state[f"{layer}.weight"], state[f"{layer}.bias"]
    scaled = weight.double()[:, : mean.numel()] / std
    folded = weight.double().clone()
    folded[:, : mean.numel()] = scaled
    stock[f"{layer}.weight"] = folded.to(weight.dtype)
    stock[f"{layer}.bias"] = (bias.double() - scaled @ mean).to(bias.dtype)


# ----------------------------------------------------------------- reading
def read_extras(path: str, data: Mapping[str, Any], members: Mapping[str, bytes]) -> Extras | None:
    """The validated :data:`EXTRAS` of a zip's ``data``; None for a stock zip (or one plain SB3 saved again).

    Raises:
        DgacError: One line, for a record that is not one dgac writes.
    """
    record = data.get(EXTRAS)
    if record is None:
        return None
    bad = f"{path} has a {EXTRAS!r} record dgac does not write"
    if not isinstance(record, dict) or set(record) != {"policy_class", "policy_kwargs", "state"}:
        raise DgacError(f"{bad}; it is not a dgac model zip")
    name, kwargs, has_state = record["policy_class"], record["policy_kwargs"], record["state"]
    if name is not None and name not in DGAC_POLICIES:
        raise DgacError(f"{bad}: policy class {name!r} is not one of dgac's ({', '.join(DGAC_POLICIES)})")
    if not isinstance(kwargs, dict) or not isinstance(has_state, bool):
        raise DgacError(f"{bad}: policy_kwargs must be an object and state true or false")
    if has_state and STATE_MEMBER not in members:
        # Plain SB3 saved the model again, keeping the field but not the member:
        # its weights are the stock policy's own.
        return None
    return Extras(
        policy_class=DGAC_POLICIES[name] if name is not None else None,
        policy_kwargs=_extra_kwargs(bad, kwargs),
        has_state=has_state,
    )


def _extra_kwargs(bad: str, kwargs: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in kwargs.items():
        if key in _NUMBER_KWARGS:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise DgacError(f"{bad}: {key} must be a number, got {value!r}")
            out[key] = float(value)
        elif key in _COUNT_KWARGS:
            if isinstance(value, bool) or not isinstance(value, int) or not 2 <= value <= _MAX_MEMBERS:
                raise DgacError(f"{bad}: {key} must be a whole number from 2 to {_MAX_MEMBERS}, got {value!r}")
            out[key] = value
        elif key in _CHOICE_KWARGS:
            if value not in _CHOICE_KWARGS[key]:
                raise DgacError(f"{bad}: {key} must be one of {', '.join(_CHOICE_KWARGS[key])}, got {str(value)[:60]!r}")
            out[key] = value
        elif key == "features_extractor_class" and value == _NORMALIZER:
            out[key] = FixedObservationNormalizer
        elif key == "features_extractor_kwargs" and isinstance(value, dict) and set(value) <= {"mean", "std", "clip"}:
            out[key] = value
        else:
            raise DgacError(f"{bad}: policy_kwargs {key} = {str(value)[:60]!r}")
    if ("features_extractor_class" in out) != ("features_extractor_kwargs" in out):
        raise DgacError(f"{bad}: the observation normaliser needs both its class and its statistics")
    return out


def dgac_state(path: str, members: Mapping[str, bytes], extras: Extras) -> bytes:
    """``policy.pth`` of dgac's policy: the stock state with :data:`STATE_MEMBER`'s tensors put back."""
    state = torch.load(io.BytesIO(members["policy.pth"]), map_location="cpu", weights_only=True)
    if extras.has_state:
        extra = torch.load(io.BytesIO(members[STATE_MEMBER]), map_location="cpu", weights_only=True)
        if not isinstance(extra, dict) or not all(isinstance(v, torch.Tensor) for v in extra.values()):
            raise DgacError(f"{path}: {STATE_MEMBER} is not a dict of tensors; it is not a dgac model zip")
        state.update(extra)
    return _saved(state)
