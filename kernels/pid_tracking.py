"""Batched PID tracking law of Ta-DAH Design (thesis eq. 4.1), one thread per robot.

``tau = K_P e + K_I int(e) dt + K_D de/dt`` for every env, with per-env gain matrices
``K = M diag(k)``: per-env gain vectors k (N, nv) and a per-env shaping inertia M (N, nv, nv)
(identity: the classic per-coordinate PID). The error ``e`` (N, nv) is taken in the velocity
coordinates of ``docs/CONVENTIONS.md``:

* base position error in the world frame, ``p_d - p`` [m];
* base attitude error as the rotation vector of ``quat^-1 (x) quat_d`` in the base (body)
  frame [rad] (the shortest rotation, ``w >= 0``);
* joint angle errors ``theta_d - theta`` [rad].

``de/dt`` is taken as the velocity error ``u_d - u`` (exact for the positions and joints, and
to first order in the attitude error for the base rates), so no finite difference kicks the
first step. The integral is a forward-Euler sum, ``I_{k+1} = I_k + e_k dt``, written to a fresh
output array (never in place). A base that is not controlled (free-floating mode) has zero gains
in its six coordinates and ``base_actuated = 0`` (zero base wrench). float64 only: Ta-DAH
runs its design loops in float64.
"""

from __future__ import annotations

import warp as wp

__all__ = ["pid_kernel"]


@wp.func
def attitude_error(
    qx: wp.float64,
    qy: wp.float64,
    qz: wp.float64,
    qw: wp.float64,
    dx: wp.float64,
    dy: wp.float64,
    dz: wp.float64,
    dw: wp.float64,
) -> wp.vec3d:
    """Rotation vector (body frame) [rad] of ``q^-1 (x) q_d``, quaternions (x, y, z, w)."""
    qc = wp.normalize(wp.quatd(qx, qy, qz, qw))
    qd = wp.normalize(wp.quatd(dx, dy, dz, dw))
    qe = wp.mul(wp.quat_inverse(qc), qd)
    v = wp.vec3d(qe[0], qe[1], qe[2])
    w = qe[3]
    if w < wp.float64(0.0):
        v = -v
        w = -w
    s = wp.length(v)
    if s < wp.float64(1.0e-12):
        return v * wp.float64(2.0)
    return v * (wp.float64(2.0) * wp.atan2(s, w) / s)


@wp.func
def coordinate_error(
    q: wp.array2d(dtype=wp.float64),
    q_des: wp.array2d(dtype=wp.float64),
    att: wp.vec3d,
    tid: int,
    k: int,
) -> wp.float64:
    """Error of velocity coordinate ``k``: base position (world), attitude (body), joints."""
    if k < 3:
        return q_des[tid, k] - q[tid, k]
    if k < 6:
        return att[k - 3]
    return q_des[tid, k + 1] - q[tid, k + 1]


@wp.kernel
def pid_kernel(
    q: wp.array2d(dtype=wp.float64),
    u: wp.array2d(dtype=wp.float64),
    q_des: wp.array2d(dtype=wp.float64),
    u_des: wp.array2d(dtype=wp.float64),
    integral: wp.array2d(dtype=wp.float64),
    shaping: wp.array3d(dtype=wp.float64),
    kp: wp.array2d(dtype=wp.float64),
    ki: wp.array2d(dtype=wp.float64),
    kd: wp.array2d(dtype=wp.float64),
    base_actuated: wp.array(dtype=wp.int32),
    dt: wp.float64,
    # outputs
    tau: wp.array2d(dtype=wp.float64),
    integral_out: wp.array2d(dtype=wp.float64),
):
    """Eq. 4.1 for env ``tid``: ``tau_i = sum_j M_ij (kp_j e_j + ki_j I_j + kd_j de_j)``.

    ``M`` (``shaping``) is the inertia the gains are expressed in (identity: the classic
    per-coordinate PID). Rows 0..5 (the base wrench) are zero where ``base_actuated == 0``.
    Shapes: q, q_des (N, nq); u, u_des, integral, gains, tau (N, nv); shaping (N, nv, nv).
    """
    tid = wp.tid()
    nv = u.shape[1]
    att = attitude_error(
        q[tid, 3],
        q[tid, 4],
        q[tid, 5],
        q[tid, 6],
        q_des[tid, 3],
        q_des[tid, 4],
        q_des[tid, 5],
        q_des[tid, 6],
    )
    for j in range(nv):
        e = coordinate_error(q, q_des, att, tid, j)
        integral_out[tid, j] = integral[tid, j] + e * dt
    for i in range(nv):
        acc = wp.float64(0.0)
        if i >= 6 or base_actuated[tid] != 0:
            for j in range(nv):
                e = coordinate_error(q, q_des, att, tid, j)
                de = u_des[tid, j] - u[tid, j]
                acc += shaping[tid, i, j] * (
                    kp[tid, j] * e + ki[tid, j] * integral_out[tid, j] + kd[tid, j] * de
                )
        tau[tid, i] = acc
