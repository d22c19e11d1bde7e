"""Reference trajectories for controller-based design (Ta-DAH, thesis sec. 3.1.2, table 3.3).

Table 3.3 gives, for arms of 5, 6 and 7 joints, a start and a final pose of every degree of
freedom in the thesis coordinates of eq. 3.3,
``[x, y, z, alpha, beta, gamma, theta_1 .. theta_Nm]`` (N = 6 + Nm values): the first three in
m, the rest in degrees. They are converted to SI (rad) here, at the boundary, and joined by a
quintic with zero velocity and acceleration at both ends (the thesis's "high order
polynomial").

**State layout** (``docs/CONVENTIONS.md``): ``q`` (T+1, 7+Nm) = base COM position in the world
(3) [m], base orientation quaternion (x, y, z, w) (4), joint angles (Nm) [rad]; ``u`` and
``udot`` (T+1, 6+Nm) = base COM linear velocity in the world (3) [m/s], base angular velocity
in the base (body) frame (3) [rad/s], joint rates (Nm) [rad/s] (MuJoCo's free-joint
convention), and their time derivatives.

**Base angles -> quaternion.** The thesis does not state the convention of its base angles
(alpha, beta, gamma) (eq. 3.3, "attitude w.r.t. Sigma I"); every table 3.3 value is 0, so the
choice changes nothing for the thesis trajectories. We read them as roll alpha about x, pitch
beta about y, yaw gamma about z with ``R = Rz(gamma) Ry(beta) Rx(alpha)`` (aerospace z-y'-x''
intrinsic order, :func:`base_angles_to_quat`). The quintic interpolates the three angles, and
the body-frame angular velocity and acceleration follow from the exact Euler-rate map
(:func:`body_rates_from_angle_rates`), so ``q``, ``u`` and ``udot`` are mutually consistent for
any start and final angles (away from the pitch singularity beta = +-90 deg).

**Table 3.3's wrong row lengths.** A pose must have 6 + Nm values. The printed table has
rows of the wrong length: the 6-joint fine-manipulation and relocate start poses list 11
values for 12 DOF, and in the 7-joint block the fine-manipulation and relocate start poses,
the grasp final pose and the relocate final pose list 12 values for 13 DOF (the issue names
the grasp final pose; the others are checked by :data:`TABLE_3_3_CORRECTIONS`). Every short
row is zero past its base position (the relocate final pose is ``1, -1, 1`` then zeros), so
the missing values are unambiguous: **we pad such rows with zero joint angles** and record each
padding in :data:`TABLE_3_3_CORRECTIONS`. This repair is applied only to the printed table;
a pose given by the user with the wrong length raises ``ValueError``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from warp_spacebot.missions.components import Task, parse_task

__all__ = [
    "MAX_TRAJECTORY_STEPS",
    "TABLE_3_3",
    "TABLE_3_3_CORRECTIONS",
    "TABLE_3_3_JOINT_COUNTS",
    "Trajectory",
    "base_angles_to_quat",
    "body_rates_from_angle_rates",
    "body_accels_from_angle_rates",
    "pose_from_table",
    "pose_to_q",
    "quintic_blend",
    "quintic_trajectory",
    "table_3_3_poses",
    "trajectory_steps",
    "task_trajectory",
]

_FM, _GR, _RE = Task.FINE_MANIPULATION, Task.GRASP, Task.RELOCATE

#: Thesis table 3.3 exactly as printed: ``TABLE_3_3[nm][task] = (start, final)``, first three
#: values in m, the rest in degrees. Some rows have the wrong length (module docstring); use
#: :func:`table_3_3_poses` for the repaired SI poses.
TABLE_3_3: dict[int, dict[Task, tuple[tuple[float, ...], tuple[float, ...]]]] = {
    5: {
        _FM: ((0,) * 11, (0, 0, 0, 0, 0, 0, -5, 5, -20, -30, 90)),
        _GR: ((0, 0, 0, 0, 0, 0, 5, -5, 0, -45, -90), (0,) * 11),
        _RE: ((0,) * 11, (1, -1, 1) + (0,) * 8),
    },
    6: {
        _FM: ((0,) * 11, (0, 0, 0, 0, 0, 0, -5, 5, -20, -30, 20, 90)),
        _GR: ((0, 0, 0, 0, 0, 0, 5, -5, 0, -45, -20, -90), (0,) * 12),
        _RE: ((0,) * 11, (1, -1, 1) + (0,) * 9),
    },
    7: {
        _FM: ((0,) * 12, (0, 0, 0, 0, 0, 0, -5, 5, -20, -30, 20, 5, 90)),
        _GR: ((0, 0, 0, 0, 0, 0, 5, -5, 0, -45, -20, -30, -90), (0,) * 12),
        _RE: ((0,) * 12, (1, -1, 1) + (0,) * 9),
    },
}

#: Joint counts table 3.3 covers.
TABLE_3_3_JOINT_COUNTS: tuple[int, ...] = tuple(sorted(TABLE_3_3))


def _repair_row(values: tuple[float, ...], n: int) -> tuple[tuple[float, ...], bool]:
    """Pad a printed row to ``n`` values if that is unambiguous (zeros past the base position)."""
    if len(values) == n:
        return tuple(float(v) for v in values), False
    if any(v != 0 for v in values[3:]):  # pragma: no cover - no such row in the table
        raise AssertionError(f"table 3.3 row {values} cannot be repaired unambiguously")
    padded = tuple(float(v) for v in values[:n]) + (0.0,) * max(0, n - len(values))
    return padded, True


def _corrections() -> tuple[tuple[int, Task, str, int, int], ...]:
    out = []
    for nm, rows in TABLE_3_3.items():
        for task, (start, final) in rows.items():
            for which, row in (("start", start), ("final", final)):
                if len(row) != 6 + nm:
                    out.append((nm, task, which, len(row), 6 + nm))
    return tuple(out)


#: Every printed row of table 3.3 that has the wrong length, as
#: ``(nm, task, "start" | "final", printed length, required length 6 + nm)``. Each one is
#: zero past its base position and is padded with zero joint angles.
TABLE_3_3_CORRECTIONS: tuple[tuple[int, Task, str, int, int], ...] = _corrections()


def _check_nm(nm: int) -> int:
    if not isinstance(nm, (int, np.integer)) or int(nm) not in TABLE_3_3:
        raise ValueError(
            f"nm={nm!r} is not allowed: table 3.3 gives trajectories for "
            f"{list(TABLE_3_3_JOINT_COUNTS)} joints"
        )
    return int(nm)


def pose_from_table(values, nm: int) -> np.ndarray:
    """A table 3.3 style pose (m, m, m, deg ...) converted to SI.

    Args:
        values: 6 + ``nm`` numbers ``[x, y, z, alpha, beta, gamma, theta_1..theta_nm]``,
            positions in m, angles in degrees.
        nm: Number of arm joints.

    Returns:
        (6 + nm,) float64: positions [m], angles [rad].

    Raises:
        ValueError: Wrong number of values or non-finite values.
    """
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if nm < 0 or arr.shape[0] != 6 + nm:
        raise ValueError(
            f"pose of length {arr.shape[0]} is not allowed for nm={nm}: give 6 + nm = {6 + nm} "
            "values (x, y, z [m], alpha, beta, gamma, theta_1..theta_nm [deg])"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"pose {arr.tolist()} is not allowed: all values must be finite")
    out = arr.copy()
    out[3:] = np.deg2rad(arr[3:])
    return out


def table_3_3_poses(task: str | Task, nm: int) -> tuple[np.ndarray, np.ndarray]:
    """Start and final pose of a table 3.3 task, in SI, with the row lengths repaired.

    Args:
        task: ``"fine_manipulation"``, ``"grasp"`` or ``"relocate"`` (or a :class:`Task`).
        nm: Number of arm joints, 5, 6 or 7.

    Returns:
        ``(start, final)``, each (6 + nm,) float64 in thesis coordinates (eq. 3.3):
        base position [m], base angles (alpha, beta, gamma) [rad], joint angles [rad].

    Raises:
        ValueError: Unknown task or a joint count the table does not cover.
    """
    task = parse_task(task)
    nm = _check_nm(nm)
    start, final = TABLE_3_3[nm][task]
    start, _ = _repair_row(start, 6 + nm)
    final, _ = _repair_row(final, 6 + nm)
    return pose_from_table(start, nm), pose_from_table(final, nm)


def base_angles_to_quat(angles: np.ndarray) -> np.ndarray:
    """Base angles (alpha, beta, gamma) [rad] -> unit quaternion (x, y, z, w).

    ``R = Rz(gamma) Ry(beta) Rx(alpha)`` (roll, pitch, yaw; module docstring).

    Args:
        angles: (..., 3) [rad].

    Returns:
        (..., 4) float64 quaternions in Warp order (x, y, z, w), w >= 0 for zero angles.
    """
    a = np.asarray(angles, dtype=np.float64)
    hr, hp, hy = 0.5 * a[..., 0], 0.5 * a[..., 1], 0.5 * a[..., 2]
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    w = cr * cp * cy + sr * sp * sy
    return np.stack([x, y, z, w], axis=-1)


def body_rates_from_angle_rates(angles: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """Body-frame angular velocity from base-angle rates (z-y'-x'' Euler kinematics).

    Args:
        angles: (..., 3) (alpha, beta, gamma) [rad].
        rates: (..., 3) their time derivatives [rad/s].

    Returns:
        (..., 3) angular velocity in the base frame [rad/s].
    """
    a, r = np.asarray(angles, np.float64), np.asarray(rates, np.float64)
    sa, ca, sb, cb = np.sin(a[..., 0]), np.cos(a[..., 0]), np.sin(a[..., 1]), np.cos(a[..., 1])
    da, db, dg = r[..., 0], r[..., 1], r[..., 2]
    return np.stack([da - dg * sb, db * ca + dg * sa * cb, -db * sa + dg * ca * cb], axis=-1)


def body_accels_from_angle_rates(
    angles: np.ndarray, rates: np.ndarray, accels: np.ndarray
) -> np.ndarray:
    """Time derivative of :func:`body_rates_from_angle_rates` [rad/s^2].

    Args:
        angles: (..., 3) [rad]; rates: (..., 3) [rad/s]; accels: (..., 3) [rad/s^2].

    Returns:
        (..., 3) body-frame angular acceleration [rad/s^2].
    """
    a = np.asarray(angles, np.float64)
    r, dd = np.asarray(rates, np.float64), np.asarray(accels, np.float64)
    sa, ca, sb, cb = np.sin(a[..., 0]), np.cos(a[..., 0]), np.sin(a[..., 1]), np.cos(a[..., 1])
    da, db, dg = r[..., 0], r[..., 1], r[..., 2]
    dda, ddb, ddg = dd[..., 0], dd[..., 1], dd[..., 2]
    wx = dda - ddg * sb - dg * db * cb
    wy = ddb * ca - db * da * sa + ddg * sa * cb + dg * da * ca * cb - dg * db * sa * sb
    wz = -ddb * sa - db * da * ca + ddg * ca * cb - dg * da * sa * cb - dg * db * ca * sb
    return np.stack([wx, wy, wz], axis=-1)


def pose_to_q(pose: np.ndarray) -> np.ndarray:
    """Thesis coordinates (..., 6+Nm) [m, rad] -> our position state q (..., 7+Nm).

    The base angles become a quaternion (x, y, z, w) by :func:`base_angles_to_quat`.
    """
    p = np.asarray(pose, dtype=np.float64)
    return np.concatenate([p[..., :3], base_angles_to_quat(p[..., 3:6]), p[..., 6:]], axis=-1)


def quintic_blend(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The quintic ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` and its first two derivatives.

    ``s(0) = 0, s(1) = 1``, and ``s'`` and ``s''`` vanish at both ends.

    Args:
        tau: Normalised time in [0, 1], any shape.

    Returns:
        ``(s, ds/dtau, d2s/dtau2)``, each the shape of ``tau``.
    """
    t = np.asarray(tau, dtype=np.float64)
    s = t**3 * (10.0 + t * (-15.0 + 6.0 * t))
    ds = 30.0 * t**2 * (1.0 - t) ** 2
    dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return s, ds, dds


@dataclass(frozen=True)
class Trajectory:
    """A sampled reference trajectory in the state layout of ``docs/CONVENTIONS.md``.

    Attributes:
        t: (T+1,) sample times [s], from 0 to the duration.
        pose: (T+1, 6+Nm) thesis coordinates (eq. 3.3): base position [m], base angles
            (alpha, beta, gamma) [rad], joint angles [rad].
        q: (T+1, 7+Nm) base position [m], base quaternion (x, y, z, w), joint angles [rad].
        u: (T+1, 6+Nm) base COM velocity, world [m/s]; base angular velocity, body frame
            [rad/s]; joint rates [rad/s].
        udot: (T+1, 6+Nm) time derivative of ``u`` [m/s^2, rad/s^2].
        dt: Sample interval [s].
        task: The table 3.3 task, or None for a trajectory between arbitrary poses.
    """

    t: np.ndarray
    pose: np.ndarray
    q: np.ndarray
    u: np.ndarray
    udot: np.ndarray
    dt: float
    task: Task | None = None

    @property
    def nm(self) -> int:
        """Number of arm joints."""
        return self.pose.shape[1] - 6

    @property
    def num_steps(self) -> int:
        """Number of intervals T (there are T + 1 samples)."""
        return self.t.shape[0] - 1

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        return float(self.t[-1])


#: Most samples of one trajectory [steps]: 1000 s at the thesis's 0.01 s (its motions are
#: 200 steps). The arrays of a trajectory and of the rollout that tracks it grow with it, and
#: every step is one inverse-dynamics call: a longer one is a typo (a duration in ms, a dt
#: in s) that would run out of memory or time.
MAX_TRAJECTORY_STEPS = 100_000


def trajectory_steps(duration: float, dt: float) -> int:
    """The number of steps ``duration / dt`` of a trajectory, checked (before any work).

    Raises:
        ValueError: ``duration`` or ``dt`` not a finite number > 0 [s], not a whole number of
            steps, or more than :data:`MAX_TRAJECTORY_STEPS` steps.
    """
    for name, v in (("duration", duration), ("dt", dt)):
        if not (
            isinstance(v, (int, float, np.floating))
            and not isinstance(v, bool)
            and np.isfinite(v)
            and v > 0
        ):
            raise ValueError(f"{name}={v!r} is not allowed: it must be a finite number > 0 [s]")
    steps = float(duration) / float(dt)
    if not steps <= MAX_TRAJECTORY_STEPS + 0.5:
        raise ValueError(
            f"duration={duration!r} with dt={dt!r} is not allowed: {steps:.6g} steps; allowed: "
            f"at most {MAX_TRAJECTORY_STEPS} steps (duration / dt)"
        )
    num = int(round(steps))
    if num < 1 or abs(steps - num) > 1e-6 * max(1.0, steps):
        raise ValueError(
            f"duration={duration!r} with dt={dt!r} is not allowed: the duration must be a "
            f"whole number (>= 1) of time steps, got {steps:.6g}"
        )
    return num


_check_timing = trajectory_steps  # the name the module's functions use


def quintic_trajectory(
    start, final, duration: float = 2.0, dt: float = 0.01, task: Task | None = None
) -> Trajectory:
    """Quintic interpolation between two poses, zero velocity and acceleration at both ends.

    Every coordinate follows ``p(t) = (1 - s) p0 + s pf`` with ``s`` from :func:`quintic_blend`
    at ``tau = t / duration``; written this way the first and last samples equal ``start`` and
    ``final`` exactly.

    Args:
        start: (6+Nm,) start pose in thesis coordinates, SI (m, rad).
        final: (6+Nm,) final pose, same layout.
        duration: Trajectory duration [s], > 0 (thesis: 200 steps of 0.01 s = 2 s).
        dt: Sample interval [s], > 0; ``duration`` must be a whole number of steps.
        task: Optional task label stored on the result.

    Returns:
        A :class:`Trajectory` with T = duration / dt intervals.

    Raises:
        ValueError: Poses of different or too short lengths, non-finite values, or a
            non-positive duration or dt.
    """
    p0 = np.asarray(start, dtype=np.float64).reshape(-1)
    pf = np.asarray(final, dtype=np.float64).reshape(-1)
    if p0.shape != pf.shape or p0.shape[0] < 8:
        raise ValueError(
            f"start pose of length {p0.shape[0]} and final pose of length {pf.shape[0]} are not "
            "allowed: both must have the same length 6 + Nm with Nm >= 2"
        )
    if not (np.all(np.isfinite(p0)) and np.all(np.isfinite(pf))):
        raise ValueError("start and final poses must be finite")
    num = _check_timing(duration, dt)
    k = np.arange(num + 1, dtype=np.float64)
    tau = k / num  # tau[-1] == 1.0 exactly
    t = tau * float(duration)
    s, ds, dds = quintic_blend(tau)
    delta = pf - p0
    pose = (1.0 - s)[:, None] * p0[None, :] + s[:, None] * pf[None, :]
    rate = (ds / duration)[:, None] * delta[None, :]
    accel = (dds / duration**2)[:, None] * delta[None, :]
    ang = pose[:, 3:6]
    u = np.concatenate(
        [rate[:, :3], body_rates_from_angle_rates(ang, rate[:, 3:6]), rate[:, 6:]], axis=1
    )
    udot = np.concatenate(
        [
            accel[:, :3],
            body_accels_from_angle_rates(ang, rate[:, 3:6], accel[:, 3:6]),
            accel[:, 6:],
        ],
        axis=1,
    )
    return Trajectory(t=t, pose=pose, q=pose_to_q(pose), u=u, udot=udot, dt=float(dt), task=task)


def task_trajectory(
    task: str | Task, nm: int, duration: float = 2.0, dt: float = 0.01
) -> Trajectory:
    """The table 3.3 trajectory of ``task`` for an ``nm``-joint arm.

    Args:
        task: ``"fine_manipulation"``, ``"grasp"`` or ``"relocate"``.
        nm: 5, 6 or 7 joints.
        duration: Duration [s] (default 2 s = the thesis's 200 steps of 0.01 s).
        dt: Sample interval [s].

    Returns:
        A :class:`Trajectory` from the start to the final pose of table 3.3 (row lengths
        repaired as the module docstring says).

    Raises:
        ValueError: Unknown task, a joint count other than 5, 6, 7, or bad timing.
    """
    task = parse_task(task)
    start, final = table_3_3_poses(task, nm)
    return quintic_trajectory(start, final, duration=duration, dt=dt, task=task)
