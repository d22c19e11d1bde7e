"""The sub-mission oracles: reference controllers through the env's own action interface.

:class:`Oracle` flies every space-robot sub-mission with the arm locked (rigid-body pose
control, routes of :func:`~warp_spacebot.control.planner.plan_route` around the telescope);
:class:`ArmOracle` does the arm tasks (``-arm``: the arm moves, the base is held);
:func:`reference_controller` picks the task's one. Frames and state layout:
``docs/CONVENTIONS.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from warp_spacebot.control.planner import plan_route
from warp_spacebot.torch_reference import quat_to_matrix
from warp_spacebot.validation import check_field

__all__ = ["Oracle", "OracleGains", "ArmOracle", "ArmOracleGains", "reference_controller"]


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
        turn_tolerance: Axis error at which a route's turn node is left [deg] (the rest of
            the turn is done on the next leg).
        cross_plan: Share of the wheel torque the speed profile assumes cancels the torque
            of thrust across the base-to-centre-of-mass line [-].
        cross_max: Largest share of the wheel torque that cross thrust may take when the
            attitude loop leaves it unused [-] (never less than ``cross_plan``). The attitude
            loop has priority: a share fixed at 0.75 starved it (relocate-payload and fine
            manipulation stopped settling), one fixed at 0.5 left PM relocate-payload short of
            time (its approach lies across that line).
    """

    brake_fraction: float = 0.55
    max_speed: float = 0.4
    max_rate: float = 0.15
    velocity_time: float = 0.6
    rate_time: float = 0.4
    final_gain: float = 1.0
    funnel: tuple[float, float] = (4.0, 0.8)
    funnel_slack: float = 0.0015
    turn_tolerance: float = 10.0
    cross_plan: float = 0.6
    cross_max: float = 0.9

    def __post_init__(self) -> None:
        check_field(self, "cross_plan", 0.0 < self.cross_plan <= 1.0, "a share in (0, 1]")
        check_field(
            self,
            "cross_max",
            self.cross_plan <= self.cross_max <= 1.0,
            f"a share in [cross_plan={self.cross_plan}, 1]",
        )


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
      component across the base-to-centre-of-mass line limited to what the wheel torque that
      the attitude loop leaves can cancel (thrust at the base turns the robot about the
      system's centre of mass);
    * attitude: the wheels turn the moving element's axis onto the target's goal axis (and,
      where the sub-mission hands an attitude on,
      :attr:`~warp_spacebot.envs.space_robot.task.TaskGeometry.end_rot`, the roll about it
      that the next sub-mission approaches in) about the axis of the error, with a rate profile
      ``min(w_max, sqrt(2 alpha phi), k phi)`` on the locked-arm inertia, and cancel the
      thrust's torque about the centre of mass;
    * grasp: the same on the grasp iSSI (approach and latch), then on the pull-out point
      (the env moves the target on after the latch);
    * a route: where a relocation's straight way from the episode's start to the target is
      blocked (a whole mission's relocation with the payload, from the transport satellite
      to the hub), it flies way points of :func:`plan_route`, planned once per episode with
      the env's own collision test on the robot's own design row (the robot knows the
      telescope's geometry and its own body).

    Args:
        env: A :class:`~warp_spacebot.envs.space_robot.SpaceRobotEnv`.
        gains: :class:`OracleGains`.
        plan: Plan routes around obstacles (above); ``False``: always fly straight.
    """

    def __init__(self, env, gains: OracleGains | None = None, plan: bool = True):
        self.env = env
        self.gains = gains or OracleGains()
        lim = env.actuators
        self.force, self.wheel = float(lim.base_force), float(lim.base_torque)
        self.mode = env.cfg.action_mode
        self._joint = env.actuators.joint_arrays(env.nm, env.robot_design.joint_limits)
        self.plan = plan
        self.routes: list[list[tuple[np.ndarray, bool]]] = [[] for _ in range(env.num_envs)]
        self._planned = torch.zeros(env.num_envs, dtype=torch.bool)
        end = env.task.end_rot
        self._end_rot = None if end is None else torch.as_tensor(end, dtype=torch.float64)

    def __call__(self, obs=None) -> torch.Tensor:
        """Actions (N, nv) for the env's current state (``obs`` is not used)."""
        env, g = self.env, self.gains
        ts = env.task_state()
        state = env.state.to(torch.float64)
        q, u = state[:, : env.nq], state[:, env.nq :]
        env._bodies()
        D = env.sim.mass_matrix(q).to(torch.float64)
        com = env.sim.system_com(q).to(torch.float64)
        mass = D[:, 0, 0]
        inertia = D[:, 3:6, 3:6] - D[:, 3:6, :3] @ torch.linalg.solve(D[:, :3, :3], D[:, :3, 3:6])
        R = quat_to_matrix(q[:, 3:7] / q[:, 3:7].norm(dim=1, keepdim=True))
        Rt = R.transpose(1, 2)
        # rigid-body rates from the momenta: wheel torque and thrust change these directly,
        # without the base-against-payload wobble of the joint servos in the loop
        P, H = env.sim.momentum(q, u)
        P, H = P.to(torch.float64), H.to(torch.float64)
        i_world = R @ inertia @ Rt
        w_sys = torch.linalg.solve(i_world, H.unsqueeze(-1)).squeeze(-1)
        v_rigid = P / mass.unsqueeze(1) + torch.linalg.cross(w_sys, ts["moving"] - com)

        if self.plan:
            self._update_routes(ts)
        target = ts["target"].clone()
        routed = torch.zeros(env.num_envs, 1, dtype=torch.float64)
        hold_attitude = torch.zeros(env.num_envs, 1, dtype=torch.float64)
        if any(self.routes):
            state = env.state.to(torch.float64)
            env._bodies()
            com_now = env.sim.system_com(state[:, : env.nq]).to(torch.float64)
        for i, route in enumerate(self.routes):
            # a way point is the centre of mass's, passed within 0.3 m; where the leg after
            # it may turn (the last leg, to the goal, always flies in the goal attitude) the
            # robot turns in place there and leaves once turned, as the route was planned
            while route:
                near = float(np.linalg.norm(com_now[i].numpy() - route[0][0])) < 0.3
                turn_next = len(route) == 1 or route[1][1]
                if not near or (turn_next and not self._turned(ts, i)):
                    break
                route.pop(0)
            if route:
                target[i] = torch.as_tensor(route[0][0]) + (ts["moving"][i] - com_now[i])
                routed[i] = 1.0
                hold_attitude[i] = float(not route[0][1] and not (near and turn_next))

        # --- translation: funnel way point and speed profile
        n = ts["target_axis"]
        rel = ts["moving"] - target
        axial = (rel * n).sum(1, keepdim=True)
        lateral = (rel - axial * n).norm(dim=1, keepdim=True)
        turn, phi = self._attitude_error(ts)
        needs_axis = self._needs_axis()
        hold = (g.funnel[0] * (lateral - g.funnel_slack) + g.funnel[1] * phi * needs_axis).clamp(
            min=0.0
        )
        hold = torch.minimum(hold, axial.clamp(min=0.0)) * (1.0 - routed)
        waypoint = target + hold * n
        err = waypoint - ts["moving"]
        dist = err.norm(dim=1, keepdim=True)
        direction = err / dist.clamp(min=1e-9)
        # --- attitude (first: it has priority on the wheels): turn onto the end attitude
        turn = turn * needs_axis * (1.0 - hold_attitude)
        i_max = torch.linalg.eigvalsh(inertia)[:, -1:]
        alpha = g.brake_fraction * self.wheel / i_max
        rate = torch.minimum(
            torch.full_like(phi, g.max_rate),
            torch.minimum(torch.sqrt(2.0 * alpha * phi), g.final_gain * phi),
        )
        w_des = (Rt @ (turn * rate).unsqueeze(-1)).squeeze(-1)
        w = (Rt @ w_sys.unsqueeze(-1)).squeeze(-1)
        torque = (inertia @ ((w_des - w) / g.rate_time).unsqueeze(-1)).squeeze(-1)
        # --- translation thrust. Thrust across the base -> COM line turns the robot (thrust
        # acts at the base): keep what the wheel torque the attitude loop leaves can cancel,
        # at least the cross_plan share, and plan the speed with that share
        r = q[:, :3] - com
        r_len = r.norm(dim=1, keepdim=True).clamp(min=1e-9)
        r_hat = r / r_len
        cap = g.cross_plan * self.wheel / r_len
        spare = (self.wheel - torque.abs().amax(1, keepdim=True)).clamp(
            min=0.0, max=g.cross_max * self.wheel
        )
        cap_now = torch.maximum(cap, spare / r_len)
        along = (direction * r_hat).sum(1, keepdim=True).abs()
        across = (1.0 - along * along).clamp(min=0.0).sqrt()
        reach = 1.0 / torch.maximum(along / self.force, across / cap).clamp(min=1e-12)
        a_max = (
            g.brake_fraction
            * torch.minimum(reach, torch.full_like(reach, self.force))
            / mass.unsqueeze(1)
        )
        speed = torch.minimum(
            torch.full_like(dist, g.max_speed),
            torch.minimum(torch.sqrt(2.0 * a_max * dist), g.final_gain * dist),
        )
        v_des = direction * speed
        f = mass.unsqueeze(1) * (v_des - v_rigid) / g.velocity_time
        f_par = (f * r_hat).sum(1, keepdim=True) * r_hat
        f_perp = f - f_par
        scale = torch.clamp(cap_now / f_perp.norm(dim=1, keepdim=True).clamp(min=1e-12), max=1.0)
        f = f_par + f_perp * scale
        f_body = (Rt @ f.unsqueeze(-1)).squeeze(-1)
        over = (f_body.abs().amax(1, keepdim=True) / self.force).clamp(min=1.0)
        f_body = f_body / over  # keep the direction when the thrust saturates
        f = (R @ f_body.unsqueeze(-1)).squeeze(-1)
        # the wheels cancel the thrust's torque about the centre of mass
        torque = torque - (Rt @ torch.linalg.cross(r, f).unsqueeze(-1)).squeeze(-1)

        act = torch.zeros((env.num_envs, env.nv), dtype=torch.float64)
        act[:, :3] = f_body / self.force
        act[:, 3:6] = torque / self.wheel
        act[:, 6:] = self._arm(q, u, env)
        return act.clamp(-1.0, 1.0).to(env.torch_dtype)

    def _turned(self, ts: dict[str, torch.Tensor], i: int) -> bool:
        """The moving element's axis is within ``gains.turn_tolerance`` of its goal axis."""
        cos = float((ts["axis"][i] * -ts["target_axis"][i]).sum())
        return cos > np.cos(np.radians(self.gains.turn_tolerance))

    def _update_routes(self, ts: dict[str, torch.Tensor]) -> None:
        """Plan a route for every env that has just started an episode (or a grasp's pull)
        and whose straight way to the target is blocked."""
        env = self.env
        from warp_spacebot.kernels import space_robot as K

        if env.task.ip[K.I_REQUIREMENT] != K.REQ_MOVE_WITHIN:
            return  # connections and pulls start at their stand-off: no route to plan
        fresh = env.episode_length_buf.cpu() == 0
        self._planned &= ~fresh
        todo = (~self._planned).nonzero().squeeze(-1).tolist()
        if not todo:
            return
        state = env.state.to(torch.float64)
        env._bodies()
        com = env.sim.system_com(state[:, : env.nq]).to(torch.float64)
        rows = env.design  # each robot plans with its own body (an ORCHID design differs)
        held = env.payload_pose.to("cpu", torch.float64)  # and its payload where it is held
        for i in todo:
            self.routes[i] = plan_route(
                env,
                ts["moving"][i].numpy(),
                ts["target"][i].numpy(),
                com[i].numpy(),
                ts["ee_pose"][i].numpy(),
                ts["axis"][i].numpy(),
                -ts["target_axis"][i].numpy(),
                bool(ts["attached"][i]),
                goal_rot=None if self._end_rot is None else self._end_rot.numpy(),
                design=rows[i],
                payload_pose=held[i] if bool(ts["attached"][i]) else None,
            )
            self._planned[i] = True

    def _attitude_error(self, ts: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """The attitude turn still to go: ``(N, 3)`` unit axis (world frame) and ``(N, 1)``
        angle [rad]. With an end attitude (``env.task.end_rot``) the rotation vector from the
        end effector's attitude to it; else the smallest turn of the moving element's axis
        onto the goal axis (the roll about it is free: a full attitude would turn the robot
        further than the requirement asks)."""
        if self._end_rot is None:
            phi = torch.acos((ts["axis"] * -ts["target_axis"]).sum(1).clamp(-1.0, 1.0))
            axis = torch.linalg.cross(ts["axis"], -ts["target_axis"])
        else:
            quat = ts["ee_pose"][:, 3:]
            ee_rot = quat_to_matrix(quat / quat.norm(dim=1, keepdim=True))
            err = (self._end_rot @ ee_rot.transpose(1, 2)).numpy()
            axis = torch.as_tensor(Rotation.from_matrix(err).as_rotvec())
            phi = axis.norm(dim=1)
        s = axis.norm(dim=1, keepdim=True)
        turn = torch.where(s > 1e-9, axis / s.clamp(min=1e-12), torch.zeros_like(axis))
        return turn, phi.unsqueeze(1)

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
        env._servo_inertia(env._q_view, env._bodies(), env._arm_inertia_wp, env._free_inertia_wp)
        inertia = env._arm_inertia.to(torch.float64)
        wn, zeta = lim.servo_bandwidth, lim.servo_damping
        acc = -wn * wn * theta - 2.0 * zeta * wn * rate
        tau = (inertia @ acc.unsqueeze(-1)).squeeze(-1)
        return tau / torch.as_tensor(self._joint["torque"])


@dataclass(frozen=True)
class ArmOracleGains:
    """Gains of :class:`ArmOracle` (ours).

    Attributes:
        joint_rate: Largest rate of the joint references [rad/s] (the base's wheels and
            thrusters must hold the reaction of the arm's motion).
        joint_accel: Largest acceleration of the joint references [rad/s^2].
        reaction_share: Share of the thrust and of the wheel torque the reaction of the
            references' acceleration (``D_bm a``, base held) may take [-]; the acceleration
            is lowered to it (a heavy payload moves slowly).
        feedforward: Share of that reaction the base's actuators cancel ahead [-].
        base_bandwidth: Natural frequency of the base's position and attitude hold [rad/s].
        base_damping: Its damping ratio [-].
        iterations: Damped-least-squares steps of the inverse kinematics per control step.
        ik_damping: Damping of the least squares [m] (``lambda`` of ``J^T (J J^T + lambda^2
            I)^-1``).
        ik_step: Largest joint change of one inverse-kinematics step [rad].
        final_gain: Slope of the joint references' approach to the solution [1/s]: the last
            part closes exponentially, so the moving element arrives slowly.
        track_distance: Within this distance of the target the inverse kinematics use the
            base's actual pose, farther out its held start pose [m].
    """

    joint_rate: float = 0.2
    joint_accel: float = 0.2
    reaction_share: float = 0.05
    feedforward: float = 1.0
    base_bandwidth: float = 3.0
    base_damping: float = 1.0
    iterations: int = 3
    ik_damping: float = 0.01
    ik_step: float = 0.2
    final_gain: float = 1.0
    track_distance: float = 0.03

    def __post_init__(self) -> None:
        check_field(self, "joint_rate", self.joint_rate > 0, "a rate > 0 [rad/s]")
        check_field(self, "base_bandwidth", self.base_bandwidth > 0, "a frequency > 0 [rad/s]")
        check_field(self, "iterations", self.iterations >= 1, "an int >= 1")


class ArmOracle:
    """Reference controller of the arm tasks (``space-robot/<mission>/<sub-mission>-arm``):
    the arm does the motion, the base is held (batched, torch).

    * arm: resolved-rate control with the base held still: each control step, a few
      damped-least-squares steps of the inverse kinematics (numerical Jacobian of the moving
      element's position and axis; the roll about the axis is free, as in the requirement;
      in the null space pulled toward table 3.3's goal pose), warm-started from the last
      solution, give the joint angles that put the moving element on its target with the
      base where it is; the joint references move toward them on a straight line in joint
      space with a rest-to-rest speed profile (at most ``joint_rate``, an acceleration whose
      base reaction ``D_bm a`` takes at most ``reaction_share`` of the thrust and of the
      wheel torque) and are the joint servo's position targets;
    * base: the wheels and the thrusters hold the base at its start pose
      (:attr:`~warp_spacebot.envs.space_robot.SpaceRobotEnv.start_pose`): a PD of bandwidth
      ``base_bandwidth`` on the base's inertia with the joints free, plus the arm's reaction
      ``D_bm a + c_b`` fed forward (free-floating computed torque on the base);
    * grasp: the same on the grasp iSSI, then on the pull-out point (the env moves the target
      on after the latch).

    Uses the robot's own state and model and the target
    (:meth:`~warp_spacebot.envs.space_robot.SpaceRobotEnv.task_state`); needs
    ``action_mode="joint_position"``.
    """

    def __init__(self, env, gains: ArmOracleGains | None = None):
        if env.cfg.action_mode != "joint_position":
            raise ValueError(
                f"ArmOracle needs action_mode='joint_position', got {env.cfg.action_mode!r}"
            )
        from warp_spacebot.kernels import space_robot as K
        from warp_spacebot.sim import SpaceRobotSim

        self.env = env
        self.gains = gains or ArmOracleGains()
        lim = env.actuators
        self.force, self.wheel = float(lim.base_force), float(lim.base_torque)
        n, nm = env.num_envs, env.nm
        self._fk = SpaceRobotSim(env.robot_design, num_envs=n * (nm + 1), dtype="float64")
        self._rows = None
        fp = env.task.fp
        self._conn = torch.as_tensor(fp[K.P_CONN_E : K.P_CONN_E + 3], dtype=torch.float64)
        self._conn_n = torch.as_tensor(fp[K.P_CONN_N_E : K.P_CONN_N_E + 3], dtype=torch.float64)
        self._moving_payload = bool(env.task.ip[K.I_MOVING])
        self._grasp = bool(env.task.ip[K.I_GRASP_PHASE])
        self.reference = torch.zeros(n, nm, dtype=torch.float64)
        self.solution = torch.zeros(n, nm, dtype=torch.float64)
        self.speed = torch.zeros(n, 1, dtype=torch.float64)
        self._phase = torch.zeros(n, dtype=env.phase.dtype)

    def _moving(self, q: torch.Tensor, payload: torch.Tensor, rel: torch.Tensor):
        """Moving element position (B, 3) and axis (B, 3) of poses ``q`` (B, nq); ``payload``
        (B,) bool: the payload's iSSI (at ``rel`` (B, 7) in the end-effector frame)."""
        ee = self._fk.end_effector_pose(q).to(torch.float64)
        R = quat_to_matrix(ee[:, 3:])
        prot = R @ quat_to_matrix(rel[:, 3:])
        r = (R @ rel[:, :3].unsqueeze(-1)).squeeze(-1) + prot @ self._conn
        sel = payload.unsqueeze(1)
        p = ee[:, :3] + torch.where(sel, r, torch.zeros_like(r))
        axis = torch.where(sel, prot @ self._conn_n, R[:, :, 0])
        return p, axis

    def __call__(self, obs=None) -> torch.Tensor:
        """Actions (N, nv) for the env's current state (``obs`` is not used)."""
        env, g = self.env, self.gains
        n, nm = env.num_envs, env.nm
        ts = env.task_state()
        state = env.state.to("cpu", torch.float64)
        q, u = state[:, : env.nq], state[:, env.nq :]
        phase = env.phase.cpu().clone()
        fresh = env.episode_length_buf.cpu() == 0
        # a latch (grasp phase 0 -> 1) starts the pull from rest where the arm is
        latched = (phase != self._phase) & ~fresh
        self._phase = phase
        self.reference[fresh | latched] = q[fresh | latched, 7:]
        self.speed[fresh | latched] = 0.0
        rows = env.design.to("cpu", torch.float64)
        if self._rows is None or not torch.equal(self._rows, rows):
            self._fk.set_design_vector(rows.repeat_interleave(nm + 1, dim=0))
            self._rows = rows.clone()

        # --- inverse kinematics of the goal with the base where it is (it is held),
        # warm-started from the last solution (at an episode's start the table's goal pose)
        target, goal_axis = ts["target"].to(torch.float64), -ts["target_axis"].to(torch.float64)
        goal0 = torch.as_tensor(env.task.arm_goal_joints, dtype=torch.float64)
        self.solution[fresh] = goal0 + (q[fresh, 7:] - q[fresh, 7:])
        payload = torch.full((n,), self._moving_payload)
        if self._grasp:
            payload &= env.phase.cpu().bool()
        rel = env.payload_pose.to("cpu", torch.float64)
        payload_b = payload.repeat_interleave(nm + 1)
        rel_b = rel.repeat_interleave(nm + 1, dim=0)
        # the base pose the kinematics assume: the held start pose far from the target (the
        # arm then does not chase the base's deviation: with a heavy payload that loop would
        # take more than the wheels have), the actual pose near it (for the last millimetres)
        near = (ts["target"] - ts["moving"]).norm(dim=1, keepdim=True) < g.track_distance
        q_ik = torch.where(near, q, torch.cat([env.start_pose[:, :7], q[:, 7:]], dim=1))
        eps = 1e-6
        theta = self.solution.clone()
        eye = torch.eye(6, dtype=torch.float64)
        pert = torch.cat([torch.zeros(1, nm), eps * torch.eye(nm)], 0).to(torch.float64)
        for _ in range(g.iterations):
            qb = q_ik.repeat_interleave(nm + 1, dim=0).clone()
            qb[:, 7:] = (theta.unsqueeze(1) + pert.unsqueeze(0)).reshape(-1, nm)
            p, a = self._moving(qb, payload_b, rel_b)
            p, a = p.reshape(n, nm + 1, 3), a.reshape(n, nm + 1, 3)
            p0, a0 = p[:, 0], a[:, 0]
            jp = (p[:, 1:] - p0.unsqueeze(1)) / eps
            da = (a[:, 1:] - a0.unsqueeze(1)) / eps
            ja = torch.linalg.cross(a0.unsqueeze(1).expand(-1, nm, -1), da)
            J = torch.cat([jp, ja], dim=2).transpose(1, 2)  # (N, 6, Nm)
            err = torch.cat([target - p0, torch.linalg.cross(a0, goal_axis)], dim=1)
            A = J @ J.transpose(1, 2) + g.ik_damping**2 * eye
            pinv = J.transpose(1, 2) @ torch.linalg.inv(A)  # (N, Nm, 6)
            step = (pinv @ err.unsqueeze(-1)).squeeze(-1)
            # in the (near) null space: back toward the table's goal pose (the two roll
            # joints, nearly aligned, would otherwise wander as the base moves)
            null = torch.eye(nm, dtype=torch.float64) - pinv @ J
            step = step + (null @ (goal0 - theta).unsqueeze(-1)).squeeze(-1)
            big = (step.abs().amax(1, keepdim=True) / g.ik_step).clamp(min=1.0)
            theta = theta + step / big
        self.solution = theta
        # --- joint references: a straight line in joint space to the solution, on a
        # rest-to-rest speed profile whose acceleration the base's actuators can react
        env._bodies()
        D = env.sim.mass_matrix(q.to(env.device, env.torch_dtype)).to("cpu", torch.float64)
        c = env.sim.bias_forces(
            q.to(env.device, env.torch_dtype), u.to(env.device, env.torch_dtype)
        ).to("cpu", torch.float64)
        dt = env.cfg.control_period
        gap = theta - self.reference
        size = gap.abs().amax(1, keepdim=True).clamp(min=1e-12)
        direction = gap / size
        wrench = (D[:, :6, 6:] @ direction.unsqueeze(-1)).squeeze(-1).abs()
        alpha = g.reaction_share * torch.minimum(
            self.force / wrench[:, :3].amax(1, keepdim=True).clamp(min=1e-12),
            self.wheel / wrench[:, 3:].amax(1, keepdim=True).clamp(min=1e-12),
        ).clamp(max=g.joint_accel)
        want = torch.minimum(
            torch.full_like(size, g.joint_rate),
            torch.minimum(torch.sqrt(2.0 * alpha * size), g.final_gain * size),
        )
        before = self.speed.clone()
        self.speed = self.speed + (want - self.speed).clamp(-alpha * dt, alpha * dt)
        self.speed = self.speed.clamp(min=0.0)
        ref_accel = direction * (self.speed - before) / dt
        self.reference = self.reference + gap * (self.speed * dt / size).clamp(max=1.0)

        # --- base hold: a PD to the start pose with the
        # arm's reaction D_bm a_m + c_b fed forward (a_m: the references' acceleration, which
        # the joint servo follows)
        a_m = ref_accel * g.feedforward
        R = quat_to_matrix(q[:, 3:7])
        Rt = R.transpose(1, 2)
        start = env.start_pose
        wn, zeta = g.base_bandwidth, g.base_damping
        r_err = quat_to_matrix(start[:, 3:7]) @ Rt
        rotvec = torch.as_tensor(Rotation.from_matrix(r_err.numpy()).as_rotvec())
        a_b = torch.cat(
            [
                wn * wn * (start[:, :3] - q[:, :3]) - 2.0 * zeta * wn * u[:, :3],
                wn * wn * (Rt @ rotvec.unsqueeze(-1)).squeeze(-1) - 2.0 * zeta * wn * u[:, 3:6],
            ],
            dim=1,
        )
        # the PD on the base's inertia with the joints free (D_bb - D_bm D_mm^-1 D_mb: what
        # the base's actuators move within a control step, the joint servos' torques being
        # far below what holding a payload against the base would take; the locked robot's
        # inertia rings), each axis group alone
        lam = D[:, :6, :6] - D[:, :6, 6:] @ torch.linalg.solve(D[:, 6:, 6:], D[:, 6:, :6])
        pd = (lam @ a_b.unsqueeze(-1)).squeeze(-1)
        wrench = pd + (D[:, :6, 6:] @ a_m.unsqueeze(-1)).squeeze(-1) + c[:, :6]
        f_body = (Rt @ wrench[:, :3].unsqueeze(-1)).squeeze(-1)
        torque = wrench[:, 3:]

        act = torch.zeros((n, env.nv), dtype=torch.float64)
        act[:, :3] = f_body / self.force
        act[:, 3:6] = torque / self.wheel
        act[:, 6:] = self.reference / env.cfg.joint_target_range
        return act.clamp(-1.0, 1.0).to(env.torch_dtype)


def reference_controller(env):
    """The task's reference controller: :class:`ArmOracle` for the arm tasks (``start="arm"``,
    the ``-arm`` variants: the arm moves, the base is held), else :class:`Oracle`."""
    return ArmOracle(env) if env.cfg.start == "arm" else Oracle(env)
