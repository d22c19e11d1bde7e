"""Scales of the space robot's two rewards (the env docstring, "Reward"): the thesis reward of
sec. 3.2.4 (:class:`RewardScales`) and our progress reward (:class:`ProgressRewardScales`).

Each packs itself in the order of the reward kernels' terms
(:data:`warp_spacebot.kernels.space_robot.REWARD_TERMS` / ``PROGRESS_TERMS``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from warp_spacebot.kernels import space_robot as K

__all__ = ["RewardScales", "ProgressRewardScales"]


@dataclass(frozen=True)
class RewardScales:
    """Scales of the thesis reward terms of sec. 3.2.4 (the thesis values are the defaults)."""

    distance: float = 1.0
    """Per step, times the distance [m] to the target (negative reward)."""
    completion: float = 1000.0
    """On completing the requirement."""
    actuator_limit: float = 30.0
    """Penalty for exceeding the arm's actuator limits."""
    collision: float = 30.0
    """Penalty for a collision."""
    time_limit: float = 30.0
    """Penalty for reaching the time limit."""
    final_base_velocity: float = 1.0
    """At the final step, times the base speed [m/s] (negative reward)."""

    def as_array(self) -> np.ndarray:
        """The scales in :data:`warp_spacebot.kernels.space_robot.REWARD_TERMS` order, padded
        to the kernel's term count."""
        out = np.zeros(K.NUM_TERMS, dtype=np.float32)
        out[: len(K.REWARD_TERMS)] = [getattr(self, n) for n in K.REWARD_TERMS]
        return out


@dataclass(frozen=True)
class ProgressRewardScales:
    """Scales of the default (progress) reward (module docstring; ours).

    The failure penalties exceed any sum of per-step costs an episode can collect (effort
    at most ``effort`` per step, so 10 over 1000 steps), and the potential terms telescope,
    so no way of ending an episode early beats staying.
    """

    position: float = 10.0
    """Per metre of the shaped distance ``psi(d) = d + d0 ln(1 + d / d0)`` gained [1/m]."""
    orientation: float = 2.0
    """Per radian of axis error gained [1/rad] (sub-missions whose requirement has an axis;
    the registry's fine manipulation uses 10: :data:`~.defaults.SUB_MISSION_DEFAULTS`)."""
    slow_down: float = 10.0
    """Per m/s of near-target speed ``|v| exp(-d / slow_scale)`` given up [s/m] (the same
    sub-missions: they must also arrive slowly)."""
    completion: float = 100.0
    """On completing the requirement."""
    latch: float = 50.0
    """When a grasp's end effector connects to the payload (phase 0 -> 1)."""
    collision: float = 50.0
    """Penalty for a collision (the episode ends)."""
    actuator_limit: float = 1.0
    """Penalty per step with a joint past its hard stop (``limit_margin`` past a limit)."""
    effort: float = 0.01
    """Per step, times the mean squared command [-] (negative reward)."""
    log_scale: float = 0.02
    """``d0`` of the shaped distance [m]: the potential steepens within about d0."""
    slow_scale: float = 0.2
    """``d_v`` of the speed potential [m]: it counts within about d_v of the target."""

    def as_array(self) -> np.ndarray:
        """The scales in :data:`~warp_spacebot.kernels.space_robot.PROGRESS_TERMS` order."""
        return np.array(
            [
                self.position,
                self.orientation,
                self.slow_down,
                self.completion,
                self.latch,
                self.collision,
                self.actuator_limit,
                self.effort,
            ],
            dtype=np.float32,
        )
