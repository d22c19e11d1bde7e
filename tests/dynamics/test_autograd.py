"""Test 7 of issue 2: the torch autograd bridge, 1 and 10 chained steps vs finite differences."""

import subprocess
import sys
import textwrap

import pytest
import torch
from dynamics_helpers import mixed_designs, random_state

import warp_spacebot.autograd as wsa
from warp_spacebot.sim import SpaceRobotSim


@pytest.mark.parametrize("k", [1, 10])
def test_bridge_gradients_match_finite_differences(k):
    sim = SpaceRobotSim(mixed_designs(5))
    q, u = random_state(sim, 70, joint_scale=0.3, vel_scale=0.2, far=False)
    g = torch.Generator().manual_seed(71)
    torch.manual_seed(0)
    tau = torch.randn(sim.num_envs, sim.nv, generator=g, dtype=torch.float64) * 0.3
    design = sim.design_vector()
    wq = torch.randn(sim.num_envs, sim.nq, generator=g, dtype=torch.float64)
    wu = torch.randn(sim.num_envs, sim.nv, generator=g, dtype=torch.float64)

    def loss(q, u, tau, design):
        state = (q, u)
        for _ in range(k):
            state = wsa.step(state, tau, design, sim=sim)
        return (state[0] * wq).sum() + (state[1] * wu).sum()

    leaves = [x.clone().requires_grad_(True) for x in (q, u, tau, design)]
    loss(*leaves).backward()
    inputs = [q, u, tau, design]
    for i, name in enumerate(("q", "u", "tau", "design")):
        d = torch.randn(inputs[i].shape, generator=g, dtype=torch.float64)
        if name == "design":
            d[:, sim.layout.link_lengths.start] = 0.0  # l1 is fixed at 0
        eps = 1e-6
        plus = [x.clone() for x in inputs]
        minus = [x.clone() for x in inputs]
        plus[i] += eps * d
        minus[i] -= eps * d
        with torch.no_grad():
            numeric = float((loss(*plus) - loss(*minus)) / (2 * eps))
        analytic = float((leaves[i].grad * d).sum())
        bound = float(leaves[i].grad.norm() * d.norm())
        assert abs(analytic - numeric) < 1e-7 * bound, (name, analytic, numeric)


def test_bridge_without_grad_is_plain_step():
    sim = SpaceRobotSim(mixed_designs(5))
    q, u = random_state(sim, 72)
    tau = torch.zeros(sim.num_envs, sim.nv, dtype=torch.float64)
    with torch.no_grad():
        q1, u1 = sim.differentiable_step((q, u), tau)
    sim.set_state(q, u)
    sim.step(tau)
    assert torch.equal(q1, sim.state()[0]) and torch.equal(u1, sim.state()[1])
    assert not q1.requires_grad


@pytest.mark.slow
def test_taped_step_passes_warp_array_access_verification():
    """With ``verify_autograd_array_access`` on, no kernel of a taped step reads what it wrote."""
    code = textwrap.dedent("""
        import warp as wp
        wp.config.quiet = True
        wp.config.verify_autograd_array_access = True
        import torch
        from warp_spacebot import RobotDesign
        from warp_spacebot.sim import SpaceRobotSim
        sim = SpaceRobotSim(RobotDesign(base_dims=(0.2, 0.2, 0.2), base_mass=10.0,
                                        link_lengths=(0.0, 0.3)), num_envs=2)
        q, u = (t.clone().requires_grad_(True) for t in sim.state())
        d = sim.design_vector().requires_grad_(True)
        tau = torch.ones(2, sim.nv, dtype=torch.float64, requires_grad=True)
        s = (q, u)
        for _ in range(3):
            s = sim.differentiable_step(s, tau, d)
        (s[0].sum() + s[1].sum()).backward()
        print("grad-ok", float(d.grad.abs().sum()) > 0)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert "grad-ok True" in out.stdout
    text = (out.stdout + out.stderr).lower()
    assert "overwrit" not in text and "read after write" not in text, text


def test_functional_step_without_sim_uses_the_design_vector():
    """``autograd.step`` without a sim: the design vector alone defines the robot."""
    sim = SpaceRobotSim(mixed_designs(6))
    q, u = random_state(sim, 73)
    torch.manual_seed(0)
    tau = torch.randn(sim.num_envs, sim.nv, dtype=torch.float64)
    d = sim.design_vector().requires_grad_(True)
    q1, u1 = wsa.step((q, u), tau, d)
    sim.set_state(q, u)
    sim.step(tau)
    assert torch.allclose(q1, sim.state()[0], atol=1e-12)
    assert torch.allclose(u1, sim.state()[1], atol=1e-12)
    u1.sum().backward()
    assert torch.isfinite(d.grad).all() and d.grad.abs().sum() > 0
