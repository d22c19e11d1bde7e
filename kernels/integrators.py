"""Classic RK4 on (q, u) for the floating-base robot, one thread per robot.

The kinematic map is ``d/dt (p, quat, theta) = (v, 0.5 quat (x) (w_body, 0), theta_dot)``; the
quaternion is renormalised after the step (never inside the stages, where the dynamics
normalise it for the rotation matrix only). The step kernel writes to fresh output arrays
(never in place) so the tape replays it correctly.

Bad input (a NaN or inf in ``tau`` or the state, or a base quaternion of norm below
:data:`MIN_QUAT_NORM`, which the dynamics would otherwise read as the identity rotation), a
non-finite result (for example a singular ``D``) or a diverged one (a velocity entry beyond
:data:`MAX_SPEED`) leaves that env's state unchanged in the outputs and sets its flag:
:data:`FLAG_BAD_INPUT`, :data:`FLAG_BAD_RESULT` or :data:`FLAG_DIVERGED`. Other envs are never
touched, since each thread owns one env.
"""

from __future__ import annotations

__all__ = [
    "rk4_source",
    "FLAG_OK",
    "FLAG_BAD_INPUT",
    "FLAG_BAD_RESULT",
    "FLAG_DIVERGED",
    "MAX_SPEED",
    "MIN_QUAT_NORM",
]

FLAG_OK = 0
FLAG_BAD_INPUT = 1
FLAG_BAD_RESULT = 2
FLAG_DIVERGED = 3

#: Largest velocity entry [m/s for the base, rad/s for its rotation and the joints] a step may
#: produce; beyond it the integration has blown up (a free-flying robot of the thesis moves at
#: well under 10 m/s). The space-robot env's ``DIVERGED`` is the same bound.
MAX_SPEED = 1.0e4

#: Smallest base-quaternion norm [-] accepted as an orientation (it is renormalised).
MIN_QUAT_NORM = 1.0e-6


def rk4_source(nm: int) -> str:
    """Source of ``state_derivative``, ``rk4_slope``, ``rk4_increment``, ``rk4_step_kernel``
    for ``nm`` joints.

    Appended to :func:`warp_spacebot.kernels.articulation.generated_source`, whose names
    (``S``, ``vecq``, ``vecv``, ``forward_dynamics``, ``load_q``, ``load_v``) it uses.
    """
    nq, nv = 7 + nm, 6 + nm
    joints = ", ".join(f"u[{6 + j}]" for j in range(nm))
    rest = ", ".join(f"qs[{7 + j}]" for j in range(nm))
    store_q = "\n".join(f"    q_out[tid, {k}] = qn[{k}]" for k in range(nq))
    store_u = "\n".join(f"    u_out[tid, {k}] = un[{k}]" for k in range(nv))
    keep = "\n".join(
        [f"        q_out[tid, {k}] = q0[{k}]" for k in range(nq)]
        + [f"        u_out[tid, {k}] = u0[{k}]" for k in range(nv)]
    )

    def reject(flag: int) -> str:
        """Keep the env's state, set its ``flag`` and end the thread (a rejected step)."""
        return f"{keep}\n        flags[tid] = {flag}\n        return"

    speed = "    speed = wp.abs(un[0])\n" + "\n".join(
        f"    speed = wp.max(speed, wp.abs(un[{k}]))" for k in range(1, nv)
    )
    return f'''
@wp.func
def state_derivative(q: vecq, u: vecv) -> vecq:
    """d q / dt: base velocity (world), quaternion rate 0.5 q (x) (w_body, 0), joint rates."""
    dquat = quatS(q[3], q[4], q[5], q[6]) * quatS(u[3], u[4], u[5], S(0.0)) * S(0.5)
    return vecq(u[0], u[1], u[2], dquat[0], dquat[1], dquat[2], dquat[3], {joints})

@wp.func
def rk4_slope(q: vecq, u: vecv, f: vecv, body_mass: wp.array2d(dtype=S),
              body_com: wp.array2d(dtype=vec3), body_inertia: wp.array2d(dtype=vec3),
              joint_offset: wp.array2d(dtype=vec3), tid: int):
    """The state's rates at (q, u) under the force f: ``(dq/dt, du/dt)``."""
    du = forward_dynamics(q, u, f, body_mass, body_com, body_inertia, joint_offset, tid)
    return state_derivative(q, u), du

@wp.func
def rk4_increment(q0: vecq, u0: vecv, f: vecv, body_mass: wp.array2d(dtype=S),
                  body_com: wp.array2d(dtype=vec3), body_inertia: wp.array2d(dtype=vec3),
                  joint_offset: wp.array2d(dtype=vec3), tid: int, dt: S):
    """One classic RK4 step of (q, u) under the force f held over dt: ``(q, u)`` after it,
    the quaternion not yet renormalised (the callers check the raw result first)."""
    h = dt * S(0.5)
    k1q, k1u = rk4_slope(q0, u0, f, body_mass, body_com, body_inertia, joint_offset, tid)
    k2q, k2u = rk4_slope(q0 + k1q * h, u0 + k1u * h, f,
                         body_mass, body_com, body_inertia, joint_offset, tid)
    k3q, k3u = rk4_slope(q0 + k2q * h, u0 + k2u * h, f,
                         body_mass, body_com, body_inertia, joint_offset, tid)
    k4q, k4u = rk4_slope(q0 + k3q * dt, u0 + k3u * dt, f,
                         body_mass, body_com, body_inertia, joint_offset, tid)
    w = dt / S(6.0)
    qs = q0 + (k1q + k2q * S(2.0) + k3q * S(2.0) + k4q) * w
    un = u0 + (k1u + k2u * S(2.0) + k3u * S(2.0) + k4u) * w
    return qs, un

@wp.kernel
def rk4_step_kernel(q: wp.array2d(dtype=S), u: wp.array2d(dtype=S), tau: wp.array2d(dtype=S),
                    body_mass: wp.array2d(dtype=S), body_com: wp.array2d(dtype=vec3),
                    body_inertia: wp.array2d(dtype=vec3), joint_offset: wp.array2d(dtype=vec3),
                    dt: S,
                    # outputs
                    q_out: wp.array2d(dtype=S), u_out: wp.array2d(dtype=S),
                    flags: wp.array(dtype=wp.int32)):
    tid = wp.tid()
    q0 = load_q(q, tid)
    u0 = load_v(u, tid)
    f = load_v(tau, tid)
    quat_sq = q0[3] * q0[3] + q0[4] * q0[4] + q0[5] * q0[5] + q0[6] * q0[6]
    if not (wp.isfinite(f) and wp.isfinite(q0) and wp.isfinite(u0)) or (
            quat_sq < S({MIN_QUAT_NORM * MIN_QUAT_NORM!r})):
{reject(FLAG_BAD_INPUT)}
    qs, un = rk4_increment(q0, u0, f, body_mass, body_com, body_inertia, joint_offset, tid, dt)
    quat = wp.normalize(quatS(qs[3], qs[4], qs[5], qs[6]))
    qn = vecq(qs[0], qs[1], qs[2], quat[0], quat[1], quat[2], quat[3], {rest})
    if not (wp.isfinite(qn) and wp.isfinite(un)):
{reject(FLAG_BAD_RESULT)}
{speed}
    if speed > S({MAX_SPEED!r}):
{reject(FLAG_DIVERGED)}
{store_q}
{store_u}
    flags[tid] = {FLAG_OK}
'''
