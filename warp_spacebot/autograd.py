"""Torch autograd bridge around taped Warp launches: :func:`taped` and the space-robot :func:`step`.

One mechanism serves every differentiable map of the package (the space-robot step, the
classic-control transitions): :func:`taped` (defined in :mod:`warp_spacebot.tape`, below the
simulator and the envs) runs a function of Warp arrays on a fresh
``wp.Tape`` and returns torch tensors; gradients flow back into every torch input. A k-step
gradient horizon is k chained calls (fresh arrays per call, never in-place), see
docs/CONVENTIONS.md.
:func:`step` is one differentiable RK4 step of :class:`~warp_spacebot.sim.SpaceRobotSim`.
"""

from __future__ import annotations

import functools

from warp_spacebot.design import RobotDesign
from warp_spacebot.sim import SpaceRobotSim

__all__ = ["step"]


def step(state, tau, design_params, *, sim=None, dt: float | None = None):
    """One differentiable space-robot RK4 step: ``(q, u), tau, design -> (q', u')``.

    Args:
        state: ``(q, u)`` torch tensors (N, 7 + Nm) and (N, 6 + Nm).
        tau: Generalized forces (N, 6 + Nm).
        design_params: Packed designs (N, 8 + Nm), layout
            :class:`~warp_spacebot.sim.DesignLayout`.
        sim: The simulator whose kernels, link model and ``dt`` to use. Default: a cached
            simulator with the default link and end-effector model for this joint count,
            dtype and device, and ``dt`` = 0.01 s.
        dt: Step [s]; default the simulator's.

    Returns:
        ``(q_next, u_next)``; gradients flow into ``q``, ``u``, ``tau`` and ``design_params``.
        Chain k calls for a k-step gradient horizon.
    """
    if sim is None:
        q = state[0]
        sim = _default_sim(q.shape[1] - 7, str(q.dtype).removeprefix("torch."), str(q.device))
    return sim.differentiable_step(state, tau, design_params, dt=dt)


@functools.cache
def _default_sim(nm: int, dtype: str, device: str):
    lengths = (0.0,) + (0.1,) * (nm - 1)
    design = RobotDesign(base_dims=(0.1, 0.1, 0.1), base_mass=1.0, link_lengths=lengths)
    return SpaceRobotSim(design, device=device, dtype=dtype)
