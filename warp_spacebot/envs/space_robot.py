"""The batched space-robot environment of the assembly sub-missions (thesis sec. 3.2.4, 5.2.1).

:class:`SpaceRobotEnv` is a :class:`~warp_spacebot.envs.base.BatchedEnv`: ``num_envs`` robots
of one joint count, each with its own design row, all running one sub-mission (task +
payload + requirement, table 3.1) of one mission (:mod:`warp_spacebot.missions`). The world
frame is the telescope frame of :mod:`warp_spacebot.telescope`. The sub-mission geometry,
the start distribution, the feasibility bound and the sized actuators live in
:mod:`warp_spacebot.envs.space_robot_task`.

Two settings (``SpaceRobotConfig()`` and ``SpaceRobotConfig.thesis()``):

* **defaults** (the registry's ``space-robot/<mission>/<sub-mission>``): physically feasible
  and learnable. Sized actuators (per-joint torques from each joint's load, the form
  factor's thrusters and table 4.4 wheel, a joint servo that holds the rate and position
  limits), joint position targets, a 10 Hz policy over RK4 substeps of 0.01 s, episodes of
  3 times the feasibility bound, shell starts around the target on its collision-free
  approach side, the relative observation and the progress reward (below).
* **thesis** (sec. 3.2.4): 200 steps of 0.01 s, joint torques with one 30 N m limit and no
  servo (exceeding a limit ends the episode), the mission's own start, the 2N + 10
  observation and the thesis reward. Kept to reproduce the thesis; its relocations cannot
  be reached in 2 s (the feasibility check is off there).

**State** ``(N, nq + nv)``: ``[q, u]`` of the dynamics core (:mod:`warp_spacebot.sim`): base
position [m], base quaternion (x, y, z, w), joint angles [rad]; base COM velocity in world
[m/s], base angular velocity in the base frame [rad/s], joint rates [rad/s]. The grasp state
(payload attached or not) is part of the env (:attr:`SpaceRobotEnv.attached`), not of ``s``.

**Design** ``(N, 8 + Nm)``: :class:`~warp_spacebot.sim.DesignLayout`
``[dx, dy, dz [m], m_sc [kg], l_1..l_Nm [m], m_payload [kg], px, py, pz [m]]``. The payload
columns belong to the env: it writes the sub-mission's payload there while the payload is
attached and zeros otherwise, so attaching a payload changes the dynamics.

**Observation** ``"policy"``/``"critic"``, float32. ``observation="relative"`` (default,
27 + 3 Nm + 2 entries; "moving element" is the end-effector face, or the payload's
connecting iSSI once the payload is carried; "target" the current requirement's point and
interface; ``R`` the base rotation):

====================  =========================================================================
``0:3``               target minus moving element, base frame [m]
``3:6``               the same divided by ``max(|.|, 0.1 m)`` (unit far away, fine near) [-]
``6:9``               goal axis of the moving element (minus the target interface's axis),
                      base frame [-]
``9:12``              the moving element's axis, base frame [-]
``12:18``             base attitude: the first two columns of ``R`` (world) [-]
``18:21``             base COM velocity, base frame [m/s]
``21:24``             base angular velocity, base frame [rad/s]
``24:27``             moving element velocity, base frame [m/s]
``27:27+Nm``          sin(theta_j)
``27+Nm:27+2Nm``      cos(theta_j)
``27+2Nm:27+3Nm``     joint rates [rad/s]
``27+3Nm``            payload attached (0/1)
``28+3Nm``            grasp phase (0 before the latch, 1 after)
====================  =========================================================================

Every entry is a smooth function of the state (no Euler angles, no angle wrap), so a small
attitude change is a small observation change everywhere, pole and +-pi included.
``observation="thesis"`` is the thesis's 2N + 10 layout (N = 6 + Nm):

====================  =========================================================================
``0:3``               base position x, y, z in world [m]
``3:6``               base attitude, Euler angles (alpha, beta, gamma), Z-Y-X [rad]
``6:N``               joint angles theta_1..theta_Nm [rad]
``N:N+3``             base COM velocity in world [m/s]
``N+3:N+6``           base angular velocity in the base frame [rad/s]
``N+6:2N``            joint rates [rad/s]
``2N:2N+3``           payload box centre in world [m]
``2N+3:2N+6``         payload frame Euler angles (Z-Y-X) [rad]
``2N+6:2N+9``         payload size (the dynamics' box) [m]
``2N+9``              payload mass [kg]
====================  =========================================================================

The ``"target"`` group (6: target minus moving element in world [m], target interface axis)
is added with ``observe_target=True``; :meth:`SpaceRobotEnv.target_observation` reads it any
time. ``"design"`` and ``"failure_mask"`` as in the base class.

**Action** ``(N, nv)`` in [-1, 1] (clipped): thrusters (base force along the base axes,
``base_force`` [N]), reaction wheels (base torque, ``base_torque`` [N m]), and per joint,
by ``action_mode``: ``"joint_position"`` (default) a target angle ``a * joint_target_range``
[rad], ``"joint_velocity"`` a target rate ``a * joint_rate``, ``"torque"`` (the thesis) a
torque ``a * joint_torque``; see :mod:`warp_spacebot.kernels.space_robot` for the servo.

**Reward** (each term a named ``@wp.func``; per-term batch means in
``extras["log"]["/reward/<term>"]``). ``reward="progress"`` (default,
:class:`ProgressRewardScales`): the change of a potential of the position error and the
axis error and of the speed near the target (so its sum over an episode is how much closer
the robot got, and how much it slowed down on arrival), +100 on
completion, +50 when a grasp latches, -50 for a collision, -1 per step past a joint's hard
stop, and a small effort cost. Ending early never pays, the time limit costs nothing beyond
what was not achieved, zero action beats random action and hovering next to the target
beats crashing into it (tested). ``reward="thesis"`` (sec. 3.2.4, :class:`RewardScales`):
every step minus the distance [m] to the target; +1000 on completion; -30 for exceeding the
actuator limits; -30 for a collision; -30 at the time limit; minus the final base speed.

**Requirements** (sub-missions, registry keys; data :func:`warp_spacebot.missions.build_missions`):

* ``relocate`` (relocate, none, move within): the end effector must come within
  ``tolerance`` (0.05 m) of the stand-off in front of the payload's grasp iSSI; by default
  (``relocate_pose``) also facing it within ``angle_tolerance_deg`` and slower than
  ``speed_tolerance``, so a grasp can follow.
* ``grasp`` (grasp + disconnect): phase 0: connect the end-effector iSSI to the grasp iSSI
  (table A.1: 3 mm, 15 deg, speed below ``speed_tolerance``); the payload is then attached
  where it is (its pose in the end effector at that instant, :attr:`SpaceRobotEnv.payload_pose`:
  turned by up to the 15 deg the latch accepts) with a momentum-conserving (perfectly
  inelastic) velocity update ``u+ = D_new^-1 D_old u-``. Phase 1: pull the payload's
  connecting iSSI more than the disconnect distance (0.1 m) off its port along the port's
  axis.
* ``relocate-payload`` (relocate, payload, move within): the payload's connecting iSSI must
  reach the stand-off of its destination (with the pose, as for ``relocate``).
* ``fine-manipulation`` (fine manipulation, payload, connect): connect the payload's iSSI to
  the destination within the table A.1 tolerances.

**Starts.** ``start="shell"`` (default): the moving element starts at a random point of a
shell ``start_radius`` around the first target, in a cone of ``start_cone_deg`` about the
target interface's axis (its collision-free approach side), in the goal attitude (the one
the requirement ends in) turned by up to ``start_attitude_deg`` about a random axis, with
the arm in its zero pose, at rest. The pool of
such starts is checked collision-free along the straight path to the target when the env is
built (nominal design), every start pose again at reset for the env's own design. With
``curriculum`` the shell starts scaled by 0.08 (a grasp 2-3 cm from its iSSI) and grows to
full size as the success rate rises (fine manipulation's start turn with it).
``start="mission"``: the mission's start condition (the thesis; table 3.3's arm pose for
the grasp) with ``reset_noise_*``. ``start="arm"`` (grasp and fine manipulation only): the
arm does the motion (table 3.2): it starts in table 3.3's start pose (a grasp: e.g. 5, -5, 0,
-45, -90 deg, back toward zero; fine manipulation: zero, toward its final pose) with
``reset_noise_joint``, the base at rest where table 3.3's goal pose puts the moving element
on the target (:func:`~warp_spacebot.envs.space_robot_task.arm_task_poses`).

**Deviation bounds** (the thesis's base deviation, sec. 4.4.1: the base should remain
stable): with ``base_position_bound`` / ``base_attitude_bound_deg`` the base's drift from
where the episode started (:meth:`SpaceRobotEnv.deviation`), with
``joint_deviation_bound_deg`` the arm's (a relocation that keeps its initial pose), ends the
episode as a failure once past the bound (the collision penalty, end cause ``"deviation"``,
``extras["deviated"]``), and outranks a success on the same step. The registry's arm tasks
``space-robot/<mission>/<grasp|fine-manipulation>-arm`` (:func:`arm_task_config`, not yet
the defaults) hold the base within 0.02 m and 2 deg.

Non-finite states or actions (or a speed above 1e4 m/s or rad/s, a blown-up integration)
terminate the env (its previous state is kept, its reward is 0), are flagged in
``extras["nonfinite"]`` and counted in :attr:`SpaceRobotEnv.nonfinite_count`; the adapters
reset it like any finished env; the other envs are untouched.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import warp as wp
from scipy.spatial.transform import Rotation

from warp_spacebot import telescope as tel
from warp_spacebot.design import ActuatorLimits, RobotDesign
from warp_spacebot.envs.base import (
    FAULT_KEY,
    FAULT_LOG_KEY,
    BatchedEnv,
    EnvConfig,
    check_field,
)
from warp_spacebot.envs.space_robot_task import (
    ARM_TASK_DEFAULTS,
    ARM_TASKS,
    START_DEFAULTS,
    SUB_MISSION_KEYS,
    FeasibilityBound,
    StartSpec,
    build_task,
    default_actuator_limits,
    episode_steps,
    feasibility_bound,
    obstacle_bound,
    random_rotations,
    shell_radii,
    start_directions,
)
from warp_spacebot.kernels import space_robot as K
from warp_spacebot.missions.designs import TADAH_FINAL
from warp_spacebot.missions.missions import ISSI_ANGLE_TOLERANCE_DEG, ISSI_AXIAL_TOLERANCE
from warp_spacebot.missions.names import is_mission, mission_key, mission_name
from warp_spacebot.sim import DesignLayout, SpaceRobotSim
from warp_spacebot.tape import taped
from warp_spacebot.torch_reference import quat_to_matrix
from warp_spacebot.validation import BOUNDS, bound_text, in_bounds, is_finite_number

__all__ = [
    "SUB_MISSION_KEYS",
    "RewardScales",
    "ProgressRewardScales",
    "SpaceRobotConfig",
    "SpaceRobotEnv",
    "THESIS_SETTINGS",
    "REGISTRY_OVERRIDES",
    "MissionRunner",
    "MissionReport",
    "default_design",
    "task_name",
    "arm_task_config",
]

_EVENTS = ("success", "collision", "actuator_limit", "time_limit", "nonfinite")
OBSERVATIONS = ("relative", "thesis")
REWARDS = ("progress", "thesis")
STARTS = ("shell", "mission", "arm")
#: Episodes per curriculum decision, the success rate that widens the shell [-], the number of
#: widenings, and the shell's scale at the first level [-] (a grasp then starts 2-3 cm from
#: its iSSI, a relocation 4-24 cm from its stand-off).
CURRICULUM_WINDOW, CURRICULUM_THRESHOLD, CURRICULUM_STEPS, CURRICULUM_FIRST = 128, 0.7, 5, 0.08
#: Start candidates drawn and checked when the env is built.
START_POOL_SIZE = 2048
#: Most RK4 steps per env step (``substeps``): the thesis uses 1, the defaults 10; every
#: one is a kernel launch per env step, so 1e4 is already a 100 s control period at 0.01 s.
MAX_SUBSTEPS = 10_000


def task_name(mission: str, sub_mission: str) -> str:
    """Registry name ``space-robot/<mission>/<sub-mission>``, e.g.
    ``space-robot/inner-bp/grasp``."""
    return f"space-robot/{mission_name(mission)}/{sub_mission}"


def default_design(mission: str = "inner_bp", nm: int = 5) -> RobotDesign:
    """Ta-DAH Design's robot for ``mission`` (table 4.7, fig. 4.8) with ``nm`` joints.

    For 6 and 7 joints zero-length links are inserted before joint Nm-1 (DESIGN.md: extra
    joints are added there), so the reach stays the thesis's.
    """
    ff, (l2, l3, l4) = TADAH_FINAL[mission]
    if not isinstance(nm, int) or nm < 5:
        raise ValueError(f"nm={nm!r} is not allowed: the default designs have 5, 6 or 7 joints")
    links = (0.0, l2, l3) + (0.0,) * (nm - 5) + (l4, 0.0)
    return RobotDesign.from_form_factor(ff, link_lengths=links)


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
    the registry's fine manipulation uses 10, :data:`REGISTRY_OVERRIDES`)."""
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


#: Registry defaults that differ by sub-mission (``space-robot/<mission>/<sub-mission>`` and
#: whole-mission flights; a ``SpaceRobotConfig`` built by hand keeps the field defaults).
#: Fine manipulation weights the axis error 10 per rad (not 2): PM's 3 m sub-assembly meets
#: its neighbours near the port once tilted about 10 deg, inside the connect test's 15 deg,
#: and at weight 2 PPO's first episodes there drifted to 12 deg and ended in collisions
#: (PM fine manipulation: 0.02 success at 2.6 M steps; with weight 10 0.89, and 1.00 at 3.3 M).
REGISTRY_OVERRIDES: dict[str, dict[str, Any]] = {
    "fine-manipulation": {"progress_reward": ProgressRewardScales(orientation=10.0)},
}

#: The fields :meth:`SpaceRobotConfig.thesis` sets (sec. 3.2.4): 200 steps of 0.01 s, joint
#: torques with the single 30 N m limit and no servo, the thesis's events (a joint past its
#: position or rate limit ends the episode), the mission's start, the 2N + 10 observation and
#: the thesis reward; its relocations cannot be reached in 2 s, so no feasibility check.
THESIS_SETTINGS: dict[str, Any] = dict(
    max_episode_steps=200,
    substeps=1,
    action_mode="torque",
    actuator_limits=ActuatorLimits.thesis(),
    limit_margin=0.0,
    relocate_pose=False,
    terminate_on_actuator_limit=True,
    rate_limit_event=True,
    observation="thesis",
    reward="thesis",
    start="mission",
    check_feasibility=False,
)

_SUB_NAMES = {
    "relocate_to_payload": "relocate",
    "grasp_payload": "grasp",
    "relocate_payload": "relocate-payload",
    "connect_payload": "fine-manipulation",
}


@dataclass(frozen=True, kw_only=True)
class SpaceRobotConfig(EnvConfig):
    """One sub-mission of one mission; defaults feasible and learnable (module docstring),
    :meth:`thesis` for the thesis's settings."""

    max_episode_steps: int | None = None
    """Time limit [steps]; ``None``: ``EPISODE_MARGIN`` (3) times the feasibility bound,
    at least 10 s (:func:`~warp_spacebot.envs.space_robot_task.episode_steps`)."""

    mission: str = "inner_bp"
    """``"inner_bp"``, ``"outer_bp"`` or ``"pm"`` (hyphens allowed)."""

    sub_mission: str = "relocate"
    """One of :data:`SUB_MISSION_KEYS` (or the mission data's name, e.g. ``"grasp_payload"``)."""

    nm: int | None = None
    """Arm joints Nm (5, 6 or 7 for the default designs); ``None``: ``design.nm``, or 5."""

    design: RobotDesign | None = None
    """Robot every env starts with; default :func:`default_design` (Ta-DAH, table 4.7)."""

    dt: float = 0.01
    """RK4 integration step [s]."""

    substeps: int = 10
    """RK4 steps per env step: the control period is ``substeps * dt`` (0.1 s; thesis 1)."""

    action_mode: str = "joint_position"
    """Joint commands: ``"joint_position"``, ``"joint_velocity"`` or ``"torque"``
    (:data:`~warp_spacebot.kernels.space_robot.ACTION_MODES`); base commands are forces and
    torques in every mode."""

    joint_target_range: float = math.pi / 2
    """Joint position target at ``|a| = 1`` [rad] (``"joint_position"``; 0 is the zero pose)."""

    actuator_limits: ActuatorLimits | None = None
    """Actuators; ``None``: :func:`~warp_spacebot.envs.space_robot_task.default_actuator_limits`
    of the mission's Ta-DAH robot with this joint count, whatever ``design`` is (the hardware
    does not change with the design rows ORCHID and HARL draw; size it for another robot with
    ``default_actuator_limits(design, mission)``)."""

    limit_margin: float = 0.02
    """A joint counts as past its hard stop beyond ``(1 + limit_margin)`` times its position
    or rate limit [-] (the servo keeps it inside; 0 in the thesis settings)."""

    link_radius: float = 0.025
    """Link capsule radius [m] (the link tube's outer radius)."""

    tolerance: float | None = None
    """Move-within / disconnect distance [m]; default the sub-mission's (0.05 m / 0.1 m)."""

    axial_tolerance: float = ISSI_AXIAL_TOLERANCE
    """iSSI connection: distance between the interface centres [m] (table A.1: 3 mm)."""

    angle_tolerance_deg: float = ISSI_ANGLE_TOLERANCE_DEG
    """iSSI connection (and relocation pose): angle between the axes [deg] (table A.1: 15)."""

    speed_tolerance: float = 0.05
    """iSSI connection (and relocation pose): largest speed of the moving element [m/s]
    (ours)."""

    relocate_pose: bool = True
    """Relocations also require facing the target and ``speed_tolerance`` (module docstring)."""

    terminate_on_collision: bool = True
    """End the episode on a collision."""

    terminate_on_actuator_limit: bool = False
    """End the episode when a joint passes its hard stop (the thesis settings do)."""

    rate_limit_event: bool = False
    """A joint faster than ``(1 + limit_margin)`` times its rate limit also counts as
    exceeding the actuator limits (the thesis settings; by default only the position hard
    stop does, the servo holds the rate)."""

    observation: str = "relative"
    """``"relative"`` or ``"thesis"`` (module docstring)."""

    reward: str = "progress"
    """``"progress"`` or ``"thesis"`` (module docstring)."""

    thesis_reward: RewardScales = field(default_factory=RewardScales)
    """Scales of ``reward="thesis"``."""

    progress_reward: ProgressRewardScales = field(default_factory=ProgressRewardScales)
    """Scales of ``reward="progress"``."""

    start: str = "shell"
    """``"shell"`` or ``"mission"`` (module docstring)."""

    start_radius: tuple[float, float] | None = None
    """Shell radius ``(r_min, r_max)`` [m]; ``None``: :data:`START_DEFAULTS`."""

    start_cone_deg: float | None = None
    """Half-angle of the shell's approach cone [deg]; ``None``: :data:`START_DEFAULTS`."""

    start_attitude_deg: float | None = None
    """Largest random start rotation [deg]; ``None``: :data:`START_DEFAULTS`."""

    curriculum: bool = False
    """Start on a shell scaled by 0.08 and grow it to ``start_radius`` in 5 steps, one each
    time the success rate over 128 episodes reaches 0.7 (logged as ``/curriculum/radius``,
    the largest start radius drawn now); for fine manipulation the start turn away from the
    goal attitude is scaled alike (:data:`START_DEFAULTS`)."""

    reset_noise_position: float = 0.01
    """``start="mission"`` / ``"arm"``: uniform noise on the base start position per axis
    [m]."""

    reset_noise_joint: float = 0.01
    """``start="mission"`` / ``"arm"``: uniform noise on the start joint angles [rad]."""

    base_position_bound: float | None = None
    """Largest distance of the base (its centre of mass) from where the episode started [m]
    (the thesis's base deviation, sec. 4.4.1); past it the episode ends as a failure and a
    success needs it held. ``None``: no bound (the registry's arm tasks: 0.02 m)."""

    base_attitude_bound_deg: float | None = None
    """Largest rotation of the base's attitude from its start attitude [deg], as
    ``base_position_bound`` (the registry's arm tasks: 2 deg)."""

    joint_deviation_bound_deg: float | None = None
    """Largest change of any joint angle from its start angle [deg]: a relocation that keeps
    the arm in its initial pose (table 3.2), as ``base_position_bound``. ``None``: no bound."""

    observe_target: bool = False
    """Add the ``"target"`` observation group (module docstring)."""

    check_feasibility: bool = True
    """Raise ``ValueError`` when the episode is shorter than the feasibility bound (turn off
    for experiments that want an infeasible task)."""

    @classmethod
    def thesis(cls, **overrides: Any) -> SpaceRobotConfig:
        """The thesis's settings (sec. 3.2.4, :data:`THESIS_SETTINGS`); ``overrides`` replace
        fields."""
        return cls(**{**THESIS_SETTINGS, **overrides})

    def __post_init__(self) -> None:
        super().__post_init__()
        from warp_spacebot.missions import MISSION_NAMES

        check_field(self, "mission", is_mission(self.mission), f"one of {MISSION_NAMES}")
        mission = mission_key(self.mission)
        sub = _SUB_NAMES.get(self.sub_mission, self.sub_mission)
        check_field(
            self,
            "sub_mission",
            sub in SUB_MISSION_KEYS,
            f"one of {tuple(SUB_MISSION_KEYS)} (or {tuple(_SUB_NAMES)})",
        )
        object.__setattr__(self, "mission", mission)
        object.__setattr__(self, "sub_mission", sub)
        check_field(
            self,
            "design",
            self.design is None or isinstance(self.design, RobotDesign),
            "None or a RobotDesign",
        )
        # nm stays as given (None: follow the design), so that replace(design=...) works
        if self.design is None:
            check_field(
                self,
                "nm",
                self.nm is None or (isinstance(self.nm, int) and 5 <= self.nm <= 7),
                "None, 5, 6 or 7 (the default designs)",
            )
        else:
            check_field(
                self,
                "nm",
                self.nm is None or self.nm == self.design.nm,
                f"None or the joint count of design ({self.design.nm})",
            )
        # physical bounds (validation.BOUNDS): a finite 1e30 would reach float32 as inf
        for name, kind in (
            ("dt", "time"),
            ("link_radius", "length"),
            ("axial_tolerance", "length"),
            ("angle_tolerance_deg", None),
            ("speed_tolerance", "speed"),
            ("joint_target_range", "angle"),
        ):
            v = getattr(self, name)
            check_field(self, name, is_finite_number(v) and v > 0, "a finite number > 0")
            if kind is not None:
                check_field(self, name, in_bounds(v, kind), bound_text(kind))
        check_field(self, "angle_tolerance_deg", self.angle_tolerance_deg < 180, "< 180")
        check_field(
            self,
            "substeps",
            isinstance(self.substeps, int)
            and not isinstance(self.substeps, bool)
            and self.substeps >= 1,
            "an int >= 1",
        )
        for name, kind in (
            ("reset_noise_position", "length"),
            ("reset_noise_joint", "angle"),
            ("limit_margin", "ratio"),
        ):
            v = getattr(self, name)
            check_field(self, name, is_finite_number(v) and v >= 0, "a finite number >= 0")
            check_field(
                self, name, in_bounds(v, kind, low_open=False), bound_text(kind, low_open=False)
            )
        check_field(
            self,
            "tolerance",
            self.tolerance is None or in_bounds(self.tolerance, "length"),
            f"None or {bound_text('length')}",
        )
        check_field(
            self,
            "substeps",
            not is_finite_number(self.substeps) or self.substeps <= MAX_SUBSTEPS,
            f"an int in [1, {MAX_SUBSTEPS}] (RK4 steps per env step)",
        )
        check_field(
            self,
            "action_mode",
            self.action_mode in K.ACTION_MODES,
            f"one of {tuple(K.ACTION_MODES)}",
        )
        check_field(self, "observation", self.observation in OBSERVATIONS, f"one of {OBSERVATIONS}")
        check_field(self, "reward", self.reward in REWARDS, f"one of {REWARDS}")
        check_field(self, "start", self.start in STARTS, f"one of {STARTS}")
        check_field(
            self,
            "start",
            self.start != "arm" or sub in ARM_TASKS,
            f"'shell' or 'mission' for {sub!r} (start='arm' is for {tuple(ARM_TASKS)})",
        )
        for name, hi in (
            ("base_position_bound", BOUNDS["length"].high),
            ("base_attitude_bound_deg", 180.0),
            ("joint_deviation_bound_deg", 360.0),
        ):
            v = getattr(self, name)
            check_field(
                self,
                name,
                v is None or (is_finite_number(v) and 0 < v <= hi),
                f"None or a number in (0, {hi:g}]",
            )
        r = self.start_radius
        if r is not None:
            if isinstance(r, (int, float)) and not isinstance(r, bool):
                r = (float(r), float(r))
                object.__setattr__(self, "start_radius", r)
            check_field(
                self,
                "start_radius",
                isinstance(r, tuple)
                and len(r) == 2
                and all(in_bounds(x, "length") for x in r)
                and r[0] <= r[1],
                "None, a radius > 0 or (r_min, r_max) with 0 < r_min <= r_max <= "
                f"{BOUNDS['length'].high:g} [m]",
            )
        for name, hi in (("start_cone_deg", 90.0), ("start_attitude_deg", 180.0)):
            v = getattr(self, name)
            check_field(
                self,
                name,
                v is None or (is_finite_number(v) and 0 <= v <= hi),
                f"None or a number in [0, {hi:g}] [deg]",
            )
        for name in (
            "terminate_on_collision",
            "terminate_on_actuator_limit",
            "rate_limit_event",
            "observe_target",
            "relocate_pose",
            "curriculum",
            "check_feasibility",
        ):
            check_field(self, name, isinstance(getattr(self, name), bool), "True or False")
        check_field(
            self,
            "curriculum",
            not self.curriculum or self.start == "shell",
            "False unless start='shell' (the curriculum grows the shell radius)",
        )
        check_field(
            self,
            "actuator_limits",
            self.actuator_limits is None or isinstance(self.actuator_limits, ActuatorLimits),
            "None or an ActuatorLimits",
        )
        for name, cls in (
            ("thesis_reward", RewardScales),
            ("progress_reward", ProgressRewardScales),
        ):
            scales = getattr(self, name)
            check_field(self, name, isinstance(scales, cls), f"a {cls.__name__}")
            for f in dataclasses.fields(cls):
                v = getattr(scales, f.name)
                check_field(
                    self,
                    name,
                    is_finite_number(v) and v >= 0,
                    f"finite scales >= 0 (got {f.name}={v!r})",
                )
        check_field(
            self,
            "progress_reward",
            self.progress_reward.log_scale > 0 and self.progress_reward.slow_scale > 0,
            "log_scale > 0 and slow_scale > 0",
        )

    @property
    def control_period(self) -> float:
        """Seconds per env step: ``substeps * dt``."""
        return self.substeps * self.dt

    def resolved_design(self) -> RobotDesign:
        """``design`` or the mission's default design with ``nm`` joints (default 5)."""
        if self.design is not None:
            return self.design
        return default_design(self.mission, 5 if self.nm is None else self.nm)

    def resolved_actuators(self) -> ActuatorLimits:
        """``actuator_limits`` or the sized defaults of the mission's Ta-DAH robot."""
        if self.actuator_limits is not None:
            return self.actuator_limits
        return default_actuator_limits(
            default_design(self.mission, self.resolved_design().nm), self.mission
        )

    def start_spec(self) -> StartSpec:
        """The shell start of this sub-mission: :data:`START_DEFAULTS` with this config's
        ``start_radius`` / ``start_cone_deg`` / ``start_attitude_deg`` where given."""
        d = START_DEFAULTS[self.sub_mission]
        return StartSpec(
            self.start_radius or d.radius,
            d.cone_deg if self.start_cone_deg is None else self.start_cone_deg,
            d.attitude_deg if self.start_attitude_deg is None else self.start_attitude_deg,
            d.curriculum_turn,
        )


class _Call:
    """A recorded-command stand-in: ``launch()`` calls a Python function (the base class
    calls ``self._observe_cmd.launch()`` after resets and ``set_state``)."""

    def __init__(self, fn: Callable[[], None]):
        self.launch = fn


def _relative_names(nm: int) -> tuple[str, ...]:
    xyz = ("x", "y", "z")
    return (
        tuple(f"error_{c}" for c in xyz)
        + tuple(f"error_dir_{c}" for c in xyz)
        + tuple(f"goal_axis_{c}" for c in xyz)
        + tuple(f"axis_{c}" for c in xyz)
        + tuple(f"R{r}{c}" for c in (0, 1) for r in range(3))
        + tuple(f"v_{c}" for c in xyz)
        + tuple(f"w_{c}" for c in xyz)
        + tuple(f"v_moving_{c}" for c in xyz)
        + tuple(f"sin_theta{j + 1}" for j in range(nm))
        + tuple(f"cos_theta{j + 1}" for j in range(nm))
        + tuple(f"dtheta{j + 1}" for j in range(nm))
        + ("attached", "phase")
    )


class SpaceRobotEnv(BatchedEnv):
    """Batched free-flying space robot on one assembly sub-mission (module docstring).

    Attributes (besides :class:`BatchedEnv`'s):
        sim: The :class:`~warp_spacebot.sim.SpaceRobotSim` whose kernels and body
            properties the env uses (its own state arrays are not used).
        nm, nq, nv: Joint count and state widths.
        actuators: The resolved :class:`~warp_spacebot.design.ActuatorLimits`.
        feasibility: The sub-mission's
            :class:`~warp_spacebot.envs.space_robot_task.FeasibilityBound`.
        episode_time: Time limit [s] (``max_episode_length * control period``).
        attached: ``(N,)`` int32 view, 1 where the payload is rigidly attached.
        phase: ``(N,)`` int32 view, 1 once a grasp sub-mission has latched (0 before).
        nonfinite_count: Number of env-steps that produced a non-finite state so far.
        start_collisions: Reset placements that still collided after the retries so far.
        episode_return: ``(N,)`` float32 return of the running episode.
        completed_returns: Returns of the episodes finished since the last
            :meth:`pop_completed_returns` (a deque of floats, the latest 100 000).
        episode_ends: The end cause of the last 100 finished episodes, by name of
            ``("success", "collision", "actuator_limit", "time_limit", "nonfinite")``.
    """

    cfg_class = SpaceRobotConfig
    #: A state entry above this [m, m/s, rad/s] is a blown-up integration (the kernels'
    #: ``DIVERGED`` on the speeds; ORCHID drops re-simulated steps past it).
    diverged_speed = 1.0e4

    def __init__(self, cfg: SpaceRobotConfig | None = None, **overrides: Any) -> None:
        cfg = (
            SpaceRobotConfig(**overrides)
            if cfg is None
            else (dataclasses.replace(cfg, **overrides) if overrides else cfg)
        )
        if not isinstance(cfg, SpaceRobotConfig):
            raise TypeError(f"SpaceRobotEnv needs a SpaceRobotConfig, got {type(cfg).__name__}")
        self.robot_design = cfg.resolved_design()
        self.nm = self.robot_design.nm
        if cfg.action_mode != "torque" and self.nm > int(K.SERVO_JOINTS):
            raise ValueError(
                f"action_mode={cfg.action_mode!r} is not allowed for a {self.nm}-joint arm: the "
                f"joint servo drives at most {int(K.SERVO_JOINTS)} joints; allowed: "
                "action_mode='torque', or a shorter arm"
            )
        self.nq, self.nv = 7 + self.nm, 6 + self.nm
        self.layout = DesignLayout(self.nm)
        self.actuators = cfg.resolved_actuators()
        self._joint = self.actuators.joint_arrays(self.nm, self.robot_design.joint_limits)
        self.task = build_task(cfg, self.robot_design)
        self.feasibility: FeasibilityBound = feasibility_bound(
            cfg, self.robot_design, self.task, self.actuators
        )
        if cfg.max_episode_steps is None:
            cfg = dataclasses.replace(
                cfg, max_episode_steps=episode_steps(self.feasibility, cfg.control_period)
            )
            self.task.ip[K.I_MAX_STEPS] = cfg.max_episode_steps
        self.episode_time = cfg.max_episode_steps * cfg.control_period
        if cfg.check_feasibility and self.episode_time < self.feasibility.total:
            raise ValueError(
                f"SpaceRobotConfig: {cfg.mission}/{cfg.sub_mission} cannot be completed in "
                f"max_episode_steps={cfg.max_episode_steps} x {cfg.control_period:g} s = "
                f"{self.episode_time:.1f} s: the feasibility bound is "
                f"{self.feasibility.describe()}; allowed: at least "
                f"{math.ceil(self.feasibility.total / cfg.control_period)} steps (or "
                "check_feasibility=False)"
            )
        n = self.nv
        self.state_names = (
            ("x", "y", "z", "qx", "qy", "qz", "qw")
            + tuple(f"theta{j + 1}" for j in range(self.nm))
            + ("vx", "vy", "vz", "wx", "wy", "wz")
            + tuple(f"dtheta{j + 1}" for j in range(self.nm))
        )
        self.design_names = tuple(self.layout.names())
        if cfg.observation == "thesis":
            self.observation_names = (
                ("x", "y", "z", "alpha", "beta", "gamma")
                + self.state_names[7 : self.nq]
                + self.state_names[self.nq :]
                + (
                    "payload_x",
                    "payload_y",
                    "payload_z",
                    "payload_alpha",
                    "payload_beta",
                    "payload_gamma",
                    "payload_sx",
                    "payload_sy",
                    "payload_sz",
                    "payload_mass",
                )
            )
            assert len(self.observation_names) == 2 * n + 10
        else:
            self.observation_names = _relative_names(self.nm)
        self.reward_terms = K.REWARD_TERMS if cfg.reward == "thesis" else K.PROGRESS_TERMS
        self.nonfinite_count = 0
        self.start_collisions = 0
        self.completed_returns: collections.deque[float] = collections.deque(maxlen=100_000)
        self.episode_ends: collections.deque[str] = collections.deque(maxlen=100)
        self._curriculum_level = 0
        self._curriculum_window: list[bool] = []
        super().__init__(cfg)

    # ------------------------------------------------------------------ BatchedEnv hooks
    def _make_spaces(self):
        obs = gym.spaces.Box(-np.inf, np.inf, (len(self.observation_names),), np.float32)
        act = gym.spaces.Box(-1.0, 1.0, (self.nv,), np.float32)
        return obs, act

    def default_design(self) -> np.ndarray:
        """The config's design packed in :class:`DesignLayout` order, payload columns 0."""
        empty = type(self.robot_design.payload)()
        return self.layout.pack(self.robot_design.replace(payload=empty))

    def design_row(self, entries: Mapping[str, float]) -> torch.Tensor:
        """Env 0's design row ``(8 + Nm,)`` with the named entries replaced (e.g. an ORCHID
        design ``{"l2": 0.3, "m_sc": 40.0}``), for ``reset(design=row)``.

        Raises:
            ValueError: A name that is not one of :attr:`design_names`.
        """
        bad = [k for k in entries if k not in self.design_names]
        if bad:
            raise ValueError(
                f"design entries {bad} are not allowed: choose among {list(self.design_names)}"
            )
        row = self.design[0].clone()
        for name, value in entries.items():
            row[self.design_names.index(name)] = float(value)
        return row

    def initial_state_bounds(self):
        """Unused (resets place the robot from the sub-mission, see the module docstring)."""
        z = np.zeros(self.state_dim)
        return z, z

    def _validate_design(self, design: torch.Tensor) -> None:
        """The rules of :class:`RobotDesign`: base dims and mass > 0, lengths and payload
        entries >= 0, ``l_1 = 0``; every entry finite."""
        lay = self.layout
        for col, name in enumerate(self.design_names):
            v = design[:, col]
            if col < 4:
                bad, rule = ~(torch.isfinite(v) & (v > 0)), "finite values > 0"
            elif col == lay.link_lengths.start:
                bad, rule = ~(v == 0), "0 (joints 1 and 2 share the shoulder, fig. 4.2)"
            else:
                bad, rule = ~(torch.isfinite(v) & (v >= 0)), "finite values >= 0"
            if bool(bad.any()):
                row = int(bad.nonzero()[0])
                raise ValueError(
                    f"SpaceRobotEnv design column {name!r} got {float(v[row])!r} "
                    f"in row {row}; allowed: {rule}"
                )

    def _build_launches(self) -> None:
        cfg, n, S, dev = self.cfg, self.num_envs, self.dtype, self.device
        self.sim = SpaceRobotSim(
            self.robot_design, num_envs=n, device=dev, dt=cfg.dt, dtype=cfg.dtype
        )
        self._kin = self.sim.kernels
        self._q_view = wp.from_torch(self._state[:, : self.nq], dtype=S)
        self._u_view = wp.from_torch(self._state[:, self.nq :], dtype=S)
        self._tau_wp = wp.zeros((n, self.nv), dtype=S, device=dev)
        # ping-pong substep buffers: the env's own state is written back only if finite
        self._qa, self._ua = (
            wp.zeros((n, self.nq), dtype=S, device=dev),
            wp.zeros((n, self.nv), dtype=S, device=dev),
        )
        self._qb, self._ub = wp.zeros_like(self._qa), wp.zeros_like(self._ua)
        self._flags_wp, self._flags = self._alloc((n,), wp.int32)
        self._bad_wp, self._bad = self._alloc((n,), wp.int32)
        self._arm_inertia_wp, self._arm_inertia = self._alloc((n, self.nm, self.nm), S)
        self._free_inertia_wp, self._free_inertia = self._alloc((n, self.nm), S)
        self._accel_wp = wp.zeros((n, self.nm), dtype=S, device=dev)
        self._mass_matrix = wp.zeros((n, self.nv, self.nv), dtype=S, device=dev)
        tf = wp.types.transformation(S)
        self._body_pose = wp.zeros((n, self.nm + 1), dtype=tf, device=dev)
        self._ee_pose = wp.zeros(n, dtype=tf, device=dev)
        self._ee_vel = wp.zeros(n, dtype=wp.types.vector(6, S), device=dev)
        self._attached_wp, self.attached = self._alloc((n,), wp.int32)
        self._phase_wp, self.phase = self._alloc((n,), wp.int32)
        self._attach_req_wp, self._attach_req = self._alloc((n,), wp.int32)
        # the carried payload's pose in the end-effector frame (set at the latch, identity
        # for a payload held in its nominal grasp): position (N, 3) [m], quaternion (N, 4)
        self._payload_p = torch.zeros((n, 3), dtype=self.torch_dtype, device=dev)
        self._payload_q = torch.zeros((n, 4), dtype=self.torch_dtype, device=dev)
        self._payload_q[:, 3] = 1.0
        self._payload_p_wp = wp.from_torch(self._payload_p, dtype=wp.types.vector(3, S))
        self._payload_q_wp = wp.from_torch(self._payload_q, dtype=wp.types.quaternion(S))
        self._truncated_wp, self._truncated_k = self._alloc((n,), wp.bool)
        self._events_wp, self._events = self._alloc((n, len(_EVENTS)), wp.int32)
        self._tobs_wp, self._tobs = self._alloc((n, 6), wp.float32)
        self._progress_wp, self._progress = self._alloc((n, 3), wp.float32)
        self._hit_wp, self._hit = self._alloc((n,), wp.int32)
        self._task_params = K.task_params(self.task.fp, self.task.ip, S)
        scales = cfg.thesis_reward if cfg.reward == "thesis" else cfg.progress_reward
        self._scales = wp.array(scales.as_array(), dtype=wp.float32, device=dev)
        lim = self.actuators
        self._base_limits = self._const([lim.base_force, lim.base_torque])
        self._joint_torque = self._const(self._joint["torque"])
        self._joint_rate = self._const(self._joint["rate"])
        self._joint_limit = self._const(self._joint["limit"])
        self._target_range = self._const(np.full(self.nm, cfg.joint_target_range))
        self._servo_params = self._const(
            [
                lim.servo_bandwidth,
                lim.servo_damping,
                max(lim.rate_time_constant, cfg.dt),
                lim.brake_fraction,
            ]
        )
        self._mode = K.ACTION_MODES[cfg.action_mode]
        v3, m33 = wp.types.vector(3, S), wp.types.matrix((3, 3), S)
        obs = self.task.obstacles
        self._obstacles = [
            wp.array([o[0] for o in obs], dtype=wp.int32, device=dev),
            wp.array([o[1] for o in obs], dtype=v3, device=dev),
            wp.array([o[2] for o in obs], dtype=m33, device=dev),
            wp.array([o[3] for o in obs], dtype=v3, device=dev),
            wp.array([obstacle_bound(o) for o in obs], dtype=S, device=dev),
        ]
        self._steps_wp = wp.from_torch(self.episode_length_buf, dtype=wp.int64)
        self.episode_return = torch.zeros(n, dtype=torch.float32, device=dev)
        self._gen = torch.Generator(device="cpu")
        self._design_dirty = True
        self._observe_cmd = _Call(self._observe)
        self._pool = self._start_pool() if cfg.start == "shell" else None
        self._start_q = torch.zeros((n, self.nq), dtype=torch.float64)
        self._start_q[:, 6] = 1.0

    # ------------------------------------------------------------------ internals
    def _bodies(self) -> list[wp.array]:
        if self._design_dirty:
            self.sim.set_design_vector(self._design)
            # the payload's mass where the latch holds it (the sim's own mass matrix and
            # momentum read these arrays too)
            b = self.sim._bodies
            b["com"], b["inertia"] = self._placed_payload(
                self._design_wp, b, self._payload_p_wp, self._payload_q_wp
            )
            host = self.task.fp.copy()
            host[K.P_REACH] = self._reach_of(self._design)  # broad phase of the new designs
            self._task_params = K.task_params(host, self.task.ip, self.dtype)
            self._design_dirty = False
        return self.sim.body_arrays()

    def _placed_payload(
        self, design: wp.array, bodies: dict, rel_p: wp.array, rel_q: wp.array
    ) -> tuple[wp.array, wp.array]:
        """Fresh ``(com, inertia)`` arrays of ``bodies`` (:meth:`SpaceRobotSim.compute_bodies`)
        with each row's payload at its latched pose ``rel_p`` / ``rel_q`` in the end-effector
        frame (:func:`K.place_payload`; unchanged where it sits at the nominal grasp);
        ``inertia`` has a row more, the last body's products of inertia, so the env's sim
        reports (N, Nm + 2) inertia rows."""
        b, rg = design.shape[0], design.requires_grad
        com = wp.zeros_like(bodies["com"], requires_grad=rg)
        # one row more: the last body's products of inertia (read by the generated dynamics)
        inertia = wp.zeros(
            (b, self.nm + 2), dtype=bodies["inertia"].dtype, device=self.device, requires_grad=rg
        )
        wp.launch(
            K.place_payload,
            dim=(b, self.nm + 1),
            inputs=[
                self.nm,
                design,
                bodies["ee_offset"],
                bodies["mass"],
                bodies["com"],
                bodies["inertia"],
                rel_p,
                rel_q,
            ],
            outputs=[com, inertia],
            device=self.device,
        )
        return com, inertia

    def _payload_arrays(
        self, b: int, context: torch.Tensor | None = None
    ) -> tuple[wp.array, wp.array]:
        """The payload poses of a batch of ``b`` rows: those a :meth:`step_context` row
        carries (columns 2:9, the transition's own :attr:`payload_pose`); without them the
        env's own (:attr:`payload_pose`) for a batch of ``num_envs`` (its own envs), else the
        nominal grasp."""
        if context is not None and context.shape[-1] >= len(self.context_names):
            return self._pose_arrays(torch.as_tensor(context)[:, 2:9])
        if b == self.num_envs:
            return self._payload_p_wp, self._payload_q_wp
        return self._identity_payload(b)

    def _pose_arrays(self, pose: torch.Tensor) -> tuple[wp.array, wp.array]:
        """Payload poses ``pose`` (m, 7) [position, quaternion xyzw] as the kernels take them
        (fresh arrays in the env dtype)."""
        S = self.dtype
        pose = pose.to(self.device, self.torch_dtype)
        return (
            wp.from_torch(pose[:, :3].contiguous(), dtype=wp.types.vector(3, S)),
            wp.from_torch(pose[:, 3:].contiguous(), dtype=wp.types.quaternion(S)),
        )

    def _identity_payload(self, m: int) -> tuple[wp.array, wp.array]:
        """Payload poses (m,) at the nominal grasp (identity), as the kernels take them."""
        S = self.dtype
        q = np.zeros((m, 4))
        q[:, 3] = 1.0
        return (
            wp.zeros(m, dtype=wp.types.vector(3, S), device=self.device),
            wp.array(q, dtype=wp.types.quaternion(S), device=self.device),
        )

    @property
    def payload_pose(self) -> torch.Tensor:
        """The carried payload's pose in the end-effector frame (N, 7): position [m] and
        quaternion xyzw. The latch sets it to where the stowed payload is in that frame at
        that instant (the payload does not move when it is attached); identity (the nominal
        grasp) after a reset. The payload frame in world is the end-effector frame times this
        pose; the requirement, the collision geometry and the dynamics' payload mass use it."""
        return torch.cat([self._payload_p, self._payload_q], dim=1).clone()

    def set_payload_pose(self, pose: Any, env_ids=None) -> None:
        """Set :attr:`payload_pose` ((N, 7), or (len(env_ids), 7)): e.g. carry a grasp's latch
        into the next sub-mission (:class:`MissionRunner`). The quaternion is normalised.

        Raises:
            ValueError: Wrong shape, a non-finite entry or a zero quaternion.
        """
        ids = torch.arange(self.num_envs) if env_ids is None else torch.as_tensor(env_ids)
        p = torch.as_tensor(pose, dtype=torch.float64).reshape(-1, 7)
        if p.shape[0] != ids.numel() or not bool(torch.isfinite(p).all()):
            raise ValueError(
                f"pose of shape {tuple(p.shape)} is not allowed: give ({ids.numel()}, 7) "
                "finite rows [x, y, z, qx, qy, qz, qw]"
            )
        norm = torch.linalg.vector_norm(p[:, 3:], dim=1, keepdim=True)
        if bool((norm < 1e-6).any()):
            raise ValueError("pose has a zero quaternion; allowed: a unit quaternion xyzw")
        ids = ids.to(self.device)
        self._payload_p[ids] = p[:, :3].to(self.device, self.torch_dtype)
        self._payload_q[ids] = (p[:, 3:] / norm).to(self.device, self.torch_dtype)
        self._design_dirty = True
        self._observe()

    def set_state(self, states: Any, env_ids=None, payload_pose: Any = None) -> None:
        """As :meth:`BatchedEnv.set_state` (:attr:`state_names` layout, which holds no latch
        pose); ``payload_pose`` ``(M, 7)``: also set those envs' :attr:`payload_pose`, so a
        state saved with its pose (``state`` and ``payload_pose``, or a
        :meth:`step_context` row's columns 2:9) restores the payload where the latch held
        it; default: the envs keep the pose they have."""
        super().set_state(states, env_ids)
        if payload_pose is not None:
            self.set_payload_pose(payload_pose, env_ids)

    def _kinematics(self, q: wp.array, u: wp.array, bodies: list[wp.array]) -> None:
        wp.launch(
            self._kin.kinematics_kernel,
            dim=self.num_envs,
            inputs=[q, u, *bodies],
            outputs=[self._body_pose, self._ee_pose, self._ee_vel],
            device=self.device,
        )

    def _observe(self) -> None:
        self._kinematics(self._q_view, self._u_view, self._bodies())
        wp.launch(
            K.observe,
            dim=self.num_envs,
            inputs=[
                self._q_view,
                self._u_view,
                self._ee_pose,
                self._ee_vel,
                self._attached_wp,
                self._payload_p_wp,
                self._payload_q_wp,
                self._phase_wp,
                self._task_params,
                self.nm,
            ],
            outputs=[self._obs_wp, self._tobs_wp, self._progress_wp],
            device=self.device,
        )

    def _servo_inertia(
        self, q: wp.array, props: list[wp.array], arm: wp.array, free: wp.array
    ) -> None:
        """The joint servo's model for this control step, from ``q`` (B, nq): the arm's
        inertia with the base free into ``arm`` (B, Nm, Nm) (a kernel, differentiable on a
        tape), and each joint's inertia with everything else free,
        ``1 / (arm^-1)_jj``, into ``free`` (B, Nm) [kg m^2] (torque mode's rate window; not
        differentiated)."""
        b, rg = q.shape[0], q.requires_grad or props[0].requires_grad
        D = (
            self._mass_matrix
            if (b == self.num_envs and not rg)
            else wp.zeros(
                (b, self.nv, self.nv), dtype=self.dtype, device=self.device, requires_grad=rg
            )
        )
        wp.launch(
            self._kin.mass_matrix_kernel,
            dim=b,
            inputs=[q, *props[:4]],
            outputs=[D],
            device=self.device,
        )
        wp.launch(
            K.arm_inertia, dim=(b, self.nm, self.nm), inputs=[D], outputs=[arm], device=self.device
        )
        m = wp.to_torch(arm).detach()
        torch.reciprocal(torch.diagonal(torch.linalg.inv(m), dim1=1, dim2=2), out=wp.to_torch(free))

    def _actuate(
        self,
        q: wp.array,
        u: wp.array,
        action: wp.array,
        arm: wp.array,
        free: wp.array,
        accel: wp.array,
        tau: wp.array,
    ) -> None:
        """Actuators of one substep: in the target modes :func:`K.servo_accelerations`
        writes the servo's joint accelerations ``accel`` (N, Nm), then :func:`K.actuate`
        forms ``tau`` (N, nv) from them (in torque mode from the commands alone)."""
        joint = [
            self._joint_torque,
            self._joint_rate,
            self._joint_limit,
            self._target_range,
            self._servo_params,
        ]
        servo = int(self.actuators.servo)
        if self._mode != int(K.ACTION_TORQUE):
            wp.launch(
                K.servo_accelerations,
                dim=(q.shape[0], self.nm),
                inputs=[q, u, action, arm, *joint, self._mode, servo],
                outputs=[accel],
                device=self.device,
            )
        wp.launch(
            K.actuate,
            dim=q.shape[0],
            inputs=[
                q,
                u,
                action,
                arm,
                free,
                accel,
                self._base_limits,
                *joint,
                self._mode,
                servo,
                self.nm,
            ],
            outputs=[tau],
            device=self.device,
        )

    def seed(self, seed: int) -> None:
        """Re-seed the Warp RNG streams (design sampling) and the reset generator."""
        super().seed(seed)
        if hasattr(self, "_gen"):
            self._gen.manual_seed(int(seed))

    def set_design(self, design: Any, env_ids=None) -> None:
        """As :meth:`BatchedEnv.set_design`; the payload columns are the env's (reset)."""
        super().set_design(design, env_ids)
        self._design_dirty = True

    def _payload_columns(self, attached: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """The payload columns of a design row (4,) and their values when the sub-mission's
        payload is ``attached`` (its mass and size), else 0."""
        lay, t = self.layout, self.task
        if attached:
            vals = torch.tensor(
                [t.payload_mass, *t.payload_size], dtype=self.torch_dtype, device=self.device
            )
        else:
            vals = torch.zeros(4, dtype=self.torch_dtype, device=self.device)
        cols = torch.tensor(
            [lay.payload_mass, *range(lay.payload_size.start, lay.payload_size.stop)],
            device=self.device,
        )
        return cols, vals

    def _set_payload_columns(self, ids: torch.Tensor, attached: bool) -> None:
        cols, vals = self._payload_columns(attached)
        if bool((self._design[ids.unsqueeze(1), cols] != vals).any()):
            self._design[ids.unsqueeze(1), cols] = vals  # the body properties are recomputed
            self._design_dirty = True

    # ------------------------------------------------------------------ starts
    def _start_pool(self) -> dict[str, torch.Tensor]:
        """Shell starts (moving element point, attitude, radius) whose zero-pose robot of
        the nominal design is clear of every obstacle at the start and at 1/3 and 2/3 of
        the straight way to the target; ``"turn"`` (M, 3) is each start attitude's rotation
        vector away from the goal attitude (world) [rad], which the curriculum scales where
        the sub-mission's :class:`StartSpec` says so."""
        spec, t = self.cfg.start_spec(), self.task
        gen = np.random.default_rng(self.cfg.seed + 7919)
        m = START_POOL_SIZE
        lo, hi = spec.radius
        radius = shell_radii(
            gen, m, (lo * CURRICULUM_FIRST, hi) if self.cfg.curriculum else spec.radius
        )
        points = t.shell_centre + radius[:, None] * start_directions(
            gen, m, t.approach_axis, spec.cone_deg
        )
        rots = random_rotations(gen, m, math.radians(spec.attitude_deg)) @ t.goal_rot
        ok = np.ones(m, dtype=bool)
        for frac in (0.0, 1.0 / 3.0, 2.0 / 3.0):
            ok &= ~self.collides(points + frac * (t.shell_centre - points), rots).numpy()
        if not ok.any():
            raise ValueError(
                f"SpaceRobotConfig: no collision-free shell start for "
                f"{self.cfg.mission}/{self.cfg.sub_mission} with {spec}; allowed: a "
                "start_radius / start_cone_deg with a clear approach"
            )
        keep = np.nonzero(ok)[0]
        return {
            "point": torch.as_tensor(points[keep]),
            "rot": torch.as_tensor(rots[keep]),
            "turn": torch.as_tensor(Rotation.from_matrix(rots[keep] @ t.goal_rot.T).as_rotvec()),
            "radius": torch.as_tensor(radius[keep]),
            "rejected": int(m - keep.size),
        }

    def collides(
        self,
        points,
        rotations,
        attached: bool | None = None,
        clearance: float = 0.0,
        design=None,
        payload_pose=None,
    ) -> torch.Tensor:
        """Whether a robot (zero arm pose) collides with its moving element at ``points``
        (M, 3) [m] and its end effector turned to ``rotations`` (M, 3, 3) (world): (M,)
        bool. ``attached``: whether it carries the payload (default the sub-mission's start);
        ``clearance``: a shape closer than this to an obstacle counts [m]; ``design``: the
        robot's ``(D,)`` design row (e.g. ``env.design[i]``: an ORCHID robot set at reset;
        its payload columns follow ``attached``), default the config's nominal robot;
        ``payload_pose``: ``(7,)`` or ``(M, 7)`` where the end effector holds the payload
        (e.g. ``env.payload_pose[i]``, a grasp's latch: the payload's box, and a moving
        payload's element at ``points``, turn with it), default the nominal grasp. The
        check a reset makes of a start, and a planner of a way point
        (:class:`~warp_spacebot.control.Oracle`)."""
        t = self.task
        attached = t.attached if attached is None else bool(attached)
        points = torch.as_tensor(np.asarray(points, np.float64))
        rots = torch.as_tensor(np.asarray(rotations, np.float64))
        m = points.shape[0]
        pose = None
        if payload_pose is not None:
            pose = torch.as_tensor(np.asarray(payload_pose, np.float64)).reshape(-1, 7)
            if pose.shape[0] == 1:
                pose = pose.expand(m, 7)
            norm = torch.linalg.vector_norm(pose[:, 3:], dim=1, keepdim=True)
            if pose.shape[0] != m or not bool(torch.isfinite(pose).all()) or (norm < 1e-6).any():
                raise ValueError(
                    f"payload_pose of shape {tuple(pose.shape)} is not allowed: give (7,) or "
                    f"({m}, 7) finite rows [x, y, z, qx, qy, qz, qw] with a unit quaternion"
                )
            pose = torch.cat([pose[:, :3], pose[:, 3:] / norm], dim=1)
            nominal_grasp = torch.tensor([0.0] * 6 + [1.0], dtype=torch.float64)
            if bool((pose == nominal_grasp).all()):
                pose = None  # the nominal grasp: exactly the default's geometry
        nominal = (
            self.robot_design.with_payload(t.payload_mass, t.payload_size)
            if attached
            else self.robot_design.replace(payload=type(self.robot_design.payload)())
        )
        row = torch.as_tensor(self.layout.pack(nominal), dtype=torch.float64)
        built = row
        if design is not None:
            given = torch.as_tensor(design, dtype=torch.float64).reshape(-1)
            if given.shape != row.shape:
                raise ValueError(
                    f"design has shape {tuple(given.shape)}; allowed: one design row "
                    f"({row.numel()},) in design_names order"
                )
            cols, vals = self._payload_columns(attached)
            row = given.clone()
            row[cols.cpu()] = vals.to("cpu", torch.float64)
        key = (m, attached)
        cache = self.__dict__.setdefault("_collision_sims", {})
        if key not in cache:
            cache.clear()  # one size at a time: the sims hold M robots each
            cache[key] = [
                SpaceRobotSim(nominal, num_envs=m, device=self.device, dtype=self.cfg.dtype),
                built,
            ]
        sim, held = cache[key]
        if not torch.equal(held, row):  # a planner asks about one robot many times
            sim.set_design_vector(row.expand(m, -1).to(self.device, self.torch_dtype))
            cache[key][1] = row
        rows = row.expand(m, -1)
        held = None
        if pose is not None and attached and t.ip[K.I_MOVING]:
            # the moving element is the held payload's connecting iSSI
            conn = torch.as_tensor(t.fp[K.P_CONN_E : K.P_CONN_E + 3], dtype=torch.float64)
            held = pose[:, :3] + quat_to_matrix(pose[:, 3:]) @ conn
        q = self._placements(points, rots, rows, held)
        flags = torch.full((m,), int(attached), dtype=torch.int32)
        return self._collisions(q, sim, rows, flags, clearance, pose).cpu().bool()

    def _placements(
        self,
        points: torch.Tensor,
        rots: torch.Tensor,
        design: torch.Tensor,
        offset: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Base poses (M, nq) [position, quaternion, zero joints] that put the zero-pose
        arm's moving element at ``points`` (M, 3) with end-effector attitude ``rots``; the
        moving element sits at ``offset`` (M, 3) in the end-effector frame (default the
        task's ``anchor_offset``)."""
        t, lay, dt = self.task, self.layout, torch.float64
        d = design.to("cpu", dt)
        reach = (
            0.5 * d[:, 0] + d[:, lay.link_lengths].sum(1) + self.robot_design.end_effector.height
        )
        if offset is None:
            off = torch.as_tensor(t.anchor_offset, dtype=dt)
            ee = points.to(dt) - rots.to(dt) @ off
        else:
            ee = points.to(dt) - (rots.to(dt) @ offset.to(dt).unsqueeze(-1)).squeeze(-1)
        base = ee - reach.unsqueeze(1) * rots[:, :, 0].to(dt)
        quat = torch.as_tensor(np.stack([tel.quat_from_matrix(r) for r in rots.numpy()]), dtype=dt)
        return torch.cat([base, quat, torch.zeros((len(points), self.nm), dtype=dt)], dim=1)

    def _collisions(
        self,
        q: torch.Tensor,
        sim: SpaceRobotSim,
        design: torch.Tensor,
        attached: torch.Tensor | None = None,
        clearance: float = 0.0,
        payload_pose: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Collision flag (M,) int32 of the poses ``q`` (M, nq) of ``sim``'s robots (a shape
        closer than ``clearance`` [m] to an obstacle counts as touching it), the payload
        held at ``payload_pose`` (M, 7) in the end effector (default the nominal grasp)."""
        m, S, dev = q.shape[0], self.dtype, self.device
        tf = wp.types.transformation(S)
        qa = wp.from_torch(q.to(dev, self.torch_dtype).contiguous(), dtype=S)
        ua = wp.zeros((m, self.nv), dtype=S, device=dev)
        poses = wp.zeros((m, self.nm + 1), dtype=tf, device=dev)
        ee = wp.zeros(m, dtype=tf, device=dev)
        vel = wp.zeros(m, dtype=wp.types.vector(6, S), device=dev)
        wp.launch(
            self._kin.kinematics_kernel,
            dim=m,
            inputs=[qa, ua, *sim.body_arrays()],
            outputs=[poses, ee, vel],
            device=dev,
        )
        if attached is None:
            attached = torch.full((m,), int(self.task.attached), dtype=torch.int32)
        hit = wp.zeros(m, dtype=wp.int32, device=dev)
        host = self.task.fp.copy()
        host[K.P_REACH] = self._reach_of(design)
        host[K.P_CLEARANCE] = clearance
        wp.launch(
            K.pose_collisions,
            dim=m,
            inputs=[
                poses,
                ee,
                wp.from_torch(attached.to(dev).contiguous()),
                *(
                    self._identity_payload(m)
                    if payload_pose is None
                    else self._pose_arrays(payload_pose)
                ),
                wp.from_torch(design.to(dev, self.torch_dtype).contiguous(), dtype=S),
                K.task_params(host, self.task.ip, S),
                *self._obstacles,
                self.nm,
            ],
            outputs=[hit],
            device=dev,
        )
        return wp.to_torch(hit)

    def _reach_of(self, design: torch.Tensor) -> float:
        """A radius about the base centre that holds every robot of ``design`` (B, D) and its
        payload [m] (the collision kernels' broad phase)."""
        lay = self.layout
        r = (
            0.5 * torch.linalg.norm(design[:, :3], dim=1)
            + design[:, lay.link_lengths].sum(1)
            + self.robot_design.end_effector.height
            + self.cfg.link_radius
        )
        box = self.task.fp[K.P_BOX_C : K.P_BOX_C + 3]
        half = self.task.fp[K.P_BOX_H : K.P_BOX_H + 3]
        return float(r.max()) + float(np.linalg.norm(np.abs(box) + half)) + 0.2

    @property
    def curriculum_scale(self) -> float:
        """The shell's scale now [-]: 1 without ``curriculum``, else from 0.08 up to 1."""
        if not self.cfg.curriculum:
            return 1.0
        f = self._curriculum_level / CURRICULUM_STEPS
        return CURRICULUM_FIRST + (1.0 - CURRICULUM_FIRST) * f

    @property
    def start_radius(self) -> float:
        """The largest shell radius the resets draw now [m] (grows with ``curriculum``)."""
        return self.cfg.start_spec().radius[1] * self.curriculum_scale

    def _shell_rows(self, ids: torch.Tensor) -> torch.Tensor:
        pool = self._pool
        f = self.curriculum_scale
        spec = self.cfg.start_spec()
        lo, hi = spec.radius
        r = pool["radius"]
        eligible = ((r <= hi * f + 1e-9) & (r >= lo * f - 1e-9)).nonzero().squeeze(-1)
        if eligible.numel() == 0:
            eligible = torch.argmin(pool["radius"]).reshape(1)
        pick = eligible[torch.randint(eligible.numel(), (ids.numel(),), generator=self._gen)]
        rot = pool["rot"][pick]
        if spec.curriculum_turn and f < 1.0:
            turn = Rotation.from_rotvec(f * pool["turn"][pick].numpy()).as_matrix()
            rot = torch.as_tensor(turn @ self.task.goal_rot)
        return self._placements(pool["point"][pick], rot, self._design[ids])

    def _mission_rows(self, ids: torch.Tensor) -> torch.Tensor:
        t, cfg, dt, m = self.task, self.cfg, torch.float64, ids.numel()
        rot = torch.as_tensor(t.anchor_rot, dtype=dt).expand(m, 3, 3)
        rows = self._placements(
            torch.as_tensor(t.anchor_point, dtype=dt).expand(m, 3), rot, self._design[ids]
        )
        noise = torch.rand((m, 3 + self.nm), generator=self._gen, dtype=dt) * 2 - 1
        rows[:, :3] += noise[:, :3] * cfg.reset_noise_position
        rows[:, 7:] = (
            torch.as_tensor(t.start_joints, dtype=dt) + noise[:, 3:] * cfg.reset_noise_joint
        )
        return rows

    def _arm_rows(self, ids: torch.Tensor) -> torch.Tensor:
        """``start="arm"``: the base where the arm reaches the target
        (:attr:`TaskGeometry.arm_base`), the arm in the task's start pose (table 3.3), with
        ``reset_noise_joint`` on the joints and ``reset_noise_position`` on the base along
        its x and y axes only: the plane of the pitch joints, where the arm can make up for
        it (along the base's z the arm near its zero pose, stretched along x with its roll
        joints on that axis, is singular)."""
        t, cfg, dt, m = self.task, self.cfg, torch.float64, ids.numel()
        rows = torch.zeros((m, self.nq), dtype=dt)
        rows[:, :7] = torch.as_tensor(t.arm_base, dtype=dt)
        rows[:, 7:] = torch.as_tensor(t.start_joints, dtype=dt)
        noise = torch.rand((m, 3 + self.nm), generator=self._gen, dtype=dt) * 2 - 1
        noise[:, 2] = 0.0
        rot = quat_to_matrix(rows[:1, 3:7])[0]
        rows[:, :3] += (noise[:, :3] @ rot.T) * cfg.reset_noise_position
        rows[:, 7:] += noise[:, 3:] * cfg.reset_noise_joint
        return rows

    @property
    def start_pose(self) -> torch.Tensor:
        """Each env's base pose (7) and joint angles (Nm) at its episode's start, (N, nq)
        [m, quaternion xyzw, rad]: what ``base_position_bound``, ``base_attitude_bound_deg``
        and ``joint_deviation_bound_deg`` measure the deviation from."""
        return self._start_q.clone()

    def deviation(self) -> dict[str, torch.Tensor]:
        """The deviation from :attr:`start_pose` now, (N,) float64 each: ``"base_position"``
        [m], ``"base_attitude"`` [deg] (the angle of the rotation from the start attitude)
        and ``"joint"`` (the largest joint-angle change) [deg]."""
        q = self._state[:, : self.nq].to(torch.float64)
        q0 = self._start_q.to(q.device)
        pos = torch.linalg.vector_norm(q[:, :3] - q0[:, :3], dim=1)
        dot = (q[:, 3:7] * q0[:, 3:7]).sum(1).abs()
        den = torch.linalg.vector_norm(q[:, 3:7], dim=1) * torch.linalg.vector_norm(
            q0[:, 3:7], dim=1
        )
        att = torch.rad2deg(2.0 * torch.acos((dot / den).clamp(max=1.0)))
        joint = torch.rad2deg((q[:, 7:] - q0[:, 7:]).abs().amax(1))
        return {"base_position": pos, "base_attitude": att, "joint": joint}

    def _deviated(self) -> torch.Tensor | None:
        """(N,) bool where a deviation bound of the config is exceeded (None: no bounds)."""
        cfg = self.cfg
        bounds = (
            ("base_position", cfg.base_position_bound),
            ("base_attitude", cfg.base_attitude_bound_deg),
            ("joint", cfg.joint_deviation_bound_deg),
        )
        if all(b is None for _, b in bounds):
            return None
        dev = self.deviation()
        out = torch.zeros(self.num_envs, dtype=torch.bool, device=dev["joint"].device)
        for name, b in bounds:
            if b is not None:
                out |= dev[name] > b
        return out.to(self.device)

    def _sample_initial_state(self) -> None:
        """Place the masked envs' robots (module docstring, "Starts"); shell starts that
        collide for the env's own design are drawn again (up to 10 times)."""
        ids = self._mask.nonzero().squeeze(-1)
        if ids.numel() == 0:
            return
        t = self.task
        if self.cfg.design_low is not None:
            self._design_dirty = True
        self.attached[ids] = int(t.attached)
        self.phase[ids] = 0
        if bool((self._payload_p[ids] != 0).any() or (self._payload_q[ids, :3] != 0).any()):
            self._design_dirty = True  # the last body's mass back to the nominal grasp
        self._payload_p[ids] = 0.0
        self._payload_q[ids] = torch.tensor(
            [0.0, 0.0, 0.0, 1.0], dtype=self.torch_dtype, device=self.device
        )
        self._set_payload_columns(ids, t.attached)
        zeros = torch.zeros((ids.numel(), self.nv), dtype=torch.float64)
        if self.cfg.start == "arm":
            rows = self._arm_rows(ids)
        elif self._pool is None:
            rows = self._mission_rows(ids)
        else:
            rows = self._shell_rows(ids)
            self._bodies()
            todo = torch.arange(ids.numel())
            for _ in range(10):
                full = self._state[:, : self.nq].to("cpu", torch.float64).clone()
                full[ids[todo]] = rows[todo]
                hit = (
                    self._collisions(full, self.sim, self._design, self.attached.cpu())[ids[todo]]
                    .bool()
                    .cpu()
                )
                todo = todo[hit]
                if todo.numel() == 0:
                    break
                rows[todo] = self._shell_rows(ids[todo])
            self.start_collisions += int(todo.numel())
        self._state[ids] = torch.cat([rows, zeros], dim=1).to(self.device, self.torch_dtype)
        self._start_q[ids.cpu()] = self._state[ids, : self.nq].to("cpu", torch.float64)
        self.episode_return[ids] = 0.0

    def _attach(self, ids: torch.Tensor) -> None:
        """Attach the payload in ``ids``: design columns, then ``u+ = D_new^-1 D_old u-`` (a
        perfectly inelastic capture of a payload at rest, which conserves momentum). The
        payload's mass sits where the payload is (the pose the kernel stored at the latch,
        :attr:`payload_pose`)."""
        q = self._state[:, : self.nq].clone()
        d_old = self.sim.mass_matrix(q)[ids].clone()
        self._design_dirty = True
        self._set_payload_columns(ids, True)
        self._bodies()
        d_new = self.sim.mass_matrix(q)[ids]
        u = self._state[ids, self.nq :]
        u_new = torch.linalg.solve(d_new, (d_old @ u.unsqueeze(-1))).squeeze(-1)
        self._state[ids, self.nq :] = u_new
        self._observe()

    def _track_episodes(
        self, done: torch.Tensor, events: torch.Tensor, deviated: torch.Tensor | None = None
    ) -> dict[str, float]:
        """End causes of the finished episodes, the curriculum, and their logs (``deviated``:
        where a deviation bound ended the episode, cause ``"deviation"``)."""
        if bool(done.any()):
            ev = events[done]
            dev = [False] * int(done.sum()) if deviated is None else deviated[done].tolist()
            for row, off in zip(ev.tolist(), dev, strict=True):
                # a collision outranks success (as the kernel's honest success does)
                cause = next(
                    (name for name, flag in zip(_EVENTS, row, strict=True) if flag), "time_limit"
                )
                if row[0] and row[1]:
                    cause = "collision"
                if off and not row[1] and not row[4]:
                    cause = "deviation"
                self.episode_ends.append(cause)
                if self.cfg.curriculum:
                    self._curriculum_window.append(cause == "success")
            if self.cfg.curriculum and len(self._curriculum_window) >= CURRICULUM_WINDOW:
                rate = float(np.mean(self._curriculum_window))
                if rate >= CURRICULUM_THRESHOLD and self._curriculum_level < CURRICULUM_STEPS:
                    self._curriculum_level += 1
                self._curriculum_window.clear()
        ends = list(self.episode_ends)
        causes = _EVENTS + (("deviation",) if deviated is not None else ())
        log = {
            f"/episode_end/{name}": (ends.count(name) / len(ends) if ends else 0.0)
            for name in causes
        }
        log["/curriculum/radius"] = self.start_radius
        return log

    # ------------------------------------------------------------------ public API
    def step(self, actions: torch.Tensor):
        """Advance every env by one control step (no reset; the adapters autoreset).

        Returns:
            ``(observations, reward (N,) float32, terminated (N,) bool, truncated (N,) bool,
            extras)``. ``extras["log"]``: per-term means ``"/reward/<term>"``, the end causes
            of the last 100 episodes ``"/episode_end/<cause>"``, ``"/curriculum/radius"`` and
            the flagged envs ``"/env/nonfinite"``; ``extras["nonfinite"]``: (N,) bool (the
            base class's fault rule: a NaN / inf action or state, or a diverged step);
            ``extras["events"]``: (N, 5) bool (success, collision, actuator_limit,
            time_limit, nonfinite).

        Raises:
            ValueError: ``actions`` is not numeric or has the wrong shape.
        """
        # the base class's fault rule: bad input is an error, a NaN / inf row is flagged
        # (the kernel then keeps that env's state, zeroes its reward and ends its episode)
        a, bad_action = self._sanitize_actions(actions)
        self._action.copy_(a)
        n, dev = self.num_envs, self.device
        bodies = self._bodies()
        self._servo_inertia(self._q_view, bodies, self._arm_inertia_wp, self._free_inertia_wp)
        q, u = self._q_view, self._u_view
        self._bad.copy_(bad_action.to(torch.int32))
        for s in range(self.cfg.substeps):
            qn, un = (self._qa, self._ua) if s % 2 == 0 else (self._qb, self._ub)
            self._actuate(
                q,
                u,
                self._action_wp,
                self._arm_inertia_wp,
                self._free_inertia_wp,
                self._accel_wp,
                self._tau_wp,
            )
            wp.launch(
                self._kin.rk4_step_kernel,
                dim=n,
                inputs=[q, u, self._tau_wp, *bodies[:4], self.sim.dt],
                outputs=[qn, un, self._flags_wp],
                device=dev,
            )
            self._bad.bitwise_or_(self._flags)
            q, u = qn, un
        self._kinematics(q, u, bodies)
        wp.launch(
            K.env_post_step,
            dim=n,
            inputs=[
                q,
                u,
                self._bad_wp,
                self._body_pose,
                self._ee_pose,
                self._ee_vel,
                self._steps_wp,
                self._design_wp,
                self._action_wp,
                self._task_params,
                self._joint_limit,
                self._joint_rate,
                self._scales,
                *self._obstacles,
                self.nm,
            ],
            outputs=[
                self._q_view,
                self._u_view,
                self._attached_wp,
                self._phase_wp,
                self._attach_req_wp,
                self._payload_p_wp,
                self._payload_q_wp,
                self._progress_wp,
                self._obs_wp,
                self._reward_wp,
                self._terminated_wp,
                self._truncated_wp,
                self._terms_wp,
                self._events_wp,
                self._tobs_wp,
            ],
            device=dev,
        )
        if bool(self._attach_req.any()):
            self._attach(self._attach_req.nonzero().squeeze(-1))
        self.episode_length_buf += 1
        events = self._events.to(torch.bool)
        nonfinite = events[:, 4].clone()
        self.nonfinite_count += int(nonfinite.sum())
        rew = self._reward.clone()
        term, trunc = self._terminated.clone(), self._truncated_k.clone()
        deviated = self._deviated()
        if deviated is not None:
            # a deviation bound ends the episode as a failure (penalised like a collision)
            # and outranks a success on the same step
            deviated &= ~nonfinite
            scales = (
                self.cfg.thesis_reward if self.cfg.reward == "thesis" else self.cfg.progress_reward
            )
            lost = deviated & events[:, 0]
            penalty = deviated.float() * float(scales.collision)
            forfeit = lost.float() * float(scales.completion)
            rew -= penalty + forfeit
            # in the per-term log too (the terms add up to the reward)
            self._terms[:, self.reward_terms.index("collision")] -= penalty
            self._terms[:, self.reward_terms.index("completion")] -= forfeit
            events[:, 0] &= ~deviated
            term |= deviated
            trunc &= ~deviated
        self.episode_return += rew
        done = term | trunc
        if bool(done.any()):
            self.completed_returns.extend(self.episode_return[done].tolist())
            self.episode_return[done] = 0.0
        means = self._terms.mean(dim=0)
        log = {f"/reward/{name}": means[k] for k, name in enumerate(self.reward_terms)}
        log[FAULT_LOG_KEY] = float(nonfinite.sum())
        log.update(self._track_episodes(done, events, deviated))
        extras = {"log": log, FAULT_KEY: nonfinite, "events": events.clone()}
        if deviated is not None:
            extras["deviated"] = deviated.clone()
        return self.get_observations(), rew, term, trunc, extras

    def get_observations(self) -> dict[str, torch.Tensor]:
        """The base groups (``policy``, ``critic``, ``design``, ``failure_mask``) and, with
        ``observe_target``, the ``target`` group (N, 6), see the module docstring."""
        obs = super().get_observations()
        if self.cfg.observe_target:
            obs["target"] = self._tobs.clone()
        return obs

    def target_observation(self) -> torch.Tensor:
        """The ``"target"`` group (N, 6) float32: target minus the moving element in world
        [m] (3) and the target interface's axis (3), whether or not it is observed."""
        return self._tobs.clone()

    def task_state(self) -> dict[str, torch.Tensor]:
        """What a controller that knows the robot and the target may use, all (N, ...) float64
        world frame: ``moving`` position (3) [m], ``axis`` (3) and ``velocity`` (3) [m/s] of
        the moving element; ``target`` (3) [m] and ``target_axis`` (3) of the current
        requirement; ``ee_pose`` (7); ``attached`` / ``phase`` (N,) int."""
        self._observe()
        ee = wp.to_torch(self._ee_pose).to(torch.float64)
        vel = wp.to_torch(self._ee_vel).to(torch.float64)
        tobs = self._tobs.to(torch.float64)
        rot = quat_to_matrix(ee[:, 3:])
        t = self.task
        payload = torch.full((self.num_envs,), bool(t.ip[K.I_MOVING]))
        if t.ip[K.I_GRASP_PHASE]:
            payload &= self.phase.cpu().bool()
        # the payload frame: the end-effector frame times the payload's pose in it
        rel_p = self._payload_p.to(rot.device, torch.float64)
        prot = rot @ quat_to_matrix(self._payload_q.to(rot.device, torch.float64))
        conn = torch.as_tensor(t.fp[K.P_CONN_E : K.P_CONN_E + 3], dtype=torch.float64)
        r = (rot @ rel_p.unsqueeze(-1)).squeeze(-1) + prot @ conn
        n_pay = prot @ torch.as_tensor(t.fp[K.P_CONN_N_E : K.P_CONN_N_E + 3], dtype=torch.float64)
        sel = payload.unsqueeze(1)
        p = ee[:, :3] + torch.where(sel, r, torch.zeros_like(r))
        axis = torch.where(sel, n_pay, rot[:, :, 0])
        v = vel[:, 3:] + torch.where(sel, torch.linalg.cross(vel[:, :3], r), torch.zeros_like(r))
        return {
            "moving": p,
            "axis": axis,
            "velocity": v,
            "target": p + tobs[:, :3],
            "target_axis": tobs[:, 3:],
            "ee_pose": ee,
            "attached": self.attached.clone(),
            "phase": self.phase.clone(),
        }

    def pop_completed_returns(self) -> list[float]:
        """Returns of the episodes finished since the last call, and forget them."""
        out = list(self.completed_returns)
        self.completed_returns.clear()
        return out

    def _transition_arrays(self, state: wp.array, action: wp.array, design: wp.array):
        """Differentiable step on fresh arrays: body properties from ``design`` (on the
        tape), the joint servo's arm inertia at ``state`` (on the tape), ``substeps`` times
        actuators + RK4. The grasp is not part of ``P``: the payload is whatever the
        ``design`` rows hold. Not differentiated: torque mode's rate window (a clip), which
        scales with the joints' free inertias."""
        b, dev, S = state.shape[0], self.device, self.dtype
        rg = state.requires_grad or action.requires_grad or design.requires_grad
        q = wp.zeros((b, self.nq), dtype=S, device=dev, requires_grad=rg)
        u = wp.zeros((b, self.nv), dtype=S, device=dev, requires_grad=rg)
        wp.launch(
            K.split_state,
            dim=(b, self.state_dim),
            inputs=[state, self.nq],
            outputs=[q, u],
            device=dev,
        )
        bodies = self.sim.compute_bodies(design)
        rel = self._transition_payload
        com, inertia = self._placed_payload(
            design, bodies, *(self._payload_arrays(b) if rel is None else rel)
        )
        props = [bodies["mass"], com, inertia, bodies["joint_offset"]]
        arm = wp.zeros((b, self.nm, self.nm), dtype=S, device=dev, requires_grad=rg)
        free = wp.zeros((b, self.nm), dtype=S, device=dev)
        self._servo_inertia(q, props, arm, free)
        for _ in range(self.cfg.substeps):
            tau = wp.zeros((b, self.nv), dtype=S, device=dev, requires_grad=rg)
            accel = wp.zeros((b, self.nm), dtype=S, device=dev, requires_grad=rg)
            self._actuate(q, u, action, arm, free, accel, tau)
            qn = wp.zeros((b, self.nq), dtype=S, device=dev, requires_grad=rg)
            un = wp.zeros((b, self.nv), dtype=S, device=dev, requires_grad=rg)
            flags = wp.zeros(b, dtype=wp.int32, device=dev)
            wp.launch(
                self._kin.rk4_step_kernel,
                dim=b,
                inputs=[q, u, tau, *props, self.sim.dt],
                outputs=[qn, un, flags],
                device=dev,
            )
            q, u = qn, un
        out = wp.zeros(state.shape, dtype=S, device=dev, requires_grad=rg)
        wp.launch(
            K.join_state, dim=(b, self.state_dim), inputs=[q, u, self.nq], outputs=[out], device=dev
        )
        return (out,)

    #: The payload pose :meth:`transition` uses (set by it for its launches), or None.
    _transition_payload: tuple[wp.array, wp.array] | None = None

    def transition(
        self,
        state: torch.Tensor,
        action: torch.Tensor,
        design: torch.Tensor,
        context: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """As :meth:`BatchedEnv.transition`; ``context`` ``(B, 9)`` :meth:`step_context` rows
        give each row's payload pose in the end effector (the latch's, columns 2:9; the
        payload columns of ``design`` are the caller's, :meth:`context_design`). Without a
        context (or with the 2 flag columns only) a batch of ``num_envs`` rows uses the
        env's own :attr:`payload_pose`, any other batch the nominal grasp."""
        b = state.shape[0]
        if context is not None and tuple(context.shape) not in ((b, 2), (b, 9)):
            raise ValueError(
                f"context has shape {tuple(context.shape)}; allowed: ({b}, 9) step_context "
                f"rows (or ({b}, 2) flags)"
            )
        self._transition_payload = None if context is None else self._payload_arrays(b, context)
        try:
            return super().transition(state, action, design)
        finally:
            self._transition_payload = None

    # ------------------------------------------------------------------ ORCHID hooks
    #: Columns of :meth:`step_context`.
    context_names = (
        "attached",
        "phase",
        "payload_x",
        "payload_y",
        "payload_z",
        "payload_qx",
        "payload_qy",
        "payload_qz",
        "payload_qw",
    )

    def step_context(self) -> torch.Tensor:
        """What the observation and the dynamics depend on beside ``s`` and the design:
        ``(N, 9)`` in the env dtype, ``[attached, phase]`` (0 or 1 each, see :attr:`attached`
        and :attr:`phase`) and the carried payload's pose in the end effector
        (:attr:`payload_pose`, where the latch holds it).

        ORCHID's :class:`~warp_spacebot.training.orchid.DesignVecEnv` stores it with every
        rollout step (group ``"context"``) so that re-simulated states are observed, and
        stepped (:meth:`transition`), with the payload state of that stored step.
        """
        flags = torch.stack([self.attached, self.phase], dim=1).to(self.torch_dtype)
        return torch.cat([flags, self.payload_pose.to(self.torch_dtype)], dim=1)

    def context_design(self, design: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """Design rows with the payload columns of the stored flags.

        Args:
            design: ``(B, 8 + Nm)`` design rows (:class:`DesignLayout`); differentiable.
            context: ``(B, 9)`` :meth:`step_context` rows (the attached flag is read).

        Returns:
            ``(B, 8 + Nm)``: ``design`` with ``[m_payload, px, py, pz]`` set to the
            sub-mission's payload [kg, m] where ``attached`` is 1 and to 0 elsewhere (as the
            env writes them); differentiable in the other columns.
        """
        lay = self.layout
        t = self.task
        payload = torch.tensor(
            [t.payload_mass, *t.payload_size], dtype=design.dtype, device=design.device
        )
        att = context[:, :1].to(design.dtype)
        return torch.cat([design[:, : lay.payload_mass], att * payload], dim=1)

    def differentiable_observation(
        self,
        state: torch.Tensor,
        design: torch.Tensor | None = None,
        context: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """The observation groups of arbitrary states, differentiable in state and design.

        The same launches as the env's own observation (the articulation's
        ``kinematics_kernel`` on the body properties of ``design``, then
        :func:`~warp_spacebot.kernels.space_robot.observe`), on a tape
        (:func:`warp_spacebot.tape.taped`) and on fresh arrays, so a re-simulated state
        is observed exactly as a rolled-out one.

        Args:
            state: ``(B, nq + nv)`` env dtype.
            design: ``(B, 8 + Nm)`` design rows (payload columns included: they do not enter
                the observation, only the dynamics); default the env's rows (``B = N``).
            context: ``(B, 9)`` :meth:`step_context` rows (the attached flag selects the
                payload frame, the phase the target, the pose where the payload is held; 2
                flag columns only: the pose as :meth:`transition` takes it without one);
                default the sub-mission's start (attached as at reset, phase 0).

        Returns:
            ``{"critic": (B, O), "target": (B, 6)}`` float32 (the env's ``"critic"``
            and ``"target"`` groups; ``"policy"`` is ``"critic"`` with the failure mask).
        """
        b = state.shape[0]
        if design is None:
            if b != self.num_envs:
                raise ValueError(
                    f"design=None needs a batch of num_envs={self.num_envs} "
                    f"states, got {b}; pass the design rows"
                )
            design = self._design
        if state.shape[1] != self.state_dim or design.shape != (b, self.design_dim):
            raise ValueError(
                f"state must be (B, {self.state_dim}) and design (B, "
                f"{self.design_dim}), got {tuple(state.shape)} and "
                f"{tuple(design.shape)}"
            )
        if context is None:
            flags = torch.zeros(b, 2, dtype=torch.int32, device=self.device)
            flags[:, 0] = int(self.task.attached)
        else:
            flags = torch.as_tensor(context, device=self.device).round().to(torch.int32)
        att = wp.from_torch(flags[:, 0].contiguous())
        phase = wp.from_torch(flags[:, 1].contiguous())
        rel = self._payload_arrays(b, context)
        S, dev = self.dtype, self.device

        def fn(s: wp.array, d: wp.array):
            rg = s.requires_grad or d.requires_grad
            q = wp.zeros((b, self.nq), dtype=S, device=dev, requires_grad=rg)
            u = wp.zeros((b, self.nv), dtype=S, device=dev, requires_grad=rg)
            wp.launch(
                K.split_state,
                dim=(b, self.state_dim),
                inputs=[s, self.nq],
                outputs=[q, u],
                device=dev,
            )
            bodies = self.sim.compute_bodies(d)
            tf = wp.types.transformation(S)
            poses = wp.zeros((b, self.nm + 1), dtype=tf, device=dev, requires_grad=rg)
            ee = wp.zeros(b, dtype=tf, device=dev, requires_grad=rg)
            ee_vel = wp.zeros(b, dtype=wp.types.vector(6, S), device=dev, requires_grad=rg)
            wp.launch(
                self._kin.kinematics_kernel,
                dim=b,
                inputs=[
                    q,
                    u,
                    bodies["mass"],
                    bodies["com"],
                    bodies["inertia"],
                    bodies["joint_offset"],
                    bodies["ee_offset"],
                ],
                outputs=[poses, ee, ee_vel],
                device=dev,
            )
            obs = wp.zeros((b, self.obs_dim), dtype=wp.float32, device=dev, requires_grad=rg)
            tobs = wp.zeros((b, 6), dtype=wp.float32, device=dev, requires_grad=rg)
            progress = wp.zeros((b, 3), dtype=wp.float32, device=dev)
            wp.launch(
                K.observe,
                dim=b,
                inputs=[q, u, ee, ee_vel, att, *rel, phase, self._task_params, self.nm],
                outputs=[obs, tobs, progress],
                device=dev,
            )
            return obs, tobs

        obs, tobs = taped(
            fn, state.to(self.torch_dtype).contiguous(), design.to(self.torch_dtype).contiguous()
        )
        return {"critic": obs, "target": tobs}

    def end_effector_pose(self) -> torch.Tensor:
        """World pose of every env's end-effector face (N, 7): position [m], quaternion xyzw."""
        self._observe()
        return wp.to_torch(self._ee_pose).clone()

    def momentum(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Linear momentum [N s] and angular momentum about the world origin [N m s], (N, 3)
        each, of the robot including an attached payload.

        About a fixed point (not the system COM, which jumps when a payload is attached), so
        that the momentum of robot + payload at rest can be compared across a grasp.
        """
        self._bodies()
        q, u = self._state[:, : self.nq].clone(), self._state[:, self.nq :].clone()
        P, H = self.sim.momentum(q, u)
        com = self.sim.system_com(q)
        return P.clone(), H + torch.linalg.cross(com, P)


# ---------------------------------------------------------------------------------------------
# Registry (the train config lives in the training layer, referenced by name)
# ---------------------------------------------------------------------------------------------


def arm_task_config(mission: str, sub_mission: str, **overrides: Any) -> SpaceRobotConfig:
    """The config of ``space-robot/<mission>/<sub-mission>-arm`` (a grasp or a fine
    manipulation done by the arm, table 3.2): ``start="arm"`` (table 3.3's arm pose, the base
    placed so that the arm reaches the target,
    :func:`~warp_spacebot.envs.space_robot_task.arm_task_poses`), the base free-floating and
    held within :data:`~warp_spacebot.envs.space_robot_task.ARM_TASK_DEFAULTS`' bounds
    (0.02 m, 2 deg), starts drawn within 0.03 rad per joint of the table's pose (the base
    exactly where the table's goal pose reaches the target), episodes of 80 s; ``overrides``
    replace fields."""
    spec = ARM_TASK_DEFAULTS
    fields = dict(
        mission=mission,
        sub_mission=sub_mission,
        start="arm",
        base_position_bound=spec.base_position_bound,
        base_attitude_bound_deg=spec.base_attitude_bound_deg,
        reset_noise_joint=spec.joint_noise,
        reset_noise_position=spec.base_noise,
        **REGISTRY_OVERRIDES.get(sub_mission, {}),
    )
    cfg = SpaceRobotConfig(**{**fields, **overrides})
    if "max_episode_steps" not in overrides:
        steps = math.ceil(spec.episode_time / cfg.control_period - 1e-9)
        cfg = dataclasses.replace(cfg, max_episode_steps=steps)
    return cfg


def _register() -> None:
    from warp_spacebot.envs.registry import names, register_task
    from warp_spacebot.missions import MISSION_NAMES

    known = set(names())
    for mission in MISSION_NAMES:
        for key in SUB_MISSION_KEYS:
            name = task_name(mission, key)
            if name in known:
                continue
            register_task(
                name,
                SpaceRobotEnv,
                (
                    lambda m=mission, k=key: SpaceRobotConfig(
                        mission=m, sub_mission=k, **REGISTRY_OVERRIDES.get(k, {})
                    )
                ),
                "warp_spacebot.training.ppo:space_robot_ppo",
                f"space robot, {mission} mission, sub-mission {key} (thesis sec. 5.2.1)",
            )
        for key in ARM_TASKS:
            name = task_name(mission, f"{key}-arm")
            if name in known:
                continue
            register_task(
                name,
                SpaceRobotEnv,
                lambda m=mission, k=key: arm_task_config(m, k),
                "warp_spacebot.training.ppo:space_robot_ppo",
                f"space robot, {mission} mission, {key} by the arm with a stable base "
                "(table 3.3 poses, base-deviation bound; not yet the default)",
            )


_register()

# MissionRunner lives in its own module; re-exported here, where it always was.
from warp_spacebot.envs.mission_runner import MissionReport, MissionRunner  # noqa: E402
