"""Test 1 of issue 2: conservation of momentum and energy under RK4 (dt = 0.01, 200 steps).

Measured (3U/24U/custom bases, random joint torques +-0.3 N m re-drawn every step, joint
rates up to ~14 rad/s): relative momentum drift over 200 steps ~2e-4 (P) and ~4e-4 (H) in
float64, falling 16x per halving of dt (RK4 is 4th order, so the drift is integration error,
not model error). Zero torques from random states: kinetic energy constant to ~3e-8 in
float64 but only ~1e-3 in float32, where the light wrist (cond(D) ~1e6) eats the digits:
this is why float64 is the default dtype (README "Precision"). Tolerances sit just above
the measured values.
"""

import pytest
import torch
from dynamics_helpers import mixed_designs, random_state

from warp_spacebot import RobotDesign
from warp_spacebot.sim import SpaceRobotSim


def _joint_torques(sim, steps, seed, scale=1.0):
    g = torch.Generator().manual_seed(seed)
    tau = torch.zeros(steps, sim.num_envs, sim.nv, dtype=sim.torch_dtype)
    tau[:, :, 6:] = scale * (
        2 * torch.rand(steps, sim.num_envs, sim.nm, generator=g, dtype=sim.torch_dtype) - 1
    )
    return tau


def _momentum_drift(sim, tau):
    P0, H0 = (x.clone() for x in sim.momentum())
    sim.rollout(tau)
    P1, H1 = sim.momentum()
    rel_p = ((P1 - P0).norm(dim=1) / P0.norm(dim=1)).max().item()
    rel_h = ((H1 - H0).norm(dim=1) / H0.norm(dim=1)).max().item()
    return rel_p, rel_h


@pytest.mark.parametrize("dtype,tol_p,tol_h", [("float64", 1e-3, 2e-3), ("float32", 2e-3, 1e-2)])
def test_momentum_conserved_with_free_base(dtype, tol_p, tol_h):
    sim = SpaceRobotSim(mixed_designs(5) * 2, dtype=dtype)
    sim.set_state(*random_state(sim, 0, joint_scale=0.3, vel_scale=0.1))
    rel_p, rel_h = _momentum_drift(sim, _joint_torques(sim, 200, 1, scale=0.3))
    print(f"{dtype}: relative drift over 200 steps: P {rel_p:.2e}, H {rel_h:.2e}")
    assert rel_p < tol_p and rel_h < tol_h
    assert not sim.nonfinite.any()


def test_momentum_drift_is_fourth_order_in_dt():
    """Halving dt divides the drift by ~16: the drift is integration error, not model error."""
    design = RobotDesign.from_form_factor("24U").with_payload(13.2, (0.4, 0.4, 0.2))
    drifts = []
    for sub in (1, 2, 4):
        sim = SpaceRobotSim(design, num_envs=4, dt=0.01 / sub)
        sim.set_state(*random_state(sim, 2, joint_scale=0.3, vel_scale=0.1))
        tau = _joint_torques(sim, 100, 3).repeat_interleave(sub, dim=0)
        drifts.append(_momentum_drift(sim, tau))
    for (p0, h0), (p1, h1) in zip(drifts, drifts[1:]):
        assert p0 / p1 > 10.0 and h0 / h1 > 10.0, drifts


@pytest.mark.parametrize("dtype,tol", [("float64", 1e-7), ("float32", 5e-3)])
def test_kinetic_energy_constant_without_torques(dtype, tol):
    sim = SpaceRobotSim(mixed_designs(5), dtype=dtype)
    sim.set_state(*random_state(sim, 4, vel_scale=0.3))
    E0 = sim.kinetic_energy().clone()
    sim.rollout(torch.zeros(200, sim.num_envs, sim.nv, dtype=sim.torch_dtype))
    rel = ((sim.kinetic_energy() - E0).abs() / E0).max().item()
    print(f"{dtype}: relative kinetic energy change over 200 steps: {rel:.2e}")
    assert rel < tol


def test_energy_change_equals_joint_and_thruster_work():
    """E(T) - E(0) = sum_k tau_k . (x_{k+1} - x_k) for forces conjugate to positions.

    Joint torques act on joint angles and the world-frame base force on the base position, so
    with piecewise-constant forces the work of step k is exact: tau_k . delta q_k.
    """
    sim = SpaceRobotSim(mixed_designs(7))
    sim.set_state(*random_state(sim, 5, joint_scale=0.3, vel_scale=0.1))
    tau = _joint_torques(sim, 200, 6, scale=0.3)
    g = torch.Generator().manual_seed(7)
    tau[:, :, :3] = 2 * torch.rand(200, sim.num_envs, 3, generator=g, dtype=tau.dtype) - 1
    E0 = sim.kinetic_energy().clone()
    qs, _ = sim.rollout(tau)
    dx = torch.cat([qs[1:, :, :3] - qs[:-1, :, :3], qs[1:, :, 7:] - qs[:-1, :, 7:]], dim=2)
    forces = torch.cat([tau[:, :, :3], tau[:, :, 6:]], dim=2)
    work = (forces * dx).sum(dim=(0, 2))
    dE = sim.kinetic_energy() - E0
    print("energy change", dE.tolist(), "work", work.tolist())
    assert torch.allclose(dE, work, rtol=2e-4, atol=0.0)
    assert (dE.abs() > 1e-3).all()  # the forces did real work
