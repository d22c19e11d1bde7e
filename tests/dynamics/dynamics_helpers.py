"""Random states and designs for the dynamics tests."""

import torch

from warp_spacebot import RobotDesign


def random_state(sim, seed: int, *, joint_scale=1.0, vel_scale=0.5, far=True):
    """Random (q, u) of the sim's dtype: base anywhere (if ``far``), random attitude."""
    g = torch.Generator().manual_seed(seed)
    dt = sim.torch_dtype
    N = sim.num_envs
    q = torch.zeros(N, sim.nq, dtype=dt)
    if far:
        q[:, :3] = 3.0 * torch.randn(N, 3, generator=g, dtype=dt)
    quat = torch.randn(N, 4, generator=g, dtype=dt)
    q[:, 3:7] = quat / quat.norm(dim=1, keepdim=True)
    q[:, 7:] = joint_scale * (2 * torch.rand(N, sim.nm, generator=g, dtype=dt) - 1) * 3.0
    u = vel_scale * torch.randn(N, sim.nv, generator=g, dtype=dt)
    return q, u


def mixed_designs(nm: int) -> list[RobotDesign]:
    """Three different designs with ``nm`` joints: small/large bases, with and without payload."""
    lengths = (0.0,) + tuple(0.1 + 0.05 * k for k in range(nm - 2)) + (0.03,)
    a = RobotDesign.from_form_factor("3U", link_lengths=lengths)
    b = RobotDesign.from_form_factor("24U", link_lengths=lengths).with_payload(
        13.2, (0.4, 0.35, 0.2)
    )
    c = RobotDesign(base_dims=(0.25, 0.15, 0.35), base_mass=20.0, link_lengths=lengths)
    return [a, b, c]
