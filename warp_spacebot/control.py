"""Controllers: joint-trajectory tracking with a free-floating base, and the sub-mission oracle.

:class:`Oracle` is the reference controller of every space-robot sub-mission (below); the
rest of this docstring is the free-floating joint tracker used by the demo and the coupling
tests.

Joint-trajectory tracking with a free-floating base (the base is not actuated):

A computed-torque controller for the arm alone: the commanded joint acceleration
``a = theta_dd_d + kp (theta_d - theta) + kd (theta_dot_d - theta_dot)`` is realised exactly
with zero base wrench by solving the partitioned equations of motion (eq. 3.2, 3.4)::

    [D_bb  D_bm] [a_b]   [c_b]   [0    ]
    [D_mb  D_mm] [a  ] + [c_m] = [tau_m]

for the base acceleration ``a_b = -D_bb^-1 (c_b + D_bm a)`` and the joint torques
``tau_m = D_mb a_b + D_mm a + c_m``. The base then moves only through dynamic coupling, which
is what the demo and the coupling tests measure. (Ta-DAH's PID of eq. 4.1 is a separate
controller.)
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from warp_spacebot.torch_reference import quat_to_matrix

__all__ = ["free_floating_joint_torques", "track_joint_trajectory", "Oracle", "OracleGains"]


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


def track_joint_trajectory(sim, theta_d, theta_dot_d, theta_dd_d, kp: float = 400.0,
                           kd: float = 40.0):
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


# ---------------------------------------------------------------------------------------------
# The sub-mission oracle: a reference controller through the env's own action interface
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OracleGains:
    """Gains of :class:`Oracle` (ours; time constants in s, fractions of the actuators).

    Attributes:
        brake_fraction: Share of the largest thrust / wheel acceleration the speed profiles
            ``sqrt(2 a d)`` plan to brake with [-] (the rest absorbs disturbances).
        max_speed: Cruise speed of the moving element [m/s].
        max_rate: Cruise rate of the attitude turn [rad/s].
        velocity_time: Time constant of the speed loops [s].
        rate_time: Time constant of the attitude-rate loop [s].
        final_gain: Slope of the speed and rate profiles near the goal [1/s]: the last
            centimetres (and degrees) close exponentially, without chattering.
        funnel: Axial hold-back per metre of lateral error beyond ``funnel_slack`` and per
            radian of axis error [m/m, m/rad]: the moving element approaches an interface
            along its axis.
        funnel_slack: Lateral error the final approach tolerates [m] (half of the 3 mm).
    """

    brake_fraction: float = 0.4
    max_speed: float = 0.4
    max_rate: float = 0.15
    velocity_time: float = 0.6
    rate_time: float = 0.4
    final_gain: float = 1.0
    funnel: tuple[float, float] = (4.0, 0.8)
    funnel_slack: float = 0.0015


class Oracle:
    """The reference controller of every space-robot sub-mission (batched, torch).

    It uses only what the robot knows, its own state and model and the target
    (:meth:`~warp_spacebot.envs.space_robot.SpaceRobotEnv.task_state`), and acts through the
    env's action interface (any ``action_mode``):

    * the arm holds its zero pose (joint servo target 0; in torque mode an inertia-scaled
      PD), so the robot moves as one rigid body;
    * translation: the moving element (end effector, or the carried payload's iSSI) flies a
      rest-to-rest speed profile ``min(v_max, sqrt(2 a d), k d)`` to a way point on
      the target interface's axis that recedes with the lateral and axis errors (a funnel, so
      connections arrive straight and slowly); thrust is ``M (v_des - v) / t_v`` with the
      component across the base-to-centre-of-mass line limited to what the wheels can
      cancel (thrust at the base turns the robot about the system's centre of mass);
    * attitude: the wheels turn the moving element's axis onto the target's goal axis with
      a rate profile ``min(w_max, sqrt(2 alpha phi), k phi)`` on the locked-arm inertia, and cancel
      the thrust's torque about the centre of mass;
    * grasp: the same on the grasp iSSI (approach and latch), then on the pull-out point
      (the env moves the target on after the latch).

    Args:
        env: A :class:`~warp_spacebot.envs.space_robot.SpaceRobotEnv`.
        gains: :class:`OracleGains`.
    """

    def __init__(self, env, gains: OracleGains | None = None):
        self.env = env
        self.gains = gains or OracleGains()
        lim = env.actuators
        self.force, self.wheel = float(lim.base_force), float(lim.base_torque)
        self.mode = env.cfg.action_mode
        self._joint = env.actuators.joint_arrays(env.nm, env.robot_design.joint_limits)

    def __call__(self, obs=None) -> torch.Tensor:
        """Actions (N, nv) for the env's current state (``obs`` is not used)."""
        env, g = self.env, self.gains
        ts = env.task_state()
        state = env.state.to(torch.float64)
        q, u = state[:, :env.nq], state[:, env.nq:]
        env._bodies()
        D = env.sim.mass_matrix(q).to(torch.float64)
        com = env.sim.system_com(q).to(torch.float64)
        mass = D[:, 0, 0]
        inertia = D[:, 3:6, 3:6] - D[:, 3:6, :3] @ torch.linalg.solve(D[:, :3, :3],
                                                                     D[:, :3, 3:6])
        R = quat_to_matrix(q[:, 3:7] / q[:, 3:7].norm(dim=1, keepdim=True))
        Rt = R.transpose(1, 2)
        # rigid-body rates from the momenta: wheel torque and thrust change these directly,
        # without the base-against-payload wobble of the joint servos in the loop
        P, H = env.sim.momentum(q, u)
        P, H = P.to(torch.float64), H.to(torch.float64)
        i_world = R @ inertia @ Rt
        w_sys = torch.linalg.solve(i_world, H.unsqueeze(-1)).squeeze(-1)
        v_rigid = P / mass.unsqueeze(1) + torch.linalg.cross(w_sys, ts["moving"] - com)

        # --- translation: funnel way point and speed profile
        n = ts["target_axis"]
        rel = ts["moving"] - ts["target"]
        axial = (rel * n).sum(1, keepdim=True)
        lateral = (rel - axial * n).norm(dim=1, keepdim=True)
        goal_axis = -n
        cos_phi = (ts["axis"] * goal_axis).sum(1).clamp(-1.0, 1.0)
        phi = torch.acos(cos_phi).unsqueeze(1)
        needs_axis = self._needs_axis()
        hold = (g.funnel[0] * (lateral - g.funnel_slack)
                + g.funnel[1] * phi * needs_axis).clamp(min=0.0)
        hold = torch.minimum(hold, axial.clamp(min=0.0))
        waypoint = ts["target"] + hold * n
        err = waypoint - ts["moving"]
        dist = err.norm(dim=1, keepdim=True)
        direction = err / dist.clamp(min=1e-9)
        # thrust across the base -> COM line turns the robot (thrust acts at the base): keep
        # what the base torque can cancel, and plan the speed with what is left
        r = q[:, :3] - com
        r_len = r.norm(dim=1, keepdim=True).clamp(min=1e-9)
        r_hat = r / r_len
        cap = 0.5 * self.wheel / r_len
        along = (direction * r_hat).sum(1, keepdim=True).abs()
        across = (1.0 - along * along).clamp(min=0.0).sqrt()
        reach = 1.0 / torch.maximum(along / self.force, across / cap).clamp(min=1e-12)
        a_max = g.brake_fraction * torch.minimum(reach, torch.full_like(reach, self.force)) \
            / mass.unsqueeze(1)
        speed = torch.minimum(torch.full_like(dist, g.max_speed),
                              torch.minimum(torch.sqrt(2.0 * a_max * dist),
                                            g.final_gain * dist))
        v_des = direction * speed
        f = mass.unsqueeze(1) * (v_des - v_rigid) / g.velocity_time
        f_par = (f * r_hat).sum(1, keepdim=True) * r_hat
        f_perp = f - f_par
        scale = torch.clamp(cap / f_perp.norm(dim=1, keepdim=True).clamp(min=1e-12), max=1.0)
        f = f_par + f_perp * scale
        f_body = (Rt @ f.unsqueeze(-1)).squeeze(-1)
        over = (f_body.abs().amax(1, keepdim=True) / self.force).clamp(min=1.0)
        f_body = f_body / over  # keep the direction when the thrust saturates
        f = (R @ f_body.unsqueeze(-1)).squeeze(-1)

        # --- attitude: turn the moving axis onto the goal axis, cancel the thrust torque
        axis = torch.linalg.cross(ts["axis"], goal_axis)
        s = axis.norm(dim=1, keepdim=True)
        turn = torch.where(s > 1e-9, axis / s.clamp(min=1e-12), torch.zeros_like(axis))
        if not bool(needs_axis.all()):
            turn = turn * needs_axis
        i_max = torch.linalg.eigvalsh(inertia)[:, -1:]
        alpha = g.brake_fraction * self.wheel / i_max
        rate = torch.minimum(torch.full_like(phi, g.max_rate),
                             torch.minimum(torch.sqrt(2.0 * alpha * phi), g.final_gain * phi))
        w_des = (Rt @ (turn * rate).unsqueeze(-1)).squeeze(-1)
        w = (Rt @ w_sys.unsqueeze(-1)).squeeze(-1)
        torque = (inertia @ ((w_des - w) / g.rate_time).unsqueeze(-1)).squeeze(-1)
        torque = torque - (Rt @ torch.linalg.cross(r, f).unsqueeze(-1)).squeeze(-1)

        act = torch.zeros((env.num_envs, env.nv), dtype=torch.float64)
        act[:, :3] = f_body / self.force
        act[:, 3:6] = torque / self.wheel
        act[:, 6:] = self._arm(q, u, env)
        return act.clamp(-1.0, 1.0).to(env.torch_dtype)

    def _needs_axis(self) -> torch.Tensor:
        """(N, 1) 1.0 where the current requirement includes the moving element's axis."""
        env = self.env
        from warp_spacebot.kernels import space_robot as K

        ip = env.task.ip
        axis = ip[K.I_REQUIREMENT] == 1 or (ip[K.I_REQUIREMENT] == 0 and ip[K.I_POSE] == 1)
        out = torch.full((env.num_envs, 1), float(axis), dtype=torch.float64)
        if ip[K.I_GRASP_PHASE]:
            out[env.phase.cpu() == 0] = 1.0
        return out

    def _arm(self, q: torch.Tensor, u: torch.Tensor, env) -> torch.Tensor:
        """Joint commands that hold the zero pose, in the env's action mode."""
        theta, rate = q[:, 7:], u[:, 6:]
        if self.mode == "joint_position":
            return torch.zeros_like(theta)
        if self.mode == "joint_velocity":
            return -2.0 * theta / torch.as_tensor(self._joint["rate"])
        lim = env.actuators
        env._servo_inertia(env._q_view, env._bodies(), env._arm_inertia_wp,
                           env._free_inertia_wp)
        inertia = env._arm_inertia.to(torch.float64)
        wn, zeta = lim.servo_bandwidth, lim.servo_damping
        acc = -wn * wn * theta - 2.0 * zeta * wn * rate
        tau = (inertia @ acc.unsqueeze(-1)).squeeze(-1)
        return tau / torch.as_tensor(self._joint["torque"])

