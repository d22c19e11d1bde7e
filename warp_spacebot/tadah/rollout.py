"""Whole-trajectory PID runs in one launch (thesis eq. 4.1, table 3.3).

One thread flies one robot through its whole quintic trajectory and keeps only running sums
and maxima.

:func:`warp_spacebot.tadah.tracking.track` records every state (a Python loop of five launches
per step); it is the reference and serves the free-floating mode and the figures. The design
loops only need a few numbers per run, so :func:`tracked_runs` computes exactly the same
closed loop (same reference samples, same PID law, same RK4 step, same order of operations up
to round-off; the tests compare both to 1e-9) inside **one** kernel launch whose threads loop
over their own steps. On the CPU a launch is a serial loop over threads, so the cost is the
sum of the envs' steps and the per-step Python overhead disappears; envs in one launch may
have different durations (``steps`` per env), which is what the duration search of
:mod:`warp_spacebot.tadah.duration` needs (40-200 s trajectories at dt = 0.01 s are
4 000-20 000 steps each).

Per env and step k (0 <= k < n): the reference ``q_d(t_k), u_d(t_k)`` is the quintic of
:func:`warp_spacebot.missions.quintic_trajectory` evaluated in the kernel from the start and
final poses (no (T, N, nq) reference arrays); gains are shaped by ``D(q_d(t_k))`` (the default
of :mod:`~warp_spacebot.tadah.tracking`) or not; the PID force is held over one RK4 step.
Free-flying or free-floating mode (the base wrench zero, the joint gains shaped by the arm's inertia
with the base free, as in :func:`~.tracking.track`).

Outputs per env (:data:`COLUMNS`, SI units): the base requirements of
:func:`warp_spacebot.tadah.spacecraft.base_requirements` (worst wheel torque, thruster
impulse, mean mechanical power, peak force / torque norms), the objectives F3 (both
readings), F4, F5 of :mod:`~warp_spacebot.tadah.objectives`, and the worst tracking errors.
F3 costs three forward-kinematics evaluations per step and is computed only with
``objectives=True``.

The kernel source is generated per joint count (like :mod:`warp_spacebot.kernels.articulation`,
whose generated functions it calls) and lives with Ta-DAH because it is Ta-DAH's closed loop.
"""

from __future__ import annotations

import functools
import importlib.util
import linecache
import math
import sys
import types
from dataclasses import dataclass

import numpy as np
import torch
import warp as wp

__all__ = ["COLUMNS", "RunSummary", "tracked_runs", "rollout_module", "steps_for"]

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


def steps_for(duration: float, dt: float) -> int:
    """Whole steps of ``dt`` in ``duration``, rounded up (at least 1); raises ValueError."""
    for name, v in (("duration", duration), ("dt", dt)):
        if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name}={v!r} is not allowed: give a finite number > 0 [s]")
    return max(1, int(math.ceil(float(duration) / float(dt) - 1e-9)))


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


def _source(nm: int, articulation_name: str) -> str:
    nq, nv, npose = 7 + nm, 6 + nm, 6 + nm

    def vec(kind, fmt, n):
        return f"{kind}(" + ", ".join(fmt.format(k=k) for k in range(n)) + ")"

    load_p0 = vec("vecp", "pose0[tid, {k}]", npose)
    load_p1 = vec("vecp", "pose1[tid, {k}]", npose)
    load = {g: vec("vecv", g + "[tid, {k}]", nv) for g in ("kp", "ki", "kd")}
    q_ref = (
        "vecq(pose[0], pose[1], pose[2], x, y, z, w, "
        + ", ".join(f"pose[{6 + j}]" for j in range(nm))
        + ")"
    )
    u_ref = (
        "vecv(rate[0], rate[1], rate[2], wx, wy, wz, "
        + ", ".join(f"rate[{6 + j}]" for j in range(nm))
        + ")"
    )
    err = (
        "vecv(qd[0] - q[0], qd[1] - q[1], qd[2] - q[2], att[0], att[1], att[2], "
        + ", ".join(f"qd[{7 + j}] - q[{7 + j}]" for j in range(nm))
        + ")"
    )
    mixed = (
        "vecq(qd[0], qd[1], qd[2], qd[3], qd[4], qd[5], qd[6], "
        + ", ".join(f"q[{7 + j}]" for j in range(nm))
        + ")"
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
    return f'''"""Generated by warp_spacebot.tadah.rollout: Nm={nm}, float64."""
import warp as wp
from {articulation_name} import (S, vec3, quatS, transformS, spatialS, vecq, vecv, matv,
    forward_dynamics, mass_matrix, state_derivative, kinematics_outputs)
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
    h = dt * S(0.5)
    w6 = dt / S(6.0)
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
        k1u = forward_dynamics(q, u, f, body_mass, body_com, body_inertia, joint_offset, tid)
        k1q = state_derivative(q, u)
        k2u = forward_dynamics(q + k1q * h, u + k1u * h, f, body_mass, body_com, body_inertia,
                               joint_offset, tid)
        k2q = state_derivative(q + k1q * h, u + k1u * h)
        k3u = forward_dynamics(q + k2q * h, u + k2u * h, f, body_mass, body_com, body_inertia,
                               joint_offset, tid)
        k3q = state_derivative(q + k2q * h, u + k2u * h)
        k4u = forward_dynamics(q + k3q * dt, u + k3u * dt, f, body_mass, body_com, body_inertia,
                               joint_offset, tid)
        k4q = state_derivative(q + k3q * dt, u + k3u * dt)
        qs = q + (k1q + k2q * S(2.0) + k3q * S(2.0) + k4q) * w6
        un = u + (k1u + k2u * S(2.0) + k3u * S(2.0) + k4u) * w6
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
    from warp_spacebot.kernels.articulation import articulation_module

    art = articulation_module(nm, "float64")
    source = _source(nm, art.__name__)
    name = f"warp_spacebot.tadah._rollout_nm{nm}"
    filename = f"<warp_spacebot-tadah-rollout nm={nm}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    spec = importlib.util.spec_from_loader(name, loader=None)
    module = importlib.util.module_from_spec(spec)
    module.__file__ = filename
    sys.modules[name] = module
    exec(compile(source, filename, "exec"), module.__dict__)
    return module


@dataclass
class RunSummary:
    """Output of :func:`tracked_runs` for N envs.

    Attributes:
        values: (N, len(COLUMNS)) float64, columns :data:`COLUMNS` (NaN rows: unstable).
        nonfinite: (N,) bool, the run went non-finite (unstable) or had bad input.
        q_final: (N, nq) final states (the last finite state of an unstable env).
        steps: (N,) int steps simulated per env; durations: (N,) [s].
        sim: The :class:`~warp_spacebot.sim.SpaceRobotSim` holding the N designs.
        launches: Kernel launches of the run (1, plus the sim's design kernel).

    """

    values: torch.Tensor
    nonfinite: torch.Tensor
    q_final: torch.Tensor
    steps: np.ndarray
    durations: np.ndarray
    sim: object
    launches: int = 1

    def __getitem__(self, name: str) -> torch.Tensor:
        """Column ``name`` of :data:`COLUMNS`, (N,); ``"power"`` is the mean power [W]."""
        if name == "power":
            return self.values[:, _COL["power_sum"]] / torch.as_tensor(
                self.steps, dtype=torch.float64
            )
        return self.values[:, _COL[name]]

    @property
    def num_envs(self) -> int:
        """N."""
        return self.values.shape[0]


def tracked_runs(
    designs,
    start,
    final,
    durations,
    dt: float,
    pid=None,
    *,
    mode: str = "free_flying",
    objectives: bool = False,
) -> RunSummary:
    """PID runs of N designs along quintics ``start -> final``, one launch.

    Args:
        designs: N :class:`~warp_spacebot.design.RobotDesign` (one joint count).
        start: (N, 6 + Nm) or (6 + Nm,) start poses, thesis coordinates [m, rad] (eq. 3.3).
        final: Same shape, final poses.
        durations: (N,) or scalar trajectory durations [s]; each is rounded up to whole
            steps of ``dt`` (:func:`steps_for`), the simulated one is ``steps * dt``.
        dt: Step [s].
        pid: A :class:`~warp_spacebot.tadah.tracking.PIDConfig` (default tuning).
        mode: ``"free_flying"`` (the base held on its reference) or ``"free_floating"``
            (zero base wrench; the joint gains shaped by the arm's inertia with the base
            free, ``D_mm - D_mb D_bb^-1 D_bm``, as
            :func:`~warp_spacebot.tadah.tracking.track`).
        objectives: Also compute F3 (three forward kinematics per step).

    Returns:
        A :class:`RunSummary`.

    Raises:
        ValueError: Shapes that do not match the joint count, bad durations or dt.

    """
    from warp_spacebot.sim import SpaceRobotSim
    from warp_spacebot.tadah.tracking import BASE_MODES, PIDConfig, pid_gains

    if mode not in BASE_MODES:
        raise ValueError(f"mode={mode!r} is not allowed: choose one of {list(BASE_MODES)}")
    pid = pid or PIDConfig()
    sim = SpaceRobotSim(list(designs), dt=dt, dtype="float64")
    N, nm = sim.num_envs, sim.nm
    p0 = (
        np.broadcast_to(np.asarray(start, dtype=np.float64), (N, 6 + nm))
        if np.ndim(start) == 1
        else np.asarray(start, dtype=np.float64)
    )
    p1 = (
        np.broadcast_to(np.asarray(final, dtype=np.float64), (N, 6 + nm))
        if np.ndim(final) == 1
        else np.asarray(final, dtype=np.float64)
    )
    if p0.shape != (N, 6 + nm) or p1.shape != (N, 6 + nm):
        raise ValueError(
            f"start {p0.shape} / final {p1.shape} are not allowed: give "
            f"(N, 6 + Nm) = ({N}, {6 + nm}) poses"
        )
    d = np.broadcast_to(np.asarray(durations, dtype=np.float64), (N,))
    steps = np.array([steps_for(float(x), dt) for x in d], dtype=np.int32)
    dur = steps.astype(np.float64) * float(dt)
    mod = rollout_module(nm)
    dev = sim.device
    f64 = wp.float64
    kp, ki, kd = (
        wp.array(g.numpy(), dtype=f64, device=dev) for g in pid_gains(N, sim.nv, mode, pid)
    )
    mass, com, inertia, joint_offset, ee_offset = sim.body_arrays()
    out = wp.zeros((N, len(COLUMNS)), dtype=f64, device=dev)
    q_final = wp.zeros((N, sim.nq), dtype=f64, device=dev)
    flags = wp.zeros(N, dtype=wp.int32, device=dev)
    tf, sp = wp.types.transformation(f64), wp.types.vector(6, f64)
    body_pose = wp.zeros((N, sim.num_bodies), dtype=tf, device=dev)
    ee_pose = wp.zeros(N, dtype=tf, device=dev)
    ee_vel = wp.zeros(N, dtype=sp, device=dev)
    wp.launch(
        mod.tracked_run_kernel,
        dim=N,
        inputs=[
            wp.array(np.ascontiguousarray(p0), dtype=f64, device=dev),
            wp.array(np.ascontiguousarray(p1), dtype=f64, device=dev),
            wp.array(steps, dtype=wp.int32, device=dev),
            wp.array(dur, dtype=f64, device=dev),
            float(dt),
            kp,
            ki,
            kd,
            int(pid.scale_by_inertia),
            int(mode == "free_floating"),
            int(objectives),
            mass,
            com,
            inertia,
            joint_offset,
            ee_offset,
        ],
        outputs=[out, q_final, flags, body_pose, ee_pose, ee_vel],
        device=dev,
    )
    values = wp.to_torch(out).clone()
    bad = wp.to_torch(flags).clone() != 0
    values[bad] = math.nan
    return RunSummary(values, bad, wp.to_torch(q_final).clone(), steps, dur, sim)
