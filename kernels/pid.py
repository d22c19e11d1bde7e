"""Moved to :mod:`warp_spacebot.kernels.pid_tracking`; this old path re-exports it."""

from warp_spacebot.kernels.pid_tracking import attitude_error, coordinate_error, pid_kernel

__all__ = ["pid_kernel", "attitude_error", "coordinate_error"]
