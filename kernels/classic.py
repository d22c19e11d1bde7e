"""Classic-control dynamics in Warp: cart-pole, pendulum and mountain car.

The ``@wp.func`` blocks are gymnasium 1.4's equations (API_NOTES.md section 5) with the
morphology made explicit, written in the same operation order so that float64 results are
bit-for-bit those of gymnasium at the default morphology. They are generic in the scalar type
(float32 or float64). Each env kind has three thin kernels built per dtype by a cached
factory: a *transition* (fresh output, taped by :func:`warp_spacebot.tape.taped`), a fused
*step* (dynamics, observation, named reward terms and termination in one launch, in place,
never taped) and an *observe* kernel (used after resets and ``set_state``).

Array layout: one row per env. States ``(N, S)``, actions ``(N, A)`` and designs ``(N, D)``
in the env dtype; observations ``(N, O)`` float32; rewards ``(N,)`` float32; reward terms
``(N, T)`` float32 (already scaled, they sum to the reward); termination flags ``(N,)`` bool.

Gymnasium-exact rounding (``rounding == 1`` in the step kernels): NumPy 2 (NEP 50) computes
Pendulum's torque term ``3 u / (m l^2)`` in float32 because ``u`` is a float32 scalar, and
MountainCarContinuous stores its state as float32. The step kernels reproduce both; the
transition kernels never round, because a rounding has zero derivative almost everywhere and
would make finite-difference checks meaningless. The two differ by float32 round-off
(about 1e-7 relative).
"""

# No `from __future__ import annotations`: Warp reads the kernel annotations, and string
# annotations cannot see the factories' closure variable `dtype`.
# Constants are cast one literal at a time, `type(x)(4.0) / type(x)(3.0)`: Warp evaluates an
# expression of literals such as `4.0 / 3.0` in float32 even inside a float64 cast.
import functools
from typing import Any

import warp as wp

# The env-agnostic RNG kernels live in warp_spacebot.kernels.rng; re-exported here for code
# written before the split (same kernel objects, compiled once).
from warp_spacebot.kernels.rng import sample_failures, sampling_kernels, seed_rng

__all__ = [
    "cartpole_force",
    "cartpole_pole_mass",
    "cartpole_step_state",
    "cartpole_upright_reward",
    "pendulum_step_state",
    "pendulum_angle_cost",
    "pendulum_velocity_cost",
    "pendulum_torque_cost",
    "angle_normalize",
    "mountain_car_acceleration",
    "mountain_car_step_state",
    "mountain_car_numpy_float32_step",
    "mountain_car_goal_reached",
    "mountain_car_action_cost",
    "cartpole_kernels",
    "pendulum_kernels",
    "mountain_car_kernels",
    "sampling_kernels",
    "seed_rng",
    "sample_failures",
]


# ---------------------------------------------------------------------------------------------
# Cart-pole (gymnasium CartPole-v1; Barto, Sutton & Anderson 1983 with Florian's 2005 fix)
# ---------------------------------------------------------------------------------------------


@wp.func
def cartpole_pole_mass(pole_length: Any, pole_mass: Any, pole_density: Any, same_material: int):
    """Pole mass [kg]: fixed, or ``pole_density`` [kg/m] times the full length [m]."""
    if same_material != 0:
        return pole_density * pole_length
    return pole_mass


@wp.func
def cartpole_force(action: Any, force_mag: Any, continuous: int):
    """Horizontal force on the cart [N].

    Discrete: ``action`` is the index (0 pushes left, 1 right), gymnasium's
    ``sign(action - 0.5) * force_mag``. Continuous: ``force_mag * clip(action, -1, 1)``.
    """
    if continuous != 0:
        return force_mag * wp.clamp(action, type(action)(-1.0), type(action)(1.0))
    if action > type(action)(0.5):
        return force_mag
    return -force_mag


@wp.func
def cartpole_step_state(
    x: Any,
    x_dot: Any,
    theta: Any,
    theta_dot: Any,
    force: Any,
    cart_mass: Any,
    pole_mass: Any,
    half_length: Any,
    gravity: Any,
    tau: Any,
):
    """One explicit-Euler cart-pole step; returns ``(x, x_dot, theta, theta_dot)``.

    The pole is a uniform rod of mass ``pole_mass`` [kg] and half length ``half_length`` [m]
    (gymnasium's ``length``) hinged on a cart of mass ``cart_mass`` [kg]; ``theta`` [rad] is
    0 upright, ``force`` [N], ``gravity`` [m/s^2], ``tau`` [s]. Same operation order as
    gymnasium, so float64 matches it exactly.
    """
    costheta = wp.cos(theta)
    sintheta = wp.sin(theta)
    total_mass = pole_mass + cart_mass
    polemass_length = pole_mass * half_length
    temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass
    thetaacc = (gravity * sintheta - costheta * temp) / (
        half_length * (type(x)(4.0) / type(x)(3.0) - pole_mass * (costheta * costheta) / total_mass)
    )
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    return (
        x + tau * x_dot,
        x_dot + tau * xacc,
        theta + tau * theta_dot,
        theta_dot + tau * thetaacc,
    )


@wp.func
def cartpole_upright_reward(theta: Any, theta_threshold: Any, upright_only: int):
    """+1 per step; with ``upright_only`` only while ``|theta| <= theta_threshold`` [rad].

    Gymnasium pays 1 on every step including the terminating one; the thesis (sec. 5.2.1)
    pays "+1 for each time step that the pole remains above the cart".
    """
    if upright_only != 0:
        if theta < -theta_threshold or theta > theta_threshold:
            return type(theta)(0.0)
    return type(theta)(1.0)


@functools.cache
def cartpole_kernels(dtype):
    """Cart-pole ``transition``, ``step`` and ``observe`` kernels for ``dtype``.

    Design columns: ``[cart_mass [kg], pole_length [m] (full length)]``.
    State columns: ``[x [m], x_dot [m/s], theta [rad], theta_dot [rad/s]]``.
    """

    @wp.kernel(module="unique")
    def cartpole_transition(
        state: wp.array2d(dtype=dtype),
        action: wp.array2d(dtype=dtype),
        design: wp.array2d(dtype=dtype),
        gravity: dtype,
        force_mag: dtype,
        tau: dtype,
        pole_mass: dtype,
        pole_density: dtype,
        same_material: int,
        continuous: int,
        # outputs
        next_state: wp.array2d(dtype=dtype),
    ):
        i = wp.tid()
        pole_length = design[i, 1]
        mp = cartpole_pole_mass(pole_length, pole_mass, pole_density, same_material)
        force = cartpole_force(action[i, 0], force_mag, continuous)
        x, x_dot, theta, theta_dot = cartpole_step_state(
            state[i, 0], state[i, 1], state[i, 2], state[i, 3], force,
            design[i, 0], mp, dtype(0.5) * pole_length, gravity, tau,
        )  # fmt: skip
        next_state[i, 0] = x
        next_state[i, 1] = x_dot
        next_state[i, 2] = theta
        next_state[i, 3] = theta_dot

    @wp.kernel(module="unique")
    def cartpole_step(
        action: wp.array2d(dtype=dtype),
        design: wp.array2d(dtype=dtype),
        gravity: dtype,
        force_mag: dtype,
        tau: dtype,
        pole_mass: dtype,
        pole_density: dtype,
        same_material: int,
        continuous: int,
        x_threshold: dtype,
        theta_threshold: dtype,
        upright_only: int,
        alive_scale: dtype,
        # outputs
        state: wp.array2d(dtype=dtype),  # read and overwritten in place (never taped)
        obs: wp.array2d(dtype=wp.float32),
        reward: wp.array(dtype=wp.float32),
        terminated: wp.array(dtype=wp.bool),
        terms: wp.array2d(dtype=wp.float32),
    ):
        i = wp.tid()
        pole_length = design[i, 1]
        mp = cartpole_pole_mass(pole_length, pole_mass, pole_density, same_material)
        force = cartpole_force(action[i, 0], force_mag, continuous)
        x, x_dot, theta, theta_dot = cartpole_step_state(
            state[i, 0], state[i, 1], state[i, 2], state[i, 3], force,
            design[i, 0], mp, dtype(0.5) * pole_length, gravity, tau,
        )  # fmt: skip
        state[i, 0] = x
        state[i, 1] = x_dot
        state[i, 2] = theta
        state[i, 3] = theta_dot
        obs[i, 0] = wp.float32(x)
        obs[i, 1] = wp.float32(x_dot)
        obs[i, 2] = wp.float32(theta)
        obs[i, 3] = wp.float32(theta_dot)
        done = x < -x_threshold or x > x_threshold
        done = done or theta < -theta_threshold or theta > theta_threshold
        terminated[i] = done
        alive = alive_scale * cartpole_upright_reward(theta, theta_threshold, upright_only)
        terms[i, 0] = wp.float32(alive)
        reward[i] = wp.float32(alive)

    @wp.kernel(module="unique")
    def cartpole_observe(
        state: wp.array2d(dtype=dtype),
        # outputs
        obs: wp.array2d(dtype=wp.float32),
    ):
        i = wp.tid()
        for j in range(4):
            obs[i, j] = wp.float32(state[i, j])

    return cartpole_transition, cartpole_step, cartpole_observe


# ---------------------------------------------------------------------------------------------
# Pendulum (gymnasium Pendulum-v1): a uniform rod pivoted at one end, theta = 0 upright
# ---------------------------------------------------------------------------------------------


@wp.func
def pendulum_step_state(
    theta: Any,
    theta_dot: Any,
    torque: Any,
    mass: Any,
    length: Any,
    gravity: Any,
    dt: Any,
    max_speed: Any,
    rounding: int,
):
    """One semi-implicit Euler pendulum step; returns ``(theta, theta_dot)``.

    ``theta_ddot = 3 g / (2 l) sin(theta) + 3 u / (m l^2)``: a uniform rod of mass ``mass``
    [kg] and length ``length`` [m] (inertia m l^2 / 3 about the pivot), ``torque`` [N m]
    already clipped, ``gravity`` [m/s^2], ``dt`` [s]; the rate is clipped to
    ``max_speed`` [rad/s] before the angle update. ``rounding`` reproduces NumPy's float32
    torque term (module docstring).
    """
    coeff = type(theta)(3.0) / (mass * length * length)
    torque_term = coeff * torque
    if rounding != 0:
        torque_term = type(theta)(wp.float32(coeff) * wp.float32(torque))
    gravity_term = type(theta)(3.0) * gravity / (type(theta)(2.0) * length) * wp.sin(theta)
    new_theta_dot = theta_dot + (gravity_term + torque_term) * dt
    new_theta_dot = wp.clamp(new_theta_dot, -max_speed, max_speed)
    return theta + new_theta_dot * dt, new_theta_dot


@wp.func
def angle_normalize(x: Any):
    """Wrap an angle [rad] to [-pi, pi) with NumPy's floored modulo (gymnasium's helper)."""
    two_pi = type(x)(2.0) * type(x)(wp.pi)
    y = wp.mod(x + type(x)(wp.pi), two_pi)
    # C fmod keeps the dividend's sign; NumPy's % takes the divisor's
    if y < type(x)(0.0):
        y = y + two_pi
    return y - type(x)(wp.pi)


@wp.func
def pendulum_angle_cost(theta: Any):
    """Squared distance from upright [rad^2]."""
    a = angle_normalize(theta)
    return a * a


@wp.func
def pendulum_velocity_cost(theta_dot: Any):
    """Squared angular rate [rad^2/s^2]."""
    return theta_dot * theta_dot


@wp.func
def pendulum_torque_cost(torque: Any):
    """Squared applied torque [N^2 m^2]."""
    return torque * torque


@functools.cache
def pendulum_kernels(dtype):
    """Pendulum ``transition``, ``step`` and ``observe`` kernels for ``dtype``.

    Design columns: ``[mass [kg], length [m]]``. State: ``[theta [rad], theta_dot [rad/s]]``.
    Observation: ``[cos theta, sin theta, theta_dot]``.
    """

    @wp.kernel(module="unique")
    def pendulum_transition(
        state: wp.array2d(dtype=dtype),
        action: wp.array2d(dtype=dtype),
        design: wp.array2d(dtype=dtype),
        gravity: dtype,
        dt: dtype,
        max_speed: dtype,
        max_torque: dtype,
        # outputs
        next_state: wp.array2d(dtype=dtype),
    ):
        i = wp.tid()
        u = wp.clamp(action[i, 0], -max_torque, max_torque)
        theta, theta_dot = pendulum_step_state(
            state[i, 0], state[i, 1], u, design[i, 0], design[i, 1], gravity, dt, max_speed, 0
        )
        next_state[i, 0] = theta
        next_state[i, 1] = theta_dot

    @wp.kernel(module="unique")
    def pendulum_step(
        action: wp.array2d(dtype=dtype),
        design: wp.array2d(dtype=dtype),
        gravity: dtype,
        dt: dtype,
        max_speed: dtype,
        max_torque: dtype,
        rounding: int,
        angle_scale: dtype,
        velocity_scale: dtype,
        torque_scale: dtype,
        # outputs
        state: wp.array2d(dtype=dtype),  # read and overwritten in place (never taped)
        obs: wp.array2d(dtype=wp.float32),
        reward: wp.array(dtype=wp.float32),
        terminated: wp.array(dtype=wp.bool),
        terms: wp.array2d(dtype=wp.float32),
    ):
        i = wp.tid()
        u = wp.clamp(action[i, 0], -max_torque, max_torque)
        # gymnasium's cost uses the state before the step
        r_angle = angle_scale * pendulum_angle_cost(state[i, 0])
        r_velocity = velocity_scale * pendulum_velocity_cost(state[i, 1])
        r_torque = torque_scale * pendulum_torque_cost(u)
        theta, theta_dot = pendulum_step_state(
            state[i, 0], state[i, 1], u, design[i, 0], design[i, 1], gravity, dt, max_speed,
            rounding,
        )  # fmt: skip
        state[i, 0] = theta
        state[i, 1] = theta_dot
        obs[i, 0] = wp.float32(wp.cos(theta))
        obs[i, 1] = wp.float32(wp.sin(theta))
        obs[i, 2] = wp.float32(theta_dot)
        terminated[i] = False
        terms[i, 0] = wp.float32(r_angle)
        terms[i, 1] = wp.float32(r_velocity)
        terms[i, 2] = wp.float32(r_torque)
        reward[i] = wp.float32(r_angle + r_velocity + r_torque)

    @wp.kernel(module="unique")
    def pendulum_observe(
        state: wp.array2d(dtype=dtype),
        # outputs
        obs: wp.array2d(dtype=wp.float32),
    ):
        i = wp.tid()
        obs[i, 0] = wp.float32(wp.cos(state[i, 0]))
        obs[i, 1] = wp.float32(wp.sin(state[i, 0]))
        obs[i, 2] = wp.float32(state[i, 1])

    return pendulum_transition, pendulum_step, pendulum_observe


# ---------------------------------------------------------------------------------------------
# Mountain car (gymnasium MountainCar-v0 and MountainCarContinuous-v0; Moore 1990)
# ---------------------------------------------------------------------------------------------


@wp.func
def mountain_car_acceleration(action: Any, force: Any, car_mass: Any, continuous: int):
    """Engine acceleration per step: ``force * command / car_mass`` [position units/step^2].

    Continuous: the command is ``clip(action, -1, 1)`` and ``force`` is gymnasium's
    ``power`` (0.0015). Discrete: the command is ``action - 1`` for the index
    ``action`` in {0, 1, 2} and ``force`` is 0.001. ``car_mass`` is relative to gymnasium's
    car (1 reproduces it); the engine force is fixed, so a heavier car accelerates less.
    """
    if continuous != 0:
        return wp.clamp(action, type(action)(-1.0), type(action)(1.0)) * force / car_mass
    return (action - type(action)(1.0)) * force / car_mass


@wp.func
def mountain_car_step_state(
    position: Any,
    velocity: Any,
    acceleration: Any,
    gravity: Any,
    min_position: Any,
    max_position: Any,
    max_speed: Any,
):
    """One mountain-car step on the track ``height = sin(3 p)``; returns ``(p, v)``.

    ``v += a - gravity cos(3 p)`` (the slope pull does not depend on the mass), ``v`` clipped
    to ``max_speed``, ``p += v`` clipped to the track; the left wall is inelastic.
    """
    v = velocity + (acceleration - gravity * wp.cos(type(position)(3.0) * position))
    v = wp.clamp(v, -max_speed, max_speed)
    p = wp.clamp(position + v, min_position, max_position)
    if p == min_position and v < type(v)(0.0):
        v = type(v)(0.0)
    return p, v


@wp.func
def _f32(x: Any):
    """``x`` rounded to float32, in the type of ``x``."""
    return type(x)(wp.float32(x))


@wp.func
def mountain_car_numpy_float32_step(
    position: Any,
    velocity: Any,
    action: Any,
    force: Any,
    car_mass: Any,
    gravity: Any,
    min_position: Any,
    max_position: Any,
    max_speed: Any,
    goal_position: Any,
    goal_velocity: Any,
):
    """Gymnasium's MountainCarContinuous step with NumPy 2's scalar types, in float64.

    Returns ``(position, velocity, terminated)`` like :func:`mountain_car_step_state` and
    :func:`mountain_car_goal_reached`, rounded the way gymnasium's Python code rounds: the
    stored state is float32, so ``3 * position`` and ``velocity + dv`` are float32 operations
    and comparisons with Python constants happen in float32 (NEP 50); ``min(max(a, -1), 1)``
    returns a Python float when it clips, which keeps ``dv`` in float64; the state right
    after ``reset`` is float64 (detected as a value that float32 cannot hold). Used by the
    step kernel only (not differentiable).
    """
    one = type(position)(1.0)
    first = _f32(position) != position
    clipped = action < -one or action > one
    x3 = type(position)(3.0) * position
    if not first:
        x3 = _f32(x3)
    pull = gravity * wp.cos(x3)
    dv = wp.clamp(action, -one, one) * force / car_mass - pull
    if not clipped:
        dv = _f32(_f32(_f32(action) * _f32(force) / _f32(car_mass)) - _f32(pull))
    v = velocity + dv
    if not first:
        v = _f32(velocity + _f32(dv))
    # a Python-float threshold compares in float32 against a float32 value
    v_hi = max_speed
    p_hi = max_position
    p_lo = min_position
    p_goal = goal_position
    if not first:
        v_hi = _f32(max_speed)
        p_hi = _f32(max_position)
        p_lo = _f32(min_position)
    if v > v_hi:
        v = max_speed
    if v < -v_hi:
        v = -max_speed
    p = position + v
    if not first:
        p = _f32(position + _f32(v))
    p_is_f32 = not first
    if p > p_hi:
        p = max_position
        p_is_f32 = False
    if p < p_lo:
        p = min_position
        p_is_f32 = False
    at_wall = p == min_position
    if p_is_f32:
        at_wall = p == _f32(min_position)
        p_goal = _f32(goal_position)
    if at_wall and v < type(v)(0.0):
        v = type(v)(0.0)
    done = p >= p_goal and v >= goal_velocity
    return _f32(p), _f32(v), done


@wp.func
def mountain_car_goal_reached(position: Any, velocity: Any, goal_position: Any, goal_velocity: Any):
    """Gymnasium's termination: at or past the flag while not moving back."""
    return position >= goal_position and velocity >= goal_velocity


@wp.func
def mountain_car_action_cost(action: Any):
    """Squared *unclipped* action (gymnasium charges the raw command)."""
    return action * action


@functools.cache
def mountain_car_kernels(dtype):
    """Mountain-car ``transition``, ``step`` and ``observe`` kernels for ``dtype``.

    Design columns: ``[car_mass]`` relative to gymnasium's car. State: ``[position, velocity]``
    in gymnasium's units (position on the track, velocity per step).
    """

    @wp.kernel(module="unique")
    def mountain_car_transition(
        state: wp.array2d(dtype=dtype),
        action: wp.array2d(dtype=dtype),
        design: wp.array2d(dtype=dtype),
        force: dtype,
        gravity: dtype,
        min_position: dtype,
        max_position: dtype,
        max_speed: dtype,
        continuous: int,
        # outputs
        next_state: wp.array2d(dtype=dtype),
    ):
        i = wp.tid()
        acc = mountain_car_acceleration(action[i, 0], force, design[i, 0], continuous)
        p, v = mountain_car_step_state(
            state[i, 0], state[i, 1], acc, gravity, min_position, max_position, max_speed
        )
        next_state[i, 0] = p
        next_state[i, 1] = v

    @wp.kernel(module="unique")
    def mountain_car_step(
        action: wp.array2d(dtype=dtype),
        design: wp.array2d(dtype=dtype),
        force: dtype,
        gravity: dtype,
        min_position: dtype,
        max_position: dtype,
        max_speed: dtype,
        continuous: int,
        rounding: int,
        goal_position: dtype,
        goal_velocity: dtype,
        goal_scale: dtype,
        action_scale: dtype,
        step_scale: dtype,
        # outputs
        state: wp.array2d(dtype=dtype),  # read and overwritten in place (never taped)
        obs: wp.array2d(dtype=wp.float32),
        reward: wp.array(dtype=wp.float32),
        terminated: wp.array(dtype=wp.bool),
        terms: wp.array2d(dtype=wp.float32),
    ):
        i = wp.tid()
        a = action[i, 0]
        acc = mountain_car_acceleration(a, force, design[i, 0], continuous)
        p, v = mountain_car_step_state(
            state[i, 0], state[i, 1], acc, gravity, min_position, max_position, max_speed
        )
        done = mountain_car_goal_reached(p, v, goal_position, goal_velocity)
        if rounding != 0:
            p, v, done = mountain_car_numpy_float32_step(
                state[i, 0], state[i, 1], a, force, design[i, 0], gravity, min_position,
                max_position, max_speed, goal_position, goal_velocity,
            )  # fmt: skip
        state[i, 0] = p
        state[i, 1] = v
        obs[i, 0] = wp.float32(p)
        obs[i, 1] = wp.float32(v)
        terminated[i] = done
        r_goal = dtype(0.0)
        if done:
            r_goal = goal_scale
        r_action = action_scale * mountain_car_action_cost(a)
        terms[i, 0] = wp.float32(r_goal)
        terms[i, 1] = wp.float32(r_action)
        terms[i, 2] = wp.float32(step_scale)
        reward[i] = wp.float32(r_goal + r_action + step_scale)

    @wp.kernel(module="unique")
    def mountain_car_observe(
        state: wp.array2d(dtype=dtype),
        # outputs
        obs: wp.array2d(dtype=wp.float32),
    ):
        i = wp.tid()
        obs[i, 0] = wp.float32(state[i, 0])
        obs[i, 1] = wp.float32(state[i, 1])

    return mountain_car_transition, mountain_car_step, mountain_car_observe
