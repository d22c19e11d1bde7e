"""Space-robot environment kernels: actuators, observation, requirements, collisions, reward.

Thesis sec. 3.2.4 ("Python implementation") and sec. 5.2.1 "Space Robot". All kernels are
module-level and dtype-generic (``Any``: float32 or float64 states), so they compile once for
every joint count; they read the body poses that the generated articulation module's
``kinematics_kernel`` writes (:mod:`warp_spacebot.kernels.articulation`), so they never need
the joint count at compile time.

One env step is four launches over ``N`` envs: :func:`actuate` (commands -> generalized
forces), the RK4 step of the dynamics core (one launch for all robots), the articulation's
``kinematics_kernel`` (body and end-effector poses) and :func:`env_post_step` (requirement,
collision, reward, observation, state write-back).

**Actuator models** (:func:`actuate`, documented limits from
:class:`warp_spacebot.design.ActuatorLimits`). Normalised commands ``a`` in [-1, 1] (clipped):

* thrusters fixed in the base: a force ``F_max * a[0:3]`` along the base axes, applied at the
  base COM, rotated into the world frame (the dynamics' base force is in world);
* reaction wheels fixed in the base: a torque ``T_max * a[3:6]`` about the base axes (the
  dynamics' base torque is in the base frame; wheel momentum storage is not modelled, the
  wheel torque acts on the base as in the thesis's ``tau`` of eq. 3.6);
* joint motors: ``tau_max * a[6:]`` [N m].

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
  iSSI) within ``tolerance`` [m] of the target point;
* ``REQ_CONNECT``: the moving interface's centre within ``axial_tolerance`` (3 mm) of the
  target interface's centre, its outward axis within ``angle_tolerance`` (15 deg) of the
  opposite of the target's axis (the roll about the axis is free: the iSSI captures at any
  multiple of 90 deg and we do not model the roll), and its speed below ``speed_tolerance``;
* ``REQ_DISCONNECT``: the payload's connecting iSSI farther than ``tolerance`` from its port.
* Grasp (phase 0 of a grasp sub-mission): the end-effector iSSI connects to the payload's
  grasp iSSI by the ``REQ_CONNECT`` test; the kernel then raises ``attach_request`` and the
  env attaches the payload (the design vector's payload entries, so the dynamics include it),
  after which the sub-mission's own requirement (phase 1) must be met.
"""

from typing import Any

import warp as wp

from warp_spacebot.kernels.spatial import quat_to_euler_zyx

# ----------------------------------------------------------------------------- codes
REQ_MOVE_WITHIN = wp.constant(0)
REQ_CONNECT = wp.constant(1)
REQ_DISCONNECT = wp.constant(2)
MOVING_EE = wp.constant(0)
MOVING_PAYLOAD_IFACE = wp.constant(1)
OBSTACLE_BOX = wp.constant(0)
OBSTACLE_HEX = wp.constant(1)

# ----------------------------------------------------------------------------- float params
#: Layout of the per-task float parameter array ``fp`` (env dtype), see SpaceRobotEnv.
P_TARGET = wp.constant(0)  # target point of the main requirement, world [m]
P_TARGET_N = wp.constant(3)  # target interface outward axis, world
P_GRASP = wp.constant(6)  # payload grasp iSSI centre (stowed), world [m]
P_GRASP_N = wp.constant(9)  # its outward axis
P_PORT = wp.constant(12)  # port the payload is held on (disconnect), world [m]
P_PORT_N = wp.constant(15)
P_CONN_E = wp.constant(18)  # payload connecting iSSI centre in the payload (= ee) frame [m]
P_CONN_N_E = wp.constant(21)  # its outward axis in the payload frame
P_BOX_C = wp.constant(24)  # payload collision box centre in the payload frame [m]
P_BOX_H = wp.constant(27)  # its half extents [m]
P_STOW_P = wp.constant(30)  # payload frame origin while stowed, world [m]
P_STOW_Q = wp.constant(33)  # payload frame orientation while stowed, quaternion xyzw
P_TOL = wp.constant(37)  # move-within / disconnect distance [m]
P_AXIAL = wp.constant(38)  # connect: axial tolerance [m]
P_COS_ANGLE = wp.constant(39)  # connect: cos(angle tolerance)
P_SPEED = wp.constant(40)  # connect: speed tolerance [m/s]
P_LINK_R = wp.constant(41)  # link capsule radius [m]
P_MASS = wp.constant(42)  # payload mass for the observation [kg]
P_SIZE = wp.constant(43)  # payload size for the observation (3) [m]
P_JOINT_LIMIT = wp.constant(46)  # joint position limit [rad]
P_JOINT_RATE = wp.constant(47)  # joint rate limit [rad/s]
P_DISC_TARGET = wp.constant(48)  # disconnect shaping target of the connecting iSSI (3) [m]
P_REACH = wp.constant(51)  # radius about the base centre that bounds robot and payload [m]
NUM_FLOAT_PARAMS = 52

# ----------------------------------------------------------------------------- int params
I_REQUIREMENT = wp.constant(0)
I_GRASP_PHASE = wp.constant(1)  # 1: the sub-mission starts with a grasp (phase 0)
I_MOVING = wp.constant(2)  # moving element of the main requirement
I_HAS_PAYLOAD = wp.constant(3)
I_RESERVED = wp.constant(4)  # (unused)
I_TERM_COLLISION = wp.constant(5)
I_TERM_LIMIT = wp.constant(6)
I_MAX_STEPS = wp.constant(7)
NUM_INT_PARAMS = 8

#: Reward term order (columns of ``terms`` and of the ``scales`` array).
REWARD_TERMS = ("distance", "completion", "actuator_limit", "collision", "time_limit",
                "final_base_velocity")
NUM_TERMS = 6
#: Speed [m/s or rad/s] above which a step counts as diverged (handled like a non-finite one).
DIVERGED = wp.constant(1.0e4)


@wp.func
def pvec3(fp: wp.array(dtype=Any), i: int):
    """Three consecutive entries of a parameter array as a vector."""
    return wp.vector(fp[i], fp[i + 1], fp[i + 2])


# ----------------------------------------------------------------------------- actuators
@wp.kernel
def actuate(
    state: wp.array2d(dtype=Any),
    action: wp.array2d(dtype=Any),
    limits: wp.array(dtype=Any),
    nv: int,
    # outputs
    tau: wp.array2d(dtype=Any),
):
    """Normalised commands -> generalized forces (module docstring), one thread per env.

    Shapes: state (N, nq + nv) ``[q, u]`` (only the base quaternion q[3:7] is read); action
    (N, nv) in [-1, 1] (clipped here); limits (3,) ``[F_max [N], T_max [N m], tau_max [N m]]``;
    tau (N, nv): base force in world [N], base torque in the base frame [N m], joint torques.
    """
    i = wp.tid()
    one = limits[0] / limits[0]
    quat = wp.normalize(wp.quaternion(state[i, 3], state[i, 4], state[i, 5], state[i, 6]))
    thrust = wp.vector(wp.clamp(action[i, 0], -one, one), wp.clamp(action[i, 1], -one, one),
                       wp.clamp(action[i, 2], -one, one)) * limits[0]
    f = wp.quat_rotate(quat, thrust)
    tau[i, 0] = f[0]
    tau[i, 1] = f[1]
    tau[i, 2] = f[2]
    for k in range(3, 6):
        tau[i, k] = wp.clamp(action[i, k], -one, one) * limits[1]
    for k in range(6, nv):
        tau[i, k] = wp.clamp(action[i, k], -one, one) * limits[2]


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
def scene_sdf(p: Any, near: int, obs_kind: wp.array(dtype=int),
              obs_pos: wp.array(dtype=Any), obs_rot: wp.array(dtype=Any),
              obs_half: wp.array(dtype=Any)):
    """Smallest signed distance [m] of a world point to the static obstacles whose bit is
    set in ``near`` (at most 31 obstacles; see :func:`near_obstacles`)."""
    x = p[0]
    d = type(x)(1.0e6)
    for k in range(obs_kind.shape[0]):
        if (near >> k) & 1 == 1:
            d = wp.min(d, obstacle_sdf(p, obs_kind[k], obs_pos[k], obs_rot[k], obs_half[k]))
    return d


@wp.func
def near_obstacles(c: Any, radius: Any, obs_pos: wp.array(dtype=Any),
                   obs_bound: wp.array(dtype=Any)):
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
def box_hits_scene(c: Any, rot: Any, half: Any, near: int,
                   obs_kind: wp.array(dtype=int), obs_pos: wp.array(dtype=Any),
                   obs_rot: wp.array(dtype=Any), obs_half: wp.array(dtype=Any)):
    """1 if any of the box's 27 sample points lies inside an obstacle, else 0."""
    zero = half[0] - half[0]
    for a in range(-1, 2):
        for b in range(-1, 2):
            for e in range(-1, 2):
                p = box_point(c, rot, half, a, b, e)
                if scene_sdf(p, near, obs_kind, obs_pos, obs_rot, obs_half) < zero:
                    return 1
    return 0


@wp.func
def box_hits_box(c: Any, rot: Any, half: Any, oc: Any, orot: Any, ohalf: Any):
    """1 if a sample point of box (c, rot, half) lies inside box (oc, orot, ohalf), else 0."""
    zero = half[0] - half[0]
    for a in range(-1, 2):
        for b in range(-1, 2):
            for e in range(-1, 2):
                if obstacle_sdf(box_point(c, rot, half, a, b, e), OBSTACLE_BOX, oc, orot,
                                ohalf) < zero:
                    return 1
    return 0


@wp.func
def capsule_hits(p0: Any, p1: Any, radius: Any, near: int,
                 obs_kind: wp.array(dtype=int), obs_pos: wp.array(dtype=Any),
                 obs_rot: wp.array(dtype=Any), obs_half: wp.array(dtype=Any),
                 has_box: int, bc: Any, brot: Any, bhalf: Any):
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
    """+1 (times the scale, 1000) on completing the requirement; the episode ends."""
    return float(completed)


@wp.func
def actuator_limit_penalty(exceeded: int):
    """-1 (times 30) when an arm actuator is driven past its limits (env docstring)."""
    return -float(exceeded)


@wp.func
def collision_penalty(collided: int):
    """-1 (times 30) on any collision of the robot or its payload."""
    return -float(collided)


@wp.func
def time_limit_penalty(timed_out: int):
    """-1 (times 30) when the episode reaches the time limit (200 steps)."""
    return -float(timed_out)


@wp.func
def final_base_velocity_penalty(final: int, base_speed: Any):
    """At the final step of an episode: minus the base's linear speed [m/s]."""
    return -float(final) * float(base_speed)


# ----------------------------------------------------------------------------- helpers
@wp.func
def moving_element(moving: int, ee_p: Any, ee_rot: Any, ee_w: Any, ee_v: Any,
                   fp: wp.array(dtype=Any)):
    """Position, outward axis and velocity (world) of the requirement's moving element."""
    if moving == MOVING_PAYLOAD_IFACE:
        r = ee_rot @ pvec3(fp, P_CONN_E)
        return ee_p + r, ee_rot @ pvec3(fp, P_CONN_N_E), ee_v + wp.cross(ee_w, r)
    return ee_p, wp.transpose(ee_rot)[0], ee_v


@wp.func
def current_target(grasp_phase: int, phase: int, ee_p: Any, ee_rot: Any, ee_w: Any, ee_v: Any,
                   fp: wp.array(dtype=Any), ip: wp.array(dtype=int)):
    """The element that must move and where to: (position, axis, velocity, target, target
    axis, mode) with mode -1 for the grasp connection (phase 0), else the requirement code."""
    if grasp_phase == 1 and phase == 0:
        return (ee_p, wp.transpose(ee_rot)[0], ee_v, pvec3(fp, P_GRASP), pvec3(fp, P_GRASP_N),
                -1)
    mp, mn, mv = moving_element(ip[I_MOVING], ee_p, ee_rot, ee_w, ee_v, fp)
    req = ip[I_REQUIREMENT]
    if req == REQ_DISCONNECT:
        return mp, mn, mv, pvec3(fp, P_DISC_TARGET), pvec3(fp, P_PORT_N), req
    return mp, mn, mv, pvec3(fp, P_TARGET), pvec3(fp, P_TARGET_N), req


@wp.func
def write_target(i: int, mp: Any, target: Any, target_n: Any, tobs: wp.array2d(dtype=float)):
    """Optional ``"target"`` group (6): target minus moving element [m] (3), target axis (3)."""
    d = target - mp
    for k in range(3):
        tobs[i, k] = float(d[k])
        tobs[i, 3 + k] = float(target_n[k])


@wp.func
def connected(p: Any, n: Any, v: Any, target: Any, target_n: Any, fp: wp.array(dtype=Any)):
    """Table A.1 connection test of an interface (p, n, v) against a fixed target (1/0)."""
    ok = int(0)
    if wp.length(p - target) <= fp[P_AXIAL]:
        if -wp.dot(n, target_n) >= fp[P_COS_ANGLE]:
            if wp.length(v) <= fp[P_SPEED]:
                ok = 1
    return ok


@wp.func
def write_observation(i: int, q: wp.array2d(dtype=Any), u: wp.array2d(dtype=Any),
                      nm: int, has_payload: int, pay_c: Any, pay_q: Any,
                      fp: wp.array(dtype=Any), obs: wp.array2d(dtype=float)):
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
            obs[i, b + 6 + k] = float(fp[P_SIZE + k])
        obs[i, b + 9] = float(fp[P_MASS])
    else:
        for k in range(10):
            obs[i, b + k] = 0.0


@wp.func
def payload_frame(attached: int, ee_p: Any, ee_q: Any, fp: wp.array(dtype=Any)):
    """Payload frame (origin, quaternion): the end-effector frame when attached, else stowed."""
    if attached == 1:
        return ee_p, ee_q
    return pvec3(fp, P_STOW_P), wp.quaternion(fp[P_STOW_Q], fp[P_STOW_Q + 1], fp[P_STOW_Q + 2],
                                              fp[P_STOW_Q + 3])


# ----------------------------------------------------------------------------- kernels
@wp.kernel
def observe(
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    ee_pose: wp.array(dtype=Any),
    ee_vel: wp.array(dtype=Any),
    attached: wp.array(dtype=int),
    phase: wp.array(dtype=int),
    fp: wp.array(dtype=Any),
    ip: wp.array(dtype=int),
    nm: int,
    # outputs
    obs: wp.array2d(dtype=float),
    tobs: wp.array2d(dtype=float),
):
    """Observation (and target group) of the current state (after a reset or ``set_state``)."""
    i = wp.tid()
    ee_p = wp.transform_get_translation(ee_pose[i])
    ee_q = wp.transform_get_rotation(ee_pose[i])
    pp, pq = payload_frame(attached[i], ee_p, ee_q, fp)
    pc = pp + wp.quat_rotate(pq, pvec3(fp, P_BOX_C))
    write_observation(i, q, u, nm, ip[I_HAS_PAYLOAD], pc, pq, fp, obs)
    ee_w = wp.vector(ee_vel[i][0], ee_vel[i][1], ee_vel[i][2])
    ee_v = wp.vector(ee_vel[i][3], ee_vel[i][4], ee_vel[i][5])
    mp, mn, mv, target, target_n, mode = current_target(
        ip[I_GRASP_PHASE], phase[i], ee_p, wp.quat_to_matrix(ee_q), ee_w, ee_v, fp, ip)
    write_target(i, mp, target, target_n, tobs)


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
    fp: wp.array(dtype=Any),
    ip: wp.array(dtype=int),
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
    obs: wp.array2d(dtype=float),
    reward: wp.array(dtype=float),
    terminated: wp.array(dtype=wp.bool),
    truncated: wp.array(dtype=wp.bool),
    terms: wp.array2d(dtype=float),
    events: wp.array2d(dtype=int),
    tobs: wp.array2d(dtype=float),
):
    """Everything after the dynamics for one env: write back the state, check the
    requirement, collisions and actuator limits, fuse the reward terms (sec. 3.2.4) and write
    the observation.

    ``design`` (N, 8 + Nm) gives the base box (dx, dy, dz).
    ``events`` (N, 5) int: success, collision, actuator limit, time limit, non-finite (a
    non-finite result or a speed above ``DIVERGED``; the env's state is then kept).
    ``attach_request`` is 1 where the grasp connected this step (the env attaches the payload
    after the launch). ``steps`` is the episode step count before this step.
    """
    i = wp.tid()
    nq = 7 + nm
    nv = 6 + nm
    zero = fp[0] - fp[0]
    nonfinite = int(0)
    if flags[i] != 0:
        nonfinite = 1
    # a speed beyond DIVERGED (m/s or rad/s) is a blown-up integration, treated as non-finite
    for k in range(nv):
        if wp.abs(u_new[i, k]) > zero + type(zero)(DIVERGED):
            nonfinite = 1
    if nonfinite == 0:  # else the previous state stays (the other envs are untouched)
        for k in range(nq):
            q[i, k] = q_new[i, k]
        for k in range(nv):
            u[i, k] = u_new[i, k]

    ee_p = wp.transform_get_translation(ee_pose[i])
    ee_q = wp.transform_get_rotation(ee_pose[i])
    ee_rot = wp.quat_to_matrix(ee_q)
    ee_w = wp.vector(ee_vel[i][0], ee_vel[i][1], ee_vel[i][2])
    ee_v = wp.vector(ee_vel[i][3], ee_vel[i][4], ee_vel[i][5])

    # --- requirement
    success = int(0)
    attach_request[i] = 0
    mp, mn, mv, target, target_n, mode = current_target(ip[I_GRASP_PHASE], phase[i], ee_p,
                                                        ee_rot, ee_w, ee_v, fp, ip)
    distance = wp.length(mp - target)
    if nonfinite == 0:
        if mode == -1:
            if connected(mp, mn, mv, target, target_n, fp) == 1:
                attach_request[i] = 1
                phase[i] = 1
                attached[i] = 1
        elif mode == REQ_DISCONNECT:
            if wp.length(mp - pvec3(fp, P_PORT)) > fp[P_TOL]:
                success = 1
        elif mode == REQ_CONNECT:
            success = connected(mp, mn, mv, target, target_n, fp)
        elif distance < fp[P_TOL]:
            success = 1

    # --- actuator limits: arm joints past their position limit or rate limit
    exceeded = int(0)
    for j in range(nm):
        if wp.abs(q_new[i, 7 + j]) > fp[P_JOINT_LIMIT]:
            exceeded = 1
        if wp.abs(u_new[i, 6 + j]) > fp[P_JOINT_RATE]:
            exceeded = 1

    # --- collisions
    reach = fp[P_REACH]
    n_obs = near_obstacles(wp.transform_get_translation(body_pose[i, 0]), reach, obs_pos,
                           obs_bound)
    has_payload = ip[I_HAS_PAYLOAD]
    base_p = wp.transform_get_translation(body_pose[i, 0])
    base_rot = wp.quat_to_matrix(wp.transform_get_rotation(body_pose[i, 0]))
    half = zero + type(zero)(0.5)
    collided = int(0)
    pp, pq = payload_frame(attached[i], ee_p, ee_q, fp)
    prot = wp.quat_to_matrix(pq)
    pc = pp + prot @ pvec3(fp, P_BOX_C)
    phalf = pvec3(fp, P_BOX_H)
    stowed_obstacle = 0
    if has_payload == 1 and attached[i] == 0:
        stowed_obstacle = 1
    base_half = wp.vector(design[i, 0] * half, design[i, 1] * half, design[i, 2] * half)
    if box_hits_scene(base_p, base_rot, base_half, n_obs, obs_kind, obs_pos, obs_rot,
                      obs_half) == 1:
        collided = 1
    if stowed_obstacle == 1:
        if box_hits_box(base_p, base_rot, base_half, pc, prot, phalf) == 1:
            collided = 1
    if collided == 0:
        radius = fp[P_LINK_R]
        for j in range(1, nm + 1):
            a = wp.transform_get_translation(body_pose[i, j])
            b = ee_p
            if j < nm:
                b = wp.transform_get_translation(body_pose[i, j + 1])
            if capsule_hits(a, b, radius, n_obs, obs_kind, obs_pos, obs_rot, obs_half,
                            stowed_obstacle, pc, prot, phalf) == 1:
                collided = 1
    if collided == 0 and has_payload == 1 and attached[i] == 1:
        if box_hits_scene(pc, prot, phalf, n_obs, obs_kind, obs_pos, obs_rot, obs_half) == 1:
            collided = 1

    # --- episode end and reward
    timed_out = 0
    if steps[i] + wp.int64(1) >= wp.int64(ip[I_MAX_STEPS]):
        timed_out = 1
    term = success
    if ip[I_TERM_COLLISION] == 1 and collided == 1:
        term = 1
    if ip[I_TERM_LIMIT] == 1 and exceeded == 1:
        term = 1
    if nonfinite == 1:
        term = 1
    time_pen = 0
    if timed_out == 1 and term == 0:
        time_pen = 1
    final = 0
    if term == 1 or timed_out == 1:
        final = 1
    base_speed = wp.length(wp.vector(u_new[i, 0], u_new[i, 1], u_new[i, 2]))
    t0 = scales[0] * distance_reward(float(distance))
    t1 = scales[1] * completion_reward(success)
    t2 = scales[2] * actuator_limit_penalty(exceeded)
    t3 = scales[3] * collision_penalty(collided)
    t4 = scales[4] * time_limit_penalty(time_pen)
    t5 = scales[5] * final_base_velocity_penalty(final, base_speed)
    if nonfinite == 1:  # the state was kept; no meaningful reward
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        t3 = 0.0
        t4 = 0.0
        t5 = 0.0
    terms[i, 0] = t0
    terms[i, 1] = t1
    terms[i, 2] = t2
    terms[i, 3] = t3
    terms[i, 4] = t4
    terms[i, 5] = t5
    reward[i] = t0 + t1 + t2 + t3 + t4 + t5
    terminated[i] = term == 1
    truncated[i] = timed_out == 1 and term == 0
    events[i, 0] = success
    events[i, 1] = collided
    events[i, 2] = exceeded
    events[i, 3] = time_pen
    events[i, 4] = nonfinite
    write_observation(i, q, u, nm, has_payload, pc, pq, fp, obs)
    if phase[i] == 1 and mode == -1:  # just latched: the target moves on to phase 1
        mp, mn, mv, target, target_n, mode = current_target(ip[I_GRASP_PHASE], phase[i], ee_p,
                                                            ee_rot, ee_w, ee_v, fp, ip)
    write_target(i, mp, target, target_n, tobs)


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
        v6 = wp.array(dtype=wp.types.vector(6, S))
        v3 = wp.array(dtype=wp.types.vector(3, S))
        m33 = wp.array(dtype=wp.types.matrix((3, 3), S))
        wp.overload(actuate, {"state": a2, "action": a2, "limits": a1, "tau": a2})
        wp.overload(split_state, {"state": a2, "q": a2, "u": a2})
        wp.overload(join_state, {"q": a2, "u": a2, "state": a2})
        wp.overload(observe, {"q": a2, "u": a2, "ee_pose": tf, "ee_vel": v6, "fp": a1})
        wp.overload(env_post_step, {
            "q_new": a2, "u_new": a2, "body_pose": wp.array2d(dtype=wp.types.transformation(S)),
            "ee_pose": tf, "ee_vel": v6, "design": a2, "fp": a1, "obs_pos": v3, "obs_rot": m33,
            "obs_half": v3, "obs_bound": a1, "q": a2, "u": a2})


_declare_overloads()
