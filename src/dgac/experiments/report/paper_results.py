"""The paper's own numbers (section 4), transcribed from its text for the report.

The paper ran the ``-v2`` MuJoCo tasks (10 seeds, section 4.1; 5 seeds in Table 4)
with PPO for 40M steps (Fig. 4's caption: "first 0.4M time steps out of total
40M"); we run ``-v5`` for a 400,000-step budget, so the report shows these beside
ours as context, not as a target to match digit for digit. ``Ours`` in the paper
is our ``dgac``; the paper has no behaviour-cloning baseline.
"""

from __future__ import annotations

PAPER_ENVS: dict[str, str] = {
    "Ant-v5": "Ant-v2",
    "HalfCheetah-v5": "HalfCheetah-v2",
    "Hopper-v5": "Hopper-v2",
    "Humanoid-v5": "Humanoid-v2",
    "Swimmer-v5": "Swimmer-v2",
    "Walker2d-v5": "Walker2d-v2",
}
"""Our task ids and the paper's counterparts (section 4.1, Fig. 2)."""

TABLE1_STEP_RATIO: dict[str, dict[float, float]] = {
    "Ant-v2": {0.8: 0.71, 0.5: 0.77, 0.3: 0.78},
    "HalfCheetah-v2": {0.8: 0.54, 0.5: 0.69, 0.3: 0.70},
    "Hopper-v2": {0.8: 5.27, 0.5: 1.50, 0.3: 0.13},
    "Humanoid-v2": {0.8: 0.95, 0.5: 0.92, 0.3: 0.87},
    "Swimmer-v2": {0.8: 0.70, 0.5: 0.74, 0.3: 0.14},
    "Walker2d-v2": {0.8: 0.79, 0.5: 0.87, 0.3: 0.81},
}
"""Table 1: time steps for the paper's method to reach x % of the maximum return PPO gets, over PPO's."""

TABLE2_INITIAL: dict[str, dict[str, tuple[float, float]]] = {
    "Ant-v2": {"ppo": (-112.0, 14.0), "dgac": (35.1, 20.4)},
    "HalfCheetah-v2": {"ppo": (-346.0, 53.3), "dgac": (-215.0, 80.9)},
    "Hopper-v2": {"ppo": (14.1, 5.48), "dgac": (243.0, 95.1)},
    "Humanoid-v2": {"ppo": (106.0, 8.03), "dgac": (109.0, 7.12)},
    "Swimmer-v2": {"ppo": (-2.14, 17.4), "dgac": (25.0, 1.72)},
    "Walker2d-v2": {"ppo": (1.59, 2.50), "dgac": (7.92, 7.41)},
}
"""Table 2: initial rewards per episode, mean +- std (PPO and "Ours")."""

TABLE3_FINAL: dict[str, dict[str, tuple[float, float]]] = {
    "Ant-v2": {"ppo": (5682.0, 356.0), "dgac": (5891.0, 130.0)},
    "HalfCheetah-v2": {"ppo": (4648.0, 1749.0), "dgac": (7027.0, 611.0)},
    "Hopper-v2": {"ppo": (2785.0, 708.0), "dgac": (2362.0, 604.0)},
    "Humanoid-v2": {"ppo": (5193.0, 463.0), "dgac": (4985.0, 806.0)},
    "Swimmer-v2": {"ppo": (132.0, 1.3), "dgac": (132.0, 0.7)},
    "Walker2d-v2": {"ppo": (5203.0, 1143.0), "dgac": (6296.0, 1136.0)},
}
"""Table 3: final rewards per episode, mean +- std (after the paper's full training)."""

TABLE4_ANT_EPOCHS: dict[int, dict[str, tuple[float, float]]] = {
    20: {"early": (35.1, 20.4), "final": (5891.0, 130.0)},
    50: {"early": (319.0, 102.0), "final": (5916.0, 157.0)},
    100: {"early": (463.0, 122.0), "final": (3835.0, 89.0)},
    200: {"early": (581.0, 73.0), "final": (3004.0, 212.0)},
    500: {"early": (623.0, 77.0), "final": (1879.0, 47.0)},
}
"""Table 4 (section 4.2): Ant-v2, pre-training epochs vs early and final reward, 5 seeds.

Its 20-epoch early reward equals Table 2's initial return of "Ours" on Ant, so we
read "early" as the return before any target-environment step.
"""

TABLE1_LEVELS: tuple[float, ...] = (0.8, 0.5, 0.3)
"""The fractions of PPO's maximum in Table 1's rows."""
