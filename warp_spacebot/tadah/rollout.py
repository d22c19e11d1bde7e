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
whose generated functions it calls) in :mod:`warp_spacebot.kernels.tadah_rollout`, with all the
package's device code; this module keeps the host side (:func:`tracked_runs`,
:class:`RunSummary`) and re-exports :data:`COLUMNS` and :func:`rollout_module`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import warp as wp

from warp_spacebot.kernels.tadah_rollout import COLUMNS, rollout_module

__all__ = ["RunSummary", "tracked_runs", "steps_for"]

_COL = {name: i for i, name in enumerate(COLUMNS)}


def steps_for(duration: float, dt: float) -> int:
    """Whole steps of ``dt`` in ``duration``, rounded up (at least 1); raises ValueError."""
    for name, v in (("duration", duration), ("dt", dt)):
        if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name}={v!r} is not allowed: give a finite number > 0 [s]")
    return max(1, int(math.ceil(float(duration) / float(dt) - 1e-9)))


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
