"""HARL-A's adversary (thesis sec. 6.1.2): normalising flows over a box of morphologies.

* :class:`CDFMixtureBlock`: the thesis's own 1-D flow block (eq. 6.12), a monotone mixture of
  Gaussian CDFs followed by a logit, K = 3 of them for ``v`` in R^1.
* :class:`RealNVPBlock`: an affine coupling block (eqs. 6.13-6.14), K = 8 of them with the
  dimensions reversed between neighbouring blocks, for ``v`` in R^D, D >= 2.
* :class:`MorphologyFlow`: diagonal-Gaussian base (eq. 6.4) -> blocks -> sigmoid -> rescale to
  ``[low, high]``; :meth:`~MorphologyFlow.sample` and :meth:`~MorphologyFlow.log_prob`
  (change of variables, eqs. 6.5-6.8).
* :func:`fit_flow`: maximum-likelihood training, the Monte-Carlo loss of eq. 6.11.
* :func:`learning_potential` (eq. 6.2), :func:`positive_weights` and
  :func:`multinomial_resample`: turn ``(v, l_p)`` pairs into a training batch for the flow.

Conventions: every block maps the *sampling* direction ``forward: q -> p`` (base side to data
side, eq. 6.3) and the *normalising* direction ``inverse: p -> q``, both returning
``(output (B, D), log|det J| (B,))`` of the map they compute, so
``log P_p(p) = log P_q(f^-1(p)) + sum_k log|det J_{f_k^-1}|`` (eq. 6.10). Work in float64
(``flow.double()``) where invertibility to round-off matters (the tests do).

Why no flows library: ``zuko`` (1.6.0, pure Python) is installable here, but the thesis's 1-D
CDF-mixture flow and the sigmoid squash must be written anyway, the thesis's RealNVP is
~30 lines, and one ``(output, log_det)`` interface over all blocks keeps the invertibility and
Jacobian tests uniform; a new runtime dependency for one coupling block did not pay.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F

__all__ = [
    "FlowBlock",
    "CDFMixtureBlock",
    "RealNVPBlock",
    "MorphologyFlow",
    "make_adversary_flow",
    "fit_flow",
    "learning_potential",
    "positive_weights",
    "multinomial_resample",
]

_LOG_2PI = math.log(2.0 * math.pi)


class FlowBlock(nn.Module, abc.ABC):
    """One invertible, differentiable map of R^D (the interface of every block)."""

    @abc.abstractmethod
    def forward(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Sampling direction ``p = f(q)``: ``(p (B, D), log|det J_f(q)| (B,))``."""

    @abc.abstractmethod
    def inverse(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalising direction ``q = f^-1(p)``: ``(q (B, D), log|det J_{f^-1}(p)| (B,))``."""


class CDFMixtureBlock(FlowBlock):
    """The 1-D CDF-mixture flow of eq. 6.12, ``f_CDF = Phi(w N(mu, sigma))``.

    Normalising direction (analytic, differentiable in ``p`` and the parameters):
    ``u(p) = (1 - eps) sum_j w_j N_cdf((p - mu_j) / sigma_j) + eps sigmoid(p)`` in (0, 1), a
    weighted combination of Gaussian CDFs with softmax weights ``w``, then the non-linear
    activation ``q = logit(u)`` maps it back to R so blocks can be stacked. ``u`` is strictly
    increasing, so the block is invertible; the ``eps`` logistic component keeps the tails
    from saturating (``q ~ p - log eps`` far out) and ``u``, ``1 - u`` are computed from log-CDFs
    and log-survival functions, so nothing rounds to 0 or 1.

    Sampling direction: bisection on the monotone ``u`` to round-off, then one Newton step that
    carries the gradient (implicit-function theorem), so ``forward`` is differentiable too.

    Args:
        num_components: Mixture components J.
        eps: Weight of the logistic tail component [-].
    """

    def __init__(self, num_components: int = 8, eps: float = 1e-2) -> None:
        super().__init__()
        self.eps = float(eps)
        self.mu = nn.Parameter(torch.linspace(-2.0, 2.0, num_components))
        self.log_sigma = nn.Parameter(torch.zeros(num_components))
        self.logit_w = nn.Parameter(torch.zeros(num_components))

    def _log_terms(self, p: torch.Tensor):
        """``(log u, log(1 - u), log du/dp)``, each (B, 1), for ``p`` (B, 1)."""
        sigma = self.log_sigma.exp()
        z = (p - self.mu) / sigma  # (B, J)
        log_w = F.log_softmax(self.logit_w, dim=0) + math.log1p(-self.eps)
        log_eps = math.log(self.eps)
        log_u = torch.logsumexp(
            torch.cat([log_w + torch.special.log_ndtr(z), log_eps + F.logsigmoid(p)], -1), -1
        )
        log_1mu = torch.logsumexp(
            torch.cat([log_w + torch.special.log_ndtr(-z), log_eps + F.logsigmoid(-p)], -1), -1
        )
        log_du = torch.logsumexp(
            torch.cat(
                [
                    log_w - 0.5 * z * z - 0.5 * _LOG_2PI - self.log_sigma,
                    log_eps + F.logsigmoid(p) + F.logsigmoid(-p),
                ],
                -1,
            ),
            -1,
        )
        return log_u.unsqueeze(-1), log_1mu.unsqueeze(-1), log_du.unsqueeze(-1)

    def inverse(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``q = logit(u(p))`` and ``log dq/dp = log u' - log u - log(1 - u)``; p, q (B, 1)."""
        log_u, log_1mu, log_du = self._log_terms(p)
        return log_u - log_1mu, (log_du - log_u - log_1mu).squeeze(-1)

    def forward(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Solve ``logit(u(p)) = q`` for ``p`` (B, 1); log-det is minus the inverse's."""
        with torch.no_grad():
            qd = q.detach()
            lo, hi = -torch.ones_like(qd), torch.ones_like(qd)
            for _ in range(64):  # grow the bracket: g(p) ~ p - log(eps) in the tails
                below = self.inverse(lo)[0] > qd
                above = self.inverse(hi)[0] < qd
                if not bool(below.any() or above.any()):
                    break
                lo = torch.where(below, 2.0 * lo, lo)
                hi = torch.where(above, 2.0 * hi, hi)
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                up = self.inverse(mid)[0] < qd
                lo, hi = torch.where(up, mid, lo), torch.where(up, hi, mid)
                if bool(((hi - lo) <= 4 * torch.finfo(qd.dtype).eps * (1 + mid.abs())).all()):
                    break
            p0 = 0.5 * (lo + hi)
        g, log_dg = self.inverse(p0)  # value and log slope at the root, with grad in params
        p = p0 - (g - q) / log_dg.exp().unsqueeze(-1)  # = p0 in value; carries dp/dq, dp/dparams
        return p, -self.inverse(p)[1]


class RealNVPBlock(FlowBlock):
    """Affine coupling (eqs. 6.13-6.14) on ``q`` of width D >= 2, split at ``j = D // 2``.

    ``p_{1:j} = q_{1:j}``, ``p_{j+1:D} = q_{j+1:D} * exp(S(q_{1:j})) + T(q_{1:j})``; the inverse
    is ``q_{j+1:D} = (p_{j+1:D} - T(p_{1:j})) / exp(S(p_{1:j}))`` (eq. 6.14 as printed drops
    the parentheses). ``log|det J| = sum S``. With ``reverse=True`` the dimension order is
    reversed before and after, so neighbouring blocks transform each other's conditioning
    dimensions ("channels reversed"). S is ``tanh``-bounded by ``scale_limit``; the output
    layers start at zero, so a fresh block is the identity.

    Args:
        dim: D.
        hidden: Width of the S and T MLPs (two hidden layers).
        reverse: Reverse the dimension order around the coupling.
        scale_limit: Bound of ``|S|`` [log units].
    """

    def __init__(
        self, dim: int, hidden: int = 64, reverse: bool = False, scale_limit: float = 3.0
    ) -> None:
        super().__init__()
        if dim < 2:
            raise ValueError(f"RealNVPBlock needs dim >= 2, got {dim}; use CDFMixtureBlock")
        self.dim, self.j, self.reverse, self.scale_limit = dim, dim // 2, reverse, scale_limit

        def mlp() -> nn.Sequential:
            net = nn.Sequential(
                nn.Linear(self.j, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(),
                nn.Linear(hidden, dim - self.j),
            )  # fmt: skip
            nn.init.zeros_(net[-1].weight)
            nn.init.zeros_(net[-1].bias)
            return net

        self.S, self.T = mlp(), mlp()

    def _st(self, cond: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.scale_limit * torch.tanh(self.S(cond) / self.scale_limit), self.T(cond)

    def forward(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Eq. 6.13; q, p (B, D)."""
        q = q.flip(-1) if self.reverse else q
        s, t = self._st(q[:, : self.j])
        p = torch.cat([q[:, : self.j], q[:, self.j :] * s.exp() + t], -1)
        return (p.flip(-1) if self.reverse else p), s.sum(-1)

    def inverse(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Eq. 6.14; p, q (B, D)."""
        p = p.flip(-1) if self.reverse else p
        s, t = self._st(p[:, : self.j])
        q = torch.cat([p[:, : self.j], (p[:, self.j :] - t) * (-s).exp()], -1)
        return (q.flip(-1) if self.reverse else q), -s.sum(-1)


class MorphologyFlow(nn.Module):
    """The adversary ``pi_delta``: a distribution over the box ``[low, high]`` of R^D.

    ``q ~ N(mu, diag(sigma^2))`` (learned, delta_2) -> ``z = f_K o ... o f_1(q)`` (delta_1) ->
    ``v = low + (high - low) * sigmoid(z)`` (sec. 6.1.3: squash and rescale to the range).

    Args:
        blocks: The flow blocks f_1 ... f_K.
        low: ``(D,)`` lower bounds of the morphology range [design units].
        high: ``(D,)`` upper bounds.
    """

    def __init__(
        self, blocks: Sequence[FlowBlock], low: Sequence[float], high: Sequence[float]
    ) -> None:
        super().__init__()
        low_t = torch.as_tensor(low, dtype=torch.get_default_dtype()).reshape(-1)
        high_t = torch.as_tensor(high, dtype=torch.get_default_dtype()).reshape(-1)
        if low_t.shape != high_t.shape or not bool((high_t > low_t).all()):
            raise ValueError(f"need low < high of equal length, got low={low}, high={high}")
        self.dim = low_t.numel()
        self.blocks = nn.ModuleList(blocks)
        self.register_buffer("low", low_t)
        self.register_buffer("high", high_t)
        self.base_mu = nn.Parameter(torch.zeros(self.dim))
        self.base_log_sigma = nn.Parameter(torch.zeros(self.dim))

    def base_log_prob(self, q: torch.Tensor) -> torch.Tensor:
        """Diagonal-Gaussian base log-density, q (B, D) -> (B,)."""
        z = (q - self.base_mu) / self.base_log_sigma.exp()
        return (-0.5 * z * z - self.base_log_sigma - 0.5 * _LOG_2PI).sum(-1)

    def to_unbounded(
        self, v: torch.Tensor, clamp: float = 1e-6
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Undo the squash: ``z = logit((v - low) / (high - low))`` and its log|det|, (B,).

        ``(v - low) / (high - low)`` is clamped to ``[clamp, 1 - clamp]`` (boundary samples).
        """
        span = self.high - self.low
        u = ((v - self.low) / span).clamp(clamp, 1.0 - clamp)
        z = torch.log(u) - torch.log1p(-u)
        return z, (-torch.log(u) - torch.log1p(-u) - torch.log(span)).sum(-1)

    def log_prob(self, v: torch.Tensor) -> torch.Tensor:
        """``log pi_delta(v)`` by change of variables (eqs. 6.5-6.8, 6.10), v (B, D) -> (B,)."""
        z, log_det = self.to_unbounded(v)
        for block in reversed(self.blocks):
            z, ld = block.inverse(z)
            log_det = log_det + ld
        return self.base_log_prob(z) + log_det

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """``n`` morphologies, ``(n, D)`` in ``[low, high]``, no gradient."""
        with torch.no_grad():
            eps = torch.randn(
                n, self.dim, generator=generator, dtype=self.base_mu.dtype,
                device=self.base_mu.device,
            )  # fmt: skip
            z = self.base_mu + self.base_log_sigma.exp() * eps
            for block in self.blocks:
                z, _ = block(z)
            return self.low + (self.high - self.low) * torch.sigmoid(z)


def make_adversary_flow(
    low: Sequence[float],
    high: Sequence[float],
    *,
    num_blocks: int | None = None,
    num_components: int = 8,
    hidden: int = 64,
) -> MorphologyFlow:
    """The thesis's adversary for a D-dimensional range (sec. 6.1.3).

    D = 1: ``num_blocks`` (default K = 3) :class:`CDFMixtureBlock`; D >= 2: ``num_blocks``
    (default K = 8) :class:`RealNVPBlock` with the dimension order reversed in every other one.
    """
    dim = len(tuple(low))
    if dim == 1:
        k = 3 if num_blocks is None else num_blocks
        blocks: list[FlowBlock] = [CDFMixtureBlock(num_components) for _ in range(k)]
    else:
        k = 8 if num_blocks is None else num_blocks
        blocks = [RealNVPBlock(dim, hidden, reverse=bool(i % 2)) for i in range(k)]
    return MorphologyFlow(blocks, low, high)


def fit_flow(
    flow: MorphologyFlow,
    samples: torch.Tensor,
    *,
    epochs: int = 64,
    lr: float = 7e-4,
    batch_size: int | None = None,
    optimizer: torch.optim.Optimizer | None = None,
    generator: torch.Generator | None = None,
) -> list[float]:
    """Maximum-likelihood training of ``flow`` on ``samples`` (eq. 6.11).

    Each epoch minimises ``J_adv = -mean log pi_delta(v_n)`` with Adam, in mini-batches of
    ``batch_size`` (default: the whole batch, one step per epoch, as the thesis's n = 64
    adversary epochs at learning rate 7e-4).

    Args:
        flow: The adversary (trained in place).
        samples: ``(M, D)`` morphologies inside the flow's range.
        epochs: Passes over ``samples`` (thesis n = 64).
        lr: Adam learning rate (thesis 7e-4); ignored when ``optimizer`` is given.
        batch_size: Mini-batch size.
        optimizer: Reuse an optimizer across adversary updates (keeps Adam's moments).
        generator: Shuffling RNG.

    Returns:
        The loss of every step [nats].
    """
    opt = optimizer or torch.optim.Adam(flow.parameters(), lr=lr)
    samples = samples.to(flow.base_mu.dtype)
    m = samples.shape[0]
    bs = m if batch_size is None else min(batch_size, m)
    losses = []
    for _ in range(epochs):
        order = torch.randperm(m, generator=generator)
        for start in range(0, m, bs):
            loss = -flow.log_prob(samples[order[start : start + bs]]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
    return losses


def learning_potential(returns: torch.Tensor | Sequence[float]) -> torch.Tensor:
    """Learning potential ``l_p = d(return) / d(episode count)`` (eq. 6.2, fig. 6.3).

    The slope of a least-squares first-order polynomial fit of the episode returns against
    their episode index ``0, 1, ..., E - 1``.

    Args:
        returns: ``(..., E)`` episode returns in episode order, E >= 2.

    Returns:
        ``(...)`` slopes [return units per episode], float64.
    """
    y = torch.as_tensor(returns, dtype=torch.float64)
    e = y.shape[-1]
    if e < 2:
        raise ValueError(f"learning_potential needs at least 2 episodes, got {e}")
    x = torch.arange(e, dtype=torch.float64)
    xc = x - x.mean()
    return ((y - y.mean(-1, keepdim=True)) * xc).sum(-1) / (xc * xc).sum()


def positive_weights(lp: torch.Tensor, floor: float = 1e-2) -> torch.Tensor:
    """Positively scaled learning potentials (sec. 6.1.2): sampling weights summing to 1.

    ``w_i ~ (l_p,i - min l_p) + floor * (max l_p - min l_p)``: the ordering of ``l_p`` is kept,
    the largest potential is sampled most, and ``floor`` keeps every pair sampleable. All
    equal potentials give uniform weights.

    Args:
        lp: ``(F,)`` learning potentials.
        floor: Weight of the smallest potential relative to the range [-].
    """
    lp = torch.as_tensor(lp, dtype=torch.float64)
    span = lp.max() - lp.min()
    if not bool(span > 0):
        return torch.full_like(lp, 1.0 / lp.numel())
    w = lp - lp.min() + floor * span
    return w / w.sum()


def multinomial_resample(
    designs: torch.Tensor,
    weights: torch.Tensor,
    num_samples: int,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Draw ``num_samples`` rows of ``designs`` (F, D) with replacement, P(row i) ~ weights[i].

    Returns:
        ``(num_samples, D)`` resampled designs (the flow's training batch, sec. 6.1.2).
    """
    idx = torch.multinomial(
        torch.as_tensor(weights, dtype=torch.float64), num_samples, replacement=True,
        generator=generator,
    )  # fmt: skip
    return designs[idx]
