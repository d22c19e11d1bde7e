"""Moved to :mod:`warp_spacebot.tadah.tracking`; this old path re-exports it."""

from warp_spacebot.tadah.tracking import BASE_MODES, PIDConfig, TrackResult, pid_gains, track

__all__ = ["BASE_MODES", "PIDConfig", "TrackResult", "pid_gains", "track"]
