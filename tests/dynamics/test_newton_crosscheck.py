"""Test 3 of issue 2: independent cross-check against newton 1.8 (float32, Featherstone).

The same robots are built with ``newton.ModelBuilder`` (free joint + revolute chain, no
gravity, shape density 0; :func:`warp_spacebot.newton_bridge.newton_model`). newton works in
float32 with a world-frame base angular velocity, so we map coordinates with ``T(q)`` and
compare relative to the largest entry. Measured agreement: D ~1e-7, C u ~2e-6..2e-5,
accelerations ~6e-4 (newton's float32 solve of a D with cond ~5e4).
"""

import newton
import numpy as np
import pytest
import torch
import warp as wp
from dynamics_helpers import mixed_designs, random_state

from warp_spacebot.newton_bridge import newton_model, to_newton_velocity, velocity_map
from warp_spacebot.sim import SpaceRobotSim


def _newton_state(model, q, u):
    state = model.state()
    state.joint_q.assign(q.numpy().reshape(-1).astype(np.float32))
    state.joint_qd.assign(to_newton_velocity(q, u).numpy().reshape(-1).astype(np.float32))
    newton.eval_fk(model, state.joint_q, state.joint_qd, state)
    return state


def _rel(a, b):
    return float((a - b).abs().max() / b.abs().max())


@pytest.mark.parametrize("nm", [5, 6, 7])
def test_mass_matrix_and_bias_match_newton(nm):
    sim = SpaceRobotSim(mixed_designs(nm))
    q, u = random_state(sim, 20 + nm)
    model = newton_model(sim)
    state = _newton_state(model, q, u)
    N, nv = sim.num_envs, sim.nv
    H = wp.zeros((N, nv, nv), dtype=wp.float32)
    Cu = wp.zeros(N * nv, dtype=wp.float32)
    G = wp.zeros(N * nv, dtype=wp.float32)
    newton.eval_inverse_dynamics_passive(
        model, state, mass_matrix=H, gravity_force=G, coriolis_force=Cu
    )
    T = velocity_map(q)
    D_newton = T.transpose(1, 2) @ torch.tensor(H.numpy(), dtype=torch.float64) @ T
    C_newton = torch.einsum(
        "nji,nj->ni", T, torch.tensor(Cu.numpy().reshape(N, nv), dtype=torch.float64)
    )
    err_d, err_c = _rel(sim.mass_matrix(q), D_newton), _rel(sim.bias_forces(q, u), C_newton)
    print(f"nm={nm}: relative error vs newton: D {err_d:.1e}, C u {err_c:.1e}")
    assert err_d < 1e-5 and err_c < 1e-4
    assert float(np.abs(G.numpy()).max()) == 0.0  # no gravity in orbit


def test_accelerations_match_newton_featherstone():
    """newton's Featherstone step is semi-implicit Euler, so (qd' - qd) / dt is its qdd."""
    sim = SpaceRobotSim(mixed_designs(5))
    q, u = random_state(sim, 30, vel_scale=0.3)
    g = torch.Generator().manual_seed(31)
    tau = torch.randn(sim.num_envs, sim.nv, generator=g, dtype=torch.float64)
    udot = sim.forward_dynamics(tau, q, u)

    model = newton_model(sim)
    s_in, s_out = _newton_state(model, q, u), model.state()
    control = model.control()
    T = velocity_map(q)
    control.joint_f.assign(
        torch.einsum("nij,nj->ni", T, tau).numpy().reshape(-1).astype(np.float32)
    )
    dt = 1e-2
    newton.solvers.SolverFeatherstone(model, angular_damping=0.0).step(
        s_in, s_out, control, None, dt
    )
    qd0 = torch.tensor(s_in.joint_qd.numpy().reshape(sim.num_envs, -1), dtype=torch.float64)
    qd1 = torch.tensor(s_out.joint_qd.numpy().reshape(sim.num_envs, -1), dtype=torch.float64)
    udot_newton = torch.einsum("nji,nj->ni", T, (qd1 - qd0) / dt)  # T^-1 = T^T
    err = _rel(udot, udot_newton)
    print(f"relative acceleration error vs newton Featherstone: {err:.1e}")
    assert err < 2e-3
