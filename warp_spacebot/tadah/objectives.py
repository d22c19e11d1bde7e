"""Ta-DAH Design objectives F1-F5 (table 4.2, eqs. 4.4-4.11), eq. 4.12 and eq. 4.13.

F1-F5, their normalisation (eq. 4.12) and the weighted cost (eq. 4.13).

All functions are batched over envs (N). Scalarisation choices (the thesis sums vectors):

* F2 (eq. 4.5): printed as ``sqrt(det(J J^T))`` with the 6-row Jacobian, which is **zero at
  every configuration of every fig. 4.2 arm**: a 5-joint J has 5 columns, and for Nm >= 6 the
  Nm - 2 joints between the two rolls all turn about parallel z axes (a planar chain spans 3
  task directions), so J has rank 2 + 3 = 5 < 6 (:func:`arm_rank`, tested). Normalised by
  eq. 4.12 such a zero becomes round-off divided by round-off, an O(1) random number per
  design. We use Yoshikawa's measure of the arm's 5-dimensional image instead: the product of
  the ``arm_rank(Nm)`` largest singular values of J (for Nm = 5 exactly ``sqrt(det(J^T J))``),
  and exactly 0 at a singular pose (:func:`manipulability`). The default reading of the
  objective (:data:`DEFAULT_OBJECTIVE`, ``"max_printed_f2"``) takes eq. 4.5 as printed
  instead, exactly 0, so F2 drops out: that reproduces table 4.7's 5-before-6 ranking, which
  Yoshikawa's measure (reading ``"max"``) reverses (issue 29, results/tadah).
* F3 (eqs. 4.6 / 4.7): worst end-effector *position* error with the base at its reference,
  ``max_t |p_ee(q_d(t)) - p_ee(q_d,base(t), q_arm(t))|`` [m]. Eq. 4.6 applies the map to
  ``q_{6:N_m}``, "only [the coordinates of] the arm", so a base tracking error does not count
  (the thesis writes "I", which it calls inverse kinematics but uses as the map from
  configuration to end effector). The full error (base included) is kept as ``F3_full`` in
  :mod:`~warp_spacebot.tadah.rollout`.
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
    "OBJECTIVES",
    "DEFAULT_OBJECTIVE",
    "check_objective",
    "normalisers",
    "OBJECTIVE_NAMES",
    "DEFAULT_WEIGHTS",
    "check_weights",
    "reach",
    "arm_jacobian",
    "manipulability",
    "arm_rank",
    "MANIPULABILITY_RTOL",
    "end_effector_error",
    "generalized_forces",
    "coupling_objectives",
    "normalise",
    "cost",
]

#: Objective names in the order of table 4.2.
OBJECTIVE_NAMES = (
    "F1_reach",
    "F2_manipulability",
    "F3_ee_error",
    "F4_base_wrench",
    "F5_joint_torque",
)
#: Eq. 4.13 weights w_1..w_5 (all 1, as the thesis uses).
DEFAULT_WEIGHTS = (1.0, 1.0, 1.0, 1.0, 1.0)
#: Sign of each normalised objective in eq. 4.13 (reach and manipulability are maximised).
COST_SIGNS = (-1.0, -1.0, 1.0, 1.0, 1.0)


#: Readings of eqs. 4.5, 4.12 and 4.13 (issue 29): name -> (normaliser, F2 reading, what).
#: Any normalisation by constants is a reweighting of eq. 4.13
#: (:mod:`~warp_spacebot.tadah.analysis`), so these differ in the weights they imply.
OBJECTIVES = {
    "max_printed_f2": (
        "max",
        "printed",
        "eq. 4.12 as printed (each objective over its maximum on the grid) with F2 as eq. 4.5 "
        "prints it: sqrt(det(J J^T)) of the 6-row Jacobian, exactly 0 for every fig. 4.2 arm "
        "(rank <= 5), so F2 drops out",
    ),
    "max": (
        "max",
        "yoshikawa",
        "eq. 4.12 as printed, F2 = Yoshikawa's measure of the arm's rank-5 image",
    ),
    "range": (
        "range",
        "yoshikawa",
        "each objective over its range (max - min) on the grid; the min offset is a constant "
        "that changes no ranking and is left out",
    ),
    "raw": ("raw", "yoshikawa", "no normalisation: eq. 4.13 on the SI values"),
}
#: The reading that reproduces most of table 4.7 (issue 29's measurement, results/tadah).
DEFAULT_OBJECTIVE = "max_printed_f2"


def check_objective(name: str) -> str:
    """Validate an :data:`OBJECTIVES` name; raises ValueError naming the allowed ones."""
    if name not in OBJECTIVES:
        raise ValueError(f"objective={name!r} is not allowed: choose one of {list(OBJECTIVES)}")
    return name


def normalisers(F, objective: str = DEFAULT_OBJECTIVE) -> torch.Tensor:
    """The (5,) eq. 4.12 divisors of ``objective`` from the objectives F (M, 5) of a grid.

    Non-finite rows (failed designs) are ignored; no finite row gives ones.
    """
    mode = OBJECTIVES[check_objective(objective)][0]
    F = torch.as_tensor(F, dtype=torch.float64)
    ok = torch.isfinite(F).all(dim=1)
    if mode == "raw" or not ok.any():
        return torch.ones(F.shape[1], dtype=F.dtype)
    if mode == "range":
        return F[ok].amax(dim=0) - F[ok].amin(dim=0)
    return F[ok].abs().amax(dim=0)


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
        raise ValueError(
            f"weights={weights!r} is not allowed: give exactly 5 numbers (w1..w5 "
            f"for F1..F5, eq. 4.13), got {len(w)}"
        )
    for i, x in enumerate(w):
        if not math.isfinite(x) or x < 0:
            raise ValueError(
                f"weights[{i}] (w{i + 1})={x!r} is not allowed: weights must be "
                "finite and >= 0 (the signs of eq. 4.13 are applied for you)"
            )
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
    and ``p_j`` its position (body frame j+1 sits at joint j, ``docs/CONVENTIONS.md``).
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


#: A Jacobian whose ``rank``-th singular value is below this times its largest counts as
#: singular (F2 = 0): float64 forward kinematics leaves ~1e-16 relative round-off.
MANIPULABILITY_RTOL = 1e-9


def arm_rank(nm: int) -> int:
    """Rank of the 6 x Nm Jacobian of a fig. 4.2 arm at a generic configuration.

    Joints 1 and Nm roll about their link's x axis; the Nm - 2 joints between them turn about
    z axes that stay parallel (a rotation about z keeps z), a planar chain that spans at most
    3 of the 6 task directions. Hence ``min(Nm, 2 + min(3, Nm - 2)) = min(Nm, 5)``.
    """
    if nm < 2:
        raise ValueError(f"nm={nm!r} is not allowed: the arm needs nm >= 2 joints")
    return min(nm, 2 + min(3, nm - 2))


def manipulability(J: torch.Tensor, rank: int | None = None) -> torch.Tensor:
    """F2 (eq. 4.5): Yoshikawa's measure of a Jacobian (..., m, n) -> (...).

    The product of the ``rank`` largest singular values (default ``min(m, n)``: then it is
    ``sqrt(det(J J^T))`` when n >= m and ``sqrt(det(J^T J))`` when n < m), and exactly 0 where
    the ``rank``-th singular value is below :data:`MANIPULABILITY_RTOL` times the largest (a
    singular configuration). Pass ``rank=arm_rank(Nm)`` for the arms of fig. 4.2, whose
    6 x Nm Jacobian never has rank 6 (module docstring: eq. 4.5 as printed is 0 for them).
    """
    J = torch.as_tensor(J, dtype=torch.float64)
    m, n = J.shape[-2:]
    r = min(m, n) if rank is None else int(rank)
    if not 1 <= r <= min(m, n):
        raise ValueError(f"rank={rank!r} is not allowed: give 1 <= rank <= {min(m, n)}")
    sv = torch.linalg.svdvals(J)[..., :r]
    singular = sv[..., -1] <= MANIPULABILITY_RTOL * sv[..., 0]
    return torch.where(singular, torch.zeros_like(sv[..., 0]), sv.prod(-1))


def end_effector_error(ee_pos: torch.Tensor, ee_pos_des: torch.Tensor) -> torch.Tensor:
    """Worst end-effector position error [m]; (T+1, N, 3) x2 -> (N,).

    With the end effector of the arm configuration on the reference base this is F3
    (eq. 4.7, module docstring); with the actual one it is the full error ``F3_full``.
    """
    return (ee_pos - ee_pos_des).norm(dim=-1).amax(dim=0)


def generalized_forces(sim, q, u, udot) -> torch.Tensor:
    """Eqs. 4.8 / 4.10 at every sample: ``D(q) udot + C(q, u) u``, (T, N, nv) [N, N m].

    One batched inverse-dynamics launch per sample. Inputs (T, N, nq), (T, N, nv), (T, N, nv).
    """
    q, u, udot = (torch.as_tensor(x, dtype=sim.torch_dtype) for x in (q, u, udot))
    return torch.stack(
        [sim.inverse_dynamics(udot[k], q[k], u[k]).clone() for k in range(q.shape[0])]
    )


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
