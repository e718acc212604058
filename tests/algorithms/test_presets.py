"""Per-algorithm presets: what applies where, and the separate value learning rate."""

from __future__ import annotations

import re
from dataclasses import replace

import gymnasium as gym
import pytest
import torch

from dgac.algorithms import default_preset, get_preset
from dgac.algorithms.policies import ValueScaledRMSprop
from dgac.errors import DgacError
from dgac.experiments.runs.training import TrainSettings


@pytest.mark.parametrize(("algo", "preset"), [("ppo", "paper"), ("a2c", "paper"), ("trpo", "paper"), ("sac", "sb3"), ("td3", "sb3")])
def test_an_unnamed_preset_is_the_algorithms_default(algo: str, preset: str) -> None:
    assert TrainSettings(env_id="Pendulum-v1", algo=algo).preset == default_preset(algo) == preset
    assert get_preset(None, algo) is get_preset(preset, algo)


def test_a_preset_that_does_not_apply_is_a_one_line_error() -> None:
    with pytest.raises(DgacError, match=r"^preset 'paper' does not apply to sac; choose one of sb3$"):
        TrainSettings(env_id="Pendulum-v1", algo="sac", preset="paper")
    with pytest.raises(DgacError, match=r"^unknown preset 'fast'; choose one of paper, sb3$"):
        get_preset("fast", "trpo")
    with pytest.raises(DgacError, match=r"^unknown algorithm 'dqn'; choose one of a2c, ppo, sac, td3, trpo$"):
        get_preset(None, "dqn")


def test_paper_preset_maps_table_a1_onto_a2c_and_trpo() -> None:
    a2c, trpo = get_preset("paper", "a2c"), get_preset("paper", "trpo")
    for hp in (a2c, trpo):
        assert (hp.n_steps, hp.gamma, hp.gae_lambda, hp.net_arch, hp.activation, hp.log_std_init) == (
            4000, 0.99, 0.97, (64, 64), "tanh", -0.5,
        )
    assert (a2c.learning_rate, a2c.value_learning_rate) == (3e-4, 1e-3)
    # TRPO's optimizer only fits the value net: its learning rate is Table A.1's value lr.
    assert (trpo.learning_rate, trpo.value_learning_rate, trpo.target_kl) == (1e-3, None, 0.01)
    with pytest.raises(DgacError, match=r"^trpo takes no value_learning_rate \(got 0\.001\)"):
        type(trpo)(value_learning_rate=1e-3)


def test_a2c_keeps_rmsprop_with_a_separate_value_learning_rate() -> None:
    hp = get_preset("paper", "a2c")
    model = hp.build_model(gym.make("Pendulum-v1"), hp.policy_kwargs(), seed=0)
    optimizer = model.policy.optimizer
    assert isinstance(optimizer, ValueScaledRMSprop) and isinstance(optimizer, torch.optim.RMSprop)
    assert optimizer.value_lr_scale == 1e-3 / 3e-4
    assert optimizer.defaults["alpha"] == 0.99 and optimizer.defaults["eps"] == 1e-5
    # A step scales the value net's rate and leaves the schedule's rate as it was.
    for p in model.policy.parameters():
        p.grad = torch.ones_like(p)
    value = next(model.policy.value_net.parameters()).detach().clone()
    optimizer.step()
    assert [g["lr"] for g in optimizer.param_groups] == [3e-4]
    reference = torch.optim.RMSprop([torch.nn.Parameter(value.clone())], lr=1e-3, alpha=0.99, eps=1e-5)
    reference.param_groups[0]["params"][0].grad = torch.ones_like(value)
    reference.step()
    assert torch.allclose(next(model.policy.value_net.parameters()), reference.param_groups[0]["params"][0])


def test_off_policy_presets_are_sb3s_defaults() -> None:
    sac, td3 = get_preset("sb3", "sac"), get_preset("sb3", "td3")
    assert sac.policy_kwargs() == {"net_arch": {"pi": [256, 256], "qf": [256, 256]}, "activation_fn": torch.nn.ReLU}
    assert (sac.learning_rate, sac.batch_size, sac.tau, sac.ent_coef) == (3e-4, 256, 0.005, "auto")
    assert (td3.learning_rate, td3.policy_delay, td3.action_noise) == (1e-3, 2, 0.1)


@pytest.mark.parametrize("value", ["auto", "auto_0.1", "0.2", "0"])
def test_sac_takes_the_entropy_coefficients_sb3_takes(value: str) -> None:
    assert get_preset(f"sb3:ent_coef={value}", "sac").model_kwargs()["ent_coef"] == (value if "auto" in value else float(value))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ("ent_coef=foo", "ent_coef must be 'auto', 'auto_X' (X > 0) or a number X >= 0, got 'foo'"),
        ("ent_coef=auto_0", "ent_coef must be 'auto', 'auto_X' (X > 0) or a number X >= 0, got 'auto_0'"),
        ("ent_coef=-1", "ent_coef must be 'auto', 'auto_X' (X > 0) or a number X >= 0, got '-1'"),
        ("target_entropy=x", "target_entropy must be 'auto' or a number, got 'x'"),
    ],
)
def test_a_bad_sac_entropy_setting_is_a_one_line_error(change: str, message: str) -> None:
    # SB3 would only fail inside SAC's constructor, with a traceback.
    with pytest.raises(DgacError, match=f"^{re.escape(message)}$"):
        get_preset(f"sb3:{change}", "sac")


def test_a_preset_name_can_change_fields_after_a_colon() -> None:
    sac = get_preset("sb3:ent_coef=auto_0.1, learning_starts=1000,net_arch=128x64", "sac")
    assert (sac.ent_coef, sac.learning_starts, sac.net_arch) == ("auto_0.1", 1000, (128, 64))
    assert sac.model_kwargs()["ent_coef"] == "auto_0.1" and sac.tau == get_preset("sb3", "sac").tau
    a2c = get_preset("paper:n_steps=8,value_learning_rate=none,normalize_advantage=true", "a2c")
    assert (a2c.n_steps, a2c.value_learning_rate, a2c.normalize_advantage) == (8, None, True)
    assert a2c.gae_lambda == 0.97  # the rest stays the paper preset's
    # The settings keep the whole name, so a changed preset is recorded as such.
    assert TrainSettings(env_id="Pendulum-v1", algo="sac", preset="sb3:tau=0.01").preset == "sb3:tau=0.01"


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("sb3:foo=1", r"^preset 'sb3:foo=1': sac has no hyperparameter 'foo'; choose from activation, actor_anchor_alpha, "),
        ("sb3:gamma", r"^preset 'sb3:gamma': write each change as field=value, got 'gamma'$"),
        ("sb3:learning_starts=1.5", r"^preset 'sb3:learning_starts=1.5': learning_starts must be int, got '1.5'$"),
        ("sb3:net_arch=big", r"^preset 'sb3:net_arch=big': net_arch must be sizes such as 256x256, got 'big'$"),
        ("sb3:gamma=2", r"^gamma must be in \[0, 1\], got 2.0$"),
        ("paper:tau=0.1", r"^preset 'paper' does not apply to sac; choose one of sb3$"),
    ],
)
def test_bad_preset_changes_are_one_line_errors(name: str, message: str) -> None:
    with pytest.raises(DgacError, match=message):
        get_preset(name, "sac")


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_the_actor_anchor_is_a_fine_tuning_setting_that_needs_a_start(algo: str) -> None:
    from stable_baselines3.sac.policies import SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    from dgac.algorithms.policies import AnchoredSACPolicy, AnchoredTD3Policy

    stock, ours = {"sac": (SACPolicy, AnchoredSACPolicy), "td3": (TD3Policy, AnchoredTD3Policy)}[algo]
    anchored, plain = get_preset("sb3:actor_anchor_alpha=0.5", algo), get_preset("sb3", algo)
    filtered = get_preset("sb3:actor_anchor_alpha=0.5,actor_anchor_filter=twin-q", algo)
    assert anchored.policy_class() is ours and filtered.policy_class() is ours and plain.policy_class() is stock
    assert anchored.policy_kwargs() == {**plain.policy_kwargs(), "actor_anchor_alpha": 0.5}
    assert filtered.policy_kwargs() == {**anchored.policy_kwargs(), "actor_anchor_filter": "twin-q"}
    for changed in (anchored, filtered):
        assert changed.without_fine_tuning() == plain and changed.needs_start()
    assert plain.without_fine_tuning() == plain and not plain.needs_start()
    assert not any(get_preset(None, algo).needs_start() for algo in ("ppo", "a2c", "trpo", "sac", "td3"))


@pytest.mark.parametrize(
    ("name", "algo", "message"),
    [
        ("sb3:actor_anchor_alpha=0", "td3", r"^actor_anchor_alpha must be positive \(or none\), got 0.0$"),
        ("sb3:actor_anchor_alpha=-1", "td3", r"^actor_anchor_alpha must be positive \(or none\), got -1.0$"),
        ("sb3:actor_anchor_alpha=0", "sac", r"^actor_anchor_alpha must be positive \(or none\), got 0.0$"),
        (
            "sb3:actor_anchor_filter=q",
            "sac",
            r"^actor_anchor_filter filters the actor's anchor: set actor_anchor_alpha too$",
        ),
        (
            "sb3:actor_anchor_alpha=1,actor_anchor_filter=soft",
            "td3",
            r"^actor_anchor_filter must be one of none, q, twin-q, got 'soft'$",
        ),
        ("sb3:actor_anchor_alpha=0.5", "ppo", r"^preset 'sb3:actor_anchor_alpha=0.5': ppo has no hyperparameter 'actor_anchor_alpha'"),
    ],
)
def test_a_bad_actor_anchor_is_a_one_line_error(name: str, algo: str, message: str) -> None:
    with pytest.raises(DgacError, match=message):
        get_preset(name, algo)


@pytest.mark.parametrize(
    ("name", "algo", "message"),
    [
        ("paper:learning_rate=nan", "ppo", "learning_rate must be a number, got nan"),
        ("paper:learning_rate=-1", "ppo", "learning_rate must be a positive number, got -1.0"),
        ("paper:learning_rate=0", "trpo", "learning_rate must be a positive number, got 0.0"),
        ("paper:learning_rate=inf", "a2c", "learning_rate must be a positive number, got inf"),
        ("paper:value_learning_rate=-0.001", "ppo", "value_learning_rate must be a positive number, got -0.001"),
        ("paper:clip_range=nan", "ppo", "clip_range must be a number, got nan"),
        ("sb3:tau=nan", "sac", "tau must be a number, got nan"),
        ("paper:net_arch=0x0", "ppo", "net_arch sizes must be positive, got 0x0; write e.g. 64x64"),
        ("sb3:net_arch=256x-1", "td3", "net_arch sizes must be positive, got 256x-1; write e.g. 64x64"),
    ],
)
def test_meaningless_values_are_one_line_errors(name: str, algo: str, message: str) -> None:
    with pytest.raises(DgacError, match=f"^{re.escape(message)}$"):
        get_preset(name, algo)


def test_a_net_without_hidden_layers_is_still_a_net() -> None:
    # A linear policy and value function: SB3 builds them from an empty net_arch.
    assert replace(get_preset("paper", "ppo"), net_arch=()).policy_kwargs()["net_arch"] == {"pi": [], "vf": []}
