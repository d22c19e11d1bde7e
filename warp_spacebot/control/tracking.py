"""Joint-trajectory tracking with a free-floating base (the base is not actuated).

Used by the demo and the coupling tests. A computed-torque controller for the arm alone: the
commanded joint acceleration ``a = theta_dd_d + kp (theta_d - theta) + kd (theta_dot_d -
theta_dot)`` is realised exactly with zero base wrench by solving the partitioned equations of
motion (eq. 3.2, 3.4)::

    [D_bb  D_bm] [a_b]   [c_b]   [0    ]
    [D_mb  D_mm] [a  ] + [c_m] = [tau_m]

for the base acceleration ``a_b = -D_bb^-1 (c_b + D_bm a)`` and the joint torques
``tau_m = D_mb a_b + D_mm a + c_m``. The base then moves only through dynamic coupling, which
is what the demo and the coupling tests measure. (Ta-DAH's PID of eq. 4.1 is a separate
controller.)
"""

from __future__ import annotations

import torch

__all__ = ["free_floating_joint_torques", "track_joint_trajectory"]


def free_floating_joint_torques(sim, joint_acc: torch.Tensor) -> torch.Tensor:
    """Generalized forces (N, nv) with zero base wrench that give joint accelerations ``joint_acc``.

    Args:
        sim: A :class:`~warp_spacebot.sim.SpaceRobotSim` at the current state.
        joint_acc: Desired joint accelerations (N, Nm) [rad/s^2].
    """
    D = sim.mass_matrix()
    c = sim.bias_forces()
    Dbb, Dbm, Dmb, Dmm = D[:, :6, :6], D[:, :6, 6:], D[:, 6:, :6], D[:, 6:, 6:]
    a = joint_acc.to(D.dtype).unsqueeze(-1)
    a_b = -torch.linalg.solve(Dbb, c[:, :6].unsqueeze(-1) + Dbm @ a)
    tau = torch.zeros_like(c)
    tau[:, 6:] = (Dmb @ a_b + Dmm @ a).squeeze(-1) + c[:, 6:]
    return tau


def track_joint_trajectory(
    sim, theta_d, theta_dot_d, theta_dd_d, kp: float = 400.0, kd: float = 40.0
):
    """Drive every env's arm along a joint trajectory with the base free-floating.

    Args:
        sim: The simulator, at the start state.
        theta_d, theta_dot_d, theta_dd_d: Desired joint angles [rad], rates [rad/s] and
            accelerations [rad/s^2], (T+1, Nm) shared by all envs or (T+1, N, Nm).
        kp: Joint position gain [1/s^2]; kd: joint rate gain [1/s].

    Returns:
        ``(q_traj, u_traj, tau_traj)``: (T+1, N, nq), (T+1, N, nv) and (T, N, nv).
    """

    def per_env(x):
        x = torch.as_tensor(x, dtype=sim.torch_dtype, device=sim.torch_device)
        return x.unsqueeze(1).expand(-1, sim.num_envs, -1) if x.ndim == 2 else x

    th, thd, thdd = per_env(theta_d), per_env(theta_dot_d), per_env(theta_dd_d)
    steps = th.shape[0] - 1
    q, u = sim.state()
    qs, us, taus = [q.clone()], [u.clone()], []
    for k in range(steps):
        acc = thdd[k] + kp * (th[k] - q[:, 7:]) + kd * (thd[k] - u[:, 6:])
        tau = free_floating_joint_torques(sim, acc)
        sim.step(tau)
        qs.append(q.clone())
        us.append(u.clone())
        taus.append(tau)
    return torch.stack(qs), torch.stack(us), torch.stack(taus)
