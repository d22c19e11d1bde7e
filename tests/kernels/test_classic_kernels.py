"""Gradient checks of the classic-control kernels (kernels/classic.py), float64: each env's
``transition`` (taped by ``differentiable_transition``) and ``observe`` (taped by
``differentiable_observation``). The fused ``step`` kernels work in place and are never taped."""

import numpy as np
import pytest
import warp as wp
from kernel_checks import assert_gradcheck, assert_tape_matches_fd, named, rng, zeros

from warp_spacebot.kernels import classic as K

N = 4
# (factory, state (N, S), action (N, A), design (N, D), physics constants after the design,
# K.CONSTANTS[name]["physics"]);
# states and actions inside every clip (forces, speeds, track), so the map is smooth there
CASES = {
    "cartpole": (
        K.cartpole_kernels,
        lambda g: g.uniform(-0.2, 0.2, (N, 4)),
        lambda g: g.uniform(-0.9, 0.9, (N, 1)),
        lambda g: np.stack([g.uniform(0.5, 2.0, N), g.uniform(0.5, 2.0, N)], axis=1),
        # gravity, force_mag, tau, pole_mass, pole_density, same_material, continuous
        [9.8, 10.0, 0.02, 0.1, 0.1, 1, 1],
    ),
    "pendulum": (
        K.pendulum_kernels,
        lambda g: np.stack([g.uniform(-3.0, 3.0, N), g.uniform(-4.0, 4.0, N)], axis=1),
        lambda g: g.uniform(-1.8, 1.8, (N, 1)),
        lambda g: g.uniform(0.5, 2.0, (N, 2)),
        [10.0, 0.05, 8.0, 2.0],  # gravity, dt, max_speed, max_torque
    ),
    "mountain_car": (
        K.mountain_car_kernels,
        lambda g: np.stack([g.uniform(-1.0, 0.3, N), g.uniform(-0.05, 0.05, N)], axis=1),
        lambda g: g.uniform(-0.9, 0.9, (N, 1)),
        lambda g: g.uniform(0.5, 2.0, (N, 1)),
        # force, gravity, min_position, max_position, max_speed, continuous
        [0.0015, 0.0025, -1.2, 0.6, 0.07, 1],
    ),
}


@pytest.mark.parametrize("name", list(CASES))
def test_transition_gradcheck(name):
    factory, state, action, design, args = CASES[name]
    g = rng(50)
    transition = factory(wp.float64)[0]
    s = state(g)
    assert_gradcheck(
        transition,
        dim=N,
        inputs=[
            named(s),
            named(action(g)),
            named(design(g)),
            K.constants(name, "physics", wp.float64, *args),
        ],  # fmt: skip
        outputs=[zeros(s.shape)],
    )


@pytest.mark.parametrize("name", list(CASES))
def test_observe_tape_matches_finite_differences(name):
    """float32 observations of float64 states: tape versus FD (see kernel_checks)."""
    factory, state, *_ = CASES[name]
    observe = factory(wp.float64)[2]
    obs_dim = {"cartpole": 4, "pendulum": 3, "mountain_car": 2}[name]

    def launch(s):
        obs = wp.zeros((N, obs_dim), dtype=wp.float32, device="cpu", requires_grad=True)
        wp.launch(observe, dim=N, inputs=[s], outputs=[obs], device="cpu")
        return (obs,)

    assert_tape_matches_fd(launch, [named(state(rng(51)))], seed=52)
