"""Ta-DAH objectives on cases with known answers (eqs. 4.4-4.13)."""

import math

import numpy as np
import pytest
import torch

from warp_spacebot.design import RobotDesign
from warp_spacebot.missions import task_trajectory
from warp_spacebot.sim import SpaceRobotSim
from warp_spacebot.tadah import objectives as obj


def test_reach_is_sum_of_links():
    """F1 (eq. 4.4) is the sum of the link lengths."""
    links = torch.tensor([[0.0, 0.3, 0.25, 0.05, 0.0], [0.0, 0.1, 0.1, 0.1, 0.0]])
    assert torch.allclose(obj.reach(links), torch.tensor([0.6, 0.3], dtype=torch.float64))


@pytest.mark.parametrize(
    "l2,l3,th2,th3", [(0.3, 0.2, 0.1, 0.7), (0.25, 0.15, -1.0, 2.5), (0.2, 0.3, 0.4, 0.0)]
)
def test_planar_two_link_manipulability_formula(l2, l3, th2, th3):
    """Yoshikawa's measure of a planar two-link arm is l2 l3 |sin theta3|."""
    s2, c2 = math.sin(th2), math.cos(th2)
    s23, c23 = math.sin(th2 + th3), math.cos(th2 + th3)
    J = torch.tensor(
        [[-l2 * s2 - l3 * s23, -l3 * s23], [l2 * c2 + l3 * c23, l3 * c23]], dtype=torch.float64
    )
    assert float(obj.manipulability(J)) == pytest.approx(l2 * l3 * abs(math.sin(th3)), abs=1e-7)


def test_planar_two_link_from_the_robot_jacobian():
    """Joints 2 and 3 of the 5-joint arm form a planar two-link arm.

    Both turn about z with the rest straight, in the base's x-y plane: link 2 from joint 2 to
    joint 3, 'link 3' from joint 3 to the end effector.
    """
    design = RobotDesign.from_form_factor("24U", link_lengths=(0.0, 0.3, 0.2, 0.1, 0.0))
    angles = [0.3, 1.1, -2.0]
    sim = SpaceRobotSim(design, num_envs=len(angles))
    q = torch.zeros(len(angles), sim.nq, dtype=torch.float64)
    q[:, 6] = 1.0
    q[:, 7 + 2] = torch.tensor(angles, dtype=torch.float64)  # theta_3
    q[:, 7 + 1] = 0.2  # theta_2
    J = obj.arm_jacobian(sim, q)
    assert J.shape == (3, 6, 5)
    poses, ee = sim.body_poses(q), sim.end_effector_pose(q)
    l2 = (poses[:, 3, :3] - poses[:, 2, :3]).norm(dim=1)
    l3 = (ee[:, :3] - poses[:, 3, :3]).norm(dim=1)
    planar = J[:, :2, 1:3]  # linear x, y rows; joints 2 and 3
    expect = l2 * l3 * torch.sin(torch.tensor(angles, dtype=torch.float64)).abs()
    assert torch.allclose(obj.manipulability(planar), expect, atol=1e-10)
    # the Jacobian itself agrees with a finite difference of the end-effector position
    h = 1e-6
    qp = q.clone()
    qp[:, 7 + 3] += h
    fd = (sim.end_effector_pose(qp)[:, :3] - ee[:, :3]) / h
    assert torch.allclose(J[:, :3, 3], fd, atol=1e-5)


def test_manipulability_convention_for_fewer_joints_than_rows():
    """Fewer joints than rows: sqrt(det(J^T J)); more: sqrt(det(J J^T))."""
    g = torch.Generator().manual_seed(0)
    J = torch.randn(6, 5, generator=g, dtype=torch.float64)
    assert float(obj.manipulability(J)) == pytest.approx(math.sqrt(torch.linalg.det(J.T @ J)))
    J7 = torch.randn(6, 7, generator=g, dtype=torch.float64)
    assert float(obj.manipulability(J7)) == pytest.approx(math.sqrt(torch.linalg.det(J7 @ J7.T)))


def _held_base_motion(design, payload_masses):
    """Generalized forces along the grasp joint motion with the base held still (T, N, nv)."""
    tr = task_trajectory("grasp", 5, duration=0.5, dt=0.01)
    designs = [design.with_payload(m, (0.4, 0.4, 0.4)) if m > 0 else design for m in payload_masses]
    sim = SpaceRobotSim(designs)
    N = len(designs)
    q = torch.as_tensor(tr.q)[:, None].expand(-1, N, -1)
    u = torch.as_tensor(tr.u)[:, None].expand(-1, N, -1)
    a = torch.as_tensor(tr.udot)[:, None].expand(-1, N, -1)
    return obj.generalized_forces(sim, q, u, a), sim


def test_f4_zero_for_a_motionless_arm():
    """A still robot needs no base wrench and no joint torque."""
    design = RobotDesign.from_form_factor("24U")
    sim = SpaceRobotSim(design, num_envs=2)
    q = torch.zeros(4, 2, sim.nq, dtype=torch.float64)
    q[..., 6] = 1.0
    q[..., 7:] = torch.tensor([0.1, -0.4, 0.7, 0.2, 0.3], dtype=torch.float64)
    zeros = torch.zeros(4, 2, sim.nv, dtype=torch.float64)
    F4, F5 = obj.coupling_objectives(obj.generalized_forces(sim, q, zeros, zeros))
    assert torch.all(F4.abs() < 1e-12) and torch.all(F5.abs() < 1e-12)


def test_f4_grows_with_payload_mass():
    """F4 and F5 grow with the payload along the same motion."""
    tau, _ = _held_base_motion(RobotDesign.from_form_factor("24U"), [0.0, 5.0, 13.2, 50.0])
    F4, F5 = obj.coupling_objectives(tau)
    assert F4[0] > 0
    assert torch.all(F4[1:] > F4[:-1]) and torch.all(F5[1:] > F5[:-1])


def test_recorded_forces_equal_inverse_dynamics_of_the_motion():
    """Eq. 4.9 by inverse dynamics equals the recorded PID forces (what the pipeline sums)."""
    from warp_spacebot.tadah.tracking import pid_gains, track

    tr = task_trajectory("fine_manipulation", 5, duration=0.1, dt=0.01)
    sim = SpaceRobotSim(RobotDesign.from_form_factor("12U"), num_envs=1)
    res = track(sim, tr.q, tr.u, pid_gains(1, sim.nv, "free_flying"))
    T = res.tau.shape[0]
    udot = torch.stack(
        [sim.forward_dynamics(res.tau[k], res.q[k], res.u[k]).clone() for k in range(T)]
    )
    tau_id = obj.generalized_forces(sim, res.q[:T], res.u[:T], udot)
    assert torch.allclose(tau_id, res.tau, atol=1e-8, rtol=1e-8)


def test_normalise_and_cost():
    """Eq. 4.12 normalisation and the eq. 4.13 signs and weights."""
    F = torch.tensor(
        [[1.0, 2.0, 3.0, 4.0, 5.0], [2.0, 4.0, 6.0, 8.0, 10.0], [math.nan, 1.0, 1.0, 1.0, 1.0]],
        dtype=torch.float64,
    )
    Fb, fmax = obj.normalise(F)
    assert torch.allclose(fmax, F[1])
    assert torch.allclose(Fb[0], torch.full((5,), 0.5, dtype=torch.float64))
    c = obj.cost(Fb)
    assert c[0] == pytest.approx(0.5) and c[1] == pytest.approx(1.0) and math.isinf(c[2])
    c2 = obj.cost(Fb, (2.0, 0.0, 0.0, 0.0, 1.0))
    assert c2[1] == pytest.approx(-1.0)
    # a zero maximum leaves the objective at 0
    Fz = F[:2].clone()
    Fz[:, 3] = 0.0
    assert torch.all(obj.normalise(Fz)[0][:, 3] == 0)


@pytest.mark.parametrize(
    "bad", [(1, 1, 1, 1), (1, 1, 1, 1, -1), (0, 0, 0, 0, 0), (1, 1, math.nan, 1, 1), "abc"]
)
def test_bad_weights_are_rejected(bad):
    """Weights must be five finite numbers >= 0, not all zero."""
    with pytest.raises(ValueError, match="weights"):
        obj.check_weights(bad)
    np.testing.assert_equal(obj.check_weights((1, 2, 3, 4, 5)), (1.0, 2.0, 3.0, 4.0, 5.0))


@pytest.mark.parametrize("nm", [5, 6, 7])
def test_fig_4_2_arms_never_have_rank_six(nm):
    """Eq. 4.5 as printed (sqrt det J J^T, 6 rows) is 0 for every fig. 4.2 arm.

    The joints between the two rolls turn about parallel z axes, so J has rank min(Nm, 5).
    F2 uses the product of those nonzero singular values, exactly 0 at a singular (straight)
    pose.
    """
    from warp_spacebot.missions import table_3_3_poses

    links = {
        5: (0, 0.3, 0.25, 0.05, 0),
        6: (0, 0.25, 0.15, 0.2, 0.15, 0),
        7: (0, 0.2, 0.15, 0.15, 0.15, 0.1, 0),
    }[nm]
    sim = SpaceRobotSim(RobotDesign.from_form_factor("24U", link_lengths=links), num_envs=4)
    q = torch.zeros(4, sim.nq, dtype=torch.float64)
    q[:, 6] = 1.0
    q[1, 7:] = torch.as_tensor(table_3_3_poses("fine_manipulation", nm)[1][6:])
    g = torch.Generator().manual_seed(nm)
    q[2:, 7:] = torch.rand(2, nm, generator=g, dtype=torch.float64) * 2 - 1
    J = obj.arm_jacobian(sim, q)
    sv = torch.linalg.svdvals(J)
    assert obj.arm_rank(nm) == 5
    assert torch.all(sv[1:, 4] > 1e-3 * sv[1:, 0])  # rank 5 away from the straight pose
    if nm >= 6:
        assert torch.all(sv[:, 5] < 1e-12 * sv[:, 0])  # never rank 6
        literal = torch.sqrt(torch.clamp(torch.linalg.det(J @ J.transpose(1, 2)), min=0))
        assert torch.all(literal < 1e-5 * sv[:, :5].prod(-1).max())  # round-off, not signal
    F2 = obj.manipulability(J, rank=obj.arm_rank(nm))
    assert F2[0] == 0.0 and torch.all(F2[1:] > 0)  # q = 0: the straight arm is singular
    assert torch.allclose(F2[1:], sv[1:, :5].prod(-1))
    if nm == 5:
        JtJ = J.transpose(1, 2) @ J
        assert torch.allclose(F2[1:], torch.sqrt(torch.linalg.det(JtJ[1:])))
    with pytest.raises(ValueError, match="rank"):
        obj.manipulability(J, rank=7)
