"""How closely a policy imitates the demonstrations: one measure for the library and the benchmarks."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.policies import BasePolicy

from dgac.data import Demonstrations
from dgac.pretraining.bc import space_action_scale


def action_mse(policy: BasePolicy, demos: Demonstrations, *, scaled: bool = False) -> float:
    """Mean squared error between the actions ``policy`` plays and the expert's, over every demonstration frame.

    The policy's actions are those deterministic evaluation plays, SB3's
    ``predict(observations, deterministic=True)`` on every demonstration state:
    a Gaussian policy's mean clipped to the action bounds, SAC's or TD3's
    squashed action mapped onto them. The mean is over frames and action
    dimensions, in float64. The policy's training mode is left as it was.

    Args:
        policy: An SB3 policy (``model.policy``) on the demonstrations' spaces.
        demos: The demonstrations.
        scaled: Measure in ``[-1, 1]`` units: each bounded dimension's difference
            times ``2 / (high - low)``, as E_pi's kernel and behaviour cloning
            compare actions, so that every joint counts alike whatever its range
            (unbounded dimensions stay in the env's units). False: the env's units.
    """
    training = policy.training
    try:
        actions, _ = policy.predict(demos.all_observations(), deterministic=True)
    finally:
        policy.set_training_mode(training)
    error = np.asarray(actions, dtype=np.float64) - demos.all_actions()
    if scaled:
        error = error * space_action_scale(demos.action_space)
    return float(np.mean(error**2))
