"""Classic-control dynamics in Warp: cart-pole, pendulum and mountain car.

The ``@wp.func`` blocks are gymnasium 1.4's equations (its ``classic_control`` sources) with the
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

__all__ = [
    "cartpole_force",
    "cartpole_pole_mass",
    "cartpole_step_state",
    "cartpole_upright_reward",
    "cartpole_next",
    "cartpole_step",
    "cartpole_observe",
    "pendulum_step_state",
    "pendulum_advance",
    "pendulum_next",
    "pendulum_step",
    "pendulum_observe",
    "pendulum_angle_cost",
    "pendulum_velocity_cost",
    "pendulum_torque_cost",
    "angle_normalize",
    "mountain_car_acceleration",
    "mountain_car_step_state",
    "mountain_car_numpy_float32_step",
    "mountain_car_goal_reached",
    "mountain_car_action_cost",
    "mountain_car_next",
    "mountain_car_step",
    "mountain_car_observe",
    "CONSTANTS",
    "FLAGS",
    "constants_struct",
    "constants",
    "env_kernels",
    "cartpole_kernels",
    "pendulum_kernels",
    "mountain_car_kernels",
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


@wp.func
def cartpole_next(state: Any, action: Any, design: Any, i: int, physics: Any):
    """Env ``i``'s next state ``(x, x_dot, theta, theta_dot)`` (:func:`cartpole_step_state`)
    from its state row, action and design row (the cart-pole's columns, :func:`env_kernels`)
    and the ``physics`` constants (:func:`constants`): the transition and the fused step share
    it."""
    pole_length = design[i, 1]
    mp = cartpole_pole_mass(
        pole_length, physics.pole_mass, physics.pole_density, physics.same_material
    )
    force = cartpole_force(action[i, 0], physics.force_mag, physics.continuous)
    half = type(pole_length)(0.5)
    x, x_dot, theta, theta_dot = cartpole_step_state(
        state[i, 0], state[i, 1], state[i, 2], state[i, 3], force,
        design[i, 0], mp, half * pole_length, physics.gravity, physics.tau,
    )  # fmt: skip
    return wp.vector(x, x_dot, theta, theta_dot)


@wp.func
def cartpole_step(state: Any, action: Any, design: Any, i: int, physics: Any, task: Any):
    """The fused step's next state, reward terms ``(alive,)`` and termination (the cart or
    the pole past its threshold)."""
    s = cartpole_next(state, action, design, i, physics)
    x = s[0]
    theta = s[2]
    done = x < -task.x_threshold or x > task.x_threshold
    done = done or theta < -task.theta_threshold or theta > task.theta_threshold
    up = cartpole_upright_reward(theta, task.theta_threshold, task.upright_only)
    return s, wp.vector(task.alive_scale * up, length=1), done


@wp.func
def cartpole_observe(state: Any, i: int, obs: Any):
    """Observation row: the state ``(x, x_dot, theta, theta_dot)`` in float32."""
    for j in range(4):
        obs[i, j] = wp.float32(state[i, j])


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


@wp.func
def pendulum_advance(state: Any, action: Any, design: Any, i: int, physics: Any, rounding: int):
    """Env ``i``'s next state ``(theta, theta_dot)`` (:func:`pendulum_step_state`), the torque
    clipped to ``physics.max_torque``."""
    u = wp.clamp(action[i, 0], -physics.max_torque, physics.max_torque)
    theta, theta_dot = pendulum_step_state(
        state[i, 0], state[i, 1], u, design[i, 0], design[i, 1], physics.gravity, physics.dt,
        physics.max_speed, rounding,
    )  # fmt: skip
    return wp.vector(theta, theta_dot)


@wp.func
def pendulum_next(state: Any, action: Any, design: Any, i: int, physics: Any):
    """The transition's next state (never rounded)."""
    return pendulum_advance(state, action, design, i, physics, 0)


@wp.func
def pendulum_step(state: Any, action: Any, design: Any, i: int, physics: Any, task: Any):
    """The fused step's next state, reward terms ``(angle, velocity, torque)`` (gymnasium's
    cost uses the state before the step) and termination (never)."""
    u = wp.clamp(action[i, 0], -physics.max_torque, physics.max_torque)
    r_angle = task.angle_scale * pendulum_angle_cost(state[i, 0])
    r_velocity = task.velocity_scale * pendulum_velocity_cost(state[i, 1])
    r_torque = task.torque_scale * pendulum_torque_cost(u)
    s = pendulum_advance(state, action, design, i, physics, task.rounding)
    return s, wp.vector(r_angle, r_velocity, r_torque), False


@wp.func
def pendulum_observe(state: Any, i: int, obs: Any):
    """Observation row ``(cos theta, sin theta, theta_dot)`` in float32."""
    obs[i, 0] = wp.float32(wp.cos(state[i, 0]))
    obs[i, 1] = wp.float32(wp.sin(state[i, 0]))
    obs[i, 2] = wp.float32(state[i, 1])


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


@wp.func
def mountain_car_next(state: Any, action: Any, design: Any, i: int, physics: Any):
    """Env ``i``'s next state ``(position, velocity)`` (:func:`mountain_car_step_state`)."""
    acc = mountain_car_acceleration(action[i, 0], physics.force, design[i, 0], physics.continuous)
    p, v = mountain_car_step_state(
        state[i, 0], state[i, 1], acc, physics.gravity, physics.min_position,
        physics.max_position, physics.max_speed,
    )  # fmt: skip
    return wp.vector(p, v)


@wp.func
def mountain_car_step(state: Any, action: Any, design: Any, i: int, physics: Any, task: Any):
    """The fused step's next state, reward terms ``(goal, action, step)`` and termination
    (the goal reached); with ``task.rounding`` gymnasium's float32 step."""
    a = action[i, 0]
    s = mountain_car_next(state, action, design, i, physics)
    p = s[0]
    v = s[1]
    done = mountain_car_goal_reached(p, v, task.goal_position, task.goal_velocity)
    if task.rounding != 0:
        p, v, done = mountain_car_numpy_float32_step(
            state[i, 0], state[i, 1], a, physics.force, design[i, 0], physics.gravity,
            physics.min_position, physics.max_position, physics.max_speed, task.goal_position,
            task.goal_velocity,
        )  # fmt: skip
    r_goal = type(a)(0.0)
    if done:
        r_goal = task.goal_scale
    r_action = task.action_scale * mountain_car_action_cost(a)
    return wp.vector(p, v), wp.vector(r_goal, r_action, task.step_scale), done


@wp.func
def mountain_car_observe(state: Any, i: int, obs: Any):
    """Observation row ``(position, velocity)`` in float32."""
    obs[i, 0] = wp.float32(state[i, 0])
    obs[i, 1] = wp.float32(state[i, 1])


# ---------------------------------------------------------------------------------------------
# The kernels: one generic factory over the env kinds' blocks
# ---------------------------------------------------------------------------------------------

#: Each env kind's constants as its kernels take them, one struct per part (:func:`constants`):
#: the transition's ``physics`` and the step's ``task`` (termination, rounding, reward scales),
#: fields in launch order. The fields in :data:`FLAGS` are ``int``, the others the env dtype
#: (units: the configs' fields of the same name, ``warp_spacebot.envs.classic``).
CONSTANTS = {
    "cartpole": {
        "physics": (
            "gravity",
            "force_mag",
            "tau",
            "pole_mass",
            "pole_density",
            "same_material",
            "continuous",
        ),
        "task": ("x_threshold", "theta_threshold", "upright_only", "alive_scale"),
    },
    "pendulum": {
        "physics": ("gravity", "dt", "max_speed", "max_torque"),
        "task": ("rounding", "angle_scale", "velocity_scale", "torque_scale"),
    },
    "mountain_car": {
        "physics": ("force", "gravity", "min_position", "max_position", "max_speed", "continuous"),
        "task": (
            "rounding",
            "goal_position",
            "goal_velocity",
            "goal_scale",
            "action_scale",
            "step_scale",
        ),
    },
}
#: The int fields of :data:`CONSTANTS` (flags and switches).
FLAGS = frozenset({"same_material", "continuous", "upright_only", "rounding"})

#: Each env kind's blocks: (next state, fused step, observation row, state width, term count).
_BLOCKS = {
    "cartpole": (cartpole_next, cartpole_step, cartpole_observe, 4, 1),
    "pendulum": (pendulum_next, pendulum_step, pendulum_observe, 2, 3),
    "mountain_car": (mountain_car_next, mountain_car_step, mountain_car_observe, 2, 3),
}


@functools.cache
def constants_struct(kind: str, part: str, dtype):
    """The ``wp.struct`` of env kind ``kind``'s ``part`` (``"physics"`` or ``"task"``) of
    :data:`CONSTANTS` for ``dtype``."""
    fields = {f: (int if f in FLAGS else dtype) for f in CONSTANTS[kind][part]}
    name = f"{kind}_{part}_{dtype.__name__}"
    cls = type(name, (), {"__annotations__": fields, "__module__": __name__, "__qualname__": name})
    return wp.struct(cls)


def constants(kind: str, part: str, dtype, *values):
    """The :func:`constants_struct` instance of ``values`` (in :data:`CONSTANTS` order)."""
    out = constants_struct(kind, part, dtype)()
    for field, value in zip(CONSTANTS[kind][part], values, strict=True):
        setattr(out, field, int(value) if field in FLAGS else value)
    return out


@functools.cache
def env_kernels(kind: str, dtype):
    """Env kind ``kind``'s ``transition``, ``step`` and ``observe`` kernels for ``dtype``.

    ``transition(state, action, design, physics) -> next_state`` (fresh output, taped);
    ``step(action, design, physics, task) -> state (in place), obs, reward, terminated,
    terms``; ``observe(state) -> obs``. ``physics`` / ``task``: :func:`constants`. Columns:
    cart-pole design ``[cart_mass [kg], pole_length [m] (full length)]``, state ``[x [m],
    x_dot [m/s], theta [rad], theta_dot [rad/s]]``; pendulum design ``[mass [kg], length
    [m]]``, state ``[theta [rad], theta_dot [rad/s]]``, observation ``[cos theta, sin theta,
    theta_dot]``; mountain car design ``[car_mass]`` relative to gymnasium's car, state
    ``[position, velocity]`` in gymnasium's units (position on the track, velocity per step).
    """
    next_row, step_row, observe_row, width, n_terms = _BLOCKS[kind]
    physics_t = constants_struct(kind, "physics", dtype)
    task_t = constants_struct(kind, "task", dtype)

    @wp.kernel(module="unique")
    def transition(
        state: wp.array2d(dtype=dtype),
        action: wp.array2d(dtype=dtype),
        design: wp.array2d(dtype=dtype),
        physics: physics_t,
        # outputs
        next_state: wp.array2d(dtype=dtype),
    ):
        i = wp.tid()
        s = next_row(state, action, design, i, physics)
        for k in range(width):
            next_state[i, k] = s[k]

    @wp.kernel(module="unique")
    def step(
        action: wp.array2d(dtype=dtype),
        design: wp.array2d(dtype=dtype),
        physics: physics_t,
        task: task_t,
        # outputs
        state: wp.array2d(dtype=dtype),  # read and overwritten in place (never taped)
        obs: wp.array2d(dtype=wp.float32),
        reward: wp.array(dtype=wp.float32),
        terminated: wp.array(dtype=wp.bool),
        terms: wp.array2d(dtype=wp.float32),
    ):
        i = wp.tid()
        s, t, done = step_row(state, action, design, i, physics, task)
        for k in range(width):
            state[i, k] = s[k]
        observe_row(state, i, obs)
        terminated[i] = done
        total = t[0]
        terms[i, 0] = wp.float32(t[0])
        for k in range(1, n_terms):
            total = total + t[k]
            terms[i, k] = wp.float32(t[k])
        reward[i] = wp.float32(total)

    @wp.kernel(module="unique")
    def observe(
        state: wp.array2d(dtype=dtype),
        # outputs
        obs: wp.array2d(dtype=wp.float32),
    ):
        i = wp.tid()
        observe_row(state, i, obs)

    return transition, step, observe


def cartpole_kernels(dtype):
    """Cart-pole ``transition``, ``step`` and ``observe`` kernels (:func:`env_kernels`)."""
    return env_kernels("cartpole", dtype)


def pendulum_kernels(dtype):
    """Pendulum ``transition``, ``step`` and ``observe`` kernels (:func:`env_kernels`)."""
    return env_kernels("pendulum", dtype)


def mountain_car_kernels(dtype):
    """Mountain-car ``transition``, ``step`` and ``observe`` kernels (:func:`env_kernels`)."""
    return env_kernels("mountain_car", dtype)
