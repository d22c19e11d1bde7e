"""Test 5 of issue 2: dynamic coupling (thesis figs. 4.5, 4.6).

The same arm motion (table 3.3 grasp, 5 joints, tracked by the free-floating computed-torque
controller, so every robot's joints follow the same trajectory) moves a small base more than
a large one.

Measured with the Ta-DAH arm and mid-range masses (max over the motion; position [mm],
attitude [rad]): 3U 3.49 / 0.175, 6U 1.90 / 0.130, 12U 1.14 / 0.110, 18U 1.10 / 0.090,
24U 1.26 / 0.0730, 27U 1.27 / 0.0737. The attitude deviation falls monotonically from 3U to
24U; the 27U cube (0.3 m) deviates as much as the 24U slab (0.4 x 0.2 x 0.3 m) within 1%,
and the linear deviation grows again past 18U because the arm mounts on the +X face, at
dx / 2 from the base centre, so longer bases swing the arm on a longer lever. The strict
3U..27U monotonicity that issue 2 asks for therefore does not hold for this model (see the
issue note); what physics guarantees, and what is tested, is: 3U deviates far more than 27U,
the attitude deviation falls monotonically 3U..24U, and at a fixed geometry the deviation
falls monotonically with base mass.
"""

import numpy as np
import pytest
import torch

from warp_spacebot import FORM_FACTORS, RobotDesign
from warp_spacebot.control import track_joint_trajectory
from warp_spacebot.missions.trajectories import task_trajectory
from warp_spacebot.sim import SpaceRobotSim


def _base_deviation(designs, task="grasp"):
    tr = task_trajectory(task, 5)
    sim = SpaceRobotSim(designs)
    q, _ = sim.state()
    q[:, 7:] = torch.as_tensor(tr.q[0, 7:])
    qs, _, _ = track_joint_trajectory(sim, tr.q[:, 7:], tr.u[:, 6:], tr.udot[:, 6:])
    # Every arm followed the same motion: the comparison is fair.
    assert (qs[-1, :, 7:] - torch.as_tensor(tr.q[-1, 7:])).abs().max() < 1e-3
    position = (qs[:, :, :3] - qs[0, :, :3]).norm(dim=2).amax(0).numpy()
    attitude = (2 * torch.acos(qs[:, :, 6].abs().clamp(max=1.0))).amax(0).numpy()
    return position, attitude


@pytest.mark.parametrize("task", ["grasp", "fine_manipulation"])
def test_small_base_deviates_more_than_large_base(task):
    names = list(FORM_FACTORS)
    position, attitude = _base_deviation([RobotDesign.from_form_factor(f) for f in names], task)
    print(
        task, dict(zip(names, np.round(position * 1e3, 3))), dict(zip(names, np.round(attitude, 4)))
    )
    assert position[0] > 2.5 * position[-1]
    assert attitude[0] > 2.0 * attitude[-1]
    assert np.all(np.diff(attitude[:5]) < 0), "attitude deviation must fall from 3U to 24U"


def test_deviation_falls_monotonically_with_base_mass():
    """Same base geometry (24U), masses across and beyond table 3.4: heavier moves less."""
    masses = [6.0, 12.0, 20.0, 27.0, 32.5, 37.5, 60.0, 100.0]
    designs = [RobotDesign(base_dims=FORM_FACTORS["24U"].dims, base_mass=m) for m in masses]
    position, attitude = _base_deviation(designs)
    assert np.all(np.diff(position) < 0) and np.all(np.diff(attitude) < 0), (position, attitude)
