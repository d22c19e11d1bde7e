"""Batched PID (eq. 4.1): tracking, base modes, one launch set per step for the whole batch."""

import numpy as np
import pytest
import torch

from warp_spacebot.design import RobotDesign
from warp_spacebot.missions import quintic_trajectory
from warp_spacebot.sim import SpaceRobotSim
from warp_spacebot.tadah.tracking import PIDConfig, pid_gains, track


def _slow(nm=5, duration=2.0, dt=0.01):
    final = np.zeros(6 + nm)
    final[6:] = np.radians([10, -8, 12, 6, -10][:nm])
    return quintic_trajectory(np.zeros(6 + nm), final, duration=duration, dt=dt)


@pytest.mark.parametrize("mode", ["free_flying", "free_floating"])
def test_pid_tracks_a_slow_trajectory_closely(mode):
    """The PID tracks a slow motion to well under 1 % in both base modes."""
    tr = _slow()
    designs = [
        RobotDesign.from_form_factor("24U"),
        RobotDesign.from_form_factor("6U").with_payload(13.2, (2.0, 0.4, 0.4)),
    ]
    sim = SpaceRobotSim(designs)
    res = track(sim, tr.q, tr.u, pid_gains(2, sim.nv, mode), mode=mode)
    assert not res.nonfinite.any()
    joint_err = (res.q[:, :, 7:] - torch.as_tensor(tr.q)[:, None, 7:]).abs().amax()
    assert joint_err < 2e-3  # rad, on a 12 deg (0.21 rad) motion: < 1 %
    if mode == "free_flying":
        assert (res.q[:, :, :3] - torch.as_tensor(tr.q)[:, None, :3]).norm(dim=-1).amax() < 1e-3
        assert res.tau[:, :, :6].abs().amax() > 0
    else:
        assert torch.all(res.tau[:, :, :6] == 0)  # no base control
        assert (res.q[:, :, :3]).norm(dim=-1).amax() > 0  # the base drifts by coupling


def test_pid_without_gains_does_not_track():
    """Control: zero gains leave the arm where it starts (so the tracking test can fail)."""
    tr = _slow()
    sim = SpaceRobotSim(RobotDesign.from_form_factor("24U"))
    res = track(sim, tr.q, tr.u, pid_gains(1, sim.nv, "free_flying", PIDConfig(0, 0)))
    err = (res.q[-1, 0, 7:] - torch.as_tensor(tr.q[-1, 7:])).abs().amax()
    assert err > 0.1


def test_launches_do_not_depend_on_batch_size():
    """The step loop's launch count does not grow with the batch."""
    tr = _slow(duration=0.1)
    counts = []
    for n in (1, 7):
        sim = SpaceRobotSim(RobotDesign.from_form_factor("12U"), num_envs=n)
        res = track(sim, tr.q, tr.u, pid_gains(n, sim.nv, "free_flying"))
        counts.append(res.launches)
        assert res.batch_size == n and res.q.shape == (11, n, 12)
    T = tr.num_steps
    assert counts[0] == counts[1] == 5 * T + 2


def test_bad_mode_is_rejected():
    """An unknown base mode raises ValueError."""
    with pytest.raises(ValueError, match="mode"):
        pid_gains(1, 11, "hover")
