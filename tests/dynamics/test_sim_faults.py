"""SpaceRobotSim under bad input: flagged faults, and errors that name the argument."""

import math

import numpy as np
import pytest
import torch

from warp_spacebot.design import RobotDesign
from warp_spacebot.kernels.integrators import MAX_SPEED
from warp_spacebot.sim import SpaceRobotSim

#: The 5-joint arm most tests use (its kernels are compiled once for all of them).
DESIGN = RobotDesign.from_form_factor("24U", link_lengths=(0.0, 0.298, 0.252, 0.052, 0.0))


@pytest.fixture(scope="module")
def sim():
    return SpaceRobotSim(DESIGN, num_envs=4)


def _moving(sim):
    sim.reset()
    q, u = (t.clone() for t in sim.state())
    u[:, 6:] = 0.1
    sim.set_state(q, u)
    return q, u


def test_diverged_and_zero_quaternion_envs_keep_their_state_and_are_flagged(sim):
    """tau = 1e30 used to drive the velocities to 9e213 unflagged, a zero quaternion to act as
    the identity rotation; now both envs keep their state (flags 3 and 1), the others move."""
    q0, u0 = _moving(sim)
    tau = torch.zeros(4, sim.nv, dtype=torch.float64)
    tau[1, 6] = 1e30
    sim.step(tau)  # env 1 diverges
    assert sim.flags.tolist() == [0, 3, 0, 0] and sim.nonfinite.tolist() == [0, 1, 0, 0]
    q, u = sim.state()
    assert torch.equal(q[1], q0[1]) and torch.equal(u[1], u0[1])
    assert not torch.equal(q[0], q0[0]) and float(u.abs().max()) < MAX_SPEED
    qz, uz = (t.clone() for t in sim.state())
    qz[2, 3:7] = 0.0  # through the zero-copy views, as a user could
    sim.state()[0].copy_(qz)
    sim.step(torch.zeros(4, sim.nv))
    assert sim.flags.tolist() == [0, 0, 1, 0]
    assert sim.state()[0][2, 3:7].abs().sum() == 0  # kept, not turned into (0, 0, 0, 1)
    with pytest.raises(ValueError, match=r"q\[2, 3:7\]=\[0.0, 0.0, 0.0, 0.0\] is not allowed"):
        sim.set_state(qz, uz)
    nan_tau = torch.zeros(4, sim.nv)
    nan_tau[3, 0] = math.nan
    sim.reset()
    sim.step(nan_tau)
    assert sim.flags.tolist() == [0, 0, 0, 1]


def test_differentiable_step_returns_nan_rows_for_flagged_envs(sim):
    """NaN tau used to return the old state as the next one, with no flag."""
    q0, u0 = _moving(sim)
    tau = torch.zeros(4, sim.nv, dtype=torch.float64, requires_grad=True)
    bad = tau.detach().clone()
    bad[0, 2] = math.nan
    bad[2, 6] = 1e30
    t = (tau + bad).requires_grad_(True)
    qn, un = sim.differentiable_step((q0, u0), t)
    assert sim.differentiable_flags.tolist() == [1, 0, 3, 0]
    assert bool(qn[[0, 2]].isnan().all()) and bool(un[[0, 2]].isnan().all())
    assert bool(torch.isfinite(qn[[1, 3]]).all()) and not torch.equal(qn[1], q0[1])
    un[[1, 3]].sum().backward()
    assert bool(torch.isfinite(tau.grad).all())


def test_bad_arguments_name_the_field():
    for n in (True, 2.0, 0, "4"):
        with pytest.raises(ValueError, match=f"num_envs={n!r} is not allowed"):
            SpaceRobotSim(DESIGN, num_envs=n)
    sim = SpaceRobotSim(DESIGN, num_envs=np.int64(3))
    assert sim.num_envs == 3
    with pytest.raises(ValueError, match="tau='abc' is not allowed: expected an array of numbers"):
        sim.step("abc")
    q, u = (t.clone() for t in sim.state())
    for ids in ([-1], [3], [0, 0], [True, False, True], [0.5]):
        with pytest.raises(ValueError, match="env_ids="):
            sim.set_state(q[: len(ids)], u[: len(ids)], env_ids=ids)
    d = sim.design_vector()
    with pytest.raises(ValueError, match="env_ids=\\[-1\\] is not allowed"):
        sim.set_design_vector(d[:1], env_ids=[-1])
    lay = sim.layout
    heavy = d.clone()
    heavy[:, lay.payload_mass] = 5.0  # as RobotDesign: mass without a size is refused
    with pytest.raises(
        ValueError,
        match=r"design\[0\].px=0.0 is not allowed: a payload of "
        r"m_payload=5.0 kg needs a size > 0",
    ):
        sim.set_design_vector(heavy)
    heavy[:, lay.payload_size] = 0.2
    sim.set_design_vector(heavy)  # a real payload is fine
    with pytest.raises(ValueError):  # and RobotDesign agrees on the first case
        DESIGN.with_payload(5.0, (0.0, 0.0, 0.0)).replace()
