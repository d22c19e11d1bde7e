"""Space-robot observations (``@wp.func`` blocks).

**Observations** (``TaskParams.observation``): ``OBS_THESIS``, the thesis's 2N + 10 layout
(:func:`write_observation`), or ``OBS_RELATIVE`` (:func:`write_relative_observation`), the
default: everything relative to the target and in the base frame, attitude and joint angles
as continuous features (no Euler angles, no angle wrap).
"""

from typing import Any

import warp as wp

from warp_spacebot.kernels.space_robot.geometry import payload_frame
from warp_spacebot.kernels.space_robot.params import OBS_RELATIVE
from warp_spacebot.kernels.space_robot.requirements import axis_error, axis_matters, current_target
from warp_spacebot.kernels.spatial import quat_to_euler_zyx


@wp.func
def safe_length(v: Any):
    """``|v|`` with a finite adjoint at ``v = 0`` (Warp's is 0/0 there, and an observation
    kernel's adjoint runs through every output, also those not differentiated)."""
    x = v[0]
    return wp.sqrt(wp.dot(v, v) + type(x)(1.0e-24))


@wp.func
def write_target(i: int, mp: Any, target: Any, target_n: Any, tobs: wp.array2d(dtype=float)):
    """Optional ``"target"`` group (6): target minus moving element [m] (3), target axis (3)."""
    d = target - mp
    for k in range(3):
        tobs[i, k] = float(d[k])
        tobs[i, 3 + k] = float(target_n[k])


@wp.func
def write_observation(
    i: int,
    q: wp.array2d(dtype=Any),
    u: wp.array2d(dtype=Any),
    nm: int,
    pay_c: Any,
    pay_q: Any,
    task: Any,
    obs: wp.array2d(dtype=float),
):
    """Thesis observation (2N + 10, N = 6 + Nm), see SpaceRobotEnv for the order; the
    payload block (its COM ``pay_c``, attitude ``pay_q``, size and mass) is zero where the
    task has no payload."""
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
    if task.has_payload == 1:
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
        write_observation(i, q, u, nm, pc, pq, task, obs)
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
