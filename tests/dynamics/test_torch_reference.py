"""The torch reference implementation agrees with the Warp kernels (float64).

Two independently written codes of the same equations: the generated, fully unrolled scalar
Warp kernels and :class:`~warp_spacebot.torch_reference.TorchReference` (spatial 6-vectors,
6x6 inertias, ``torch.linalg``). Random states, a different design in every env.
"""

from __future__ import annotations

import pytest
import torch

from warp_spacebot.design import RobotDesign
from warp_spacebot.sim import SpaceRobotSim
from warp_spacebot.torch_reference import TorchReference, quat_to_matrix

RTOL = 1e-9

ARMS = {
    5: (0.0, 0.298, 0.252, 0.052, 0.0),
    6: (0.0, 0.30, 0.22, 0.12, 0.05, 0.0),
    7: (0.0, 0.25, 0.20, 0.15, 0.10, 0.05, 0.02),
}


def _designs(nm: int) -> list[RobotDesign]:
    arm = ARMS[nm]
    longer = tuple(1.3 * x for x in arm)
    return [
        RobotDesign.from_form_factor("3U", link_lengths=arm),
        RobotDesign.from_form_factor("24U", link_lengths=longer),
        RobotDesign.from_form_factor("27U", base_mass=38.0, link_lengths=arm),
        RobotDesign.from_form_factor("12U", link_lengths=arm).with_payload(13.2, (0.3, 0.2, 0.1)),
        RobotDesign(base_dims=(0.5, 0.4, 0.3), base_mass=90.0, link_lengths=longer),
    ]


def _random_state(sim: SpaceRobotSim, seed: int):
    g = torch.Generator().manual_seed(seed)
    N, f64 = sim.num_envs, torch.float64
    q = torch.zeros(N, sim.nq, dtype=f64)
    q[:, :3] = torch.randn(N, 3, generator=g, dtype=f64)
    quat = torch.randn(N, 4, generator=g, dtype=f64)
    q[:, 3:7] = quat / quat.norm(dim=1, keepdim=True)
    q[:, 7:] = torch.rand(N, sim.nm, generator=g, dtype=f64) * 6.0 - 3.0
    u = torch.randn(N, sim.nv, generator=g, dtype=f64)
    tau = torch.randn(N, sim.nv, generator=g, dtype=f64)
    return q, u, tau


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    """Largest per-env relative error ``|a - b| / |b|`` (norms over each env's entries)."""
    err = (a - b).flatten(1).norm(dim=1) / b.flatten(1).norm(dim=1)
    return float(err.max())


@pytest.fixture(scope="module", params=[5, 6, 7], ids=lambda nm: f"nm{nm}")
def pair(request):
    sim = SpaceRobotSim(_designs(request.param), dtype="float64")
    return sim, TorchReference.from_sim(sim)


def test_mass_matrix(pair):
    sim, ref = pair
    q, _, _ = _random_state(sim, 1)
    D_ref = ref.mass_matrix(q)
    assert _rel(D_ref, sim.mass_matrix(q)) < RTOL
    assert torch.allclose(D_ref, D_ref.transpose(-1, -2), rtol=0, atol=1e-14)


def test_bias_and_inverse_dynamics(pair):
    sim, ref = pair
    q, u, udot = _random_state(sim, 2)
    assert _rel(ref.bias_forces(q, u), sim.bias_forces(q, u)) < RTOL
    assert _rel(ref.inverse_dynamics(q, u, udot), sim.inverse_dynamics(udot, q, u)) < RTOL


def test_forward_dynamics(pair):
    sim, ref = pair
    q, u, tau = _random_state(sim, 3)
    udot = ref.forward_dynamics(q, u, tau)
    assert _rel(udot, sim.forward_dynamics(tau, q, u)) < RTOL
    # And it inverts the inverse dynamics.
    assert _rel(ref.inverse_dynamics(q, u, udot), tau) < RTOL


def test_rollout_20_steps(pair):
    sim, ref = pair
    q, u, tau = _random_state(sim, 4)
    g = torch.Generator().manual_seed(5)
    taus = 0.5 * torch.randn(20, sim.num_envs, sim.nv, generator=g, dtype=torch.float64)
    sim.set_state(q, u)
    q_sim, u_sim = sim.rollout(taus)
    q_ref, u_ref = ref.rollout(q, u, taus)
    assert not sim.nonfinite.any()
    assert _rel(q_ref[-1], q_sim[-1]) < RTOL
    assert _rel(u_ref[-1], u_sim[-1]) < RTOL
    assert _rel(q_ref.transpose(0, 1), q_sim.transpose(0, 1)) < RTOL
    # The quaternion stays a unit quaternion.
    torch.testing.assert_close(
        q_ref[-1, :, 3:7].norm(dim=1),
        torch.ones(sim.num_envs, dtype=torch.float64),
        rtol=0,
        atol=1e-14,
    )


def test_quat_to_matrix_is_rotation():
    quat = torch.randn(16, 4, dtype=torch.float64)
    R = quat_to_matrix(quat)
    eye = torch.eye(3, dtype=torch.float64).expand(16, 3, 3)
    torch.testing.assert_close(R @ R.transpose(-1, -2), eye, rtol=0, atol=1e-14)
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(16, dtype=torch.float64))


def test_autograd_matches_warp_tape():
    """d(loss after 3 steps)/d(tau, u0): torch autograd through the reference vs Warp's tape."""
    sim = SpaceRobotSim(_designs(5)[:3], dtype="float64")
    ref = TorchReference.from_sim(sim)
    q, u, tau = _random_state(sim, 6)
    w = torch.randn(
        sim.nq + sim.nv, dtype=torch.float64, generator=torch.Generator().manual_seed(7)
    )

    def loss_and_grads(step):
        u0 = u.clone().requires_grad_(True)
        t = tau.clone().requires_grad_(True)
        qk, uk = q.clone(), u0
        for _ in range(3):
            qk, uk = step(qk, uk, t)
        loss = (torch.cat([qk, uk], dim=1) * w).sum()
        loss.backward()
        return u0.grad, t.grad

    gu_ref, gt_ref = loss_and_grads(ref.step)
    gu_wp, gt_wp = loss_and_grads(lambda qk, uk, t: sim.differentiable_step((qk, uk), t))
    assert _rel(gu_ref, gu_wp) < 1e-8
    assert _rel(gt_ref, gt_wp) < 1e-8
