"""Controllers: free-floating joint tracking, the sub-mission oracles and their route planner.

* :mod:`~warp_spacebot.control.tracking`: joint-trajectory tracking with a free-floating base
  (computed torque with zero base wrench; the demo and the coupling tests).
* :mod:`~warp_spacebot.control.oracle`: :class:`Oracle`, the reference controller of every
  space-robot sub-mission, :class:`ArmOracle` for the arm tasks, and
  :func:`reference_controller`, the task's one.
* :mod:`~warp_spacebot.control.planner`: :func:`plan_route`, routes around the telescope.
* :mod:`~warp_spacebot.control.mission_runner`: whole missions, one sub-mission after another.

This facade re-exports the public names; modules of the package import their siblings.
"""

from warp_spacebot.control.oracle import (
    ArmOracle,
    ArmOracleGains,
    Oracle,
    OracleGains,
    reference_controller,
)
from warp_spacebot.control.planner import plan_route
from warp_spacebot.control.tracking import free_floating_joint_torques, track_joint_trajectory

__all__ = [
    "free_floating_joint_torques",
    "track_joint_trajectory",
    "Oracle",
    "OracleGains",
    "ArmOracle",
    "ArmOracleGains",
    "reference_controller",
    "plan_route",
]
