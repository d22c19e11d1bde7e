"""Batched PID trajectory tracking (thesis eq. 4.1) on a :class:`~warp_spacebot.sim.SpaceRobotSim`.

Every env follows its own reference (N envs, T steps). Each step is a fixed set of five
launches, each over **all** envs at once: two kinematics launches (actual and desired
end-effector pose, for objective F3), the generalized inertia at the reference (gain shaping),
the PID law (:data:`warp_spacebot.kernels.pid_tracking.pid_kernel`) and the sim's RK4 step
kernel; in free-floating mode one batched torch solve turns the inertia into the arm's Schur
complement. The number of launches (``5 T + 2``) therefore depends on T, never on N
(:attr:`TrackResult.launches`), which is what makes a whole Ta-DAH grid one batched run.

Base modes (sec. 4.4.2): ``"free_flying"`` holds the base on its reference with the PID
(FR_02); ``"free_floating"`` leaves the base uncontrolled (zero gains on its six coordinates).

Gains. The thesis gives one tuple (k_P, k_I, k_D) for all designs and does not print it. We
use one *tuning* for all designs (per-env gain vectors from :func:`pid_gains`), expressed in
each design's inertia along its *reference*: ``K(t) = D(q_d(t)) diag(k)``, i.e. gains
scheduled on the reference trajectory (never on the measured state; no feed-forward). This is
our decision, forced by measurement: constant gains shaped by ``D_ii(q_0)``, by
``1 / (D^-1)_ii``, or by the full ``D(q_0)`` all went unstable or tracked to ~1 rad on the
table 3.3 motions somewhere between a bare 3U base and a 27U base with a 77 kg payload,
because the roll joints' inertia changes by orders of magnitude along a 90 degree motion
(the thesis saw the same limits of a linear PID, sec. 4.4.3). Raw constant gains are
available (``scale_by_inertia=False``: ``K = diag(k)``).

Default frequency 40 rad/s (``w dt = 0.4`` at dt = 0.01 s, well inside RK4's stable region).
Measured: at 20 rad/s the free-flying runs of heavy payloads (a 57.7 kg PM sub-assembly on a
24U base; 13.2 kg on a 3U base) diverge during the base's accelerating relocation (the
dynamics themselves are Galilean invariant, checked; the uncompensated coupling of the
accelerating base acts on the arm like a destabilising pseudo-gravity), at 40 rad/s they track
to ~3 mrad. Very short trajectories (e.g. 0.1-0.5 s for table 3.3's 1.7 m relocation) still
diverge: such designs get an infinite cost or fail base sizing as "unstable".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import warp as wp

__all__ = ["BASE_MODES", "PIDConfig", "TrackResult", "pid_gains", "track"]

#: Base operation modes (sec. 4.4.2).
BASE_MODES = ("free_flying", "free_floating")


@dataclass(frozen=True)
class PIDConfig:
    """One PID tuning for every design (module docstring).

    Attributes:
        omega_arm: Closed-loop natural frequency of the joints [rad/s].
        omega_base: Closed-loop natural frequency of the base (free-flying mode) [rad/s].
        zeta: Damping ratio [-].
        integral_ratio: ``k_I = k_P * omega * integral_ratio`` [-].
        scale_by_inertia: Multiply the gains by ``D_ii(q_0)`` per env (default True).

    """

    omega_arm: float = 40.0
    omega_base: float = 40.0
    zeta: float = 1.0
    integral_ratio: float = 0.1
    scale_by_inertia: bool = True

    def __post_init__(self):
        for name in ("omega_arm", "omega_base", "zeta", "integral_ratio"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"pid.{name}={v!r} is not allowed: give a finite number >= 0")


@dataclass
class TrackResult:
    """Output of :func:`track` for N envs and T steps.

    Attributes:
        q: (T+1, N, nq) states [m, quaternion xyzw, rad]; q[0] is the start.
        u: (T+1, N, nv) velocities [m/s, rad/s].
        tau: (T, N, nv) applied generalized forces [N, N m]: base force (world), base torque
            (body), joint torques. For the simulated motion ``tau = D udot + C u`` (eq. 3.2).
        ee_pos: (T+1, N, 3) actual end-effector position, world [m].
        ee_pos_des: (T+1, N, 3) end-effector position at the reference pose, world [m].
        nonfinite: (N,) bool, envs whose simulation went non-finite (unstable).
        launches: Number of kernel launches (all over the whole batch).
        batch_size: N, envs per launch.

    """

    q: torch.Tensor
    u: torch.Tensor
    tau: torch.Tensor
    ee_pos: torch.Tensor
    ee_pos_des: torch.Tensor
    nonfinite: torch.Tensor
    launches: int
    batch_size: int


def pid_gains(num_envs: int, nv: int, mode: str, cfg: PIDConfig = PIDConfig()):
    """Per-env gain vectors (k_P, k_I, k_D), each (N, nv) float64, for ``mode``.

    ``k_P = w^2``, ``k_D = 2 zeta w``, ``k_I = k_P w r_I`` with ``w`` = ``omega_base`` on the
    six base coordinates (zero in free-floating mode) and ``omega_arm`` on the joints. With
    inertia shaping (:func:`track`) they are per unit inertia [1/s^2, 1/s^3, 1/s]; without,
    they are absolute [N/m, N m/rad, ...].
    """
    if mode not in BASE_MODES:
        raise ValueError(f"mode={mode!r} is not allowed: choose one of {list(BASE_MODES)}")
    w = torch.full((num_envs, nv), float(cfg.omega_arm), dtype=torch.float64)
    w[:, :6] = 0.0 if mode == "free_floating" else float(cfg.omega_base)
    kp = w**2
    return kp, kp * w * cfg.integral_ratio, 2.0 * cfg.zeta * w


def track(
    sim,
    q_des,
    u_des,
    gains,
    *,
    mode: str = "free_flying",
    scale_by_inertia: bool = True,
    q0=None,
    u0=None,
    progress=None,
) -> TrackResult:
    """Run the PID along per-env references, every step one launch set over all envs.

    Args:
        sim: A float64 :class:`~warp_spacebot.sim.SpaceRobotSim` with N envs (its ``dt`` is
            the reference's sample interval).
        q_des: (T+1, N, nq) reference positions (or (T+1, nq), shared).
        u_des: (T+1, N, nv) reference velocities (or (T+1, nv)).
        gains: ``(k_P, k_I, k_D)`` from :func:`pid_gains`, each (N, nv).
        mode: ``"free_flying"`` (base wrench applied) or ``"free_floating"`` (zero base wrench).
        scale_by_inertia: Shape the gains by ``D(q_d(t))`` (one extra batched launch per step).
        q0: Start positions (N, nq); default ``q_des[0]``.
        u0: Start velocities (N, nv); default ``u_des[0]``.
        progress: Optional callable ``progress(steps_done)`` called every step.

    Returns:
        A :class:`TrackResult`; the sim's own state is left unchanged.

    """
    from warp_spacebot.kernels.pid_tracking import pid_kernel

    if sim.dtype != "float64":
        raise ValueError(f"sim.dtype={sim.dtype!r} is not allowed: Ta-DAH's PID runs in float64")
    N, nq, nv = sim.num_envs, sim.nq, sim.nv
    qd = torch.as_tensor(q_des, dtype=torch.float64)
    ud = torch.as_tensor(u_des, dtype=torch.float64)
    if qd.ndim == 2:
        qd = qd.unsqueeze(1).expand(-1, N, -1)
    if ud.ndim == 2:
        ud = ud.unsqueeze(1).expand(-1, N, -1)
    if qd.shape[1:] != (N, nq) or ud.shape[1:] != (N, nv) or qd.shape[0] != ud.shape[0]:
        raise ValueError(
            f"q_des {tuple(qd.shape)} / u_des {tuple(ud.shape)} do not match "
            f"(T+1, {N}, {nq}) / (T+1, {N}, {nv})"
        )
    T = qd.shape[0] - 1
    dev = sim.device
    f64 = wp.float64
    wq_des = wp.from_torch(qd.contiguous(), dtype=f64)
    wu_des = wp.from_torch(ud.contiguous(), dtype=f64)
    q_all = wp.zeros((T + 1, N, nq), dtype=f64, device=dev)
    u_all = wp.zeros((T + 1, N, nv), dtype=f64, device=dev)
    tau_all = wp.zeros((T, N, nv), dtype=f64, device=dev)
    wp.to_torch(q_all)[0] = qd[0] if q0 is None else torch.as_tensor(q0, dtype=torch.float64)
    wp.to_torch(u_all)[0] = ud[0] if u0 is None else torch.as_tensor(u0, dtype=torch.float64)
    integ = [wp.zeros((N, nv), dtype=f64, device=dev) for _ in range(2)]
    if mode not in BASE_MODES:
        raise ValueError(f"mode={mode!r} is not allowed: choose one of {list(BASE_MODES)}")
    kp, ki, kd = (
        wp.from_torch(torch.as_tensor(g, dtype=torch.float64).expand(N, nv).contiguous(), dtype=f64)
        for g in gains
    )
    actuated = wp.full(N, 1 if mode == "free_flying" else 0, dtype=wp.int32, device=dev)
    if scale_by_inertia:
        shaping = wp.zeros((N, nv, nv), dtype=f64, device=dev)
    else:
        shaping = wp.from_torch(
            torch.eye(nv, dtype=torch.float64).expand(N, nv, nv).contiguous(), dtype=f64
        )
    flags = wp.zeros(N, dtype=wp.int32, device=dev)
    bad = torch.zeros(N, dtype=torch.bool)
    mass, com, inertia, joint_offset, ee_offset = sim.body_arrays()
    props = [mass, com, inertia, joint_offset]
    tf = wp.types.transformation(f64)
    poses = wp.zeros((N, sim.num_bodies), dtype=tf, device=dev)
    ee_vel = wp.zeros(N, dtype=wp.types.vector(6, f64), device=dev)
    ee_all = wp.zeros((T + 1, N), dtype=tf, device=dev)
    ee_des_all = wp.zeros((T + 1, N), dtype=tf, device=dev)
    k_mod = sim.kernels
    launches = 0

    def kin(qa, ua, out):
        wp.launch(
            k_mod.kinematics_kernel,
            dim=N,
            inputs=[qa, ua, *props, ee_offset],
            outputs=[poses, out, ee_vel],
            device=dev,
        )

    dt = sim.dt
    for k in range(T + 1):
        kin(q_all[k], u_all[k], ee_all[k])
        kin(wq_des[k], wu_des[k], ee_des_all[k])
        launches += 2
        if k == T:
            break
        if scale_by_inertia:
            wp.launch(
                k_mod.mass_matrix_kernel,
                dim=N,
                inputs=[wq_des[k], *props],
                outputs=[shaping],
                device=dev,
            )
            launches += 1
            if mode == "free_floating":
                # the arm's inertia with the base free: H = D_mm - D_mb D_bb^-1 D_bm (eq. 3.4)
                Dt = wp.to_torch(shaping)
                H = Dt[:, 6:, 6:] - Dt[:, 6:, :6] @ torch.linalg.solve(Dt[:, :6, :6], Dt[:, :6, 6:])
                Dt.zero_()
                Dt[:, 6:, 6:] = H
        wp.launch(
            pid_kernel,
            dim=N,
            inputs=[
                q_all[k],
                u_all[k],
                wq_des[k],
                wu_des[k],
                integ[k % 2],
                shaping,
                kp,
                ki,
                kd,
                actuated,
                dt,
            ],
            outputs=[tau_all[k], integ[(k + 1) % 2]],
            device=dev,
        )
        wp.launch(
            k_mod.rk4_step_kernel,
            dim=N,
            inputs=[q_all[k], u_all[k], tau_all[k], *props, dt],
            outputs=[q_all[k + 1], u_all[k + 1], flags],
            device=dev,
        )
        launches += 2
        bad |= wp.to_torch(flags) != 0
        if progress is not None:
            progress(k + 1)
    return TrackResult(
        q=wp.to_torch(q_all),
        u=wp.to_torch(u_all),
        tau=wp.to_torch(tau_all),
        ee_pos=wp.to_torch(ee_all)[..., :3].clone(),
        ee_pos_des=wp.to_torch(ee_des_all)[..., :3].clone(),
        nonfinite=bad,
        launches=launches,
        batch_size=N,
    )
