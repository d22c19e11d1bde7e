"""The same robots in newton, the independent physics implementation used to cross-check ours.

:func:`newton_model` builds, with ``newton.ModelBuilder``, one articulation per env from the
body properties that :class:`~warp_spacebot.sim.SpaceRobotSim` derived from its designs: a
free joint on the base and a revolute chain, no gravity, no shapes (so nothing adds mass).
newton then computes the dynamics with its own Featherstone code.

Coordinates: newton's free-joint ``joint_q`` equals our ``q`` layout (position, quaternion
xyzw, joint angles); its ``joint_qd`` holds the base COM velocity and the angular velocity both
in the WORLD frame, where our ``u`` has the angular velocity in the base frame. With the
velocity map ``T(q) = blockdiag(I3, R0, I_Nm)`` (``u_newton = T u``) the quantities compare as
``D = T^T D_newton T``, ``C u = T^T (C u)_newton`` and ``udot_newton = T udot`` (the map's time
derivative contributes ``w x w = 0``).
"""

from __future__ import annotations

import numpy as np
import torch
import warp as wp

from warp_spacebot.torch_reference import quat_to_matrix

__all__ = ["newton_model", "velocity_map", "to_newton_velocity"]


def newton_model(sim, *, requires_grad: bool = False, device: str | None = None):
    """A finalized ``newton.Model`` holding one articulation per env of ``sim``.

    Args:
        sim: A :class:`~warp_spacebot.sim.SpaceRobotSim`.
        requires_grad: Finalize with gradients enabled (for taped Featherstone steps).
        device: Warp device; default the sim's.

    Returns:
        The model; its articulation e, dofs ``e * nv .. (e + 1) * nv``, is env e.
    """
    import newton

    props = {
        k: v.detach().cpu().numpy().astype(np.float64) for k, v in sim.body_properties().items()
    }
    axes = {0: newton.Axis.X, 2: newton.Axis.Z}
    scene = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    scene.default_shape_cfg.density = 0.0
    for e in range(sim.num_envs):
        b = scene
        bodies = []
        for i in range(sim.num_bodies):
            inertia = wp.mat33(np.diag(props["inertia"][e, i]).astype(np.float32))
            bodies.append(
                b.add_link(
                    mass=float(props["mass"][e, i]),
                    com=wp.vec3(*props["com"][e, i].astype(np.float32)),
                    inertia=inertia,
                    label=f"env{e}_body{i}",
                )
            )
        joints = [b.add_joint_free(bodies[0])]
        for j in range(sim.nm):
            off = props["joint_offset"][e, j].astype(np.float32)
            joints.append(
                b.add_joint_revolute(
                    bodies[j],
                    bodies[j + 1],
                    axis=axes[int(props["joint_axis"][j])],
                    parent_xform=wp.transform(wp.vec3(*off), wp.quat_identity()),
                    child_xform=wp.transform_identity(),
                    armature=0.0,
                )
            )
        b.add_articulation(joints)
    return scene.finalize(device=device or str(sim.device), requires_grad=requires_grad)


def velocity_map(q: torch.Tensor) -> torch.Tensor:
    """``T(q)`` (N, nv, nv) with ``u_newton = T u``: rotates the base angular velocity to world."""
    N, nq = q.shape
    nv = nq - 1
    T = torch.eye(nv, dtype=q.dtype, device=q.device).repeat(N, 1, 1)
    T[:, 3:6, 3:6] = quat_to_matrix(q[:, 3:7])
    return T


def to_newton_velocity(q: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Our ``u`` (N, nv) -> newton's ``joint_qd`` layout (N, nv)."""
    return torch.einsum("nij,nj->ni", velocity_map(q), u)
