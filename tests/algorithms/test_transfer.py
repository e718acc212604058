"""Transfer equality: the target model computes exactly what the pre-trained nets compute."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from dgac.algorithms import get_adapter, get_preset
from dgac.algorithms.policies import ClippedMembersActorCriticPolicy
from dgac.data import Demonstrations
from dgac.errors import DgacError
from dgac.pretraining import ActorPretrainSettings, CriticPretrainSettings, PretrainSettings, pretrain

TINY = dict(
    actor=ActorPretrainSettings(epochs=1, steps_per_epoch=400, n_envs=2),
    critic=CriticPretrainSettings(epochs=1, steps_per_epoch=400, iterations=5),
)


@pytest.fixture(scope="module", params=[False, True], ids=["raw-obs", "normalized-obs"])
def pretrained(request: pytest.FixtureRequest, pendulum_demos: Demonstrations):
    settings = PretrainSettings(**TINY, normalize_observations=request.param)
    nets = pretrain(pendulum_demos, settings, get_preset(None, "ppo"), seed=3)
    adapter = get_adapter("ppo")
    model = adapter.build(gym.make("Pendulum-v1"), nets.hyperparams, nets.policy_kwargs, seed=11)
    adapter.transfer(model, nets)
    return nets, model


def outputs(policy, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    with torch.no_grad():
        dist = policy.get_distribution(obs).distribution
        return dist.mean, dist.stddev, policy.predict_values(obs)


def test_actor_and_critic_outputs_equal_exactly(pretrained, pendulum_demos: Demonstrations) -> None:
    nets, model = pretrained
    obs = torch.as_tensor(pendulum_demos.all_observations()[:256], dtype=torch.float32)
    mean, std, value = outputs(model.policy, obs)
    ref_mean, ref_std, _ = outputs(nets.actor, obs)
    _, _, ref_value = outputs(nets.critic, obs)
    assert torch.equal(mean, ref_mean)
    assert torch.equal(std, ref_std)
    assert torch.equal(value, ref_value)
    # ... and the auxiliary value v'_pi' of the actor phase was discarded.
    assert not torch.equal(value, outputs(nets.actor, obs)[2])


def test_saved_model_loads_with_plain_ppo_load_without_dgac(pretrained, pendulum_demos: Demonstrations, tmp_path: Path) -> None:
    from tests.algorithms.test_stock_zip import run_without_dgac, stock_mean

    nets, model = pretrained
    path = tmp_path / "model.zip"
    model.save(path)
    obs = pendulum_demos.all_observations()[:16].astype(np.float32)
    np.save(tmp_path / "obs.npy", obs)
    script = (
        "import sys, numpy as np, torch\n"
        "from stable_baselines3 import PPO\n"
        f"m = PPO.load({str(path)!r}, device='cpu')\n"
        f"obs = torch.as_tensor(np.load({str(tmp_path / 'obs.npy')!r}))\n"
        "with torch.no_grad():\n"
        "    mean = m.policy.get_distribution(obs).distribution.mean\n"
        "    value = m.policy.predict_values(obs)\n"
        f"np.save({str(tmp_path / 'out.npy')!r}, torch.cat([mean, value], 1).numpy())\n"
    )
    run_without_dgac(script, tmp_path)
    ref_mean = stock_mean(nets.actor, torch.as_tensor(obs))  # clipped members: their plain join's
    _, _, ref_value = outputs(nets.critic, torch.as_tensor(obs))
    want = torch.cat([ref_mean, ref_value], 1).numpy()
    # A normaliser folded into the stock policy's first layers, and clipped members' heads averaged into one,
    # are equal to float rounding.
    if nets.settings.normalize_observations or isinstance(nets.actor, ClippedMembersActorCriticPolicy):
        np.testing.assert_allclose(np.load(tmp_path / "out.npy"), want, rtol=1e-5, atol=1e-5)
    else:
        np.testing.assert_array_equal(np.load(tmp_path / "out.npy"), want)


def test_unknown_algorithm_is_a_one_line_error() -> None:
    with pytest.raises(DgacError, match=r"^unknown algorithm 'dqn'; choose one of a2c, ppo, sac, td3, trpo$"):
        get_adapter("dqn")
