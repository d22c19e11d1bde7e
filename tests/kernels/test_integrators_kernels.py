"""Gradient check of kernels/integrators.py: the RK4 step kernel of the generated Nm = 5
float64 module (taped by ``SpaceRobotSim.differentiable_step`` and the env's transition)."""

import warp as wp
from kernel_checks import assert_gradcheck, like, named, random_state, rng, zeros


def test_rk4_step_kernel_gradcheck(sim):
    q, u = random_state(sim, 30)
    n = sim.num_envs
    tau = 0.3 * rng(31).standard_normal((n, sim.nv))
    flags = wp.zeros(n, dtype=wp.int32, device="cpu")  # int: not differentiated
    assert_gradcheck(
        sim.kernels.rk4_step_kernel,
        dim=n,
        inputs=[named(q), named(u), named(tau), *[like(a) for a in sim.body_arrays()[:4]], sim.dt],
        outputs=[zeros((n, sim.nq)), zeros((n, sim.nv)), flags],
    )
    assert not flags.numpy().any()  # every env took the step (no fallback branch)
