"""The batched space-robot environment of the assembly sub-missions (thesis sec. 3.2.4, 5.2.1).

:class:`SpaceRobotEnv` is a :class:`~warp_spacebot.envs.base.BatchedEnv`: ``num_envs`` robots
of one joint count, each with its own design row, all running one sub-mission (task +
payload + requirement, table 3.1) of one mission (:mod:`warp_spacebot.missions`). The world
frame is the telescope frame of :mod:`warp_spacebot.telescope`.

**State** ``(N, nq + nv)``: ``[q, u]`` of the dynamics core (:mod:`warp_spacebot.sim`): base
position [m], base quaternion (x, y, z, w), joint angles [rad]; base COM velocity in world
[m/s], base angular velocity in the base frame [rad/s], joint rates [rad/s]. The grasp state
(payload attached or not) is part of the env (:attr:`SpaceRobotEnv.attached`), not of ``s``.

**Design** ``(N, 8 + Nm)``: :class:`~warp_spacebot.sim.DesignLayout`
``[dx, dy, dz [m], m_sc [kg], l_1..l_Nm [m], m_payload [kg], px, py, pz [m]]``. The payload
columns belong to the env: it writes the sub-mission's payload there while the payload is
attached and zeros otherwise, so attaching a payload changes the dynamics.

**Observation** ``"policy"``/``"critic"`` (2N + 10, N = 6 + Nm), float32, thesis layout:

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

The payload entries are zero in sub-missions without payload (table 5.4: relocate, none).
The sub-mission target is not in the thesis layout; it is offered as the separate group
``"target"`` (6: target minus the moving element in world [m], target interface axis), off by
default: ``observe_target=True`` adds it to the observation dict (then name it in the PPO
config's ``actor_obs_groups``); :meth:`SpaceRobotEnv.target_observation` reads it any time.
``"design"`` and ``"failure_mask"`` as in the base class.

**Action** ``(N,)`` per env in [-1, 1] (clipped), one per DOF, scaled by
:class:`~warp_spacebot.design.ActuatorLimits` (``cfg.actuator_limits``): thrusters (base
force along the base axes, ``base_force`` [N]), reaction wheels (base torque, ``base_torque``
[N m]), joint motors (``joint_torque`` [N m]); see :mod:`warp_spacebot.kernels.space_robot`.

**Reward** (sec. 3.2.4, each a named ``@wp.func``, scales in :class:`RewardScales`, per-term
batch means in ``extras["log"]["/reward/<term>"]``): every step minus the distance [m]
between the moving element (the end-effector face, or the payload's connecting iSSI once
the payload is carried) and the target; +1000 on completing the requirement (the episode
terminates); -30 for exceeding the actuator limits; -30 for any collision; -30 when the time
limit (200 steps) is reached without completion; at the final step of every episode minus
the base's linear speed [m/s]. "Exceeding the actuator limits" means here: an arm joint
leaves its position range ``|theta| > joint_limit`` (170 deg) or its motor's speed rating
``|theta_dot| > max_joint_rate``. Commands themselves cannot exceed the torque limits (they
are clipped to [-1, 1] before scaling), so a saturated command is not a violation. Collisions
and limit violations terminate the episode by default (``terminate_on_*``); with
termination off they are penalised on every step they last.

**Sub-missions** (registry keys; the data is :func:`warp_spacebot.missions.build_missions`):

* ``relocate`` (relocate, none, move within): the arm in its zero pose, the end effector
  starts at the stand-off of the hub's robot dock, facing the dock, and must come within
  ``tolerance`` of the stand-off in front of the payload's grasp iSSI.
* ``grasp`` (grasp + disconnect): table 3.2/3.3: the base sits where the zero-pose arm
  mates the grasp iSSI and the arm starts in table 3.3's grasp start pose. Phase 0: connect
  the end-effector iSSI to the grasp iSSI (table A.1: 3 mm, 15 deg, speed below
  ``speed_tolerance``); the payload is then attached with a momentum-conserving
  (perfectly inelastic) velocity update ``u+ = D_new^-1 D_old u-``. Phase 1: the
  sub-mission's own requirement, pull the payload's connecting iSSI more than the disconnect
  distance (0.1 m) off its port.
* ``relocate-payload`` (relocate, payload, move within): the payload starts 0.1 m off the
  port; its connecting iSSI must reach the stand-off of the destination.
* ``fine-manipulation`` (fine manipulation, payload, connect): from the stand-off, connect the
  payload's iSSI to the destination within the table A.1 tolerances.

The robot's start pose is derived from the sub-mission's start condition and the env's own
design (per env): the base is placed so that the zero-pose arm puts the moving element at
its start point, facing its interface. ``start_distance`` moves that start point onto the
line to the target (the mission distances are several metres; with the default 5 N thrusters
and 2 s episodes a relocation covers about 0.25 m).

Non-finite states (or a speed above 1e4 m/s or rad/s, a blown-up integration) terminate
the env (its previous state is kept, its reward is 0), are flagged in
``extras["nonfinite"]`` and counted in :attr:`SpaceRobotEnv.nonfinite_count`; the adapters
reset it like any finished env; the other envs are untouched.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import warp as wp

from warp_spacebot import telescope as tel
from warp_spacebot.autograd import taped
from warp_spacebot.design import ActuatorLimits, RobotDesign
from warp_spacebot.envs.base import BatchedEnv, EnvConfig, _is_finite_number, check_field
from warp_spacebot.kernels import space_robot as K
from warp_spacebot.missions import Requirement, Task, build_missions, table_3_3_poses
from warp_spacebot.missions.designs import TADAH_FINAL
from warp_spacebot.missions.missions import ISSI_ANGLE_TOLERANCE_DEG, ISSI_AXIAL_TOLERANCE
from warp_spacebot.sim import DesignLayout, SpaceRobotSim

__all__ = [
    "SUB_MISSION_KEYS",
    "RewardScales",
    "SpaceRobotConfig",
    "SpaceRobotEnv",
    "MissionRunner",
    "MissionReport",
    "default_design",
    "task_name",
]

#: Registry key -> index of the sub-mission in every mission (table 5.4 order).
SUB_MISSION_KEYS: dict[str, int] = {
    "relocate": 0, "grasp": 1, "relocate-payload": 2, "fine-manipulation": 3,
}
_EVENTS = ("success", "collision", "actuator_limit", "time_limit", "nonfinite")
#: End-effector frame in the frame of the interface it mates (x_ee = -z, y_ee = y, z_ee = x).
_MATE = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def task_name(mission: str, sub_mission: str) -> str:
    """Registry name ``space-robot/<mission>/<sub-mission>``, e.g.
    ``space-robot/inner-bp/grasp``."""
    return f"space-robot/{mission.replace('_', '-')}/{sub_mission}"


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
    """Scales of the reward terms of sec. 3.2.4 (the thesis values are the defaults)."""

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
        """The scales in :data:`warp_spacebot.kernels.space_robot.REWARD_TERMS` order."""
        return np.array([getattr(self, n) for n in K.REWARD_TERMS], dtype=np.float32)


@dataclass(frozen=True, kw_only=True)
class SpaceRobotConfig(EnvConfig):
    """One sub-mission of one mission; defaults are the thesis's (sec. 3.2.4)."""

    max_episode_steps: int = 200
    """Time limit [steps] (sec. 3.2.4: 200 steps of 0.01 s)."""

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

    substeps: int = 1
    """RK4 steps per env step (control period ``substeps * dt``); the thesis uses 1."""

    actuator_limits: ActuatorLimits = field(default_factory=ActuatorLimits)
    """Thruster force [N], reaction-wheel torque [N m], joint torque [N m] at |a| = 1."""

    joint_limit: float = math.radians(170.0)
    """Arm joint position limit [rad] (the design's documented default)."""

    max_joint_rate: float = 2.0
    """Arm joint speed rating [rad/s] (ours; the thesis gives none)."""

    link_radius: float = 0.025
    """Link capsule radius [m] (the link tube's outer radius)."""

    tolerance: float | None = None
    """Move-within / disconnect distance [m]; default the sub-mission's (0.05 m / 0.1 m)."""

    axial_tolerance: float = ISSI_AXIAL_TOLERANCE
    """iSSI connection: distance between the interface centres [m] (table A.1: 3 mm)."""

    angle_tolerance_deg: float = ISSI_ANGLE_TOLERANCE_DEG
    """iSSI connection: angle between the axes [deg] (table A.1: 15 deg)."""

    speed_tolerance: float = 0.05
    """iSSI connection: largest speed of the moving interface [m/s] (ours)."""

    terminate_on_collision: bool = True
    """End the episode on a collision."""

    terminate_on_actuator_limit: bool = True
    """End the episode when the actuator limits are exceeded."""

    reward: RewardScales = field(default_factory=RewardScales)
    """Reward scales."""

    start_distance: float | None = None
    """Start the moving element this far [m] from the target on the line to the mission's
    start point (not for ``grasp``); ``None``: the mission's start point."""

    reset_noise_position: float = 0.01
    """Uniform noise on the base start position per axis [m]."""

    reset_noise_joint: float = 0.01
    """Uniform noise on the start joint angles [rad]."""

    observe_target: bool = False
    """Add the ``"target"`` observation group (not in the thesis layout, module docstring)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        from warp_spacebot.missions import MISSION_NAMES

        mission = str(self.mission).replace("-", "_")
        check_field(self, "mission", mission in MISSION_NAMES, f"one of {MISSION_NAMES}")
        names = {"relocate_to_payload": "relocate", "grasp_payload": "grasp",
                 "relocate_payload": "relocate-payload", "connect_payload": "fine-manipulation"}
        sub = names.get(self.sub_mission, self.sub_mission)
        check_field(self, "sub_mission", sub in SUB_MISSION_KEYS,
                    f"one of {tuple(SUB_MISSION_KEYS)} (or {tuple(names)})")
        object.__setattr__(self, "mission", mission)
        object.__setattr__(self, "sub_mission", sub)
        check_field(self, "design", self.design is None or isinstance(self.design, RobotDesign),
                    "None or a RobotDesign")
        # nm stays as given (None: follow the design), so that replace(design=...) works
        if self.design is None:
            check_field(self, "nm", self.nm is None or (isinstance(self.nm, int)
                                                         and 5 <= self.nm <= 7),
                        "None, 5, 6 or 7 (the default designs)")
        else:
            check_field(self, "nm", self.nm is None or self.nm == self.design.nm,
                        f"None or the joint count of design ({self.design.nm})")
        for name in ("dt", "joint_limit", "max_joint_rate", "link_radius", "axial_tolerance",
                     "angle_tolerance_deg", "speed_tolerance"):
            v = getattr(self, name)
            check_field(self, name, _is_finite_number(v) and v > 0, "a finite number > 0")
        check_field(self, "angle_tolerance_deg", self.angle_tolerance_deg < 180, "< 180")
        check_field(self, "substeps", isinstance(self.substeps, int) and self.substeps >= 1,
                    "an int >= 1")
        for name in ("reset_noise_position", "reset_noise_joint"):
            v = getattr(self, name)
            check_field(self, name, _is_finite_number(v) and v >= 0, "a finite number >= 0")
        for name in ("tolerance", "start_distance"):
            v = getattr(self, name)
            check_field(self, name, v is None or (_is_finite_number(v) and v > 0),
                        "None or a finite number > 0")
        check_field(self, "start_distance", self.start_distance is None or sub != "grasp",
                    "None for the grasp sub-mission (its start is the table 3.3 arm pose)")
        for name in ("terminate_on_collision", "terminate_on_actuator_limit", "observe_target"):
            check_field(self, name, isinstance(getattr(self, name), bool), "True or False")
        check_field(self, "actuator_limits", isinstance(self.actuator_limits, ActuatorLimits),
                    "an ActuatorLimits")
        check_field(self, "reward", isinstance(self.reward, RewardScales), "a RewardScales")
        for f in dataclasses.fields(RewardScales):
            v = getattr(self.reward, f.name)
            check_field(self, "reward", _is_finite_number(v) and v >= 0,
                        f"finite scales >= 0 (got {f.name}={v!r})")

    def resolved_design(self) -> RobotDesign:
        """``design`` or the mission's default design with ``nm`` joints (default 5)."""
        if self.design is not None:
            return self.design
        return default_design(self.mission, 5 if self.nm is None else self.nm)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit vector ``a`` onto unit vector ``b`` (3, 3)."""
    v, c = np.cross(a, b), float(a @ b)
    if c < -1.0 + 1e-12:  # opposite: half turn about any perpendicular axis
        p = np.cross(a, [1.0, 0.0, 0.0])
        p = p if np.linalg.norm(p) > 1e-6 else np.cross(a, [0.0, 1.0, 0.0])
        p = _unit(p)
        return 2.0 * np.outer(p, p) - np.eye(3)
    s = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + s + s @ s / (1.0 + c)


def _cargo_points(part: tel.Part) -> np.ndarray:
    """World points (P, 3) whose bounding box is the stowed cargo's collision box.

    A BP bundle is its box. A PM sub-assembly is its mirror plates only (front face to plate
    rear): the space between the plates and the back-plane mating plane holds just the thin
    support columns, and that is where the grasp iSSI sits and the end effector reaches."""
    if part.kind == "bp_module_stowed":
        h = 0.5 * np.asarray(tel.BP_STOWED_SIZE_OURS)
        corners = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * h
        return part.to_world(corners)
    n = 3 if part.kind == "pm_subassembly_3" else 4
    lay = tel.subassembly_local_layout(n)
    hexv = tel.hexagon_vertices(tel.SEGMENT_FLAT_TO_FLAT, lay["segment_angle"])
    pts = [np.r_[c[:2] + v, z] for c in lay["segments"] for v in hexv
           for z in (tel.Z_PM, tel.Z_SEGMENT_REAR)]
    return part.to_world(np.asarray(pts))


@dataclass(frozen=True)
class _Task:
    """Everything the kernels and the reset need about one sub-mission (numpy, float64)."""

    fp: np.ndarray
    ip: np.ndarray
    anchor_rot: np.ndarray  # ee orientation at the start (3, 3)
    anchor_point: np.ndarray  # where the moving element starts (3,)
    anchor_offset: np.ndarray  # moving element in the ee frame (3,)
    start_joints: np.ndarray  # (Nm,)
    attached: bool
    payload_mass: float
    payload_size: tuple[float, float, float]
    obstacles: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]


def _build_task(cfg: SpaceRobotConfig, design: RobotDesign) -> _Task:
    telescope = tel.build_telescope()
    mission = build_missions(telescope)[cfg.mission]
    k = SUB_MISSION_KEYS[cfg.sub_mission]
    subs = mission.sub_missions
    sub = subs[k]
    I = telescope.interfaces  # noqa: E741
    grasp = I[subs[0].interfaces[1]]
    conn, port = I[subs[1].interfaces[0]], I[subs[1].interfaces[1]]
    dest = I[subs[3].interfaces[1]]
    cargo = telescope.parts[mission.payload_source]
    spec = subs[1].payload_spec()

    R_stow = tel.quat_to_matrix(grasp.quat) @ _MATE  # ee frame when latched on the grasp iSSI
    p_stow = np.asarray(grasp.position)
    c_conn = R_stow.T @ (np.asarray(conn.position) - p_stow)
    n_conn = R_stow.T @ conn.normal
    local = (_cargo_points(cargo) - p_stow) @ R_stow
    box_c, box_h = 0.5 * (local.max(0) + local.min(0)), 0.5 * (local.max(0) - local.min(0))

    tol = cfg.tolerance if cfg.tolerance is not None else sub.tolerance
    fp = np.zeros(K.NUM_FLOAT_PARAMS)
    ip = np.zeros(K.NUM_INT_PARAMS, dtype=np.int32)
    put = lambda i, v: fp.__setitem__(slice(i, i + len(v)), v)  # noqa: E731
    put(K.P_TARGET, sub.target_position)
    put(K.P_TARGET_N, sub.target_normal)
    put(K.P_GRASP, grasp.position)
    put(K.P_GRASP_N, grasp.normal)
    put(K.P_PORT, port.position)
    put(K.P_PORT_N, port.normal)
    put(K.P_CONN_E, c_conn)
    put(K.P_CONN_N_E, n_conn)
    put(K.P_BOX_C, box_c)
    put(K.P_BOX_H, box_h)
    put(K.P_STOW_P, p_stow)
    put(K.P_STOW_Q, tel.quat_from_matrix(R_stow))
    fp[K.P_TOL] = tol
    fp[K.P_AXIAL] = cfg.axial_tolerance
    fp[K.P_COS_ANGLE] = math.cos(math.radians(cfg.angle_tolerance_deg))
    fp[K.P_SPEED] = cfg.speed_tolerance
    fp[K.P_LINK_R] = cfg.link_radius
    fp[K.P_MASS] = spec.mass
    put(K.P_SIZE, spec.box_size)
    fp[K.P_JOINT_LIMIT] = cfg.joint_limit
    fp[K.P_JOINT_RATE] = cfg.max_joint_rate
    put(K.P_DISC_TARGET, np.asarray(port.position) + (tol + 0.02) * port.normal)
    ip[K.I_REQUIREMENT] = {Requirement.MOVE_WITHIN: 0, Requirement.CONNECT_ISSI: 1,
                           Requirement.DISCONNECT_ISSI: 2}[sub.requirement]
    ip[K.I_GRASP_PHASE] = int(sub.task is Task.GRASP)
    moving_payload = sub.interfaces[0] != "end_effector"
    ip[K.I_MOVING] = int(moving_payload)
    # relocate_to_payload carries nothing (table 5.4); the cargo still sits on its satellite
    has_payload = sub.payload.value != "none"
    ip[K.I_HAS_PAYLOAD] = int(has_payload)
    ip[K.I_TERM_COLLISION] = int(cfg.terminate_on_collision)
    ip[K.I_TERM_LIMIT] = int(cfg.terminate_on_actuator_limit)
    ip[K.I_MAX_STEPS] = cfg.max_episode_steps

    # start: moving element, its orientation and the arm pose (module docstring)
    nm = design.nm
    start_joints = np.zeros(nm)
    if sub.task is Task.GRASP:
        if 5 <= nm <= 7:  # table 3.3 covers 5, 6 and 7 joints; other arms start at zero
            start_joints = table_3_3_poses(Task.GRASP, nm)[0][6:]
        anchor_rot, anchor_point, offset = R_stow, p_stow, np.zeros(3)
    elif k == 3:  # connect: payload iSSI facing the destination
        anchor_rot = _align(R_stow @ n_conn, -dest.normal) @ R_stow
        anchor_point, offset = np.asarray(sub.start.moving_position), c_conn
    elif k == 0:  # waiting at the hub's robot dock: the end effector faces the dock iSSI
        dock = I[sub.start.end_effector_at]
        anchor_rot = tel.quat_to_matrix(dock.quat) @ _MATE
        anchor_point, offset = np.asarray(sub.start.moving_position), np.zeros(3)
    else:
        anchor_rot = R_stow
        anchor_point = np.asarray(sub.start.moving_position)
        offset = c_conn if moving_payload else np.zeros(3)
    if cfg.start_distance is not None:
        target = np.asarray(sub.target_position)
        anchor_point = target + cfg.start_distance * _unit(anchor_point - target)

    # obstacles near the task: both transport satellites, the hub, the assembled BP modules
    obstacles = []
    for part in telescope.parts.values():
        R = tel.quat_to_matrix(part.quat)
        if part.kind == "transport_satellite":
            obstacles.append((0, np.asarray(part.position), R,
                              0.5 * np.asarray(tel.SATELLITE_SIZE_OURS)))
        elif part.kind == "hub" or (part.kind == "bp_module"
                                    and part.id in mission.assembled_before):
            depth = tel.HUB_DEPTH_OURS if part.kind == "hub" else tel.BP_DEPTH
            centre = np.asarray(part.position) + R @ np.array([0.0, 0.0, -0.5 * depth])
            obstacles.append((1, centre, R, np.array([0.5 * tel.BP_FLAT_TO_FLAT, 0.0,
                                                      0.5 * depth])))
    # keep those within NEAR_TASK_OURS of the start or the target (the kernels' broad phase
    # then skips the ones away from each robot at every step)
    here = np.stack([anchor_point, np.asarray(sub.target_position)])
    near = [o for o in obstacles
            if np.min(np.linalg.norm(here - o[1], axis=1)) < NEAR_TASK_OURS + _bound(o)]
    if len(near) > 31:
        raise ValueError(f"{len(near)} obstacles near the task: the kernels handle at most 31")
    return _Task(fp, ip, anchor_rot, anchor_point, offset, np.asarray(start_joints, float),
                 attached=has_payload and sub.task is not Task.GRASP, payload_mass=spec.mass,
                 payload_size=tuple(spec.box_size), obstacles=near)


#: Obstacles farther than this from a sub-mission's start and target are left out [m] (ours).
NEAR_TASK_OURS = 8.0


def _bound(obstacle) -> float:
    """Bounding-sphere radius [m] of an obstacle ``(kind, centre, rot, half)``."""
    kind, _, _, h = obstacle
    if kind == 0:  # box
        return float(np.linalg.norm(h))
    return float(math.hypot(h[0] / math.cos(math.pi / 6), h[2]))  # hexagonal prism


class _Call:
    """A recorded-command stand-in: ``launch()`` calls a Python function (the base class
    calls ``self._observe_cmd.launch()`` after resets and ``set_state``)."""

    def __init__(self, fn: Callable[[], None]):
        self.launch = fn


class SpaceRobotEnv(BatchedEnv):
    """Batched free-flying space robot on one assembly sub-mission (module docstring).

    Attributes (besides :class:`BatchedEnv`'s):
        sim: The :class:`~warp_spacebot.sim.SpaceRobotSim` whose kernels and body
            properties the env uses (its own state arrays are not used).
        nm, nq, nv: Joint count and state widths.
        attached: ``(N,)`` int32 view, 1 where the payload is rigidly attached.
        phase: ``(N,)`` int32 view, 1 once a grasp sub-mission has latched (0 before).
        nonfinite_count: Number of env-steps that produced a non-finite state so far.
        episode_return: ``(N,)`` float32 return of the running episode.
        completed_returns: Returns of the episodes finished since the last
            :meth:`pop_completed_returns` (a deque of floats, the latest 100 000).
    """

    cfg_class = SpaceRobotConfig

    def __init__(self, cfg: SpaceRobotConfig | None = None, **overrides: Any) -> None:
        cfg = SpaceRobotConfig(**overrides) if cfg is None else (
            dataclasses.replace(cfg, **overrides) if overrides else cfg)
        if not isinstance(cfg, SpaceRobotConfig):
            raise TypeError(f"SpaceRobotEnv needs a SpaceRobotConfig, got {type(cfg).__name__}")
        self.robot_design = cfg.resolved_design()
        self.nm = self.robot_design.nm
        self.nq, self.nv = 7 + self.nm, 6 + self.nm
        self.layout = DesignLayout(self.nm)
        n = self.nv
        self.state_names = (
            ("x", "y", "z", "qx", "qy", "qz", "qw") + tuple(f"theta{j + 1}" for j in range(self.nm))
            + ("vx", "vy", "vz", "wx", "wy", "wz") + tuple(f"dtheta{j + 1}" for j in range(self.nm))
        )
        self.design_names = tuple(self.layout.names())
        self.observation_names = (
            ("x", "y", "z", "alpha", "beta", "gamma") + self.state_names[7:self.nq]
            + self.state_names[self.nq:]
            + ("payload_x", "payload_y", "payload_z", "payload_alpha", "payload_beta",
               "payload_gamma", "payload_sx", "payload_sy", "payload_sz", "payload_mass")
        )
        assert len(self.observation_names) == 2 * n + 10
        self.reward_terms = K.REWARD_TERMS
        self.task = _build_task(cfg, self.robot_design)
        self.nonfinite_count = 0
        self.completed_returns: collections.deque[float] = collections.deque(maxlen=100_000)
        super().__init__(cfg)

    # ------------------------------------------------------------------ BatchedEnv hooks
    def _make_spaces(self):
        n = self.nv
        obs = gym.spaces.Box(-np.inf, np.inf, (2 * n + 10,), np.float32)
        act = gym.spaces.Box(-1.0, 1.0, (n,), np.float32)
        return obs, act

    def default_design(self) -> np.ndarray:
        """The config's design packed in :class:`DesignLayout` order, payload columns 0."""
        d = self.layout.pack(self.robot_design.replace(payload=type(self.robot_design.payload)()))
        return d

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
                raise ValueError(f"SpaceRobotEnv design column {name!r} got {float(v[row])!r} "
                                 f"in row {row}; allowed: {rule}")

    def _build_launches(self) -> None:
        cfg, n, S = self.cfg, self.num_envs, self.dtype
        self.sim = SpaceRobotSim(self.robot_design, num_envs=n, device=self.device, dt=cfg.dt,
                                 dtype=cfg.dtype)
        self._kin = self.sim.kernels
        self._q_view = wp.from_torch(self._state[:, :self.nq], dtype=S)
        self._u_view = wp.from_torch(self._state[:, self.nq:], dtype=S)
        self._tau_wp = wp.zeros((n, self.nv), dtype=S, device=self.device)
        self._qn = wp.zeros((n, self.nq), dtype=S, device=self.device)
        self._un = wp.zeros((n, self.nv), dtype=S, device=self.device)
        self._flags = wp.zeros(n, dtype=wp.int32, device=self.device)
        tf = wp.types.transformation(S)
        self._body_pose = wp.zeros((n, self.nm + 1), dtype=tf, device=self.device)
        self._ee_pose = wp.zeros(n, dtype=tf, device=self.device)
        self._ee_vel = wp.zeros(n, dtype=wp.types.vector(6, S), device=self.device)
        self._attached_wp, self.attached = self._alloc((n,), wp.int32)
        self._phase_wp, self.phase = self._alloc((n,), wp.int32)
        self._attach_req_wp, self._attach_req = self._alloc((n,), wp.int32)
        self._truncated_wp, self._truncated_k = self._alloc((n,), wp.bool)
        self._events_wp, self._events = self._alloc((n, len(_EVENTS)), wp.int32)
        self._tobs_wp, self._tobs = self._alloc((n, 6), wp.float32)
        self._fp = self._const(self.task.fp)
        self._ip = wp.array(self.task.ip, dtype=wp.int32, device=self.device)
        self._scales = wp.array(cfg.reward.as_array(), dtype=wp.float32, device=self.device)
        lim = cfg.actuator_limits
        self._limits = self._const([lim.base_force, lim.base_torque, lim.joint_torque])
        v3, m33 = wp.types.vector(3, S), wp.types.matrix((3, 3), S)
        obs = self.task.obstacles
        self._obs_kind = wp.array([o[0] for o in obs], dtype=wp.int32, device=self.device)
        self._obs_pos = wp.array([o[1] for o in obs], dtype=v3, device=self.device)
        self._obs_rot = wp.array([o[2] for o in obs], dtype=m33, device=self.device)
        self._obs_half = wp.array([o[3] for o in obs], dtype=v3, device=self.device)
        self._obs_bound = wp.array([_bound(o) for o in obs], dtype=S, device=self.device)
        self._steps_wp = wp.from_torch(self.episode_length_buf, dtype=wp.int64)
        self.episode_return = torch.zeros(n, dtype=torch.float32, device=self.device)
        self._gen = torch.Generator(device="cpu")
        self._design_dirty = True
        self._observe_cmd = _Call(self._observe)

    # ------------------------------------------------------------------ internals
    def _bodies(self) -> list[wp.array]:
        if self._design_dirty:
            self.sim.set_design_vector(self._design)
            host = self.task.fp.copy()
            host[K.P_REACH] = self._reach()  # broad-phase radius of the new designs
            wp.copy(self._fp, self._const(host))
            self._design_dirty = False
        return self.sim.body_arrays()

    def _reach(self) -> float:
        """A radius about the base centre that holds the robot and its payload [m]."""
        d = self._design
        lay = self.layout
        r = (0.5 * torch.linalg.norm(d[:, :3], dim=1) + d[:, lay.link_lengths].sum(1)
             + self.robot_design.end_effector.height + self.cfg.link_radius)
        box = self.task.fp[K.P_BOX_C:K.P_BOX_C + 3]
        half = self.task.fp[K.P_BOX_H:K.P_BOX_H + 3]
        return float(r.max()) + float(np.linalg.norm(np.abs(box) + half)) + 0.2

    def _kinematics(self, q: wp.array, u: wp.array, bodies: list[wp.array]) -> None:
        wp.launch(self._kin.kinematics_kernel, dim=self.num_envs,
                  inputs=[q, u, *bodies], outputs=[self._body_pose, self._ee_pose, self._ee_vel],
                  device=self.device)

    def _observe(self) -> None:
        self._kinematics(self._q_view, self._u_view, self._bodies())
        wp.launch(K.observe, dim=self.num_envs,
                  inputs=[self._q_view, self._u_view, self._ee_pose, self._ee_vel,
                          self._attached_wp, self._phase_wp, self._fp, self._ip, self.nm],
                  outputs=[self._obs_wp, self._tobs_wp], device=self.device)

    def seed(self, seed: int) -> None:
        """Re-seed the Warp RNG streams (design sampling) and the reset-noise generator."""
        super().seed(seed)
        if hasattr(self, "_gen"):
            self._gen.manual_seed(int(seed))

    def set_design(self, design: Any, env_ids=None) -> None:
        """As :meth:`BatchedEnv.set_design`; the payload columns are the env's (reset)."""
        super().set_design(design, env_ids)
        self._design_dirty = True

    def _set_payload_columns(self, ids: torch.Tensor, attached: bool) -> None:
        lay = self.layout
        t = self.task
        if attached:
            vals = torch.tensor([t.payload_mass, *t.payload_size], dtype=self.torch_dtype,
                                device=self.device)
        else:
            vals = torch.zeros(4, dtype=self.torch_dtype, device=self.device)
        cols = torch.tensor([lay.payload_mass, *range(lay.payload_size.start,
                                                      lay.payload_size.stop)], device=self.device)
        if bool((self._design[ids.unsqueeze(1), cols] != vals).any()):
            self._design[ids.unsqueeze(1), cols] = vals  # the body properties are recomputed
            self._design_dirty = True

    def _sample_initial_state(self) -> None:
        """Place the masked envs' robots from the sub-mission start (module docstring)."""
        ids = self._mask.nonzero().squeeze(-1)
        if ids.numel() == 0:
            return
        t, cfg = self.task, self.cfg
        if cfg.design_low is not None:
            self._design_dirty = True
        self.attached[ids] = int(t.attached)
        self.phase[ids] = 0
        self._set_payload_columns(ids, t.attached)
        m = ids.numel()
        dt = torch.float64
        d = self._design[ids].to("cpu", dt)  # the placement maths runs on the host
        lay = self.layout
        R = torch.as_tensor(t.anchor_rot, dtype=dt)
        reach = (0.5 * d[:, 0] + d[:, lay.link_lengths].sum(1)
                 + self.robot_design.end_effector.height)
        ee = torch.as_tensor(t.anchor_point - t.anchor_rot @ t.anchor_offset, dtype=dt)
        base = ee.expand(m, 3) - reach.unsqueeze(1) * R[:, 0]
        noise = (torch.rand((m, 3 + self.nm), generator=self._gen, dtype=dt) * 2 - 1)
        base = base + noise[:, :3] * cfg.reset_noise_position
        joints = torch.as_tensor(t.start_joints, dtype=dt) + noise[:, 3:] * cfg.reset_noise_joint
        quat = torch.as_tensor(tel.quat_from_matrix(t.anchor_rot), dtype=dt).expand(m, 4)
        rows = torch.cat([base, quat, joints, torch.zeros((m, self.nv), dtype=dt)], dim=1)
        self._state[ids] = rows.to(self.device, self.torch_dtype)
        self.episode_return[ids] = 0.0

    def _attach(self, ids: torch.Tensor) -> None:
        """Attach the payload in ``ids``: design columns, then ``u+ = D_new^-1 D_old u-`` (a
        perfectly inelastic capture of a payload at rest, which conserves momentum)."""
        q = self._state[:, :self.nq].clone()
        d_old = self.sim.mass_matrix(q)[ids].clone()
        self._set_payload_columns(ids, True)
        self._bodies()
        d_new = self.sim.mass_matrix(q)[ids]
        u = self._state[ids, self.nq:]
        u_new = torch.linalg.solve(d_new, (d_old @ u.unsqueeze(-1))).squeeze(-1)
        self._state[ids, self.nq:] = u_new
        self._observe()

    # ------------------------------------------------------------------ public API
    def step(self, actions: torch.Tensor):
        """Advance every env by one control step (no reset; the adapters autoreset).

        Returns:
            ``(observations, reward (N,) float32, terminated (N,) bool, truncated (N,) bool,
            extras)``. ``extras["log"]``: per-term means ``"/reward/<term>"``;
            ``extras["nonfinite"]``: (N,) bool; ``extras["events"]``:
            (N, 5) bool (success, collision, actuator_limit, time_limit, nonfinite).
        """
        a = torch.as_tensor(actions, device=self.device)
        if a.shape != (self.num_envs, self.num_actions):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.num_actions}), "
                             f"got {tuple(a.shape)}")
        self._action.copy_(a)
        n, dev = self.num_envs, self.device
        bodies = self._bodies()
        wp.launch(K.actuate, dim=n, inputs=[self._state_wp, self._action_wp, self._limits, self.nv],
                  outputs=[self._tau_wp], device=dev)
        q, u = self._q_view, self._u_view
        for s in range(self.cfg.substeps):
            wp.launch(self._kin.rk4_step_kernel, dim=n,
                      inputs=[q, u, self._tau_wp, *bodies[:4], self.sim.dt],
                      outputs=[self._qn, self._un, self._flags], device=dev)
            if s + 1 < self.cfg.substeps:
                wp.copy(self._q_view, self._qn)
                wp.copy(self._u_view, self._un)
        self._kinematics(self._qn, self._un, bodies)
        wp.launch(K.env_post_step, dim=n,
                  inputs=[self._qn, self._un, self._flags, self._body_pose, self._ee_pose,
                          self._ee_vel, self._steps_wp, self._design_wp, self._fp, self._ip,
                          self._scales, self._obs_kind, self._obs_pos, self._obs_rot,
                          self._obs_half, self._obs_bound, self.nm],
                  outputs=[self._q_view, self._u_view, self._attached_wp, self._phase_wp,
                           self._attach_req_wp, self._obs_wp, self._reward_wp,
                           self._terminated_wp, self._truncated_wp, self._terms_wp,
                           self._events_wp, self._tobs_wp], device=dev)
        if bool(self._attach_req.any()):
            self._attach(self._attach_req.nonzero().squeeze(-1))
        self.episode_length_buf += 1
        events = self._events.to(torch.bool)
        nonfinite = events[:, 4].clone()
        self.nonfinite_count += int(nonfinite.sum())
        rew = self._reward.clone()
        term, trunc = self._terminated.clone(), self._truncated_k.clone()
        self.episode_return += rew
        done = term | trunc
        if bool(done.any()):
            self.completed_returns.extend(self.episode_return[done].tolist())
            self.episode_return[done] = 0.0
        means = self._terms.mean(dim=0)
        log = {f"/reward/{name}": means[k] for k, name in enumerate(self.reward_terms)}
        extras = {"log": log, "nonfinite": nonfinite, "events": events.clone()}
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

    def pop_completed_returns(self) -> list[float]:
        """Returns of the episodes finished since the last call, and forget them."""
        out = list(self.completed_returns)
        self.completed_returns.clear()
        return out

    def _transition_arrays(self, state: wp.array, action: wp.array, design: wp.array):
        """Differentiable step on fresh arrays: actuators, body properties from ``design``
        (on the tape), ``substeps`` RK4 steps. The grasp is not part of ``P``: the payload
        is whatever the ``design`` rows hold."""
        b, dev, S = state.shape[0], self.device, self.dtype
        rg = state.requires_grad or action.requires_grad or design.requires_grad
        q = wp.zeros((b, self.nq), dtype=S, device=dev, requires_grad=rg)
        u = wp.zeros((b, self.nv), dtype=S, device=dev, requires_grad=rg)
        wp.launch(K.split_state, dim=(b, self.state_dim), inputs=[state, self.nq],
                  outputs=[q, u], device=dev)
        tau = wp.zeros((b, self.nv), dtype=S, device=dev, requires_grad=rg)
        wp.launch(K.actuate, dim=b, inputs=[state, action, self._limits, self.nv], outputs=[tau],
                  device=dev)
        bodies = self.sim._compute_bodies(design)
        props = [bodies["mass"], bodies["com"], bodies["inertia"], bodies["joint_offset"]]
        for _ in range(self.cfg.substeps):
            qn = wp.zeros((b, self.nq), dtype=S, device=dev, requires_grad=rg)
            un = wp.zeros((b, self.nv), dtype=S, device=dev, requires_grad=rg)
            flags = wp.zeros(b, dtype=wp.int32, device=dev)
            wp.launch(self._kin.rk4_step_kernel, dim=b, inputs=[q, u, tau, *props, self.sim.dt],
                      outputs=[qn, un, flags], device=dev)
            q, u = qn, un
        out = wp.zeros(state.shape, dtype=S, device=dev, requires_grad=rg)
        wp.launch(K.join_state, dim=(b, self.state_dim), inputs=[q, u, self.nq], outputs=[out],
                  device=dev)
        return (out,)

    # ------------------------------------------------------------------ ORCHID hooks
    #: Columns of :meth:`step_context`.
    context_names = ("attached", "phase")

    def step_context(self) -> torch.Tensor:
        """The per-step flags the observation and the dynamics depend on, beside ``s`` and
        the design: ``(N, 2)`` float32 ``[attached, phase]`` (0 or 1 each, see
        :attr:`attached` and :attr:`phase`).

        ORCHID's :class:`~warp_spacebot.training.orchid.DesignVecEnv` stores it with every
        rollout step (group ``"context"``) so that re-simulated states are observed, and
        stepped, with the payload state of the stored rollout.
        """
        return torch.stack([self.attached, self.phase], dim=1).to(torch.float32)

    def context_design(self, design: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """Design rows with the payload columns of the stored flags.

        Args:
            design: ``(B, 8 + Nm)`` design rows (:class:`DesignLayout`); differentiable.
            context: ``(B, 2)`` :meth:`step_context` rows.

        Returns:
            ``(B, 8 + Nm)``: ``design`` with ``[m_payload, px, py, pz]`` set to the
            sub-mission's payload [kg, m] where ``attached`` is 1 and to 0 elsewhere (as the
            env writes them); differentiable in the other columns.
        """
        lay = self.layout
        t = self.task
        payload = torch.tensor([t.payload_mass, *t.payload_size], dtype=design.dtype,
                               device=design.device)
        att = context[:, :1].to(design.dtype)
        return torch.cat([design[:, :lay.payload_mass], att * payload], dim=1)

    def differentiable_observation(
        self, state: torch.Tensor, design: torch.Tensor | None = None,
        context: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """The observation groups of arbitrary states, differentiable in state and design.

        The same launches as the env's own observation (the articulation's
        ``kinematics_kernel`` on the body properties of ``design``, then
        :func:`~warp_spacebot.kernels.space_robot.observe`), on a tape
        (:func:`warp_spacebot.autograd.taped`) and on fresh arrays, so a re-simulated state
        is observed exactly as a rolled-out one.

        Args:
            state: ``(B, nq + nv)`` env dtype.
            design: ``(B, 8 + Nm)`` design rows (payload columns included: they do not enter
                the observation, only the dynamics); default the env's rows (``B = N``).
            context: ``(B, 2)`` :meth:`step_context` rows (the attached flag selects the
                payload frame, the phase the target); default the sub-mission's start
                (attached as at reset, phase 0).

        Returns:
            ``{"critic": (B, 2N + 10), "target": (B, 6)}`` float32 (the env's ``"critic"``
            and ``"target"`` groups; ``"policy"`` is ``"critic"`` with the failure mask).
        """
        b = state.shape[0]
        if design is None:
            if b != self.num_envs:
                raise ValueError(f"design=None needs a batch of num_envs={self.num_envs} "
                                 f"states, got {b}; pass the design rows")
            design = self._design
        if state.shape[1] != self.state_dim or design.shape != (b, self.design_dim):
            raise ValueError(f"state must be (B, {self.state_dim}) and design (B, "
                             f"{self.design_dim}), got {tuple(state.shape)} and "
                             f"{tuple(design.shape)}")
        if context is None:
            flags = torch.zeros(b, 2, dtype=torch.int32, device=self.device)
            flags[:, 0] = int(self.task.attached)
        else:
            flags = torch.as_tensor(context, device=self.device).round().to(torch.int32)
        att = wp.from_torch(flags[:, 0].contiguous())
        phase = wp.from_torch(flags[:, 1].contiguous())
        S, dev = self.dtype, self.device

        def fn(s: wp.array, d: wp.array):
            rg = s.requires_grad or d.requires_grad
            q = wp.zeros((b, self.nq), dtype=S, device=dev, requires_grad=rg)
            u = wp.zeros((b, self.nv), dtype=S, device=dev, requires_grad=rg)
            wp.launch(K.split_state, dim=(b, self.state_dim), inputs=[s, self.nq],
                      outputs=[q, u], device=dev)
            bodies = self.sim._compute_bodies(d)
            tf = wp.types.transformation(S)
            poses = wp.zeros((b, self.nm + 1), dtype=tf, device=dev, requires_grad=rg)
            ee = wp.zeros(b, dtype=tf, device=dev, requires_grad=rg)
            ee_vel = wp.zeros(b, dtype=wp.types.vector(6, S), device=dev, requires_grad=rg)
            wp.launch(self._kin.kinematics_kernel, dim=b,
                      inputs=[q, u, bodies["mass"], bodies["com"], bodies["inertia"],
                              bodies["joint_offset"], bodies["ee_offset"]],
                      outputs=[poses, ee, ee_vel], device=dev)
            obs = wp.zeros((b, self.obs_dim), dtype=wp.float32, device=dev, requires_grad=rg)
            tobs = wp.zeros((b, 6), dtype=wp.float32, device=dev, requires_grad=rg)
            wp.launch(K.observe, dim=b,
                      inputs=[q, u, ee, ee_vel, att, phase, self._fp, self._ip, self.nm],
                      outputs=[obs, tobs], device=dev)
            return obs, tobs

        obs, tobs = taped(fn, state.to(self.torch_dtype).contiguous(),
                          design.to(self.torch_dtype).contiguous())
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
        q, u = self._state[:, :self.nq].clone(), self._state[:, self.nq:].clone()
        P, H = self.sim.momentum(q, u)
        com = self.sim.system_com(q)
        return P.clone(), H + torch.linalg.cross(com, P)


# ---------------------------------------------------------------------------------------------
# Mission runner (hard gating, sec. 5.2.1)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MissionReport:
    """Per-sub-mission scores of a mission run, like table 5.4.

    Attributes:
        mission: Mission name.
        sub_missions: Registry keys in order.
        returns: Key -> (episodes,) episode returns.
        success: Key -> (episodes,) bool, requirement completed.
    """

    mission: str
    sub_missions: tuple[str, ...]
    returns: Mapping[str, np.ndarray]
    success: Mapping[str, np.ndarray]

    def scores(self) -> dict[str, dict[str, float]]:
        """Key -> ``{"avg", "max", "success_rate"}`` over the episodes (table 5.4's Avg./Max.)."""
        return {k: {"avg": float(np.mean(self.returns[k])), "max": float(np.max(self.returns[k])),
                    "success_rate": float(np.mean(self.success[k]))} for k in self.sub_missions}

    def table(self) -> str:
        """A plain-text table: one row per sub-mission, Avg. / Max. / success rate."""
        lines = [f"{self.mission}: {'sub-mission':<20} {'Avg.':>9} {'Max.':>9} {'success':>8}"]
        for k, s in self.scores().items():
            lines.append(f"{'':<{len(self.mission) + 2}}{k:<20} {s['avg']:9.1f} {s['max']:9.1f} "
                         f"{s['success_rate']:8.2f}")
        return "\n".join(lines)


class MissionRunner:
    """Hard gating (sec. 5.2.1): one policy per sub-mission, run in sequence, the state of
    each robot carried from one sub-mission into the next.

    Every env of the batch is one robot running the whole mission once: sub-mission k
    starts from the final state of sub-mission k-1 of the same env (``carry_state``; the
    first starts from its own start condition) and runs until that env's episode ends.

    Args:
        mission: Mission name.
        policies: Registry key -> policy, or a sequence in :data:`SUB_MISSION_KEYS` order. A
            policy maps the observation dict (groups as :meth:`SpaceRobotEnv.get_observations`)
            to ``(N, nv)`` actions (e.g. rsl_rl's ``runner.get_inference_policy()``).
        num_envs: Episodes per sub-mission (robots run in parallel).
        carry_state: Carry ``(q, u)`` across sub-missions (True) or start each from its own
            start condition (False).
        design: ``(num_envs, 8 + Nm)`` or ``(8 + Nm,)`` design rows, the same robot in every
            sub-mission (``None``: the config's).
        configs: Key -> the :class:`SpaceRobotConfig` of that sub-mission (its own settings,
            e.g. a start distance only one sub-mission allows), instead of building them from
            ``num_envs`` and ``overrides``; each must be of this mission and sub-mission and
            all must have the same ``num_envs``.
        **overrides: :class:`SpaceRobotConfig` fields shared by all sub-missions.
    """

    def __init__(self, mission: str, policies: Mapping[str, Callable] | Sequence[Callable],
                 num_envs: int = 16, *, carry_state: bool = True, design: Any = None,
                 configs: Mapping[str, SpaceRobotConfig] | None = None, **overrides: Any):
        keys = tuple(SUB_MISSION_KEYS)
        if not isinstance(policies, Mapping):
            policies = dict(zip(keys, policies))
        missing = [k for k in keys if k not in policies]
        if missing:
            raise ValueError(f"policies is missing sub-missions {missing}; give one per {keys}")
        self.mission = str(mission).replace("-", "_")
        self.policies = dict(policies)
        if configs is None:
            configs = {k: SpaceRobotConfig(mission=self.mission, sub_mission=k,
                                           num_envs=num_envs, **overrides) for k in keys}
        elif overrides:
            raise ValueError(f"give configs or config overrides, not both (got configs and "
                             f"{sorted(overrides)})")
        bad = [k for k in keys if k not in configs or configs[k].mission != self.mission
               or configs[k].sub_mission != k]
        if bad:
            raise ValueError(f"configs must hold this mission's config for every sub-mission "
                             f"{keys}; wrong or missing: {bad}")
        if len({configs[k].num_envs for k in keys}) != 1:
            raise ValueError(f"configs num_envs differ: {[configs[k].num_envs for k in keys]}; "
                             "allowed: one robot per env through the whole mission")
        self.envs = {k: SpaceRobotEnv(configs[k]) for k in keys}
        self.carry_state = carry_state
        self.design = design

    @torch.inference_mode()
    def run(self) -> MissionReport:
        """Run every robot through the mission once; returns the per-sub-mission scores."""
        carried = None
        returns, success = {}, {}
        for key, env in self.envs.items():
            obs, _ = env.reset(design=self.design)
            if carried is not None and self.carry_state:
                env.set_state(carried)
                obs = env.get_observations()
            n = env.num_envs
            done = torch.zeros(n, dtype=torch.bool)
            ret = torch.zeros(n, dtype=torch.float64)
            ok = torch.zeros(n, dtype=torch.bool)
            final = env.state
            for _ in range(env.max_episode_length):
                act = self.policies[key](obs)
                obs, rew, term, trunc, extras = env.step(act)
                live = ~done
                ret[live] += rew[live].double()
                ok[live] |= extras["events"][live, 0]
                end = live & (term | trunc)
                final[end] = env.state[end]
                done |= term | trunc
                if bool(done.all()):
                    break
            final[~done] = env.state[~done]
            carried = final
            returns[key], success[key] = ret.numpy(), ok.numpy()
        return MissionReport(self.mission, tuple(self.envs), returns, success)


# ---------------------------------------------------------------------------------------------
# Registry (the train config lives in the training layer, referenced by name)
# ---------------------------------------------------------------------------------------------


def _register() -> None:
    from warp_spacebot.envs.registry import register_task, task_names
    from warp_spacebot.missions import MISSION_NAMES

    known = set(task_names())
    for mission in MISSION_NAMES:
        for key in SUB_MISSION_KEYS:
            name = task_name(mission, key)
            if name in known:
                continue
            register_task(
                name, SpaceRobotEnv,
                (lambda m=mission, k=key: SpaceRobotConfig(mission=m, sub_mission=k)),
                "warp_spacebot.training.ppo:space_robot_ppo",
                f"space robot, {mission} mission, sub-mission {key} (thesis sec. 5.2.1)",
            )


_register()
