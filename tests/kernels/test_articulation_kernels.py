"""Gradient checks of the generated articulation kernels (kernels/articulation.py), Nm = 5,
float64: ``mass_matrix_kernel`` (taped by the space-robot env's joint servo) and
``kinematics_kernel`` (taped by its differentiable observation), and the sim's
``forward_dynamics_kernel`` / ``inverse_dynamics_kernel`` (the CRBA + RNEA + Cholesky and RNEA
funcs that the RK4 step composes, checked here one launch at a time)."""

import pytest
from kernel_checks import assert_gradcheck, like, named, random_state, rng, zeros


def _props(sim):
    """Body-property inputs (mass, com, inertia, joint_offset) as gradcheckable arrays."""
    return [like(a) for a in sim.body_arrays()[:4]]


def test_mass_matrix_kernel_gradcheck(sim):
    q, _ = random_state(sim, 20)
    n, nv = sim.num_envs, sim.nv
    assert_gradcheck(
        sim.kernels.mass_matrix_kernel,
        dim=n,
        inputs=[named(q), *_props(sim)],
        outputs=[zeros((n, nv, nv))],
    )


def test_kinematics_kernel_gradcheck(sim):
    q, u = random_state(sim, 21)
    n = sim.num_envs
    ee_offset = like(sim.body_arrays()[4])
    assert_gradcheck(
        sim.kernels.kinematics_kernel,
        dim=n,
        inputs=[named(q), named(u), *_props(sim), ee_offset],
        outputs=[zeros((n, sim.num_bodies), 7), zeros(n, 7), zeros(n, 6)],
    )


# udot = D^-1 (tau - C u) has entries ~300 and second derivatives ~1e6 at the wrist (its roll
# inertia is ~1e-5 kg m^2, cond(D) ~1e6): a step of 1e-5 balances truncation and round-off,
# and 1e-5 absolute is 3e-8 of the outputs.
@pytest.mark.parametrize(
    "name, tol",
    [("forward_dynamics_kernel", {"eps": 1e-5, "atol": 1e-5}), ("inverse_dynamics_kernel", {})],
)
def test_dynamics_kernel_gradcheck(sim, name, tol):
    q, u = random_state(sim, 22)
    n, nv = sim.num_envs, sim.nv
    x = 0.3 * rng(23).standard_normal((n, nv))  # tau or udot
    assert_gradcheck(
        getattr(sim.kernels, name),
        dim=n,
        inputs=[named(q), named(u), named(x), *_props(sim)],
        outputs=[zeros((n, nv))],
        **tol,
    )
