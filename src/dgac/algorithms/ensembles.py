"""Several actors joined into one stock SB3 actor-critic policy that averages their mean actions.

K Gaussian actors of one shape, each an MLP ``d -> h_1 -> ... -> h_L -> a`` with an
elementwise activation, are one MLP ``d -> K h_1 -> ... -> K h_L -> a``:

- the first layer is the members' first layers stacked (each member's units read the same
  input);
- every later hidden layer is block-diagonal (member k's units read only member k's);
- the action head is the members' heads side by side, each divided by K, with the mean of
  their biases, so its output is the mean of the members' mean actions.

The joined policy is a plain ``ActorCriticPolicy`` whose ``net_arch`` names the wider policy
layers (:func:`joined_net_arch`), so a zip of it loads in stock SB3 and fine-tuning trains
it as any other: its updates fill the zero blocks, and the policy stops being an average.
Everything beside the policy path (observation normaliser, value path, log-std) is member
0's.

A member with a linear head overshoots the action bounds (6 % of the mean-action entries on
Walker2d-v5's demonstration states, docs/teach-closely.md), and one member far past a bound
pulls the average of unclipped means with it. A *bounded* member ends its policy path in a
tanh layer of the action's width (:func:`bounded_member_net_arch`) read by a head onto the
bounds, so its mean action is already an action, and the join of bounded members
(:func:`ensemble_net_arch`) is the mean of their actions. gSDE's noise reads the last hidden layer, whose width the join changes, so only a
state-independent std is joined.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from stable_baselines3.common.policies import ActorCriticPolicy

_POLICY_PATH = ("mlp_extractor.policy_net.", "action_net.")

DEFAULT_NET_ARCH: dict[str, list[int]] = {"pi": [64, 64], "vf": [64, 64]}
"""SB3's ``net_arch`` of an MLP ``ActorCriticPolicy`` given none."""


def _layers(net_arch: Any) -> tuple[list[int], list[int]]:
    """The policy and value layer widths of an SB3 actor-critic ``net_arch`` (a list is both; None SB3's default)."""
    if net_arch is None:
        net_arch = DEFAULT_NET_ARCH
    if isinstance(net_arch, dict):
        return list(net_arch.get("pi", [])), list(net_arch.get("vf", []))
    return list(net_arch), list(net_arch)


def joined_net_arch(net_arch: Any, members: int) -> dict[str, list[int]]:
    """The ``net_arch`` of ``members`` joined actors of ``net_arch``: each policy layer ``members`` times as wide.

    Raises:
        ValueError: ``members`` is below 1, or ``net_arch`` has no policy layer to join.
    """
    if members < 1:
        raise ValueError(f"members must be 1 or more, got {members}")
    pi, vf = _layers(net_arch)
    if members > 1 and not pi:
        raise ValueError(f"net_arch {net_arch} has no policy layer to join actors in")
    return {"pi": [members * width for width in pi], "vf": vf}


def bounded_member_net_arch(net_arch: Any, action_dim: int) -> dict[str, list[int]]:
    """``net_arch`` with one more policy layer, of the action's width: the tanh layer a bounded member ends in."""
    pi, vf = _layers(net_arch)
    return {"pi": [*pi, action_dim], "vf": vf}


def ensemble_net_arch(net_arch: Any, members: int, action_dim: int) -> dict[str, list[int]]:
    """The ``net_arch`` of ``members`` bounded members of ``net_arch`` joined (1: ``net_arch`` itself)."""
    if members == 1:
        pi, vf = _layers(net_arch)
        return {"pi": pi, "vf": vf}
    return joined_net_arch(bounded_member_net_arch(net_arch, action_dim), members)


def ensemble_members(net_arch: Any, member_net_arch: Any, action_dim: int) -> int | None:
    """How many bounded members of ``member_net_arch`` make ``net_arch`` (1: the same shape), or None if none do."""
    pi, member_pi = _layers(net_arch)[0], _layers(member_net_arch)[0]
    candidates = {1} | ({pi[0] // member_pi[0]} if pi and member_pi and member_pi[0] > 0 else set())
    for members in sorted(candidates):
        if members >= 1 and _layers(net_arch) == _layers(ensemble_net_arch(member_net_arch, members, action_dim)):
            return members
    return None


def _policy_linears(policy: ActorCriticPolicy) -> list[torch.nn.Linear]:
    """The Linear layers of the policy path, input first, the action head last."""
    hidden = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    return [*hidden, policy.action_net]


def _check_members(members: Sequence[ActorCriticPolicy]) -> None:
    if not members:
        raise ValueError("joining actors needs at least one member")
    for member in members:
        if not isinstance(member, ActorCriticPolicy) or not isinstance(member.action_net, torch.nn.Linear):
            raise ValueError(f"only Gaussian actor-critic policies can be joined, got {type(member).__name__}")
        if member.use_sde:
            raise ValueError("actors with gSDE cannot be joined: their noise reads the last hidden layer")
    reference = members[0].state_dict()
    for index, member in enumerate(members[1:], start=1):
        state = member.state_dict()
        if state.keys() != reference.keys() or any(state[k].shape != reference[k].shape for k in state):
            raise ValueError(f"member {index}'s network differs in shape from member 0's")
        for key in state:
            if "features_extractor." in key and not torch.equal(state[key], reference[key]):
                raise ValueError(f"member {index}'s {key} differs from member 0's; the members must share one")


def load_joined(target: ActorCriticPolicy, members: Sequence[ActorCriticPolicy]) -> None:
    """Give ``target`` (built with :func:`joined_net_arch` of the members' ``net_arch``) the members' joined weights.

    Its mean action is then the mean of the members' mean actions, to float rounding.

    Raises:
        ValueError: The members cannot be joined, or ``target``'s policy layers are not theirs joined.
    """
    _load(target, members, stack_heads=False)


def load_stacked(target: ActorCriticPolicy, members: Sequence[ActorCriticPolicy]) -> None:
    """As :func:`load_joined`, with the members' heads kept apart: ``target``'s head gives every member's mean action.

    ``target`` is a :class:`dgac.algorithms.policies.ClippedMembersActorCriticPolicy` of as many
    members (its head ``len(members)`` times the action's width, block-diagonal), whose mean
    action is then the mean of the members' mean actions, each clipped to the bounds.

    Raises:
        ValueError: The members cannot be joined, or ``target``'s policy layers are not theirs joined.
    """
    _load(target, members, stack_heads=True)


def _load(target: ActorCriticPolicy, members: Sequence[ActorCriticPolicy], *, stack_heads: bool) -> None:
    _check_members(members)
    count = len(members)
    with torch.no_grad():
        state = {k: v.clone() for k, v in members[0].state_dict().items() if not k.startswith(_POLICY_PATH)}
        per_member = [_policy_linears(member) for member in members]
        joined = _policy_linears(target)
        if len(joined) != len(per_member[0]):
            raise ValueError(f"the joined policy has {len(joined)} policy layers, the members {len(per_member[0])}")
        for depth, layer in enumerate(joined):
            weights = [linears[depth].weight for linears in per_member]
            biases = [linears[depth].bias for linears in per_member]
            head = depth == len(joined) - 1
            if head and not stack_heads:
                weight, bias = torch.cat(weights, dim=1) / count, torch.stack(biases).mean(dim=0)
            elif depth == 0:
                weight, bias = torch.cat(weights, dim=0), torch.cat(biases)
            else:
                weight, bias = torch.block_diag(*weights), torch.cat(biases)
            if weight.shape != layer.weight.shape:
                raise ValueError(
                    f"policy layer {depth} of the joined policy is {tuple(layer.weight.shape)}, "
                    f"{count} members joined make {tuple(weight.shape)}"
                )
            prefix = "action_net." if head else f"mlp_extractor.policy_net.{_index(target, layer)}."
            state[prefix + "weight"], state[prefix + "bias"] = weight.clone(), bias.clone()
    target.load_state_dict(state, strict=True)


def average_stacked_head(weight: torch.Tensor, bias: torch.Tensor, members: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The head of :func:`load_joined` from the stacked head of :func:`load_stacked`: the members' rows averaged.

    Args:
        weight: The stacked head's weight, shape ``(members * action_dim, width)``.
        bias: Its bias, shape ``(members * action_dim,)``.
        members: How many members the head stacks.
    """
    return weight.unflatten(0, (members, -1)).mean(dim=0), bias.unflatten(0, (members, -1)).mean(dim=0)


def _index(policy: ActorCriticPolicy, layer: torch.nn.Module) -> int:
    """The position of ``layer`` in the policy net's Sequential (its state-dict key)."""
    return next(i for i, module in enumerate(policy.mlp_extractor.policy_net) if module is layer)
