"""SpaceRobotSim API: input errors, NaN isolation (test 6 of issue 2), zero-copy views,
kinematics."""

import math

import numpy as np
import pytest
import torch
from dynamics_helpers import mixed_designs, random_state
from tests_support import cuda_available

from warp_spacebot import RobotDesign
from warp_spacebot.sim import SpaceRobotSim


def test_constructor_errors():
    d = RobotDesign.from_form_factor("6U")
    with pytest.raises(ValueError, match=r"joint counts \[5, 6\]"):
        SpaceRobotSim([d, d.replace(link_lengths=(0.0, 0.2, 0.2, 0.1, 0.05, 0.0))])
    with pytest.raises(ValueError, match=r"dt=0.0 is not allowed"):
        SpaceRobotSim(d, dt=0.0)
    with pytest.raises(ValueError, match=r"dt=nan"):
        SpaceRobotSim(d, dt=float("nan"))
    with pytest.raises(ValueError, match=r"num_envs=0"):
        SpaceRobotSim(d, num_envs=0)
    with pytest.raises(ValueError, match=r"dtype='float16'"):
        SpaceRobotSim(d, dtype="float16")
    with pytest.raises(ValueError, match=r"designs\[1\]"):
        SpaceRobotSim([d, "27U"])


def test_shape_and_design_vector_errors():
    sim = SpaceRobotSim(RobotDesign.from_form_factor("6U"), num_envs=3)
    with pytest.raises(ValueError, match=r"tau has shape \(3, 10\): expected \(3, 11\)"):
        sim.step(torch.zeros(3, 10))
    with pytest.raises(ValueError, match=r"q has shape"):
        sim.set_state(torch.zeros(2, 12), torch.zeros(3, 11))
    bad = sim.design_vector()
    bad[1, 3] = -1.0
    with pytest.raises(ValueError, match=r"design\[1\]\.m_sc=-1\.0"):
        sim.set_design_vector(bad)
    bad = sim.design_vector()
    bad[2, 6] = float("nan")
    with pytest.raises(ValueError, match=r"design\[2\]\.l3=nan"):
        sim.set_design_vector(bad)
    assert torch.equal(sim.design_vector()[:, 3], torch.full((3,), 12.0, dtype=torch.float64))


def test_nan_torques_flag_only_the_affected_envs():
    """Documented behaviour: no raise; the bad env keeps its state and is flagged."""
    sim = SpaceRobotSim(mixed_designs(5) * 2)
    q0, u0 = random_state(sim, 60)
    sim.set_state(q0, u0)
    ref = SpaceRobotSim(mixed_designs(5) * 2)
    ref.set_state(q0, u0)
    tau = 0.1 * torch.ones(sim.num_envs, sim.nv, dtype=torch.float64)
    bad = tau.clone()
    bad[2, 7] = float("nan")
    bad[4, 0] = float("inf")
    sim.step(bad)
    ref.step(tau)
    q, u = sim.state()
    assert sim.nonfinite.tolist() == [False, False, True, False, True, False]
    assert torch.equal(q[[2, 4]], q0[[2, 4]]) and torch.equal(u[[2, 4]], u0[[2, 4]])
    ok = [0, 1, 3, 5]
    assert torch.equal(q[ok], ref.state()[0][ok]) and torch.equal(u[ok], ref.state()[1][ok])
    assert torch.isfinite(q).all()
    sim.step(tau)  # the flag clears once the input is good again
    assert not sim.nonfinite.any()


def test_state_views_are_zero_copy_and_rollout_shapes():
    sim = SpaceRobotSim(RobotDesign.from_form_factor("24U"), num_envs=2)
    q, u = sim.state()
    q[:, 7] = 0.5  # writing the view writes the simulator state
    assert sim.state()[0][0, 7] == 0.5
    qs, us = sim.rollout(torch.zeros(4, 2, sim.nv, dtype=torch.float64))
    assert qs.shape == (5, 2, 12) and us.shape == (5, 2, 11)
    assert torch.equal(qs[-1], sim.state()[0])


def test_end_effector_and_euler_angles():
    d = RobotDesign.from_form_factor("24U")
    sim = SpaceRobotSim(d)
    ee = sim.end_effector_pose()[0].numpy()
    reach = d.base_dims[0] / 2 + d.reach + d.end_effector.height
    assert np.allclose(ee[:3], [reach, 0, 0]) and np.allclose(ee[3:], [0, 0, 0, 1])
    # Bend joint 2 (about z) by 90 deg: the arm now points along +y from the shoulder.
    q, _ = sim.state()
    q[0, 8] = math.pi / 2
    ee = sim.end_effector_pose()[0].numpy()
    assert np.allclose(ee[:3], [d.base_dims[0] / 2, reach - d.base_dims[0] / 2, 0], atol=1e-12)
    # A base yaw of 0.3 rad and pitch of 0.2 rad come back as Euler angles (Z-Y-X).
    yaw, pitch = 0.3, 0.2
    qz = np.array([0, 0, math.sin(yaw / 2), math.cos(yaw / 2)])
    qy = np.array([0, math.sin(pitch / 2), 0, math.cos(pitch / 2)])
    x1, y1, z1, w1 = qz
    x2, y2, z2, w2 = qy
    prod = [
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
    ]
    q[0, 3:7] = torch.tensor(prod)
    assert np.allclose(sim.euler_angles()[0].numpy(), [0.0, pitch, yaw])


def test_inverse_dynamics_inverts_forward_dynamics():
    sim = SpaceRobotSim(mixed_designs(6))
    q, u = random_state(sim, 61)
    torch.manual_seed(0)
    tau = torch.randn(sim.num_envs, sim.nv, dtype=torch.float64)
    udot = sim.forward_dynamics(tau, q, u)
    assert torch.allclose(sim.inverse_dynamics(udot, q, u), tau, atol=1e-9)
    D, c = sim.mass_matrix(q), sim.bias_forces(q, u)
    assert torch.allclose(torch.einsum("nij,nj->ni", D, udot) + c, tau, atol=1e-9)


@pytest.mark.skipif(not cuda_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu():
    designs = mixed_designs(5)
    cpu, gpu = SpaceRobotSim(designs), SpaceRobotSim(designs, device="cuda:0")
    q, u = random_state(cpu, 62)
    cpu.set_state(q, u)
    gpu.set_state(q.cuda(), u.cuda())
    torch.manual_seed(0)
    tau = torch.randn(20, 3, cpu.nv, dtype=torch.float64)
    qc, _ = cpu.rollout(tau)
    qg, _ = gpu.rollout(tau.cuda())
    assert torch.allclose(qc, qg.cpu(), atol=1e-9)


def test_aba_agrees_with_crba():
    designs = mixed_designs(5)
    crba, aba = SpaceRobotSim(designs), SpaceRobotSim(designs, algorithm="aba")
    q, u = random_state(crba, 63)
    torch.manual_seed(0)
    tau = torch.randn(crba.num_envs, crba.nv, dtype=torch.float64)
    a1, a2 = crba.forward_dynamics(tau, q, u), aba.forward_dynamics(tau, q, u)
    assert torch.allclose(a1, a2, rtol=0, atol=1e-10 * a1.abs().max())
    with pytest.raises(ValueError, match=r"algorithm='featherstone'"):
        SpaceRobotSim(designs, algorithm="featherstone")
