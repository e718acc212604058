"""The report's figures: PNGs written by matplotlib's Agg backend without a timestamp or software tag."""

from __future__ import annotations

import math
from pathlib import Path

from dgac import _io
from dgac.experiments.bench.grid import METHODS
from dgac.experiments.report.load import Run
from dgac.experiments.report.statistics import mean_curve
from dgac.experiments.report.tables import METHOD_LABELS, Grid


def plot_curves(grid: Grid, path: Path) -> bool:
    """Figures 3-4: a learning curve per task, every method, mean and ±1 std band over seeds."""
    envs = [e for e in grid.envs if any(r.env_id == e and r.algo == "ppo" for r in grid.runs)]
    if not envs:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"scratch": "tab:gray", "bc": "tab:orange", "dgac": "tab:blue", "paper": "tab:green"}
    ncols = min(3, len(envs))
    nrows = math.ceil(len(envs) / ncols)
    with matplotlib.rc_context({"svg.hashsalt": "dgac", "font.size": 9}):
        fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.2 * nrows), squeeze=False)
        for ax, env_id in zip(axes.flat, envs, strict=False):
            for method in METHODS:
                runs = grid.group(env_id, method)
                if not runs:
                    continue
                steps, mean, std = mean_curve(runs)
                label = f"{METHOD_LABELS[method]} (n={len(runs)})"
                ax.plot(steps, mean, color=colors[method], label=label, linewidth=1.5)
                if len(runs) > 1:
                    ax.fill_between(steps, mean - std, mean + std, color=colors[method], alpha=0.2, linewidth=0)
            ax.set_title(env_id)
            ax.set_xlabel("env steps")
            ax.set_ylabel("evaluation return")
            ax.grid(alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        for ax in list(axes.flat)[len(envs) :]:
            ax.axis("off")
        fig.tight_layout()
        with _io.atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, format="png", dpi=100, metadata={"Software": None})
        plt.close(fig)
    return True


ROBOT_ANIMATION = "docs/robot.gif"
"""The rendered reaching episode the Robot section shows (made by ``dgac robot render``)."""


def plot_robot(runs: list[Run], path: Path) -> None:
    """Fig. 6: the robot's learning curves per task, mean and ±1 std band over seeds, teacher's return dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = sorted({r.env_id for r in runs})
    colors = {"scratch": "tab:gray", "bc": "tab:orange", "dgac": "tab:blue", "paper": "tab:green"}
    with matplotlib.rc_context({"svg.hashsalt": "dgac", "font.size": 9}):
        fig, axes = plt.subplots(1, len(envs), figsize=(5 * len(envs), 3.4), squeeze=False)
        for ax, env_id in zip(axes.flat, envs, strict=True):
            for method in METHODS:
                group = [r for r in runs if r.env_id == env_id and r.method == method]
                if not group:
                    continue
                steps, mean, std = mean_curve(group)
                ax.plot(steps, mean, color=colors[method], label=f"{METHOD_LABELS[method]} (n={len(group)})")
                if len(group) > 1:
                    ax.fill_between(steps, mean - std, mean + std, color=colors[method], alpha=0.2, linewidth=0)
            teacher = [r.expert_return for r in runs if r.env_id == env_id and r.expert_return is not None]
            if teacher:
                ax.axhline(teacher[0], color="black", linestyle="--", linewidth=1, label="teacher's demonstrations")
            ax.set_title(env_id)
            ax.set_xlabel("env steps")
            ax.set_ylabel("evaluation return (minus distance, summed)")
            ax.grid(alpha=0.3)
            ax.legend(loc="lower right", fontsize=8)
        fig.tight_layout()
        with _io.atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, format="png", dpi=100, metadata={"Software": None})
        plt.close(fig)
