"""Ta-DAH's whole-trajectory PID run as one generated Warp kernel (thesis eq. 4.1, table 3.3).

One thread flies one robot through its whole quintic trajectory and keeps only running sums
and maxima; :func:`warp_spacebot.tadah.rollout.tracked_runs` launches it (its docstring gives
the closed loop, the modes and why one launch). This module holds the device code: the
source generator (per joint count, like :mod:`warp_spacebot.kernels.articulation`, whose
generated functions and RK4 step, ``rk4_increment``, it calls) and its cached loader.

Per env and step k (0 <= k < n): the reference ``q_d(t_k), u_d(t_k)`` is the quintic of
:func:`warp_spacebot.missions.quintic_trajectory` evaluated in the kernel from the start and
final poses (no (T, N, nq) reference arrays); gains are shaped by ``D(q_d(t_k))`` or not; the
PID force is held over one RK4 step. Outputs per env: :data:`COLUMNS` (SI units).
"""

from __future__ import annotations

import functools
import types

from warp_spacebot.kernels.articulation import articulation_module, load_generated_module

__all__ = ["COLUMNS", "rollout_module", "rollout_source"]

#: Output columns of the kernel, in order.
COLUMNS = (
    "torque",  # max over t and the 3 axes of |tau_b| (eq. 4.16, A = I) [N m]
    "impulse",  # dt sum_t sum_c |F_c| (eq. 4.17 numerator) [N s]
    "power_sum",  # sum_t (sum_j |tau_j thetadot_j| + |tau_b . w_b|) [W], / n = mean
    "max_force",  # max_t |F| [N]
    "max_torque_norm",  # max_t |tau_b| [N m]
    "F4",  # sum_t |tau_{1:6}| (eq. 4.9) [N, N m]
    "F5",  # sum_t |tau_{7:}| (eq. 4.11) [N m]
    "F3_arm",  # max_t |p_ee(q_d) - p_ee(base of q_d, arm of q)| (eq. 4.6/4.7) [m]
    "F3_full",  # max_t |p_ee(q_d) - p_ee(q)| [m]
    "base_position_error",  # max_t |p - p_d| [m]
    "base_attitude_error",  # max_t rotation angle of q^-1 q_d [rad]
    "joint_error",  # max_t max_j |theta_j - theta_d,j| [rad]
    "F4_peak",  # max_t |tau_{1:6}| (the largest term of F4's sum) [N, N m]
    "F5_peak",  # max_t |tau_{7:}| (the largest term of F5's sum) [N m]
    "joint_power_peak",  # max_t sum_j |tau_j theta_dot_j| [W]
    "wheel_torque_l1_peak",  # max_t (|tau_x| + |tau_y| + |tau_z|) of the base torque [N m]
)
_COL = {name: i for i, name in enumerate(COLUMNS)}


def _schur_source(nm: int) -> str:
    """Return the source of ``free_floating_force(M, g)``, the arm force ``H g_arm``.

    ``H = D_mm - D_mb D_bb^-1 D_bm`` is the arm's inertia with the base free (eq. 3.4;
    unrolled 6 x 6 Cholesky); the base rows are 0.
    """
    L = ["@wp.func", "def free_floating_force(M: matv, g: vecv) -> vecv:"]
    e = L.append
    for j in range(6):
        acc = " - ".join([f"M[{j}, {j}]"] + [f"L{j}{k} * L{j}{k}" for k in range(j)])
        e(f"    L{j}{j} = wp.sqrt({acc})")
        for i in range(j + 1, 6):
            acc = " - ".join([f"M[{i}, {j}]"] + [f"L{i}{k} * L{j}{k}" for k in range(j)])
            e(f"    L{i}{j} = ({acc}) / L{j}{j}")
    for c in range(nm):
        for i in range(6):
            acc = " - ".join([f"M[{i}, {6 + c}]"] + [f"L{i}{k} * y{k}_{c}" for k in range(i)])
            e(f"    y{i}_{c} = ({acc}) / L{i}{i}")
        for i in reversed(range(6)):
            acc = " - ".join([f"y{i}_{c}"] + [f"L{k}{i} * x{k}_{c}" for k in range(i + 1, 6)])
            e(f"    x{i}_{c} = ({acc}) / L{i}{i}")
    rows = []
    for r in range(nm):
        terms = []
        for c in range(nm):
            h = (
                f"(M[{6 + r}, {6 + c}] - ("
                + " + ".join(f"M[{6 + r}, {i}] * x{i}_{c}" for i in range(6))
                + "))"
            )
            terms.append(f"{h} * g[{6 + c}]")
        e(f"    f{r} = " + " + ".join(terms))
        rows.append(f"f{r}")
    e("    zero = S(0.0)")
    e("    return vecv(zero, zero, zero, zero, zero, zero, " + ", ".join(rows) + ")")
    return "\n".join(L) + "\n"


def rollout_source(nm: int, articulation_name: str) -> str:
    """Source of the rollout module for ``nm`` joints over the generated articulation module
    ``articulation_name`` (whose names it imports): ``quintic_reference``, ``ee_position``,
    ``free_floating_force`` and ``tracked_run_kernel`` (module docstring)."""
    nq, nv, npose = 7 + nm, 6 + nm, 6 + nm

    def vec(kind, fmt, n):
        return f"{kind}(" + ", ".join(fmt.format(k=k) for k in range(n)) + ")"

    load_p0 = vec("vecp", "pose0[tid, {k}]", npose)
    load_p1 = vec("vecp", "pose1[tid, {k}]", npose)
    load = {g: vec("vecv", g + "[tid, {k}]", nv) for g in ("kp", "ki", "kd")}

    def with_joints(head, joint):
        """``head`` (a constructor call's base entries) followed by ``joint(j)`` per joint."""
        return head + ", ".join(joint(j) for j in range(nm)) + ")"

    q_ref = with_joints("vecq(pose[0], pose[1], pose[2], x, y, z, w, ", lambda j: f"pose[{6 + j}]")
    u_ref = with_joints("vecv(rate[0], rate[1], rate[2], wx, wy, wz, ", lambda j: f"rate[{6 + j}]")
    err = with_joints(
        "vecv(qd[0] - q[0], qd[1] - q[1], qd[2] - q[2], att[0], att[1], att[2], ",
        lambda j: f"qd[{7 + j}] - q[{7 + j}]",
    )
    mixed = with_joints(
        "vecq(qd[0], qd[1], qd[2], qd[3], qd[4], qd[5], qd[6], ", lambda j: f"q[{7 + j}]"
    )
    rest = ", ".join(f"qs[{7 + j}]" for j in range(nm))
    gtail = ", ".join(f"g[{6 + j}]" for j in range(nm))
    joint_power = " + ".join(f"wp.abs(f[{6 + j}] * u[{6 + j}])" for j in range(nm))
    joint_norm2 = " + ".join(f"f[{6 + j}] * f[{6 + j}]" for j in range(nm))
    joint_err = "\n".join(
        f"        je = wp.max(je, wp.abs(q[{7 + j}] - qd[{7 + j}]))" for j in range(nm)
    )
    store_q = "\n".join(f"    q_final[tid, {k}] = q[{k}]" for k in range(nq))
    ncol = len(COLUMNS)
    c = _COL
    return f'''"""Generated by warp_spacebot.kernels.tadah_rollout: Nm={nm}, float64."""
import warp as wp
from {articulation_name} import (S, vec3, quatS, transformS, spatialS, vecq, vecv, matv,
    mass_matrix, rk4_increment, kinematics_outputs)
from warp_spacebot.kernels.pid_tracking import attitude_error

# Forward only: these runs are never differentiated (halves the compile).
wp.set_module_options({{"enable_backward": False}})

vecp = wp.types.vector({npose}, S)

{_schur_source(nm)}

@wp.func
def quintic_reference(p0: vecp, p1: vecp, k: int, n: int, duration: S):
    """Sample k of n of the quintic p0 -> p1 over ``duration`` [s] (missions.quintic_trajectory)."""
    tau = S(k) / S(n)
    s = tau * tau * tau * (S(10.0) + tau * (S(-15.0) + S(6.0) * tau))
    ds = S(30.0) * tau * tau * (S(1.0) - tau) * (S(1.0) - tau)
    pose = p0 * (S(1.0) - s) + p1 * s
    rate = (p1 - p0) * (ds / duration)
    hr = S(0.5) * pose[3]
    hp = S(0.5) * pose[4]
    hy = S(0.5) * pose[5]
    cr = wp.cos(hr)
    sr = wp.sin(hr)
    cp = wp.cos(hp)
    sp = wp.sin(hp)
    cy = wp.cos(hy)
    sy = wp.sin(hy)
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    w = cr * cp * cy + sr * sp * sy
    sa = wp.sin(pose[3])
    ca = wp.cos(pose[3])
    sb = wp.sin(pose[4])
    cb = wp.cos(pose[4])
    wx = rate[3] - rate[5] * sb
    wy = rate[4] * ca + rate[5] * sa * cb
    wz = -rate[4] * sa + rate[5] * ca * cb
    return {q_ref}, {u_ref}


@wp.func
def ee_position(q: vecq, body_mass: wp.array2d(dtype=S), body_com: wp.array2d(dtype=vec3),
                body_inertia: wp.array2d(dtype=vec3), joint_offset: wp.array2d(dtype=vec3),
                ee_offset: wp.array(dtype=vec3), tid: int,
                body_pose: wp.array2d(dtype=transformS), ee_pose: wp.array(dtype=transformS),
                ee_vel: wp.array(dtype=spatialS)) -> vec3:
    """End-effector position in the world [m] at configuration q (scratch arrays per env)."""
    kinematics_outputs(q, vecv(), body_mass, body_com, body_inertia, joint_offset, ee_offset,
                       tid, body_pose, ee_pose, ee_vel)
    return wp.transform_get_translation(ee_pose[tid])


@wp.kernel
def tracked_run_kernel(pose0: wp.array2d(dtype=S), pose1: wp.array2d(dtype=S),
                       steps: wp.array(dtype=wp.int32), duration: wp.array(dtype=S), dt: S,
                       kp: wp.array2d(dtype=S), ki: wp.array2d(dtype=S),
                       kd: wp.array2d(dtype=S), shaped: int, floating: int, objectives: int,
                       body_mass: wp.array2d(dtype=S), body_com: wp.array2d(dtype=vec3),
                       body_inertia: wp.array2d(dtype=vec3),
                       joint_offset: wp.array2d(dtype=vec3), ee_offset: wp.array(dtype=vec3),
                       # outputs
                       out: wp.array2d(dtype=S), q_final: wp.array2d(dtype=S),
                       flags: wp.array(dtype=wp.int32),
                       body_pose: wp.array2d(dtype=transformS), ee_pose: wp.array(dtype=transformS),
                       ee_vel: wp.array(dtype=spatialS)):
    """One env's whole PID run (module docstring); shapes: pose0, pose1 (N, 6+Nm)
    thesis coordinates [m, rad]; steps, duration (N,); gains (N, nv); out (N, {ncol});
    q_final (N, nq); flags (N,) 0 ok, 1 bad input, 2 non-finite result; the last three
    arrays are per-env kinematics scratch.
    """
    tid = wp.tid()
    n = steps[tid]
    T = duration[tid]
    p0 = {load_p0}
    p1 = {load_p1}
    gp = {load["kp"]}
    gi = {load["ki"]}
    gd = {load["kd"]}
    q, u = quintic_reference(p0, p1, 0, n, T)
    integ = vecv()
    torque = S(0.0)
    impulse = S(0.0)
    power = S(0.0)
    fmax = S(0.0)
    tmax = S(0.0)
    F4 = S(0.0)
    F5 = S(0.0)
    F4p = S(0.0)
    F5p = S(0.0)
    jpp = S(0.0)
    wl1 = S(0.0)
    F3a = S(0.0)
    F3f = S(0.0)
    pe = S(0.0)
    ae = S(0.0)
    je = S(0.0)
    flag = int(0)
    for k in range(n + 1):
        qd, ud = quintic_reference(p0, p1, k, n, T)
        att = attitude_error(q[3], q[4], q[5], q[6], qd[3], qd[4], qd[5], qd[6])
        pe = wp.max(pe, wp.length(vec3(q[0] - qd[0], q[1] - qd[1], q[2] - qd[2])))
        ae = wp.max(ae, wp.length(att))
{joint_err}
        if objectives != 0:
            p_des = ee_position(qd, body_mass, body_com, body_inertia, joint_offset, ee_offset,
                                tid, body_pose, ee_pose, ee_vel)
            p_mix = ee_position({mixed}, body_mass, body_com, body_inertia, joint_offset,
                                ee_offset, tid, body_pose, ee_pose, ee_vel)
            p_act = ee_position(q, body_mass, body_com, body_inertia, joint_offset, ee_offset,
                                tid, body_pose, ee_pose, ee_vel)
            F3a = wp.max(F3a, wp.length(p_des - p_mix))
            F3f = wp.max(F3f, wp.length(p_des - p_act))
        if k == n:
            break
        e = {err}
        integ = integ + e * dt
        g = wp.cw_mul(gp, e) + wp.cw_mul(gi, integ) + wp.cw_mul(gd, ud - u)
        f = g
        if shaped != 0:
            M = mass_matrix(qd, body_mass, body_com, body_inertia, joint_offset, tid)
            if floating != 0:
                f = free_floating_force(M, g)
            else:
                f = M @ g
        elif floating != 0:
            f = vecv(S(0.0), S(0.0), S(0.0), S(0.0), S(0.0), S(0.0), {gtail})
        if not (wp.isfinite(f) and wp.isfinite(q) and wp.isfinite(u)):
            flag = 1
            break
        fb = vec3(f[0], f[1], f[2])
        tb = vec3(f[3], f[4], f[5])
        torque = wp.max(torque, wp.max(wp.abs(f[3]), wp.max(wp.abs(f[4]), wp.abs(f[5]))))
        impulse = impulse + dt * (wp.abs(f[0]) + wp.abs(f[1]) + wp.abs(f[2]))
        jp = {joint_power}
        power = power + jp + wp.abs(f[3] * u[3] + f[4] * u[4] + f[5] * u[5])
        jpp = wp.max(jpp, jp)
        wl1 = wp.max(wl1, wp.abs(f[3]) + wp.abs(f[4]) + wp.abs(f[5]))
        fmax = wp.max(fmax, wp.length(fb))
        tmax = wp.max(tmax, wp.length(tb))
        w4 = wp.sqrt(wp.dot(fb, fb) + wp.dot(tb, tb))
        w5 = wp.sqrt({joint_norm2})
        F4 = F4 + w4
        F5 = F5 + w5
        F4p = wp.max(F4p, w4)
        F5p = wp.max(F5p, w5)
        qs, un = rk4_increment(q, u, f, body_mass, body_com, body_inertia, joint_offset, tid,
                               dt)
        qlen = wp.length(quatS(qs[3], qs[4], qs[5], qs[6]))
        quat = wp.normalize(quatS(qs[3], qs[4], qs[5], qs[6]))
        qn = vecq(qs[0], qs[1], qs[2], quat[0], quat[1], quat[2], quat[3], {rest})
        # a blown-up state can normalise to a finite zero quaternion: unstable, too
        if not (wp.isfinite(qn) and wp.isfinite(un) and qlen > S(1.0e-6) and qlen < S(1.0e6)):
            flag = 2
            break
        q = qn
        u = un
    out[tid, {c["torque"]}] = torque
    out[tid, {c["impulse"]}] = impulse
    out[tid, {c["power_sum"]}] = power
    out[tid, {c["max_force"]}] = fmax
    out[tid, {c["max_torque_norm"]}] = tmax
    out[tid, {c["F4"]}] = F4
    out[tid, {c["F5"]}] = F5
    out[tid, {c["F3_arm"]}] = F3a
    out[tid, {c["F3_full"]}] = F3f
    out[tid, {c["base_position_error"]}] = pe
    out[tid, {c["base_attitude_error"]}] = ae
    out[tid, {c["joint_error"]}] = je
    out[tid, {c["F4_peak"]}] = F4p
    out[tid, {c["F5_peak"]}] = F5p
    out[tid, {c["joint_power_peak"]}] = jpp
    out[tid, {c["wheel_torque_l1_peak"]}] = wl1
{store_q}
    flags[tid] = flag
'''


@functools.cache
def rollout_module(nm: int) -> types.ModuleType:
    """Return the generated float64 Warp module for ``nm`` joints.

    Cached per process; Warp caches the compiled code on disk by the source hash.
    """
    art = articulation_module(nm, "float64")
    return load_generated_module(
        f"warp_spacebot.kernels._tadah_rollout_nm{nm}",
        f"<warp_spacebot-tadah-rollout nm={nm}>",
        rollout_source(nm, art.__name__),
    )
