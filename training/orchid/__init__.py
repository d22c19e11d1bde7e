"""ORCHID (thesis ch. 5): co-optimise design and policy with gradients through the simulator.

The package's facade (``from warp_spacebot.training.orchid import ...``); the pieces live in
its modules, each usable on its own, in rsl_rl's split of algorithm, runner, config and report
(``docs/ARCHITECTURE.md``):

* :mod:`~warp_spacebot.training.orchid.config`: :class:`DesignUpdateConfig` (the design
  update's options), :class:`OrchidConfig` (one run), :func:`orchid_config` (presets
  ``quick`` and ``thesis``, :data:`PRESETS`) and the option tables.
* :mod:`~warp_spacebot.training.orchid.env`: :class:`DesignVecEnv`, the rsl_rl adapter that
  draws every env's design from the design distribution at every reset (one design per env
  per episode) and adds the observation groups the design update reads.
* :mod:`~warp_spacebot.training.orchid.algorithm`: :class:`OrchidPPO`, rsl_rl's PPO plus the
  design update of algorithm 1 (J_v and J_vd, eqs. 5.11, 5.12), selected through
  ``class_name``.
* :mod:`~warp_spacebot.training.orchid.runner`: :func:`rsl_rl_cfg`,
  :func:`make_orchid_runner` and :func:`train_orchid` (config, logs, checkpoints, resume,
  evaluation, report).
* :mod:`~warp_spacebot.training.orchid.report`: the design trajectory figure and
  ``report.md``.
* :mod:`~warp_spacebot.training.orchid.design_space` (the design distribution),
  :mod:`~warp_spacebot.training.orchid.pid_policy` (algorithm 2's PID actor),
  :mod:`~warp_spacebot.training.orchid.baselines` (sec. 5.2.2's design searches) and the
  hard-gated space-robot mission, :mod:`~warp_spacebot.training.orchid.mission` (with
  :mod:`~warp_spacebot.training.orchid.mission_config` and
  :mod:`~warp_spacebot.training.orchid.mission_report`).

``spacebot orchid`` and ``spacebot baselines`` are :mod:`warp_spacebot.cli.orchid`.
"""

from __future__ import annotations

from warp_spacebot.training.orchid.algorithm import (
    DUAL_CLIP,
    OrchidPPO,
    design_step_update,
    gradient_norms,
    make_design_optimizer,
)
from warp_spacebot.training.orchid.config import (
    CONTROLLERS,
    DESIGN_OPTIMIZERS,
    DIRECT_SAMPLES,
    EPISODE,
    LEGACY_DESIGN_UPDATE,
    PRESETS,
    VALUE_PATHS,
    DesignUpdateConfig,
    OrchidConfig,
    critic_groups,
    design_update_as_stored,
    orchid_config,
)
from warp_spacebot.training.orchid.env import DesignVecEnv, differentiable_observation
from warp_spacebot.training.orchid.report import (
    critic_label,
    design_step_label,
    plot_design_trajectory,
)
from warp_spacebot.training.orchid.runner import (
    OrchidResult,
    make_orchid_runner,
    rsl_rl_cfg,
    run_config,
    train_orchid,
)

__all__ = [
    "DesignVecEnv",
    "OrchidPPO",
    "OrchidConfig",
    "DesignUpdateConfig",
    "OrchidResult",
    "orchid_config",
    "make_orchid_runner",
    "train_orchid",
    "differentiable_observation",
    "plot_design_trajectory",
    "rsl_rl_cfg",
    "run_config",
    "critic_groups",
    "critic_label",
    "design_step_label",
    "gradient_norms",
    "PRESETS",
    "EPISODE",
    "CONTROLLERS",
    "DIRECT_SAMPLES",
    "DESIGN_OPTIMIZERS",
    "DUAL_CLIP",
    "VALUE_PATHS",
    "LEGACY_DESIGN_UPDATE",
    "design_update_as_stored",
    "make_design_optimizer",
    "design_step_update",
]
