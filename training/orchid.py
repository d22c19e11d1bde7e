"""ORCHID (thesis ch. 5): co-optimise design and policy with gradients through the simulator.

Pieces, each usable on its own:

* :class:`DesignVecEnv`: the rsl_rl adapter that draws every env's design from the design
  distribution at every reset (one design per env per episode) and adds two observation
  groups that rsl_rl's storage then keeps for the design update: ``"state"`` (the physical
  state, since the storage has no next states) and ``"design_sample"`` (the unbounded sample
  ``u`` behind each env's design).
* :class:`OrchidPPO`: rsl_rl's PPO plus the design update of algorithm 1 (line 14): after every
  rollout, gradient ascent on ``J_v + J_vd`` (eqs. 5.11, 5.12) with its own Adam optimiser,
  then rsl_rl's unchanged actor-critic epochs. Selected through ``class_name``.
* :class:`OrchidConfig`, :func:`orchid_config` (presets ``quick`` and ``thesis``),
  :func:`make_orchid_runner`, :func:`train_orchid` (config, logs, checkpoints, design
  trajectory figure, JSON + Markdown report) and :func:`run` (``spacebot orchid``; the
  options are :mod:`warp_spacebot.training.orchid_cli`'s).

Design loss J_v (eq. 5.11, gradient horizon k of sec. 5.1.4): for every stored transition
``(s_t, a_t)`` of the rollout, re-simulate ``s_{t+1}`` through the env's differentiable
``transition`` with the design ``v = bound(u(mean, log_std))`` and average the critic's value
``V(s_{t+1}, v)`` (the critic reads the ``"design"`` group). With ``k = 1`` that is one
bridged step from the stored state and action (eq. 5.16). With ``k > 1`` the window starts
``k - 1`` steps earlier (never before the episode's first stored step) and the actions inside
it are recomputed by the policy from the re-simulated states, ``a = mu(s) + sigma * eps``,
with ``eps = (a_stored - mu_stored) / sigma_stored`` (the stored Gaussian noise, so the very
same sampled action is reproduced and the path ``da/ds`` of eq. 5.17 is in the gradient).

Direct loss J_vd (eq. 5.12): the mean over the episodes that ended during the rollout of
``log p(u) * A``, with ``A`` the episode return standardised over those episodes (the batch
mean as a baseline, the std as a step-size normaliser; decision, see :class:`OrchidPPO`).

Envs whose observation depends on the design and on per-step flags (the space robot: body
poses from the design's kinematics, the attached payload, the grasp phase) offer
``differentiable_observation(state, design, context)``, ``step_context()`` and
``context_design(design, context)``: the adapter stores the flags as the ``"context"`` group
and the re-simulation steps and observes every stored row with that row's flags (the
hard-gated mission on top of this is :mod:`warp_spacebot.training.orchid_mission`).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from rsl_rl.algorithms import PPO
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict

from warp_spacebot.config_io import to_jsonable
from warp_spacebot.envs.adapters import RslRlVecEnv
from warp_spacebot.envs.base import BatchedEnv
from warp_spacebot.envs.registry import get_task
from warp_spacebot.io import atomic_path, write_json, write_text
from warp_spacebot.training.checkpoint import (
    CheckpointRunner,
    check_run_config,
    resume_runner,
    write_run_config,
)
from warp_spacebot.training.design_space import (
    DesignDistribution,
    DesignSpace,
    design_space_for,
)
from warp_spacebot.training.pid_policy import (
    PIDController,
    evaluate_controller,
    integrate_error,
    pid_spec_for,
)
from warp_spacebot.training.ppo import PPOConfig, to_rsl_rl
from warp_spacebot.validation import check_field

__all__ = [
    "DesignVecEnv",
    "OrchidPPO",
    "OrchidConfig",
    "DesignUpdateConfig",
    "OrchidResult",
    "orchid_config",
    "make_orchid_runner",
    "train_orchid",
    "differentiable_observation",
    "plot_design_trajectory",
    "rsl_rl_cfg",
    "run",
    "PRESETS",
    "EPISODE",
    "CONTROLLERS",
]

#: Gradient horizon meaning "back to the episode's first stored step".
EPISODE = "episode"

#: Controllers: algorithm 1 (PPO MLP) and algorithm 2 (PID gains).
CONTROLLERS = ("ppo", "pid")


# ---------------------------------------------------------------------------------------------
# Differentiable observations
# ---------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------
# The adapter: one design per env per episode
# ---------------------------------------------------------------------------------------------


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

    With a :class:`~warp_spacebot.training.pid_policy.PIDSpec` (the PID controller of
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


# ---------------------------------------------------------------------------------------------
# The algorithm
# ---------------------------------------------------------------------------------------------


def _episode_starts(dones: torch.Tensor) -> torch.Tensor:
    """``(T, N)`` index of the first stored step of the episode each step belongs to.

    Args:
        dones: ``(T, N)`` bool, True where the episode ended *after* that step.
    """
    t_len = dones.shape[0]
    start = torch.zeros_like(dones, dtype=torch.long)
    for t in range(1, t_len):
        start[t] = torch.where(dones[t - 1], torch.full_like(start[t], t), start[t - 1])
    return start


class OrchidPPO(PPO):
    """rsl_rl PPO with ORCHID's design update (algorithm 1), selected through ``class_name``.

    The actor and critic updates are rsl_rl's, untouched. Before them, every
    :meth:`update` takes one Adam step on the design distribution's ``mean`` and ``log_std``
    that ascends ``value_design_coef * J_v + direct_design_coef * J_vd`` with the actor and
    critic frozen (see the module docstring for both objectives). The env must be a
    :class:`DesignVecEnv`; its design space defines the distribution.

    Decisions: J_vd uses the standardised episode return (mean baseline, unit scale) so that
    its size does not depend on the task's reward scale, summed over the finished episodes
    and divided by ``max(episodes, N)`` (few finished episodes, a small step); episodes
    that started under an older distribution are scored under the current one (one
    rollout's lag). J_v includes the transitions that terminated (the critic's value of the
    terminal state is an extrapolation, but it is where the design matters most for
    balancing tasks).

    Args:
        actor, critic, storage: As rsl_rl's PPO.
        design_lr: Adam learning rate of the design parameters (thesis 7e-2), in units of each
            entry's ``scale`` per update.
        horizon: Gradient horizon k of J_v [steps]: an int >= 1 or ``"episode"``.
        value_design_coef: Weight of J_v.
        direct_design_coef: Weight of J_vd.
        critic_design_gradient: Let J_v's gradient flow through the critic's design input
            too (eq. 5.11 with the design-conditioned critic). ``False``: only through the
            re-simulated physics (the critic sees the design detached). With one 0.02 s
            step the physics path is small (ds'/dv ~ 1e-4 on CartPole) and the critic's
            slope in v dominates J_v; ``False`` isolates what the simulator says.
        design_min_std: Floor of the design std [units of ``scale``].
        design_samples: J_v over this many of the rollout's transitions, drawn at random
            without replacement from torch's generator (an unbiased estimate of the
            rollout's mean, at a fraction of the re-simulation's cost); ``None``: all of
            them. Horizon 1 only.
        **kwargs: rsl_rl PPO arguments.
    """

    def __init__(
        self,
        actor,
        critic,
        storage,
        design_lr: float = 7e-2,
        horizon: int | str = 1,
        value_design_coef: float = 1.0,
        direct_design_coef: float = 1.0,
        design_min_std: float = 1e-3,
        critic_design_gradient: bool = True,
        design_samples: int | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(actor, critic, storage, **kwargs)
        if not (horizon == EPISODE or (isinstance(horizon, int) and horizon >= 1)):
            raise ValueError(f"horizon={horizon!r}; allowed: an int >= 1 or {EPISODE!r}")
        _check_design_samples(design_samples, horizon)
        self.design_samples = design_samples
        self.design_lr = design_lr
        self.horizon = horizon
        self.value_design_coef = value_design_coef
        self.direct_design_coef = direct_design_coef
        self.critic_design_gradient = bool(critic_design_gradient)
        self.design_min_std = design_min_std
        self.env: DesignVecEnv | None = None
        self.design_dist: DesignDistribution | None = None
        self.design_optimizer: torch.optim.Optimizer | None = None
        self.design_history: list[dict[str, Any]] = []
        self.design_seconds = 0.0
        """Wall time spent in :meth:`design_step` [s]."""

    @staticmethod
    def construct_algorithm(obs: TensorDict, env, cfg: dict, device: str) -> OrchidPPO:
        """rsl_rl's construction, then :meth:`attach` to the :class:`DesignVecEnv`."""
        if not isinstance(env, DesignVecEnv):
            raise TypeError(f"OrchidPPO needs a DesignVecEnv, got {type(env).__name__}")
        alg = PPO.construct_algorithm(obs, env, cfg, device)
        alg.attach(env)
        return alg

    def attach(self, env: DesignVecEnv) -> None:
        """Create the design distribution and its optimiser from ``env.space`` and let the env
        draw its designs from it (every env starts a new episode)."""
        self.env = env
        self.design_dist = DesignDistribution(env.space, min_std=self.design_min_std)
        self.design_optimizer = torch.optim.Adam(self.design_dist.parameters(), lr=self.design_lr)
        self._ep_return = torch.zeros(env.num_envs, device=self.device)
        self._finished_u: list[torch.Tensor] = []
        self._finished_return: list[torch.Tensor] = []
        env.set_sampler(self.design_dist.sample, getattr(self.actor, "sample_gains", None))

    # ------------------------------------------------------------------ rollout bookkeeping

    def process_env_step(self, obs, rewards, dones, extras) -> None:
        """rsl_rl's bookkeeping plus the episode returns and design samples for J_vd."""
        u = self.transition.observations["design_sample"]
        self._ep_return += rewards
        done = dones.bool()
        if bool(done.any()):
            self._finished_u.append(u[done].clone())
            self._finished_return.append(self._ep_return[done].clone())
            self._ep_return[done] = 0.0
        super().process_env_step(obs, rewards, dones, extras)

    # ------------------------------------------------------------------ objectives

    def design_rows(self, u: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        """``(B, D_env)`` env design rows, differentiable in ``u`` ``(B, D)`` [entry units].

        With ``context`` ``(B, C)`` (the stored ``"context"`` group) the env's
        ``context_design`` sets the columns that follow the per-step flags (the space robot's
        payload columns)."""
        env = self.env
        v = self.design_dist.bound(u)
        rows = env.space.full_design(v, env.default_design, env.env.design_names)
        return rows if context is None else self._with_context(rows, context)

    def _with_context(self, design: torch.Tensor, context: torch.Tensor | None) -> torch.Tensor:
        """``design`` with the env's context columns from ``context`` (if both exist)."""
        apply = getattr(self.env.env, "context_design", None)
        if context is None or apply is None:
            return design
        return apply(design, context)

    @staticmethod
    def _context(stored: TensorDict) -> torch.Tensor | None:
        return stored["context"] if "context" in stored.keys() else None

    def _groups(
        self, state: torch.Tensor, design: torch.Tensor, stored: TensorDict, model: torch.nn.Module
    ) -> TensorDict:
        """The observation groups ``model`` reads, for re-simulated ``state`` ``(B, S)`` with
        ``design`` ``(B, D_env)``, in the model's dtype; groups that depend on neither are
        taken from ``stored`` (as are the env's per-step flags, ``"context"``)."""
        env = self.env.env
        dtype = next(model.parameters()).dtype
        out = {}
        diff = None
        context = self._context(stored)
        for name in model.obs_groups:
            if name in ("policy", "critic", "target") and diff is None:
                diff = env.differentiable_observation(state, design, context)
            key = "critic" if name == "policy" else name
            if diff is not None and key in diff:  # a group of the state (and design)
                full = diff[key].to(dtype)
                out[name] = full * (1.0 - stored["failure_mask"]) if name == "policy" else full
            elif name == "design":
                out[name] = design.to(dtype)
            elif name == "state":
                out[name] = state.to(dtype)
            else:
                out[name] = stored[name].to(dtype)
        return TensorDict(out, batch_size=[state.shape[0]])

    def value_objective(
        self,
        u: torch.Tensor,
        observations: TensorDict,
        actions: torch.Tensor,
        dones: torch.Tensor,
        action_mean: torch.Tensor | None = None,
        action_std: torch.Tensor | None = None,
        horizon: int | str | None = None,
    ) -> torch.Tensor:
        """J_v (eq. 5.11): mean critic value of the re-simulated next states.

        Args:
            u: ``(T, N, D)`` unbounded design samples [entry units]; differentiable (use
                :meth:`DesignDistribution.reparameterise` for gradients on the parameters).
            observations: ``(T, N)`` stored observation groups (needs ``"state"``).
            actions: ``(T, N, A)`` stored rsl_rl actions.
            dones: ``(T, N)`` bool, episode ended after the step.
            action_mean, action_std: ``(T, N, A)`` stored action distribution (needed for
                ``horizon > 1``).
            horizon: k (default the algorithm's).

        Returns:
            Scalar J_v.
        """
        k = self.horizon if horizon is None else horizon
        t_len, n = actions.shape[:2]
        b = t_len * n
        states = observations["state"]
        flat = observations.reshape(b)
        u_rows = u.reshape(b, -1)
        if self.design_samples is not None and self.design_samples < b and k == 1:
            # a random subset of the transitions (the one-step J_v is a mean over them)
            idx = torch.randperm(b)[: self.design_samples]
            b, flat, u_rows = len(idx), flat[idx], u_rows[idx]
            states = states.reshape(t_len * n, -1)[idx]
            actions = actions.reshape(t_len * n, -1)[idx]
        design = self.design_rows(u_rows)
        valid: dict[str, torch.Tensor] = {}
        if design.requires_grad:  # rows whose step blew up send no gradient (below)
            design.register_hook(
                lambda g: torch.where(valid["ok"].unsqueeze(1), g, torch.zeros_like(g))
            )
        # the step's own flags (payload attached, grasp phase): the next state is simulated
        # and observed with them (an attach *during* the step is not part of P)
        design_t = self._with_context(design, self._context(flat))
        env = self.env.env
        if k == 1:
            s_next = env.transition(
                states.reshape(b, -1), self.env.env_actions(actions.reshape(b, -1)), design_t
            )
        else:
            s_next = self._resimulate(
                states, design, observations, actions, dones, action_mean, action_std, k
            )
        critic_design = design_t if self.critic_design_gradient else design_t.detach()
        # a re-simulated step that blew up (a sampled design the env would flag as diverged)
        # adds nothing: its value and gradient would be those of a non-physical state
        ok = torch.isfinite(s_next).all(dim=1)
        speed = getattr(env, "diverged_speed", None)
        if speed is not None:
            ok &= s_next.detach().abs().amax(dim=1).nan_to_num(float("inf")) < speed
        valid["ok"] = ok
        if not bool(ok.all()):
            s_next = torch.where(
                ok.unsqueeze(1), s_next, states.reshape(b, -1).to(s_next.dtype).detach()
            )
        nxt = self._groups(s_next, critic_design, flat, self.critic)
        values = self.critic(nxt).to(torch.float64).squeeze(-1)
        return (values * ok).sum() / ok.sum().clamp(min=1)

    def _resimulate(self, states, design, observations, actions, dones, mean, std, k):
        """``(T N, S)`` next states from k-step windows with policy-recomputed actions."""
        t_len, n = actions.shape[:2]
        b = t_len * n
        pid = hasattr(self.actor, "pid_action")  # algorithm 2: the episode's gains, no noise
        if not pid and (mean is None or std is None):
            raise ValueError("horizon > 1 needs the stored action mean and std")
        eps = None if pid else (actions - mean) / std  # (T, N, A) the stored Gaussian noise
        t_idx = torch.arange(t_len).unsqueeze(-1).expand(t_len, n)
        start = _episode_starts(dones)
        if k != EPISODE:
            start = torch.maximum(start, t_idx - (k - 1))
        steps = int((t_idx - start).max()) + 1
        env_idx = torch.arange(n).expand(t_len, n)
        flat_obs = observations.reshape(b)
        x = states[start, env_idx].reshape(b, -1)
        if pid:  # the window's first step carries its stored error integral; later steps add
            # the error of the re-simulated state (eq. 5.6), as the env did in the rollout
            dt = getattr(self.env.env.cfg, self.actor.spec.dt_field)
            integral = observations["pid_integral"][start, env_idx].reshape(b, 1).to(x.dtype)
        for j in range(steps):
            idx = torch.minimum(start + j, t_idx)  # (T, N) stored step this row takes
            active = (start + j <= t_idx).reshape(b, 1)
            rows = (idx * n + env_idx).reshape(b)
            design_j = self._with_context(design, self._context(flat_obs[rows]))
            if j == 0:
                # the window's first state is stored: its stored action (of step `start`)
                a = actions.reshape(b, -1)[rows]
            else:
                grp = self._groups(x, design_j, flat_obs[rows], self.actor)
                if pid:  # the stored gains of that step, the re-simulated integral
                    integral = integrate_error(
                        self.actor.spec, integral, grp["policy"].to(x.dtype), dt
                    )
                    grp["pid_integral"] = integral.to(grp["policy"].dtype)
                    a = self.actor.pid_action(grp).to(x.dtype)
                else:
                    mu = self.actor(grp)  # deterministic output = the Gaussian mean
                    noise = std.reshape(b, -1)[rows] * eps.reshape(b, -1)[rows]
                    a = mu.to(x.dtype) + noise.to(x.dtype)
            x_new = self.env.env.transition(x, self.env.env_actions(a), design_j)
            x = torch.where(active, x_new, x)
        return x

    def direct_objective(self) -> tuple[torch.Tensor, int]:
        """J_vd (eq. 5.12) over the episodes finished since the last update, and their count.

        ``sum_i log p(u_i) A_i / max(episodes, N)`` with ``A_i`` the standardised return of
        episode ``i``.
        """
        if not self._finished_return:
            return torch.zeros((), dtype=torch.float64), 0
        ret = torch.cat(self._finished_return).clone().to(torch.float64)
        u = torch.cat(self._finished_u).clone()
        self._finished_u, self._finished_return = [], []
        if ret.numel() < 2:
            return torch.zeros((), dtype=torch.float64), int(ret.numel())
        adv = (ret - ret.mean()) / (ret.std() + 1e-8)
        # a sum over episodes per env (not a mean over episodes): a rollout in which only a
        # few episodes ended carries little evidence and moves the design little
        per = max(int(ret.numel()), self.env.num_envs)
        return (self.design_dist.log_prob(u) * adv).sum() / per, int(ret.numel())

    # ------------------------------------------------------------------ update

    def design_step(self) -> dict[str, float]:
        """One gradient-ascent step on ``J_v + J_vd`` (algorithm 1, lines 12-14).

        Returns the log entries (objectives, design mean and std per entry); the wall time is
        added to :attr:`design_seconds`.
        """
        t0 = time.perf_counter()
        st = self.storage
        obs = st.observations.clone()  # rollout tensors: clone before autograd
        actions = st.actions.clone()
        dones = st.dones.clone().bool().squeeze(-1)
        mean, std = (p.clone() for p in st.distribution_params[:2])
        dist = self.design_dist
        u = dist.reparameterise(obs["design_sample"])
        if self.value_design_coef > 0:
            j_v = self.value_objective(u, obs, actions, dones, mean, std)
        else:  # weight 0 (e.g. a fixed-design baseline): skip the re-simulation
            j_v = torch.zeros((), dtype=torch.float64)
        j_vd, episodes = self.direct_objective()  # also forgets the finished episodes
        params = list(dist.parameters())
        grads = []  # d(coef J)/d(mean, log_std) of each objective, kept apart for the logs
        for coef, obj in ((self.value_design_coef, j_v), (self.direct_design_coef, j_vd)):
            if coef > 0 and obj.requires_grad:
                grads.append(torch.autograd.grad(coef * obj, params, allow_unused=True))
            else:
                grads.append((None,) * len(params))
        self.design_optimizer.zero_grad()
        for i, p in enumerate(params):  # gradient *ascent*: the optimiser minimises -J
            parts = [g[i] for g in grads if g[i] is not None]
            p.grad = -sum(parts) if parts else torch.zeros_like(p)
        grad_v = grads[0][0] if grads[0][0] is not None else torch.zeros_like(dist.mean)
        grad_vd = grads[1][0] if grads[1][0] is not None else torch.zeros_like(dist.mean)
        self.design_optimizer.step()
        j_v, j_vd = j_v.detach(), j_vd.detach()
        with torch.no_grad():
            design, design_std = dist.design(), dist.design_std()
        self.design_history.append(
            {
                "mean": design.tolist(),
                "std": design_std.tolist(),
                "J_v": float(j_v),
                "J_vd": float(j_vd),
                "episodes": episodes,
                "grad_J_v": grad_v.tolist(),
                "grad_J_vd": grad_vd.tolist(),
            }
        )
        out = {"design_J_v": float(j_v), "design_J_vd": float(j_vd)}
        for name, m, s in zip(dist.space.names, design.tolist(), design_std.tolist()):
            out[f"design_{name}"] = m
            out[f"design_{name}_std"] = s
        self.design_seconds += time.perf_counter() - t0
        return out

    def update(self) -> dict[str, float]:
        """The design step, then rsl_rl's PPO epochs (algorithm 1, lines 12-21)."""
        info = self.design_step()
        losses = super().update()
        losses.update(info)
        return losses

    # ------------------------------------------------------------------ checkpoints

    def save(self) -> dict:
        """rsl_rl's dict plus the design distribution, its optimiser and its trajectory."""
        d = super().save()
        d["design_state_dict"] = self.design_dist.state_dict()
        d["design_optimizer_state_dict"] = self.design_optimizer.state_dict()
        d["design_history"] = list(self.design_history)
        return d

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        """rsl_rl's load plus the design state (``load_cfg["design"]``, default True); every
        env then starts a new episode with a design from the loaded distribution."""
        result = super().load(loaded_dict, load_cfg, strict)
        wanted = load_cfg is None or load_cfg.get("design", True)
        if wanted and "design_state_dict" in loaded_dict:
            self.design_dist.load_state_dict(loaded_dict["design_state_dict"], strict=strict)
            self.design_optimizer.load_state_dict(loaded_dict["design_optimizer_state_dict"])
            self.design_history = list(loaded_dict.get("design_history", []))
            self.env.set_sampler(self.design_dist.sample, getattr(self.actor, "sample_gains", None))
        return result


# ---------------------------------------------------------------------------------------------
# Config, presets, runner
# ---------------------------------------------------------------------------------------------


def _check_design_samples(v: Any, horizon: int | str, owner: str = "OrchidPPO") -> None:
    if v is None:
        return
    if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
        raise ValueError(f"{owner}.design_samples={v!r} is not allowed: None or an int >= 1")
    if horizon != 1:
        raise ValueError(
            f"{owner}.design_samples={v!r} with horizon={horizon!r} is not allowed: "
            "subsampling is for horizon 1 (a k-step window needs its whole episode)"
        )


@dataclass(frozen=True, kw_only=True)
class DesignUpdateConfig:
    """The design update's options (:class:`OrchidPPO`'s keyword arguments), shared by
    :class:`OrchidConfig` and the hard-gated mission's config."""

    design_lr: float = 7e-2
    """Adam learning rate of the design distribution (thesis L_v = 7e-2) [scale units/update]."""

    horizon: int | str = 1
    """Gradient horizon k [steps] of J_v: 1, 3, 5, 10, ... or ``"episode"`` (sec. 5.2.3)."""

    value_design_coef: float = 1.0
    """Weight of J_v (eq. 5.11) in the design objective."""

    direct_design_coef: float = 1.0
    """Weight of J_vd (eq. 5.12) in the design objective."""

    design_min_std: float = 1e-3
    """Floor of the design std [units of each entry's scale]."""

    critic_design_gradient: bool = True
    """J_v's gradient also flows through the critic's design input (see :class:`OrchidPPO`);
    ``False``: through the re-simulated physics only."""

    design_samples: int | None = None
    """J_v over this many random transitions of each rollout (horizon 1); ``None``: all
    (see :class:`OrchidPPO`)."""

    def __post_init__(self) -> None:
        _check_design_samples(self.design_samples, self.horizon, type(self).__name__)
        check_field(
            self, "horizon",
            self.horizon == EPISODE or (isinstance(self.horizon, int) and self.horizon >= 1),
            f"an int >= 1 or {EPISODE!r}",
        )  # fmt: skip
        check_field(
            self,
            "critic_design_gradient",
            isinstance(self.critic_design_gradient, bool),
            "True or False",
        )
        for name in ("design_lr", "design_min_std"):
            v = getattr(self, name)
            check_field(
                self,
                name,
                isinstance(v, (int, float)) and math.isfinite(v) and v > 0,
                "a finite number > 0",
            )
        for name in ("value_design_coef", "direct_design_coef"):
            v = getattr(self, name)
            check_field(
                self,
                name,
                isinstance(v, (int, float)) and math.isfinite(v) and v >= 0,
                "a finite number >= 0",
            )

    def design_kwargs(self) -> dict[str, Any]:
        """The :class:`OrchidPPO` keyword arguments of these fields."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(DesignUpdateConfig)}


@dataclass(frozen=True, kw_only=True)
class OrchidConfig(DesignUpdateConfig):
    """One ORCHID run; variants by ``dataclasses.replace``.

    The PPO part (``ppo``) is the package's :class:`~warp_spacebot.training.ppo.PPOConfig`;
    its ``algorithm_class``/``algorithm_kwargs`` are set from the design-update fields by
    :func:`rsl_rl_cfg`.
    """

    task: str = "CartPole-Thesis-v0"
    """Registered task name."""

    controller: str = "ppo"
    """``"ppo"``: rsl_rl's MLP actor (algorithm 1); ``"pid"``: a Gaussian over PID gains
    sampled per episode (algorithm 2,
    :class:`~warp_spacebot.training.pid_policy.PIDController`)."""

    ppo: PPOConfig = dataclasses.field(default_factory=PPOConfig)
    """Actor-critic training (its ``critic_obs_groups`` should include ``"design"``)."""

    design_space: DesignSpace | None = None
    """Optimised entries, bounds, initial values; ``None``: :func:`design_space_for` the task."""

    env_overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    """Extra env config fields (``num_envs``, ``seed``, ``device`` come from ``ppo``)."""

    def __post_init__(self) -> None:
        check_field(self, "ppo", isinstance(self.ppo, PPOConfig), "a PPOConfig")
        check_field(self, "controller", self.controller in CONTROLLERS, f"one of {CONTROLLERS}")
        super().__post_init__()

    def resolved_design_space(self) -> DesignSpace:
        """``design_space`` or the task's default."""
        return design_space_for(self.task) if self.design_space is None else self.design_space


def rsl_rl_cfg(cfg: OrchidConfig) -> dict[str, Any]:
    """The rsl_rl train cfg: :func:`~warp_spacebot.training.ppo.to_rsl_rl` with OrchidPPO
    (and, for ``controller="pid"``, the PID actor on its observation groups)."""
    base = cfg.ppo
    if cfg.controller == "pid":
        base = dataclasses.replace(
            base,
            actor_class=PIDController,
            actor_obs_groups=("policy", "pid_gains", "pid_integral"),
        )
    ppo = dataclasses.replace(
        base,
        algorithm_class=OrchidPPO,
        algorithm_kwargs={**dict(cfg.ppo.algorithm_kwargs), **cfg.design_kwargs()},
    )
    out = to_rsl_rl(ppo)
    if cfg.controller == "pid":
        out["actor"]["pid_task"] = pid_spec_for(get_task(cfg.task).env_class)[0]
    return out


#: Preset name -> task -> PPOConfig overrides. ``thesis``: sec. 5.1.6 (o = 4000 updates of
#: p = 2500 steps, q = 4 epochs, 3 x 64 tanh layers, L_a = L_c = 7e-4). ``quick``: minutes
#: on 2 cores, for tests and first looks.
PRESETS: dict[str, dict[str, Any]] = {
    "thesis": {
        "num_envs": 25,
        "num_steps_per_env": 100,
        "max_iterations": 4000,
        "num_learning_epochs": 4,
        "learning_rate": 7e-4,
        "schedule": "fixed",
        "actor_hidden_dims": (64, 64, 64),
        "critic_hidden_dims": (64, 64, 64),
        "activation": "tanh",
        "save_interval": 100,
    },
    "quick": {"num_envs": 32, "num_steps_per_env": 64, "max_iterations": 40, "save_interval": 10},
}


def orchid_config(
    task: str = "CartPole-Thesis-v0", preset: str = "quick", **overrides: Any
) -> OrchidConfig:
    """An :class:`OrchidConfig` for ``task`` from the task's PPO config and a preset.

    Args:
        task: Registered task name.
        preset: ``"quick"`` or ``"thesis"`` (see :data:`PRESETS`).
        **overrides: :class:`OrchidConfig` fields (``ppo`` replaces the whole PPO config).
    """
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r}; allowed: {sorted(PRESETS)}")
    base = get_task(task).make_train_cfg()
    ppo = dataclasses.replace(base, critic_obs_groups=("critic", "design"), **PRESETS[preset])
    return OrchidConfig(task=task, ppo=overrides.pop("ppo", ppo), **overrides)


def run_config(cfg: OrchidConfig) -> dict[str, Any]:
    """The run's resolved config as written to ``config.json`` (and compared on resume):
    ``{"task", "orchid", "design_space", "env"}``."""
    spec = get_task(cfg.task)
    p = cfg.ppo
    own = {
        "num_envs": p.num_envs,
        "seed": p.seed,
        "device": p.device,
        "design_low": None,
        "design_high": None,
    }
    env_cfg = spec.make_env_cfg(**{**own, **dict(cfg.env_overrides)})
    return {
        "task": cfg.task,
        "orchid": to_jsonable(cfg),
        "design_space": to_jsonable(cfg.resolved_design_space()),
        "env": to_jsonable(env_cfg),
    }


def make_orchid_runner(cfg: OrchidConfig, *, log_dir: str | None = None) -> OnPolicyRunner:
    """A runner (:class:`~warp_spacebot.training.checkpoint.CheckpointRunner`: atomic,
    weights-only checkpoints) with :class:`OrchidPPO` on a :class:`DesignVecEnv` of
    ``cfg.task``.

    Writes the resolved config (:func:`run_config`) to ``log_dir/config.json`` when
    ``log_dir`` is given.
    """
    spec = get_task(cfg.task)
    p = cfg.ppo
    own = {
        "num_envs": p.num_envs,
        "seed": p.seed,
        "device": p.device,
        "design_low": None,
        "design_high": None,
    }
    env_cfg = spec.make_env_cfg(**{**own, **dict(cfg.env_overrides)})
    space = cfg.resolved_design_space()
    torch.manual_seed(p.seed)
    pid = pid_spec_for(spec.env_class)[1] if cfg.controller == "pid" else None
    env = DesignVecEnv(spec.env_class(env_cfg), space, seed=p.seed, pid=pid)
    train_cfg = rsl_rl_cfg(cfg)
    if log_dir is not None:
        os.makedirs(log_dir, exist_ok=True)
        write_run_config(log_dir, run_config(cfg))
    return CheckpointRunner(env, train_cfg, log_dir=log_dir, device=p.device)


# ---------------------------------------------------------------------------------------------
# Training entrypoint, figure, report
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OrchidResult:
    """What :func:`train_orchid` returns.

    Attributes:
        runner: The trained runner (``runner.alg`` is the :class:`OrchidPPO`).
        design: Final design ``{name: value}`` (the distribution mean, bounded).
        design_std: Final design std ``{name: value}`` [entry units].
        history: Per-iteration ``{"mean", "std", "J_v", "J_vd", "episodes"}``.
        metrics: :func:`~warp_spacebot.training.ppo.evaluate` with the final design.
        seconds: Training time of all ``iterations`` [s] (collection + update of each
            iteration, as rsl_rl times them; a resumed run counts the iterations of the
            interrupted call that its checkpoint holds, not the ones it redoes).
        env_steps: Environment steps of all ``iterations`` (the same span as ``seconds``).
        resumed_iterations: Iterations loaded from a checkpoint (0 for a fresh run).
    """

    runner: OnPolicyRunner
    design: dict[str, float]
    design_std: dict[str, float]
    history: list[dict[str, Any]]
    metrics: dict[str, float]
    seconds: float
    env_steps: int
    resumed_iterations: int = 0


def plot_design_trajectory(
    history: Sequence[Mapping[str, Any]],
    names: Sequence[str],
    path: str | os.PathLike,
    title: str = "",
) -> None:
    """Figure of the design mean +- std per iteration, one panel per entry (PNG, atomic)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mean = np.array([h["mean"] for h in history]).reshape(len(history), len(names))
    std = np.array([h["std"] for h in history]).reshape(len(history), len(names))
    it = np.arange(len(history))
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3), squeeze=False)
    for j, (ax, name) in enumerate(zip(axes[0], names)):
        ax.plot(it, mean[:, j], color="C0")
        ax.fill_between(it, mean[:, j] - std[:, j], mean[:, j] + std[:, j], alpha=0.3, color="C0")
        ax.set_xlabel("iteration")
        ax.set_ylabel(name)
    fig.suptitle(title or "ORCHID design trajectory (mean +- std)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def _markdown(report: Mapping[str, Any]) -> str:
    rows = "\n".join(
        f"| {n} | {report['initial_design'][n]:.4g} | {report['design'][n]:.4g} | "
        f"{report['design_std'][n]:.4g} |"
        for n in report["design"]
    )
    m = report["metrics"]
    return (
        f"# ORCHID on {report['task']}\n\n"
        f"Preset `{report['preset']}`, horizon k = {report['horizon']}, seed {report['seed']}: "
        f"{report['iterations']} iterations, {report['env_steps']} env steps, "
        f"{report['seconds']:.1f} s ({report['env_steps_per_s']:.0f} env steps/s).\n\n"
        f"| entry | initial | final mean | final std |\n|---|---|---|---|\n{rows}\n\n"
        f"Evaluation with the final design: mean return {m['mean_return']:.2f}, mean length "
        f"{m['mean_length']:.1f}.\n"
    )


def train_orchid(
    cfg: OrchidConfig,
    *,
    iterations: int | None = None,
    out_dir: str | None = None,
    preset: str = "",
    eval_envs: int = 16,
    resume: bool = True,
) -> OrchidResult:
    """Train ORCHID and evaluate the deterministic policy on the final design.

    With ``out_dir``: ``config.json`` (resolved), rsl_rl tensorboard logs and checkpoints
    ``model_<it>.pt`` (design distribution and optimiser included), ``design_trajectory.png``,
    ``report.json`` and ``report.md``. With ``resume`` and an ``out_dir`` that holds
    checkpoints of the same config, training continues from the newest intact one (a truncated
    or corrupt newer file is skipped with a warning; actor, critic, their optimiser, the design
    distribution, its optimiser and trajectory, the training clock) up to ``iterations`` in
    all; the envs start new episodes. ``seconds`` and ``env_steps`` both span all
    ``iterations`` (the report's ``env_steps_per_s`` is their ratio; ``seconds_this_call``
    is this call's share).

    Args:
        cfg: The run's config.
        iterations: Learning iterations (default ``cfg.ppo.max_iterations``).
        out_dir: Output folder, or ``None`` for nothing on disk.
        preset: Preset name, recorded in the report.
        eval_envs: Episodes of the final evaluation.
        resume: Continue from the checkpoints in ``out_dir`` (see above).

    Raises:
        ConfigMismatchError: ``resume`` and ``out_dir`` holds the checkpoints of another
            config (a ``ValueError``).
        ValueError: ``iterations`` < 1.
    """
    iterations = cfg.ppo.max_iterations if iterations is None else iterations
    if not (isinstance(iterations, int) and not isinstance(iterations, bool) and iterations >= 1):
        raise ValueError(f"iterations={iterations!r} is invalid; allowed: an int >= 1")
    resumable = resume and out_dir is not None and check_run_config(out_dir, run_config(cfg))
    runner = make_orchid_runner(cfg, log_dir=out_dir)
    alg: OrchidPPO = runner.alg
    names = alg.design_dist.space.names
    initial = dict(zip(names, alg.design_dist.design().tolist()))
    done = resume_runner(runner, out_dir) if resumable else 0
    t0 = time.perf_counter()
    if iterations > done:
        runner.learn(num_learning_iterations=iterations - done)
    this_call = time.perf_counter() - t0
    seconds = runner.train_seconds
    with torch.no_grad():
        design = alg.design_dist.design()
        design_std = alg.design_dist.design_std()
    spec = get_task(cfg.task)
    eval_env = spec.make_env(
        num_envs=eval_envs,
        seed=cfg.ppo.seed + 1,
        device=cfg.ppo.device,
        design_low=None,
        design_high=None,
        **dict(cfg.env_overrides),
    )
    full = alg.env.space.full_design(
        design.unsqueeze(0), alg.env.default_design, eval_env.design_names
    )[0]
    eval_env.set_design(full)
    metrics = evaluate_controller(runner.get_inference_policy(), eval_env)  # PID: with I
    steps = iterations * cfg.ppo.num_envs * cfg.ppo.num_steps_per_env
    result = OrchidResult(
        runner,
        dict(zip(names, design.tolist())),
        dict(zip(names, design_std.tolist())),
        list(alg.design_history),
        metrics,
        seconds,
        steps,
        done,
    )
    if out_dir is not None:
        plot_design_trajectory(
            result.history,
            names,
            os.path.join(out_dir, "design_trajectory.png"),
            title=f"ORCHID {cfg.task}, k = {cfg.horizon}",
        )
        report = {
            "task": cfg.task,
            "controller": cfg.controller,
            "preset": preset,
            "horizon": cfg.horizon,
            "seed": cfg.ppo.seed,
            "iterations": iterations,
            "env_steps": steps,
            "seconds": seconds,
            "env_steps_per_s": steps / max(seconds, 1e-9),
            "resumed_iterations": done,
            "seconds_this_call": this_call,
            "initial_design": initial,
            "design": result.design,
            "design_std": result.design_std,
            "metrics": metrics,
            "history": result.history,
        }
        write_json(os.path.join(out_dir, "report.json"), report)
        write_text(os.path.join(out_dir, "report.md"), _markdown(report))
    return result


def run_tag(
    task: str, controller: str, horizon: int | str, seed: int, physics_only: bool = False
) -> str:
    """The default run-folder name of ``spacebot orchid`` (under ``runs/orchid/``)."""
    tag = "_physics" if physics_only else ""
    return f"{task.replace('/', '-')}_{controller}_k{horizon}{tag}_s{seed}"


def run(args: argparse.Namespace) -> int:
    """Run ``spacebot orchid`` from parsed arguments (``args.out``: the run folder)."""
    from warp_spacebot.cli import check_out_folder, user_errors

    physics = getattr(args, "physics_gradient_only", False)
    with user_errors():  # every argument is checked before the training starts
        cfg = orchid_config(
            args.task,
            args.preset,
            horizon=args.horizon,
            controller=args.controller,
            critic_design_gradient=not physics,
        )
        ppo_over = {"seed": args.seed}
        if getattr(args, "save_interval", None) is not None:
            ppo_over["save_interval"] = args.save_interval
        cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **ppo_over))
        if args.controller == "pid":
            pid_spec_for(get_task(args.task).env_class)
    out = args.out or os.path.join(
        "runs", "orchid", run_tag(args.task, args.controller, args.horizon, args.seed, physics)
    )
    check_out_folder(out)
    res = train_orchid(cfg, iterations=args.iterations, out_dir=out, preset=args.preset)
    design = ", ".join(f"{k} {v:.3f} (std {res.design_std[k]:.3f})" for k, v in res.design.items())
    print(
        f"ORCHID {args.task} k={args.horizon}: {res.env_steps} env steps in "
        f"{res.seconds:.1f} s; final design {design}; eval mean return "
        f"{res.metrics['mean_return']:.1f}; report in {out}"
    )
    return 0
