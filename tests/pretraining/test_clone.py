"""The clone learner: its action scales, held-out stopping rule and end-to-end fit, and the methods that pick it."""

from __future__ import annotations

import re
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch

from dgac.algorithms import get_preset
from dgac.data import Demonstrations
from dgac.errors import DgacError
from dgac.pretraining import CriticPretrainSettings, PretrainSettings, build_policy, pretrain
from dgac.pretraining.bc import actor_parameters, mean_action
from dgac.pretraining.clone import (
    ACTION_SCALES,
    EXPLORATION_STDS,
    HOLDOUT_STATISTICS,
    JOINS,
    CloneSettings,
    best_epoch,
    clone_ensemble,
    clone_policy,
    holdout_count,
    holdout_fit,
    member_seed,
    passes_for,
    should_stop,
)
from dgac.pretraining.settings import PAPER_EPOCHS, ActorPretrainSettings


def _demos(actions: list[list[float]], low: list[float], high: list[float], episodes: int = 1) -> Demonstrations:
    n = len(actions)
    episode = {
        "observations": np.arange(2 * (n + 1), dtype=np.float64).reshape(n + 1, 2),
        "actions": np.asarray(actions, dtype=np.float64),
        "rewards": np.zeros(n),
        "terminations": np.array([False] * (n - 1) + [True]),
        "truncations": np.zeros(n, dtype=bool),
    }
    return Demonstrations.from_arrays(
        episodes=[episode] * episodes,
        observation_space=gym.spaces.Box(-np.inf, np.inf, (2,), np.float64),
        action_space=gym.spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32)),
    )


def test_bounds_scale_is_half_the_range() -> None:
    demos = _demos([[0.0, -0.5], [1.0, -1.5]], low=[-1.0, -4.0], high=[1.0, 0.0])
    np.testing.assert_allclose(ACTION_SCALES["bounds"](demos), [1.0, 2.0])


def test_spread_scale_is_the_actions_std_floored_at_a_hundredth_of_half_the_range() -> None:
    # Dimension 0 moves (std 0.5); dimension 1 never moves: its floor is 1 % of half of [-4, 0].
    demos = _demos([[0.0, -0.3], [1.0, -0.3]], low=[-1.0, -4.0], high=[1.0, 0.0])
    np.testing.assert_allclose(ACTION_SCALES["spread"](demos), [0.5, 0.02])


def test_holdout_statistics_on_known_errors() -> None:
    # Three frames of two dimensions; per-frame means 0.5, 2.0 and 30.0 (one extrapolated frame).
    squared = torch.tensor([[0.0, 1.0], [1.0, 3.0], [20.0, 40.0]])
    assert HOLDOUT_STATISTICS["mean"](squared) == pytest.approx(65.0 / 6.0)
    assert HOLDOUT_STATISTICS["median"](squared) == 2.0
    # An even count takes the lower middle frame (torch.median's rule), not their average.
    assert HOLDOUT_STATISTICS["median"](squared[:2]) == 0.5


def test_an_unknown_holdout_statistic_is_refused_by_name() -> None:
    with pytest.raises(DgacError, match="clone.holdout_statistic must be one of mean, median, got 'mode'"):
        CloneSettings(holdout_statistic="mode")


@pytest.mark.parametrize(("episodes", "held"), [(2, 1), (5, 1), (14, 1), (15, 2), (20, 2), (200, 20)])
def test_holdout_is_a_tenth_of_the_episodes_rounded_at_least_one(episodes: int, held: int) -> None:
    assert holdout_count(episodes) == held


def test_holdout_needs_two_episodes() -> None:
    with pytest.raises(DgacError, match="at least 2 demonstration episodes.*give --actor-epochs"):
        holdout_count(1)


def test_best_epoch_is_the_earliest_lowest_and_stopping_waits_for_patience() -> None:
    losses = [5.0, 3.0, 3.0, 4.0]
    assert best_epoch(losses) == 2
    assert should_stop(losses, patience=2)  # passes 3 and 4 did not beat pass 2
    assert not should_stop(losses, patience=3)
    assert not should_stop([5.0, 4.0, 3.0], patience=1)


def test_a_floor_leaves_the_earlier_passes_out_of_the_choice_and_the_stop() -> None:
    losses = [4.0, 1.0, 3.0, 2.0, 2.5]
    assert best_epoch(losses, first=3) == 4
    assert best_epoch(losses, first=5) == 5
    # Pass 2 is lowest, but from pass 3 on only pass 5 failed to beat pass 4.
    assert should_stop(losses, patience=1, first=3) and not should_stop(losses, patience=2, first=3)
    assert not should_stop(losses[:2], patience=1, first=3)  # the floor is not reached yet
    with pytest.raises(ValueError, match="2 held-out losses, none from pass 3 on"):
        best_epoch(losses[:2], first=3)


def test_passes_for_rounds_up_to_whole_passes() -> None:
    assert passes_for(10_000, 20_000, 256) == 127  # 79 steps a pass: 127 passes = 10,033 steps
    assert passes_for(5, 6, 256) == 5  # one step a pass
    assert passes_for(1, 20_000, 256) == 1


def _make(demos: Demonstrations, normalize: bool = True):  # noqa: ANN202
    hp = get_preset(None, "ppo")
    from dgac.pretraining import policy_kwargs_for

    kwargs = policy_kwargs_for(demos, hp, normalize_observations=normalize)
    return lambda: build_policy(demos, hp, kwargs, seed=3)


@pytest.mark.parametrize("statistic", ["mean", "median"])
def test_clone_chooses_epochs_on_held_out_episodes_then_refits_on_all(
    pendulum_demos: Demonstrations, statistic: str
) -> None:
    settings = CloneSettings(max_steps=60, patience_steps=20, holdout_statistic=statistic, min_steps=0)
    policy, report = clone_policy(_make(pendulum_demos), pendulum_demos, settings, epochs=None, seed=0)
    # 3 episodes: 1 held out, 400 frames fitted, 2 steps a pass: at most 30 passes, patience 10.
    assert len(report.holdout_episodes) == 1 and report.chosen
    assert 1 <= len(report.holdout_losses) <= 30
    assert report.epochs == int(np.argmin(report.holdout_losses)) + 1
    stopped_early = len(report.holdout_losses) < 30
    assert not stopped_early or len(report.holdout_losses) - report.epochs == 10
    assert report.choice_steps == 2 * len(report.holdout_losses)
    # The final fit is on every frame (600 frames: 3 steps a pass).
    assert len(report.train_losses) == report.epochs and report.steps == 3 * report.epochs
    obs = torch.as_tensor(pendulum_demos.all_observations(), dtype=torch.float32)
    act = torch.as_tensor(pendulum_demos.all_actions(), dtype=torch.float32)
    # The default scale is half of Pendulum's [-2, 2] range.
    with torch.no_grad():
        direct = float(torch.mean(((mean_action(policy, obs) - act) / 2.0) ** 2))
    assert report.final_loss == pytest.approx(direct, rel=1e-5)


def test_by_default_the_choice_fits_the_whole_budget_and_takes_the_lowest_median(
    pendulum_demos: Demonstrations,
) -> None:
    defaults = CloneSettings()
    assert defaults.holdout_statistic == "median" and defaults.patience_steps is None
    assert defaults.min_steps == 10_000
    # 3 episodes: 1 held out, 400 frames fitted, 2 steps a pass: 60 steps are 30 passes, none skipped.
    settings = CloneSettings(max_steps=60, min_steps=0)
    _, report = clone_policy(_make(pendulum_demos), pendulum_demos, settings, epochs=None, seed=0)
    assert len(report.holdout_losses) == 30 and report.choice_steps == 60
    assert report.epochs == int(np.argmin(report.holdout_losses)) + 1
    # A patience ends the same fit once that many steps bring no lower error.
    patient = CloneSettings(max_steps=60, patience_steps=2, min_steps=0)
    _, early = clone_policy(_make(pendulum_demos), pendulum_demos, patient, epochs=None, seed=0)
    stops = next(i for i in range(2, 31) if i - (int(np.argmin(report.holdout_losses[:i])) + 1) >= 1)
    assert stops < 30 and early.holdout_losses == report.holdout_losses[:stops]


@pytest.mark.parametrize("statistic", ["mean", "median"])
def test_the_held_out_error_is_the_statistic_of_the_per_frame_errors(
    pendulum_demos: Demonstrations, statistic: str
) -> None:
    from dgac.pretraining.clone import _Regression

    policy = _make(pendulum_demos)()
    regression = _Regression(policy, pendulum_demos, CloneSettings(holdout_statistic=statistic), seed=0)
    obs = torch.as_tensor(pendulum_demos.all_observations(), dtype=torch.float32)
    act = torch.as_tensor(pendulum_demos.all_actions(), dtype=torch.float32)
    with torch.no_grad():
        error = (mean_action(policy, obs) - act).numpy().astype(np.float64)
    per_frame = ((error / 2.0) ** 2).reshape(len(obs), -1).mean(axis=1)
    # 600 frames: the median is the lower middle one, the 300th smallest.
    want = float(np.mean(per_frame)) if statistic == "mean" else float(np.sort(per_frame)[299])
    loss, rms = regression.holdout_errors(obs, act)
    assert loss == pytest.approx(want, rel=1e-5)
    # And per action dimension, unscaled: the root-mean-square error in the env's units.
    np.testing.assert_allclose(rms, np.sqrt(np.mean(error**2, axis=0)), rtol=1e-6)


def test_a_floor_in_steps_of_the_final_fit_bounds_the_chosen_passes(pendulum_demos: Demonstrations) -> None:
    free_settings = CloneSettings(max_steps=60, min_steps=0)
    _, free = clone_policy(_make(pendulum_demos), pendulum_demos, free_settings, epochs=None, seed=0)
    floored = CloneSettings(max_steps=60, min_steps=30)
    _, report = clone_policy(_make(pendulum_demos), pendulum_demos, floored, epochs=None, seed=0)
    # The same fit; the final fit on all 600 frames makes 3 steps a pass, so 30 steps are 10 passes.
    assert report.holdout_losses == free.holdout_losses
    assert report.epochs == int(np.argmin(report.holdout_losses[9:])) + 10 and report.steps >= 30
    # A floor of the whole budget: 60 steps of the final fit are 20 passes, of the choice's 30.
    _, whole = clone_policy(
        _make(pendulum_demos), pendulum_demos, CloneSettings(max_steps=60, min_steps=60), epochs=None, seed=0
    )
    assert whole.epochs == int(np.argmin(free.holdout_losses[19:])) + 20 and whole.steps >= 60
    # The default floor, 10,000 steps, is past this 60-step budget: the choice takes its last pass.
    _, capped = clone_policy(_make(pendulum_demos), pendulum_demos, CloneSettings(max_steps=60), epochs=None, seed=0)
    assert capped.epochs == 30 and capped.holdout_losses == free.holdout_losses


def test_a_negative_floor_is_refused() -> None:
    with pytest.raises(DgacError, match="clone.min_steps must be 0 or more, got -1"):
        CloneSettings(min_steps=-1)


def test_given_epochs_win_and_only_the_actor_moves(pendulum_demos: Demonstrations) -> None:
    make = _make(pendulum_demos)
    before = make().state_dict()
    policy, report = clone_policy(make, pendulum_demos, CloneSettings(learning_rate=3e-3, exploration_std="preset"), epochs=40, seed=0)
    assert report.epochs == 40 and not report.chosen and report.choice_steps == 0 and report.holdout_losses == []
    assert report.train_losses[-1] < 0.2 * report.train_losses[0]
    actor = {id(p) for p in actor_parameters(policy)}
    after = policy.state_dict()
    for name, param in policy.named_parameters():
        assert (not torch.equal(before[name], after[name])) == (id(param) in actor), name
    # The normaliser's statistics are the demonstrations'.
    mean = pendulum_demos.all_observations().mean(axis=0)
    np.testing.assert_allclose(after["pi_features_extractor.mean"].numpy(), mean, rtol=1e-5)


def test_clone_is_deterministic(pendulum_demos: Demonstrations) -> None:
    settings = CloneSettings(max_steps=20, patience_steps=4)
    runs = [clone_policy(_make(pendulum_demos), pendulum_demos, settings, epochs=None, seed=1) for _ in range(2)]
    assert runs[0][1] == runs[1][1]
    state = [policy.state_dict() for policy, _ in runs]
    assert all(torch.equal(state[0][k], state[1][k]) for k in state[0])


@pytest.mark.parametrize("field", ["batch_size", "learning_rate", "max_steps", "patience_steps"])
def test_clone_settings_are_validated(field: str) -> None:
    with pytest.raises(DgacError, match=f"clone.{field} must be positive.*, got 0"):
        CloneSettings(**{field: 0})
    with pytest.raises(DgacError, match="clone.action_scale must be one of bounds, spread, got 'x'"):
        CloneSettings(action_scale="x")


def test_teach_is_the_default_method_and_picks_the_clone_learner() -> None:
    settings = PretrainSettings()
    assert settings.method == "teach"
    assert settings.actor.learner == "clone" and settings.actor.epochs is None
    assert settings.normalize_observations is True and settings.clone == CloneSettings()


def test_paper_method_resolves_to_algorithm_1_as_recorded_before_methods() -> None:
    settings = PretrainSettings(method="paper")
    assert settings.actor.learner is None and settings.actor.epochs == PAPER_EPOCHS == 50
    assert settings.normalize_observations is False and settings.clone is None


def test_explicit_settings_win_over_the_method() -> None:
    settings = PretrainSettings(
        method="teach", actor=ActorPretrainSettings(learner="ppo"), normalize_observations=False
    )
    assert settings.actor.learner == "ppo" and settings.actor.epochs == PAPER_EPOCHS
    assert settings.normalize_observations is False and settings.clone is None
    assert PretrainSettings(actor=ActorPretrainSettings(epochs=7)).actor.epochs == 7


def test_unknown_method_is_refused() -> None:
    with pytest.raises(DgacError, match="method must be one of teach, paper, got 'x'"):
        PretrainSettings(method="x")


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_teach_pretrains_end_to_end(pendulum_demos: Demonstrations, algo: str) -> None:
    settings = PretrainSettings(
        clone=CloneSettings(max_steps=30, patience_steps=6),
        critic=CriticPretrainSettings(epochs=1, steps_per_epoch=64, iterations=2),
    )
    nets = pretrain(pendulum_demos, settings, get_preset(None, algo), seed=0)
    report = nets.clone_report
    assert report is not None and report.chosen and nets.actor_losses == report.train_losses
    assert nets.settings.actor.learner == "clone"
    assert nets.policy_kwargs["features_extractor_kwargs"]["mean"] == pytest.approx(
        pendulum_demos.all_observations().mean(axis=0).tolist()
    )
    assert len(nets.critic_losses) == 1


def test_observation_noise_is_scaled_by_each_dimensions_spread_and_seeded(pendulum_demos: Demonstrations) -> None:
    from dgac.pretraining.clone import _Regression

    regression = _Regression(_make(pendulum_demos)(), pendulum_demos, CloneSettings(observation_noise=0.5), seed=0)
    std = pendulum_demos.all_observations().std(axis=0)
    np.testing.assert_allclose(regression.noise_std.numpy(), 0.5 * std, rtol=1e-5)
    fits = [
        clone_policy(_make(pendulum_demos), pendulum_demos, CloneSettings(observation_noise=noise), epochs=3, seed=0)[1]
        for noise in (0.0, 0.1, 0.1)
    ]
    assert fits[1] == fits[2] and fits[1].train_losses != fits[0].train_losses
    with pytest.raises(DgacError, match="clone.observation_noise must be 0 or more, got -1"):
        CloneSettings(observation_noise=-1)


def test_the_critic_phase_leaves_the_cloned_actor_as_it_is(pendulum_demos: Demonstrations) -> None:
    """So the return before any step of ``teach`` can be measured without its critic phase."""
    clone = CloneSettings(max_steps=20, patience_steps=4)
    actors = [
        pretrain(pendulum_demos, PretrainSettings(clone=clone, critic=critic), get_preset(None, "ppo"), seed=0)
        .actor.state_dict()
        for critic in (CriticPretrainSettings(epochs=0), CriticPretrainSettings(epochs=2, steps_per_epoch=64, iterations=3))
    ]
    assert all(torch.equal(actors[0][k], actors[1][k]) for k in actors[0])


def test_the_holdout_std_is_the_held_out_error_between_the_floor_and_the_presets() -> None:
    rms = np.array([0.001, 0.3, 0.9, 0.2])
    preset = np.array([0.6, 0.6, 0.6, 0.01])
    floor = np.array([0.05, 0.05, 0.05, 0.05])
    np.testing.assert_array_equal(EXPLORATION_STDS["holdout"](rms, preset, floor), [0.05, 0.3, 0.6, 0.05])
    np.testing.assert_array_equal(EXPLORATION_STDS["holdout"](rms, preset, 2 * floor), [0.1, 0.3, 0.6, 0.1])
    np.testing.assert_array_equal(EXPLORATION_STDS["preset"](rms, preset, floor), preset)


def test_holdout_exploration_std_sets_the_policys_std_to_its_held_out_error(pendulum_demos: Demonstrations) -> None:
    settings = CloneSettings(max_steps=60, min_steps=0, exploration_std="holdout", exploration_std_floor=0.05)
    policy, report = clone_policy(_make(pendulum_demos), pendulum_demos, settings, epochs=None, seed=0)
    fit = holdout_fit(_make(pendulum_demos), pendulum_demos, settings, seed=0)
    assert report.epochs == fit.epochs and report.holdout_episodes == fit.held
    # Pendulum's one action dimension, in [-2, 2]: the std is the held-out RMS error, floored at 0.05 x 2.
    held = [pendulum_demos.episodes[i] for i in fit.held]
    assert len(held) == 1
    refit = _make(pendulum_demos)()
    from dgac.pretraining.clone import _frames, _Regression

    regression = _Regression(refit, pendulum_demos, settings, seed=0)
    rng = np.random.default_rng(0)
    rng.choice(pendulum_demos.num_episodes, 1, replace=False)  # the draw of the held-out episode
    fitted = [i for i in range(pendulum_demos.num_episodes) if i not in fit.held]
    train_obs, train_act = _frames(pendulum_demos, fitted)
    for _ in range(fit.epochs):
        regression.epoch(train_obs, train_act, rng)
    obs = torch.as_tensor(np.array(held[0].observations[:-1]), dtype=torch.float32)
    with torch.no_grad():
        error = mean_action(refit, obs) - torch.as_tensor(np.array(held[0].actions), dtype=torch.float32)
    rms = float(error.double().pow(2).mean().sqrt())
    assert report.holdout_rms == pytest.approx([rms], rel=1e-6)
    expected = min(max(rms, 0.05 * 2.0), float(np.exp(get_preset(None, "ppo").log_std_init)))
    assert report.exploration_std == pytest.approx([expected], rel=1e-6)
    assert float(policy.log_std.detach().exp()) == pytest.approx(expected, rel=1e-6)


def test_given_epochs_with_holdout_std_fit_as_many_passes_held_out(pendulum_demos: Demonstrations) -> None:
    settings = CloneSettings(exploration_std="holdout", exploration_std_floor=0.3)
    policy, report = clone_policy(_make(pendulum_demos), pendulum_demos, settings, epochs=7, seed=0)
    # 400 fitted frames: 2 steps a pass; the final fit on 600: 3 steps a pass.
    assert report.epochs == 7 and not report.chosen
    assert report.choice_steps == 14 and len(report.holdout_losses) == 7 and report.steps == 21
    assert float(policy.log_std.detach().exp()) == pytest.approx(report.exploration_std[0], rel=1e-6)
    # Pendulum's half range is 2: the floor is 0.6, the std between it and the preset's 1.
    assert 0.6 <= report.exploration_std[0] <= 1.0
    assert report.exploration_std[0] == pytest.approx(min(max(report.holdout_rms[0], 0.6), 1.0), rel=1e-6)


def test_the_preset_std_leaves_the_log_std_bit_for_bit(pendulum_demos: Demonstrations) -> None:
    make = _make(pendulum_demos)
    before = make().log_std.detach().clone()
    settings = CloneSettings(max_steps=10, min_steps=0, exploration_std="preset")
    policy, report = clone_policy(make, pendulum_demos, settings, epochs=None, seed=0)
    assert torch.equal(policy.log_std, before) and report.exploration_std == []
    assert len(report.holdout_rms) == 1


def test_given_epochs_still_fit_held_out_episodes_for_the_default_exploration_std(pendulum_demos: Demonstrations) -> None:
    policy, report = clone_policy(_make(pendulum_demos), pendulum_demos, CloneSettings(), epochs=3, seed=0)
    fit = holdout_fit(_make(pendulum_demos), pendulum_demos, CloneSettings(), seed=0, passes=3)
    assert not report.chosen and report.epochs == 3 and report.holdout_rms == [float(fit.rms[0])]
    # Pendulum's actions lie in [-2, 2]: the default floor is 0.1 of the half-range 2.
    assert report.exploration_std == [min(max(float(fit.rms[0]), 0.2), float(np.exp(get_preset(None, "ppo").log_std_init)))]


@pytest.mark.parametrize(
    ("settings", "epochs", "message"),
    [
        (CloneSettings(), None, "to choose the actor's epochs and to set the exploration std, but the demonstrations "
         "have 1; record at least 2 episodes, or give --actor-epochs N and --clone-exploration-std preset"),
        (CloneSettings(), 2, "to set the exploration std, but the demonstrations have 1; record at least 2 episodes, "
         "or give --clone-exploration-std preset"),
        (CloneSettings(exploration_std="preset"), None, "to choose the actor's epochs, but the demonstrations have 1; "
         "record at least 2 episodes, or give --actor-epochs N"),
    ],
)
def test_one_episode_names_every_setting_that_avoids_holding_one_out(
    pendulum_demos: Demonstrations, settings: CloneSettings, epochs: int | None, message: str
) -> None:
    one = replace(pendulum_demos, episodes=pendulum_demos.episodes[:1])
    with pytest.raises(DgacError, match="^pre-training holds out a demonstration episode " + re.escape(message) + "$"):
        clone_policy(_make(one), one, settings, epochs=epochs, seed=0)
    _, report = clone_policy(_make(one), one, CloneSettings(exploration_std="preset"), epochs=2, seed=0)
    assert report.choice_steps == 0 and report.exploration_std == []


def test_an_unknown_exploration_std_is_refused_by_name() -> None:
    with pytest.raises(DgacError, match="clone.exploration_std must be one of preset, holdout, got 'wide'"):
        CloneSettings(exploration_std="wide")
    with pytest.raises(DgacError, match="clone.exploration_std_floor must be positive, got 0"):
        CloneSettings(exploration_std_floor=0)


def test_sacs_log_std_layer_gives_every_state_the_held_out_std_before_its_tanh(pendulum_demos: Demonstrations) -> None:
    settings = PretrainSettings(
        clone=CloneSettings(max_steps=10, min_steps=0, exploration_std="holdout", exploration_std_floor=0.3),
        critic=CriticPretrainSettings(epochs=1, steps_per_epoch=64, iterations=2),
    )
    nets = pretrain(pendulum_demos, settings, get_preset(None, "sac"), seed=0)
    report = nets.clone_report
    assert report is not None and len(report.holdout_rms) == 1
    # Pendulum's half range is 2: the std (in the env's units) between 0.3 x 2 and 2, the layer's 1 / 2 of it.
    expected = min(max(report.holdout_rms[0], 0.6), 2.0)
    assert report.exploration_std == pytest.approx([expected], rel=1e-6)
    actor = nets.actor.actor
    assert torch.count_nonzero(actor.log_std.weight) == 0
    assert float(actor.log_std.bias) == pytest.approx(float(np.log(expected / 2.0)), rel=1e-6)
    obs = torch.as_tensor(np.random.default_rng(0).uniform(-1, 1, (5, 3)), dtype=torch.float32)
    _, log_std, _ = actor.get_action_dist_params(obs)
    assert torch.allclose(log_std, torch.full_like(log_std, float(np.log(expected / 2.0))))
    # ``preset`` leaves the layer as initialised (its weights not zeroed).
    kept = pretrain(pendulum_demos, replace(settings, clone=replace(settings.clone, exploration_std="preset")),
                    get_preset(None, "sac"), seed=0)
    assert kept.clone_report is not None and kept.clone_report.exploration_std == []
    assert torch.count_nonzero(kept.actor.actor.log_std.weight) > 0


def test_td3_explores_with_its_presets_noise_so_the_rule_sets_nothing(pendulum_demos: Demonstrations) -> None:
    settings = PretrainSettings(
        clone=CloneSettings(max_steps=10, min_steps=0, exploration_std="holdout"),
        critic=CriticPretrainSettings(epochs=1, steps_per_epoch=64, iterations=2),
    )
    nets = pretrain(pendulum_demos, settings, get_preset(None, "td3"), seed=0)
    assert nets.clone_report is not None and nets.clone_report.exploration_std == []
    # With the epochs given, the default rule has nothing to set, so no episode is held out at all.
    given = replace(settings, actor=ActorPretrainSettings(epochs=2), clone=CloneSettings())
    nets = pretrain(pendulum_demos, given, get_preset(None, "td3"), seed=0)
    assert nets.clone_report is not None and nets.clone_report.choice_steps == 0
    assert nets.clone_report.holdout_episodes == [] and nets.clone_report.exploration_std == []


def _member_maker(demos: Demonstrations, *, bounded: bool = True):  # noqa: ANN202
    from dgac.algorithms.ensembles import bounded_member_net_arch, ensemble_net_arch
    from dgac.pretraining import policy_kwargs_for

    hp = get_preset(None, "ppo")
    kwargs = policy_kwargs_for(demos, hp, normalize_observations=True)
    joined = {**kwargs, "net_arch": ensemble_net_arch(kwargs["net_arch"], 3, 1)}
    member = {**kwargs, "net_arch": bounded_member_net_arch(kwargs["net_arch"], 1)} if bounded else kwargs
    return (lambda at: build_policy(demos, hp, member, seed=at)), (lambda: build_policy(demos, hp, joined, seed=0))


def test_an_ensemble_is_its_bounded_members_at_their_seeds_joined(pendulum_demos: Demonstrations) -> None:
    from dgac.pretraining.clone import hold_on_bounds

    settings = CloneSettings(max_steps=12, min_steps=0, members=3, join="bounded")
    make_member, make_joined = _member_maker(pendulum_demos)
    joined, report = clone_ensemble(make_member, make_joined, pendulum_demos, settings, epochs=None, seed=4)
    assert [member_seed(4, m) for m in range(3)] == [4, 2004, 3004]
    alone = [clone_policy(
        lambda: hold_on_bounds(make_member(4), pendulum_demos), pendulum_demos, settings, epochs=None, seed=4
    )]
    # Member 0 chose the epochs (and the exploration std); the others are fitted for as many, without a held-out
    # fit of their own.
    for at in (2004, 3004):
        alone.append(clone_policy(
            lambda at=at: hold_on_bounds(make_member(at), pendulum_demos), pendulum_demos,
            replace(settings, exploration_std="preset"),
            epochs=alone[0][1].epochs, seed=at,
        ))
    obs = torch.as_tensor(pendulum_demos.all_observations(), dtype=torch.float32)
    far = 100 * torch.randn(256, 3, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        average = torch.stack([mean_action(policy, obs) for policy, _ in alone]).mean(dim=0)
        torch.testing.assert_close(mean_action(joined, obs), average, rtol=0, atol=1e-6)
        # Each member's head stayed on Pendulum's [-2, 2] while it was fitted, so no mean leaves the bounds.
        for policy, _ in alone:
            assert torch.equal(policy.action_net.weight, torch.tensor([[2.0]])) and policy.action_net.bias.item() == 0
        assert float(mean_action(joined, far).abs().max()) <= 2.0 + 1e-6
        act = torch.as_tensor(pendulum_demos.all_actions(), dtype=torch.float32)
        direct = float(torch.mean(((mean_action(joined, obs) - act) / 2.0) ** 2))
    assert all(p.requires_grad for p in joined.parameters())
    assert report.member_epochs == [alone[0][1].epochs] * 3 and report.epochs == alone[0][1].epochs
    assert report.chosen and [r.choice_steps for _, r in alone[1:]] == [0, 0]
    assert report.member_final_losses == [r.final_loss for _, r in alone]
    assert report.steps == sum(r.steps for _, r in alone) and report.choice_steps == sum(r.choice_steps for _, r in alone)
    assert report.final_loss == pytest.approx(direct, rel=1e-5)
    assert report.holdout_episodes == alone[0][1].holdout_episodes and report.train_losses == alone[0][1].train_losses


def test_one_member_is_the_single_clone_bit_for_bit(pendulum_demos: Demonstrations) -> None:
    settings = CloneSettings(max_steps=12, min_steps=0, members=1)
    make_member, make_joined = _member_maker(pendulum_demos, bounded=False)
    policy, report = clone_ensemble(make_member, make_joined, pendulum_demos, settings, epochs=None, seed=4)
    single, single_report = clone_policy(lambda: make_member(4), pendulum_demos, settings, epochs=None, seed=4)
    assert report == single_report and report.member_epochs == []
    assert all(torch.equal(policy.state_dict()[k], v) for k, v in single.state_dict().items())


def test_an_ensemble_pretrains_end_to_end_into_the_wider_network(pendulum_demos: Demonstrations) -> None:
    settings = PretrainSettings(
        clone=CloneSettings(max_steps=12, min_steps=0, members=2, join="bounded"),
        critic=CriticPretrainSettings(epochs=1, steps_per_epoch=64, iterations=2),
    )
    nets = pretrain(pendulum_demos, settings, get_preset(None, "ppo"), seed=0)
    assert nets.policy_kwargs["net_arch"] == {"pi": [128, 128, 2], "vf": [64, 64]}
    assert nets.actor.mlp_extractor.policy_net[0].weight.shape == (128, 3)
    assert nets.critic.mlp_extractor.value_net[0].weight.shape == (64, 3)
    assert nets.clone_report is not None and len(nets.clone_report.member_epochs) == 2


def test_members_are_validated_and_off_policy_targets_refused(pendulum_demos: Demonstrations) -> None:
    with pytest.raises(DgacError, match="clone.join must be one of bounded, clipped, got 'tanh'"):
        CloneSettings(join="tanh")
    for bad in (0, -1, 1.5):
        with pytest.raises(DgacError, match=f"clone.members must be a whole number, 1 or more, got {bad}"):
            CloneSettings(members=bad)  # type: ignore[arg-type]
    settings = PretrainSettings(clone=CloneSettings(members=2))
    with pytest.raises(DgacError, match=r"^clone.members 2 joins clones into one policy, and sac's actor is not a Gaussian"):
        pretrain(pendulum_demos, settings, get_preset(None, "sac"), seed=0)


def test_only_a_bounded_tanh_member_can_be_held_on_the_bounds(pendulum_demos: Demonstrations) -> None:
    from dgac.pretraining.clone import hold_on_bounds

    plain, _ = _member_maker(pendulum_demos, bounded=False)
    with pytest.raises(DgacError, match=r"^clone.members above 1 needs a tanh network"):
        hold_on_bounds(plain(0), pendulum_demos)
    unbounded = Demonstrations(
        episodes=pendulum_demos.episodes,
        observation_space=pendulum_demos.observation_space,
        action_space=gym.spaces.Box(-np.inf, np.inf, (1,), np.float32),
        env_id="Pendulum-v1",
    )
    bounded, _ = _member_maker(pendulum_demos)
    with pytest.raises(DgacError, match=r"^clone.members above 1 keeps each member's actions within the action bounds"):
        hold_on_bounds(bounded(0), unbounded)
    with pytest.raises(DgacError, match=r"^clone.members above 1 keeps each member's actions within the action bounds"):
        JOINS["clipped"].prepare(plain(0), unbounded)


def test_clipped_members_are_plain_clones_at_their_seeds_each_clipped_then_averaged(pendulum_demos: Demonstrations) -> None:
    from dgac.algorithms.policies import ClippedMembersActorCriticPolicy
    from dgac.pretraining import policy_kwargs_for

    # A large learning rate, so that 12 steps leave the members far from one another and past the bounds.
    settings = CloneSettings(max_steps=12, min_steps=0, members=3, join="clipped", learning_rate=0.3)
    hp = get_preset(None, "ppo")
    kwargs = policy_kwargs_for(pendulum_demos, hp, normalize_observations=True)
    joined_kwargs = JOINS["clipped"].joined_policy_kwargs(kwargs, 3, 1)
    assert joined_kwargs == {**kwargs, "net_arch": {"pi": [192, 192], "vf": [64, 64]}, "clipped_members": 3}
    assert JOINS["clipped"].member_net_arch(kwargs["net_arch"], 1) == kwargs["net_arch"]
    make_member = lambda at: build_policy(pendulum_demos, hp, kwargs, seed=at)  # noqa: E731
    joined, report = clone_ensemble(
        make_member, lambda: build_policy(pendulum_demos, hp, joined_kwargs, seed=0), pendulum_demos, settings,
        epochs=None, seed=4,
    )
    assert isinstance(joined, ClippedMembersActorCriticPolicy)
    alone = [clone_policy(lambda: make_member(4), pendulum_demos, settings, epochs=None, seed=4)]
    for at in (2004, 3004):
        alone.append(clone_policy(lambda at=at: make_member(at), pendulum_demos, settings, epochs=alone[0][1].epochs, seed=at))
    obs = torch.as_tensor(pendulum_demos.all_observations(), dtype=torch.float32)
    far = 100 * torch.randn(256, 3, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        for states in (obs, far):
            members = torch.stack([mean_action(policy, states) for policy, _ in alone])
            torch.testing.assert_close(mean_action(joined, states), members.clamp(-2, 2).mean(dim=0), rtol=0, atol=1e-6)
        assert float(members.abs().max()) > 2.0  # far off the demonstrations, members leave the bounds
    assert report.member_epochs == [alone[0][1].epochs] * 3
    assert report.member_final_losses == [r.final_loss for _, r in alone]
