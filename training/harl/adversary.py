"""HARL-A's adversary (algorithm 3): its sample pool, learning potentials and updates.

The adversary is the normalising flow of :mod:`warp_spacebot.training.harl.flows`, trained on
learning potentials: :func:`estimate_learning_potential` estimates l_p of one morphology with a
copy of the policy (eq. 6.2); ``_update_adversary`` is one adversary update of an outer update
(positive weights, multinomial resampling, eq. 6.11's fit).
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import torch
from rsl_rl.runners import OnPolicyRunner

from warp_spacebot.envs.registry import TaskSpec
from warp_spacebot.training.checkpoint import CheckpointRunner, load_checkpoint, save_checkpoint
from warp_spacebot.training.harl.config import HarlConfig
from warp_spacebot.training.harl.env import MorphologyVecEnv, Sampler, _env_overrides
from warp_spacebot.training.harl.expert import harl_rsl_rl_cfg
from warp_spacebot.training.harl.flows import (
    MorphologyFlow,
    fit_flow,
    learning_potential,
    make_adversary_flow,
    multinomial_resample,
    positive_weights,
)
from warp_spacebot.training.ppo import PPOConfig

__all__ = ["estimate_learning_potential"]


def _uniform_sampler(low, high, generator: torch.Generator) -> Sampler:
    lo, hi = torch.tensor(low, dtype=torch.float64), torch.tensor(high, dtype=torch.float64)
    return lambda k: lo + (hi - lo) * torch.rand(k, len(lo), generator=generator,
                                                 dtype=torch.float64)  # fmt: skip


class _Pool:
    """iid samples of ``flow`` handed out in order, ``size`` drawn at a time."""

    def __init__(self, flow: MorphologyFlow, size: int, generator: torch.Generator) -> None:
        self.flow, self.size, self.generator = flow, size, generator
        self.clear()

    def clear(self) -> None:
        self._buf, self._next = None, 0

    def draw(self, k: int) -> torch.Tensor:
        out = []
        while k > 0:
            if self._buf is None or self._next >= len(self._buf):
                self._buf, self._next = self.flow.sample(self.size, self.generator), 0
            take = min(k, len(self._buf) - self._next)
            out.append(self._buf[self._next : self._next + take])
            self._next, k = self._next + take, k - take
        return torch.cat(out)


def estimate_learning_potential(
    runner: OnPolicyRunner, lp_runner: OnPolicyRunner, v: torch.Tensor, iterations: int,
    *, failure: bool = False,
) -> tuple[float, int]:  # fmt: skip
    """l_p of one morphology (eq. 6.2; algorithm 3 lines 24-26).

    Copies the policy (actor, critic, optimizer, learning rate) of ``runner`` into
    ``lp_runner``, restarts every env of ``lp_runner`` on ``v``, trains the copy for
    ``iterations`` PPO iterations and fits the slope of the finished episodes' returns against
    their order. Fewer than 2 finished episodes (a policy that never fails in the window) give
    l_p = 0: nothing left to learn there.

    Returns:
        ``(l_p [return per episode], episodes)``.
    """
    src, dst = runner.alg, lp_runner.alg
    dst.actor.load_state_dict(src.actor.state_dict())
    dst.critic.load_state_dict(src.critic.state_dict())
    dst.optimizer.load_state_dict(src.optimizer.state_dict())
    dst.learning_rate = src.learning_rate
    env: MorphologyVecEnv = lp_runner.env
    ids = torch.arange(env.num_envs)
    vv = v.reshape(1, -1).expand(env.num_envs, -1)
    if failure:
        env.restart(ids, failure_sample=vv)
        env.failure_sampler = lambda k: v.reshape(1, -1).expand(k, -1)
    else:
        env.restart(ids, design=vv)
        env.sampler = lambda k: v.reshape(1, -1).expand(k, -1)
    env.episodes.clear()
    lp_runner.learn(num_learning_iterations=iterations)
    rets = [r for _, r in env.episodes]
    if len(rets) < 2:
        return 0.0, len(rets)
    return float(learning_potential(rets)), len(rets)


def _make_adversary(
    cfg: HarlConfig, low, high, gen: torch.Generator
) -> tuple[MorphologyFlow, torch.optim.Adam, _Pool]:
    """The run's fresh adversary over ``[low, high]``: the flow (initialised after reseeding
    torch with ``cfg.seed``), its Adam optimizer and its sample pool (drawn with ``gen``)."""
    torch.manual_seed(cfg.seed)
    flow = make_adversary_flow(low, high).double()
    flow_opt = torch.optim.Adam(flow.parameters(), lr=cfg.adversary_lr)
    pool = _Pool(flow, cfg.sample_pool, gen)
    return flow, flow_opt, pool


def _load_adversary(
    log_dir: str, update: int, flow: MorphologyFlow, flow_opt: torch.optim.Optimizer
) -> None:
    """Load the flow and its optimizer state saved after outer update ``update``
    (``adversary_<update>.pt`` in ``log_dir``)."""
    saved = load_checkpoint(os.path.join(log_dir, f"adversary_{update}.pt"))
    flow.load_state_dict(saved["flow_state_dict"])
    flow_opt.load_state_dict(saved["optimizer_state_dict"])


def _lp_runner(
    cfg: HarlConfig, spec: TaskSpec, ppo: PPOConfig, expert_kw: dict[str, Any] | None
) -> CheckpointRunner:
    """The runner of the policy copy that :func:`estimate_learning_potential` trains:
    ``cfg.lp_num_envs`` envs (seed ``cfg.seed + 1``, episodes capped at
    ``cfg.lp_episode_steps``) that record their episode returns, no log dir."""
    lp_ppo = dataclasses.replace(ppo, num_envs=cfg.lp_num_envs, check_for_nan=False,
                                 num_steps_per_env=cfg.lp_steps_per_env)  # fmt: skip
    lp_over = _env_overrides(cfg, cfg.lp_num_envs, cfg.seed + 1, False)
    if cfg.lp_episode_steps is not None:
        lp_over["max_episode_steps"] = cfg.lp_episode_steps
    lp_env = spec.make_env(**lp_over)
    lp_venv = MorphologyVecEnv(lp_env, cfg.columns, record=True, gamma=ppo.gamma)
    lp_cfg = harl_rsl_rl_cfg(lp_ppo, **(expert_kw or {}))
    return CheckpointRunner(lp_venv, lp_cfg, log_dir=None, device=ppo.device)


def _update_adversary(
    cfg: HarlConfig, o: int, runner: OnPolicyRunner, lp_runner: OnPolicyRunner,
    proposal: Sampler, flow: MorphologyFlow, flow_opt: torch.optim.Optimizer, pool: _Pool,
    gen: torch.Generator, low, high, log_dir: str | None,
) -> dict[str, Any]:  # fmt: skip
    """Outer update ``o``'s adversary update: ``cfg.adversary_pairs`` learning potentials on
    morphologies from ``proposal``, positive weights, multinomial resampling and
    ``cfg.adversary_epochs`` epochs of eq. 6.11; the pool is redrawn and, with ``log_dir``,
    the flow and its optimizer saved as ``adversary_<o>.pt``.

    Returns:
        The update's history fields: ``designs``, ``learning_potential``, ``episodes``,
        ``adversary_loss`` and, for a 1-D flow, ``density`` (fig. 6.6).
    """
    vs = proposal(cfg.adversary_pairs)
    pairs = [
        estimate_learning_potential(
            runner, lp_runner, v, cfg.lp_iterations, failure=cfg.failure_modes
        )
        for v in vs
    ]
    lp = torch.tensor([p[0] for p in pairs], dtype=torch.float64)
    batch = multinomial_resample(vs, positive_weights(lp), cfg.adversary_batch, gen)
    losses = fit_flow(flow, batch, epochs=cfg.adversary_epochs, optimizer=flow_opt,
                      generator=gen)  # fmt: skip
    pool.clear()
    entry: dict[str, Any] = dict(designs=vs.tolist(), learning_potential=lp.tolist(),
                                 episodes=[p[1] for p in pairs],
                                 adversary_loss=losses[-1])  # fmt: skip
    if flow.dim == 1:  # fig. 6.6: the adversary's density over training
        grid = torch.linspace(low[0], high[0], 101, dtype=torch.float64)[1:-1, None]
        with torch.no_grad():
            entry["density"] = {"v": grid[:, 0].tolist(),
                                "p": flow.log_prob(grid).exp().tolist()}  # fmt: skip
    if log_dir is not None:
        save_checkpoint(os.path.join(log_dir, f"adversary_{o}.pt"),
                        {"flow_state_dict": flow.state_dict(),
                         "optimizer_state_dict": flow_opt.state_dict()})  # fmt: skip
    return entry
