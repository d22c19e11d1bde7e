"""Space-robot kernels: the thin ``@wp.kernel``s that compose the ``@wp.func`` blocks.

The env step's order of launches and the blocks are described in the package docstring
(:mod:`warp_spacebot.kernels.space_robot`). All kernels of the space robot are in this one
module on purpose: Warp builds one module per Python module, so with every overload declared
at import (:func:`_declare_overloads`) the env's kernels compile in one build.
"""

from typing import Any

import warp as wp

from warp_spacebot.kernels.design import box_inertia, payload_columns
from warp_spacebot.kernels.space_robot.actuators import (
    rate_envelope,
    servo_joint_accel,
    servo_joint_torque,
    servo_torque_scale,
)
from warp_spacebot.kernels.space_robot.geometry import latch_pose, payload_frame, robot_collides
from warp_spacebot.kernels.space_robot.observations import observe_env
from warp_spacebot.kernels.space_robot.params import (
    ACTION_TORQUE,
    REWARD_PROGRESS,
    SERVO_JOINTS,
    ActuatorParams,
    Obstacles,
    TaskParams,
)
from warp_spacebot.kernels.space_robot.requirements import (
    check_requirement,
    episode_end,
    honest_success,
    joints_exceeded,
    write_back_state,
)
from warp_spacebot.kernels.space_robot.rewards import (
    effort_cost,
    progress_terms,
    thesis_terms,
    write_reward,
)
from warp_spacebot.kernels.spatial import inertia_about_point, rotated_inertia


@wp.kernel
def servo_accelerations(
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    action: wp.array2d(dtype=Any),
    arm_inertia: wp.array3d(dtype=Any),
    act: Any,
    # outputs
    accel: wp.array2d(dtype=Any),
):
    """Target modes' first launch, one thread per env and joint (dim (N, Nm)): the joint
    accelerations the computed-torque servo requests (:func:`servo_joint_accel`), which
    :func:`actuate` turns into torques.

    Shapes: q (N, nq), u (N, nv), action (N, nv) in [-1, 1] (clipped), arm_inertia
    (N, Nm, Nm) [kg m^2] (its diagonal sets the braking acceleration); ``act`` the
    :data:`ActuatorParams` (mode ``ACTION_POSITION`` or ``ACTION_VELOCITY``). Output: accel
    (N, Nm) [rad/s^2]."""
    i, j = wp.tid()
    th, w, a = q[i, 7 + j], u[i, 6 + j], action[i, 6 + j]
    accel[i, j] = servo_joint_accel(th, w, a, arm_inertia[i, j, j], j, act)


@wp.kernel
def actuate(
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    action: wp.array2d(dtype=Any),
    arm_inertia: wp.array3d(dtype=Any),
    free_inertia: wp.array2d(dtype=Any),
    accel: wp.array2d(dtype=Any),
    act: Any,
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
    here; not read in torque mode); ``act`` the :data:`ActuatorParams` (limits, servo
    constants, mode). Output: tau (N, nv) base force in world [N], base torque in the base
    frame [N m], joint torques [N m].

    Target modes run a computed-torque servo: the requested joint accelerations (clipped to
    the rate envelope, reached in ``t_s``) times ``arm_inertia``, so the joints respond
    decoupled at ``w_n`` whatever the arm's pose and payload; where a torque would pass its
    limit, all of them are scaled by the same factor (the direction, hence the decoupling,
    is kept). Torque mode clips each joint's torque to the envelope with ``free_inertia``
    (never overshooting it).
    """
    i = wp.tid()
    base_limits = act.base_limits
    joint_torque = act.joint_torque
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
    if act.mode == ACTION_TORQUE:
        t_s, brake = act.servo_params[2], act.servo_params[3]
        for j in range(nm):
            th = q[i, 7 + j]
            w = u[i, 6 + j]
            a = wp.clamp(action[i, 6 + j], -one, one)
            lo, hi = rate_envelope(
                th,
                act.joint_rate[j],
                act.joint_limit[j],
                brake * joint_torque[j] / arm_inertia[i, j, j],
            )
            t = a * joint_torque[j]
            if act.servo == 1:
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
        scale = servo_torque_scale(i, nm, arm_inertia, act, accel)
        for j in range(SERVO_JOINTS):
            if j < nm:
                tau[i, 6 + j] = scale * servo_joint_torque(i, j, nm, arm_inertia, accel)


@wp.func
def block33(D: wp.array3d(dtype=Any), i: int, r: int, c: int):
    """The 3 x 3 block of ``D[i]`` with its top-left entry at row ``r``, column ``c``."""
    return wp.matrix(
        D[i, r, c], D[i, r, c + 1], D[i, r, c + 2],
        D[i, r + 1, c], D[i, r + 1, c + 1], D[i, r + 1, c + 2],
        D[i, r + 2, c], D[i, r + 2, c + 1], D[i, r + 2, c + 2],
        shape=(3, 3),
    )  # fmt: skip


@wp.func
def column3(D: wp.array3d(dtype=Any), i: int, r: int, c: int):
    """``D[i, r:r+3, c]`` as a 3-vector."""
    return wp.vector(D[i, r, c], D[i, r + 1, c], D[i, r + 2, c])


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
    B = block33(D, i, 0, 3)
    C = block33(D, i, 3, 3)
    S = C - wp.transpose(B) @ B / m
    tj = column3(D, i, 0, 6 + j)
    rj = column3(D, i, 3, 6 + j)
    tk = column3(D, i, 0, 6 + k)
    rk = column3(D, i, 3, 6 + k)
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
    m_p, size = payload_columns(design, e, nm)
    rp = payload_p[e]
    rq = payload_q[e]
    zero = m_p - m_p
    one = zero + type(m_p)(1.0)
    if m_p <= zero:
        return
    if rp[0] == zero and rp[1] == zero and rp[2] == zero:
        if rq[0] == zero and rq[1] == zero and rq[2] == zero and rq[3] == one:
            return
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
    obstacles: Any,
    nm: int,
    # outputs
    hit: wp.array(dtype=int),
):
    """1 per env whose pose (the kinematics' ``body_pose`` / ``ee_pose``) collides with the
    :data:`Obstacles`: the start-state check of the reset (:func:`robot_collides`)."""
    i = wp.tid()
    dims = wp.vector(design[i, 0], design[i, 1], design[i, 2])
    ee_p = wp.transform_get_translation(ee_pose[i])
    ee_q = wp.transform_get_rotation(ee_pose[i])
    att = attached[i]
    hit[i] = robot_collides(
        body_pose, i, nm, ee_p, ee_q, att, payload_p[i], payload_q[i], dims, task, obstacles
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
    act: Any,
    scales: wp.array(dtype=float),
    obstacles: Any,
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

    ``task`` is the env's :data:`TaskParams`, ``act`` its :data:`ActuatorParams` (the joint
    limits), ``obstacles`` its :data:`Obstacles`; ``design`` (N, 8 + Nm) gives the base box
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
    nonfinite = write_back_state(i, q_new, u_new, flags, nm, q, u)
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
        task, ph, nonfinite, ee_p, ee_q, ee_w, ee_v, pp, pq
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
    exceeded = joints_exceeded(q_new, u_new, i, nm, act, task.limit_margin, task.rate_event)
    dims = wp.vector(design[i, 0], design[i, 1], design[i, 2])
    collided = robot_collides(
        body_pose, i, nm, ee_p, ee_q, att, rel_p, rel_q, dims, task, obstacles
    )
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


def _declare_overloads() -> None:
    """Declare the float32 and float64 overloads of every generic kernel up front.

    Warp rebuilds a module each time a new overload of one of its generic kernels is first
    launched (a new module hash), so an env that launched ``observe``, then ``actuate``,
    then ``env_post_step`` compiled this module three times on a cold cache. With all
    overloads declared at import the module is built once (both dtypes) and cached.
    """
    for S in (wp.float32, wp.float64):
        a2, a3 = wp.array2d(dtype=S), wp.array3d(dtype=S)
        tf = wp.array(dtype=wp.types.transformation(S))
        v3, v3_2d = wp.array(dtype=wp.types.vector(3, S)), wp.array2d(dtype=wp.types.vector(3, S))
        state = {"q": a2, "u": a2}
        payload = {"payload_p": v3, "payload_q": wp.array(dtype=wp.types.quaternion(S))}
        ee = {"ee_pose": tf, "ee_vel": wp.array(dtype=wp.types.vector(6, S))}
        bodies = {"body_pose": wp.array2d(dtype=wp.types.transformation(S)), "ee_pose": tf}
        env = {"design": a2, "task": TaskParams[S], "obstacles": Obstacles[S]}
        servo = {"action": a2, "arm_inertia": a3, "act": ActuatorParams[S]}
        wp.overload(actuate, {**state, **servo, "free_inertia": a2, "accel": a2, "tau": a2})
        wp.overload(servo_accelerations, {**state, **servo, "accel": a2})
        wp.overload(split_state, {"state": a2, **state})
        wp.overload(
            place_payload,
            {"design": a2, "ee_offset": v3, "mass": a2, "com_in": v3_2d, "inertia_in": v3_2d}
            | {**payload, "com": v3_2d, "inertia": v3_2d},
        )
        wp.overload(arm_inertia, {"D": a3, "arm": a3})
        wp.overload(join_state, {**state, "state": a2})
        wp.overload(observe, {**state, **ee, **payload, "task": TaskParams[S]})
        wp.overload(pose_collisions, {**bodies, **payload, **env})
        wp.overload(
            env_post_step,
            {"q_new": a2, "u_new": a2, **bodies, **ee, **env, "action": a2, "act": servo["act"]}
            | {**state, **payload},
        )


_declare_overloads()
