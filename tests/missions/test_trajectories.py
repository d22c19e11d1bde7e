"""Table 3.3 trajectories: quintic boundary conditions, exact final poses, state layout."""

from __future__ import annotations

import numpy as np
import pytest

from warp_spacebot.missions import trajectories as tr
from warp_spacebot.missions.components import Task

TASKS = ["fine_manipulation", "grasp", "relocate"]


def _quat_mul(a, b):
    """Hamilton product of (x, y, z, w) quaternions, (..., 4)."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


@pytest.mark.parametrize("nm", [5, 6, 7])
@pytest.mark.parametrize("task", TASKS)
def test_reaches_table_poses_exactly(task, nm):
    traj = tr.task_trajectory(task, nm, duration=2.0, dt=0.01)
    assert traj.num_steps == 200 and traj.q.shape == (201, 7 + nm)
    assert traj.u.shape == traj.udot.shape == (201, 6 + nm)
    start_raw, final_raw = tr.TABLE_3_3[nm][Task(task)]
    for raw, row in ((start_raw, traj.q[0]), (final_raw, traj.q[-1])):
        raw = np.asarray(raw, dtype=float)
        # printed values (padded with zero joint angles where the row is short)
        joints = np.zeros(nm)
        joints[: max(0, len(raw) - 6)] = np.deg2rad(raw[6 : 6 + nm])
        np.testing.assert_array_equal(row[:3], raw[:3])
        np.testing.assert_array_equal(row[7:], joints)
        np.testing.assert_array_equal(row[3:7], [0.0, 0.0, 0.0, 1.0])  # all base angles are 0
    for arr in (traj.u, traj.udot):
        np.testing.assert_array_equal(arr[0], 0.0)
        np.testing.assert_array_equal(arr[-1], 0.0)


def test_corrections_cover_every_wrong_row():
    wrong = {(nm, t, w) for nm, t, w, *_ in tr.TABLE_3_3_CORRECTIONS}
    for nm, rows in tr.TABLE_3_3.items():
        for task, (start, final) in rows.items():
            for which, row in (("start", start), ("final", final)):
                assert (len(row) != 6 + nm) == ((nm, task, which) in wrong)
                if len(row) != 6 + nm:
                    assert all(v == 0 for v in row[3:])  # padding is unambiguous
    assert (7, Task.GRASP, "final") in wrong  # the one the issue names
    s, f = tr.table_3_3_poses("grasp", 7)
    assert s.shape == f.shape == (13,)


def test_table_3_2_semantics():
    """Table 3.2: fine manipulation and grasp keep the base still, relocate keeps the arm."""
    for nm in (5, 6, 7):
        for task in ("fine_manipulation", "grasp"):
            traj = tr.task_trajectory(task, nm)
            assert np.all(traj.q[:, :7] == traj.q[0, :7])
            assert np.ptp(traj.q[:, 7:], axis=0).max() > np.deg2rad(20)
        traj = tr.task_trajectory("relocate", nm)
        assert np.all(traj.q[:, 7:] == traj.q[0, 7:])
        assert np.linalg.norm(traj.q[-1, :3] - traj.q[0, :3]) == pytest.approx(np.sqrt(3.0))


def test_quintic_blend_properties():
    tau = np.linspace(0.0, 1.0, 1001)
    s, ds, dds = tr.quintic_blend(tau)
    assert s[0] == 0.0 and s[-1] == 1.0
    assert ds[0] == ds[-1] == 0.0 and dds[0] == 0.0 and dds[-1] == 0.0
    assert np.all(np.diff(s) >= 0.0)  # monotone: no overshoot of the final pose
    h = tau[1] - tau[0]
    np.testing.assert_allclose(np.gradient(s, h)[1:-1], ds[1:-1], atol=1e-4)
    np.testing.assert_allclose(np.gradient(ds, h)[1:-1], dds[1:-1], atol=1e-3)
    # velocity peak of a quintic is 15/8 of the mean rate
    assert ds.max() == pytest.approx(15.0 / 8.0, rel=1e-6)


def test_velocity_and_acceleration_consistent_with_positions():
    """Finite differences of q reproduce u (incl. the body-frame angular velocity) and udot."""
    nm = 6
    start = np.r_[0.1, -0.2, 0.3, np.deg2rad([20.0, -30.0, 40.0]), np.linspace(-0.5, 0.5, nm)]
    final = np.r_[1.0, 0.5, -0.7, np.deg2rad([-10.0, 25.0, 170.0]), np.linspace(1.0, -1.0, nm)]
    dt = 1e-4
    traj = tr.quintic_trajectory(start, final, duration=1.0, dt=dt)
    q, u, ud = traj.q, traj.u, traj.udot
    np.testing.assert_allclose(np.linalg.norm(q[:, 3:7], axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(q[0], tr.pose_to_q(start), atol=0)
    np.testing.assert_allclose(q[-1], tr.pose_to_q(final), atol=0)
    # linear and joint velocities
    fd = (q[2:] - q[:-2]) / (2 * dt)
    np.testing.assert_allclose(fd[:, :3], u[1:-1, :3], atol=1e-6)
    np.testing.assert_allclose(fd[:, 7:], u[1:-1, 6:], atol=1e-6)
    # body angular velocity: qdot = 0.5 * q (x) (omega, 0)
    qdot = fd[:, 3:7]
    omega = 2.0 * _quat_mul(
        q[1:-1, 3:7] * np.array([-1.0, -1.0, -1.0, 1.0]), qdot
    )  # conj(q) (x) qdot
    np.testing.assert_allclose(omega[:, :3], u[1:-1, 3:6], atol=1e-6)
    np.testing.assert_allclose(omega[:, 3], 0.0, atol=1e-6)
    fdu = (u[2:] - u[:-2]) / (2 * dt)
    np.testing.assert_allclose(fdu, ud[1:-1], atol=1e-4)


def test_quaternion_convention():
    """Yaw about z by 90 deg maps the base x axis onto the world y axis."""
    q = tr.base_angles_to_quat(np.array([0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(q, [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-15)
    q = tr.base_angles_to_quat(np.array([np.pi / 2, 0.0, 0.0]))
    np.testing.assert_allclose(q, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-15)


@pytest.mark.parametrize(
    "call, words",
    [
        (lambda: tr.task_trajectory("dance", 5), ["dance", "fine_manipulation", "grasp"]),
        (lambda: tr.task_trajectory("grasp", 4), ["nm=4", "[5, 6, 7]"]),
        (lambda: tr.task_trajectory("grasp", 5, duration=0.0), ["duration", "> 0"]),
        (lambda: tr.task_trajectory("grasp", 5, duration=-1.0), ["duration", "> 0"]),
        (lambda: tr.task_trajectory("grasp", 5, duration=1.005, dt=0.01), ["whole number"]),
        (lambda: tr.pose_from_table([0] * 10, 5), ["length 10", "11"]),
        (lambda: tr.quintic_trajectory(np.zeros(11), np.zeros(12)), ["11", "12"]),
    ],
)
def test_bad_input_raises_value_error(call, words):
    with pytest.raises(ValueError) as exc:
        call()
    for w in words:
        assert w in str(exc.value)
