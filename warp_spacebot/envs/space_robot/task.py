"""Sub-mission geometry of the space-robot env: targets, obstacles, starts, the feasibility
bound and the sized actuator defaults.

Everything here is host-side numpy computed once per env (or per design), never per step:

* :func:`build_task`: the kernels' parameter arrays and obstacles of one sub-mission, and its
  start condition (:class:`Task`).
* :func:`start_directions` / :func:`shell_radii`: draws of the shell start distribution (its
  defaults, :data:`~warp_spacebot.envs.space_robot.defaults.START_DEFAULTS`, are a shell of
  radius ``[r_min, r_max]`` around the target on its approach side; the env checks the
  starts collision-free along the straight path with the collision kernel).
* :func:`feasibility_bound`: the minimum time a sub-mission needs under the actuator limits
  (bang-bang on the base with braking, the wheels' rotation, the arm's rate), which sets
  the registry defaults' episode length (:data:`EPISODE_MARGIN`, 3, times it).
* :func:`default_actuator_limits`: thrusters and wheels of the form factor
  (:data:`warp_spacebot.design.BASE_ACTUATORS`) and joint torques from each joint's load.

**Joint torque defaults.** The load of joint j is its largest effective inertia ``I_j``
(other joints held, the base free: ``D_jj - D_jb D_bb^-1 D_bj``) over the arm poses of the
missions (zero pose, table 3.3's grasp and fine-manipulation poses) with and without the
mission's payload; its torque limit is ``JOINT_TORQUE_MARGIN * JOINT_PEAK_ACCEL_OURS * I_j``
rounded up to two significant digits (a peak acceleration of 1 rad/s^2 with a factor 2 left
to hold the payload against base thrust). For the Ta-DAH robots (table 4.7, 5 joints) that
gives, measured with this module [N m]::

    inner / outer BP (24U, 13.2 kg module):        0.58  1.3  2.8  4.7  0.55
    PM (27U, 57.69 kg sub-assembly):              1.2   1.7  7.4  13   7.3

(``tests/envs/space_robot/test_space_robot_defaults.py`` recomputes them.) The thesis used one
30 N m limit for every joint (:meth:`~warp_spacebot.design.ActuatorLimits.thesis`), about
10 000 times the wrist roll's load without payload.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from warp_spacebot import missions as tel
from warp_spacebot.design import BASE_ACTUATORS, ActuatorLimits, RobotDesign, base_form_factor
from warp_spacebot.kernels import space_robot as K
from warp_spacebot.missions import Requirement, Task, build_missions, table_3_3_poses
from warp_spacebot.missions.names import mission_key

__all__ = [
    "SUB_MISSION_KEYS",
    "EPISODE_MARGIN",
    "TaskGeometry",
    "FeasibilityBound",
    "build_task",
    "ARM_TASKS",
    "arm_task_poses",
    "PM_FINE_PATH_START",
    "feasibility_bound",
    "joint_loads",
    "default_actuator_limits",
    "rotation_between",
    "random_rotations",
]

#: Registry key -> index of the sub-mission in every mission (table 5.4 order).
SUB_MISSION_KEYS: dict[str, int] = {
    "relocate": 0,
    "grasp": 1,
    "relocate-payload": 2,
    "fine-manipulation": 3,
}
#: End-effector frame in the frame of the interface it mates (x_ee = -z, y_ee = y, z_ee = x).
_MATE = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
#: Obstacles farther than this from a sub-mission's start and target are left out [m] (ours).
NEAR_TASK_OURS = 8.0
#: Episode time of the registry defaults over the feasibility bound [-]. The bound is a
#: lower bound (bang-bang on one axis, rotation and translation independent); a real
#: controller turns and translates less freely, because thrust at the base across the
#: base -> centre-of-mass line also turns the robot. The oracle (which also keeps 60 % of
#: the thrust and torque in reserve) needs up to about 2.7 times the bound, measured.
EPISODE_MARGIN = 3.0
#: Shortest default episode [s] (ours: time to settle and connect).
MIN_EPISODE_TIME_OURS = 10.0
#: Peak joint acceleration the default joint torques are sized for [rad/s^2] (ours).
JOINT_PEAK_ACCEL_OURS = 1.0
#: Factor on ``JOINT_PEAK_ACCEL_OURS * I_j`` left for holding the payload [-] (ours).
JOINT_TORQUE_MARGIN = 2.0


#: Sub-missions that have an arm variant (``start="arm"``, registry
#: ``space-robot/<mission>/<sub-mission>-arm``) and the table 3.3 task whose poses they use.
ARM_TASKS: dict[str, Task] = {
    "grasp": Task.GRASP,
    "fine-manipulation": Task.FINE_MANIPULATION,
}


#: Where PM's fine manipulation starts on the straight joint path from the zero pose to
#: table 3.3's final pose [-] (:func:`arm_task_poses`; the path is clear from 0.475).
PM_FINE_PATH_START = 0.6


def arm_task_poses(sub_mission: str, nm: int, mission: str) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal joint angles (Nm,) [rad] of an arm task (table 3.3).

    A grasp starts in table 3.3's grasp start pose (5 joints: 5, -5, 0, -45, -90 deg) and
    ends in the zero pose on the grasp iSSI; fine manipulation starts in the zero pose and
    ends in table 3.3's final pose (5 joints: -5, 5, -20, -30, 90 deg) with the payload's
    iSSI on its destination. One exception: PM fine manipulation keeps the wrist roll at its
    final 90 deg from the start and starts :data:`PM_FINE_PATH_START` of the way from the
    zero pose to the final one (5 joints: -3, 3, -12, -18, 90 deg). The payload's iSSI axis
    is across the PM sub-assembly's grasp axis, so the table's 90 deg roll would start the
    3 m sub-assembly turned 90 deg edge-on into its assembled neighbours, and even without
    the roll the first 47.5 % of the straight joint path from zero tilts it into them
    (measured with the collision kernel, 2 cm clearance; the rest of the path is clear).

    Raises:
        ValueError: A sub-mission without an arm task or a joint count table 3.3 lacks.
    """
    if sub_mission not in ARM_TASKS:
        raise ValueError(
            f"sub_mission={sub_mission!r} has no arm task; allowed: {tuple(ARM_TASKS)}"
        )
    if not 5 <= nm <= 7:
        raise ValueError(f"nm={nm!r}: table 3.3 gives arm poses for 5, 6 or 7 joints only")
    task = ARM_TASKS[sub_mission]
    s, f = table_3_3_poses(task, nm)
    if task is Task.GRASP:
        return np.asarray(s[6:], float), np.zeros(nm)
    start, goal = np.zeros(nm), np.asarray(f[6:], float)
    if mission_key(mission) == "pm":
        start = PM_FINE_PATH_START * goal
        start[-1] = goal[-1]
    return start, goal


def _arm_base(design: RobotDesign, joints: np.ndarray, rot: np.ndarray, point: np.ndarray):
    """Base pose (7,) [position, quaternion xyzw] that puts the end effector of ``design``
    with arm pose ``joints`` at ``point`` with attitude ``rot`` (world)."""
    from warp_spacebot.sim import SpaceRobotSim
    from warp_spacebot.torch_reference import quat_to_matrix

    sim = SpaceRobotSim(design.replace(payload=type(design.payload)()), num_envs=1)
    q = torch.zeros(1, design.nq, dtype=torch.float64)
    q[0, 6] = 1.0
    q[0, 7:] = torch.as_tensor(joints)
    ee = sim.end_effector_pose(q)[0].to(torch.float64)
    r_be = quat_to_matrix(ee[3:].unsqueeze(0))[0].numpy()
    r_b = rot @ r_be.T
    p_b = np.asarray(point) - r_b @ ee[:3].numpy()
    return np.r_[p_b, tel.quat_from_matrix(r_b)]


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation (3, 3) taking unit vector ``a`` onto unit vector ``b``."""
    v, c = np.cross(a, b), float(a @ b)
    if c < -1.0 + 1e-12:  # opposite: half turn about any perpendicular axis
        p = np.cross(a, [1.0, 0.0, 0.0])
        p = p if np.linalg.norm(p) > 1e-6 else np.cross(a, [0.0, 1.0, 0.0])
        p = _unit(p)
        return 2.0 * np.outer(p, p) - np.eye(3)
    s = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + s + s @ s / (1.0 + c)


def random_rotations(gen: np.random.Generator, n: int, max_angle: float) -> np.ndarray:
    """``n`` rotations (n, 3, 3) about uniform random axes by angles uniform in
    ``[0, max_angle]`` [rad] (Rodrigues)."""
    axis = gen.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    ang = gen.uniform(0.0, max_angle, size=n)
    k = np.zeros((n, 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - k.transpose(0, 2, 1)
    s, c = np.sin(ang)[:, None, None], np.cos(ang)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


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
    pts = [
        np.r_[c[:2] + v, z]
        for c in lay["segments"]
        for v in hexv
        for z in (tel.Z_PM, tel.Z_SEGMENT_REAR)
    ]
    return part.to_world(np.asarray(pts))


def obstacle_bound(obstacle) -> float:
    """Bounding-sphere radius [m] of an obstacle ``(kind, centre, rot, half)``."""
    kind, _, _, h = obstacle
    if kind == 0:  # box
        return float(np.linalg.norm(h))
    return float(math.hypot(h[0] / math.cos(math.pi / 6), h[2]))  # hexagonal prism


@dataclass(frozen=True)
class TaskGeometry:
    """Everything the kernels and the reset need about one sub-mission (numpy, float64).

    Attributes:
        fp, ip: The task's float / int parameters, the host view in the ``P_*`` / ``I_*``
            layout of :mod:`~warp_spacebot.kernels.space_robot`, which
            :func:`~warp_spacebot.kernels.space_robot.task_params` packs into the kernels'
            ``TaskParams`` struct.
        anchor_rot: (3, 3) end-effector orientation of the mission's start.
        anchor_point: (3,) where the moving element starts in the mission [m].
        anchor_offset: (3,) the moving element in the end-effector frame [m].
        start_joints: (Nm,) arm pose of the mission's start [rad].
        attached: The payload rides on the end effector from the start.
        payload_mass: Payload mass [kg]; payload_size: its box (3,) [m].
        obstacles: ``(kind, centre (3,), rot (3, 3), half (3,))`` near the task.
        shell_centre: (3,) the point the shell start is drawn around (the first target:
            the grasp iSSI for a grasp, else the requirement's target) [m].
        approach_axis: (3,) its interface's outward axis (the stand-off side).
        goal_axis: (3,) where the moving element's axis must point at the first target.
        start_axis: (3,) the moving element's axis at the mission start.
        goal_rot: (3, 3) end-effector orientation at the first target: the mission start's
            turned by the smallest rotation that puts ``start_axis`` on ``goal_axis``.
        end_rot: (3, 3) end-effector orientation the sub-mission hands on, or None: the
            grasp's (latched on the grasp iSSI) for the first relocation, whose stand-off
            the grasp approaches from. Its requirement checks only the axis; the roll about
            it decides whether the grasp's approach clears the payload.
        second_leg: Length of the pull that follows a grasp's connection [m] (0 otherwise).
        arm_goal_joints: ``start="arm"``: (Nm,) arm pose that ends on the target (table 3.3,
            :func:`arm_task_poses`) [rad]; else None.
        arm_base: ``start="arm"``: (7,) the base's start pose [m, quaternion xyzw], placed so
            that the arm in ``arm_goal_joints`` puts the moving element on the target; else
            None.
    """

    fp: np.ndarray
    ip: np.ndarray
    anchor_rot: np.ndarray
    anchor_point: np.ndarray
    anchor_offset: np.ndarray
    start_joints: np.ndarray
    attached: bool
    payload_mass: float
    payload_size: tuple[float, float, float]
    obstacles: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]
    shell_centre: np.ndarray
    approach_axis: np.ndarray
    goal_axis: np.ndarray
    start_axis: np.ndarray
    goal_rot: np.ndarray
    end_rot: np.ndarray | None
    second_leg: float
    arm_goal_joints: np.ndarray | None = None
    arm_base: np.ndarray | None = None


def build_task(cfg, design: RobotDesign) -> TaskGeometry:
    """The geometry of ``cfg``'s sub-mission (a :class:`SpaceRobotConfig`) for ``design``."""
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
    fp[K.P_LIMIT_MARGIN] = cfg.limit_margin
    fp[K.P_LOG_SCALE] = cfg.progress_reward.log_scale
    fp[K.P_SLOW_SCALE] = cfg.progress_reward.slow_scale
    put(K.P_DISC_TARGET, np.asarray(port.position) + (tol + 0.02) * port.normal)
    ip[K.I_REQUIREMENT] = {
        Requirement.MOVE_WITHIN: 0,
        Requirement.CONNECT_ISSI: 1,
        Requirement.DISCONNECT_ISSI: 2,
    }[sub.requirement]
    ip[K.I_GRASP_PHASE] = int(sub.task is Task.GRASP)
    moving_payload = sub.interfaces[0] != "end_effector"
    ip[K.I_MOVING] = int(moving_payload)
    # relocate_to_payload carries nothing (table 5.4); the cargo still sits on its satellite
    has_payload = sub.payload.value != "none"
    ip[K.I_HAS_PAYLOAD] = int(has_payload)
    ip[K.I_POSE] = int(cfg.relocate_pose and sub.requirement is Requirement.MOVE_WITHIN)
    ip[K.I_TERM_COLLISION] = int(cfg.terminate_on_collision)
    ip[K.I_TERM_LIMIT] = int(cfg.terminate_on_actuator_limit)
    ip[K.I_MAX_STEPS] = cfg.max_episode_steps or 0
    ip[K.I_OBS] = {"thesis": 0, "relative": 1}[cfg.observation]
    ip[K.I_REWARD] = {"thesis": 0, "progress": 1}[cfg.reward]
    ip[K.I_RATE_EVENT] = int(cfg.rate_limit_event)

    # mission start: moving element, its orientation and the arm pose (env docstring)
    nm = design.nm
    start_joints = np.zeros(nm)
    if sub.task is Task.GRASP:
        if cfg.start == "mission" and 5 <= nm <= 7:  # table 3.3 covers 5, 6 and 7 joints
            start_joints = table_3_3_poses(Task.GRASP, nm)[0][6:]
        anchor_rot, anchor_point, offset = R_stow, p_stow, np.zeros(3)
    elif k == 3:  # connect: payload iSSI facing the destination
        anchor_rot = rotation_between(R_stow @ n_conn, -dest.normal) @ R_stow
        anchor_point, offset = np.asarray(sub.start.moving_position), c_conn
    elif k == 0:  # waiting at the hub's robot dock: the end effector faces the dock iSSI
        dock = I[sub.start.end_effector_at]
        anchor_rot = tel.quat_to_matrix(dock.quat) @ _MATE
        anchor_point, offset = np.asarray(sub.start.moving_position), np.zeros(3)
    else:
        anchor_rot = R_stow
        anchor_point = np.asarray(sub.start.moving_position)
        offset = c_conn if moving_payload else np.zeros(3)

    if sub.task is Task.GRASP:
        shell_centre, approach = np.asarray(grasp.position), np.asarray(grasp.normal)
        start_axis = anchor_rot[:, 0]
        second_leg = tol + 0.02
    else:
        shell_centre = np.asarray(sub.target_position)
        approach = np.asarray(sub.target_normal)
        start_axis = anchor_rot @ (n_conn if moving_payload else np.array([1.0, 0.0, 0.0]))
        second_leg = 0.0
    goal_axis = -approach

    goal_rot = rotation_between(_unit(start_axis), goal_axis) @ anchor_rot

    arm_goal, arm_base = None, None
    if cfg.start == "arm":  # the arm does the motion, the base starts where it can
        start_joints, arm_goal = arm_task_poses(cfg.sub_mission, nm, cfg.mission)
        if sub.task is Task.GRASP:
            arm_base = _arm_base(design, arm_goal, R_stow, p_stow)
        else:
            point = np.asarray(sub.target_position) - goal_rot @ c_conn
            arm_base = _arm_base(design, arm_goal, goal_rot, point)

    # obstacles near the task: both transport satellites, the hub, the assembled BP modules
    obstacles = []
    for part in telescope.parts.values():
        R = tel.quat_to_matrix(part.quat)
        if part.kind == "transport_satellite":
            obstacles.append(
                (0, np.asarray(part.position), R, 0.5 * np.asarray(tel.SATELLITE_SIZE_OURS))
            )
        elif part.kind == "hub" or (
            part.kind == "bp_module" and part.id in mission.assembled_before
        ):
            depth = tel.HUB_DEPTH_OURS if part.kind == "hub" else tel.BP_DEPTH
            centre = np.asarray(part.position) + R @ np.array([0.0, 0.0, -0.5 * depth])
            obstacles.append(
                (1, centre, R, np.array([0.5 * tel.BP_FLAT_TO_FLAT, 0.0, 0.5 * depth]))
            )
    # keep those within NEAR_TASK_OURS of the starts or the target (the kernels' broad phase
    # then skips the ones away from each robot at every step)
    here = np.stack([anchor_point, shell_centre, np.asarray(sub.target_position)])
    reach = NEAR_TASK_OURS + (cfg.start_spec().radius[1] if cfg.start == "shell" else 0.0)
    near = [
        o
        for o in obstacles
        if np.min(np.linalg.norm(here - o[1], axis=1)) < reach + obstacle_bound(o)
    ]
    if len(near) > 31:
        raise ValueError(f"{len(near)} obstacles near the task: the kernels handle at most 31")
    return TaskGeometry(
        fp,
        ip,
        anchor_rot,
        anchor_point,
        offset,
        np.asarray(start_joints, float),
        attached=has_payload and sub.task is not Task.GRASP,
        payload_mass=spec.mass,
        payload_size=tuple(spec.box_size),
        obstacles=near,
        shell_centre=shell_centre,
        approach_axis=approach,
        goal_axis=goal_axis,
        start_axis=start_axis,
        goal_rot=goal_rot,
        end_rot=R_stow if k == 0 else None,
        second_leg=second_leg,
        arm_goal_joints=arm_goal,
        arm_base=arm_base,
    )


# ---------------------------------------------------------------------------- sizing
def _effective_inertia(D: torch.Tensor) -> torch.Tensor:
    """``D_jj - D_jb D_bb^-1 D_bj`` per joint: (B, nv, nv) -> (B, Nm) [kg m^2]."""
    dbb, dbm = D[:, :6, :6], D[:, :6, 6:]
    x = torch.linalg.solve(dbb, dbm)
    return torch.diagonal(D[:, 6:, 6:], dim1=1, dim2=2) - (dbm * x).sum(1)


def _mission_poses(nm: int) -> np.ndarray:
    poses = [np.zeros(nm)]
    if 5 <= nm <= 7:
        for task in (Task.GRASP, Task.FINE_MANIPULATION):
            poses += [p[6:] for p in table_3_3_poses(task, nm)]
    return np.asarray(poses)


@functools.lru_cache(maxsize=64)
def joint_loads(design: RobotDesign, mission: str) -> tuple[float, ...]:
    """Each joint's largest effective inertia [kg m^2] over the mission's arm poses with and
    without its payload (module docstring), a tuple of Nm floats."""
    from warp_spacebot.sim import SpaceRobotSim

    spec = build_missions()[mission_key(mission)].sub_missions[1].payload_spec()
    poses = _mission_poses(design.nm)
    best = np.zeros(design.nm)
    for d in (
        design.replace(payload=type(design.payload)()),
        design.with_payload(spec.mass, spec.box_size),
    ):
        sim = SpaceRobotSim(d, num_envs=len(poses))
        q = torch.zeros(len(poses), d.nq, dtype=torch.float64)
        q[:, 6] = 1.0
        q[:, 7:] = torch.as_tensor(poses)
        best = np.maximum(best, _effective_inertia(sim.mass_matrix(q)).numpy().max(0))
    return tuple(float(x) for x in best)


def _round_up(x: float, digits: int = 2) -> float:
    if x <= 0:
        return x
    e = math.floor(math.log10(x)) - digits + 1
    return round(math.ceil(x / 10.0**e - 1e-9) * 10.0**e, 12)


def default_actuator_limits(
    design: RobotDesign, mission: str = "inner_bp", **overrides
) -> ActuatorLimits:
    """The sized actuators of ``design`` for ``mission`` (module docstring).

    Thrusters, and wheels plus thruster couples as the base torque, from
    :data:`~warp_spacebot.design.BASE_ACTUATORS` of the base's form factor; joint torques
    ``JOINT_TORQUE_MARGIN * JOINT_PEAK_ACCEL_OURS * I_j`` from :func:`joint_loads`;
    ``overrides`` replace fields.
    """
    base = BASE_ACTUATORS[design.form_factor or base_form_factor(design.base_dims)]
    loads = joint_loads(design, mission)
    torque = tuple(_round_up(JOINT_TORQUE_MARGIN * JOINT_PEAK_ACCEL_OURS * x) for x in loads)
    lim = ActuatorLimits(
        base_force=base.thruster_force, base_torque=base.base_torque, joint_torque=torque
    )
    return dataclasses.replace(lim, **overrides) if overrides else lim


# ---------------------------------------------------------------------------- feasibility
@dataclass(frozen=True)
class FeasibilityBound:
    """The least time a sub-mission needs under the actuator limits (worst start).

    Attributes:
        distance: Largest start-to-target distance of the moving element [m].
        translation: Rest-to-rest bang-bang time over ``distance`` with the thrust of one
            base axis on the whole robot [s] (thrust along a diagonal is up to sqrt(3) times
            stronger; thrust off the system's centre of mass also turns it, not counted).
        rotation_angle: Largest turn of the moving element's axis the requirement needs [rad].
        rotation: Rest-to-rest bang-bang time of that turn with the wheel torque of one axis
            about the robot's largest locked-arm principal inertia [s].
        arm: Time the arm needs at its rate limits (a grasp from table 3.3's pose) [s].
        second_leg: Time of a grasp's pull after the connection, payload attached [s].
        total: ``max(translation, rotation, arm) + second_leg`` [s].
    """

    distance: float
    translation: float
    rotation_angle: float
    rotation: float
    arm: float
    second_leg: float
    total: float

    def describe(self) -> str:
        """One line with every part of the bound."""
        return (
            f"{self.total:.1f} s (translation {self.translation:.1f} s over "
            f"{self.distance:.2f} m, rotation {self.rotation:.1f} s through "
            f"{math.degrees(self.rotation_angle):.0f} deg, arm {self.arm:.1f} s, pull "
            f"{self.second_leg:.1f} s)"
        )


def _bang_bang(distance: float, accel: float) -> float:
    return 2.0 * math.sqrt(max(distance, 0.0) / accel) if accel > 0 else math.inf


def _locked_inertia(design: RobotDesign, joints: np.ndarray) -> tuple[float, np.ndarray]:
    """Total mass [kg] and the rotational inertia about the system COM with the arm locked
    (3, 3) [kg m^2] of ``design`` (payload included) in the base frame."""
    from warp_spacebot.sim import SpaceRobotSim

    sim = SpaceRobotSim(design, num_envs=1)
    q = torch.zeros(1, design.nq, dtype=torch.float64)
    q[0, 6] = 1.0
    q[0, 7:] = torch.as_tensor(joints)
    D = sim.mass_matrix(q)[0, :6, :6]
    rot = D[3:, 3:] - D[3:, :3] @ torch.linalg.solve(D[:3, :3], D[:3, 3:])
    return float(D[0, 0]), rot.numpy()


def feasibility_bound(
    cfg, design: RobotDesign, task: TaskGeometry, limits: ActuatorLimits
) -> FeasibilityBound:
    """The :class:`FeasibilityBound` of ``cfg``'s sub-mission for ``design`` and ``limits``."""
    carried = design.with_payload(task.payload_mass, task.payload_size)
    moving = carried if task.attached else design.replace(payload=type(design.payload)())
    mass, inertia = _locked_inertia(moving, task.start_joints)
    if cfg.start == "shell":
        spec = cfg.start_spec()
        dist = spec.radius[1]
        start_axis = None
        extra = math.radians(spec.attitude_deg)
    elif cfg.start == "arm":  # the base stays: only the arm moves
        dist, start_axis, extra = 0.0, None, 0.0
    else:
        dist = float(np.linalg.norm(task.anchor_point - task.shell_centre))
        start_axis, extra = task.start_axis, 0.0
    dist = max(dist - float(task.fp[K.P_TOL]) * (task.second_leg == 0.0), 0.0)
    translation = _bang_bang(dist, limits.base_force / mass)
    needs_axis = bool(task.ip[K.I_POSE]) or task.ip[K.I_REQUIREMENT] == 1 or task.second_leg > 0
    angle = 0.0
    if needs_axis:
        angle = extra
        if start_axis is not None:
            angle = math.acos(float(np.clip(start_axis @ task.goal_axis, -1.0, 1.0)))
    rotation = _bang_bang(angle, limits.base_torque / float(np.linalg.eigvalsh(inertia)[-1]))
    joints = limits.joint_arrays(design.nm, design.joint_limits)
    goal = 0.0 if task.arm_goal_joints is None else task.arm_goal_joints
    arm = float(np.max(np.abs(task.start_joints - goal) / joints["rate"]))
    leg = 0.0
    if task.second_leg > 0:
        leg = _bang_bang(
            task.second_leg, limits.base_force / _locked_inertia(carried, task.start_joints)[0]
        )
    total = max(translation, rotation, arm) + leg
    return FeasibilityBound(dist, translation, angle, rotation, arm, leg, total)


def episode_steps(
    bound: FeasibilityBound, control_period: float, margin: float = EPISODE_MARGIN
) -> int:
    """Registry default episode length [steps]: ``margin`` times the bound, at least
    :data:`MIN_EPISODE_TIME_OURS`, rounded up to 10 steps."""
    t = max(margin * bound.total, MIN_EPISODE_TIME_OURS)
    return int(10 * math.ceil(t / control_period / 10.0 - 1e-9))


def start_directions(
    gen: np.random.Generator, n: int, axis: np.ndarray, cone_deg: float
) -> np.ndarray:
    """``n`` unit vectors (n, 3) uniform on the spherical cap of half-angle ``cone_deg``
    about ``axis``."""
    cos_max = math.cos(math.radians(cone_deg))
    z = gen.uniform(cos_max, 1.0, size=n)
    phi = gen.uniform(0.0, 2.0 * math.pi, size=n)
    s = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    local = np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)
    R = rotation_between(np.array([0.0, 0.0, 1.0]), _unit(axis))
    return local @ R.T


def shell_radii(gen: np.random.Generator, n: int, radius: Sequence[float]) -> np.ndarray:
    """``n`` radii uniform in ``[r_min, r_max]`` [m]."""
    return gen.uniform(radius[0], radius[1], size=n)
