"""Ta-DAH Design objectives F1-F5 (thesis table 4.2, eqs. 4.4-4.11), normalisation (eq. 4.12)
and the weighted cost (eq. 4.13).

All functions are batched over envs (N). Scalarisation choices (the thesis sums vectors):

* F3 (eq. 4.7): worst end-effector *position* error ``max_t |p_ee(q_d(t)) - p_ee(q(t))|`` [m],
  the forward kinematics of the desired and the actual configuration (the thesis writes "I",
  which it calls inverse kinematics but uses as the map from configuration to end effector).
* F4 (eq. 4.9): ``sum_t |[D udot + C u]_{1:6}|_2``, the Euclidean norm of the base wrench
  (force [N] and torque [N m] stacked) summed over the samples (no ``dt``, as printed).
* F5 (eq. 4.11): ``sum_t |[D udot + C u]_{7:}|_2`` over the joint torques [N m].

For a simulated motion ``D udot + C u`` *is* the applied generalized force (eq. 3.2), so the
pipeline accumulates the recorded PID forces (:func:`coupling_objectives`);
:func:`generalized_forces` evaluates eq. 4.8 / 4.10 on any given (q, u, udot) with the sim's
inverse dynamics, and the tests check both agree. In free-floating mode the base wrench is zero
by construction, which is why the arm stage runs free-flying (FR_02): F4 is then the wrench the
base must apply to cancel the coupling.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

__all__ = [
    "OBJECTIVE_NAMES",
    "DEFAULT_WEIGHTS",
    "check_weights",
    "reach",
    "arm_jacobian",
    "manipulability",
    "end_effector_error",
    "generalized_forces",
    "coupling_objectives",
    "normalise",
    "cost",
]

#: Objective names in the order of table 4.2.
OBJECTIVE_NAMES = ("F1_reach", "F2_manipulability", "F3_ee_error", "F4_base_wrench",
                   "F5_joint_torque")
#: Eq. 4.13 weights w_1..w_5 (all 1, as the thesis uses).
DEFAULT_WEIGHTS = (1.0, 1.0, 1.0, 1.0, 1.0)
#: Sign of each normalised objective in eq. 4.13 (reach and manipulability are maximised).
COST_SIGNS = (-1.0, -1.0, 1.0, 1.0, 1.0)


def check_weights(weights: Sequence[float]) -> tuple[float, ...]:
    """Validate eq. 4.13 weights: five finite numbers >= 0, not all zero.

    Raises:
        ValueError: With the offending value and the rule.

    """
    try:
        w = tuple(float(x) for x in weights)
    except (TypeError, ValueError):
        raise ValueError(f"weights={weights!r} is not allowed: give 5 numbers (w1..w5)") from None
    if len(w) != 5:
        raise ValueError(f"weights={weights!r} is not allowed: give exactly 5 numbers (w1..w5 "
                         "for F1..F5, eq. 4.13), got {len(w)}")
    for i, x in enumerate(w):
        if not math.isfinite(x) or x < 0:
            raise ValueError(f"weights[{i}] (w{i + 1})={x!r} is not allowed: weights must be "
                             "finite and >= 0 (the signs of eq. 4.13 are applied for you)")
    if not any(w):
        raise ValueError(f"weights={w!r} is not allowed: at least one weight must be > 0")
    return w


def reach(link_lengths: torch.Tensor) -> torch.Tensor:
    """F1 (eq. 4.4): sum of link lengths [m]; (N, Nm) -> (N,)."""
    return torch.as_tensor(link_lengths, dtype=torch.float64).sum(-1)


def arm_jacobian(sim, q=None) -> torch.Tensor:
    """Geometric Jacobian of the arm (base held fixed), (N, 6, Nm).

    Rows: end-effector linear velocity (3, world) then angular velocity (3, world) per unit
    joint rate. Column j: ``(a_j x (p_ee - p_j), a_j)`` with ``a_j`` the joint's axis in world
    and ``p_j`` its position (body frame j+1 sits at joint j, DESIGN.md).
    """
    poses = sim.body_poses(q)  # (N, nb, 7)
    ee = sim.end_effector_pose(q)[:, :3]
    N = poses.shape[0]
    cols = []
    for j, axis in enumerate(sim.joint_axes):
        qj = poses[:, j + 1, 3:7]
        a = _rotate(qj, torch.eye(3, dtype=poses.dtype)[axis].expand(N, 3))
        p = poses[:, j + 1, :3]
        cols.append(torch.cat([torch.linalg.cross(a, ee - p), a], dim=1))
    return torch.stack(cols, dim=2)


def _rotate(quat: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate v (N, 3) by unit quaternions (N, 4) in (x, y, z, w) order."""
    xyz, w = quat[:, :3], quat[:, 3:4]
    t = 2.0 * torch.linalg.cross(xyz, v)
    return v + w * t + torch.linalg.cross(xyz, t)


def manipulability(J: torch.Tensor) -> torch.Tensor:
    """F2 (eq. 4.5): Yoshikawa's measure of a Jacobian (..., m, n) -> (...).

    ``sqrt(det(J J^T))`` when n >= m; with fewer joints than task-space rows (n < m, e.g. a
    5-joint arm and the 6-row Jacobian) ``J J^T`` is singular and ``sqrt(det(J^T J))`` is used
    instead (our convention; the thesis does not say).
    """
    J = torch.as_tensor(J, dtype=torch.float64)
    m, n = J.shape[-2:]
    G = J @ J.transpose(-1, -2) if n >= m else J.transpose(-1, -2) @ J
    return torch.sqrt(torch.clamp(torch.linalg.det(G), min=0.0))


def end_effector_error(ee_pos: torch.Tensor, ee_pos_des: torch.Tensor) -> torch.Tensor:
    """F3 (eq. 4.7): worst end-effector position error [m]; (T+1, N, 3) x2 -> (N,)."""
    return (ee_pos - ee_pos_des).norm(dim=-1).amax(dim=0)


def generalized_forces(sim, q, u, udot) -> torch.Tensor:
    """Eqs. 4.8 / 4.10 at every sample: ``D(q) udot + C(q, u) u``, (T, N, nv) [N, N m].

    One batched inverse-dynamics launch per sample. Inputs (T, N, nq), (T, N, nv), (T, N, nv).
    """
    q, u, udot = (torch.as_tensor(x, dtype=sim.torch_dtype) for x in (q, u, udot))
    return torch.stack([sim.inverse_dynamics(udot[k], q[k], u[k]).clone()
                        for k in range(q.shape[0])])


def coupling_objectives(tau: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """F4 (eq. 4.9) and F5 (eq. 4.11) from generalized forces (T, N, nv): two (N,) tensors."""
    return tau[:, :, :6].norm(dim=-1).sum(0), tau[:, :, 6:].norm(dim=-1).sum(0)


def normalise(F: torch.Tensor, f_max: torch.Tensor | None = None):
    """Eq. 4.12: ``F_j / |F_j^max|`` per objective over the evaluated range.

    Args:
        F: (M, 5) objectives of M designs (non-finite rows: failed designs, ignored for max).
        f_max: (5,) maxima to use (e.g. the grid's, so Nelder-Mead costs compare with the
            grid's); default: the max of |F| over the finite rows. A zero maximum leaves that
            objective at 0 (it cannot discriminate).

    Returns:
        ``(F_bar (M, 5), f_max (5,))``.

    """
    F = torch.as_tensor(F, dtype=torch.float64)
    if f_max is None:
        ok = torch.isfinite(F).all(dim=1)
        f_max = F[ok].abs().amax(dim=0) if ok.any() else torch.ones(F.shape[1], dtype=F.dtype)
    f_max = torch.as_tensor(f_max, dtype=torch.float64)
    safe = torch.where(f_max > 0, f_max, torch.ones_like(f_max))
    return torch.where(f_max > 0, F / safe, torch.zeros_like(F)), f_max


def cost(F_bar: torch.Tensor, weights: Sequence[float] = DEFAULT_WEIGHTS) -> torch.Tensor:
    """Eq. 4.13: ``-w1 F1 - w2 F2 + w3 F3 + w4 F4 + w5 F5`` of normalised objectives (M, 5).

    Rows with a non-finite objective (a design whose simulation failed) cost ``+inf``.
    """
    w = torch.tensor(check_weights(weights), dtype=torch.float64)
    s = torch.tensor(COST_SIGNS, dtype=torch.float64)
    F_bar = torch.as_tensor(F_bar, dtype=torch.float64)
    c = (F_bar * (w * s)).sum(-1)
    return torch.where(torch.isfinite(F_bar).all(-1), c, torch.full_like(c, math.inf))
