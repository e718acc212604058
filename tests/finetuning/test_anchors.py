"""Anchors: parsing, the critic-first freeze, the decaying demonstration cloning, and exact resumes with them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CallbackList

from dgac.data import Demonstrations, save_demonstrations
from dgac.errors import DgacError
from dgac.experiments.teach import scratch_model
from dgac.finetuning import AnchorContext, DemoCloning, FrozenActorWarmup, build_anchors, parse_anchor
from dgac.pretraining.bc import actor_parameters, deterministic_action

PRESET = "sb3:n_steps=256,batch_size=64"


def test_specs_parse_into_their_class_and_parameters() -> None:
    cls, parameters = parse_anchor("demo-bc:weight=0.5,steps=3")
    assert cls is DemoCloning and parameters == DemoCloning.Parameters(weight=0.5, steps=3)
    assert parse_anchor("critic-first") == (FrozenActorWarmup, FrozenActorWarmup.Parameters(updates=2))


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("hold", r"^unknown anchor 'hold'; choose from critic-first, demo-bc$"),
        ("demo-bc:lr=1", r"^anchor 'demo-bc:lr=1': write field=value with a field of weight, decay, steps, batch_size"),
        ("demo-bc:weight=x", r"^anchor 'demo-bc:weight=x': weight must be a number, got 'x'$"),
        ("demo-bc:weight=nan", r"^anchor 'demo-bc:weight=nan': weight must be finite, got 'nan'$"),
        ("demo-bc:decay=1.5", r"^demo-bc: decay must be in \(0, 1\], got 1.5$"),
        ("critic-first:updates=0", r"^critic-first: updates must be positive, got 0$"),
    ],
)
def test_bad_specs_get_one_line_errors(spec: str, message: str) -> None:
    with pytest.raises(DgacError, match=message):
        parse_anchor(spec)


def _model(seed: int = 3) -> PPO:
    model = scratch_model("Pendulum-v1", algo="ppo", preset=PRESET, seed=seed)
    assert isinstance(model, PPO)
    return model


def _actor(model: PPO) -> list[torch.Tensor]:
    return [p.detach().clone() for p in actor_parameters(model.policy)] + [model.policy.log_std.detach().clone()]


def test_critic_first_keeps_the_actor_through_its_updates_and_then_lets_go() -> None:
    model = _model()
    start_actor, start_value = _actor(model), model.policy.value_net.weight.detach().clone()
    (anchor,) = build_anchors(("critic-first:updates=2",), AnchorContext(demos=None), model)
    model.learn(512, callback=anchor)  # two updates
    assert all(torch.equal(a, b) for a, b in zip(_actor(model), start_actor, strict=True))
    assert not torch.equal(model.policy.value_net.weight, start_value)
    # The optimiser has no moments for the actor yet: the frozen updates left none.
    assert all(p not in model.policy.optimizer.state for p in actor_parameters(model.policy))
    model.learn(256, callback=anchor, reset_num_timesteps=False)  # the third update moves the actor
    assert not all(torch.equal(a, b) for a, b in zip(_actor(model), start_actor, strict=True))


def test_demo_cloning_weight_decays_per_update(pendulum_demos: Demonstrations) -> None:
    model = _model()
    (anchor,) = build_anchors(("demo-bc:weight=2,decay=0.5",), AnchorContext(demos=pendulum_demos), model)
    weights = []
    anchor._after_update = lambda: weights.append(anchor.weight())  # type: ignore[method-assign]
    model.learn(768, callback=anchor)
    assert weights == [2.0, 1.0, 0.5]


def _demo_error(model: PPO, demos: Demonstrations) -> float:
    obs = torch.as_tensor(demos.all_observations(), dtype=torch.float32)
    with torch.no_grad():
        return float((deterministic_action(model.policy, obs) - torch.as_tensor(demos.all_actions())).pow(2).mean())


def test_demo_cloning_pulls_the_policy_towards_the_demonstrations(pendulum_demos: Demonstrations) -> None:
    plain, anchored = _model(), _model()
    plain.learn(512)
    anchors = build_anchors(("demo-bc:weight=1,steps=20",), AnchorContext(demos=pendulum_demos), anchored)
    anchored.learn(512, callback=CallbackList(anchors))
    assert _demo_error(anchored, pendulum_demos) < 0.5 * _demo_error(plain, pendulum_demos)


def test_demo_cloning_needs_demonstrations_and_anchors_need_an_on_policy_algorithm() -> None:
    with pytest.raises(DgacError, match=r"^anchor 'demo-bc' needs the demonstrations: give --demos"):
        build_anchors(("demo-bc",), AnchorContext(demos=None), _model())
    sac = scratch_model("Pendulum-v1", algo="sac", preset="sb3", seed=0)
    with pytest.raises(DgacError, match=r"^anchor 'critic-first' applies to on-policy algorithms \(ppo, a2c, trpo\)$"):
        build_anchors(("critic-first",), AnchorContext(demos=None), sac)


def test_an_anchored_run_resumes_exactly(
    tmp_path: Path, pendulum_demos: Demonstrations, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dgac.experiments import training
    from dgac.experiments.training import TrainSettings, train

    save_demonstrations(pendulum_demos, tmp_path / "demos")
    settings = TrainSettings(env_id="Pendulum-v1", steps=1024, eval_every=256, eval_episodes=1, seed=4, preset=PRESET,
                             anchors=("critic-first:updates=1", "demo-bc:steps=2"))
    _model(seed=5).save(tmp_path / "start.zip")
    kwargs = {"init": tmp_path / "start.zip", "demos": tmp_path / "demos"}
    whole = train(settings, tmp_path / "whole", **kwargs)

    def step_then_crash(self) -> bool:
        if self.num_timesteps == 600:
            raise KeyboardInterrupt
        return True

    with monkeypatch.context() as patch:
        patch.setattr(training.EvaluationCallback, "_on_step", step_then_crash)
        with pytest.raises(KeyboardInterrupt):
            train(settings, tmp_path / "run", **kwargs)
    resumed = train(settings, tmp_path / "run", **kwargs)
    assert [r["eval_mean_return"] for r in resumed.progress] == [r["eval_mean_return"] for r in whole.progress]
    expected, got = PPO.load(whole.model_path).policy.state_dict(), PPO.load(resumed.model_path).policy.state_dict()
    assert all(torch.equal(expected[k], got[k]) for k in expected)
    assert np.isfinite(whole.progress[-1]["eval_mean_return"])
