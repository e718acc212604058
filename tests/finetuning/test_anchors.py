"""Anchors: parsing, the critic-first freeze, the decaying cloning of demonstrations and of the taught policy, the widening std, the std-scaled learning rate, and exact resumes."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CallbackList

from dgac.data import Demonstrations, save_demonstrations
from dgac.errors import DgacError
from dgac.experiments.runs.teach import scratch_model
from dgac.finetuning import (
    ANCHORS,
    AnchorContext,
    DemoCloning,
    ExplorationStdWidening,
    FrozenActorWarmup,
    OffPolicyActorAnchor,
    StdScaledLearningRate,
    TaughtPolicyCloning,
    anchored_hyperparams,
    anchors_need_start,
    build_anchors,
    parse_anchor,
    std_lr_scale,
)
from dgac.pretraining.bc import actor_parameters, deterministic_action

PRESET = "sb3:n_steps=256,batch_size=64"


def test_specs_parse_into_their_class_and_parameters() -> None:
    cls, parameters = parse_anchor("demo-bc:learning_rate=0.5,steps=3")
    assert cls is DemoCloning and parameters == DemoCloning.Parameters(learning_rate=0.5, steps=3)
    assert parse_anchor("critic-first") == (FrozenActorWarmup, FrozenActorWarmup.Parameters(updates=2))
    assert parse_anchor("widen-std:target=0.3") == (
        ExplorationStdWidening, ExplorationStdWidening.Parameters(steps=200_000, target=0.3))
    assert parse_anchor("lr-by-std:reference=0.5") == (StdScaledLearningRate, StdScaledLearningRate.Parameters(reference=0.5))
    assert parse_anchor("actor-anchor:filter=q") == (OffPolicyActorAnchor, OffPolicyActorAnchor.Parameters(alpha=0.1, filter="q"))


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("hold", r"^unknown anchor 'hold'; choose from actor-anchor, critic-first, demo-bc, keep-taught, lr-by-std, widen-std$"),
        ("demo-bc:lr=1", r"^anchor 'demo-bc:lr=1': write field=value with a field of learning_rate, decay, steps, "),
        ("demo-bc:steps=x", r"^anchor 'demo-bc:steps=x': steps must be a number, got 'x'$"),
        ("demo-bc:decay=nan", r"^anchor 'demo-bc:decay=nan': decay must be finite, got 'nan'$"),
        ("demo-bc:learning_rate=-1", r"^demo-bc: learning_rate must be positive, got -1.0$"),
        ("demo-bc:decay=1.5", r"^demo-bc: decay must be in \(0, 1\], got 1.5$"),
        ("keep-taught:batch_size=0", r"^keep-taught: batch_size must be positive, got 0$"),
        ("critic-first:updates=0", r"^critic-first: updates must be positive, got 0$"),
        ("widen-std:steps=0", r"^widen-std: steps must be positive, got 0$"),
        ("widen-std:target=-1", r"^widen-std: target must be positive, got -1.0$"),
        ("lr-by-std:reference=0", r"^lr-by-std: reference must be positive, got 0.0$"),
        ("lr-by-std:steps=0", r"^lr-by-std: steps must be positive, got 0$"),
        ("actor-anchor:alpha=0", r"^actor-anchor: alpha must be positive, got 0.0$"),
        ("actor-anchor:filter=soft", r"^actor-anchor: filter must be one of none, q, twin-q, got 'soft'$"),
        ("actor-anchor:steps=0", r"^actor-anchor: steps must be positive, got 0$"),
    ],
)
def test_bad_specs_get_one_line_errors(spec: str, message: str) -> None:
    with pytest.raises(DgacError, match=message):
        parse_anchor(spec)


def test_the_anchors_help_names_every_registered_anchor() -> None:
    from dgac.cli.settings_args import field_docs
    from dgac.experiments.runs.training import TrainSettings
    from dgac.finetuning import ANCHORS

    named = set(field_docs(TrainSettings)["anchors"].replace(",", " ").split())
    assert sorted(set(ANCHORS) - named) == []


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


def test_demo_cloning_step_size_decays_per_update(pendulum_demos: Demonstrations) -> None:
    model = _model()
    (anchor,) = build_anchors(("demo-bc:learning_rate=2,decay=0.5",), AnchorContext(demos=pendulum_demos), model)
    sizes = []
    anchor._after_update = lambda: sizes.append(anchor.step_size())  # type: ignore[method-assign]
    model.learn(768, callback=anchor)
    assert sizes == [2.0, 1.0, 0.5]


def _anchor_step_then_undo(anchor: object, policy: torch.nn.Module) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """The actor's parameters before and after one anchor step; then the weights and NumPy's generator are put back."""
    before = [p.detach().clone() for p in actor_parameters(policy)]
    state = np.random.get_state()
    anchor._after_update()  # type: ignore[attr-defined]
    after = [p.detach().clone() for p in actor_parameters(policy)]
    np.random.set_state(state)
    with torch.no_grad():
        for p, value in zip(actor_parameters(policy), before, strict=True):
            p.copy_(value)
    return before, after


def test_demo_cloning_is_a_plain_gradient_step_that_leaves_the_policy_optimiser_alone(
    pendulum_demos: Demonstrations,
) -> None:
    model = _model()
    spec = "demo-bc:learning_rate=0.5,steps=1,batch_size=600"
    (anchor,) = build_anchors((spec,), AnchorContext(demos=pendulum_demos), model)
    model.learn(256, callback=anchor)  # one update, then one anchor step
    # Replay the anchor's step by hand from the weights after the update: the same draw, the same SGD step.
    policy = model.policy
    adam = policy.optimizer.state
    adam_state = {id(p): {k: v.clone() for k, v in st.items() if torch.is_tensor(v)} for p, st in adam.items()}
    before, after = _anchor_step_then_undo(anchor, policy)
    index = torch.as_tensor(np.random.randint(0, 600, size=600))
    obs = torch.as_tensor(pendulum_demos.all_observations()[index.numpy()], dtype=torch.float32)
    target = torch.as_tensor(pendulum_demos.all_actions()[index.numpy()], dtype=torch.float32)
    loss = ((deterministic_action(policy, obs) - target) * 0.5).pow(2).mean()  # Pendulum's actions span [-2, 2]
    grads = torch.autograd.grad(loss, list(actor_parameters(policy)))
    for value, grad, got in zip(before, grads, after, strict=True):
        torch.testing.assert_close(got, value - 0.5 * grad)
    # The policy's Adam moments are as the algorithm's update left them.
    for p, st in policy.optimizer.state.items():
        for k, v in adam_state[id(p)].items():
            assert torch.equal(st[k], v)


def test_widen_std_lifts_the_std_to_its_rising_bound_and_then_lets_go() -> None:
    model = _model()
    with torch.no_grad():
        model.policy.log_std.fill_(math.log(0.05))
    (anchor,) = build_anchors(("widen-std:steps=1024",), AnchorContext(demos=None), model)
    seen: list[tuple[float | None, float]] = []
    after_update = anchor._after_update

    def record() -> None:
        after_update()
        seen.append((anchor.std_bound(), float(model.policy.log_std.detach().exp())))

    anchor._after_update = record  # type: ignore[method-assign]
    model.learn(1024, callback=anchor)  # four updates of 256 steps
    # The preset's std is 1 (log_std_init 0): the bound is k / 1024 after k steps, then gone.
    assert [bound for bound, _ in seen] == [0.25, 0.5, 0.75, None]
    for bound, std in seen[:3]:  # PPO's own steps in the log-std are far smaller than the bound's rise
        assert std == pytest.approx(bound, rel=1e-6)
    assert seen[3][1] != pytest.approx(0.75, rel=1e-6)  # let go: the last update's own change stays


def test_widen_std_keeps_a_wider_std_and_needs_a_state_independent_one() -> None:
    plain = _model()
    plain.learn(512)
    widened = _model()  # made after the plain run's learn: a model's seed also seeds the global generators
    (anchor,) = build_anchors(("widen-std:steps=1024,target=0.5",), AnchorContext(demos=None), widened)
    widened.learn(512, callback=anchor)  # bounds 0.125 and 0.25, below the std of about 1
    expected, got = plain.policy.state_dict(), widened.policy.state_dict()
    assert all(torch.equal(expected[k], got[k]) for k in expected)
    sde = PPO("MlpPolicy", "Pendulum-v1", use_sde=True, n_steps=64, batch_size=64)
    (anchor,) = build_anchors(("widen-std",), AnchorContext(demos=None), sde)
    with pytest.raises(DgacError, match=r"^anchor 'widen-std' needs a Gaussian policy with a state-independent std"):
        sde.learn(64, callback=anchor)


def test_std_lr_scale_keeps_the_kl_of_an_equal_shift_in_every_dimension() -> None:
    # (mean((1 / 0.5)^2, (1 / 0.25)^2))^(-1/2) = 10^(-1/2)
    assert std_lr_scale(np.array([0.5, 0.25]), 1.0) == pytest.approx(10**-0.5, rel=1e-12)
    assert std_lr_scale(np.array([0.1, 0.1, 0.1]), 0.6) == pytest.approx(1 / 6, rel=1e-12)
    assert std_lr_scale(np.array([2.0, 4.0]), 1.0) == 1.0  # never above the preset's rate


ONE_STEP = "n_steps=256,batch_size=256,n_epochs=1"
"""One full-batch epoch: each update is exactly one optimizer step."""


def _one_step_model(preset: str) -> PPO:
    model = scratch_model("Pendulum-v1", algo="ppo", preset=f"{preset}:{ONE_STEP}", seed=3)
    assert isinstance(model, PPO)
    with torch.no_grad():  # a quarter of the preset's std: the actor's rate is a quarter of the preset's
        model.policy.log_std.fill_(model.policy.log_std_init - math.log(4))
    return model


@pytest.mark.parametrize("preset", ["paper", "sb3"])  # dgac's value-scaled Adam; SB3's own policy and Adam
def test_lr_by_std_scales_the_actors_step_and_leaves_the_value_nets(preset: str) -> None:
    plain = _one_step_model(preset)
    before = {k: v.clone() for k, v in plain.policy.state_dict().items()}
    plain.learn(256)  # one update, one Adam step
    plain_after = plain.policy.state_dict()
    scaled = _one_step_model(preset)  # made after the plain run's learn: a model's seed also seeds the global generators
    (anchor,) = build_anchors(("lr-by-std",), AnchorContext(demos=None), scaled)
    scaled.learn(256, callback=anchor)
    # Set from the std before the update (the update then moves the std a little).
    assert scaled.policy.optimizer.actor_lr_scale == pytest.approx(0.25, rel=1e-6)
    assert anchor.lr_scale() != scaled.policy.optimizer.actor_lr_scale
    assert scaled.policy.optimizer.state_dict()["param_groups"][0]["lr"] == plain.policy.optimizer.param_groups[0]["lr"]
    scaled_after = scaled.policy.state_dict()
    value_keys = {k for k in before if k.startswith(("mlp_extractor.value_net", "value_net"))}
    assert value_keys and len(value_keys) < len(before)
    for key in before:
        plain_step, scaled_step = plain_after[key] - before[key], scaled_after[key] - before[key]
        if key in value_keys:
            assert torch.equal(scaled_step, plain_step), key
        else:  # Adam's first step is proportional to its learning rate
            torch.testing.assert_close(scaled_step, 0.25 * plain_step, rtol=1e-4, atol=1e-7)  # float32 weights


def test_lr_by_std_lets_go_over_its_steps() -> None:
    model = _one_step_model("paper")
    (anchor,) = build_anchors(("lr-by-std:steps=1024",), AnchorContext(demos=None), model)
    seen: list[float] = []
    before_update = anchor._before_update

    def record() -> None:
        before_update()
        seen.append(model.policy.optimizer.actor_lr_scale)

    anchor._before_update = record  # type: ignore[method-assign]
    model.learn(1280, callback=anchor)  # five updates, at 256, 512, ..., 1280 steps
    # The std factor is 0.25 (to PPO's tiny steps in the log-std), let go by k / 1024 after k steps.
    assert seen[0] == pytest.approx(0.25 + 0.75 * 256 / 1024, rel=1e-3)
    assert seen[2] == pytest.approx(0.25 + 0.75 * 768 / 1024, rel=1e-3)
    assert seen[3:] == [1.0, 1.0]
    assert parse_anchor("lr-by-std:steps=5")[1] == StdScaledLearningRate.Parameters(steps=5)


def test_lr_by_std_refuses_trpo_and_a_state_dependent_std() -> None:
    from sb3_contrib import TRPO

    trpo = TRPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=64)
    (anchor,) = build_anchors(("lr-by-std",), AnchorContext(demos=None), trpo)
    with pytest.raises(DgacError, match=r"^anchor 'lr-by-std' applies to ppo and a2c: trpo bounds each step by its KL"):
        trpo.learn(64, callback=anchor)
    sde = PPO("MlpPolicy", "Pendulum-v1", use_sde=True, n_steps=64, batch_size=64)
    (anchor,) = build_anchors(("lr-by-std",), AnchorContext(demos=None), sde)
    with pytest.raises(DgacError, match=r"^anchor 'lr-by-std' needs a Gaussian policy with a state-independent std"):
        sde.learn(64, callback=anchor)


def _demo_error(model: PPO, demos: Demonstrations) -> float:
    obs = torch.as_tensor(demos.all_observations(), dtype=torch.float32)
    with torch.no_grad():
        return float((deterministic_action(model.policy, obs) - torch.as_tensor(demos.all_actions())).pow(2).mean())


def test_demo_cloning_pulls_the_policy_towards_the_demonstrations(pendulum_demos: Demonstrations) -> None:
    plain, anchored = _model(), _model()
    plain.learn(512)
    anchors = build_anchors(("demo-bc:learning_rate=0.5,steps=20",), AnchorContext(demos=pendulum_demos), anchored)
    anchored.learn(512, callback=CallbackList(anchors))
    assert _demo_error(anchored, pendulum_demos) < 0.5 * _demo_error(plain, pendulum_demos)


def test_demo_cloning_needs_demonstrations_and_anchors_need_an_on_policy_algorithm() -> None:
    with pytest.raises(DgacError, match=r"^anchor 'demo-bc' needs the demonstrations: give --demos"):
        build_anchors(("demo-bc",), AnchorContext(demos=None), _model())
    sac = scratch_model("Pendulum-v1", algo="sac", preset="sb3", seed=0)
    with pytest.raises(DgacError, match=r"^anchor 'critic-first' applies to on-policy algorithms \(ppo, a2c, trpo\)$"):
        build_anchors(("critic-first",), AnchorContext(demos=None), sac)
    with pytest.raises(DgacError, match=r"^anchor 'actor-anchor' applies to off-policy algorithms \(sac, td3\)$"):
        build_anchors(("actor-anchor",), AnchorContext(demos=None), _model())


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_the_actor_anchor_is_the_presets_anchored_actor_loss(algo: str) -> None:
    from dgac.algorithms import get_preset

    plain = get_preset("sb3", algo)
    assert anchored_hyperparams(("actor-anchor",), plain) == get_preset(
        "sb3:actor_anchor_alpha=0.1,actor_anchor_filter=twin-q", algo
    )
    assert anchored_hyperparams(("actor-anchor:alpha=2,filter=none",), plain) == get_preset("sb3:actor_anchor_alpha=2", algo)
    assert anchored_hyperparams((), plain) == plain
    assert anchors_need_start(("actor-anchor",)) and not anchors_need_start(("critic-first", "keep-taught"))
    with pytest.raises(DgacError, match=r"^the preset sets actor_anchor_alpha and the anchors name 'actor-anchor': "):
        anchored_hyperparams(("actor-anchor",), get_preset("sb3:actor_anchor_alpha=1", algo))
    with pytest.raises(DgacError, match=r"^anchor 'actor-anchor' applies to off-policy algorithms \(sac, td3\)$"):
        anchored_hyperparams(("actor-anchor",), get_preset("paper", "ppo"))


def test_an_actor_anchored_sac_run_holds_its_start_and_needs_one(tmp_path: Path) -> None:
    from stable_baselines3 import SAC

    from dgac.algorithms.model_files import load_model
    from dgac.algorithms.policies import AnchoredSACPolicy
    from dgac.experiments.runs.training import TrainSettings, train

    settings = TrainSettings(env_id="Pendulum-v1", algo="sac", preset="sb3:learning_starts=50", steps=200,
                             eval_every=200, eval_episodes=1, anchors=("actor-anchor:filter=none",))
    with pytest.raises(DgacError, match=r"^anchor 'actor-anchor' holds the actor the run starts from, and a run from "
                                        r"scratch has none: give --init MODEL.zip \(from dgac pretrain\), or --anchors none$"):
        train(settings, tmp_path / "scratch")
    start = scratch_model("Pendulum-v1", algo="sac", preset="sb3", seed=7)
    start.save(tmp_path / "start.zip")
    result = train(settings, tmp_path / "run", init=tmp_path / "start.zip")
    final = load_model(result.model_path).policy
    assert isinstance(final, AnchoredSACPolicy) and (final.actor_anchor_alpha, final.actor_anchor_filter) == (0.1, "none")
    for key, value in start.policy.actor.state_dict().items():
        torch.testing.assert_close(final.actor_prior.state_dict()[key], value, rtol=0, atol=0)
    plain = train(dataclasses.replace(settings, anchors=("none",)), tmp_path / "plain", init=tmp_path / "start.zip")
    assert type(SAC.load(plain.model_path).policy).__name__ == "SACPolicy"

    obs = torch.as_tensor(np.random.default_rng(0).uniform(-1, 1, (256, 3)), dtype=torch.float32)
    with torch.no_grad():
        taught = start.policy.actor(obs, deterministic=True)

    def drift(path: Path) -> float:
        with torch.no_grad():
            return float(((SAC.load(path).policy.actor(obs, deterministic=True) - taught) ** 2).mean())

    # The same 150 gradient steps: the anchored actor's actions stay nearer its start's.
    assert drift(result.model_path) < drift(plain.model_path)


def test_the_actor_anchor_lets_go_linearly_over_its_steps_before_every_update(tmp_path: Path) -> None:
    from dgac.experiments.runs.training import TrainSettings, train

    start = scratch_model("Pendulum-v1", algo="sac", preset="sb3", seed=7)
    start.save(tmp_path / "start.zip")
    seen: list[tuple[int, float]] = []
    class Recording(OffPolicyActorAnchor):
        def _before_update(self) -> None:
            super()._before_update()
            seen.append((self.num_timesteps, self.model.policy.critic.anchor_weight))

    settings = TrainSettings(env_id="Pendulum-v1", algo="sac", preset="sb3:learning_starts=50", steps=120,
                             eval_every=120, eval_episodes=1, anchors=("actor-anchor:steps=100",))
    with pytest.MonkeyPatch.context() as patch:
        patch.setitem(ANCHORS, "actor-anchor", Recording)
        train(settings, tmp_path / "run", init=tmp_path / "start.zip")
    # Once when learning starts (step 0), then before each of the 120 steps' updates.
    assert seen[0] == (0, 1.0) and [k for k, _ in seen[1:]] == list(range(1, 121))
    assert all(weight == max(0.0, 1.0 - k / 100) for k, weight in seen)
    assert Recording(OffPolicyActorAnchor.Parameters(), AnchorContext(demos=None)).weight() == 1.0  # no steps: it stays


def _taught_context(model: PPO) -> AnchorContext:
    taught = copy.deepcopy(model.policy)
    taught.set_training_mode(False)
    return AnchorContext(demos=None, taught=taught)


def test_keep_taught_clones_the_taught_policys_actions_on_the_rollout_in_plain_sgd_steps() -> None:
    model = _model()
    context = _taught_context(model)
    (anchor,) = build_anchors(("keep-taught:learning_rate=0.5,decay=0.5,steps=1,batch_size=300",), context, model)
    assert isinstance(anchor, TaughtPolicyCloning)
    model.learn(512, callback=anchor)  # two updates: the second anchor step is at half the first's size
    assert anchor.step_size() == 0.25
    # Replay the last anchor step by hand from the weights before it: the same draw on the
    # last rollout's 256 states, the taught policy's mean actions as targets, one SGD step.
    before, after = _anchor_step_then_undo(anchor, model.policy)
    index = np.random.randint(0, 256, size=300)
    obs = torch.as_tensor(model.rollout_buffer.observations.reshape(256, 3)[index], dtype=torch.float32)
    with torch.no_grad():
        target = deterministic_action(context.taught, obs)
    loss = ((deterministic_action(model.policy, obs) - target) * 0.5).pow(2).mean()  # actions span [-2, 2]
    grads = torch.autograd.grad(loss, list(actor_parameters(model.policy)))
    for value, grad, got in zip(before, grads, after, strict=True):
        torch.testing.assert_close(got, value - 0.25 * grad)
    # The taught copy did not move.
    assert all(torch.equal(a, b) for a, b in zip(context.taught.state_dict().values(),
                                                 _taught_context(_model()).taught.state_dict().values(), strict=True))


def test_keep_taught_holds_the_policy_near_its_start_and_needs_one() -> None:
    plain, anchored = _model(), _model()
    context = _taught_context(anchored)
    plain.learn(1024)
    anchored.learn(1024, callback=CallbackList(build_anchors(("keep-taught:learning_rate=0.5,steps=20",), context, anchored)))
    obs = torch.as_tensor(np.random.default_rng(0).uniform(-1, 1, size=(256, 3)), dtype=torch.float32)

    def drift(model: PPO) -> float:
        with torch.no_grad():
            return float((deterministic_action(model.policy, obs) - deterministic_action(context.taught, obs)).abs().mean())

    assert drift(anchored) < 0.5 * drift(plain)
    with pytest.raises(DgacError, match=r"^anchor 'keep-taught' holds a taught policy, and a run from scratch has none: give --init$"):
        build_anchors(("keep-taught",), AnchorContext(demos=None), _model())


def test_an_anchored_run_resumes_exactly(
    tmp_path: Path, pendulum_demos: Demonstrations, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dgac.experiments.runs import training
    from dgac.experiments.runs.training import TrainSettings, train

    save_demonstrations(pendulum_demos, tmp_path / "demos")
    settings = TrainSettings(env_id="Pendulum-v1", steps=1024, eval_every=256, eval_episodes=1, seed=4, preset=PRESET,
                             anchors=("critic-first:updates=1", "demo-bc:steps=2", "keep-taught:steps=2",
                                      "widen-std:steps=2048,target=4", "lr-by-std:reference=8"))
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
    # The taught policy is read back from the run directory, not from --init.
    _model(seed=6).save(tmp_path / "start.zip")
    resumed = train(settings, tmp_path / "run", **kwargs)
    assert [r["eval_mean_return"] for r in resumed.progress] == [r["eval_mean_return"] for r in whole.progress]
    expected, got = PPO.load(whole.model_path).policy.state_dict(), PPO.load(resumed.model_path).policy.state_dict()
    assert all(torch.equal(expected[k], got[k]) for k in expected)
    assert np.isfinite(whole.progress[-1]["eval_mean_return"])


def test_a_taught_on_policy_start_fine_tunes_with_critic_first_unless_told_otherwise(tmp_path: Path) -> None:
    from dgac.experiments.runs.training import TrainSettings, train
    from dgac.finetuning import default_anchors, needs_demos, needs_taught

    assert default_anchors(on_policy=True, taught=True) == ("critic-first",)
    assert default_anchors(on_policy=False, taught=True) == ("actor-anchor",)
    assert default_anchors(on_policy=True, taught=False) == default_anchors(on_policy=False, taught=False) == ()
    assert needs_demos(("critic-first",)) is False and needs_demos(("critic-first", "demo-bc:steps=1")) is True
    assert needs_taught(("demo-bc",)) is False and needs_taught(("critic-first", "keep-taught:steps=1")) is True
    base = {"env_id": "Pendulum-v1", "steps": 256, "eval_every": 256, "eval_episodes": 1, "preset": PRESET}
    assert TrainSettings(**base).with_anchors_for(taught=True).anchors == ("critic-first",)
    assert TrainSettings(**base).with_anchors_for(taught=False).anchors == ()
    sac = {**base, "preset": None, "algo": "sac"}
    assert TrainSettings(**sac).with_anchors_for(taught=True).anchors == ("actor-anchor",)
    assert TrainSettings(**sac).with_anchors_for(taught=False).anchors == ()
    # A preset that anchors the actor itself is the run's anchor already.
    assert TrainSettings(**{**sac, "preset": "sb3:actor_anchor_alpha=1"}).with_anchors_for(taught=True).anchors == ()
    assert TrainSettings(**base, anchors=("none",)).with_anchors_for(taught=True).anchors == ()
    assert TrainSettings(**base, anchors=("demo-bc",)).with_anchors_for(taught=True).anchors == ("demo-bc",)
    with pytest.raises(DgacError, match=r"^anchors: 'none' names no anchor, so it stands alone; got \('none', 'demo-bc'\)$"):
        TrainSettings(**base, anchors=("none", "demo-bc"))
    _model(seed=5).save(tmp_path / "start.zip")
    taught = train(TrainSettings(**base), tmp_path / "taught", init=tmp_path / "start.zip")
    plain = train(TrainSettings(**base, anchors=("none",)), tmp_path / "plain", init=tmp_path / "start.zip")
    train(TrainSettings(**base), tmp_path / "scratch")

    def recorded(run: Path) -> object:
        return json.loads((run / "run.json").read_text())["settings"].get("anchors")

    assert recorded(tmp_path / "taught") == ["critic-first"]
    # No anchors is recorded as it was before anchors existed.
    assert recorded(tmp_path / "plain") is None and recorded(tmp_path / "scratch") is None
    start = _actor(PPO.load(tmp_path / "start.zip"))
    # One 256-step update: critic-first keeps the taught actor through it, plain fine-tuning moves it.
    assert all(torch.equal(a, b) for a, b in zip(start, _actor(PPO.load(taught.model_path)), strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(start, _actor(PPO.load(plain.model_path)), strict=True))
