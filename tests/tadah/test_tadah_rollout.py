"""The whole-trajectory PID kernel (tadah.rollout) against the step loop (tracking.track)."""

import math

import numpy as np
import pytest
import torch

from warp_spacebot.design import RobotDesign
from warp_spacebot.missions import quintic_trajectory, table_3_3_poses
from warp_spacebot.sim import SpaceRobotSim
from warp_spacebot.tadah import objectives as obj
from warp_spacebot.tadah.rollout import steps_for, tracked_runs
from warp_spacebot.tadah.spacecraft import base_requirements
from warp_spacebot.tadah.tracking import pid_gains, track

DT = 0.02


def _cases():
    designs = [
        RobotDesign.from_form_factor("6U", link_lengths=(0, 0.3, 0.25, 0.05, 0)),
        RobotDesign.from_form_factor("24U", link_lengths=(0, 0.3, 0.25, 0.05, 0)).with_payload(
            13.2, (2.0, 0.4, 0.4)
        ),
    ]
    r0, r1 = table_3_3_poses("relocate", 5)
    g0, g1 = table_3_3_poses("grasp", 5)
    return designs, np.stack([r0, g0]), np.stack([r1, g1])


def _reference(designs, start, final, duration, mode):
    sim = SpaceRobotSim(designs, dt=DT)
    trs = [quintic_trajectory(a, b, duration, DT) for a, b in zip(start, final, strict=True)]
    qd = torch.as_tensor(np.stack([t.q for t in trs], 1))
    ud = torch.as_tensor(np.stack([t.u for t in trs], 1))
    res = track(sim, qd, ud, pid_gains(len(designs), sim.nv, mode), mode=mode)
    return sim, qd, res


@pytest.mark.parametrize("mode", ["free_flying", "free_floating"])
def test_one_launch_equals_the_step_by_step_loop(mode):
    """One launch reproduces tracking.track's loads, objectives and final state to 1e-9."""
    designs, start, final = _cases()
    run = tracked_runs(designs, start, final, 2.0, DT, mode=mode, objectives=True)
    sim, qd, res = _reference(designs, start, final, 2.0, mode)
    assert not run.nonfinite.any() and not res.nonfinite.any()
    assert run.launches == 1 and list(run.steps) == [100, 100]
    np.testing.assert_allclose(run.q_final, res.q[-1], rtol=0, atol=1e-10)
    req = base_requirements(res.tau, res.u, DT)
    F4, F5 = obj.coupling_objectives(res.tau)
    ref = {
        "torque": req["torque"],
        "impulse": req["impulse"],
        "power": req["arm_power"],
        "F4": F4,
        "F5": F5,
        "F3_full": obj.end_effector_error(res.ee_pos, res.ee_pos_des),
        "max_force": res.tau[:, :, :3].norm(dim=-1).amax(0),
        "max_torque_norm": res.tau[:, :, 3:6].norm(dim=-1).amax(0),
        "base_position_error": (res.q[:, :, :3] - qd[:, :, :3]).norm(dim=-1).amax(0),
        "joint_error": (res.q[:, :, 7:] - qd[:, :, 7:]).abs().amax(dim=(0, 2)),
        "F4_peak": res.tau[:, :, :6].norm(dim=-1).amax(0),
        "F5_peak": res.tau[:, :, 6:].norm(dim=-1).amax(0),
        "joint_power_peak": req["joint_power_peak"],
        "wheel_torque_l1_peak": req["wheel_torque_l1"],
    }
    for name, want in ref.items():
        np.testing.assert_allclose(run[name], want, rtol=1e-9, atol=1e-12, err_msg=name)
    # F3 (eq. 4.6): the arm's configuration on the reference base
    mixed = qd.clone()
    mixed[:, :, 7:] = res.q[:, :, 7:]
    ee = torch.stack([sim.end_effector_pose(mixed[k])[:, :3] for k in range(len(mixed))])
    np.testing.assert_allclose(
        run["F3_arm"], obj.end_effector_error(ee, res.ee_pos_des), rtol=1e-9, atol=1e-14
    )
    if mode == "free_floating":
        assert torch.all(run["F4"] == 0) and torch.all(run["base_position_error"] > 0)
    else:
        # relocating with a held arm: the base tracking error is the end-effector error,
        # the arm-only error (eq. 4.6) is ~0 by comparison
        assert run["F3_arm"][0] < 1e-3 * run["F3_full"][0]


def test_envs_of_different_durations_share_a_launch():
    """Envs with different durations in one launch equal separate launches."""
    designs, start, final = _cases()
    both = tracked_runs(designs, start, final, [1.0, 3.0], DT)
    for i, T in enumerate((1.0, 3.0)):
        one = tracked_runs(designs[i : i + 1], start[i : i + 1], final[i : i + 1], T, DT)
        np.testing.assert_allclose(both.values[i], one.values[0], rtol=1e-12, atol=0)
    assert list(both.steps) == [50, 150] and np.allclose(both.durations, [1.0, 3.0])
    assert float(both["power"][1]) == pytest.approx(float(both["power_sum"][1]) / 150)


def test_bad_input_is_flagged_not_raised():
    """A NaN pose flags its env and leaves the others alone."""
    designs, start, final = _cases()
    start = start.copy()
    start[1, 8] = math.nan
    run = tracked_runs(designs, start, final, 1.0, DT)
    assert run.nonfinite.tolist() == [False, True]
    assert torch.isnan(run.values[1]).all() and torch.isfinite(run.values[0]).all()


def test_argument_errors():
    """Bad shapes, modes and durations raise ValueError."""
    designs, start, final = _cases()
    with pytest.raises(ValueError, match="start"):
        tracked_runs(designs, start[:, :5], final, 1.0, DT)
    with pytest.raises(ValueError, match="mode"):
        tracked_runs(designs, start, final, 1.0, DT, mode="hover")
    with pytest.raises(ValueError, match="duration"):
        steps_for(-1.0, DT)
    assert steps_for(1.0, 0.02) == 50 and steps_for(1.001, 0.02) == 51
