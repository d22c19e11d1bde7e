"""ORCHID's report pieces: the design trajectory figure, ``report.md`` and the labels of the
critic and the design step (shared with the hard-gated mission's report)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from warp_spacebot.io import atomic_path
from warp_spacebot.training.orchid.config import DesignUpdateConfig

__all__ = ["critic_label", "design_step_label", "plot_design_trajectory", "report_markdown"]


def plot_design_trajectory(
    history: Sequence[Mapping[str, Any]],
    names: Sequence[str],
    path: str | os.PathLike,
    title: str = "",
) -> None:
    """Figure of the design mean +- std per iteration, one panel per entry (PNG, atomic)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mean = np.array([h["mean"] for h in history]).reshape(len(history), len(names))
    std = np.array([h["std"] for h in history]).reshape(len(history), len(names))
    it = np.arange(len(history))
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3), squeeze=False)
    for j, (ax, name) in enumerate(zip(axes[0], names)):
        ax.plot(it, mean[:, j], color="C0")
        ax.fill_between(it, mean[:, j] - std[:, j], mean[:, j] + std[:, j], alpha=0.3, color="C0")
        ax.set_xlabel("iteration")
        ax.set_ylabel(name)
    fig.suptitle(title or "ORCHID design trajectory (mean +- std)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def report_markdown(report: Mapping[str, Any]) -> str:
    """``report.md`` of a :func:`~warp_spacebot.training.orchid.runner.train_orchid` report."""
    rows = "\n".join(
        f"| {n} | {report['initial_design'][n]:.4g} | {report['design'][n]:.4g} | "
        f"{report['design_std'][n]:.4g} |"
        for n in report["design"]
    )
    m = report["metrics"]
    return (
        f"# ORCHID on {report['task']}\n\n"
        f"Critic: {report['critic']}; design step: {report['design_step']}; J_vd: "
        f"{report['direct_samples']}.\n\n"
        f"Preset `{report['preset']}`, horizon k = {report['horizon']}, seed {report['seed']}: "
        f"{report['iterations']} iterations, {report['env_steps']} env steps, "
        f"{report['seconds']:.1f} s ({report['env_steps_per_s']:.0f} env steps/s).\n\n"
        f"| entry | initial | final mean | final std |\n|---|---|---|---|\n{rows}\n\n"
        f"Evaluation with the final design: mean return {m['mean_return']:.2f}, mean length "
        f"{m['mean_length']:.1f}.\n"
    )


def critic_label(cfg: DesignUpdateConfig) -> str:
    """``"state only (thesis)"`` or ``"state + design input (option)"``."""
    if cfg.critic_design_input:
        return "state + design input (the design-input critic, an option)"
    return "state only (thesis sec. 5.1.2)"


def design_step_label(cfg: DesignUpdateConfig) -> str:
    """The design step rule in words."""
    if cfg.design_optimizer == "adam":
        return f"Adam, lr {cfg.design_lr:g}"
    cap = "no cap" if cfg.design_max_step is None else f"step norm <= {cfg.design_max_step:g}"
    return f"gradient ascent, lr {cfg.design_lr:g}, {cap}"
