"""Every registered algorithm: transfer equality, plain ``load``, replay-buffer seeding."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import dgac
from dgac.algorithms import ADAPTERS, ALGORITHM_PRESETS, get_adapter, get_preset
from dgac.algorithms.model_files import load_model
from dgac.data import Demonstrations
from dgac.errors import DgacError
from dgac.pretraining import ActorPretrainSettings, CriticPretrainSettings, PretrainSettings, build_policy, pretrain
from dgac.pretraining.bc import BCSettings, clone_actor

NEW_ALGOS = ["a2c", "trpo", "sac", "td3"]
TINY = dict(
    actor=ActorPretrainSettings(epochs=1, steps_per_epoch=400, n_envs=2, off_policy_steps=160, off_policy_gradient_steps=1),
    critic=CriticPretrainSettings(epochs=1, steps_per_epoch=400, iterations=3),
)
# The plain loader of each algorithm, as a user would import it.
LOADERS = {
    "ppo": "from stable_baselines3 import PPO as Algo",
    "a2c": "from stable_baselines3 import A2C as Algo",
    "trpo": "from sb3_contrib import TRPO as Algo",
    "sac": "from stable_baselines3 import SAC as Algo",
    "td3": "from stable_baselines3 import TD3 as Algo",
}


def test_every_algorithm_has_an_adapter_and_presets() -> None:
    assert sorted(ADAPTERS) == sorted(ALGORITHM_PRESETS) == ["a2c", "ppo", "sac", "td3", "trpo"]
    assert {a: get_adapter(a).family for a in ADAPTERS} == {
        "ppo": "on_policy", "a2c": "on_policy", "trpo": "on_policy", "sac": "off_policy", "td3": "off_policy",
    }



def test_algorithms_is_the_base_it_imports_no_other_dgac_package() -> None:
    # A fresh interpreter: this one has imported everything already.
    script = (
        "import sys, dgac.algorithms, dgac.algorithms.model_files\n"
        "print(' '.join(sorted({m.split('.')[1] for m in sys.modules if m.startswith('dgac.')})))"
    )
    result = subprocess.run([sys.executable, "-c", script], check=True, capture_output=True, text=True)
    assert result.stdout.split() == ["algorithms", "errors"]


@pytest.fixture(scope="module")
def all_pretrained(pendulum_demos: Demonstrations) -> dict[str, tuple[object, object]]:
    """Per algorithm: the pre-trained nets and a target model they were transferred into."""
    result = {}
    for algo in NEW_ALGOS:
        nets = pretrain(pendulum_demos, PretrainSettings(**TINY, normalize_observations=True), get_preset(None, algo), seed=3)
        adapter = get_adapter(algo)
        model = adapter.build(gym.make("Pendulum-v1"), nets.hyperparams, nets.policy_kwargs, seed=11)
        adapter.transfer(model, nets)
        result[algo] = (nets, model)
    return result


@pytest.fixture(params=NEW_ALGOS)
def pretrained(request: pytest.FixtureRequest, all_pretrained):
    return (request.param, *all_pretrained[request.param])


def outputs(algo: str, policy, obs: torch.Tensor) -> dict[str, torch.Tensor]:
    """What the actor and the critic compute on ``obs`` (critic at the actor's action for Q)."""
    with torch.no_grad():
        if get_adapter(algo).family == "on_policy":
            dist = policy.get_distribution(obs).distribution
            return {"mean": dist.mean, "std": dist.stddev, "value": policy.predict_values(obs)}
        action = policy.actor(obs, deterministic=True) if algo == "sac" else policy.actor(obs)
        out = {"action": action, "q": torch.cat(policy.critic(obs, action), 1)}
        out["q_target"] = torch.cat(policy.critic_target(obs, action), 1)
        if algo == "sac":
            out["log_std"] = policy.actor.get_action_dist_params(obs)[1]
        else:
            out["action_target"] = policy.actor_target(obs)
        return out


def reference(algo: str, nets, obs: torch.Tensor) -> dict[str, torch.Tensor]:
    """The same quantities from the pre-trained nets: actor parts from pi', critic parts from v' / Q'."""
    actor, critic = outputs(algo, nets.actor, obs), outputs(algo, nets.critic, obs)
    if "value" in actor:
        return {"mean": actor["mean"], "std": actor["std"], "value": critic["value"]}
    with torch.no_grad():
        q = torch.cat(nets.critic.critic(obs, actor["action"]), 1)
    ref = {k: v for k, v in actor.items() if k not in ("q", "q_target")}
    return {**ref, "q": q, "q_target": q}


def test_actor_and_critic_outputs_equal_exactly(pretrained, pendulum_demos: Demonstrations) -> None:
    algo, nets, model = pretrained
    obs = torch.as_tensor(pendulum_demos.all_observations()[:256], dtype=torch.float32)
    got, want = outputs(algo, model.policy, obs), reference(algo, nets, obs)
    assert sorted(got) == sorted(want)
    for key in want:
        assert torch.equal(got[key], want[key]), key
    if algo == "td3":
        assert torch.equal(got["action_target"], got["action"])
    if algo == "sac":  # the entropy coefficient is the model's, not pre-trained
        assert float(model.log_ent_coef.item()) == 0.0


def same_dgac_env() -> dict[str, str]:
    """The environment for a subprocess that imports this dgac (where a dgac policy class is saved)."""
    return {**os.environ, "PYTHONPATH": str(Path(dgac.__file__).resolve().parents[1])}


def test_saved_models_load_with_plain_load_without_dgac(all_pretrained, pendulum_demos: Demonstrations, tmp_path: Path) -> None:
    from tests.algorithms.test_stock_zip import run_without_dgac

    obs = pendulum_demos.all_observations()[:16].astype(np.float32)
    np.save(tmp_path / "obs.npy", obs)
    # One subprocess for all of them: starting Python with torch takes seconds here.
    script = "import numpy as np, torch\n" + f"obs = torch.as_tensor(np.load({str(tmp_path / 'obs.npy')!r}))\n"
    for algo, (_, model) in all_pretrained.items():
        model.save(tmp_path / f"{algo}.zip")
        script += (
            f"{LOADERS[algo]}\n"
            f"m = Algo.load({str(tmp_path / f'{algo}.zip')!r}, device='cpu')\n"
            "with torch.no_grad():\n"
            "    if hasattr(m.policy, 'predict_values'):\n"
            "        out = [m.policy.get_distribution(obs).distribution.mean, m.policy.predict_values(obs)]\n"
            "    else:\n"
            "        a = m.policy.actor(obs, deterministic=True) if hasattr(m.policy.actor, 'action_dist') else m.policy.actor(obs)\n"
            "        out = [a, *m.policy.critic(obs, a)]\n"
            f"np.save({str(tmp_path / f'{algo}.npy')!r}, torch.cat(out, 1).numpy())\n"
        )
    run_without_dgac(script, tmp_path)
    for algo, (nets, _) in all_pretrained.items():
        want = reference(algo, nets, torch.as_tensor(obs))
        parts = [want["mean"], want["value"]] if "value" in want else [want["action"], want["q"]]
        # The observation normaliser is folded into the stock policy's first layers: equal to float rounding.
        np.testing.assert_allclose(
            np.load(tmp_path / f"{algo}.npy"), torch.cat(parts, 1).numpy(), rtol=1e-5, atol=1e-5, err_msg=algo
        )



@pytest.mark.parametrize(
    ("algo", "preset"), [("ppo", "paper"), ("a2c", "paper"), ("trpo", "sb3"), ("sac", "sb3"), ("td3", "sb3:actor_anchor_alpha=0.5")]
)
def test_a_start_model_loads_as_its_whole_state_would(algo: str, preset: str) -> None:
    # load_start is transfer's mapping with both halves from one model (train --init's start):
    # it gives exactly what loading the start's whole policy state gives, an anchored TD3's prior included.
    from dgac.algorithms import get_preset

    adapter = get_adapter(algo)
    start_hp = get_preset(preset, algo).without_fine_tuning()
    start = adapter.build(gym.make("Pendulum-v1"), start_hp, start_hp.policy_kwargs(), seed=1)
    hp = get_preset(preset, algo)
    ours, whole = (adapter.build(gym.make("Pendulum-v1"), hp, hp.policy_kwargs(), seed=2) for _ in range(2))
    adapter.load_start(ours, start)
    whole.policy.load_state_dict(start.policy.state_dict())
    assert list(ours.policy.state_dict()) == list(whole.policy.state_dict())
    for key, value in whole.policy.state_dict().items():
        assert torch.equal(ours.policy.state_dict()[key], value), key
    other = get_adapter("sac" if algo != "sac" else "td3")
    other_hp = get_preset(None, other.name)
    with pytest.raises(DgacError, match=r"^the start model is a .* model, not a .* one; start from a model of the algorithm"):
        adapter.load_start(ours, other.build(gym.make("Pendulum-v1"), other_hp, other_hp.policy_kwargs(), seed=0))

@pytest.mark.parametrize("algo", sorted(LOADERS))
def test_load_model_tells_every_algorithm_apart(algo: str, tmp_path: Path) -> None:
    adapter = get_adapter(algo)
    for preset in ALGORITHM_PRESETS[algo].values():
        model = adapter.build(gym.make("Pendulum-v1"), preset, preset.policy_kwargs(), seed=0)
        model.save(tmp_path / "m.zip")
        assert isinstance(load_model(tmp_path / "m.zip"), adapter.algorithm_class)


def test_networks_go_only_into_their_own_algorithm(pretrained) -> None:
    algo, nets, _ = pretrained
    other = "sac" if algo != "sac" else "td3"
    model = get_adapter(other).build(gym.make("Pendulum-v1"), ALGORITHM_PRESETS[other]["sb3"], {}, seed=0)
    with pytest.raises(DgacError, match=rf"^the networks were pre-trained for {algo}, not {other}; pre-train with --algo {other}$"):
        get_adapter(other).transfer(model, nets)


class _SpacesEnv(gym.Env):
    """An env with the tiny demos' spaces (never stepped: the buffer is filled by hand)."""

    def __init__(self, demos: Demonstrations) -> None:
        self.observation_space = demos.observation_space
        self.action_space = demos.action_space


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_replay_buffer_seeding_stores_demo_transitions(algo: str, tiny_demos: Demonstrations) -> None:
    adapter = get_adapter(algo)
    hp = ALGORITHM_PRESETS[algo]["sb3"]
    model = adapter.build(_SpacesEnv(tiny_demos), hp, hp.policy_kwargs(), seed=0)
    assert adapter.seed_replay_buffer(model, tiny_demos) == 6
    buf = model.replay_buffer
    assert buf.pos == 6
    first, second = tiny_demos.episodes
    np.testing.assert_array_equal(buf.observations[:6, 0], np.concatenate([first.observations[:3], second.observations[:3]]))
    np.testing.assert_array_equal(buf.next_observations[:6, 0], np.concatenate([first.observations[1:], second.observations[1:]]))
    # a_t = 0.5 t in bounds [-2, 2], stored scaled to [-1, 1] as SB3 stores the agent's actions.
    np.testing.assert_array_equal(buf.actions[:6, 0, 0], np.array([0.0, 0.5, 1.0, 0.0, 0.5, 1.0]) / 2)
    np.testing.assert_array_equal(buf.rewards[:6, 0], [1, 2, 3, -1, 0, 5])
    # Both ends are done; only the truncated one is a time-out, so SB3 bootstraps there.
    np.testing.assert_array_equal(buf.dones[:6, 0], [0, 0, 1, 0, 0, 1])
    np.testing.assert_array_equal(buf.timeouts[:6, 0], [0, 0, 0, 0, 0, 1])


def test_on_policy_algorithms_have_no_replay_buffer(tiny_demos: Demonstrations) -> None:
    with pytest.raises(DgacError, match=r"^ppo has no replay buffer to seed with demonstrations; use sac or td3$"):
        get_adapter("ppo").seed_replay_buffer(None, tiny_demos)  # type: ignore[arg-type]


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_critic_phase_can_be_skipped(pendulum_demos: Demonstrations, algo: str) -> None:
    """``critic.epochs=0``: v' (Q' and its target) is the fresh network pre-training seeds with ``seed + 1``."""
    settings = PretrainSettings(actor=TINY["actor"], critic=CriticPretrainSettings(epochs=0))
    nets = pretrain(pendulum_demos, settings, get_preset(None, algo), seed=3)
    assert nets.critic_losses == []
    fresh = build_policy(pendulum_demos, nets.hyperparams, nets.policy_kwargs, seed=4).state_dict()
    critic = nets.critic.state_dict()
    assert sorted(critic) == sorted(fresh)
    assert all(torch.equal(critic[k], fresh[k]) for k in fresh)
    with pytest.raises(DgacError, match=r"critic.epochs must be 0 \(skip the critic phase\) or positive, got -1"):
        CriticPretrainSettings(epochs=-1)


@pytest.mark.parametrize("algo", ["ppo", "a2c", "trpo", "sac", "td3"])
def test_bc_actor_learner_clones_the_actor_and_runs_the_critic_phase(pendulum_demos: Demonstrations, algo: str) -> None:
    """``actor.learner='bc'``: pi' is ``clone_actor`` on the fresh target network (TD3's actor target equal to
    its actor); v' (or Q') is the usual critic phase."""
    from dataclasses import replace

    bc = BCSettings(epochs=2, batch_size=64)
    settings = PretrainSettings(actor=replace(TINY["actor"], learner="bc"), critic=TINY["critic"], bc=bc)
    nets = pretrain(pendulum_demos, settings, get_preset(None, algo), seed=3)
    expected = build_policy(pendulum_demos, nets.hyperparams, nets.policy_kwargs, seed=3)
    assert nets.actor_losses == clone_actor(expected, pendulum_demos, bc, seed=3)
    actor, want = nets.actor.state_dict(), expected.state_dict()
    assert sorted(actor) == sorted(want) and all(torch.equal(actor[k], want[k]) for k in want)
    assert type(nets.actor) is type(nets.critic) and len(nets.critic_losses) == 1
    if algo == "td3":
        assert all(torch.equal(actor["actor_target." + k[len("actor."):]], v) for k, v in actor.items() if k.startswith("actor."))
    if algo in ("sac", "td3"):
        return
    # The on-policy critic phase does not read the actor: v' is the one the paper's actor phase gets.
    paper = pretrain(
        pendulum_demos, replace(settings, method="paper", actor=TINY["actor"], bc=None), get_preset(None, algo), seed=3
    ).critic.state_dict()
    critic = nets.critic.state_dict()
    assert all(torch.equal(critic[k], paper[k]) for k in paper)



def test_pre_training_ignores_td3s_fine_tuning_anchor(pendulum_demos: Demonstrations) -> None:
    from stable_baselines3.td3.policies import TD3Policy

    settings = PretrainSettings(**TINY)
    plain = pretrain(pendulum_demos, settings, get_preset(None, "td3"), seed=3)
    anchored = pretrain(pendulum_demos, settings, get_preset("sb3:actor_anchor_alpha=0.5", "td3"), seed=3)
    assert anchored.hyperparams == plain.hyperparams and anchored.policy_kwargs == plain.policy_kwargs
    for ours, theirs in ((anchored.actor, plain.actor), (anchored.critic, plain.critic)):
        assert type(ours) is TD3Policy
        for key, value in theirs.state_dict().items():
            torch.testing.assert_close(ours.state_dict()[key], value, rtol=0, atol=0)
