"""Starts and deviations of :class:`~warp_spacebot.envs.space_robot.env.SpaceRobotEnv`: the
shell start pool, the resets' placements (shell, mission, arm), the collision checks a reset
and a planner make, the start curriculum and the deviation bounds (the family's docstring,
"Starts" and "Deviation bounds": :mod:`warp_spacebot.envs.space_robot`).

:class:`StartsMixin` holds these methods of the env; it has no state of its own (the env's
``__init__`` and ``_build_launches`` set every attribute it reads).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import warp as wp
from scipy.spatial.transform import Rotation

from warp_spacebot import missions as tel
from warp_spacebot.envs.space_robot.task import random_rotations, shell_radii, start_directions
from warp_spacebot.kernels import space_robot as K
from warp_spacebot.sim import SpaceRobotSim
from warp_spacebot.torch_reference import quat_to_matrix

__all__ = [
    "CURRICULUM_WINDOW",
    "CURRICULUM_THRESHOLD",
    "CURRICULUM_STEPS",
    "CURRICULUM_FIRST",
    "START_POOL_SIZE",
    "StartsMixin",
]

#: Episodes per curriculum decision, the success rate that widens the shell [-], the number of
#: widenings, and the shell's scale at the first level [-] (a grasp then starts 2-3 cm from
#: its iSSI, a relocation 4-24 cm from its stand-off).
CURRICULUM_WINDOW, CURRICULUM_THRESHOLD, CURRICULUM_STEPS, CURRICULUM_FIRST = 128, 0.7, 5, 0.08
#: Start candidates drawn and checked when the env is built.
START_POOL_SIZE = 2048


class StartsMixin:
    """The start, collision-check, curriculum and deviation methods of
    :class:`~warp_spacebot.envs.space_robot.env.SpaceRobotEnv` (module docstring)."""

    def _start_pool(self) -> dict[str, torch.Tensor]:
        """Shell starts (moving element point, attitude, radius) whose zero-pose robot of
        the nominal design is clear of every obstacle at the start and at 1/3 and 2/3 of
        the straight way to the target; ``"turn"`` (M, 3) is each start attitude's rotation
        vector away from the goal attitude (world) [rad], which the curriculum scales where
        the sub-mission's :class:`StartSpec` says so."""
        spec, t = self.cfg.start_spec(), self.task
        gen = np.random.default_rng(self.cfg.seed + 7919)
        m = START_POOL_SIZE
        lo, hi = spec.radius
        radius = shell_radii(
            gen, m, (lo * CURRICULUM_FIRST, hi) if self.cfg.curriculum else spec.radius
        )
        points = t.shell_centre + radius[:, None] * start_directions(
            gen, m, t.approach_axis, spec.cone_deg
        )
        rots = random_rotations(gen, m, math.radians(spec.attitude_deg)) @ t.goal_rot
        ok = np.ones(m, dtype=bool)
        for frac in (0.0, 1.0 / 3.0, 2.0 / 3.0):
            ok &= ~self.collides(points + frac * (t.shell_centre - points), rots).numpy()
        if not ok.any():
            raise ValueError(
                f"SpaceRobotConfig: no collision-free shell start for "
                f"{self.cfg.mission}/{self.cfg.sub_mission} with {spec}; allowed: a "
                "start_radius / start_cone_deg with a clear approach"
            )
        keep = np.nonzero(ok)[0]
        return {
            "point": torch.as_tensor(points[keep]),
            "rot": torch.as_tensor(rots[keep]),
            "turn": torch.as_tensor(Rotation.from_matrix(rots[keep] @ t.goal_rot.T).as_rotvec()),
            "radius": torch.as_tensor(radius[keep]),
            "rejected": int(m - keep.size),
        }

    def collides(
        self,
        points,
        rotations,
        attached: bool | None = None,
        clearance: float = 0.0,
        design=None,
        payload_pose=None,
    ) -> torch.Tensor:
        """Whether a robot (zero arm pose) collides with its moving element at ``points``
        (M, 3) [m] and its end effector turned to ``rotations`` (M, 3, 3) (world): (M,)
        bool. ``attached``: whether it carries the payload (default the sub-mission's start);
        ``clearance``: a shape closer than this to an obstacle counts [m]; ``design``: the
        robot's ``(D,)`` design row (e.g. ``env.design[i]``: an ORCHID robot set at reset;
        its payload columns follow ``attached``), default the config's nominal robot;
        ``payload_pose``: ``(7,)`` or ``(M, 7)`` where the end effector holds the payload
        (e.g. ``env.payload_pose[i]``, a grasp's latch: the payload's box, and a moving
        payload's element at ``points``, turn with it), default the nominal grasp. The
        check a reset makes of a start, and a planner of a way point
        (:class:`~warp_spacebot.control.Oracle`)."""
        t = self.task
        attached = t.attached if attached is None else bool(attached)
        points = torch.as_tensor(np.asarray(points, np.float64))
        rots = torch.as_tensor(np.asarray(rotations, np.float64))
        m = points.shape[0]
        pose = None
        if payload_pose is not None:
            pose = torch.as_tensor(np.asarray(payload_pose, np.float64)).reshape(-1, 7)
            if pose.shape[0] == 1:
                pose = pose.expand(m, 7)
            norm = torch.linalg.vector_norm(pose[:, 3:], dim=1, keepdim=True)
            if pose.shape[0] != m or not bool(torch.isfinite(pose).all()) or (norm < 1e-6).any():
                raise ValueError(
                    f"payload_pose of shape {tuple(pose.shape)} is not allowed: give (7,) or "
                    f"({m}, 7) finite rows [x, y, z, qx, qy, qz, qw] with a unit quaternion"
                )
            pose = torch.cat([pose[:, :3], pose[:, 3:] / norm], dim=1)
            nominal_grasp = torch.tensor([0.0] * 6 + [1.0], dtype=torch.float64)
            if bool((pose == nominal_grasp).all()):
                pose = None  # the nominal grasp: exactly the default's geometry
        nominal = (
            self.robot_design.with_payload(t.payload_mass, t.payload_size)
            if attached
            else self.robot_design.replace(payload=type(self.robot_design.payload)())
        )
        row = torch.as_tensor(self.layout.pack(nominal), dtype=torch.float64)
        built = row
        if design is not None:
            given = torch.as_tensor(design, dtype=torch.float64).reshape(-1)
            if given.shape != row.shape:
                raise ValueError(
                    f"design has shape {tuple(given.shape)}; allowed: one design row "
                    f"({row.numel()},) in design_names order"
                )
            cols, vals = self._payload_columns(attached)
            row = given.clone()
            row[cols.cpu()] = vals.to("cpu", torch.float64)
        key = (m, attached)
        cache = self.__dict__.setdefault("_collision_sims", {})
        if key not in cache:
            cache.clear()  # one size at a time: the sims hold M robots each
            cache[key] = [
                SpaceRobotSim(nominal, num_envs=m, device=self.device, dtype=self.cfg.dtype),
                built,
            ]
        sim, held = cache[key]
        if not torch.equal(held, row):  # a planner asks about one robot many times
            sim.set_design_vector(row.expand(m, -1).to(self.device, self.torch_dtype))
            cache[key][1] = row
        rows = row.expand(m, -1)
        held = None
        if pose is not None and attached and t.ip[K.I_MOVING]:
            # the moving element is the held payload's connecting iSSI
            conn = torch.as_tensor(t.fp[K.P_CONN_E : K.P_CONN_E + 3], dtype=torch.float64)
            held = pose[:, :3] + quat_to_matrix(pose[:, 3:]) @ conn
        q = self._placements(points, rots, rows, held)
        flags = torch.full((m,), int(attached), dtype=torch.int32)
        return self._collisions(q, sim, rows, flags, clearance, pose).cpu().bool()

    def _placements(
        self,
        points: torch.Tensor,
        rots: torch.Tensor,
        design: torch.Tensor,
        offset: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Base poses (M, nq) [position, quaternion, zero joints] that put the zero-pose
        arm's moving element at ``points`` (M, 3) with end-effector attitude ``rots``; the
        moving element sits at ``offset`` (M, 3) in the end-effector frame (default the
        task's ``anchor_offset``)."""
        t, lay, dt = self.task, self.layout, torch.float64
        d = design.to("cpu", dt)
        reach = (
            0.5 * d[:, 0] + d[:, lay.link_lengths].sum(1) + self.robot_design.end_effector.height
        )
        if offset is None:
            off = torch.as_tensor(t.anchor_offset, dtype=dt)
            ee = points.to(dt) - rots.to(dt) @ off
        else:
            ee = points.to(dt) - (rots.to(dt) @ offset.to(dt).unsqueeze(-1)).squeeze(-1)
        base = ee - reach.unsqueeze(1) * rots[:, :, 0].to(dt)
        quat = torch.as_tensor(np.stack([tel.quat_from_matrix(r) for r in rots.numpy()]), dtype=dt)
        return torch.cat([base, quat, torch.zeros((len(points), self.nm), dtype=dt)], dim=1)

    def _collisions(
        self,
        q: torch.Tensor,
        sim: SpaceRobotSim,
        design: torch.Tensor,
        attached: torch.Tensor | None = None,
        clearance: float = 0.0,
        payload_pose: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Collision flag (M,) int32 of the poses ``q`` (M, nq) of ``sim``'s robots (a shape
        closer than ``clearance`` [m] to an obstacle counts as touching it), the payload
        held at ``payload_pose`` (M, 7) in the end effector (default the nominal grasp)."""
        m, S, dev = q.shape[0], self.dtype, self.device
        tf = wp.types.transformation(S)
        qa = wp.from_torch(q.to(dev, self.torch_dtype).contiguous(), dtype=S)
        ua = wp.zeros((m, self.nv), dtype=S, device=dev)
        poses = wp.zeros((m, self.nm + 1), dtype=tf, device=dev)
        ee = wp.zeros(m, dtype=tf, device=dev)
        vel = wp.zeros(m, dtype=wp.types.vector(6, S), device=dev)
        wp.launch(
            self._kin.kinematics_kernel,
            dim=m,
            inputs=[qa, ua, *sim.body_arrays()],
            outputs=[poses, ee, vel],
            device=dev,
        )
        if attached is None:
            attached = torch.full((m,), int(self.task.attached), dtype=torch.int32)
        hit = wp.zeros(m, dtype=wp.int32, device=dev)
        host = self.task.fp.copy()
        host[K.P_REACH] = self._reach_of(design)
        host[K.P_CLEARANCE] = clearance
        wp.launch(
            K.pose_collisions,
            dim=m,
            inputs=[
                poses,
                ee,
                wp.from_torch(attached.to(dev).contiguous()),
                *(
                    self._identity_payload(m)
                    if payload_pose is None
                    else self._pose_arrays(payload_pose)
                ),
                wp.from_torch(design.to(dev, self.torch_dtype).contiguous(), dtype=S),
                K.task_params(host, self.task.ip, S),
                self._obstacles,
                self.nm,
            ],
            outputs=[hit],
            device=dev,
        )
        return wp.to_torch(hit)

    def _reach_of(self, design: torch.Tensor) -> float:
        """A radius about the base centre that holds every robot of ``design`` (B, D) and its
        payload [m] (the collision kernels' broad phase)."""
        lay = self.layout
        r = (
            0.5 * torch.linalg.norm(design[:, :3], dim=1)
            + design[:, lay.link_lengths].sum(1)
            + self.robot_design.end_effector.height
            + self.cfg.link_radius
        )
        box = self.task.fp[K.P_BOX_C : K.P_BOX_C + 3]
        half = self.task.fp[K.P_BOX_H : K.P_BOX_H + 3]
        return float(r.max()) + float(np.linalg.norm(np.abs(box) + half)) + 0.2

    @property
    def curriculum_scale(self) -> float:
        """The shell's scale now [-]: 1 without ``curriculum``, else from 0.08 up to 1."""
        if not self.cfg.curriculum:
            return 1.0
        f = self._curriculum_level / CURRICULUM_STEPS
        return CURRICULUM_FIRST + (1.0 - CURRICULUM_FIRST) * f

    @property
    def start_radius(self) -> float:
        """The largest shell radius the resets draw now [m] (grows with ``curriculum``)."""
        return self.cfg.start_spec().radius[1] * self.curriculum_scale

    def _shell_rows(self, ids: torch.Tensor) -> torch.Tensor:
        pool = self._pool
        f = self.curriculum_scale
        spec = self.cfg.start_spec()
        lo, hi = spec.radius
        r = pool["radius"]
        eligible = ((r <= hi * f + 1e-9) & (r >= lo * f - 1e-9)).nonzero().squeeze(-1)
        if eligible.numel() == 0:
            eligible = torch.argmin(pool["radius"]).reshape(1)
        pick = eligible[torch.randint(eligible.numel(), (ids.numel(),), generator=self._gen)]
        rot = pool["rot"][pick]
        if spec.curriculum_turn and f < 1.0:
            turn = Rotation.from_rotvec(f * pool["turn"][pick].numpy()).as_matrix()
            rot = torch.as_tensor(turn @ self.task.goal_rot)
        return self._placements(pool["point"][pick], rot, self._design[ids])

    def _mission_rows(self, ids: torch.Tensor) -> torch.Tensor:
        t, cfg, dt, m = self.task, self.cfg, torch.float64, ids.numel()
        rot = torch.as_tensor(t.anchor_rot, dtype=dt).expand(m, 3, 3)
        rows = self._placements(
            torch.as_tensor(t.anchor_point, dtype=dt).expand(m, 3), rot, self._design[ids]
        )
        noise = torch.rand((m, 3 + self.nm), generator=self._gen, dtype=dt) * 2 - 1
        rows[:, :3] += noise[:, :3] * cfg.reset_noise_position
        rows[:, 7:] = (
            torch.as_tensor(t.start_joints, dtype=dt) + noise[:, 3:] * cfg.reset_noise_joint
        )
        return rows

    def _arm_rows(self, ids: torch.Tensor) -> torch.Tensor:
        """``start="arm"``: the base where the arm reaches the target
        (:attr:`TaskGeometry.arm_base`), the arm in the task's start pose (table 3.3), with
        ``reset_noise_joint`` on the joints and ``reset_noise_position`` on the base along
        its x and y axes only: the plane of the pitch joints, where the arm can make up for
        it (along the base's z the arm near its zero pose, stretched along x with its roll
        joints on that axis, is singular)."""
        t, cfg, dt, m = self.task, self.cfg, torch.float64, ids.numel()
        rows = torch.zeros((m, self.nq), dtype=dt)
        rows[:, :7] = torch.as_tensor(t.arm_base, dtype=dt)
        rows[:, 7:] = torch.as_tensor(t.start_joints, dtype=dt)
        noise = torch.rand((m, 3 + self.nm), generator=self._gen, dtype=dt) * 2 - 1
        noise[:, 2] = 0.0
        rot = quat_to_matrix(rows[:1, 3:7])[0]
        rows[:, :3] += (noise[:, :3] @ rot.T) * cfg.reset_noise_position
        rows[:, 7:] += noise[:, 3:] * cfg.reset_noise_joint
        return rows

    @property
    def start_pose(self) -> torch.Tensor:
        """Each env's base pose (7) and joint angles (Nm) at its episode's start, (N, nq)
        [m, quaternion xyzw, rad]: what ``base_position_bound``, ``base_attitude_bound_deg``
        and ``joint_deviation_bound_deg`` measure the deviation from."""
        return self._start_q.clone()

    def deviation(self) -> dict[str, torch.Tensor]:
        """The deviation from :attr:`start_pose` now, (N,) float64 each: ``"base_position"``
        [m], ``"base_attitude"`` [deg] (the angle of the rotation from the start attitude)
        and ``"joint"`` (the largest joint-angle change) [deg]."""
        q = self._state[:, : self.nq].to(torch.float64)
        q0 = self._start_q.to(q.device)
        pos = torch.linalg.vector_norm(q[:, :3] - q0[:, :3], dim=1)
        dot = (q[:, 3:7] * q0[:, 3:7]).sum(1).abs()
        den = torch.linalg.vector_norm(q[:, 3:7], dim=1) * torch.linalg.vector_norm(
            q0[:, 3:7], dim=1
        )
        att = torch.rad2deg(2.0 * torch.acos((dot / den).clamp(max=1.0)))
        joint = torch.rad2deg((q[:, 7:] - q0[:, 7:]).abs().amax(1))
        return {"base_position": pos, "base_attitude": att, "joint": joint}

    def _deviated(self) -> torch.Tensor | None:
        """(N,) bool where a deviation bound of the config is exceeded (None: no bounds)."""
        cfg = self.cfg
        bounds = (
            ("base_position", cfg.base_position_bound),
            ("base_attitude", cfg.base_attitude_bound_deg),
            ("joint", cfg.joint_deviation_bound_deg),
        )
        if all(b is None for _, b in bounds):
            return None
        dev = self.deviation()
        out = torch.zeros(self.num_envs, dtype=torch.bool, device=dev["joint"].device)
        for name, b in bounds:
            if b is not None:
                out |= dev[name] > b
        return out.to(self.device)

    def _sample_initial_state(self) -> None:
        """Place the masked envs' robots (module docstring, "Starts"); shell starts that
        collide for the env's own design are drawn again (up to 10 times)."""
        ids = self._mask.nonzero().squeeze(-1)
        if ids.numel() == 0:
            return
        t = self.task
        if self.cfg.design_low is not None:
            self._design_dirty = True
        self.attached[ids] = int(t.attached)
        self.phase[ids] = 0
        if bool((self._payload_p[ids] != 0).any() or (self._payload_q[ids, :3] != 0).any()):
            self._design_dirty = True  # the last body's mass back to the nominal grasp
        self._payload_p[ids] = 0.0
        self._payload_q[ids] = torch.tensor(
            [0.0, 0.0, 0.0, 1.0], dtype=self.torch_dtype, device=self.device
        )
        self._set_payload_columns(ids, t.attached)
        zeros = torch.zeros((ids.numel(), self.nv), dtype=torch.float64)
        if self.cfg.start == "arm":
            rows = self._arm_rows(ids)
        elif self._pool is None:
            rows = self._mission_rows(ids)
        else:
            rows = self._shell_rows(ids)
            self._bodies()
            todo = torch.arange(ids.numel())
            for _ in range(10):
                full = self._state[:, : self.nq].to("cpu", torch.float64).clone()
                full[ids[todo]] = rows[todo]
                hit = (
                    self._collisions(full, self.sim, self._design, self.attached.cpu())[ids[todo]]
                    .bool()
                    .cpu()
                )
                todo = todo[hit]
                if todo.numel() == 0:
                    break
                rows[todo] = self._shell_rows(ids[todo])
            self.start_collisions += int(todo.numel())
        self._state[ids] = torch.cat([rows, zeros], dim=1).to(self.device, self.torch_dtype)
        self._start_q[ids.cpu()] = self._state[ids, : self.nq].to("cpu", torch.float64)
        self.episode_return[ids] = 0.0
