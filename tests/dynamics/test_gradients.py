"""Test 4 of issue 2: wp.Tape gradients through k = 1, 5 and 50 RK4 steps vs central finite
differences in float64, for Nm = 5, 6 and 7.

Inputs checked: the joint/base torques (each step's own tau), the initial state (q0, u0) and
the raw design numbers (link lengths, base dims, base mass, payload mass). The loss is a
fixed random linear functional of the final state, so its gradient is a vector-Jacobian
product; each input group is checked along two random directions, and every design number on
its own. Errors are relative to the Cauchy-Schwarz bound |grad| |direction|; measured:
~1e-9 to ~1e-8.
"""

import numpy as np
import pytest
import torch
import warp as wp
from dynamics_helpers import random_state

from warp_spacebot import RobotDesign
from warp_spacebot.sim import SpaceRobotSim

EPS = 1e-6


def _design(nm):
    lengths = (0.0,) + tuple(0.3 - 0.04 * k for k in range(nm - 2)) + (0.02,)
    return RobotDesign.from_form_factor("12U", link_lengths=lengths).with_payload(
        5.0, (0.3, 0.2, 0.2)
    )


class _Problem:
    def __init__(self, nm, k):
        self.sim = SpaceRobotSim(_design(nm), num_envs=2)
        q, u = random_state(self.sim, 40 + nm, joint_scale=0.3, vel_scale=0.2, far=False)
        g = torch.Generator().manual_seed(50 + k)
        self.x = {
            "q0": q.numpy(),
            "u0": u.numpy(),
            "tau": (torch.rand(k, 2, self.sim.nv, generator=g, dtype=torch.float64) - 0.5).numpy(),
            "design": self.sim.design_vector().numpy(),
        }
        self.wq = torch.randn(2, self.sim.nq, generator=g, dtype=torch.float64).numpy()
        self.wu = torch.randn(2, self.sim.nv, generator=g, dtype=torch.float64).numpy()

    def _arrays(self, x, rg):
        a = {n: wp.array(v, dtype=wp.float64, requires_grad=rg) for n, v in x.items() if n != "tau"}
        a["tau"] = [wp.array(t, dtype=wp.float64, requires_grad=rg) for t in x["tau"]]
        return a

    def loss(self, x):
        a = self._arrays(x, False)
        qT, uT = self.sim.simulate(a["q0"], a["u0"], a["tau"], a["design"])[-1]
        return float((qT.numpy() * self.wq).sum() + (uT.numpy() * self.wu).sum())

    def tape_gradients(self):
        a = self._arrays(self.x, True)
        tape = wp.Tape()
        with tape:
            qT, uT = self.sim.simulate(a["q0"], a["u0"], a["tau"], a["design"])[-1]
        tape.backward(
            grads={qT: wp.array(self.wq, dtype=wp.float64), uT: wp.array(self.wu, dtype=wp.float64)}
        )
        g = {n: a[n].grad.numpy().copy() for n in ("q0", "u0", "design")}
        g["tau"] = np.stack([t.grad.numpy() for t in a["tau"]])
        tape.zero()
        return g

    def fd(self, name, direction):
        xp = {n: v.copy() for n, v in self.x.items()}
        xm = {n: v.copy() for n, v in self.x.items()}
        xp[name] = self.x[name] + EPS * direction
        xm[name] = self.x[name] - EPS * direction
        return (self.loss(xp) - self.loss(xm)) / (2 * EPS)


@pytest.mark.parametrize("nm", [5, 6, 7])
@pytest.mark.parametrize("k", [1, 5, 50])
def test_tape_gradients_match_finite_differences(nm, k):
    p = _Problem(nm, k)
    grads = p.tape_gradients()
    rng = np.random.default_rng(nm * 100 + k)
    worst = 0.0
    for name in ("tau", "q0", "u0"):
        for _ in range(2):
            d = rng.standard_normal(p.x[name].shape)
            analytic, numeric = float((grads[name] * d).sum()), p.fd(name, d)
            # Relative to the Cauchy-Schwarz bound |g| |d| of the directional derivative.
            err = abs(analytic - numeric) / (np.linalg.norm(grads[name]) * np.linalg.norm(d))
            worst = max(worst, err)
            assert err < 1e-6, (name, analytic, numeric)
    layout = p.sim.layout
    cols = {"dx": 0, "dy": 1, "dz": 2, "m_sc": layout.base_mass, "m_payload": layout.payload_mass}
    cols.update({f"l{i + 1}": layout.link_lengths.start + i for i in range(1, nm)})
    scale = np.linalg.norm(grads["design"])
    for label, c in cols.items():
        d = np.zeros_like(p.x["design"])
        d[:, c] = max(1.0, abs(p.x["design"][0, c]))  # relative step for the masses [kg]
        analytic, numeric = float((grads["design"] * d).sum()), p.fd("design", d)
        err = abs(analytic - numeric) / (scale * np.linalg.norm(d))
        worst = max(worst, err)
        assert err < 1e-6, (label, analytic, numeric)
    print(f"nm={nm} k={k}: worst relative gradient error {worst:.1e}")
