"""HARL-A's adversary flows (thesis eqs. 6.2, 6.5-6.14): invertibility, Jacobians, ML fit."""

import math
import time

import pytest
import torch

from warp_spacebot.training.harl.flows import (
    CDFMixtureBlock,
    MorphologyFlow,
    RealNVPBlock,
    fit_flow,
    learning_potential,
    make_adversary_flow,
    multinomial_resample,
    positive_weights,
)


def _randomised(block: torch.nn.Module, seed: int, scale: float = 0.5) -> torch.nn.Module:
    """A float64 block with random parameters (fresh RealNVP blocks are the identity)."""
    g = torch.Generator().manual_seed(seed)
    block = block.double()
    with torch.no_grad():
        for p in block.parameters():
            p.add_(scale * torch.randn(p.shape, generator=g, dtype=p.dtype))
    return block


BLOCKS = [
    ("cdf", lambda: CDFMixtureBlock(num_components=5), 1),
    ("realnvp", lambda: RealNVPBlock(2, hidden=16), 2),
    ("realnvp-reversed-3d", lambda: RealNVPBlock(3, hidden=16, reverse=True), 3),
]


@pytest.mark.parametrize(("name", "make", "dim"), BLOCKS, ids=[b[0] for b in BLOCKS])
def test_block_is_invertible_and_log_det_matches_autograd_jacobian(name, make, dim):
    block = _randomised(make(), seed=1)
    q = 2.0 * torch.randn(64, dim, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    p, ld = block(q)
    q2, ld_inv = block.inverse(p)
    assert torch.allclose(q2, q, atol=1e-9, rtol=0), (q2 - q).abs().max()
    assert torch.allclose(ld, -ld_inv, atol=1e-9)
    # the map does something (not the identity) and the log-dets vary
    assert (p - q).abs().max() > 1e-2 and ld.std() > 1e-3
    for i in range(0, 64, 8):  # log|det J| of f and of f^-1 against autograd Jacobians
        jac = torch.autograd.functional.jacobian(lambda x: block(x.unsqueeze(0))[0][0], q[i])
        assert torch.allclose(torch.linalg.slogdet(jac)[1], ld[i], atol=1e-8)
        jac_inv = torch.autograd.functional.jacobian(
            lambda x: block.inverse(x.unsqueeze(0))[0][0], p[i]
        )
        assert torch.allclose(torch.linalg.slogdet(jac_inv)[1], ld_inv[i], atol=1e-8)


def test_cdf_block_inverts_far_in_the_tails():
    block = _randomised(CDFMixtureBlock(num_components=3), seed=3)
    q = torch.tensor([[-40.0], [-8.0], [0.0], [8.0], [40.0]], dtype=torch.float64)
    p, _ = block(q)
    assert torch.isfinite(p).all()
    assert torch.allclose(block.inverse(p)[0], q, atol=1e-8)


def _flow(dim: int, seed: int, hidden: int = 16) -> MorphologyFlow:
    torch.manual_seed(seed)
    low, high = [0.5] * dim, [10.0] * dim
    return make_adversary_flow(low, high, hidden=hidden).double()


def test_thesis_block_counts_and_types():
    one, two = make_adversary_flow([0.5], [10.0]), make_adversary_flow([0.5, 0.5], [10.0, 10.0])
    assert len(one.blocks) == 3 and all(isinstance(b, CDFMixtureBlock) for b in one.blocks)
    assert len(two.blocks) == 8 and all(isinstance(b, RealNVPBlock) for b in two.blocks)
    assert [b.reverse for b in two.blocks] == [False, True] * 4


def test_density_integrates_to_one_and_samples_stay_in_range():
    flow = _flow(1, seed=0)
    for b in flow.blocks:
        _randomised(b, seed=4)
    v = torch.linspace(0.5, 10.0, 20001, dtype=torch.float64)[1:-1, None]
    with torch.no_grad():
        mass = torch.trapezoid(flow.log_prob(v).exp(), v[:, 0])
    assert abs(float(mass) - 1.0) < 2e-3, float(mass)
    s = flow.sample(2000, generator=torch.Generator().manual_seed(0))
    assert s.shape == (2000, 1) and bool(((s >= 0.5) & (s <= 10.0)).all())
    flow2 = _flow(2, seed=0)
    for b in flow2.blocks:
        _randomised(b, seed=5, scale=0.1)
    g = torch.linspace(0.5, 10.0, 401, dtype=torch.float64)[1:-1]
    grid = torch.cartesian_prod(g, g)
    with torch.no_grad():
        dens = flow2.log_prob(grid).exp().reshape(len(g), len(g))
    mass2 = torch.trapezoid(torch.trapezoid(dens, g, dim=1), g)
    assert abs(float(mass2) - 1.0) < 2e-2, float(mass2)


def _bimodal_1d(n: int, g: torch.Generator) -> torch.Tensor:
    """Mixture 0.4 N(2.5, 0.6^2) + 0.6 N(7.5, 0.8^2) on [0.5, 10] (tails beyond: < 2e-3)."""
    pick = torch.rand(n, generator=g) < 0.4
    a, b = 2.5 + 0.6 * torch.randn(n, generator=g), 7.5 + 0.8 * torch.randn(n, generator=g)
    x = torch.where(pick, a, b)
    return x[(x > 0.5) & (x < 10.0)].double().unsqueeze(-1)


def _bimodal_1d_log_pdf(x: torch.Tensor) -> torch.Tensor:
    x = x[:, 0]

    def log_n(mu, s):
        return -0.5 * ((x - mu) / s) ** 2 - math.log(s) - 0.5 * math.log(2 * math.pi)

    return torch.logaddexp(math.log(0.4) + log_n(2.5, 0.6), math.log(0.6) + log_n(7.5, 0.8))


def _bimodal_2d(n: int, g: torch.Generator) -> torch.Tensor:
    """Equal mixture of N((3, 7), 0.7^2 I) and N((7, 3), 0.7^2 I) on [0.5, 10]^2."""
    pick = (torch.rand(n, 1, generator=g) < 0.5).double()
    mu = pick * torch.tensor([3.0, 7.0]) + (1 - pick) * torch.tensor([7.0, 3.0])
    x = mu + 0.7 * torch.randn(n, 2, generator=g, dtype=torch.float64)
    return x[((x > 0.5) & (x < 10.0)).all(-1)]


def _bimodal_2d_log_pdf(x: torch.Tensor) -> torch.Tensor:
    def log_n(mu):
        d = x - torch.tensor(mu, dtype=x.dtype)
        return (-0.5 * (d / 0.7) ** 2).sum(-1) - 2 * math.log(0.7) - math.log(2 * math.pi)

    return torch.logaddexp(log_n([3.0, 7.0]), log_n([7.0, 3.0])) + math.log(0.5)


@pytest.mark.parametrize(
    ("dim", "sampler", "log_pdf", "steps", "bound"),
    [
        (1, _bimodal_1d, _bimodal_1d_log_pdf, 300, 0.03),
        (2, _bimodal_2d, _bimodal_2d_log_pdf, 300, 0.1),
    ],
    ids=["cdf-1d", "realnvp-2d"],
)
def test_maximum_likelihood_recovers_a_bimodal_density(dim, sampler, log_pdf, steps, bound):
    """KL(p* || pi_delta) = E_p*[log p* - log pi_delta] on held-out samples falls below ``bound``
    nats after ML training (eq. 6.11) on 1000 samples, full batch, Adam at 1e-2 (measured:
    1-D 0.59 -> 0.006, 2-D 1.29 -> 0.053); the untrained flow is far off (> 5x the bound)."""
    t0 = time.perf_counter()
    g = torch.Generator().manual_seed(0)
    train, held_out = sampler(1000, g), sampler(4000, g)
    flow = _flow(dim, seed=0)

    def kl() -> float:
        with torch.no_grad():
            return float((log_pdf(held_out) - flow.log_prob(held_out)).mean())

    before = kl()
    fit_flow(flow, train, epochs=steps, lr=1e-2, generator=g)
    after = kl()
    print(f"\n{dim}-D bimodal: KL estimate {before:.3f} -> {after:.4f} nats "
          f"(bound {bound}), {time.perf_counter() - t0:.1f} s")  # fmt: skip
    assert before > 5 * bound
    assert after < bound


def test_learning_potential_of_linear_returns_is_their_slope():
    e = torch.arange(20, dtype=torch.float64)
    assert float(learning_potential(3.0 + 2.5 * e)) == pytest.approx(2.5, abs=1e-12)
    batch = torch.stack([7.0 - 0.75 * e, torch.full_like(e, 4.0), 100 + 40.0 * e])
    slopes = torch.tensor([-0.75, 0.0, 40.0], dtype=torch.float64)
    assert torch.allclose(learning_potential(batch), slopes)
    g = torch.Generator().manual_seed(0)
    noisy = 1.5 * e + torch.randn(20, generator=g, dtype=torch.float64)
    assert float(learning_potential(noisy)) == pytest.approx(1.5, abs=0.2)
    with pytest.raises(ValueError, match="at least 2"):
        learning_potential([1.0])


def test_positive_weights_keep_order_and_are_positive():
    w = positive_weights(torch.tensor([-3.0, 0.0, 5.0, 1.0]))
    assert bool((w > 0).all()) and float(w.sum()) == pytest.approx(1.0)
    assert w.argsort().tolist() == [0, 1, 3, 2]
    equal = positive_weights(torch.tensor([2.0, 2.0]))
    assert torch.allclose(equal, torch.tensor([0.5, 0.5], dtype=torch.float64))


def test_resampling_frequencies_follow_the_weights():
    designs = torch.tensor([[0.5], [2.0], [5.0], [9.0]], dtype=torch.float64)
    weights = torch.tensor([0.1, 0.2, 0.6, 0.1], dtype=torch.float64)
    n = 200_000
    s = multinomial_resample(designs, weights, n, generator=torch.Generator().manual_seed(0))
    assert s.shape == (n, 1)
    freq = torch.stack([(s[:, 0] == d).double().mean() for d in designs[:, 0]])
    # 4 sigma of a binomial frequency at n = 2e5 is < 0.005
    assert torch.allclose(freq, weights, atol=0.005), freq
    g = torch.Generator().manual_seed(1)
    unweighted = multinomial_resample(designs, torch.ones(4), n, generator=g)
    assert (unweighted[:, 0] == 5.0).double().mean() == pytest.approx(0.25, abs=0.005)


def test_adversary_update_moves_samples_towards_high_learning_potential():
    """Sec. 6.1.2 pipeline: F = 15 uniform designs with l_p rising with pole length -> positive
    weights -> multinomial resampling -> ML fit. The flow then samples long poles more often."""
    g = torch.Generator().manual_seed(0)
    flow = _flow(1, seed=0)
    v = 0.5 + 9.5 * torch.rand(15, 1, generator=g, dtype=torch.float64)
    lp = (v[:, 0] - 0.5) ** 2  # learning potential grows with length
    before = flow.sample(4000, generator=g)
    batch = multinomial_resample(v, positive_weights(lp), 512, generator=g)
    fit_flow(flow, batch, epochs=200, lr=1e-2, generator=g)
    after = flow.sample(4000, generator=g)
    print(
        f"\nmean sampled length {before.mean():.2f} -> {after.mean():.2f} m "
        f"(weighted target mean {float((positive_weights(lp) * v[:, 0]).sum()):.2f} m)"
    )
    assert float(after.mean()) > float(before.mean()) + 1.5
    assert float((after > 7.0).double().mean()) > 2 * float((before > 7.0).double().mean())
