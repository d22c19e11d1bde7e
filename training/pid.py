"""Moved to :mod:`warp_spacebot.training.pid_policy`; this old path re-exports it."""

from warp_spacebot.training.pid_policy import (
    PID_SPECS,
    IntegratingPolicy,
    PIDController,
    PIDSpec,
    evaluate_controller,
    integrate_error,
    pid_spec_for,
)

__all__ = [
    "PIDSpec",
    "PID_SPECS",
    "PIDController",
    "pid_spec_for",
    "integrate_error",
    "IntegratingPolicy",
    "evaluate_controller",
]
