"""Gradient check of kernels/design.py: ``bodies_from_design`` (taped by
``SpaceRobotSim.compute_bodies`` in front of every differentiable step)."""

import numpy as np
from kernel_checks import assert_gradcheck, named, rng, zeros

from warp_spacebot.design import model_constants
from warp_spacebot.kernels.design import bodies_from_design


def test_bodies_from_design_gradcheck(sim):
    g = rng(10)
    n, nm = sim.num_envs, sim.nm
    # the sim's three designs (the second with a payload), each number moved by up to 10 %
    design = sim.design_vector().numpy() * g.uniform(0.9, 1.1, (n, sim.layout.size))
    model = np.stack([model_constants(d) for d in sim.designs]) * g.uniform(0.9, 1.1, (n, 12))
    assert design[1, sim.layout.payload_mass] > 0.0 and design[0, sim.layout.payload_mass] == 0.0
    assert_gradcheck(
        bodies_from_design,
        dim=(n, nm + 1),
        inputs=[nm, named(design), named(model)],
        outputs=[
            zeros((n, nm + 1)),
            zeros((n, nm + 1), 3),
            zeros((n, nm + 1), 3),
            zeros((n, nm), 3),
            zeros(n, 3),
        ],  # fmt: skip
    )
