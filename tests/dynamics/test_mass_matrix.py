"""Test 2 of issue 2: D(q) is symmetric positive definite, and 0.5 u^T D u is the kinetic energy.

The energy check is independent of the CRBA: each body's velocity is obtained by central
finite differences of its world pose (``body_poses``) along the motion, and the kinetic
energy is summed from the body properties, 0.5 m |v_c|^2 + 0.5 w^T I w.
"""

import pytest
import torch
from dynamics_helpers import mixed_designs, random_state

from warp_spacebot.newton_bridge import quat_to_matrix
from warp_spacebot.sim import SpaceRobotSim


@pytest.mark.parametrize("nm", [5, 6, 7])
def test_mass_matrix_symmetric_positive_definite(nm):
    sim = SpaceRobotSim(mixed_designs(nm) * 3)
    q, _ = random_state(sim, nm)
    D = sim.mass_matrix(q)
    assert D.shape == (sim.num_envs, sim.nv, sim.nv)
    assert torch.allclose(D, D.transpose(1, 2), rtol=0, atol=1e-13 * D.abs().max())
    eig = torch.linalg.eigvalsh(D)
    assert (eig > 0).all(), eig.min()
    # The base block is the whole system's mass times I3 (linear momentum = M v_com).
    total = torch.tensor([d.total_mass for d in sim.designs], dtype=D.dtype)
    assert torch.allclose(D[:, 0, 0], total) and torch.allclose(D[:, 2, 2], total)
    print(f"nm={nm}: cond(D) up to {(eig[:, -1] / eig[:, 0]).max():.2e}")


def _advance(q, u, h):
    """Exact kinematic map for a constant u over time h (base rotation by the exp map)."""
    qn = q.clone()
    qn[:, :3] += h * u[:, :3]
    qn[:, 7:] += h * u[:, 6:]
    w = u[:, 3:6] * h
    angle = w.norm(dim=1, keepdim=True)
    axis = w / angle
    dq = torch.cat([axis * torch.sin(angle / 2), torch.cos(angle / 2)], dim=1)
    x1, y1, z1, w1 = q[:, 3:7].unbind(1)
    x2, y2, z2, w2 = dq.unbind(1)
    qn[:, 3:7] = torch.stack(
        [  # q (x) dq: body-frame rotation increment
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
        dim=1,
    )
    return qn


@pytest.mark.parametrize("nm", [5, 7])
def test_quadratic_form_equals_body_kinetic_energies(nm):
    sim = SpaceRobotSim(mixed_designs(nm))
    q, u = random_state(sim, 10 + nm)
    props = sim.body_properties()
    h = 1e-6
    poses = [sim.body_poses(_advance(q, u, s * h)) for s in (-1.0, 1.0)]
    R = [quat_to_matrix(p[..., 3:7].reshape(-1, 4)).reshape(sim.num_envs, -1, 3, 3) for p in poses]
    com = [p[..., :3] + torch.einsum("nbij,nbj->nbi", r, props["com"]) for p, r in zip(poses, R)]
    v = (com[1] - com[0]) / (2 * h)
    dR = (R[1] - R[0]) / (2 * h)
    R0 = quat_to_matrix(sim.body_poses(q)[..., 3:7].reshape(-1, 4)).reshape(dR.shape)
    W = dR @ R0.transpose(-1, -2)  # skew(w) in the world frame
    w = torch.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], dim=-1)
    w_body = torch.einsum("nbji,nbj->nbi", R0, w)
    energy = 0.5 * (props["mass"] * (v * v).sum(-1)).sum(1) + 0.5 * (
        props["inertia"] * w_body * w_body
    ).sum(-1).sum(1)
    D = sim.mass_matrix(q)
    quad = 0.5 * torch.einsum("ni,nij,nj->n", u, D, u)
    assert torch.allclose(quad, energy, rtol=1e-7), (quad, energy)
    assert torch.allclose(sim.kinetic_energy(q, u), quad, rtol=1e-12)
    assert (quad > 0).all()
