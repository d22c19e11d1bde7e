"""A plain vectorised torch implementation of the space-robot dynamics: baseline and oracle.

:class:`TorchReference` evaluates the SAME equations as the generated Warp kernels
(:mod:`warp_spacebot.kernels.articulation`, :mod:`warp_spacebot.kernels.integrators`) with
ordinary batched torch operations over all envs at once. It exists for two reasons:

1. the torch baseline of ``benchmarks/bench_dynamics.py`` (what a straightforward
   "vectorise over envs in torch" implementation costs), and
2. a second, independently written oracle for the tests: spatial 6-vectors and 6x6 spatial
   inertias with ``torch.linalg`` instead of the kernels' unrolled scalar code.

Loops run over bodies and joints (Nm + 1 iterations), never over envs. Every method is
differentiable with torch autograd.

Coordinates (docs/CONVENTIONS.md, MuJoCo's free-joint convention), per env, with nv = 6 + Nm:

* ``q`` (N, 7 + Nm): base position in world [m], base quaternion (x, y, z, w), joint angles
  [rad].
* ``u`` (N, nv): base COM linear velocity in world [m/s], base angular velocity in the BASE
  frame [rad/s], joint rates [rad/s].
* ``tau`` (N, nv): base force in world [N], base torque about its COM in the base frame
  [N m], joint torques [N m].

Spatial algebra: world-frame vectors about one reference point O, the base centre of mass at
the current instant. A twist is ``(w, v)`` (angular velocity, velocity of the body point at O),
a wrench ``(n, f)`` (moment about O, force), both stored as (N, 6) tensors in that order. A
body's spatial inertia about O is ``[[J, [h]x], [[h]x^T, m 1]]`` with ``h = m c`` its first
moment and ``J = R diag(I) R^T - m [c]x [c]x``.

* Forward kinematics: ``R_j = R_{j-1} Rot_axis(theta_j)``, ``r_j = r_{j-1} + R_{j-1} o_j``;
  joint j's motion subspace is ``S_j = (a_j, r_j x a_j)`` with ``a_j`` its world axis.
* Generalized inertia (composite rigid bodies, eq. 3.2):
  ``D_ik = S_i^T Ic_{max(b(i), b(k))} S_k`` with ``Ic_b`` the summed inertia of bodies b..Nm;
  the base columns are ``(0, e_k)`` (linear) and ``(R0 e_k, 0)`` (angular).
* Bias and inverse dynamics (recursive Newton-Euler): ``A_0 = (R0 wdot_b, a_0 - w0 x v0)``,
  ``A_j = A_{j-1} + S_j udot_j + V_j x S_j u_j``, ``F_j = I_j A_j + V_j x* I_j V_j``, summed
  from the tip; ``tau = (f_0, R0^T n_0, S_j . F_j)``.
* Forward dynamics (eq. 3.7): ``udot = D^-1 (tau - C u)`` by Cholesky.
* RK4: ``dq/dt = (v, 0.5 quat (x) (w_b, 0), theta_dot)``, quaternion renormalised after the
  step only (the dynamics normalise it for the rotation matrix).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

__all__ = ["TorchReference", "quat_to_matrix", "skew"]


def skew(v: torch.Tensor) -> torch.Tensor:
    """Cross-product matrices (..., 3, 3) of vectors (..., 3): ``skew(a) @ b = a x b``."""
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], dim=-1).reshape(*v.shape[:-1], 3, 3)


def quat_to_matrix(quat: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) in (x, y, z, w) order.

    The quaternion is normalised first, as the kernels do.
    """
    x, y, z, w = (quat / quat.norm(dim=-1, keepdim=True)).unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - z * w),
            2 * (x * z + y * w),
            2 * (x * y + z * w),
            1 - 2 * (x * x + z * z),
            2 * (y * z - x * w),
            2 * (x * z - y * w),
            2 * (y * z + x * w),
            1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(*quat.shape[:-1], 3, 3)


def _axis_rotation(axis: int, theta: torch.Tensor) -> torch.Tensor:
    """Elementary rotations (N, 3, 3) by angles ``theta`` (N,) about body axis 0, 1 or 2."""
    c, s = torch.cos(theta), torch.sin(theta)
    o, i = torch.zeros_like(c), torch.ones_like(c)
    if axis == 0:
        m = [i, o, o, o, c, -s, o, s, c]
    elif axis == 1:
        m = [c, o, s, o, i, o, -s, o, c]
    else:
        m = [c, -s, o, s, c, o, o, o, i]
    return torch.stack(m, dim=-1).reshape(*theta.shape, 3, 3)


def _cross_motion(V: torch.Tensor, X: torch.Tensor) -> torch.Tensor:
    """Spatial motion cross product ``V x X`` of twists (N, 6)."""
    w, v = V[:, :3], V[:, 3:]
    xw, xv = X[:, :3], X[:, 3:]
    return torch.cat(
        [torch.linalg.cross(w, xw), torch.linalg.cross(w, xv) + torch.linalg.cross(v, xw)], dim=-1
    )


def _cross_force(V: torch.Tensor, F: torch.Tensor) -> torch.Tensor:
    """Spatial force cross product ``V x* F`` of a twist and a wrench (N, 6)."""
    w, v = V[:, :3], V[:, 3:]
    n, f = F[:, :3], F[:, 3:]
    return torch.cat(
        [torch.linalg.cross(w, n) + torch.linalg.cross(v, f), torch.linalg.cross(w, f)], dim=-1
    )


def _matvec(M: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    return (M @ x.unsqueeze(-1)).squeeze(-1)


class TorchReference:
    """Batched floating-base dynamics in torch, the same model as ``SpaceRobotSim``.

    Args:
        props: Body properties as returned by
            :meth:`warp_spacebot.sim.SpaceRobotSim.body_properties`: ``mass`` (N, nb) [kg],
            ``com`` (N, nb, 3) [m] in the body frame, ``inertia`` (N, nb, 3) principal moments
            about the COM along the body axes [kg m^2], ``joint_offset`` (N, Nm, 3) joint j in
            its parent's frame [m], ``joint_axis`` (Nm,) axis index of each joint.
        dt: RK4 step [s].
        dtype: Torch dtype of every computation (default: that of ``props["mass"]``).

    The tensors in ``props`` may require grad: every output then back-propagates into them.
    """

    def __init__(
        self, props: Mapping[str, torch.Tensor], dt: float = 0.01, dtype: torch.dtype | None = None
    ):
        dtype = props["mass"].dtype if dtype is None else dtype
        self.dtype = dtype
        self.dt = float(dt)
        self.mass = props["mass"].to(dtype)
        self.com = props["com"].to(dtype)
        self.inertia = props["inertia"].to(dtype)
        self.joint_offset = props["joint_offset"].to(dtype)
        self.joint_axis = [int(a) for a in props["joint_axis"]]
        self.num_envs, self.num_bodies = self.mass.shape
        self.nm = self.num_bodies - 1
        self.nq, self.nv = 7 + self.nm, 6 + self.nm
        if len(self.joint_axis) != self.nm or self.joint_offset.shape[1] != self.nm:
            raise ValueError(
                f"props hold {self.num_bodies} bodies but {len(self.joint_axis)} joint axes and "
                f"{self.joint_offset.shape[1]} joint offsets: expected Nm = {self.nm} of each"
            )

    @classmethod
    def from_sim(cls, sim, dtype: torch.dtype | None = None) -> TorchReference:
        """The reference model of a :class:`~warp_spacebot.sim.SpaceRobotSim` (same bodies, dt)."""
        return cls(sim.body_properties(), dt=sim.dt, dtype=dtype or sim.torch_dtype)

    # ------------------------------------------------------------------ kinematics
    def kinematics(self, q: torch.Tensor) -> dict[str, list[torch.Tensor]]:
        """Forward kinematics about O (the base COM) in world axes.

        Returns:
            Lists over bodies 0..Nm: ``R`` (N, 3, 3) body rotations, ``r`` (N, 3) body frame
            origins relative to O [m], ``S`` (N, 6) joint motion subspaces (index 0, the base,
            is None), ``I`` (N, 6, 6) spatial inertias about O.
        """
        R0 = quat_to_matrix(q[:, 3:7])
        Rs, rs, Ss, Is = [R0], [torch.zeros_like(q[:, :3])], [None], []
        for j in range(1, self.nm + 1):
            axis = self.joint_axis[j - 1]
            r = rs[-1] + _matvec(Rs[-1], self.joint_offset[:, j - 1])
            R = Rs[-1] @ _axis_rotation(axis, q[:, 6 + j])
            a = R[:, :, axis]
            Rs.append(R)
            rs.append(r)
            Ss.append(torch.cat([a, torch.linalg.cross(r, a)], dim=-1))
        eye = torch.eye(3, dtype=q.dtype, device=q.device)
        for b in range(self.num_bodies):
            m = self.mass[:, b, None, None]
            c = rs[b] + _matvec(Rs[b], self.com[:, b])
            sc = skew(c)
            J = Rs[b] @ torch.diag_embed(self.inertia[:, b]) @ Rs[b].transpose(-1, -2) - m * sc @ sc
            sh = m * sc
            Is.append(
                torch.cat(
                    [
                        torch.cat([J, sh], dim=-1),
                        torch.cat([sh.transpose(-1, -2), m * eye], dim=-1),
                    ],
                    dim=-2,
                )
            )
        return {"R": Rs, "r": rs, "S": Ss, "I": Is}

    def _subspace(self, kin) -> torch.Tensor:
        """Motion subspace of every generalized velocity, (N, 6, nv), twists about O."""
        R0 = kin["R"][0]
        N = R0.shape[0]
        zero = torch.zeros((N, 3, 3), dtype=R0.dtype, device=R0.device)
        eye = torch.eye(3, dtype=R0.dtype, device=R0.device).expand(N, 3, 3)
        base = torch.cat([torch.cat([zero, R0], dim=-1), torch.cat([eye, zero], dim=-1)], dim=-2)
        return torch.cat([base] + [S.unsqueeze(-1) for S in kin["S"][1:]], dim=-1)

    def mass_matrix(self, q: torch.Tensor) -> torch.Tensor:
        """Generalized inertia ``D(q)`` (N, nv, nv) by composite rigid bodies."""
        return self._mass_matrix_from(self.kinematics(q))

    def inverse_dynamics(
        self, q: torch.Tensor, u: torch.Tensor, udot: torch.Tensor, kin=None
    ) -> torch.Tensor:
        """``tau = D udot + C u`` (eq. 3.2) by recursive Newton-Euler, (N, nv)."""
        kin = self.kinematics(q) if kin is None else kin
        R0 = kin["R"][0]
        w0 = _matvec(R0, u[:, 3:6])
        v0 = u[:, 0:3]
        V = [torch.cat([w0, v0], dim=-1)]
        A = [
            torch.cat(
                [_matvec(R0, udot[:, 3:6]), udot[:, 0:3] - torch.linalg.cross(w0, v0)], dim=-1
            )
        ]
        for j in range(1, self.nm + 1):
            S = kin["S"][j]
            qd, qdd = u[:, 5 + j, None], udot[:, 5 + j, None]
            V.append(V[-1] + S * qd)
            A.append(A[-1] + S * qdd + _cross_motion(V[-1], S * qd))
        F = [_matvec(I, a) + _cross_force(v, _matvec(I, v)) for I, v, a in zip(kin["I"], V, A)]  # noqa: E741
        for j in range(self.nm - 1, -1, -1):
            F[j] = F[j] + F[j + 1]
        joints = [(kin["S"][j] * F[j]).sum(-1, keepdim=True) for j in range(1, self.nm + 1)]
        base_torque = _matvec(R0.transpose(-1, -2), F[0][:, :3])
        return torch.cat([F[0][:, 3:], base_torque, *joints], dim=-1)

    def bias_forces(self, q: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Velocity-product forces ``C(q, u) u``, (N, nv)."""
        return self.inverse_dynamics(q, u, torch.zeros_like(u))

    def forward_dynamics(self, q: torch.Tensor, u: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        """``udot = D^-1 (tau - C u)`` (eq. 3.7), (N, nv), Cholesky solve."""
        kin = self.kinematics(q)
        bias = self.inverse_dynamics(q, u, torch.zeros_like(u), kin=kin)
        D = self._mass_matrix_from(kin)
        L = torch.linalg.cholesky(D)
        return torch.cholesky_solve((tau - bias).unsqueeze(-1), L).squeeze(-1)

    def _mass_matrix_from(self, kin) -> torch.Tensor:
        S = self._subspace(kin)
        composite = [kin["I"][-1]]
        for b in range(self.nm - 1, -1, -1):
            composite.append(composite[-1] + kin["I"][b])
        composite.reverse()  # composite[b] = sum_{k >= b} I_k
        body_of = [0] * 6 + list(range(1, self.nm + 1))  # body moved by each velocity
        F = torch.stack(
            [_matvec(composite[body_of[k]], S[:, :, k]) for k in range(self.nv)], dim=-1
        )  # (N, 6, nv): Ic_{b(k)} S_k
        full = S.transpose(-1, -2) @ F  # (i, k) = S_i . Ic_{b(k)} S_k
        # For i <= k, b(i) <= b(k), so the upper triangle uses the right composite.
        return torch.triu(full) + torch.triu(full, 1).transpose(-1, -2)

    # ------------------------------------------------------------------ integration
    @staticmethod
    def state_derivative(q: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """``dq/dt`` (N, nq): base velocity, ``0.5 quat (x) (w_body, 0)``, joint rates."""
        qv, qw = q[:, 3:6], q[:, 6:7]
        w = u[:, 3:6]
        dvec = 0.5 * (qw * w + torch.linalg.cross(qv, w))
        dw = -0.5 * (qv * w).sum(-1, keepdim=True)
        return torch.cat([u[:, 0:3], dvec, dw, u[:, 6:]], dim=-1)

    def step(
        self, q: torch.Tensor, u: torch.Tensor, tau: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One classic RK4 step of ``dt`` under ``tau`` held constant; returns ``(q', u')``."""
        dt, h = self.dt, 0.5 * self.dt
        k1u, k1q = self.forward_dynamics(q, u, tau), self.state_derivative(q, u)
        q1, u1 = q + h * k1q, u + h * k1u
        k2u, k2q = self.forward_dynamics(q1, u1, tau), self.state_derivative(q1, u1)
        q2, u2 = q + h * k2q, u + h * k2u
        k3u, k3q = self.forward_dynamics(q2, u2, tau), self.state_derivative(q2, u2)
        q3, u3 = q + dt * k3q, u + dt * k3u
        k4u, k4q = self.forward_dynamics(q3, u3, tau), self.state_derivative(q3, u3)
        qs = q + (dt / 6.0) * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
        un = u + (dt / 6.0) * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
        quat = qs[:, 3:7] / qs[:, 3:7].norm(dim=-1, keepdim=True)
        return torch.cat([qs[:, :3], quat, qs[:, 7:]], dim=-1), un

    def rollout(
        self, q: torch.Tensor, u: torch.Tensor, taus: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Step through ``taus`` (T, N, nv); returns ``q_traj`` (T+1, N, nq), ``u_traj``.

        The initial state comes first, as in :meth:`SpaceRobotSim.rollout`.
        """
        qs, us = [q], [u]
        for tau in taus:
            q, u = self.step(q, u, tau)
            qs.append(q)
            us.append(u)
        return torch.stack(qs), torch.stack(us)
