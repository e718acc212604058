"""PPOWithValueFit: the reference PPO's value loop after SB3's update, and nothing else changed."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import pytest
import torch
from stable_baselines3 import PPO

from dgac.algorithms import get_preset
from dgac.algorithms.presets import PPOHyperparams
from dgac.algorithms.value_fit import PPOWithValueFit
from dgac.errors import DgacError

HP = PPOHyperparams(n_steps=64, batch_size=64, n_epochs=3, target_kl=None, value_learning_rate=1e-3)


def _one_update(value_epochs: int) -> PPO:
    hp = replace(HP, value_epochs=value_epochs)
    model = hp.build_model(gym.make("Pendulum-v1"), hp.policy_kwargs(), seed=3)
    model.learn(total_timesteps=64)  # one rollout, one train()
    return model


def _split(model: PPO) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    state = model.policy.state_dict()
    value = {k: v for k, v in state.items() if k.startswith(("mlp_extractor.value_net.", "value_net."))}
    return {k: v for k, v in state.items() if k not in value}, value


def test_value_passes_change_the_value_net_only() -> None:
    plain, fitted = _one_update(0), _one_update(5)
    # Built to save as stock PPO (stock_zip.saving_class), the first PPO itself, the second with the value passes.
    assert type(plain).__mro__[2] is PPO and type(fitted).__mro__[2] is PPOWithValueFit
    plain_actor, plain_value = _split(plain)
    fitted_actor, fitted_value = _split(fitted)
    assert plain_actor.keys() == fitted_actor.keys() and len(plain_actor) > 0
    for key, tensor in plain_actor.items():
        assert torch.equal(tensor, fitted_actor[key]), key
    assert any(not torch.equal(plain_value[k], fitted_value[k]) for k in plain_value)

    def value_loss(model: PPO) -> float:
        batch = next(model.rollout_buffer.get(None))
        with torch.no_grad():
            return float(torch.mean((model.policy.predict_values(batch.observations).flatten() - batch.returns) ** 2))

    # Both models hold the same rollout (same seed, same policy while collecting it).
    assert (plain.rollout_buffer.observations == fitted.rollout_buffer.observations).all()
    assert (plain.rollout_buffer.returns == fitted.rollout_buffer.returns).all()
    assert value_loss(fitted) < value_loss(plain)


def test_saved_models_load_as_plain_ppo_and_keep_their_value_epochs(tmp_path: Path) -> None:
    model = _one_update(4)
    model.save(tmp_path / "m.zip")
    assert type(PPO.load(tmp_path / "m.zip", device="cpu")) is PPO
    again = PPOWithValueFit.load(tmp_path / "m.zip", device="cpu")
    assert again.value_epochs == 4


def test_paper_preset_fits_the_value_net_80_times_as_the_reference_ppo() -> None:
    hp = get_preset("paper", "ppo")
    assert hp.value_epochs == 80 and hp.algorithm_class() is PPOWithValueFit
    assert get_preset("sb3", "ppo").algorithm_class() is PPO
    assert get_preset("paper:value_epochs=0", "ppo").algorithm_class() is PPO


def test_negative_value_epochs_is_refused() -> None:
    with pytest.raises(DgacError, match=r"^value_epochs must be 0 or more, got -1$"):
        PPOHyperparams(value_epochs=-1)
