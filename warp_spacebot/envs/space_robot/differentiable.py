"""The differentiable side of :class:`~warp_spacebot.envs.space_robot.env.SpaceRobotEnv` (its
ORCHID hooks): the taped transition with the latch's payload pose, the per-step context a
rollout stores, and the differentiable observation of re-simulated states.

:class:`DifferentiableMixin` holds these methods of the env; it has no state of its own.
"""

from __future__ import annotations

import torch
import warp as wp

from warp_spacebot.kernels import space_robot as K
from warp_spacebot.tape import taped

__all__ = ["DifferentiableMixin"]


class DifferentiableMixin:
    """The transition, context and differentiable-observation methods of
    :class:`~warp_spacebot.envs.space_robot.env.SpaceRobotEnv` (module docstring)."""

    def _split_state(self, state: wp.array, rg: bool) -> tuple[wp.array, wp.array]:
        """``[q, u]`` rows ``state`` (B, nq + nv) -> fresh ``q`` (B, nq), ``u`` (B, nv) (on a
        tape: :func:`~warp_spacebot.kernels.space_robot.split_state`; ``rg``: they require
        grad)."""
        b, S, dev = state.shape[0], self.dtype, self.device
        q = wp.zeros((b, self.nq), dtype=S, device=dev, requires_grad=rg)
        u = wp.zeros((b, self.nv), dtype=S, device=dev, requires_grad=rg)
        wp.launch(
            K.split_state,
            dim=(b, self.state_dim),
            inputs=[state, self.nq],
            outputs=[q, u],
            device=dev,
        )
        return q, u

    def _transition_arrays(self, state: wp.array, action: wp.array, design: wp.array):
        """Differentiable step on fresh arrays: body properties from ``design`` (on the
        tape), the joint servo's arm inertia at ``state`` (on the tape), ``substeps`` times
        actuators + RK4. The grasp is not part of ``P``: the payload is whatever the
        ``design`` rows hold. Not differentiated: torque mode's rate window (a clip), which
        scales with the joints' free inertias."""
        b, dev, S = state.shape[0], self.device, self.dtype
        rg = state.requires_grad or action.requires_grad or design.requires_grad
        q, u = self._split_state(state, rg)
        bodies = self.sim.compute_bodies(design)
        rel = self._transition_payload
        com, inertia = self._placed_payload(
            design, bodies, *(self._payload_arrays(b) if rel is None else rel)
        )
        props = [bodies["mass"], com, inertia, bodies["joint_offset"]]
        arm = wp.zeros((b, self.nm, self.nm), dtype=S, device=dev, requires_grad=rg)
        free = wp.zeros((b, self.nm), dtype=S, device=dev)
        self._servo_inertia(q, props, arm, free)
        for _ in range(self.cfg.substeps):
            tau = wp.zeros((b, self.nv), dtype=S, device=dev, requires_grad=rg)
            accel = wp.zeros((b, self.nm), dtype=S, device=dev, requires_grad=rg)
            self._actuate(q, u, action, arm, free, accel, tau)
            qn = wp.zeros((b, self.nq), dtype=S, device=dev, requires_grad=rg)
            un = wp.zeros((b, self.nv), dtype=S, device=dev, requires_grad=rg)
            flags = wp.zeros(b, dtype=wp.int32, device=dev)
            wp.launch(
                self._kin.rk4_step_kernel,
                dim=b,
                inputs=[q, u, tau, *props, self.sim.dt],
                outputs=[qn, un, flags],
                device=dev,
            )
            q, u = qn, un
        out = wp.zeros(state.shape, dtype=S, device=dev, requires_grad=rg)
        wp.launch(
            K.join_state, dim=(b, self.state_dim), inputs=[q, u, self.nq], outputs=[out], device=dev
        )
        return (out,)

    #: The payload pose :meth:`transition` uses (set by it for its launches), or None.
    _transition_payload: tuple[wp.array, wp.array] | None = None

    def transition(
        self,
        state: torch.Tensor,
        action: torch.Tensor,
        design: torch.Tensor,
        context: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """As :meth:`BatchedEnv.transition`; ``context`` ``(B, 9)`` :meth:`step_context` rows
        give each row's payload pose in the end effector (the latch's, columns 2:9; the
        payload columns of ``design`` are the caller's, :meth:`context_design`). Without a
        context (or with the 2 flag columns only) a batch of ``num_envs`` rows uses the
        env's own :attr:`payload_pose`, any other batch the nominal grasp."""
        b = state.shape[0]
        if context is not None and tuple(context.shape) not in ((b, 2), (b, 9)):
            raise ValueError(
                f"context has shape {tuple(context.shape)}; allowed: ({b}, 9) step_context "
                f"rows (or ({b}, 2) flags)"
            )
        self._transition_payload = None if context is None else self._payload_arrays(b, context)
        try:
            return super().transition(state, action, design)
        finally:
            self._transition_payload = None

    # ------------------------------------------------------------------ ORCHID hooks
    #: Columns of :meth:`step_context`.
    context_names = (
        "attached",
        "phase",
        "payload_x",
        "payload_y",
        "payload_z",
        "payload_qx",
        "payload_qy",
        "payload_qz",
        "payload_qw",
    )

    def step_context(self) -> torch.Tensor:
        """What the observation and the dynamics depend on beside ``s`` and the design:
        ``(N, 9)`` in the env dtype, ``[attached, phase]`` (0 or 1 each, see :attr:`attached`
        and :attr:`phase`) and the carried payload's pose in the end effector
        (:attr:`payload_pose`, where the latch holds it).

        ORCHID's :class:`~warp_spacebot.training.orchid.DesignVecEnv` stores it with every
        rollout step (group ``"context"``) so that re-simulated states are observed, and
        stepped (:meth:`transition`), with the payload state of that stored step.
        """
        flags = torch.stack([self.attached, self.phase], dim=1).to(self.torch_dtype)
        return torch.cat([flags, self.payload_pose.to(self.torch_dtype)], dim=1)

    def context_design(self, design: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """Design rows with the payload columns of the stored flags.

        Args:
            design: ``(B, 8 + Nm)`` design rows (:class:`DesignLayout`); differentiable.
            context: ``(B, 9)`` :meth:`step_context` rows (the attached flag is read).

        Returns:
            ``(B, 8 + Nm)``: ``design`` with ``[m_payload, px, py, pz]`` set to the
            sub-mission's payload [kg, m] where ``attached`` is 1 and to 0 elsewhere (as the
            env writes them); differentiable in the other columns.
        """
        lay = self.layout
        t = self.task
        payload = torch.tensor(
            [t.payload_mass, *t.payload_size], dtype=design.dtype, device=design.device
        )
        att = context[:, :1].to(design.dtype)
        return torch.cat([design[:, : lay.payload_mass], att * payload], dim=1)

    def differentiable_observation(
        self,
        state: torch.Tensor,
        design: torch.Tensor | None = None,
        context: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """The observation groups of arbitrary states, differentiable in state and design.

        The same launches as the env's own observation (the articulation's
        ``kinematics_kernel`` on the body properties of ``design``, then
        :func:`~warp_spacebot.kernels.space_robot.observe`), on a tape
        (:func:`warp_spacebot.tape.taped`) and on fresh arrays, so a re-simulated state
        is observed exactly as a rolled-out one.

        Args:
            state: ``(B, nq + nv)`` env dtype.
            design: ``(B, 8 + Nm)`` design rows (payload columns included: they do not enter
                the observation, only the dynamics); default the env's rows (``B = N``).
            context: ``(B, 9)`` :meth:`step_context` rows (the attached flag selects the
                payload frame, the phase the target, the pose where the payload is held; 2
                flag columns only: the pose as :meth:`transition` takes it without one);
                default the sub-mission's start (attached as at reset, phase 0).

        Returns:
            ``{"critic": (B, O), "target": (B, 6)}`` float32 (the env's ``"critic"``
            and ``"target"`` groups; ``"policy"`` is ``"critic"`` with the failure mask).
        """
        b = state.shape[0]
        if design is None:
            if b != self.num_envs:
                raise ValueError(
                    f"design=None needs a batch of num_envs={self.num_envs} "
                    f"states, got {b}; pass the design rows"
                )
            design = self._design
        if state.shape[1] != self.state_dim or design.shape != (b, self.design_dim):
            raise ValueError(
                f"state must be (B, {self.state_dim}) and design (B, "
                f"{self.design_dim}), got {tuple(state.shape)} and "
                f"{tuple(design.shape)}"
            )
        if context is None:
            flags = torch.zeros(b, 2, dtype=torch.int32, device=self.device)
            flags[:, 0] = int(self.task.attached)
        else:
            flags = torch.as_tensor(context, device=self.device).round().to(torch.int32)
        att = wp.from_torch(flags[:, 0].contiguous())
        phase = wp.from_torch(flags[:, 1].contiguous())
        rel = self._payload_arrays(b, context)
        S, dev = self.dtype, self.device

        def fn(s: wp.array, d: wp.array):
            rg = s.requires_grad or d.requires_grad
            q, u = self._split_state(s, rg)
            bodies = self.sim.compute_bodies(d)
            tf = wp.types.transformation(S)
            poses = wp.zeros((b, self.nm + 1), dtype=tf, device=dev, requires_grad=rg)
            ee = wp.zeros(b, dtype=tf, device=dev, requires_grad=rg)
            ee_vel = wp.zeros(b, dtype=wp.types.vector(6, S), device=dev, requires_grad=rg)
            wp.launch(
                self._kin.kinematics_kernel,
                dim=b,
                inputs=[
                    q,
                    u,
                    bodies["mass"],
                    bodies["com"],
                    bodies["inertia"],
                    bodies["joint_offset"],
                    bodies["ee_offset"],
                ],
                outputs=[poses, ee, ee_vel],
                device=dev,
            )
            obs = wp.zeros((b, self.obs_dim), dtype=wp.float32, device=dev, requires_grad=rg)
            tobs = wp.zeros((b, 6), dtype=wp.float32, device=dev, requires_grad=rg)
            progress = wp.zeros((b, 3), dtype=wp.float32, device=dev)
            wp.launch(
                K.observe,
                dim=b,
                inputs=[q, u, ee, ee_vel, att, *rel, phase, self._task_params, self.nm],
                outputs=[obs, tobs, progress],
                device=dev,
            )
            return obs, tobs

        obs, tobs = taped(
            fn, state.to(self.torch_dtype).contiguous(), design.to(self.torch_dtype).contiguous()
        )
        return {"critic": obs, "target": tobs}
