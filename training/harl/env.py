"""HARL's envs: the rsl_rl adapter that draws each episode's morphology, and env overrides.

* :class:`MorphologyVecEnv`: the rsl_rl adapter whose resets draw each episode's morphology
  ``v_T`` (and failure mask) from a sampler (the adversary), and which records episode returns
  for the learning potential.
* ``_nominal_overrides``: env overrides of the nominal morphology (the expert's, the
  evaluation's); ``_env_overrides``: those of a run's policy and learning-potential envs.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch

from warp_spacebot.envs.adapters import RslRlVecEnv
from warp_spacebot.envs.base import BatchedEnv
from warp_spacebot.envs.config import FailureConfig
from warp_spacebot.envs.registry import get_task
from warp_spacebot.training.harl.config import HarlConfig

__all__ = ["MorphologyVecEnv", "Sampler"]


Sampler = Callable[[int], torch.Tensor]


def _nominal_overrides(env_overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Env overrides of the nominal morphology: ``env_overrides`` (the task setting, e.g. the
    space robot's quick-budget env) without design sampling or sensor failures."""
    return {**dict(env_overrides or {}), "design_low": None, "design_high": None,
            "failure": FailureConfig()}  # fmt: skip


class MorphologyVecEnv(RslRlVecEnv):
    """:class:`~warp_spacebot.envs.RslRlVecEnv` that draws each episode's ``v_T`` at reset.

    With ``sampler`` (the adversary) a finished env restarts through ``env.reset(ids,
    design=...)`` with the columns ``columns`` drawn by ``sampler(k) -> (k, len(columns))``
    and the other columns kept; with ``failure_sampler(k) -> (k, O)`` in [0, 1] the episode's
    failure mask is ``sample <= 0.5`` (sec. 6.2.6). Without samplers the env's own reset
    sampling applies (``design_low``/``design_high``, ``FailureConfig``): that is HARL's uniform
    draw. Observations are the env's groups.

    The step is the base adapter's: :meth:`draw` is its
    :attr:`~warp_spacebot.envs.adapters.RslRlVecEnv.reset_sampler` (``{}`` without samplers,
    the env's own reset sampling) and :meth:`on_step` tracks the returns. With
    ``record=True`` every finished episode appends ``(v (len(columns),) or the failure
    sample (O,), return)`` to :attr:`episodes`, in completion order; the return is
    ``sum_t gamma^t r_t`` (eq. 6.2).
    """

    def __init__(
        self,
        env: BatchedEnv,
        columns: Sequence[int],
        *,
        sampler: Sampler | None = None,
        failure_sampler: Sampler | None = None,
        record: bool = False,
        gamma: float = 1.0,
    ) -> None:
        super().__init__(env, reset_sampler=self.draw)
        self.columns = torch.as_tensor(tuple(columns), dtype=torch.long)
        self.sampler, self.failure_sampler = sampler, failure_sampler
        self.record, self.gamma = record, float(gamma)
        n = env.num_envs
        self._ret = torch.zeros(n, dtype=torch.float64)
        self._disc = torch.ones(n, dtype=torch.float64)
        self._fail_v = torch.ones(n, env.obs_dim, dtype=torch.float64)
        self.episodes: list[tuple[torch.Tensor, float]] = []
        if sampler is not None or failure_sampler is not None:
            self.restart(torch.arange(n))

    def morphology(self) -> torch.Tensor:
        """The current episode's ``v`` per env: ``(N, len(columns))`` design columns, or the
        ``(N, O)`` failure sample with a ``failure_sampler``."""
        if self.failure_sampler is not None:
            return self._fail_v.clone()
        return self.env.design[:, self.columns].to(torch.float64)

    def restart(self, ids: torch.Tensor, design: torch.Tensor | None = None,
                failure_sample: torch.Tensor | None = None) -> None:  # fmt: skip
        """Start new episodes in ``ids`` with the given or freshly sampled ``v``."""
        self.env.reset(ids, **self.draw(ids, design, failure_sample))
        self._ret[ids], self._disc[ids] = 0.0, 1.0

    def draw(self, ids: torch.Tensor, design: torch.Tensor | None = None,
             failure_sample: torch.Tensor | None = None) -> dict[str, torch.Tensor]:  # fmt: skip
        """The :class:`~warp_spacebot.envs.adapters.ResetSampler` of this adapter: the next
        episode's ``env.reset`` arguments for ``ids`` ``(M,)``, from ``design`` ``(M,
        len(columns))`` / ``failure_sample`` ``(M, O)`` if given, else from :attr:`sampler` /
        :attr:`failure_sampler` (neither: ``{}``, the env's own reset sampling).

        Returns:
            ``{"design": (M, D_env)}`` (the other columns kept) and/or ``{"failure_mask":
            (M, O)}`` (``sample <= 0.5``).
        """
        k = len(ids)
        kw: dict[str, Any] = {}
        if design is not None or self.sampler is not None:
            v = design if design is not None else self.sampler(k)
            full = self.env.design[ids].clone()
            full[:, self.columns] = torch.as_tensor(v, dtype=full.dtype).reshape(k, -1)
            kw["design"] = full
        if failure_sample is not None or self.failure_sampler is not None:
            u = failure_sample if failure_sample is not None else self.failure_sampler(k)
            u = torch.as_tensor(u, dtype=torch.float64).reshape(k, -1)
            self._fail_v[ids] = u
            kw["failure_mask"] = (u <= 0.5).to(torch.float32)
        return kw

    def on_step(self, rewards: torch.Tensor, dones: torch.Tensor) -> None:
        """Add the step's discounted reward; record (with ``record``) and restart the returns
        of the episodes that ended (before their envs reset)."""
        self._ret += self._disc * rewards.to(torch.float64)
        self._disc *= self.gamma
        if bool(dones.any()):
            ids = dones.nonzero().squeeze(-1)
            if self.record:
                v = self.morphology()[ids]
                self.episodes.extend(zip(v, self._ret[ids].tolist()))
            self._ret[ids], self._disc[ids] = 0.0, 1.0


def _env_overrides(cfg: HarlConfig, num_envs: int, seed: int, uniform: bool) -> dict[str, Any]:
    spec = get_task(cfg.task)
    over: dict[str, Any] = {"num_envs": num_envs, "seed": seed,
                            **_nominal_overrides(cfg.env_overrides)}  # fmt: skip
    if uniform and not cfg.failure_modes:
        probe = spec.make_env(num_envs=1, **_nominal_overrides(cfg.env_overrides))
        nominal = list(probe.design[0].tolist())
        lo, hi = list(nominal), list(nominal)
        for c, a, b in zip(cfg.columns, cfg.low, cfg.high):
            lo[c], hi[c] = a, b
        over.update(design_low=tuple(lo), design_high=tuple(hi))
    if uniform and cfg.failure_modes:
        over["failure"] = FailureConfig(probability=0.5)
    return over
