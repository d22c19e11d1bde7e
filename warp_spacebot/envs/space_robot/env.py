"""The batched space-robot env, :class:`SpaceRobotEnv` (the family's docstring describes its
state, design, observation, action, reward, requirements and starts:
:mod:`warp_spacebot.envs.space_robot`).

The env's methods are split by concern: this module builds the env, steps it and reads it;
:mod:`~warp_spacebot.envs.space_robot.starts` places the robots at reset and checks
collisions; :mod:`~warp_spacebot.envs.space_robot.differentiable` holds the taped transition
and observation (ORCHID's hooks).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import warp as wp

from warp_spacebot.envs.base import FAULT_KEY, FAULT_LOG_KEY, BatchedEnv
from warp_spacebot.envs.space_robot.config import SpaceRobotConfig
from warp_spacebot.envs.space_robot.differentiable import DifferentiableMixin
from warp_spacebot.envs.space_robot.starts import (
    CURRICULUM_STEPS,
    CURRICULUM_THRESHOLD,
    CURRICULUM_WINDOW,
    StartsMixin,
)
from warp_spacebot.envs.space_robot.task import (
    FeasibilityBound,
    build_task,
    episode_steps,
    feasibility_bound,
    obstacle_bound,
)
from warp_spacebot.kernels import space_robot as K
from warp_spacebot.sim import DesignLayout, SpaceRobotSim
from warp_spacebot.torch_reference import quat_to_matrix

__all__ = ["SpaceRobotEnv"]

_EVENTS = ("success", "collision", "actuator_limit", "time_limit", "nonfinite")


class _Call:
    """A recorded-command stand-in: ``launch()`` calls a Python function (the base class
    calls ``self._observe_cmd.launch()`` after resets and ``set_state``)."""

    def __init__(self, fn: Callable[[], None]):
        self.launch = fn


def _relative_names(nm: int) -> tuple[str, ...]:
    xyz = ("x", "y", "z")
    return (
        tuple(f"error_{c}" for c in xyz)
        + tuple(f"error_dir_{c}" for c in xyz)
        + tuple(f"goal_axis_{c}" for c in xyz)
        + tuple(f"axis_{c}" for c in xyz)
        + tuple(f"R{r}{c}" for c in (0, 1) for r in range(3))
        + tuple(f"v_{c}" for c in xyz)
        + tuple(f"w_{c}" for c in xyz)
        + tuple(f"v_moving_{c}" for c in xyz)
        + tuple(f"sin_theta{j + 1}" for j in range(nm))
        + tuple(f"cos_theta{j + 1}" for j in range(nm))
        + tuple(f"dtheta{j + 1}" for j in range(nm))
        + ("attached", "phase")
    )


class SpaceRobotEnv(StartsMixin, DifferentiableMixin, BatchedEnv):
    """Batched free-flying space robot on one assembly sub-mission (module docstring).

    Attributes (besides :class:`BatchedEnv`'s):
        sim: The :class:`~warp_spacebot.sim.SpaceRobotSim` whose kernels and body
            properties the env uses (its own state arrays are not used).
        nm, nq, nv: Joint count and state widths.
        actuators: The resolved :class:`~warp_spacebot.design.ActuatorLimits`.
        feasibility: The sub-mission's
            :class:`~warp_spacebot.envs.space_robot.task.FeasibilityBound`.
        episode_time: Time limit [s] (``max_episode_length * control period``).
        attached: ``(N,)`` int32 view, 1 where the payload is rigidly attached.
        phase: ``(N,)`` int32 view, 1 once a grasp sub-mission has latched (0 before).
        nonfinite_count: Number of env-steps that produced a non-finite state so far.
        start_collisions: Reset placements that still collided after the retries so far.
        episode_return: ``(N,)`` float32 return of the running episode.
        completed_returns: Returns of the episodes finished since the last
            :meth:`pop_completed_returns` (a deque of floats, the latest 100 000).
        episode_ends: The end cause of the last 100 finished episodes, by name of
            ``("success", "collision", "actuator_limit", "time_limit", "nonfinite")``.
    """

    cfg_class = SpaceRobotConfig
    #: A state entry above this [m, m/s, rad/s] is a blown-up integration (the kernels'
    #: ``DIVERGED`` on the speeds; ORCHID drops re-simulated steps past it).
    diverged_speed = 1.0e4

    def __init__(self, cfg: SpaceRobotConfig | None = None, **overrides: Any) -> None:
        cfg = (
            SpaceRobotConfig(**overrides)
            if cfg is None
            else (dataclasses.replace(cfg, **overrides) if overrides else cfg)
        )
        if not isinstance(cfg, SpaceRobotConfig):
            raise TypeError(f"SpaceRobotEnv needs a SpaceRobotConfig, got {type(cfg).__name__}")
        self.robot_design = cfg.resolved_design()
        self.nm = self.robot_design.nm
        if cfg.action_mode != "torque" and self.nm > int(K.SERVO_JOINTS):
            raise ValueError(
                f"action_mode={cfg.action_mode!r} is not allowed for a {self.nm}-joint arm: the "
                f"joint servo drives at most {int(K.SERVO_JOINTS)} joints; allowed: "
                "action_mode='torque', or a shorter arm"
            )
        self.nq, self.nv = 7 + self.nm, 6 + self.nm
        self.layout = DesignLayout(self.nm)
        self.actuators = cfg.resolved_actuators()
        self._joint = self.actuators.joint_arrays(self.nm, self.robot_design.joint_limits)
        self.task = build_task(cfg, self.robot_design)
        self.feasibility: FeasibilityBound = feasibility_bound(
            cfg, self.robot_design, self.task, self.actuators
        )
        if cfg.max_episode_steps is None:
            cfg = dataclasses.replace(
                cfg, max_episode_steps=episode_steps(self.feasibility, cfg.control_period)
            )
            self.task.ip[K.I_MAX_STEPS] = cfg.max_episode_steps
        self.episode_time = cfg.max_episode_steps * cfg.control_period
        if cfg.check_feasibility and self.episode_time < self.feasibility.total:
            raise ValueError(
                f"SpaceRobotConfig: {cfg.mission}/{cfg.sub_mission} cannot be completed in "
                f"max_episode_steps={cfg.max_episode_steps} x {cfg.control_period:g} s = "
                f"{self.episode_time:.1f} s: the feasibility bound is "
                f"{self.feasibility.describe()}; allowed: at least "
                f"{math.ceil(self.feasibility.total / cfg.control_period)} steps (or "
                "check_feasibility=False)"
            )
        n = self.nv
        self.state_names = (
            ("x", "y", "z", "qx", "qy", "qz", "qw")
            + tuple(f"theta{j + 1}" for j in range(self.nm))
            + ("vx", "vy", "vz", "wx", "wy", "wz")
            + tuple(f"dtheta{j + 1}" for j in range(self.nm))
        )
        self.design_names = tuple(self.layout.names())
        if cfg.observation == "thesis":
            self.observation_names = (
                ("x", "y", "z", "alpha", "beta", "gamma")
                + self.state_names[7 : self.nq]
                + self.state_names[self.nq :]
                + (
                    "payload_x",
                    "payload_y",
                    "payload_z",
                    "payload_alpha",
                    "payload_beta",
                    "payload_gamma",
                    "payload_sx",
                    "payload_sy",
                    "payload_sz",
                    "payload_mass",
                )
            )
            assert len(self.observation_names) == 2 * n + 10
        else:
            self.observation_names = _relative_names(self.nm)
        self.reward_terms = K.REWARD_TERMS if cfg.reward == "thesis" else K.PROGRESS_TERMS
        self.nonfinite_count = 0
        self.start_collisions = 0
        self.completed_returns: collections.deque[float] = collections.deque(maxlen=100_000)
        self.episode_ends: collections.deque[str] = collections.deque(maxlen=100)
        self._curriculum_level = 0
        self._curriculum_window: list[bool] = []
        super().__init__(cfg)

    # ------------------------------------------------------------------ BatchedEnv hooks
    def _make_spaces(self):
        obs = gym.spaces.Box(-np.inf, np.inf, (len(self.observation_names),), np.float32)
        act = gym.spaces.Box(-1.0, 1.0, (self.nv,), np.float32)
        return obs, act

    def default_design(self) -> np.ndarray:
        """The config's design packed in :class:`DesignLayout` order, payload columns 0."""
        empty = type(self.robot_design.payload)()
        return self.layout.pack(self.robot_design.replace(payload=empty))

    def design_row(self, entries: Mapping[str, float]) -> torch.Tensor:
        """Env 0's design row ``(8 + Nm,)`` with the named entries replaced (e.g. an ORCHID
        design ``{"l2": 0.3, "m_sc": 40.0}``), for ``reset(design=row)``.

        Raises:
            ValueError: A name that is not one of :attr:`design_names`.
        """
        bad = [k for k in entries if k not in self.design_names]
        if bad:
            raise ValueError(
                f"design entries {bad} are not allowed: choose among {list(self.design_names)}"
            )
        row = self.design[0].clone()
        for name, value in entries.items():
            row[self.design_names.index(name)] = float(value)
        return row

    def initial_state_bounds(self):
        """Unused (resets place the robot from the sub-mission, see the module docstring)."""
        z = np.zeros(self.state_dim)
        return z, z

    def _validate_design(self, design: torch.Tensor) -> None:
        """The rules of :class:`RobotDesign`: base dims and mass > 0, lengths and payload
        entries >= 0, ``l_1 = 0``; every entry finite."""
        lay = self.layout
        for col, name in enumerate(self.design_names):
            v = design[:, col]
            if col < 4:
                bad, rule = ~(torch.isfinite(v) & (v > 0)), "finite values > 0"
            elif col == lay.link_lengths.start:
                bad, rule = ~(v == 0), "0 (joints 1 and 2 share the shoulder, fig. 4.2)"
            else:
                bad, rule = ~(torch.isfinite(v) & (v >= 0)), "finite values >= 0"
            if bool(bad.any()):
                row = int(bad.nonzero()[0])
                raise ValueError(
                    f"SpaceRobotEnv design column {name!r} got {float(v[row])!r} "
                    f"in row {row}; allowed: {rule}"
                )

    def _build_launches(self) -> None:
        cfg, n, S, dev = self.cfg, self.num_envs, self.dtype, self.device
        self.sim = SpaceRobotSim(
            self.robot_design, num_envs=n, device=dev, dt=cfg.dt, dtype=cfg.dtype
        )
        self._kin = self.sim.kernels
        self._q_view = wp.from_torch(self._state[:, : self.nq], dtype=S)
        self._u_view = wp.from_torch(self._state[:, self.nq :], dtype=S)
        self._tau_wp = wp.zeros((n, self.nv), dtype=S, device=dev)
        # ping-pong substep buffers: the env's own state is written back only if finite
        self._qa, self._ua = (
            wp.zeros((n, self.nq), dtype=S, device=dev),
            wp.zeros((n, self.nv), dtype=S, device=dev),
        )
        self._qb, self._ub = wp.zeros_like(self._qa), wp.zeros_like(self._ua)
        self._flags_wp, self._flags = self._alloc((n,), wp.int32)
        self._bad_wp, self._bad = self._alloc((n,), wp.int32)
        self._arm_inertia_wp, self._arm_inertia = self._alloc((n, self.nm, self.nm), S)
        self._free_inertia_wp, self._free_inertia = self._alloc((n, self.nm), S)
        self._accel_wp = wp.zeros((n, self.nm), dtype=S, device=dev)
        self._mass_matrix = wp.zeros((n, self.nv, self.nv), dtype=S, device=dev)
        tf = wp.types.transformation(S)
        self._body_pose = wp.zeros((n, self.nm + 1), dtype=tf, device=dev)
        self._ee_pose = wp.zeros(n, dtype=tf, device=dev)
        self._ee_vel = wp.zeros(n, dtype=wp.types.vector(6, S), device=dev)
        self._attached_wp, self.attached = self._alloc((n,), wp.int32)
        self._phase_wp, self.phase = self._alloc((n,), wp.int32)
        self._attach_req_wp, self._attach_req = self._alloc((n,), wp.int32)
        # the carried payload's pose in the end-effector frame (set at the latch, identity
        # for a payload held in its nominal grasp): position (N, 3) [m], quaternion (N, 4)
        self._payload_p = torch.zeros((n, 3), dtype=self.torch_dtype, device=dev)
        self._payload_q = torch.zeros((n, 4), dtype=self.torch_dtype, device=dev)
        self._payload_q[:, 3] = 1.0
        self._payload_p_wp = wp.from_torch(self._payload_p, dtype=wp.types.vector(3, S))
        self._payload_q_wp = wp.from_torch(self._payload_q, dtype=wp.types.quaternion(S))
        self._truncated_wp, self._truncated_k = self._alloc((n,), wp.bool)
        self._events_wp, self._events = self._alloc((n, len(_EVENTS)), wp.int32)
        self._tobs_wp, self._tobs = self._alloc((n, 6), wp.float32)
        self._progress_wp, self._progress = self._alloc((n, 3), wp.float32)
        self._hit_wp, self._hit = self._alloc((n,), wp.int32)
        self._task_params = K.task_params(self.task.fp, self.task.ip, S)
        scales = cfg.thesis_reward if cfg.reward == "thesis" else cfg.progress_reward
        self._scales = wp.array(scales.as_array(), dtype=wp.float32, device=dev)
        lim = self.actuators
        servo = [
            lim.servo_bandwidth,
            lim.servo_damping,
            max(lim.rate_time_constant, cfg.dt),
            lim.brake_fraction,
        ]
        self._mode = K.ACTION_MODES[cfg.action_mode]
        self._act = K.actuator_params(
            {
                "base_limits": self._const([lim.base_force, lim.base_torque]),
                "joint_torque": self._const(self._joint["torque"]),
                "joint_rate": self._const(self._joint["rate"]),
                "joint_limit": self._const(self._joint["limit"]),
                "target_range": self._const(np.full(self.nm, cfg.joint_target_range)),
                "servo_params": self._const(servo),
            },
            self._mode,
            int(lim.servo),
            S,
        )
        v3, m33 = wp.types.vector(3, S), wp.types.matrix((3, 3), S)
        obs = self.task.obstacles
        self._obstacles = K.obstacle_set(
            wp.array([o[0] for o in obs], dtype=wp.int32, device=dev),
            wp.array([o[1] for o in obs], dtype=v3, device=dev),
            wp.array([o[2] for o in obs], dtype=m33, device=dev),
            wp.array([o[3] for o in obs], dtype=v3, device=dev),
            wp.array([obstacle_bound(o) for o in obs], dtype=S, device=dev),
            S,
        )
        self._steps_wp = wp.from_torch(self.episode_length_buf, dtype=wp.int64)
        self.episode_return = torch.zeros(n, dtype=torch.float32, device=dev)
        self._gen = torch.Generator(device="cpu")
        self._design_dirty = True
        self._observe_cmd = _Call(self._observe)
        self._pool = self._start_pool() if cfg.start == "shell" else None
        self._start_q = torch.zeros((n, self.nq), dtype=torch.float64)
        self._start_q[:, 6] = 1.0

    # ------------------------------------------------------------------ internals
    def _bodies(self) -> list[wp.array]:
        if self._design_dirty:
            self.sim.set_design_vector(self._design)
            # the payload's mass where the latch holds it (the sim's own mass matrix and
            # momentum read these arrays too)
            b = self.sim._bodies
            b["com"], b["inertia"] = self._placed_payload(
                self._design_wp, b, self._payload_p_wp, self._payload_q_wp
            )
            host = self.task.fp.copy()
            host[K.P_REACH] = self._reach_of(self._design)  # broad phase of the new designs
            self._task_params = K.task_params(host, self.task.ip, self.dtype)
            self._design_dirty = False
        return self.sim.body_arrays()

    def _placed_payload(
        self, design: wp.array, bodies: dict, rel_p: wp.array, rel_q: wp.array
    ) -> tuple[wp.array, wp.array]:
        """Fresh ``(com, inertia)`` arrays of ``bodies`` (:meth:`SpaceRobotSim.compute_bodies`)
        with each row's payload at its latched pose ``rel_p`` / ``rel_q`` in the end-effector
        frame (:func:`K.place_payload`; unchanged where it sits at the nominal grasp);
        ``inertia`` has a row more, the last body's products of inertia, so the env's sim
        reports (N, Nm + 2) inertia rows."""
        b, rg = design.shape[0], design.requires_grad
        com = wp.zeros_like(bodies["com"], requires_grad=rg)
        # one row more: the last body's products of inertia (read by the generated dynamics)
        inertia = wp.zeros(
            (b, self.nm + 2), dtype=bodies["inertia"].dtype, device=self.device, requires_grad=rg
        )
        wp.launch(
            K.place_payload,
            dim=(b, self.nm + 1),
            inputs=[
                self.nm,
                design,
                bodies["ee_offset"],
                bodies["mass"],
                bodies["com"],
                bodies["inertia"],
                rel_p,
                rel_q,
            ],
            outputs=[com, inertia],
            device=self.device,
        )
        return com, inertia

    def _payload_arrays(
        self, b: int, context: torch.Tensor | None = None
    ) -> tuple[wp.array, wp.array]:
        """The payload poses of a batch of ``b`` rows: those a :meth:`step_context` row
        carries (columns 2:9, the transition's own :attr:`payload_pose`); without them the
        env's own (:attr:`payload_pose`) for a batch of ``num_envs`` (its own envs), else the
        nominal grasp."""
        if context is not None and context.shape[-1] >= len(self.context_names):
            return self._pose_arrays(torch.as_tensor(context)[:, 2:9])
        if b == self.num_envs:
            return self._payload_p_wp, self._payload_q_wp
        return self._identity_payload(b)

    def _pose_arrays(self, pose: torch.Tensor) -> tuple[wp.array, wp.array]:
        """Payload poses ``pose`` (m, 7) [position, quaternion xyzw] as the kernels take them
        (fresh arrays in the env dtype)."""
        S = self.dtype
        pose = pose.to(self.device, self.torch_dtype)
        return (
            wp.from_torch(pose[:, :3].contiguous(), dtype=wp.types.vector(3, S)),
            wp.from_torch(pose[:, 3:].contiguous(), dtype=wp.types.quaternion(S)),
        )

    def _identity_payload(self, m: int) -> tuple[wp.array, wp.array]:
        """Payload poses (m,) at the nominal grasp (identity), as the kernels take them."""
        S = self.dtype
        q = np.zeros((m, 4))
        q[:, 3] = 1.0
        return (
            wp.zeros(m, dtype=wp.types.vector(3, S), device=self.device),
            wp.array(q, dtype=wp.types.quaternion(S), device=self.device),
        )

    @property
    def payload_pose(self) -> torch.Tensor:
        """The carried payload's pose in the end-effector frame (N, 7): position [m] and
        quaternion xyzw. The latch sets it to where the stowed payload is in that frame at
        that instant (the payload does not move when it is attached); identity (the nominal
        grasp) after a reset. The payload frame in world is the end-effector frame times this
        pose; the requirement, the collision geometry and the dynamics' payload mass use it."""
        return torch.cat([self._payload_p, self._payload_q], dim=1).clone()

    def set_payload_pose(self, pose: Any, env_ids=None) -> None:
        """Set :attr:`payload_pose` ((N, 7), or (len(env_ids), 7)): e.g. carry a grasp's latch
        into the next sub-mission
        (:class:`~warp_spacebot.control.mission_runner.MissionRunner`). The quaternion is
        normalised.

        Raises:
            ValueError: Wrong shape, a non-finite entry or a zero quaternion.
        """
        ids = torch.arange(self.num_envs) if env_ids is None else torch.as_tensor(env_ids)
        p = torch.as_tensor(pose, dtype=torch.float64).reshape(-1, 7)
        if p.shape[0] != ids.numel() or not bool(torch.isfinite(p).all()):
            raise ValueError(
                f"pose of shape {tuple(p.shape)} is not allowed: give ({ids.numel()}, 7) "
                "finite rows [x, y, z, qx, qy, qz, qw]"
            )
        norm = torch.linalg.vector_norm(p[:, 3:], dim=1, keepdim=True)
        if bool((norm < 1e-6).any()):
            raise ValueError("pose has a zero quaternion; allowed: a unit quaternion xyzw")
        ids = ids.to(self.device)
        self._payload_p[ids] = p[:, :3].to(self.device, self.torch_dtype)
        self._payload_q[ids] = (p[:, 3:] / norm).to(self.device, self.torch_dtype)
        self._design_dirty = True
        self._observe()

    def set_state(self, states: Any, env_ids=None, payload_pose: Any = None) -> None:
        """As :meth:`BatchedEnv.set_state` (:attr:`state_names` layout, which holds no latch
        pose); ``payload_pose`` ``(M, 7)``: also set those envs' :attr:`payload_pose`, so a
        state saved with its pose (``state`` and ``payload_pose``, or a
        :meth:`step_context` row's columns 2:9) restores the payload where the latch held
        it; default: the envs keep the pose they have."""
        super().set_state(states, env_ids)
        if payload_pose is not None:
            self.set_payload_pose(payload_pose, env_ids)

    def _kinematics(self, q: wp.array, u: wp.array, bodies: list[wp.array]) -> None:
        wp.launch(
            self._kin.kinematics_kernel,
            dim=self.num_envs,
            inputs=[q, u, *bodies],
            outputs=[self._body_pose, self._ee_pose, self._ee_vel],
            device=self.device,
        )

    def _observe(self) -> None:
        self._kinematics(self._q_view, self._u_view, self._bodies())
        wp.launch(
            K.observe,
            dim=self.num_envs,
            inputs=[
                self._q_view,
                self._u_view,
                self._ee_pose,
                self._ee_vel,
                self._attached_wp,
                self._payload_p_wp,
                self._payload_q_wp,
                self._phase_wp,
                self._task_params,
                self.nm,
            ],
            outputs=[self._obs_wp, self._tobs_wp, self._progress_wp],
            device=self.device,
        )

    def _servo_inertia(
        self, q: wp.array, props: list[wp.array], arm: wp.array, free: wp.array
    ) -> None:
        """The joint servo's model for this control step, from ``q`` (B, nq): the arm's
        inertia with the base free into ``arm`` (B, Nm, Nm) (a kernel, differentiable on a
        tape), and each joint's inertia with everything else free,
        ``1 / (arm^-1)_jj``, into ``free`` (B, Nm) [kg m^2] (torque mode's rate window; not
        differentiated)."""
        b, rg = q.shape[0], q.requires_grad or props[0].requires_grad
        D = (
            self._mass_matrix
            if (b == self.num_envs and not rg)
            else wp.zeros(
                (b, self.nv, self.nv), dtype=self.dtype, device=self.device, requires_grad=rg
            )
        )
        wp.launch(
            self._kin.mass_matrix_kernel,
            dim=b,
            inputs=[q, *props[:4]],
            outputs=[D],
            device=self.device,
        )
        wp.launch(
            K.arm_inertia, dim=(b, self.nm, self.nm), inputs=[D], outputs=[arm], device=self.device
        )
        m = wp.to_torch(arm).detach()
        torch.reciprocal(torch.diagonal(torch.linalg.inv(m), dim1=1, dim2=2), out=wp.to_torch(free))

    def _actuate(
        self,
        q: wp.array,
        u: wp.array,
        action: wp.array,
        arm: wp.array,
        free: wp.array,
        accel: wp.array,
        tau: wp.array,
    ) -> None:
        """Actuators of one substep: in the target modes :func:`K.servo_accelerations`
        writes the servo's joint accelerations ``accel`` (N, Nm), then :func:`K.actuate`
        forms ``tau`` (N, nv) from them (in torque mode from the commands alone)."""
        if self._mode != int(K.ACTION_TORQUE):
            wp.launch(
                K.servo_accelerations,
                dim=(q.shape[0], self.nm),
                inputs=[q, u, action, arm, self._act],
                outputs=[accel],
                device=self.device,
            )
        wp.launch(
            K.actuate,
            dim=q.shape[0],
            inputs=[q, u, action, arm, free, accel, self._act, self.nm],
            outputs=[tau],
            device=self.device,
        )

    def seed(self, seed: int) -> None:
        """Re-seed the Warp RNG streams (design sampling) and the reset generator."""
        super().seed(seed)
        if hasattr(self, "_gen"):
            self._gen.manual_seed(int(seed))

    def set_design(self, design: Any, env_ids=None) -> None:
        """As :meth:`BatchedEnv.set_design`; the payload columns are the env's (reset)."""
        super().set_design(design, env_ids)
        self._design_dirty = True

    def _payload_columns(self, attached: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """The payload columns of a design row (4,) and their values when the sub-mission's
        payload is ``attached`` (its mass and size), else 0."""
        lay, t = self.layout, self.task
        if attached:
            vals = torch.tensor(
                [t.payload_mass, *t.payload_size], dtype=self.torch_dtype, device=self.device
            )
        else:
            vals = torch.zeros(4, dtype=self.torch_dtype, device=self.device)
        cols = torch.tensor(
            [lay.payload_mass, *range(lay.payload_size.start, lay.payload_size.stop)],
            device=self.device,
        )
        return cols, vals

    def _set_payload_columns(self, ids: torch.Tensor, attached: bool) -> None:
        cols, vals = self._payload_columns(attached)
        if bool((self._design[ids.unsqueeze(1), cols] != vals).any()):
            self._design[ids.unsqueeze(1), cols] = vals  # the body properties are recomputed
            self._design_dirty = True

    def _attach(self, ids: torch.Tensor) -> None:
        """Attach the payload in ``ids``: design columns, then ``u+ = D_new^-1 D_old u-`` (a
        perfectly inelastic capture of a payload at rest, which conserves momentum). The
        payload's mass sits where the payload is (the pose the kernel stored at the latch,
        :attr:`payload_pose`)."""
        q = self._state[:, : self.nq].clone()
        d_old = self.sim.mass_matrix(q)[ids].clone()
        self._design_dirty = True
        self._set_payload_columns(ids, True)
        self._bodies()
        d_new = self.sim.mass_matrix(q)[ids]
        u = self._state[ids, self.nq :]
        u_new = torch.linalg.solve(d_new, (d_old @ u.unsqueeze(-1))).squeeze(-1)
        self._state[ids, self.nq :] = u_new
        self._observe()

    def _track_episodes(
        self, done: torch.Tensor, events: torch.Tensor, deviated: torch.Tensor | None = None
    ) -> dict[str, float]:
        """End causes of the finished episodes, the curriculum, and their logs (``deviated``:
        where a deviation bound ended the episode, cause ``"deviation"``)."""
        if bool(done.any()):
            ev = events[done]
            dev = [False] * int(done.sum()) if deviated is None else deviated[done].tolist()
            for row, off in zip(ev.tolist(), dev, strict=True):
                # a collision outranks success (as the kernel's honest success does)
                cause = next(
                    (name for name, flag in zip(_EVENTS, row, strict=True) if flag), "time_limit"
                )
                if row[0] and row[1]:
                    cause = "collision"
                if off and not row[1] and not row[4]:
                    cause = "deviation"
                self.episode_ends.append(cause)
                if self.cfg.curriculum:
                    self._curriculum_window.append(cause == "success")
            if self.cfg.curriculum and len(self._curriculum_window) >= CURRICULUM_WINDOW:
                rate = float(np.mean(self._curriculum_window))
                if rate >= CURRICULUM_THRESHOLD and self._curriculum_level < CURRICULUM_STEPS:
                    self._curriculum_level += 1
                self._curriculum_window.clear()
        ends = list(self.episode_ends)
        causes = _EVENTS + (("deviation",) if deviated is not None else ())
        log = {
            f"/episode_end/{name}": (ends.count(name) / len(ends) if ends else 0.0)
            for name in causes
        }
        log["/curriculum/radius"] = self.start_radius
        return log

    # ------------------------------------------------------------------ public API
    def step(self, actions: torch.Tensor):
        """Advance every env by one control step (no reset; the adapters autoreset).

        Returns:
            ``(observations, reward (N,) float32, terminated (N,) bool, truncated (N,) bool,
            extras)``. ``extras["log"]``: per-term means ``"/reward/<term>"``, the end causes
            of the last 100 episodes ``"/episode_end/<cause>"``, ``"/curriculum/radius"`` and
            the flagged envs ``"/env/nonfinite"``; ``extras["nonfinite"]``: (N,) bool (the
            base class's fault rule: a NaN / inf action or state, or a diverged step);
            ``extras["events"]``: (N, 5) bool (success, collision, actuator_limit,
            time_limit, nonfinite).

        Raises:
            ValueError: ``actions`` is not numeric or has the wrong shape.
        """
        # the base class's fault rule: bad input is an error, a NaN / inf row is flagged
        # (the kernel then keeps that env's state, zeroes its reward and ends its episode)
        a, bad_action = self._sanitize_actions(actions)
        self._action.copy_(a)
        n, dev = self.num_envs, self.device
        bodies = self._bodies()
        self._servo_inertia(self._q_view, bodies, self._arm_inertia_wp, self._free_inertia_wp)
        q, u = self._q_view, self._u_view
        self._bad.copy_(bad_action.to(torch.int32))
        for s in range(self.cfg.substeps):
            qn, un = (self._qa, self._ua) if s % 2 == 0 else (self._qb, self._ub)
            self._actuate(
                q,
                u,
                self._action_wp,
                self._arm_inertia_wp,
                self._free_inertia_wp,
                self._accel_wp,
                self._tau_wp,
            )
            wp.launch(
                self._kin.rk4_step_kernel,
                dim=n,
                inputs=[q, u, self._tau_wp, *bodies[:4], self.sim.dt],
                outputs=[qn, un, self._flags_wp],
                device=dev,
            )
            self._bad.bitwise_or_(self._flags)
            q, u = qn, un
        self._kinematics(q, u, bodies)
        wp.launch(
            K.env_post_step,
            dim=n,
            inputs=[
                q,
                u,
                self._bad_wp,
                self._body_pose,
                self._ee_pose,
                self._ee_vel,
                self._steps_wp,
                self._design_wp,
                self._action_wp,
                self._task_params,
                self._act,
                self._scales,
                self._obstacles,
                self.nm,
            ],
            outputs=[
                self._q_view,
                self._u_view,
                self._attached_wp,
                self._phase_wp,
                self._attach_req_wp,
                self._payload_p_wp,
                self._payload_q_wp,
                self._progress_wp,
                self._obs_wp,
                self._reward_wp,
                self._terminated_wp,
                self._truncated_wp,
                self._terms_wp,
                self._events_wp,
                self._tobs_wp,
            ],
            device=dev,
        )
        if bool(self._attach_req.any()):
            self._attach(self._attach_req.nonzero().squeeze(-1))
        self.episode_length_buf += 1
        events = self._events.to(torch.bool)
        nonfinite = events[:, 4].clone()
        self.nonfinite_count += int(nonfinite.sum())
        rew = self._reward.clone()
        term, trunc = self._terminated.clone(), self._truncated_k.clone()
        deviated = self._deviated()
        if deviated is not None:
            # a deviation bound ends the episode as a failure (penalised like a collision)
            # and outranks a success on the same step
            deviated &= ~nonfinite
            scales = (
                self.cfg.thesis_reward if self.cfg.reward == "thesis" else self.cfg.progress_reward
            )
            lost = deviated & events[:, 0]
            penalty = deviated.float() * float(scales.collision)
            forfeit = lost.float() * float(scales.completion)
            rew -= penalty + forfeit
            # in the per-term log too (the terms add up to the reward)
            self._terms[:, self.reward_terms.index("collision")] -= penalty
            self._terms[:, self.reward_terms.index("completion")] -= forfeit
            events[:, 0] &= ~deviated
            term |= deviated
            trunc &= ~deviated
        self.episode_return += rew
        done = term | trunc
        if bool(done.any()):
            self.completed_returns.extend(self.episode_return[done].tolist())
            self.episode_return[done] = 0.0
        means = self._terms.mean(dim=0)
        log = {f"/reward/{name}": means[k] for k, name in enumerate(self.reward_terms)}
        log[FAULT_LOG_KEY] = float(nonfinite.sum())
        log.update(self._track_episodes(done, events, deviated))
        extras = {"log": log, FAULT_KEY: nonfinite, "events": events.clone()}
        if deviated is not None:
            extras["deviated"] = deviated.clone()
        return self.get_observations(), rew, term, trunc, extras

    def get_observations(self) -> dict[str, torch.Tensor]:
        """The base groups (``policy``, ``critic``, ``design``, ``failure_mask``) and, with
        ``observe_target``, the ``target`` group (N, 6), see the module docstring."""
        obs = super().get_observations()
        if self.cfg.observe_target:
            obs["target"] = self._tobs.clone()
        return obs

    def target_observation(self) -> torch.Tensor:
        """The ``"target"`` group (N, 6) float32: target minus the moving element in world
        [m] (3) and the target interface's axis (3), whether or not it is observed."""
        return self._tobs.clone()

    def task_state(self) -> dict[str, torch.Tensor]:
        """What a controller that knows the robot and the target may use, all (N, ...) float64
        world frame: ``moving`` position (3) [m], ``axis`` (3) and ``velocity`` (3) [m/s] of
        the moving element; ``target`` (3) [m] and ``target_axis`` (3) of the current
        requirement; ``ee_pose`` (7); ``attached`` / ``phase`` (N,) int."""
        self._observe()
        ee = wp.to_torch(self._ee_pose).to(torch.float64)
        vel = wp.to_torch(self._ee_vel).to(torch.float64)
        tobs = self._tobs.to(torch.float64)
        rot = quat_to_matrix(ee[:, 3:])
        t = self.task
        payload = torch.full((self.num_envs,), bool(t.ip[K.I_MOVING]))
        if t.ip[K.I_GRASP_PHASE]:
            payload &= self.phase.cpu().bool()
        # the payload frame: the end-effector frame times the payload's pose in it
        rel_p = self._payload_p.to(rot.device, torch.float64)
        prot = rot @ quat_to_matrix(self._payload_q.to(rot.device, torch.float64))
        conn = torch.as_tensor(t.fp[K.P_CONN_E : K.P_CONN_E + 3], dtype=torch.float64)
        r = (rot @ rel_p.unsqueeze(-1)).squeeze(-1) + prot @ conn
        n_pay = prot @ torch.as_tensor(t.fp[K.P_CONN_N_E : K.P_CONN_N_E + 3], dtype=torch.float64)
        sel = payload.unsqueeze(1)
        p = ee[:, :3] + torch.where(sel, r, torch.zeros_like(r))
        axis = torch.where(sel, n_pay, rot[:, :, 0])
        v = vel[:, 3:] + torch.where(sel, torch.linalg.cross(vel[:, :3], r), torch.zeros_like(r))
        return {
            "moving": p,
            "axis": axis,
            "velocity": v,
            "target": p + tobs[:, :3],
            "target_axis": tobs[:, 3:],
            "ee_pose": ee,
            "attached": self.attached.clone(),
            "phase": self.phase.clone(),
        }

    def pop_completed_returns(self) -> list[float]:
        """Returns of the episodes finished since the last call, and forget them."""
        out = list(self.completed_returns)
        self.completed_returns.clear()
        return out

    def end_effector_pose(self) -> torch.Tensor:
        """World pose of every env's end-effector face (N, 7): position [m], quaternion xyzw."""
        self._observe()
        return wp.to_torch(self._ee_pose).clone()

    def momentum(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Linear momentum [N s] and angular momentum about the world origin [N m s], (N, 3)
        each, of the robot including an attached payload.

        About a fixed point (not the system COM, which jumps when a payload is attached), so
        that the momentum of robot + payload at rest can be compared across a grasp.
        """
        self._bodies()
        q, u = self._state[:, : self.nq].clone(), self._state[:, self.nq :].clone()
        P, H = self.sim.momentum(q, u)
        com = self.sim.system_com(q)
        return P.clone(), H + torch.linalg.cross(com, P)
