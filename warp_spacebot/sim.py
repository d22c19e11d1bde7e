"""``SpaceRobotSim``: batched, differentiable free-flying space-robot dynamics on Warp.

One object simulates ``num_envs`` robots with the same joint count Nm; every env has its own
design (base dims and mass, link lengths, payload). One thread integrates one robot, one
launch steps all of them. Coordinates (docs/CONVENTIONS.md, MuJoCo's free-joint convention):

* ``q`` (N, nq = 7 + Nm): base position in world [m], base quaternion (x, y, z, w), joint
  angles [rad].
* ``u`` (N, nv = 6 + Nm): base COM linear velocity in world [m/s], base angular velocity in
  the base frame [rad/s], joint rates [rad/s].
* ``tau`` (N, nv): base force in world [N], base torque about its COM in the base frame
  [N m], joint torques [N m].

All inputs and outputs are torch tensors. ``state()`` returns zero-copy views of the Warp
state arrays (CPU and CUDA), overwritten in place by ``step``; clone them to keep a copy.

Differentiability: :meth:`differentiable_step` is a torch autograd function of
``(q, u), tau, design`` (see :mod:`warp_spacebot.autograd`); :meth:`simulate` runs taped Warp
launches on fresh arrays for users of ``wp.Tape``. The design vector layout is
:class:`DesignLayout`.

Faults: ``step`` leaves an env's state unchanged and marks it in
:attr:`SpaceRobotSim.nonfinite` (bool, (N,)), with the reason in :attr:`SpaceRobotSim.flags`,
when its ``tau`` or state is non-finite or its base quaternion has (almost) zero norm (flag 1),
its result is non-finite (flag 2) or a velocity entry of the result exceeds
:data:`MAX_SPEED` = 1e4 m/s or rad/s, a blown-up integration (flag 3); other envs are never
touched and it does not raise. :meth:`SpaceRobotSim.differentiable_step` returns NaN rows for
such envs. Inputs of the wrong type, shape or range (a zero quaternion given to
:meth:`SpaceRobotSim.set_state`, negative ``env_ids``, a payload with mass but no size) raise
``ValueError`` naming the argument.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import torch
import warp as wp

from warp_spacebot.design import RobotDesign, model_constants
from warp_spacebot.kernels.articulation import joint_axes
from warp_spacebot.kernels.integrators import MIN_QUAT_NORM
from warp_spacebot.tape import taped
from warp_spacebot.validation import env_indices

__all__ = ["SpaceRobotSim", "DesignLayout", "resolve_dtype"]

_WP = {"float32": wp.float32, "float64": wp.float64}
_TORCH = {"float32": torch.float32, "float64": torch.float64}


def resolve_dtype(dtype) -> str:
    """Normalise a dtype given as a string, Warp, torch or numpy type to "float32"/"float64"."""
    table = {
        "float32": "float32",
        "float64": "float64",
        "f4": "float32",
        "f8": "float64",
        wp.float32: "float32",
        wp.float64: "float64",
        torch.float32: "float32",
        torch.float64: "float64",
        np.float32: "float32",
        np.float64: "float64",
        float: "float64",
    }
    try:
        return table[dtype]
    except (KeyError, TypeError):
        raise ValueError(
            f"dtype={dtype!r} is not allowed: use float32 or float64 (str, warp, torch or numpy)"
        ) from None


@dataclasses.dataclass(frozen=True)
class DesignLayout:
    """Column layout of the packed per-env design vector, shape (N, 8 + Nm).

    ``[dx, dy, dz [m], m_sc [kg], l_1 .. l_Nm [m], m_payload [kg], px, py, pz [m]]``.
    """

    nm: int

    @property
    def size(self) -> int:
        """Length of the design vector."""
        return 8 + self.nm

    @property
    def base_dims(self) -> slice:
        """Base box dims (dx, dy, dz)."""
        return slice(0, 3)

    @property
    def base_mass(self) -> int:
        """Base mass m_sc."""
        return 3

    @property
    def link_lengths(self) -> slice:
        """Link lengths l_1..l_Nm."""
        return slice(4, 4 + self.nm)

    @property
    def payload_mass(self) -> int:
        """Payload mass."""
        return 4 + self.nm

    @property
    def payload_size(self) -> slice:
        """Payload box size (px, py, pz)."""
        return slice(5 + self.nm, 8 + self.nm)

    def names(self) -> list[str]:
        """Column names, e.g. for reports and ORCHID design spaces."""
        return (
            ["dx", "dy", "dz", "m_sc"]
            + [f"l{i + 1}" for i in range(self.nm)]
            + ["m_payload", "px", "py", "pz"]
        )

    def pack(self, design: RobotDesign) -> np.ndarray:
        """The design vector of one :class:`RobotDesign` (float64, (8 + Nm,))."""
        return np.array(
            [
                *design.base_dims,
                design.base_mass,
                *design.link_lengths,
                design.payload.mass,
                *design.payload.size,
            ],
            dtype=np.float64,
        )


class SpaceRobotSim:
    """Batched floating-base space-robot simulator (thesis ch. 3, eq. 3.2 and 3.7).

    Args:
        designs: One :class:`RobotDesign` (repeated ``num_envs`` times) or one per env; all
            with the same joint count.
        num_envs: Number of robots when ``designs`` is a single design (default 1).
        device: Warp device, ``"cpu"`` (default) or ``"cuda:0"``.
        dt: Integration step [s] (RK4), default 0.01.
        dtype: ``"float64"`` (default, see README "Precision") or ``"float32"``.
        algorithm: Forward dynamics of the step: ``"crba"`` (CRBA + RNEA + Cholesky, the
            default, chosen by measurement) or ``"aba"`` (articulated-body algorithm).

    Raises:
        ValueError: Mixed joint counts, a non-positive or non-finite ``dt``, bad ``num_envs``.
    """

    def __init__(
        self,
        designs: RobotDesign | Sequence[RobotDesign],
        num_envs: int | None = None,
        device: str = "cpu",
        dt: float = 0.01,
        dtype="float64",
        algorithm: str = "crba",
    ):
        from warp_spacebot.kernels.articulation import articulation_module

        if num_envs is not None:
            if not (
                isinstance(num_envs, (int, np.integer))
                and not isinstance(num_envs, (bool, np.bool_))
                and num_envs >= 1
            ):
                raise ValueError(f"num_envs={num_envs!r} is not allowed: give an int >= 1")
            num_envs = int(num_envs)
        if isinstance(designs, RobotDesign):
            n = 1 if num_envs is None else num_envs
            designs = [designs] * n
        else:
            designs = list(designs)
            if not designs:
                raise ValueError("designs=[] is not allowed: give at least one RobotDesign")
            if num_envs is not None and num_envs != len(designs):
                raise ValueError(
                    f"num_envs={num_envs!r} is not allowed: it must match "
                    f"len(designs)={len(designs)}"
                )
            for k, d in enumerate(designs):
                if not isinstance(d, RobotDesign):
                    raise ValueError(f"designs[{k}]={d!r} is not allowed: expected a RobotDesign")
        nms = {d.nm for d in designs}
        if len(nms) != 1:
            raise ValueError(f"designs have joint counts {sorted(nms)}: one sim needs one Nm")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={dt!r} is not allowed: it must be a finite number > 0 [s]")

        wp.init()
        # The construction-time designs (their link model and limits); after
        # set_design_vector the packed design vector, not this list, is the truth.
        self.designs: list[RobotDesign] = designs
        self.num_envs = len(designs)
        self.nm = designs[0].nm
        self.nq, self.nv, self.num_bodies = 7 + self.nm, 6 + self.nm, 1 + self.nm
        self.joint_axes = joint_axes(self.nm)
        self.layout = DesignLayout(self.nm)
        self.device = wp.get_device(device)
        self.dt = float(dt)
        self.dtype = resolve_dtype(dtype)
        self._wp_dtype = _WP[self.dtype]
        self._vec3 = wp.types.vector(3, self._wp_dtype)
        self.torch_device = wp.device_to_torch(self.device)
        self.torch_dtype = _TORCH[self.dtype]
        self.algorithm = algorithm
        self.kernels = articulation_module(self.nm, self.dtype, algorithm)

        N = self.num_envs
        design = np.stack([self.layout.pack(d) for d in designs])
        model = np.stack([model_constants(d) for d in designs])
        self._design = wp.array(design, dtype=self._wp_dtype, device=self.device)
        self._model = wp.array(model, dtype=self._wp_dtype, device=self.device)
        self._bodies = self.compute_bodies(self._design)

        q = np.zeros((N, self.nq))
        q[:, 6] = 1.0
        self._q = wp.array(q, dtype=self._wp_dtype, device=self.device)
        self._u = wp.zeros((N, self.nv), dtype=self._wp_dtype, device=self.device)
        self._q_next = wp.zeros_like(self._q)
        self._u_next = wp.zeros_like(self._u)
        self._flags = wp.zeros(N, dtype=wp.int32, device=self.device)
        self._tau = wp.zeros_like(self._u)
        self._q_t, self._u_t = wp.to_torch(self._q), wp.to_torch(self._u)
        self._q_next_t, self._u_next_t = wp.to_torch(self._q_next), wp.to_torch(self._u_next)
        self._tau_t = wp.to_torch(self._tau)
        self._step_cmd = None  # the recorded step launch, rebuilt when the bodies change
        self._flags_t = wp.to_torch(self._flags)
        self.nonfinite = torch.zeros(N, dtype=torch.bool, device=self.torch_device)
        self.flags = torch.zeros(N, dtype=torch.int32, device=self.torch_device)
        self.differentiable_flags = torch.zeros(N, dtype=torch.int32, device=self.torch_device)

    # ------------------------------------------------------------------ helpers
    def compute_bodies(self, design: wp.array) -> dict[str, wp.array]:
        """Launch the design kernel: packed design (B, 8+Nm) -> body property arrays.

        Differentiable (record it on a ``wp.Tape``): the design's gradients reach the raw
        numbers. Returns fresh arrays ``mass`` (B, nb) [kg], ``com`` (B, nb) vec3 [m],
        ``inertia`` (B, nb) vec3 [kg m^2], ``joint_offset`` (B, Nm) vec3 [m] and ``ee_offset``
        (B,) vec3 [m], the inputs of the generated kernels (:meth:`body_properties`).
        """
        N, nb, S, v3 = design.shape[0], self.num_bodies, self._wp_dtype, self._vec3
        rg = design.requires_grad
        out = {
            "mass": wp.zeros((N, nb), dtype=S, device=self.device, requires_grad=rg),
            "com": wp.zeros((N, nb), dtype=v3, device=self.device, requires_grad=rg),
            "inertia": wp.zeros((N, nb), dtype=v3, device=self.device, requires_grad=rg),
            "joint_offset": wp.zeros((N, self.nm), dtype=v3, device=self.device, requires_grad=rg),
            "ee_offset": wp.zeros(N, dtype=v3, device=self.device, requires_grad=rg),
        }
        from warp_spacebot.kernels.design import bodies_from_design

        model = self._model
        if model.shape[0] != N:  # a design batch of another size (rare): repeat env 0's model
            model = wp.array(
                np.repeat(self._model.numpy()[:1], N, axis=0), dtype=S, device=self.device
            )
        wp.launch(
            bodies_from_design,
            dim=(N, nb),
            inputs=[self.nm, design, model],
            outputs=[
                out["mass"],
                out["com"],
                out["inertia"],
                out["joint_offset"],
                out["ee_offset"],
            ],
            device=self.device,
        )
        return out

    def _props(self, bodies=None) -> list[wp.array]:
        b = self._bodies if bodies is None else bodies
        return [b["mass"], b["com"], b["inertia"], b["joint_offset"]]

    def _as_tensor(self, name: str, x, shape: tuple[int, ...]) -> torch.Tensor:
        if isinstance(x, torch.Tensor):
            if x.dtype == torch.bool or x.is_complex():
                raise ValueError(
                    f"{name} of dtype {x.dtype} is not allowed: expected an array "
                    f"of real numbers of shape {shape}"
                )
            t = x.to(dtype=self.torch_dtype, device=self.torch_device)
        else:
            try:
                arr = np.asarray(x)
            except (TypeError, ValueError):
                arr = np.asarray(None, dtype=object)
            if arr.dtype.kind not in "iuf":
                text = repr(x) if len(repr(x)) <= 60 else repr(x)[:57] + "..."
                raise ValueError(
                    f"{name}={text} is not allowed: expected an array of numbers of shape {shape}"
                )
            t = torch.as_tensor(arr, dtype=self.torch_dtype, device=self.torch_device)
        if tuple(t.shape) != shape:
            raise ValueError(f"{name} has shape {tuple(t.shape)}: expected {shape}")
        return t.contiguous()

    def _ids(self, env_ids) -> torch.Tensor:
        """``env_ids`` as int64 indices in [0, N) (``ValueError`` otherwise; no negatives)."""
        return env_indices(env_ids, self.num_envs, self.torch_device, unique=True)

    def _check_quaternions(self, name: str, q: torch.Tensor) -> None:
        """``ValueError`` for a base quaternion ``q[:, 3:7]`` of norm below MIN_QUAT_NORM."""
        norm = torch.linalg.vector_norm(q[:, 3:7], dim=1)
        bad = norm < MIN_QUAT_NORM  # NaN rows pass here and are flagged by step
        if bool(bad.any()):
            row = int(bad.nonzero()[0])
            raise ValueError(
                f"{name}[{row}, 3:7]={q[row, 3:7].tolist()} is not allowed: the base "
                f"quaternion (x, y, z, w) needs a norm >= {MIN_QUAT_NORM} (it is "
                "normalised; a zero quaternion is no rotation)"
            )

    def _wp(self, t: torch.Tensor) -> wp.array:
        return wp.from_torch(t.detach(), dtype=self._wp_dtype)

    def _state_arrays(self, q, u) -> tuple[wp.array, wp.array]:
        if q is not None:
            q = self._as_tensor("q", q, (self.num_envs, self.nq))
            self._check_quaternions("q", q)
        qa = self._q if q is None else self._wp(q)
        ua = self._u if u is None else self._wp(self._as_tensor("u", u, (self.num_envs, self.nv)))
        return qa, ua

    # ------------------------------------------------------------------ design
    def design_vector(self) -> torch.Tensor:
        """The packed design of every env (N, 8 + Nm), a copy (layout: :class:`DesignLayout`)."""
        return wp.to_torch(self._design).clone()

    def set_design_vector(self, design, env_ids=None) -> None:
        """Set the packed design of all envs (N, 8+Nm) or of ``env_ids`` (len(env_ids), 8+Nm).

        Raises:
            ValueError: Wrong shape, or a non-finite or non-positive dim or mass, or a negative
                length (the same rules as :class:`RobotDesign`).
        """
        cur = wp.to_torch(self._design)
        ids = (
            torch.arange(self.num_envs, device=cur.device)
            if env_ids is None
            else self._ids(env_ids)
        )
        d = self._as_tensor("design", design, (len(ids), self.layout.size))
        self._check_design(d)
        cur[ids] = d
        self._bodies = self.compute_bodies(self._design)

    def _check_design(self, d: torch.Tensor) -> None:
        names = self.layout.names()
        bad = ~torch.isfinite(d)
        lay = self.layout
        positive = list(range(0, 4))
        nonneg = list(range(lay.link_lengths.start, lay.link_lengths.stop)) + [lay.payload_mass]
        nonneg += list(range(lay.payload_size.start, lay.payload_size.stop))
        for cols, test, rule in (
            (positive, lambda x: x <= 0, "> 0"),
            (nonneg, lambda x: x < 0, ">= 0"),
        ):
            for c in cols:
                bad[:, c] |= test(d[:, c])
                if bad[:, c].any():
                    row = int(torch.nonzero(bad[:, c])[0])
                    raise ValueError(
                        f"design[{row}].{names[c]}={float(d[row, c])!r} is not allowed: it must be "
                        f"finite and {rule}"
                    )
        if (d[:, lay.link_lengths.start] != 0).any():
            row = int(torch.nonzero(d[:, lay.link_lengths.start] != 0)[0])
            raise ValueError(f"design[{row}].l1={float(d[row, 4])!r} is not allowed: l1 must be 0")
        # as RobotDesign: a payload with mass needs a box of positive size
        heavy = d[:, lay.payload_mass] > 0
        for c in range(lay.payload_size.start, lay.payload_size.stop):
            flat = heavy & (d[:, c] <= 0)
            if bool(flat.any()):
                row = int(torch.nonzero(flat)[0])
                raise ValueError(
                    f"design[{row}].{names[c]}={float(d[row, c])!r} is not allowed: a payload "
                    f"of m_payload={float(d[row, lay.payload_mass])!r} kg needs a size > 0 "
                    "(m_payload = 0 means no payload)"
                )

    def body_arrays(self) -> list[wp.array]:
        """The derived body-property Warp arrays ``[mass, com, inertia, joint_offset,
        ee_offset]`` that the generated kernels take (see :meth:`body_properties` for shapes).

        For callers that launch the generated kernels themselves (the environments). The
        arrays are replaced, not updated in place, by :meth:`set_design_vector`: fetch them
        again after a design change.
        """
        return [*self._props(), self._bodies["ee_offset"]]

    def body_properties(self) -> dict[str, torch.Tensor]:
        """Derived body properties of every env (copies).

        Returns:
            ``mass`` (N, nb) [kg]; ``com`` (N, nb, 3) COM in the body frame [m]; ``inertia``
            (N, nb, 3) principal moments about the COM along the body axes [kg m^2];
            ``joint_offset`` (N, Nm, 3) joint j in its parent's frame [m]; ``ee_offset``
            (N, 3) end-effector frame in the last body's frame [m]; ``joint_axis`` (Nm,) int
            axis index (0 = x, 2 = z) of each joint in its own frame.
        """
        out = {k: wp.to_torch(v).clone() for k, v in self._bodies.items()}
        out["joint_axis"] = torch.tensor(self.joint_axes)
        return out

    # ------------------------------------------------------------------ state
    def state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Zero-copy torch views ``(q, u)`` of the current state, (N, nq) and (N, nv)."""
        return self._q_t, self._u_t

    def set_state(self, q, u, env_ids=None) -> None:
        """Set the state of all envs, or of ``env_ids`` only (then q: (len(ids), nq)).

        Raises:
            ValueError: Wrong shape or type, ``env_ids`` outside [0, N), or a base quaternion
                of norm below ``MIN_QUAT_NORM`` (1e-6; it would read as no rotation).
        """
        if env_ids is None:
            qt = self._as_tensor("q", q, (self.num_envs, self.nq))
            ut = self._as_tensor("u", u, (self.num_envs, self.nv))
            self._check_quaternions("q", qt)
            self._q_t.copy_(qt)
            self._u_t.copy_(ut)
        else:
            ids = self._ids(env_ids)
            qt = self._as_tensor("q", q, (len(ids), self.nq))
            ut = self._as_tensor("u", u, (len(ids), self.nv))
            self._check_quaternions("q", qt)
            self._q_t[ids] = qt
            self._u_t[ids] = ut

    def reset(self) -> None:
        """Zero pose (identity quaternion, zero joints) and zero velocity for every env."""
        self._q_t.zero_()
        self._q_t[:, 6] = 1.0
        self._u_t.zero_()
        self.nonfinite.zero_()
        self.flags.zero_()

    # ------------------------------------------------------------------ stepping
    def step(self, tau) -> None:
        """Advance every env by one RK4 step of ``dt`` under generalized forces ``tau`` (N, nv).

        Envs whose tau or state is non-finite or whose base quaternion has (almost) zero norm,
        whose result is non-finite, or whose result has a velocity entry beyond
        :data:`MAX_SPEED` keep their state and are flagged in :attr:`nonfinite`, the reason in
        :attr:`flags` (1, 2, 3 as :mod:`warp_spacebot.kernels.integrators`); the others
        advance normally.
        """
        self._tau_t.copy_(self._as_tensor("tau", tau, (self.num_envs, self.nv)))
        # A recorded launch over persistent buffers: at small batch sizes the per-launch
        # argument packing costs more than the physics (benchmarks/bench_dynamics.py profile).
        if self._step_cmd is None or self._step_cmd_bodies is not self._bodies:
            self._step_cmd = wp.launch(
                self.kernels.rk4_step_kernel,
                dim=self.num_envs,
                inputs=[self._q, self._u, self._tau, *self._props(), self.dt],
                outputs=[self._q_next, self._u_next, self._flags],
                device=self.device,
                record_cmd=True,
            )
            self._step_cmd_bodies = self._bodies
        self._step_cmd.launch()
        self._q_t.copy_(self._q_next_t)
        self._u_t.copy_(self._u_next_t)
        self.flags = self._flags_t.clone()
        self.nonfinite = self.flags != 0

    def rollout(self, tau_sequence) -> tuple[torch.Tensor, torch.Tensor]:
        """Step through ``tau_sequence`` (T, N, nv) from the current state.

        Returns:
            ``q_traj`` (T+1, N, nq) and ``u_traj`` (T+1, N, nv), the initial state first; the
            sim is left at the final state.
        """
        taus = torch.as_tensor(tau_sequence, dtype=self.torch_dtype, device=self.torch_device)
        if taus.ndim != 3 or tuple(taus.shape[1:]) != (self.num_envs, self.nv):
            raise ValueError(
                f"tau_sequence has shape {tuple(taus.shape)}: expected "
                f"(T, {self.num_envs}, {self.nv})"
            )
        T = taus.shape[0]
        qs = torch.empty(
            (T + 1, self.num_envs, self.nq), dtype=self.torch_dtype, device=self.torch_device
        )
        us = torch.empty(
            (T + 1, self.num_envs, self.nv), dtype=self.torch_dtype, device=self.torch_device
        )
        qs[0], us[0] = self._q_t, self._u_t
        flagged = torch.zeros_like(self.nonfinite)
        for k in range(T):
            self.step(taus[k])
            flagged |= self.nonfinite
            qs[k + 1], us[k + 1] = self._q_t, self._u_t
        self.nonfinite = flagged
        return qs, us

    # ------------------------------------------------------------------ differentiable
    def simulate(
        self, q: wp.array, u: wp.array, taus: Sequence[wp.array], design: wp.array | None = None
    ) -> list[tuple[wp.array, wp.array]]:
        """Taped-friendly rollout on Warp arrays: fresh arrays for every step.

        Args:
            q, u: Initial state (N, nq), (N, nv), Warp arrays of the sim dtype.
            taus: One (N, nv) array per step.
            design: Packed design (N, 8 + Nm); default the sim's own. When it requires grad,
                the body properties are recomputed from it on the tape.

        Returns:
            The states after each step, ``[(q_1, u_1), ..., (q_T, u_T)]``.
        """
        bodies = self._bodies if design is None else self.compute_bodies(design)
        out = []
        for tau in taus:
            rg = (
                q.requires_grad
                or u.requires_grad
                or tau.requires_grad
                or (design is not None and design.requires_grad)
            )
            qn = wp.zeros(q.shape, dtype=self._wp_dtype, device=self.device, requires_grad=rg)
            un = wp.zeros(u.shape, dtype=self._wp_dtype, device=self.device, requires_grad=rg)
            flags = wp.zeros(q.shape[0], dtype=wp.int32, device=self.device)
            wp.launch(
                self.kernels.rk4_step_kernel,
                dim=q.shape[0],
                inputs=[q, u, tau, *self._props(bodies), self.dt],
                outputs=[qn, un, flags],
                device=self.device,
            )
            out.append((qn, un))
            q, u = qn, un
        return out

    def differentiable_step(self, state, tau, design=None, *, dt: float | None = None):
        """One RK4 step as a torch autograd function of ``(q, u)``, ``tau`` and ``design``.

        Args:
            state: ``(q, u)`` torch tensors (N, nq), (N, nv).
            tau: (N, nv) generalized forces.
            design: (N, 8 + Nm) packed design (:class:`DesignLayout`); default the sim's own.
            dt: Step [s]; default the sim's.

        Returns:
            ``(q_next, u_next)``; gradients flow into ``q``, ``u``, ``tau`` and ``design``.
            Chain k calls for a k-step gradient horizon. Rows of envs that :meth:`step` would
            flag (non-finite or zero-quaternion input, non-finite or diverged result) are NaN
            (gradient 0 there), and :attr:`differentiable_flags` holds the (N,) int32 reasons
            of the call.
        """
        q, u = state
        N = q.shape[0]
        if design is None:
            design = wp.to_torch(self._design).clone()
        q = q.to(self.torch_dtype)
        u = u.to(self.torch_dtype)
        tau = tau.to(self.torch_dtype)
        design = design.to(self.torch_dtype)
        for name, t, shape in (
            ("q", q, (N, self.nq)),
            ("u", u, (N, self.nv)),
            ("tau", tau, (N, self.nv)),
            ("design", design, (N, self.layout.size)),
        ):
            if tuple(t.shape) != shape:
                raise ValueError(f"{name} has shape {tuple(t.shape)}: expected {shape}")
        step_dt = self.dt if dt is None else float(dt)
        out_flags: list[wp.array] = []

        def fn(wq, wu, wtau, wdesign):
            bodies = self.compute_bodies(wdesign)
            qn = wp.zeros(wq.shape, dtype=self._wp_dtype, device=self.device, requires_grad=True)
            un = wp.zeros(wu.shape, dtype=self._wp_dtype, device=self.device, requires_grad=True)
            flags = wp.zeros(N, dtype=wp.int32, device=self.device)
            wp.launch(
                self.kernels.rk4_step_kernel,
                dim=N,
                inputs=[wq, wu, wtau, *self._props(bodies), step_dt],
                outputs=[qn, un, flags],
                device=self.device,
            )
            out_flags.append(flags)
            return qn, un

        qn, un = taped(fn, q, u, tau, design)
        self.differentiable_flags = wp.to_torch(out_flags[-1]).clone()
        bad = self.differentiable_flags != 0
        if bool(bad.any()):  # the kernel kept the old state there: do not pass it off as new
            nan = torch.tensor(math.nan, dtype=qn.dtype, device=qn.device)
            qn = torch.where(bad[:, None], nan, qn)
            un = torch.where(bad[:, None], nan, un)
        return qn, un

    # ------------------------------------------------------------------ evaluation
    def _evaluate(self, kernel, shape: tuple[int, ...], inputs: list) -> torch.Tensor:
        """``kernel(*inputs, body properties) -> out`` over the envs, ``out`` (N, *shape)."""
        out = wp.zeros((self.num_envs, *shape), dtype=self._wp_dtype, device=self.device)
        wp.launch(
            kernel,
            dim=self.num_envs,
            inputs=[*inputs, *self._props()],
            outputs=[out],
            device=self.device,
        )
        return wp.to_torch(out)

    def forward_dynamics(self, tau, q=None, u=None) -> torch.Tensor:
        """``udot = D^-1 (tau - C u)`` (eq. 3.7) at the current or given state, (N, nv)."""
        qa, ua = self._state_arrays(q, u)
        t = self._wp(self._as_tensor("tau", tau, (self.num_envs, self.nv)))
        return self._evaluate(self.kernels.forward_dynamics_kernel, (self.nv,), [qa, ua, t])

    def inverse_dynamics(self, udot, q=None, u=None) -> torch.Tensor:
        """``tau = D udot + C u`` (eq. 3.2) at the current or given state, (N, nv)."""
        qa, ua = self._state_arrays(q, u)
        a = self._wp(self._as_tensor("udot", udot, (self.num_envs, self.nv)))
        return self._evaluate(self.kernels.inverse_dynamics_kernel, (self.nv,), [qa, ua, a])

    def bias_forces(self, q=None, u=None) -> torch.Tensor:
        """Velocity-product forces ``C(q, u) u``, (N, nv)."""
        zeros = torch.zeros(
            (self.num_envs, self.nv), dtype=self.torch_dtype, device=self.torch_device
        )
        return self.inverse_dynamics(zeros, q, u)

    def mass_matrix(self, q=None) -> torch.Tensor:
        """Generalized inertia ``D(q)`` (N, nv, nv), symmetric positive definite."""
        qa, _ = self._state_arrays(q, None)
        return self._evaluate(self.kernels.mass_matrix_kernel, (self.nv, self.nv), [qa])

    def _momentum(self, q=None, u=None):
        qa, ua = self._state_arrays(q, u)
        N, v3 = self.num_envs, self._vec3
        lin = wp.zeros(N, dtype=v3, device=self.device)
        ang = wp.zeros(N, dtype=v3, device=self.device)
        energy = wp.zeros(N, dtype=self._wp_dtype, device=self.device)
        com = wp.zeros(N, dtype=v3, device=self.device)
        wp.launch(
            self.kernels.momentum_kernel,
            dim=N,
            inputs=[qa, ua, *self._props()],
            outputs=[lin, ang, energy, com],
            device=self.device,
        )
        return wp.to_torch(lin), wp.to_torch(ang), wp.to_torch(energy), wp.to_torch(com)

    def momentum(self, q=None, u=None) -> tuple[torch.Tensor, torch.Tensor]:
        """Total linear momentum P [N s] and angular momentum H about the system centre of
        mass [N m s], both in the world frame, (N, 3) each."""
        P, H, _, _ = self._momentum(q, u)
        return P, H

    def kinetic_energy(self, q=None, u=None) -> torch.Tensor:
        """Total kinetic energy [J], (N,)."""
        return self._momentum(q, u)[2]

    def system_com(self, q=None) -> torch.Tensor:
        """Centre of mass of the whole robot in world [m], (N, 3)."""
        return self._momentum(q, None)[3]

    def _kinematics(self, q=None, u=None):
        qa, ua = self._state_arrays(q, u)
        N, S = self.num_envs, self._wp_dtype
        tf = wp.types.transformation(S)
        poses = wp.zeros((N, self.num_bodies), dtype=tf, device=self.device)
        ee = wp.zeros(N, dtype=tf, device=self.device)
        ee_vel = wp.zeros(N, dtype=wp.types.vector(6, S), device=self.device)
        wp.launch(
            self.kernels.kinematics_kernel,
            dim=N,
            inputs=[qa, ua, *self._props(), self._bodies["ee_offset"]],
            outputs=[poses, ee, ee_vel],
            device=self.device,
        )
        return wp.to_torch(poses), wp.to_torch(ee), wp.to_torch(ee_vel)

    def body_poses(self, q=None) -> torch.Tensor:
        """World pose of every body frame (N, nb, 7): position [m] + quaternion (x, y, z, w).

        The base frame sits at the base COM; link i's frame sits at joint i.
        """
        return self._kinematics(q)[0]

    def end_effector_pose(self, q=None) -> torch.Tensor:
        """World pose of the end-effector frame (the iSSI face), (N, 7)."""
        return self._kinematics(q)[1]

    def end_effector_velocity(self, q=None, u=None) -> torch.Tensor:
        """End-effector angular velocity (3) and linear velocity (3) in world, (N, 6)."""
        return self._kinematics(q, u)[2]

    def euler_angles(self, q=None) -> torch.Tensor:
        """Base attitude as Euler angles (alpha, beta, gamma) [rad], (N, 3).

        Z-Y-X convention: R = Rz(gamma) Ry(beta) Rx(alpha) (roll alpha about x, pitch beta
        about y, yaw gamma about z), beta in [-pi/2, pi/2]. Derived, never integrated.
        """
        from warp_spacebot.kernels.spatial import euler_zyx_kernel

        qa, _ = self._state_arrays(q, None)
        out = wp.zeros(self.num_envs, dtype=self._vec3, device=self.device)
        wp.launch(
            euler_zyx_kernel, dim=self.num_envs, inputs=[qa], outputs=[out], device=self.device
        )
        return wp.to_torch(out)
