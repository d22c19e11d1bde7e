"""Space-robot requirements, joint limits and episode end (``@wp.func`` blocks).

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
"""

from typing import Any

import warp as wp

from warp_spacebot.kernels.space_robot.params import (
    DIVERGED,
    MOVING_PAYLOAD_IFACE,
    REQ_CONNECT,
    REQ_DISCONNECT,
    REQ_MOVE_WITHIN,
)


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
def axis_error(mn: Any, target_n: Any):
    """Angle [rad] between the moving axis and the opposite of the target's axis (the
    argument kept off +-1, where acos's adjoint is infinite)."""
    c = -wp.dot(mn, target_n)
    lim = c - c + type(c)(1.0 - 1.0e-12)
    return float(wp.acos(wp.clamp(c, -lim, lim)))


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
def joints_exceeded(
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    i: int,
    nm: int,
    act: Any,
    margin: Any,
    rate_event: int,
):
    """1 if an arm joint is past ``(1 + margin)`` times its position limit (its hard stop),
    or, with ``rate_event``, its rate limit (the thesis's "exceeding the actuator limits");
    the limits are those of ``act`` (:data:`~.params.ActuatorParams`)."""
    one = margin - margin + type(margin)(1.0)
    for j in range(nm):
        if wp.abs(q[i, 7 + j]) > act.joint_limit[j] * (one + margin):
            return 1
        if rate_event == 1 and wp.abs(u[i, 6 + j]) > act.joint_rate[j] * (one + margin):
            return 1
    return 0


@wp.func
def write_back_state(
    i: int,
    q_new: wp.array2d(dtype=Any),
    u_new: wp.array2d(dtype=Any),
    flags: wp.array(dtype=wp.int32),
    nm: int,
    # outputs
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
):
    """Copy env ``i``'s new state ``(q_new, u_new)`` into ``(q, u)`` unless the step was
    non-finite: its ``flags`` entry set (a NaN / inf action or RK4 result) or a speed beyond
    ``DIVERGED`` [m/s or rad/s] (a blown-up integration); then the previous state stays.
    Returns 1 for a non-finite step, else 0."""
    nonfinite = int(0)
    if flags[i] != 0:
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
    ee_q: Any,
    ee_w: Any,
    ee_v: Any,
    pp: Any,
    pq: Any,
):
    """The requirement of the current target (:func:`current_target`) after a step.

    Returns ``(success, latched, d, phi, s)``: ``success`` 1 where the sub-mission's
    requirement holds, ``latched`` 1 where the grasp's connection holds (phase 0: the
    target moves on), both 0 after a non-finite step; the progress state of the reward,
    ``d = |target - moving|`` [m], the axis error ``phi`` [rad] and the near-target speed
    ``s = |v| exp(-d / d_v)`` [m/s] (``phi = s = 0`` where the axis does not matter);
    ``(ee_p, ee_q)`` the end-effector frame and ``(pp, pq)`` the payload frame (origin,
    quaternion).
    """
    ee_rot = wp.quat_to_matrix(ee_q)
    prot = wp.quat_to_matrix(pq)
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
