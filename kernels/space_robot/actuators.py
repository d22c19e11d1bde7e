"""Space-robot actuator models: normalised commands -> joint accelerations and torques.

**Actuator models** (:func:`servo_accelerations` and :func:`actuate`, limits from
:class:`warp_spacebot.design.ActuatorLimits`), launched before every RK4 substep so the
joint servo runs at the integration rate. Normalised commands ``a`` in [-1, 1] (clipped):

* thrusters fixed in the base: a force ``F_max * a[0:3]`` along the base axes, applied at the
  base COM, rotated into the world frame (the dynamics' base force is in world);
* reaction wheels fixed in the base: a torque ``T_max * a[3:6]`` about the base axes (the
  dynamics' base torque is in the base frame; wheel momentum storage is not modelled, the
  wheel torque acts on the base as in the thesis's ``tau`` of eq. 3.6);
* joint motors, by action mode: ``ACTION_TORQUE`` ``tau_max,j * a``; ``ACTION_POSITION`` a
  target angle ``a * target_range,j``, ``ACTION_VELOCITY`` a target rate ``a * rate_max,j``,
  both tracked by a computed-torque servo: joint accelerations ``w_n^2 e - 2 zeta w_n
  theta_dot`` (or ``w_n (target - theta_dot)``) times the arm's inertia with the base free
  (computed by the env once per control step), so every joint responds at ``w_n`` whatever
  the pose and payload. With the servo on, the rates are kept inside ``[w_lo, w_hi]``,
  ``w_hi = min(rate_max, sqrt(2 a_brake (limit - theta)))`` (the braking envelope of the
  position limit, :func:`rate_envelope`), reached with time constant ``t_s``; last the
  torques are scaled together to stay within ``+-tau_max,j``.

The kernels that launch these blocks (:func:`.step.servo_accelerations`, :func:`.step.actuate`)
are in :mod:`.step`. Frames and units: ``docs/CONVENTIONS.md``.
"""

from typing import Any

import warp as wp

from warp_spacebot.kernels.space_robot.params import ACTION_POSITION, SERVO_JOINTS


@wp.func
def rate_envelope(theta: Any, rate_max: Any, limit: Any, brake_accel: Any):
    """Allowed joint rates (lo, hi) [rad/s]: the rate limit, and the speed from which the
    joint can still stop before its position limit braking at ``brake_accel`` [rad/s^2]."""
    zero = theta - theta
    two = zero + type(theta)(2.0)
    tiny = zero + type(theta)(1.0e-12)  # sqrt's adjoint is infinite at 0 (past a limit)
    hi = wp.min(rate_max, wp.sqrt(two * brake_accel * wp.max(limit - theta, zero) + tiny))
    lo = -wp.min(rate_max, wp.sqrt(two * brake_accel * wp.max(limit + theta, zero) + tiny))
    return lo, hi


@wp.func
def servo_acceleration(
    mode: int, a: Any, theta: Any, rate: Any, rate_max: Any, target_range: Any, w_n: Any, zeta: Any
):
    """Joint acceleration [rad/s^2] the servo asks for from a normalised target ``a``."""
    two = a - a + type(a)(2.0)
    if mode == ACTION_POSITION:
        return w_n * w_n * (a * target_range - theta) - two * zeta * w_n * rate
    return w_n * (a * rate_max - rate)


@wp.func
def servo_joint_accel(theta: Any, rate: Any, command: Any, inertia: Any, j: int, act: Any):
    """Joint ``j`` at angle ``theta`` [rad] and rate ``rate`` [rad/s]: the acceleration the
    target-mode servo requests [rad/s^2] for the normalised ``command`` (clipped to [-1, 1]),
    clipped to the rate envelope when ``act.servo`` is 1; ``inertia`` [kg m^2] the joint's
    diagonal entry of the arm's inertia (its braking acceleration), ``act`` the
    :data:`~.params.ActuatorParams` (``actuate``)."""
    sp = act.servo_params
    one = sp[0] / sp[0]
    a = wp.clamp(command, -one, one)
    rate_max = act.joint_rate[j]
    acc = servo_acceleration(act.mode, a, theta, rate, rate_max, act.target_range[j], sp[0], sp[1])
    if act.servo == 1:
        brake = sp[3] * act.joint_torque[j] / inertia
        lo, hi = rate_envelope(theta, rate_max, act.joint_limit[j], brake)
        acc = wp.clamp(acc, (lo - rate) / sp[2], (hi - rate) / sp[2])
    return acc


@wp.func
def servo_joint_torque(
    i: int, j: int, nm: int, arm_inertia: wp.array3d(dtype=Any), accel: wp.array2d(dtype=Any)
):
    """Env ``i``'s joint ``j``: the torque of the servo's requested accelerations through the
    arm's inertia, ``sum_k arm_inertia[i, j, k] accel[i, k]`` [N m], before the common
    scaling (``actuate``; ``accel`` is :func:`servo_accelerations`' output)."""
    t = type(arm_inertia[i, j, 0])(0.0)
    for k in range(SERVO_JOINTS):
        if k < nm:
            t += arm_inertia[i, j, k] * accel[i, k]
    return t


@wp.func
def servo_torque_scale(
    i: int, nm: int, arm_inertia: wp.array3d(dtype=Any), act: Any, accel: wp.array2d(dtype=Any)
):
    """Env ``i``: the common factor (in (0, 1]) that keeps every servo torque
    (:func:`servo_joint_torque`) within its limit ``act.joint_torque`` [N m] (``actuate``).

    The loop runs to the constant ``SERVO_JOINTS`` so Warp unrolls it: the adjoint of the
    running minimum, a value carried across the iterations of a run-time loop, is wrong."""
    joint_torque = act.joint_torque
    scale = type(joint_torque[0])(1.0)
    for j in range(SERVO_JOINTS):
        if j < nm:
            t = servo_joint_torque(i, j, nm, arm_inertia, accel)
            if wp.abs(t) > joint_torque[j]:
                scale = wp.min(scale, joint_torque[j] / wp.abs(t))
    return scale
