"""Space-robot reward terms (``@wp.func`` blocks, fused by :func:`.step.env_post_step`).

**Rewards** (``TaskParams.reward``): ``REWARD_THESIS``, the six terms of sec. 3.2.4
(:data:`REWARD_TERMS`), or ``REWARD_PROGRESS`` (:data:`PROGRESS_TERMS`), the default: the
change of a potential ``Phi = -(w_p psi(d) + w_o phi + w_v |v| exp(-d / d_v))`` of the
position error ``d`` [m] (``psi(d) = d + d0 ln(1 + d / d0)``, steep near the target), the
axis error ``phi`` [rad] and the moving element's speed ``|v|`` near the target (where the
requirement has a speed limit), a completion bonus, a latch bonus for the grasp's
connection, penalties for collisions and hard stops, and a small effort cost
``-w_e mean(a^2)``. A potential-based
term sums to ``Phi(end) - Phi(start)`` over an episode, so ending early never pays and the
time limit needs no penalty.
"""

from typing import Any

import warp as wp

#: Thesis reward term order (columns of ``terms`` and of the ``scales`` array).
REWARD_TERMS = (
    "distance",
    "completion",
    "actuator_limit",
    "collision",
    "time_limit",
    "final_base_velocity",
)


#: Progress reward term order; the scales array holds ``(w_p [1/m], w_o [1/rad], w_v
#: [s/m], completion, latch, collision, actuator_limit, w_e)``.
PROGRESS_TERMS = (
    "progress",
    "orientation",
    "slow_down",
    "completion",
    "latch",
    "collision",
    "actuator_limit",
    "effort",
)


NUM_TERMS = 8


@wp.func
def distance_reward(distance: Any):
    """Per step: minus the distance [m] between the moving element and its target (3.2.4)."""
    return -distance


@wp.func
def completion_reward(completed: int):
    """+1 (times the scale: 1000 in the thesis) on completing the requirement."""
    return float(completed)


@wp.func
def actuator_limit_penalty(exceeded: int):
    """-1 (times the scale) when an arm joint is past its limits (env docstring)."""
    return -float(exceeded)


@wp.func
def collision_penalty(collided: int):
    """-1 (times the scale) on any collision of the robot or its payload."""
    return -float(collided)


@wp.func
def time_limit_penalty(timed_out: int):
    """-1 (times 30) when the episode reaches the time limit (thesis reward only)."""
    return -float(timed_out)


@wp.func
def final_base_velocity_penalty(final: int, base_speed: Any):
    """At the final step of an episode: minus the base's linear speed [m/s]."""
    return -float(final) * float(base_speed)


@wp.func
def shaped_distance(d: float, d0: float):
    """``psi(d) = d + d0 ln(1 + d / d0)`` [m]: the distance, steeper within ~d0 of 0."""
    return d + d0 * wp.log(1.0 + d / d0)


@wp.func
def progress_reward(d_prev: float, d: float, d0: float):
    """Position progress ``psi(d_prev) - psi(d)`` [m] (times ``w_p``): potential-based."""
    return shaped_distance(d_prev, d0) - shaped_distance(d, d0)


@wp.func
def orientation_reward(phi_prev: float, phi: float):
    """Axis progress ``phi_prev - phi`` [rad] (times ``w_o``): potential-based."""
    return phi_prev - phi


@wp.func
def slow_down_reward(s_prev: float, s: float):
    """Near-target speed given up, ``s_prev - s`` with ``s = |v| exp(-d / d_v)`` [m/s]
    (times ``w_v``): potential-based."""
    return s_prev - s


@wp.func
def effort_cost(action: wp.array2d(dtype=Any), i: int, nv: int):
    """Minus the mean squared (clipped) command [-] (times ``w_e``): fuel and wheel work."""
    x = action[i, 0]
    one = x - x + type(x)(1.0)
    acc = float(0.0)
    for k in range(nv):
        a = float(wp.clamp(action[i, k], -one, one))
        acc += a * a
    return -acc / float(nv)


@wp.func
def progress_terms(
    scales: wp.array(dtype=float),
    prev: wp.vec3,
    now: wp.vec3,
    log_scale: float,
    success: int,
    latched: int,
    collided: int,
    exceeded: int,
    effort: float,
):
    """The scaled :data:`PROGRESS_TERMS` (8,) from the progress state ``(d, phi, s)`` of the
    previous step ``prev`` and of this one ``now`` (module docstring) and ``effort``
    (:func:`effort_cost`)."""
    return wp.vector(
        scales[0] * progress_reward(prev[0], now[0], log_scale),
        scales[1] * orientation_reward(prev[1], now[1]),
        scales[2] * slow_down_reward(prev[2], now[2]),
        scales[3] * completion_reward(success),
        scales[4] * float(latched),
        scales[5] * collision_penalty(collided),
        scales[6] * actuator_limit_penalty(exceeded),
        scales[7] * effort,
    )


@wp.func
def thesis_terms(
    scales: wp.array(dtype=float),
    d: float,
    success: int,
    exceeded: int,
    collided: int,
    time_penalty: int,
    final: int,
    base_speed: Any,
):
    """The scaled :data:`REWARD_TERMS` (sec. 3.2.4) in the first 6 of 8 entries (the rest
    0); ``final`` 1 on the episode's last step, ``base_speed`` [m/s]."""
    return wp.vector(
        scales[0] * distance_reward(d),
        scales[1] * completion_reward(success),
        scales[2] * actuator_limit_penalty(exceeded),
        scales[3] * collision_penalty(collided),
        scales[4] * time_limit_penalty(time_penalty),
        scales[5] * final_base_velocity_penalty(final, base_speed),
        0.0,
        0.0,
    )


@wp.func
def write_reward(
    i: int,
    t: Any,
    # outputs
    reward: wp.array(dtype=float),
    terms: wp.array2d(dtype=float),
):
    """Env ``i``'s reward, the sum of its terms ``t`` (8,), and the terms themselves (the
    thesis reward has 6, the progress reward 8: as many as ``terms`` has columns)."""
    total = float(0.0)
    for k in range(NUM_TERMS):
        total += t[k]
    for k in range(terms.shape[1]):
        terms[i, k] = t[k]
    reward[i] = total
