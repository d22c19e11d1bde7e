"""Space-robot environment kernels: actuators, observation, requirements, collisions, reward.

Thesis sec. 3.2.4 ("Python implementation") and sec. 5.2.1 "Space Robot". All kernels are
module-level and dtype-generic (``Any``: float32 or float64 states), so they compile once for
every joint count; they read the body poses that the generated articulation module's
``kinematics_kernel`` writes (:mod:`warp_spacebot.kernels.articulation`), so they never need
the joint count at compile time.

One env step (a control period of ``substeps`` RK4 steps) is, over ``N`` envs, per substep
:func:`actuate` (commands -> generalized forces; in the target modes after
:func:`servo_accelerations`, the servo's joint accelerations) and the RK4 step of the
dynamics core (one launch for all robots), then the articulation's ``kinematics_kernel``
(body and end-effector poses) and :func:`env_post_step` (requirement, collision, reward,
observation, state write-back), a thin kernel over the ``@wp.func`` blocks :func:`write_back_state`,
:func:`check_requirement`, :func:`joints_exceeded`, :func:`robot_collides`,
:func:`episode_end`, :func:`progress_terms` / :func:`thesis_terms` and :func:`observe_env`.
The task's parameters reach the kernels as one :data:`TaskParams` struct (built on the host
by :func:`task_params` from the ``fp`` / ``ip`` arrays of the task's geometry).

**Actuator models** (:func:`servo_accelerations` and :func:`actuate`, limits from
:class:`warp_spacebot.design.ActuatorLimits`), launched before every RK4 substep so the
joint servo runs at the integration rate. Normalised commands ``a`` in [-1, 1] (clipped):

* thrusters fixed in the base: a force ``F_max * a[0:3]`` along the base axes, applied at the
  base COM, rotated into the world frame (the dynamics' base force is in world);
* reaction wheels fixed in the base: a torque ``T_max * a[3:6]`` about the base axes (the
  dynamics' base torque is in the base frame; wheel momentum storage is not modelled, the
  wheel torque acts on the base as in the thesis's ``tau`` of eq. 3.6);
* joint motors, by action mode: ``ACTION_TORQUE`` ``tau_max,j * a``; ``ACTION_POSITION`` a
  target angle ``a * target_range,j``, ``ACTION_VELOCITY`` a target rate ``a * rate_max,j``,
  both tracked by a computed-torque servo: joint accelerations ``w_n^2 e - 2 zeta w_n
  theta_dot`` (or ``w_n (target - theta_dot)``) times the arm's inertia with the base free
  (computed by the env once per control step), so every joint responds at ``w_n`` whatever
  the pose and payload. With the servo on, the rates are kept inside ``[w_lo, w_hi]``,
  ``w_hi = min(rate_max, sqrt(2 a_brake (limit - theta)))`` (the braking envelope of the
  position limit, :func:`rate_envelope`), reached with time constant ``t_s``; last the
  torques are scaled together to stay within ``+-tau_max,j``.

**Geometry** (our collision model; the thesis used Panda3D): the base box (27 sample points:
corners, edge midpoints, face centres, centre), each link a capsule from joint i to joint i+1
(the last one to the end-effector face) of radius ``link_radius`` sampled at 4 points, and the
payload box (27 sample points), tested against the signed distance of the obstacles near the
task: oriented boxes (transport satellites, a stowed payload) and hexagonal prisms (the hub
and the back-plane modules). The hexagonal prism distance is the max of its slab distances,
exact inside and on the surface and a lower bound outside (conservative near vertical edges).
Why Warp geometry kernels and not newton's collision pipeline: the obstacles are a handful of
static convex shapes and the robot's shapes move with the generated articulation's poses; a
fused point-versus-SDF test in the same per-env thread costs a few hundred flops per robot
and needs no newton ``Model``/``State`` per env, no broad phase and no contact buffers
(contact forces are not simulated: the thesis's dynamics assume no contact, sec. 3.2).
Self-collision of the arm is not modelled.

**Requirements** (thesis table 3.1, iSSI tolerances table A.1):

* ``REQ_MOVE_WITHIN``: the moving element (end-effector face, or the payload's connecting
  iSSI) within ``tolerance`` [m] of the target point; with the pose flag
  (``TaskParams.pose``, the default relocations) also facing its target (its axis within the
  angle tolerance of the opposite of the target interface's axis) and slower than the speed
  tolerance, so that the next sub-mission starts where it expects;
* ``REQ_CONNECT``: the moving interface's centre within ``axial_tolerance`` (3 mm) of the
  target interface's centre, its outward axis within ``angle_tolerance`` (15 deg) of the
  opposite of the target's axis (the roll about the axis is free: the iSSI captures at any
  multiple of 90 deg and we do not model the roll), and its speed below ``speed_tolerance``;
* ``REQ_DISCONNECT``: the payload's connecting iSSI pulled off its port along the port's
  outward axis by more than ``tolerance`` (the axial separation; a slide across the axis or
  a swing about the port does not count).
* Grasp (phase 0 of a grasp sub-mission): the end-effector iSSI connects to the payload's
  grasp iSSI by the ``REQ_CONNECT`` test; the kernel then stores the stowed payload's pose
  in the end-effector frame (:func:`latch_pose`: within the 15 deg tolerance the payload may
  sit turned in the grasp, and it stays where it is) and raises ``attach_request``; the env
  attaches the payload there (the design vector's payload entries and
  :func:`place_payload`, so the dynamics include it), after which the sub-mission's own
  requirement (phase 1) must be met.
* A step that meets the requirement while colliding is a collision, not a success
  (:func:`honest_success`).

**Observations** (``TaskParams.observation``): ``OBS_THESIS``, the thesis's 2N + 10 layout
(:func:`write_observation`), or ``OBS_RELATIVE`` (:func:`write_relative_observation`), the
default: everything relative to the target and in the base frame, attitude and joint angles
as continuous features (no Euler angles, no angle wrap).

**Rewards** (``TaskParams.reward``): ``REWARD_THESIS``, the six terms of sec. 3.2.4
(:data:`REWARD_TERMS`), or ``REWARD_PROGRESS`` (:data:`PROGRESS_TERMS`), the default: the
change of a potential ``Phi = -(w_p psi(d) + w_o phi + w_v |v| exp(-d / d_v))`` of the
position error ``d`` [m] (``psi(d) = d + d0 ln(1 + d / d0)``, steep near the target), the
axis error ``phi`` [rad] and the moving element's speed ``|v|`` near the target (where the
requirement has a speed limit), a completion bonus, a latch bonus for the grasp's
connection, penalties for collisions and hard stops, and a small effort cost
``-w_e mean(a^2)``. A potential-based
term sums to ``Phi(end) - Phi(start)`` over an episode, so ending early never pays and the
time limit needs no penalty.
"""

from typing import Any

import warp as wp

from warp_spacebot.kernels.design import box_inertia
from warp_spacebot.kernels.spatial import inertia_about_point, quat_to_euler_zyx, rotated_inertia

# ----------------------------------------------------------------------------- codes
REQ_MOVE_WITHIN = wp.constant(0)
REQ_CONNECT = wp.constant(1)
REQ_DISCONNECT = wp.constant(2)
MOVING_EE = wp.constant(0)
MOVING_PAYLOAD_IFACE = wp.constant(1)
OBSTACLE_BOX = wp.constant(0)
OBSTACLE_HEX = wp.constant(1)
ACTION_TORQUE = wp.constant(0)
ACTION_POSITION = wp.constant(1)
ACTION_VELOCITY = wp.constant(2)
#: Most arm joints the target modes' servo drives: the torque loops of ``actuate`` run to this
#: constant, so that Warp unrolls them (their adjoint is wrong as run-time loops).
SERVO_JOINTS = wp.constant(8)
OBS_THESIS = wp.constant(0)
OBS_RELATIVE = wp.constant(1)
REWARD_THESIS = wp.constant(0)
REWARD_PROGRESS = wp.constant(1)
#: Action modes by name (``SpaceRobotConfig.action_mode``).
ACTION_MODES = {"torque": 0, "joint_position": 1, "joint_velocity": 2}

# ----------------------------------------------------------------------------- task parameters
# Host-side layout of :attr:`TaskGeometry.fp <warp_spacebot.envs.space_robot_task.TaskGeometry>`
# (float64) and ``TaskGeometry.ip`` (int32): the Python view of a task's parameters, which
# :func:`task_params` packs into the kernels' :data:`TaskParams` struct.
P_TARGET = 0  # target point of the main requirement, world [m]
P_TARGET_N = 3  # target interface outward axis, world
P_GRASP = 6  # payload grasp iSSI centre (stowed), world [m]
P_GRASP_N = 9  # its outward axis
P_PORT = 12  # port the payload is held on (disconnect), world [m]
P_PORT_N = 15
P_CONN_E = 18  # payload connecting iSSI centre in the payload (= ee) frame [m]
P_CONN_N_E = 21  # its outward axis in the payload frame
P_BOX_C = 24  # payload collision box centre in the payload frame [m]
P_BOX_H = 27  # its half extents [m]
P_STOW_P = 30  # payload frame origin while stowed, world [m]
P_STOW_Q = 33  # payload frame orientation while stowed, quaternion xyzw
P_TOL = 37  # move-within / disconnect distance [m]
P_AXIAL = 38  # connect: axial tolerance [m]
P_COS_ANGLE = 39  # connect: cos(angle tolerance)
P_SPEED = 40  # connect: speed tolerance [m/s]
P_LINK_R = 41  # link capsule radius [m]
P_MASS = 42  # payload mass for the observation [kg]
P_SIZE = 43  # payload size for the observation (3) [m]
P_LIMIT_MARGIN = 46  # relative margin past a joint limit that counts as exceeded
P_LOG_SCALE = 47  # d0 of the progress potential [m]
P_DISC_TARGET = 48  # disconnect shaping target of the connecting iSSI (3) [m]
P_REACH = 51  # radius about the base centre that bounds robot and payload [m]
P_SLOW_SCALE = 52  # d_v of the speed potential [m]
P_CLEARANCE = 53  # distance closer than which a shape counts as touching [m]
NUM_FLOAT_PARAMS = 54

I_REQUIREMENT = 0
I_GRASP_PHASE = 1  # 1: the sub-mission starts with a grasp (phase 0)
I_MOVING = 2  # moving element of the main requirement
I_HAS_PAYLOAD = 3
I_POSE = 4  # 1: move-within also needs the axis and the speed (module docstring)
I_TERM_COLLISION = 5
I_TERM_LIMIT = 6
I_MAX_STEPS = 7
I_OBS = 8  # OBS_THESIS or OBS_RELATIVE
I_REWARD = 9  # REWARD_THESIS or REWARD_PROGRESS
I_RATE_EVENT = 10  # 1: a joint past its rate limit also counts as exceeded
NUM_INT_PARAMS = 11

#: :data:`TaskParams` field -> (offset in ``fp``, width: 1 scalar, 3 vector, 4 quaternion).
FLOAT_FIELDS = {
    "target": (P_TARGET, 3),
    "target_n": (P_TARGET_N, 3),
    "grasp": (P_GRASP, 3),
    "grasp_n": (P_GRASP_N, 3),
    "port": (P_PORT, 3),
    "port_n": (P_PORT_N, 3),
    "conn_e": (P_CONN_E, 3),
    "conn_n_e": (P_CONN_N_E, 3),
    "box_c": (P_BOX_C, 3),
    "box_h": (P_BOX_H, 3),
    "stow_p": (P_STOW_P, 3),
    "stow_q": (P_STOW_Q, 4),
    "tolerance": (P_TOL, 1),
    "axial_tolerance": (P_AXIAL, 1),
    "cos_angle": (P_COS_ANGLE, 1),
    "speed_tolerance": (P_SPEED, 1),
    "link_radius": (P_LINK_R, 1),
    "payload_mass": (P_MASS, 1),
    "payload_size": (P_SIZE, 3),
    "limit_margin": (P_LIMIT_MARGIN, 1),
    "log_scale": (P_LOG_SCALE, 1),
    "disc_target": (P_DISC_TARGET, 3),
    "reach": (P_REACH, 1),
    "slow_scale": (P_SLOW_SCALE, 1),
    "clearance": (P_CLEARANCE, 1),
}
#: :data:`TaskParams` int field -> offset in ``ip``.
INT_FIELDS = {
    "requirement": I_REQUIREMENT,
    "grasp_phase": I_GRASP_PHASE,
    "moving": I_MOVING,
    "has_payload": I_HAS_PAYLOAD,
    "pose": I_POSE,
    "terminate_on_collision": I_TERM_COLLISION,
    "terminate_on_limit": I_TERM_LIMIT,
    "max_steps": I_MAX_STEPS,
    "observation": I_OBS,
    "reward": I_REWARD,
    "rate_event": I_RATE_EVENT,
}


def _field_type(S: type, width: int) -> type:
    return {1: S, 3: wp.types.vector(3, S), 4: wp.types.quaternion(S)}[width]


def _task_params_struct(S: type) -> Any:
    """The :data:`TaskParams` struct of scalar type ``S`` (the fields' meaning: the ``P_*`` /
    ``I_*`` comments above; vectors and quaternions in ``S``, codes and flags ``int``)."""
    fields = {name: _field_type(S, w) for name, (_, w) in FLOAT_FIELDS.items()}
    fields.update(dict.fromkeys(INT_FIELDS, int))
    name = f"TaskParams_{S.__name__}"
    cls = type(name, (), {"__annotations__": fields, "__module__": __name__, "__qualname__": name})
    return wp.struct(cls)


#: One task's parameters as the kernels take them (a ``wp.struct`` per env dtype, passed by
#: value): the requirement's targets and tolerances, the payload geometry, the flags that
#: choose the requirement, observation and reward. Build one with :func:`task_params`.
TaskParams = {S: _task_params_struct(S) for S in (wp.float32, wp.float64)}


def task_params(fp: Any, ip: Any, dtype: type) -> Any:
    """The :data:`TaskParams` of the host arrays ``fp`` (``NUM_FLOAT_PARAMS``,) and ``ip``
    (``NUM_INT_PARAMS``,) (layout above) for the env dtype ``dtype`` (``wp.float32`` or
    ``wp.float64``); the one place where the host view becomes the kernels' struct."""
    p = TaskParams[dtype]()
    for name, (k, w) in FLOAT_FIELDS.items():
        values = [float(x) for x in fp[k : k + w]]
        setattr(p, name, values[0] if w == 1 else _field_type(dtype, w)(*values))
    for name, k in INT_FIELDS.items():
        setattr(p, name, int(ip[k]))
    return p


#: Thesis reward term order (columns of ``terms`` and of the ``scales`` array).
REWARD_TERMS = (
    "distance",
    "completion",
    "actuator_limit",
    "collision",
    "time_limit",
    "final_base_velocity",
)
#: Progress reward term order; the scales array holds ``(w_p [1/m], w_o [1/rad], w_v
#: [s/m], completion, latch, collision, actuator_limit, w_e)``.
PROGRESS_TERMS = (
    "progress",
    "orientation",
    "slow_down",
    "completion",
    "latch",
    "collision",
    "actuator_limit",
    "effort",
)
NUM_TERMS = 8
#: Speed [m/s or rad/s] above which a step counts as diverged (handled like a non-finite one).
DIVERGED = wp.constant(1.0e4)


# ----------------------------------------------------------------------------- actuators
@wp.func
def rate_envelope(theta: Any, rate_max: Any, limit: Any, brake_accel: Any):
    """Allowed joint rates (lo, hi) [rad/s]: the rate limit, and the speed from which the
    joint can still stop before its position limit braking at ``brake_accel`` [rad/s^2]."""
    zero = theta - theta
    two = zero + type(theta)(2.0)
    tiny = zero + type(theta)(1.0e-12)  # sqrt's adjoint is infinite at 0 (past a limit)
    hi = wp.min(rate_max, wp.sqrt(two * brake_accel * wp.max(limit - theta, zero) + tiny))
    lo = -wp.min(rate_max, wp.sqrt(two * brake_accel * wp.max(limit + theta, zero) + tiny))
    return lo, hi


@wp.func
def servo_acceleration(
    mode: int, a: Any, theta: Any, rate: Any, rate_max: Any, target_range: Any, w_n: Any, zeta: Any
):
    """Joint acceleration [rad/s^2] the servo asks for from a normalised target ``a``."""
    two = a - a + type(a)(2.0)
    if mode == ACTION_POSITION:
        return w_n * w_n * (a * target_range - theta) - two * zeta * w_n * rate
    return w_n * (a * rate_max - rate)


@wp.func
def servo_joint_accel(
    i: int,
    j: int,
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    action: wp.array2d(dtype=Any),
    arm_inertia: wp.array3d(dtype=Any),
    joint_torque: wp.array(dtype=Any),
    joint_rate: wp.array(dtype=Any),
    joint_limit: wp.array(dtype=Any),
    target_range: wp.array(dtype=Any),
    servo_params: wp.array(dtype=Any),
    mode: int,
    servo: int,
):
    """Env ``i``'s joint ``j``: the acceleration the target-mode servo requests [rad/s^2],
    clipped to the rate envelope when ``servo`` is 1 (``actuate``)."""
    one = servo_params[0] / servo_params[0]
    th = q[i, 7 + j]
    w = u[i, 6 + j]
    a = wp.clamp(action[i, 6 + j], -one, one)
    acc = servo_acceleration(
        mode, a, th, w, joint_rate[j], target_range[j], servo_params[0], servo_params[1]
    )
    if servo == 1:
        lo, hi = rate_envelope(
            th,
            joint_rate[j],
            joint_limit[j],
            servo_params[3] * joint_torque[j] / arm_inertia[i, j, j],
        )
        acc = wp.clamp(acc, (lo - w) / servo_params[2], (hi - w) / servo_params[2])
    return acc


@wp.func
def servo_joint_torque(
    i: int, j: int, nm: int, arm_inertia: wp.array3d(dtype=Any), accel: wp.array2d(dtype=Any)
):
    """Env ``i``'s joint ``j``: the torque of the servo's requested accelerations through the
    arm's inertia, ``sum_k arm_inertia[i, j, k] accel[i, k]`` [N m], before the common
    scaling (``actuate``; ``accel`` is :func:`servo_accelerations`' output)."""
    t = type(arm_inertia[i, j, 0])(0.0)
    for k in range(SERVO_JOINTS):
        if k < nm:
            t += arm_inertia[i, j, k] * accel[i, k]
    return t


@wp.func
def servo_torque_scale(
    i: int,
    nm: int,
    arm_inertia: wp.array3d(dtype=Any),
    joint_torque: wp.array(dtype=Any),
    accel: wp.array2d(dtype=Any),
):
    """Env ``i``: the common factor (in (0, 1]) that keeps every servo torque
    (:func:`servo_joint_torque`) within its limit ``joint_torque`` [N m] (``actuate``).

    The loop runs to the constant ``SERVO_JOINTS`` so Warp unrolls it: the adjoint of the
    running minimum, a value carried across the iterations of a run-time loop, is wrong."""
    scale = type(joint_torque[0])(1.0)
    for j in range(SERVO_JOINTS):
        if j < nm:
            t = servo_joint_torque(i, j, nm, arm_inertia, accel)
            if wp.abs(t) > joint_torque[j]:
                scale = wp.min(scale, joint_torque[j] / wp.abs(t))
    return scale


@wp.kernel
def servo_accelerations(
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    action: wp.array2d(dtype=Any),
    arm_inertia: wp.array3d(dtype=Any),
    joint_torque: wp.array(dtype=Any),
    joint_rate: wp.array(dtype=Any),
    joint_limit: wp.array(dtype=Any),
    target_range: wp.array(dtype=Any),
    servo_params: wp.array(dtype=Any),
    mode: int,
    servo: int,
    # outputs
    accel: wp.array2d(dtype=Any),
):
    """Target modes' first launch, one thread per env and joint (dim (N, Nm)): the joint
    accelerations the computed-torque servo requests (:func:`servo_joint_accel`), which
    :func:`actuate` turns into torques.

    Shapes: q (N, nq), u (N, nv), action (N, nv) in [-1, 1] (clipped), arm_inertia
    (N, Nm, Nm) [kg m^2] (its diagonal sets the braking acceleration), joint_torque /
    joint_rate / joint_limit / target_range (Nm,) [N m, rad/s, rad, rad], servo_params (4,)
    as in :func:`actuate`; mode ``ACTION_POSITION`` or ``ACTION_VELOCITY``. Output: accel
    (N, Nm) [rad/s^2]."""
    i, j = wp.tid()
    accel[i, j] = servo_joint_accel(
        i,
        j,
        q,
        u,
        action,
        arm_inertia,
        joint_torque,
        joint_rate,
        joint_limit,
        target_range,
        servo_params,
        mode,
        servo,
    )


@wp.kernel
def actuate(
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    action: wp.array2d(dtype=Any),
    arm_inertia: wp.array3d(dtype=Any),
    free_inertia: wp.array2d(dtype=Any),
    accel: wp.array2d(dtype=Any),
    base_limits: wp.array(dtype=Any),
    joint_torque: wp.array(dtype=Any),
    joint_rate: wp.array(dtype=Any),
    joint_limit: wp.array(dtype=Any),
    target_range: wp.array(dtype=Any),
    servo_params: wp.array(dtype=Any),
    mode: int,
    servo: int,
    nm: int,
    # outputs
    tau: wp.array2d(dtype=Any),
):
    """Normalised commands -> generalized forces (module docstring), one thread per env.

    Shapes: q (N, nq), u (N, nv); action (N, nv) in [-1, 1] (clipped here); arm_inertia
    (N, Nm, Nm) the arm's inertia with the base free, ``D_mm - D_mb D_bb^-1 D_bm``
    [kg m^2], and free_inertia (N, Nm) each joint's inertia with everything else free,
    ``1 / (arm_inertia^-1)_jj`` (the env computes both once per control step); accel
    (N, Nm) [rad/s^2] the servo's joint accelerations, written by
    :func:`servo_accelerations` just before in the target modes (read only, never written
    here; not read in torque mode); base_limits (2,) ``[F_max [N], T_max [N m]]``;
    joint_torque / joint_rate / joint_limit / target_range (Nm,) [N m, rad/s, rad, rad];
    servo_params (4,) ``[w_n [rad/s], zeta, t_s [s], brake fraction]``. Output: tau (N, nv)
    base force in world [N], base torque in the base frame [N m], joint torques [N m].

    Target modes run a computed-torque servo: the requested joint accelerations (clipped to
    the rate envelope, reached in ``t_s``) times ``arm_inertia``, so the joints respond
    decoupled at ``w_n`` whatever the arm's pose and payload; where a torque would pass its
    limit, all of them are scaled by the same factor (the direction, hence the decoupling,
    is kept). Torque mode clips each joint's torque to the envelope with ``free_inertia``
    (never overshooting it).
    """
    i = wp.tid()
    one = base_limits[0] / base_limits[0]
    quat = wp.normalize(wp.quaternion(q[i, 3], q[i, 4], q[i, 5], q[i, 6]))
    thrust = (
        wp.vector(
            wp.clamp(action[i, 0], -one, one),
            wp.clamp(action[i, 1], -one, one),
            wp.clamp(action[i, 2], -one, one),
        )
        * base_limits[0]
    )
    f = wp.quat_rotate(quat, thrust)
    tau[i, 0] = f[0]
    tau[i, 1] = f[1]
    tau[i, 2] = f[2]
    for k in range(3, 6):
        tau[i, k] = wp.clamp(action[i, k], -one, one) * base_limits[1]
    if mode == ACTION_TORQUE:
        t_s, brake = servo_params[2], servo_params[3]
        for j in range(nm):
            th = q[i, 7 + j]
            w = u[i, 6 + j]
            a = wp.clamp(action[i, 6 + j], -one, one)
            lo, hi = rate_envelope(
                th, joint_rate[j], joint_limit[j], brake * joint_torque[j] / arm_inertia[i, j, j]
            )
            t = a * joint_torque[j]
            if servo == 1:
                t = wp.clamp(
                    t, free_inertia[i, j] * (lo - w) / t_s, free_inertia[i, j] * (hi - w) / t_s
                )
            tau[i, 6 + j] = wp.clamp(t, -joint_torque[j], joint_torque[j])
    else:
        # torques of the requested accelerations, scaled down together when one would pass
        # its limit (clipping them one by one would break the decoupling: the coaxial roll
        # joints of the zero pose would drift apart in their null motion); the product is
        # formed twice, never carried from the first loop, and both loops are unrolled
        # (Warp's adjoint of a value carried across the iterations of a run-time loop is
        # wrong, which the kernel's gradcheck found)
        scale = servo_torque_scale(i, nm, arm_inertia, joint_torque, accel)
        for j in range(SERVO_JOINTS):
            if j < nm:
                tau[i, 6 + j] = scale * servo_joint_torque(i, j, nm, arm_inertia, accel)


@wp.kernel
def arm_inertia(
    D: wp.array3d(dtype=Any),
    # outputs
    arm: wp.array3d(dtype=Any),
):
    """The arm's inertia with the base free, ``D_mm - D_mb D_bb^-1 D_bm`` (N, Nm, Nm)
    [kg m^2], from the generalized inertia D (N, nv, nv); launched over (N, Nm, Nm).

    Uses the free-floating base block ``D_bb = [[M 1, B], [B^T, C]]`` (M the total mass, the
    base velocity being its centre-of-mass velocity): with ``S = C - B^T B / M`` and
    ``y_j = B^T t_j / M - r_j`` for the base column ``(t_j, r_j)`` of joint j, the entry is
    ``D_jk - t_j . t_k / M - y_j^T S^-1 y_k``. Every thread reads D only (no scratch), so the
    kernel differentiates on a tape.
    """
    i, j, k = wp.tid()
    m = D[i, 0, 0]
    B = wp.matrix(
        D[i, 0, 3],
        D[i, 0, 4],
        D[i, 0, 5],
        D[i, 1, 3],
        D[i, 1, 4],
        D[i, 1, 5],
        D[i, 2, 3],
        D[i, 2, 4],
        D[i, 2, 5],
        shape=(3, 3),
    )
    C = wp.matrix(
        D[i, 3, 3],
        D[i, 3, 4],
        D[i, 3, 5],
        D[i, 4, 3],
        D[i, 4, 4],
        D[i, 4, 5],
        D[i, 5, 3],
        D[i, 5, 4],
        D[i, 5, 5],
        shape=(3, 3),
    )
    S = C - wp.transpose(B) @ B / m
    tj = wp.vector(D[i, 0, 6 + j], D[i, 1, 6 + j], D[i, 2, 6 + j])
    rj = wp.vector(D[i, 3, 6 + j], D[i, 4, 6 + j], D[i, 5, 6 + j])
    tk = wp.vector(D[i, 0, 6 + k], D[i, 1, 6 + k], D[i, 2, 6 + k])
    rk = wp.vector(D[i, 3, 6 + k], D[i, 4, 6 + k], D[i, 5, 6 + k])
    yj = wp.transpose(B) @ tj / m - rj
    yk = wp.transpose(B) @ tk / m - rk
    arm[i, j, k] = D[i, 6 + j, 6 + k] - wp.dot(tj, tk) / m - wp.dot(yj, wp.inverse(S) @ yk)


@wp.kernel
def split_state(
    state: wp.array2d(dtype=Any),
    nq: int,
    # outputs
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
):
    """``[q, u]`` (B, nq + nv) -> q (B, nq), u (B, nv); launched over (B, nq + nv)."""
    i, k = wp.tid()
    if k < nq:
        q[i, k] = state[i, k]
    else:
        u[i, k - nq] = state[i, k]


@wp.kernel
def join_state(
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    nq: int,
    # outputs
    state: wp.array2d(dtype=Any),
):
    """q (B, nq), u (B, nv) -> ``[q, u]`` (B, nq + nv); launched over (B, nq + nv)."""
    i, k = wp.tid()
    if k < nq:
        state[i, k] = q[i, k]
    else:
        state[i, k] = u[i, k - nq]


@wp.kernel
def place_payload(
    nm: int,
    design: wp.array2d(dtype=Any),
    ee_offset: wp.array(dtype=Any),
    mass: wp.array2d(dtype=Any),
    com_in: wp.array2d(dtype=Any),
    inertia_in: wp.array2d(dtype=Any),
    payload_p: wp.array(dtype=Any),
    payload_q: wp.array(dtype=Any),
    # outputs
    com: wp.array2d(dtype=Any),
    inertia: wp.array2d(dtype=Any),
):
    """The last body's centre of mass and inertia with the payload at its latched pose.

    Launch over (N, Nm + 1); ``inertia`` is (N, Nm + 2): the bodies' moments and, in the
    extra row ``Nm + 1``, the last body's products of inertia ``(J_xy, J_xz, J_yz)`` (the
    tensor's off-diagonal entries about its COM in its frame), which the generated dynamics
    read when the row is there (:mod:`warp_spacebot.kernels.articulation`). The design
    kernel puts the payload box (design columns ``m_payload, px, py, pz``) at its nominal
    grasp: its centre ``px / 2`` ahead of the end-effector frame, its axes those of the
    frame. Where env ``e`` holds the payload at ``(payload_p, payload_q)`` in the
    end-effector frame (:func:`latch_pose`) instead, this moves the payload's mass there:
    the exact COM and inertia tensor of link + turned payload. A payload at its nominal
    pose (identity) or none (mass 0) is copied unchanged, bit for bit, products 0.
    """
    e, j = wp.tid()
    com[e, j] = com_in[e, j]
    inertia[e, j] = inertia_in[e, j]
    if j != nm:
        return
    zv = com_in[e, j] - com_in[e, j]
    inertia[e, nm + 1] = zv
    m_p = design[e, 4 + nm]
    rp = payload_p[e]
    rq = payload_q[e]
    zero = m_p - m_p
    one = zero + type(m_p)(1.0)
    if m_p <= zero:
        return
    if rp[0] == zero and rp[1] == zero and rp[2] == zero:
        if rq[0] == zero and rq[1] == zero and rq[2] == zero and rq[3] == one:
            return
    size = wp.vector(design[e, 5 + nm], design[e, 6 + nm], design[e, 7 + nm])
    half = zero + type(m_p)(0.5)
    ip = box_inertia(m_p, size)
    ahead = wp.vector(half * size[0], zero, zero)
    c_nom = ee_offset[e] + ahead
    c_new = ee_offset[e] + rp + wp.quat_rotate(rq, ahead)
    m = mass[e, j]
    c0 = com_in[e, j]
    i0 = inertia_in[e, j]
    none = wp.diag(zv)  # a point mass's own inertia about its COM
    # whole body about the link origin, less the nominal payload, plus the placed one
    j_o = inertia_about_point(m, c0, wp.diag(i0))
    j_o = j_o - inertia_about_point(m_p, c_nom, wp.diag(ip))
    j_o = j_o + inertia_about_point(m_p, c_new, rotated_inertia(wp.quat_to_matrix(rq), ip))
    c = c0 + (c_new - c_nom) * (m_p / m)
    j_c = j_o - inertia_about_point(m, c, none)
    com[e, j] = c
    inertia[e, j] = wp.vector(j_c[0, 0], j_c[1, 1], j_c[2, 2])
    inertia[e, nm + 1] = wp.vector(j_c[0, 1], j_c[0, 2], j_c[1, 2])


# ----------------------------------------------------------------------------- geometry
@wp.func
def box_sdf(p: Any, half: Any):
    """Signed distance [m] of a point ``p`` (box frame) to a box of half extents ``half``."""
    d = wp.vector(wp.abs(p[0]) - half[0], wp.abs(p[1]) - half[1], wp.abs(p[2]) - half[2])
    zero = d[0] - d[0]
    outside = wp.length(wp.vector(wp.max(d[0], zero), wp.max(d[1], zero), wp.max(d[2], zero)))
    inside = wp.min(wp.max(d[0], wp.max(d[1], d[2])), zero)
    return outside + inside


@wp.func
def hex_prism_sdf(p: Any, half: Any):
    """Signed distance bound [m] of ``p`` (prism frame) to a hexagonal prism.

    ``half = (apothem, unused, half depth)``; the flats' normals lie at 0, 60 and 120 deg
    about the prism's z axis. Max of slab distances: exact inside, a lower bound outside.
    """
    x = p[0]
    c = type(x)(0.5)
    s = type(x)(0.8660254037844386)
    d0 = wp.abs(p[0]) - half[0]
    d1 = wp.abs(c * p[0] + s * p[1]) - half[0]
    d2 = wp.abs(-c * p[0] + s * p[1]) - half[0]
    dz = wp.abs(p[2]) - half[2]
    return wp.max(wp.max(d0, d1), wp.max(d2, dz))


@wp.func
def obstacle_sdf(p: Any, kind: int, centre: Any, rot: Any, half: Any):
    """Signed distance [m] of a world point to one obstacle (``rot``: world from local)."""
    local = wp.transpose(rot) @ (p - centre)
    if kind == OBSTACLE_HEX:
        return hex_prism_sdf(local, half)
    return box_sdf(local, half)


@wp.func
def scene_sdf(
    p: Any,
    near: int,
    obs_kind: wp.array(dtype=int),
    obs_pos: wp.array(dtype=Any),
    obs_rot: wp.array(dtype=Any),
    obs_half: wp.array(dtype=Any),
):
    """Smallest signed distance [m] of a world point to the static obstacles whose bit is
    set in ``near`` (at most 31 obstacles; see :func:`near_obstacles`)."""
    x = p[0]
    d = type(x)(1.0e6)
    for k in range(obs_kind.shape[0]):
        if (near >> k) & 1 == 1:
            d = wp.min(d, obstacle_sdf(p, obs_kind[k], obs_pos[k], obs_rot[k], obs_half[k]))
    return d


@wp.func
def near_obstacles(
    c: Any, radius: Any, obs_pos: wp.array(dtype=Any), obs_bound: wp.array(dtype=Any)
):
    """Bit mask of the obstacles whose bounding sphere meets the sphere (c, radius): a cheap
    broad phase so that the point tests only visit obstacles next to the robot."""
    mask = int(0)
    for k in range(obs_pos.shape[0]):
        if wp.length(obs_pos[k] - c) < radius + obs_bound[k]:
            mask = mask | (1 << k)
    return mask


@wp.func
def box_point(c: Any, rot: Any, half: Any, a: int, b: int, e: int):
    """Sample point (a, b, e) in {-1, 0, 1}^3 of an oriented box, world [m]."""
    h = half[0]
    fa = type(h)(float(a))
    fb = type(h)(float(b))
    fe = type(h)(float(e))
    return c + rot @ wp.vector(fa * half[0], fb * half[1], fe * half[2])


@wp.func
def box_hits_scene(
    c: Any,
    rot: Any,
    half: Any,
    near: int,
    obs_kind: wp.array(dtype=int),
    obs_pos: wp.array(dtype=Any),
    obs_rot: wp.array(dtype=Any),
    obs_half: wp.array(dtype=Any),
    clearance: Any,
):
    """1 if any of the box's 27 sample points lies inside an obstacle (or closer to one than
    ``clearance`` [m]), else 0."""
    for a in range(-1, 2):
        for b in range(-1, 2):
            for e in range(-1, 2):
                p = box_point(c, rot, half, a, b, e)
                if scene_sdf(p, near, obs_kind, obs_pos, obs_rot, obs_half) < clearance:
                    return 1
    return 0


@wp.func
def box_hits_box(c: Any, rot: Any, half: Any, oc: Any, orot: Any, ohalf: Any, clearance: Any):
    """1 if a sample point of box (c, rot, half) lies inside box (oc, orot, ohalf) (or closer
    than ``clearance``), else 0."""
    for a in range(-1, 2):
        for b in range(-1, 2):
            for e in range(-1, 2):
                if (
                    obstacle_sdf(box_point(c, rot, half, a, b, e), OBSTACLE_BOX, oc, orot, ohalf)
                    < clearance
                ):
                    return 1
    return 0


@wp.func
def capsule_hits(
    p0: Any,
    p1: Any,
    radius: Any,
    near: int,
    obs_kind: wp.array(dtype=int),
    obs_pos: wp.array(dtype=Any),
    obs_rot: wp.array(dtype=Any),
    obs_half: wp.array(dtype=Any),
    has_box: int,
    bc: Any,
    brot: Any,
    bhalf: Any,
):
    """1 if the capsule p0-p1 (sampled at 4 points) touches an obstacle or the extra box."""
    for k in range(4):
        p = p0 + (p1 - p0) * (type(radius)(float(k)) / type(radius)(3.0))
        if scene_sdf(p, near, obs_kind, obs_pos, obs_rot, obs_half) < radius:
            return 1
        if has_box == 1:
            if obstacle_sdf(p, OBSTACLE_BOX, bc, brot, bhalf) < radius:
                return 1
    return 0


# ----------------------------------------------------------------------------- reward terms
@wp.func
def distance_reward(distance: Any):
    """Per step: minus the distance [m] between the moving element and its target (3.2.4)."""
    return -distance


@wp.func
def completion_reward(completed: int):
    """+1 (times the scale: 1000 in the thesis) on completing the requirement."""
    return float(completed)


@wp.func
def actuator_limit_penalty(exceeded: int):
    """-1 (times the scale) when an arm joint is past its limits (env docstring)."""
    return -float(exceeded)


@wp.func
def collision_penalty(collided: int):
    """-1 (times the scale) on any collision of the robot or its payload."""
    return -float(collided)


@wp.func
def time_limit_penalty(timed_out: int):
    """-1 (times 30) when the episode reaches the time limit (thesis reward only)."""
    return -float(timed_out)


@wp.func
def final_base_velocity_penalty(final: int, base_speed: Any):
    """At the final step of an episode: minus the base's linear speed [m/s]."""
    return -float(final) * float(base_speed)


@wp.func
def shaped_distance(d: float, d0: float):
    """``psi(d) = d + d0 ln(1 + d / d0)`` [m]: the distance, steeper within ~d0 of 0."""
    return d + d0 * wp.log(1.0 + d / d0)


@wp.func
def progress_reward(d_prev: float, d: float, d0: float):
    """Position progress ``psi(d_prev) - psi(d)`` [m] (times ``w_p``): potential-based."""
    return shaped_distance(d_prev, d0) - shaped_distance(d, d0)


@wp.func
def orientation_reward(phi_prev: float, phi: float):
    """Axis progress ``phi_prev - phi`` [rad] (times ``w_o``): potential-based."""
    return phi_prev - phi


@wp.func
def slow_down_reward(s_prev: float, s: float):
    """Near-target speed given up, ``s_prev - s`` with ``s = |v| exp(-d / d_v)`` [m/s]
    (times ``w_v``): potential-based."""
    return s_prev - s


@wp.func
def effort_cost(action: wp.array2d(dtype=Any), i: int, nv: int):
    """Minus the mean squared (clipped) command [-] (times ``w_e``): fuel and wheel work."""
    x = action[i, 0]
    one = x - x + type(x)(1.0)
    acc = float(0.0)
    for k in range(nv):
        a = float(wp.clamp(action[i, k], -one, one))
        acc += a * a
    return -acc / float(nv)


# ----------------------------------------------------------------------------- helpers
@wp.func
def moving_element(
    moving: int, ee_p: Any, ee_rot: Any, ee_w: Any, ee_v: Any, pp: Any, prot: Any, task: Any
):
    """Position, outward axis and velocity (world) of the requirement's moving element;
    ``(pp, prot)`` is the payload frame (:func:`payload_frame`: origin, rotation matrix)."""
    if moving == MOVING_PAYLOAD_IFACE:
        r = pp + prot @ task.conn_e - ee_p
        return ee_p + r, prot @ task.conn_n_e, ee_v + wp.cross(ee_w, r)
    return ee_p, wp.transpose(ee_rot)[0], ee_v


@wp.func
def current_target(
    grasp_phase: int,
    phase: int,
    ee_p: Any,
    ee_rot: Any,
    ee_w: Any,
    ee_v: Any,
    pp: Any,
    prot: Any,
    task: Any,
):
    """The element that must move and where to: (position, axis, velocity, target, target
    axis, mode) with mode -1 for the grasp connection (phase 0), else the requirement code;
    ``(pp, prot)`` the payload frame (origin, rotation matrix)."""
    if grasp_phase == 1 and phase == 0:
        return (ee_p, wp.transpose(ee_rot)[0], ee_v, task.grasp, task.grasp_n, -1)
    mp, mn, mv = moving_element(task.moving, ee_p, ee_rot, ee_w, ee_v, pp, prot, task)
    req = task.requirement
    if req == REQ_DISCONNECT:
        return mp, mn, mv, task.disc_target, task.port_n, req
    return mp, mn, mv, task.target, task.target_n, req


@wp.func
def axis_matters(mode: int, task: Any):
    """1 where the requirement includes the moving element's axis (connect, grasp, pose)."""
    if mode == -1 or mode == REQ_CONNECT:
        return 1
    if mode == REQ_MOVE_WITHIN and task.pose == 1:
        return 1
    return 0


@wp.func
def safe_length(v: Any):
    """``|v|`` with a finite adjoint at ``v = 0`` (Warp's is 0/0 there, and an observation
    kernel's adjoint runs through every output, also those not differentiated)."""
    x = v[0]
    return wp.sqrt(wp.dot(v, v) + type(x)(1.0e-24))


@wp.func
def axis_error(mn: Any, target_n: Any):
    """Angle [rad] between the moving axis and the opposite of the target's axis (the
    argument kept off +-1, where acos's adjoint is infinite)."""
    c = -wp.dot(mn, target_n)
    lim = c - c + type(c)(1.0 - 1.0e-12)
    return float(wp.acos(wp.clamp(c, -lim, lim)))


@wp.func
def write_target(i: int, mp: Any, target: Any, target_n: Any, tobs: wp.array2d(dtype=float)):
    """Optional ``"target"`` group (6): target minus moving element [m] (3), target axis (3)."""
    d = target - mp
    for k in range(3):
        tobs[i, k] = float(d[k])
        tobs[i, 3 + k] = float(target_n[k])


@wp.func
def connected(p: Any, n: Any, v: Any, target: Any, target_n: Any, task: Any):
    """Table A.1 connection test of an interface (p, n, v) against a fixed target (1/0)."""
    ok = int(0)
    if wp.length(p - target) <= task.axial_tolerance:
        if -wp.dot(n, target_n) >= task.cos_angle:
            if wp.length(v) <= task.speed_tolerance:
                ok = 1
    return ok


@wp.func
def requirement_met(
    mode: int,
    mp: Any,
    mn: Any,
    mv: Any,
    target: Any,
    target_n: Any,
    task: Any,
):
    """1 when the requirement of ``mode`` (``current_target``) holds; the grasp connection
    (mode -1) is the connect test; the disconnect needs the interface pulled off its port
    along the port's outward axis by more than ``tolerance`` (a sideways slide or a swing
    about the port does not disconnect an iSSI)."""
    if mode == REQ_DISCONNECT:
        if wp.dot(mp - task.port, task.port_n) > task.tolerance:
            return 1
        return 0
    if mode == REQ_CONNECT or mode == -1:
        return connected(mp, mn, mv, target, target_n, task)
    if wp.length(mp - target) < task.tolerance:
        if task.pose == 0:
            return 1
        if -wp.dot(mn, target_n) >= task.cos_angle and wp.length(mv) <= task.speed_tolerance:
            return 1
    return 0


@wp.func
def write_observation(
    i: int,
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    nm: int,
    has_payload: int,
    pay_c: Any,
    pay_q: Any,
    task: Any,
    obs: wp.array2d(dtype=float),
):
    """Thesis observation (2N + 10, N = 6 + Nm), see SpaceRobotEnv for the order."""
    n = 6 + nm
    e = quat_to_euler_zyx(q[i, 3], q[i, 4], q[i, 5], q[i, 6])
    for k in range(3):
        obs[i, k] = float(q[i, k])
        obs[i, 3 + k] = float(e[k])
    for j in range(nm):
        obs[i, 6 + j] = float(q[i, 7 + j])
    for k in range(n):
        obs[i, n + k] = float(u[i, k])
    b = 2 * n
    if has_payload == 1:
        pe = quat_to_euler_zyx(pay_q[0], pay_q[1], pay_q[2], pay_q[3])
        for k in range(3):
            obs[i, b + k] = float(pay_c[k])
            obs[i, b + 3 + k] = float(pe[k])
            obs[i, b + 6 + k] = float(task.payload_size[k])
        obs[i, b + 9] = float(task.payload_mass)
    else:
        for k in range(10):
            obs[i, b + k] = 0.0


@wp.func
def write_vec(obs: wp.array2d(dtype=float), i: int, k: int, v: Any):
    """``obs[i, k:k+3] = v`` (float32)."""
    for c in range(3):
        obs[i, k + c] = float(v[c])


@wp.func
def write_relative_observation(
    i: int,
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    nm: int,
    mp: Any,
    mn: Any,
    mv: Any,
    target: Any,
    target_n: Any,
    attached: int,
    phase: int,
    obs: wp.array2d(dtype=float),
):
    """Default observation (27 + 3 Nm + 2), see SpaceRobotEnv for the order: base-frame
    vectors, the attitude as two columns of its rotation matrix, joints as sin / cos."""
    rot = wp.quat_to_matrix(wp.normalize(wp.quaternion(q[i, 3], q[i, 4], q[i, 5], q[i, 6])))
    rt = wp.transpose(rot)
    err = rt @ (target - mp)
    x = err[0]
    near = type(x)(0.1)
    write_vec(obs, i, 0, err)
    write_vec(obs, i, 3, err / wp.max(safe_length(err), near))
    write_vec(obs, i, 6, -(rt @ target_n))
    write_vec(obs, i, 9, rt @ mn)
    write_vec(obs, i, 12, wp.vector(rot[0, 0], rot[1, 0], rot[2, 0]))
    write_vec(obs, i, 15, wp.vector(rot[0, 1], rot[1, 1], rot[2, 1]))
    write_vec(obs, i, 18, rt @ wp.vector(u[i, 0], u[i, 1], u[i, 2]))
    write_vec(obs, i, 21, wp.vector(u[i, 3], u[i, 4], u[i, 5]))
    write_vec(obs, i, 24, rt @ mv)
    b = 27
    for j in range(nm):
        obs[i, b + j] = float(wp.sin(q[i, 7 + j]))
        obs[i, b + nm + j] = float(wp.cos(q[i, 7 + j]))
        obs[i, b + 2 * nm + j] = float(u[i, 6 + j])
    obs[i, b + 3 * nm] = float(attached)
    obs[i, b + 3 * nm + 1] = float(phase)


@wp.func
def payload_frame(attached: int, ee_p: Any, ee_q: Any, rel_p: Any, rel_q: Any, task: Any):
    """Payload frame (origin, quaternion): when attached, the end-effector frame composed
    with the payload's pose in it, ``(rel_p, rel_q)`` (the pose it had there at the latch,
    :func:`latch_pose`; identity for a payload held in its nominal grasp), else stowed."""
    if attached == 1:
        return ee_p + wp.quat_rotate(ee_q, rel_p), ee_q * rel_q
    return task.stow_p, task.stow_q


@wp.func
def latch_pose(ee_p: Any, ee_q: Any, task: Any):
    """The stowed payload's pose in the end-effector frame ``(ee_p, ee_q)`` (position,
    quaternion): what the latch holds it at, so that attaching moves nothing."""
    return wp.quat_rotate_inv(ee_q, task.stow_p - ee_p), wp.quat_inverse(ee_q) * task.stow_q


@wp.func
def observe_env(
    i: int,
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    nm: int,
    ee_p: Any,
    ee_q: Any,
    ee_w: Any,
    ee_v: Any,
    attached: int,
    rel_p: Any,
    rel_q: Any,
    phase: int,
    task: Any,
    obs: wp.array2d(dtype=float),
    tobs: wp.array2d(dtype=float),
    progress: wp.array2d(dtype=float),
):
    """Write env ``i``'s observation, target group and progress state ``(d, phi, s)``;
    ``(rel_p, rel_q)`` the payload's pose in the end-effector frame (:func:`payload_frame`)."""
    pp, pq = payload_frame(attached, ee_p, ee_q, rel_p, rel_q, task)
    mp, mn, mv, target, target_n, mode = current_target(
        task.grasp_phase,
        phase,
        ee_p,
        wp.quat_to_matrix(ee_q),
        ee_w,
        ee_v,
        pp,
        wp.quat_to_matrix(pq),
        task,
    )
    if task.observation == OBS_RELATIVE:
        write_relative_observation(i, q, u, nm, mp, mn, mv, target, target_n, attached, phase, obs)
    else:
        pc = pp + wp.quat_rotate(pq, task.box_c)
        write_observation(i, q, u, nm, task.has_payload, pc, pq, task, obs)
    write_target(i, mp, target, target_n, tobs)
    d = float(safe_length(target - mp))
    progress[i, 0] = d
    phi = float(0.0)
    slow = float(0.0)
    if axis_matters(mode, task) == 1:
        phi = axis_error(mn, target_n)
        slow = float(safe_length(mv)) * wp.exp(-d / float(task.slow_scale))
    progress[i, 1] = phi
    progress[i, 2] = slow


@wp.func
def robot_collides(
    body_pose: wp.array2d(dtype=Any),
    i: int,
    nm: int,
    ee_p: Any,
    ee_q: Any,
    attached: int,
    rel_p: Any,
    rel_q: Any,
    dims: Any,
    task: Any,
    obs_kind: wp.array(dtype=int),
    obs_pos: wp.array(dtype=Any),
    obs_rot: wp.array(dtype=Any),
    obs_half: wp.array(dtype=Any),
    obs_bound: wp.array(dtype=Any),
):
    """1 if env ``i``'s base box, link capsules or carried payload touch an obstacle (or the
    base / links touch the still-stowed payload), else 0. ``dims``: base box (dx, dy, dz);
    ``(rel_p, rel_q)``: the carried payload's pose in the end-effector frame."""
    base_p = wp.transform_get_translation(body_pose[i, 0])
    base_rot = wp.quat_to_matrix(wp.transform_get_rotation(body_pose[i, 0]))
    n_obs = near_obstacles(base_p, task.reach + task.clearance, obs_pos, obs_bound)
    has_payload = task.has_payload
    pp, pq = payload_frame(attached, ee_p, ee_q, rel_p, rel_q, task)
    prot = wp.quat_to_matrix(pq)
    pc = pp + prot @ task.box_c
    phalf = task.box_h
    stowed_obstacle = 0
    if has_payload == 1 and attached == 0:
        stowed_obstacle = 1
    base_half = dims * (dims[0] - dims[0] + type(dims[0])(0.5))
    clear = task.clearance
    if (
        box_hits_scene(
            base_p, base_rot, base_half, n_obs, obs_kind, obs_pos, obs_rot, obs_half, clear
        )
        == 1
    ):
        return 1
    if stowed_obstacle == 1:
        if box_hits_box(base_p, base_rot, base_half, pc, prot, phalf, clear) == 1:
            return 1
    radius = task.link_radius + clear
    for j in range(1, nm + 1):
        a = wp.transform_get_translation(body_pose[i, j])
        b = ee_p
        if j < nm:
            b = wp.transform_get_translation(body_pose[i, j + 1])
        if (
            capsule_hits(
                a,
                b,
                radius,
                n_obs,
                obs_kind,
                obs_pos,
                obs_rot,
                obs_half,
                stowed_obstacle,
                pc,
                prot,
                phalf,
            )
            == 1
        ):
            return 1
    if has_payload == 1 and attached == 1:
        if box_hits_scene(pc, prot, phalf, n_obs, obs_kind, obs_pos, obs_rot, obs_half, clear) == 1:
            return 1
    return 0


@wp.func
def joints_exceeded(
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    i: int,
    nm: int,
    joint_limit: wp.array(dtype=Any),
    joint_rate: wp.array(dtype=Any),
    margin: Any,
    rate_event: int,
):
    """1 if an arm joint is past ``(1 + margin)`` times its position limit (its hard stop),
    or, with ``rate_event``, its rate limit (the thesis's "exceeding the actuator limits")."""
    one = margin - margin + type(margin)(1.0)
    for j in range(nm):
        if wp.abs(q[i, 7 + j]) > joint_limit[j] * (one + margin):
            return 1
        if rate_event == 1 and wp.abs(u[i, 6 + j]) > joint_rate[j] * (one + margin):
            return 1
    return 0


# ----------------------------------------------------------------------------- post-step blocks
@wp.func
def write_back_state(
    i: int,
    q_new: wp.array2d(dtype=Any),
    u_new: wp.array2d(dtype=Any),
    flag: int,
    nm: int,
    # outputs
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
):
    """Copy env ``i``'s new state ``(q_new, u_new)`` into ``(q, u)`` unless the step was
    non-finite: ``flag`` set (a NaN / inf action or RK4 result) or a speed beyond
    ``DIVERGED`` [m/s or rad/s] (a blown-up integration); then the previous state stays.
    Returns 1 for a non-finite step, else 0."""
    nonfinite = int(0)
    if flag != 0:
        nonfinite = 1
    x = u_new[i, 0]
    diverged = type(x)(DIVERGED)
    for k in range(6 + nm):
        if wp.abs(u_new[i, k]) > diverged:
            nonfinite = 1
    if nonfinite == 0:  # the other envs are untouched either way
        for k in range(7 + nm):
            q[i, k] = q_new[i, k]
        for k in range(6 + nm):
            u[i, k] = u_new[i, k]
    return nonfinite


@wp.func
def check_requirement(
    task: Any,
    phase: int,
    nonfinite: int,
    ee_p: Any,
    ee_rot: Any,
    ee_w: Any,
    ee_v: Any,
    pp: Any,
    prot: Any,
):
    """The requirement of the current target (:func:`current_target`) after a step.

    Returns ``(success, latched, d, phi, s)``: ``success`` 1 where the sub-mission's
    requirement holds, ``latched`` 1 where the grasp's connection holds (phase 0: the
    target moves on), both 0 after a non-finite step; the progress state of the reward,
    ``d = |target - moving|`` [m], the axis error ``phi`` [rad] and the near-target speed
    ``s = |v| exp(-d / d_v)`` [m/s] (``phi = s = 0`` where the axis does not matter);
    ``(pp, prot)``: the payload frame (origin, rotation matrix).
    """
    mp, mn, mv, target, target_n, mode = current_target(
        task.grasp_phase, phase, ee_p, ee_rot, ee_w, ee_v, pp, prot, task
    )
    d = float(wp.length(mp - target))
    phi = float(0.0)
    s = float(0.0)
    if axis_matters(mode, task) == 1:
        phi = axis_error(mn, target_n)
        s = float(wp.length(mv)) * wp.exp(-d / float(task.slow_scale))
    success = int(0)
    latched = int(0)
    if nonfinite == 0:
        if requirement_met(mode, mp, mn, mv, target, target_n, task) == 1:
            if mode == -1:
                latched = 1
            else:
                success = 1
    return success, latched, d, phi, s


@wp.func
def honest_success(success: int, collided: int):
    """The step's success: the requirement met (``success``) and no collision in the same
    step. A step that meets the requirement while touching an obstacle is a collision (it
    earns no completion reward and, where collisions terminate, ends as one)."""
    if collided == 1:
        return 0
    return success


@wp.func
def episode_end(
    task: Any, steps: wp.int64, success: int, collided: int, exceeded: int, nonfinite: int
):
    """``(terminated, timed_out, time_penalty)`` of a step taken after ``steps`` steps of its
    episode: success, a non-finite step, and (where the task says so) a collision or a joint
    past its limits end the episode; the time limit truncates it (and earns the thesis
    reward's time penalty) unless it also terminated. ``success`` is the honest one
    (:func:`honest_success`): a step that collides never ends as a success."""
    timed_out = int(0)
    if steps + wp.int64(1) >= wp.int64(task.max_steps):
        timed_out = 1
    term = success
    if task.terminate_on_collision == 1 and collided == 1:
        term = 1
    if task.terminate_on_limit == 1 and exceeded == 1:
        term = 1
    if nonfinite == 1:
        term = 1
    time_penalty = int(0)
    if timed_out == 1 and term == 0:
        time_penalty = 1
    return term, timed_out, time_penalty


@wp.func
def progress_terms(
    scales: wp.array(dtype=float),
    prev: wp.vec3,
    now: wp.vec3,
    log_scale: float,
    success: int,
    latched: int,
    collided: int,
    exceeded: int,
    effort: float,
):
    """The scaled :data:`PROGRESS_TERMS` (8,) from the progress state ``(d, phi, s)`` of the
    previous step ``prev`` and of this one ``now`` (module docstring) and ``effort``
    (:func:`effort_cost`)."""
    return wp.vector(
        scales[0] * progress_reward(prev[0], now[0], log_scale),
        scales[1] * orientation_reward(prev[1], now[1]),
        scales[2] * slow_down_reward(prev[2], now[2]),
        scales[3] * completion_reward(success),
        scales[4] * float(latched),
        scales[5] * collision_penalty(collided),
        scales[6] * actuator_limit_penalty(exceeded),
        scales[7] * effort,
    )


@wp.func
def thesis_terms(
    scales: wp.array(dtype=float),
    d: float,
    success: int,
    exceeded: int,
    collided: int,
    time_penalty: int,
    final: int,
    base_speed: Any,
):
    """The scaled :data:`REWARD_TERMS` (sec. 3.2.4) in the first 6 of 8 entries (the rest
    0); ``final`` 1 on the episode's last step, ``base_speed`` [m/s]."""
    return wp.vector(
        scales[0] * distance_reward(d),
        scales[1] * completion_reward(success),
        scales[2] * actuator_limit_penalty(exceeded),
        scales[3] * collision_penalty(collided),
        scales[4] * time_limit_penalty(time_penalty),
        scales[5] * final_base_velocity_penalty(final, base_speed),
        0.0,
        0.0,
    )


@wp.func
def write_reward(
    i: int,
    t: Any,
    # outputs
    reward: wp.array(dtype=float),
    terms: wp.array2d(dtype=float),
):
    """Env ``i``'s reward, the sum of its terms ``t`` (8,), and the terms themselves (the
    thesis reward has 6, the progress reward 8: as many as ``terms`` has columns)."""
    total = float(0.0)
    for k in range(NUM_TERMS):
        total += t[k]
    for k in range(terms.shape[1]):
        terms[i, k] = t[k]
    reward[i] = total


# ----------------------------------------------------------------------------- kernels
@wp.kernel
def observe(
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    ee_pose: wp.array(dtype=Any),
    ee_vel: wp.array(dtype=Any),
    attached: wp.array(dtype=int),
    payload_p: wp.array(dtype=Any),
    payload_q: wp.array(dtype=Any),
    phase: wp.array(dtype=int),
    task: Any,
    nm: int,
    # outputs
    obs: wp.array2d(dtype=float),
    tobs: wp.array2d(dtype=float),
    progress: wp.array2d(dtype=float),
):
    """Observation, target group and progress state ``(d [m], phi [rad], s [m/s])`` (N, 3)
    of the current state (after a reset or ``set_state``, which restart the progress reward);
    ``payload_p`` / ``payload_q`` (N,): the carried payload's pose in the end-effector frame."""
    i = wp.tid()
    ee_w = wp.vector(ee_vel[i][0], ee_vel[i][1], ee_vel[i][2])
    ee_v = wp.vector(ee_vel[i][3], ee_vel[i][4], ee_vel[i][5])
    observe_env(
        i,
        q,
        u,
        nm,
        wp.transform_get_translation(ee_pose[i]),
        wp.transform_get_rotation(ee_pose[i]),
        ee_w,
        ee_v,
        attached[i],
        payload_p[i],
        payload_q[i],
        phase[i],
        task,
        obs,
        tobs,
        progress,
    )


@wp.kernel
def pose_collisions(
    body_pose: wp.array2d(dtype=Any),
    ee_pose: wp.array(dtype=Any),
    attached: wp.array(dtype=int),
    payload_p: wp.array(dtype=Any),
    payload_q: wp.array(dtype=Any),
    design: wp.array2d(dtype=Any),
    task: Any,
    obs_kind: wp.array(dtype=int),
    obs_pos: wp.array(dtype=Any),
    obs_rot: wp.array(dtype=Any),
    obs_half: wp.array(dtype=Any),
    obs_bound: wp.array(dtype=Any),
    nm: int,
    # outputs
    hit: wp.array(dtype=int),
):
    """1 per env whose pose (the kinematics' ``body_pose`` / ``ee_pose``) collides: the
    start-state check of the reset (:func:`robot_collides`)."""
    i = wp.tid()
    dims = wp.vector(design[i, 0], design[i, 1], design[i, 2])
    hit[i] = robot_collides(
        body_pose,
        i,
        nm,
        wp.transform_get_translation(ee_pose[i]),
        wp.transform_get_rotation(ee_pose[i]),
        attached[i],
        payload_p[i],
        payload_q[i],
        dims,
        task,
        obs_kind,
        obs_pos,
        obs_rot,
        obs_half,
        obs_bound,
    )


@wp.kernel
def env_post_step(
    q_new: wp.array2d(dtype=Any),
    u_new: wp.array2d(dtype=Any),
    flags: wp.array(dtype=wp.int32),
    body_pose: wp.array2d(dtype=Any),
    ee_pose: wp.array(dtype=Any),
    ee_vel: wp.array(dtype=Any),
    steps: wp.array(dtype=wp.int64),
    design: wp.array2d(dtype=Any),
    action: wp.array2d(dtype=Any),
    task: Any,
    joint_limit: wp.array(dtype=Any),
    joint_rate: wp.array(dtype=Any),
    scales: wp.array(dtype=float),
    obs_kind: wp.array(dtype=int),
    obs_pos: wp.array(dtype=Any),
    obs_rot: wp.array(dtype=Any),
    obs_half: wp.array(dtype=Any),
    obs_bound: wp.array(dtype=Any),
    nm: int,
    # outputs
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    attached: wp.array(dtype=int),
    phase: wp.array(dtype=int),
    attach_request: wp.array(dtype=int),
    payload_p: wp.array(dtype=Any),
    payload_q: wp.array(dtype=Any),
    progress: wp.array2d(dtype=float),
    obs: wp.array2d(dtype=float),
    reward: wp.array(dtype=float),
    terminated: wp.array(dtype=wp.bool),
    truncated: wp.array(dtype=wp.bool),
    terms: wp.array2d(dtype=float),
    events: wp.array2d(dtype=int),
    tobs: wp.array2d(dtype=float),
):
    """Everything after the dynamics for one env: write back the state, check the
    requirement, collisions and joint limits, fuse the reward terms and write the
    observation.

    ``task`` is the env's :data:`TaskParams`; ``design`` (N, 8 + Nm) gives the base box
    (dx, dy, dz); ``action`` (N, nv) the commands of this step (effort cost); ``progress``
    (N, 3) the ``(d, phi, s)`` of the previous step, overwritten with this step's.
    ``events`` (N, 5) int: success, collision, actuator limit, time limit, non-finite (a
    non-finite result or a speed above ``DIVERGED``; the env's state is then kept).
    ``attach_request`` is 1 where the grasp connected this step (the env attaches the
    payload after the launch); ``payload_p`` / ``payload_q`` (N,) the carried payload's pose
    in the end-effector frame, set at a latch to where the stowed payload is in it
    (:func:`latch_pose`: no jump). ``steps`` is the episode step count before this step.
    """
    i = wp.tid()
    nonfinite = write_back_state(i, q_new, u_new, flags[i], nm, q, u)
    ee_p = wp.transform_get_translation(ee_pose[i])
    ee_q = wp.transform_get_rotation(ee_pose[i])
    ee_w = wp.vector(ee_vel[i][0], ee_vel[i][1], ee_vel[i][2])
    ee_v = wp.vector(ee_vel[i][3], ee_vel[i][4], ee_vel[i][5])

    # requirement (the grasp's connection latches the payload and moves the target on)
    ph = phase[i]
    att = attached[i]
    rel_p = payload_p[i]
    rel_q = payload_q[i]
    pp, pq = payload_frame(att, ee_p, ee_q, rel_p, rel_q, task)
    success, latched, d, phi, s = check_requirement(
        task, ph, nonfinite, ee_p, wp.quat_to_matrix(ee_q), ee_w, ee_v, pp, wp.quat_to_matrix(pq)
    )
    attach_request[i] = latched
    if latched == 1:
        ph = 1
        att = 1
        phase[i] = 1
        attached[i] = 1
        rel_p, rel_q = latch_pose(ee_p, ee_q, task)
        payload_p[i] = rel_p
        payload_q[i] = rel_q
    exceeded = joints_exceeded(
        q_new, u_new, i, nm, joint_limit, joint_rate, task.limit_margin, task.rate_event
    )
    dims = wp.vector(design[i, 0], design[i, 1], design[i, 2])
    collided = robot_collides(
        body_pose, i, nm, ee_p, ee_q, att, rel_p, rel_q, dims, task,
        obs_kind, obs_pos, obs_rot, obs_half, obs_bound,
    )  # fmt: skip
    success = honest_success(success, collided)  # a collision outranks the requirement

    # episode end and reward (none after a non-finite step: the state was kept)
    term, timed_out, time_penalty = episode_end(
        task, steps[i], success, collided, exceeded, nonfinite
    )
    t = wp.vector(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if nonfinite == 0:
        if task.reward == REWARD_PROGRESS:
            t = progress_terms(
                scales,
                wp.vec3(progress[i, 0], progress[i, 1], progress[i, 2]),
                wp.vec3(d, phi, s),
                float(task.log_scale),
                success,
                latched,
                collided,
                exceeded,
                effort_cost(action, i, 6 + nm),
            )
        else:
            final = int(0)
            if term == 1 or timed_out == 1:
                final = 1
            base_speed = wp.length(wp.vector(u_new[i, 0], u_new[i, 1], u_new[i, 2]))
            t = thesis_terms(
                scales, d, success, exceeded, collided, time_penalty, final, base_speed
            )
    write_reward(i, t, reward, terms)
    terminated[i] = term == 1
    truncated[i] = timed_out == 1 and term == 0
    events[i, 0] = success
    events[i, 1] = collided
    events[i, 2] = exceeded
    events[i, 3] = time_penalty
    events[i, 4] = nonfinite
    # observation, target and progress state of the new state (after a latch: the new target)
    observe_env(
        i, q, u, nm, ee_p, ee_q, ee_w, ee_v, att, rel_p, rel_q, ph, task, obs, tobs, progress
    )


# ----------------------------------------------------------------------------- overloads
def _declare_overloads() -> None:
    """Declare the float32 and float64 overloads of every generic kernel up front.

    Warp rebuilds a module each time a new overload of one of its generic kernels is first
    launched (a new module hash), so an env that launched ``observe``, then ``actuate``,
    then ``env_post_step`` compiled this module three times on a cold cache. With all
    overloads declared at import the module is built once (both dtypes) and cached.
    """
    for S in (wp.float32, wp.float64):
        a2, a1 = wp.array2d(dtype=S), wp.array(dtype=S)
        tf = wp.array(dtype=wp.types.transformation(S))
        tf2 = wp.array2d(dtype=wp.types.transformation(S))
        v6 = wp.array(dtype=wp.types.vector(6, S))
        v3 = wp.array(dtype=wp.types.vector(3, S))
        m33 = wp.array(dtype=wp.types.matrix((3, 3), S))
        qt = wp.array(dtype=wp.types.quaternion(S))
        wp.overload(
            actuate,
            {
                "q": a2,
                "u": a2,
                "action": a2,
                "arm_inertia": wp.array3d(dtype=S),
                "free_inertia": a2,
                "base_limits": a1,
                "joint_torque": a1,
                "joint_rate": a1,
                "joint_limit": a1,
                "target_range": a1,
                "servo_params": a1,
                "accel": a2,
                "tau": a2,
            },
        )
        wp.overload(split_state, {"state": a2, "q": a2, "u": a2})
        wp.overload(
            place_payload,
            {
                "design": a2,
                "ee_offset": v3,
                "mass": a2,
                "com_in": wp.array2d(dtype=wp.types.vector(3, S)),
                "inertia_in": wp.array2d(dtype=wp.types.vector(3, S)),
                "payload_p": v3,
                "payload_q": qt,
                "com": wp.array2d(dtype=wp.types.vector(3, S)),
                "inertia": wp.array2d(dtype=wp.types.vector(3, S)),
            },
        )
        wp.overload(arm_inertia, {"D": wp.array3d(dtype=S), "arm": wp.array3d(dtype=S)})
        wp.overload(join_state, {"q": a2, "u": a2, "state": a2})
        wp.overload(
            observe,
            {
                "q": a2,
                "u": a2,
                "ee_pose": tf,
                "ee_vel": v6,
                "payload_p": v3,
                "payload_q": qt,
                "task": TaskParams[S],
            },
        )
        wp.overload(
            pose_collisions,
            {
                "body_pose": tf2,
                "ee_pose": tf,
                "payload_p": v3,
                "payload_q": qt,
                "design": a2,
                "task": TaskParams[S],
                "obs_pos": v3,
                "obs_rot": m33,
                "obs_half": v3,
                "obs_bound": a1,
            },
        )
        wp.overload(
            env_post_step,
            {
                "q_new": a2,
                "u_new": a2,
                "body_pose": tf2,
                "ee_pose": tf,
                "ee_vel": v6,
                "design": a2,
                "action": a2,
                "task": TaskParams[S],
                "joint_limit": a1,
                "joint_rate": a1,
                "obs_pos": v3,
                "obs_rot": m33,
                "obs_half": v3,
                "obs_bound": a1,
                "q": a2,
                "u": a2,
                "payload_p": v3,
                "payload_q": qt,
            },
        )


_declare_overloads()
