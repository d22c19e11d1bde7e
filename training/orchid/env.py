"""ORCHID's rsl_rl adapter: one design per env per episode, drawn from the design distribution.

:class:`DesignVecEnv` draws every env's design at every reset and adds the observation groups
that rsl_rl's storage then keeps for the design update (``"state"``, ``"design_sample"`` and,
where the env has them, ``"context"`` and the PID groups); :func:`differentiable_observation`
is the env's critic observation on a tape, as the re-simulation sees it.

Envs whose observation depends on the design and on per-step flags (the space robot: body
poses from the design's kinematics, the attached payload, the grasp phase) offer
``differentiable_observation(state, design, context)``, ``step_context()`` and
``context_design(design, context)``: the adapter stores the flags as the ``"context"`` group
and the re-simulation steps and observes every stored row with that row's flags (the
space robot's context also holds where the latch holds the payload, so the env's
``transition(state, action, design, context=...)`` steps it with that step's pose; the
hard-gated mission on top of this is :mod:`warp_spacebot.training.orchid.mission`).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from warp_spacebot.envs.adapters import RslRlVecEnv
from warp_spacebot.envs.base import BatchedEnv
from warp_spacebot.training.orchid.design_space import DesignSpace

__all__ = ["DesignVecEnv", "differentiable_observation"]


def differentiable_observation(
    env: BatchedEnv,
    state: torch.Tensor,
    design: torch.Tensor | None = None,
    context: torch.Tensor | None = None,
) -> torch.Tensor:
    """The env's full (critic) observation of ``state``, differentiable in ``state`` (and, for
    the space robot, in ``design``): the ``"critic"`` group of
    :meth:`~warp_spacebot.envs.base.BatchedEnv.differentiable_observation`, the env's own
    observe kernel on a tape, so rollout and re-simulation see identical observations.

    Args:
        env: An env with a differentiable observation (classic envs, the space robot).
        state: ``(B, S)`` in the env dtype.
        design: ``(B, D_env)`` design rows (used by the space robot).
        context: ``(B, C)`` the env's ``step_context`` rows (idem).

    Returns:
        ``(B, O)`` float32.
    """
    return env.differentiable_observation(state, design, context)["critic"]


class DesignVecEnv(RslRlVecEnv):
    """:class:`~warp_spacebot.envs.RslRlVecEnv` whose resets draw designs from a sampler.

    The step is the base adapter's; :meth:`set_sampler` installs :meth:`draw` as its
    :attr:`~warp_spacebot.envs.adapters.RslRlVecEnv.reset_sampler`, :meth:`after_reset` keeps
    the PID integral and :meth:`observations` adds the groups below.

    Besides the env's groups, observations carry ``"state"`` ``(N, S)`` (env dtype, the
    physical state) and ``"design_sample"`` ``(N, D)`` (float64, the unbounded sample ``u`` of
    the current episode's design, entry units). Until :meth:`set_sampler` is called every env
    keeps the design it has and ``design_sample`` holds the space's initial values.

    The env's own uniform design sampling (``design_low``/``design_high``) must be off: the
    design distribution replaces it, through the same ``reset(design=...)`` path.

    An env with a ``step_context()`` method (per-step flags its observation and dynamics
    depend on besides state and design, e.g. the space robot's attached payload and grasp
    phase) adds the group ``"context"`` ``(N, C)``, so that re-simulation uses the flags of
    the stored rollout.

    With a :class:`~warp_spacebot.training.orchid.pid_policy.PIDSpec` (the PID controller of
    algorithm 2) it also keeps ``"pid_gains"`` ``(N, 3)``, drawn per episode like the design, and
    ``"pid_integral"`` ``(N, 1)``, the running ``sum e dt`` of the episode's error.

    Args:
        env: The native env.
        space: The optimised design entries (a subset of the env's design columns).
        seed: Seed of the design sampler's torch generator.
        pid: PID error spec, or ``None`` (no PID groups).
    """

    def __init__(self, env: BatchedEnv, space: DesignSpace, seed: int = 0, pid=None) -> None:
        if env.cfg.design_low is not None:
            raise ValueError(
                f"{type(env).__name__} samples designs uniformly at reset (design_low="
                f"{env.cfg.design_low}); pass design_low=None, design_high=None for ORCHID"
            )
        super().__init__(env)
        self.space = space
        self.columns = space.columns(env.design_names)
        self.default_design = env.design[0].clone()  # (D_env,) the columns not optimised
        init = space.tensor("init")
        self._u = init.expand(env.num_envs, -1).clone()
        self.set_design_rows(init.expand(env.num_envs, -1), torch.arange(env.num_envs))
        self.generator = torch.Generator().manual_seed(int(seed))
        self.sampler = None
        self.gain_sampler = None
        self.pid = pid
        if pid is not None:
            n = env.num_envs
            self._gains = torch.tensor(pid.init_gains, dtype=torch.float32).expand(n, 3).clone()
            self._integral = torch.zeros(n, 1, dtype=torch.float32)
            self._integrate(env.get_observations()["policy"], torch.ones(n, dtype=torch.bool))

    def set_design_rows(self, v: torch.Tensor, env_ids: torch.Tensor) -> None:
        """Write bounded designs ``v`` ``(M, D)`` into the envs ``env_ids`` (no reset)."""
        full = self.space.full_design(v, self.default_design, self.env.design_names)
        self.env.set_design(full, env_ids)

    def set_sampler(self, sampler, gain_sampler=None) -> None:
        """Use ``sampler(n, generator) -> (v (n, D), u (n, D))`` (and, with PID,
        ``gain_sampler(n, generator) -> (n, 3)``) at every reset, and start new episodes with
        fresh draws in every env now."""
        self.sampler = sampler
        self.gain_sampler = gain_sampler
        self.reset_sampler = self.draw
        every = torch.arange(self.num_envs)
        self.env.reset(**self.draw(every))
        if self.pid is not None:
            self._integrate(
                self.env.get_observations()["policy"], torch.ones(self.num_envs, dtype=torch.bool)
            )

    def draw(self, env_ids: torch.Tensor) -> dict[str, torch.Tensor]:
        """The :class:`~warp_spacebot.envs.adapters.ResetSampler` of this adapter: the next
        episode's designs of ``env_ids`` ``(M,)`` from :attr:`sampler` (and, with PID, their
        gains from :attr:`gain_sampler`), with the generator of ``seed``.

        Returns:
            ``{"design": (M, D_env)}`` full design rows (the columns not optimised at
            :attr:`default_design`).
        """
        v, u = self.sampler(len(env_ids), self.generator)
        self._u[env_ids] = u.to(self._u)
        full = self.space.full_design(v, self.default_design, self.env.design_names)
        if self.pid is not None and self.gain_sampler is not None:
            self._gains[env_ids] = self.gain_sampler(len(env_ids), self.generator).to(self._gains)
        return {"design": full}

    def _integrate(self, policy_obs: torch.Tensor, restart: torch.Tensor) -> None:
        """``pid_integral += e dt``; restarted (``= e dt``) where ``restart`` (N,) is True."""
        e, _ = self.pid.error(policy_obs)
        inc = (e * getattr(self.env.cfg, self.pid.dt_field)).to(self._integral).unsqueeze(-1)
        self._integral.copy_(torch.where(restart.unsqueeze(-1), inc, self._integral + inc))

    def after_reset(self, groups: dict[str, torch.Tensor], dones: torch.Tensor) -> None:
        """With PID, ``pid_integral += e dt`` (restarted in the envs just reset)."""
        if self.pid is not None:
            self._integrate(groups["policy"], dones)

    def observations(self, groups: dict[str, torch.Tensor]) -> TensorDict:
        """The env's groups plus ``"state"`` and ``"design_sample"`` (and ``"context"`` for an
        env with ``step_context``), batch size ``[N]``."""
        obs = dict(groups)
        obs["state"] = self.env.state
        obs["design_sample"] = self._u.clone()
        if hasattr(self.env, "step_context"):
            obs["context"] = self.env.step_context()
        if self.pid is not None:
            obs["pid_gains"] = self._gains.clone()
            obs["pid_integral"] = self._integral.clone()
        return TensorDict(obs, batch_size=[self.num_envs])
