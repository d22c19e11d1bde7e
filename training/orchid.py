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
``V(s_{t+1})``. By default the critic reads the state only (sec. 5.1.2: "the input dimension
of the critic is the same as the actor"), so J_v's design gradient is the simulator's: the
dynamics ``ds'/dv`` and, for envs whose observation depends on the design (the space robot's
forward kinematics), the observation's ``do/dv``. The critic that also reads the
``"design"`` group (``orchid_config(..., critic_design_input=True)``, ``spacebot orchid
--critic-design-input``) is an option, not the thesis's ORCHID; it adds a third path, the
critic's slope in its design input. Every design step logs the three paths and J_vd's
gradient apart (:data:`VALUE_PATHS`, ``history[i]["grad_<path>"]``). With ``k = 1`` that is one
bridged step from the stored state and action (eq. 5.16). With ``k > 1`` the window starts
``k - 1`` steps earlier (never before the episode's first stored step) and the actions inside
it are recomputed by the policy from the re-simulated states, ``a = mu(s) + sigma * eps``,
with ``eps = (a_stored - mu_stored) / sigma_stored`` (the stored Gaussian noise, so the very
same sampled action is reproduced and the path ``da/ds`` of eq. 5.17 is in the gradient).

Direct loss J_vd (eq. 5.12): over the episodes that ended during the rollout, ``log p(u) * A``
with ``A`` the episode return standardised over those episodes (the batch mean as a baseline,
the std as a step-size normaliser). An episode that started before the last design step was
drawn from an older distribution ``q``; by default (``direct_samples="clip"``) it enters
through PPO's clipped ratio ``r = p(u) / q(u)`` (:data:`DIRECT_SAMPLES`, :class:`OrchidPPO`).

Design step (algorithm 1, line 14): by default plain gradient ascent ``v <- v + L_v grad``
(``design_optimizer="sgd"``), each parameter tensor's step capped at ``design_max_step``
(:func:`design_step_update`): the design moves as far as its gradient says, and an entry
whose gradient is zero does not move. ``"adam"`` is the earlier rule (a step of about
``L_v`` per update whatever the gradient's size).

Envs whose observation depends on the design and on per-step flags (the space robot: body
poses from the design's kinematics, the attached payload, the grasp phase) offer
``differentiable_observation(state, design, context)``, ``step_context()`` and
``context_design(design, context)``: the adapter stores the flags as the ``"context"`` group
and the re-simulation steps and observes every stored row with that row's flags (the
space robot's context also holds where the latch holds the payload, so the env's
``transition(state, action, design, context=...)`` steps it with that step's pose; the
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
    "DIRECT_SAMPLES",
    "DESIGN_OPTIMIZERS",
    "VALUE_PATHS",
    "LEGACY_DESIGN_UPDATE",
    "design_update_as_stored",
    "make_design_optimizer",
    "design_step_update",
]

#: Gradient horizon meaning "back to the episode's first stored step".
EPISODE = "episode"

#: Controllers: algorithm 1 (PPO MLP) and algorithm 2 (PID gains).
CONTROLLERS = ("ppo", "pid")

#: J_vd's use of the finished episodes whose design was drawn from an earlier distribution
#: ``q`` (one started before the last design step): ``"clip"`` PPO's clipped surrogate of the
#: ratio ``r = p(u) / q(u)`` (eq. 5.8's clip applied to eq. 5.12, with the dual clip of Ye et
#: al. 2020 for negative advantages); ``"current"`` only the episodes drawn from the current
#: distribution; ``"unweighted"`` every episode scored under the current one (the rule before
#: issue 28: a sample of a distribution that has since narrowed sits many std out).
DIRECT_SAMPLES = ("clip", "current", "unweighted")

#: Design step rules: ``"sgd"`` algorithm 1's ``v <- v + L_v grad`` (capped, see
#: :func:`design_step_update`); ``"adam"`` Adam at rate ``L_v`` (the rule before issue 28).
DESIGN_OPTIMIZERS = ("sgd", "adam")

#: The paths of J_v's design gradient, logged apart: the re-simulated transition P
#: (``"dynamics"``), the observation's dependence on the design (``"observation"``: the space
#: robot's forward kinematics, and inside a k-step window the actor's observation and any
#: design group it reads), and the critic's design input (``"critic_design"``, only with the
#: design-input critic).
VALUE_PATHS = ("dynamics", "observation", "critic_design")

#: Dual clip of J_vd's ratio for negative advantages (``max(surrogate, c A)``, c = 3).
DUAL_CLIP = 3.0

#: What the design-update fields added by issue 28 meant before they existed: a stored
#: config (``config.json``) without them ran with these (:func:`design_update_as_stored`).
LEGACY_DESIGN_UPDATE: dict[str, Any] = {
    "design_optimizer": "adam",
    "design_max_step": None,
    "direct_samples": "unweighted",
    "direct_clip": 0.2,
}


def design_update_as_stored(stored: Mapping[str, Any]) -> dict[str, Any]:
    """The design-update fields (:class:`DesignUpdateConfig`) of a stored run's config section
    (``config.json``'s ``"orchid"`` or ``"mission_orchid"``): its own values, and for a field
    it does not have (it was written before the field existed) the value it ran with
    (:data:`LEGACY_DESIGN_UPDATE`), never today's default."""
    out = {}
    for f in dataclasses.fields(DesignUpdateConfig):
        if f.name in stored:
            out[f.name] = stored[f.name]
        elif f.name in LEGACY_DESIGN_UPDATE:
            out[f.name] = LEGACY_DESIGN_UPDATE[f.name]
        else:
            raise ValueError(f"stored design-update config has no {f.name!r}: {sorted(stored)}")
    return out


def make_design_optimizer(params, rule: str, lr: float) -> torch.optim.Optimizer:
    """The design distribution's optimiser of ``rule`` (:data:`DESIGN_OPTIMIZERS`)."""
    if rule == "sgd":
        return torch.optim.SGD(params, lr=lr)
    if rule == "adam":
        return torch.optim.Adam(params, lr=lr)
    raise ValueError(f"design_optimizer={rule!r}; allowed: {DESIGN_OPTIMIZERS}")


def design_step_update(
    optimizer: torch.optim.Optimizer,
    params: Sequence[torch.Tensor],
    ascent: Sequence[torch.Tensor | None],
    max_step: float | None,
) -> None:
    """One gradient-*ascent* step of ``optimizer`` along ``ascent`` (``dJ/dparam`` per
    parameter; ``None``: zero).

    With SGD the step of each parameter tensor is ``lr * g``, scaled down (direction kept)
    where its norm exceeds ``max_step`` [units of ``scale``, or of ``log_std``]; ``None``: no
    cap. Entries with a zero gradient do not move. Adam's own step is about ``lr`` per entry
    whatever the gradient's size; the cap does not apply to it.
    """
    optimizer.zero_grad()
    sgd = isinstance(optimizer, torch.optim.SGD)
    lr = float(optimizer.param_groups[0]["lr"])
    for p, g in zip(params, ascent):  # the optimiser minimises -J
        g = torch.zeros_like(p) if g is None else g.detach().clone()
        if sgd and max_step is not None:
            norm = float(g.norm()) * lr
            if norm > max_step:
                g = g * (max_step / norm)
        p.grad = -g
    optimizer.step()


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


def gradient_norms(info: Mapping[str, Any]) -> dict[str, float]:
    """``{"design_grad_<part>": norm}`` of the parts' design-mean gradients in a
    :meth:`OrchidPPO.design_gradients` info (the :data:`VALUE_PATHS` and ``J_vd``)."""
    return {
        f"design_grad_{name}": float(np.linalg.norm(info[f"grad_{name}"]))
        for name in (*VALUE_PATHS, "J_vd")
    }


class OrchidPPO(PPO):
    """rsl_rl PPO with ORCHID's design update (algorithm 1), selected through ``class_name``.

    The actor and critic updates are rsl_rl's, untouched. Before them, every
    :meth:`update` takes one step (``design_optimizer``) on the design distribution's
    ``mean`` and ``log_std`` that ascends ``value_design_coef * J_v + direct_design_coef *
    J_vd`` with the actor and critic frozen (see the module docstring for both objectives).
    The env must be a :class:`DesignVecEnv`; its design space defines the distribution.

    Decisions: J_vd uses the standardised episode return (mean baseline, unit scale) so that
    its size does not depend on the task's reward scale, summed over the finished episodes
    and divided by ``max(episodes, N)`` (few finished episodes, a small step). Episodes that
    started under an older distribution ``q`` (an episode outlives a rollout, so most do once
    the policy works) are importance-weighted with PPO's clipped ratio ``r = p(u) / q(u)``
    (``direct_samples="clip"``): on the current distribution ``r = 1`` and the gradient is
    eq. 5.12's ``A grad log p``; a stale sample the current distribution no longer covers has
    ``r ~ 0`` and adds nothing, and ``r`` outside ``[1 - eps, 1 + eps]`` in the advantage's
    direction adds nothing either (the dual clip bounds ``r > 1`` with ``A < 0`` at ``3 A``).
    This is preferred to ``"current"`` (only the episodes drawn since the last step): those
    are the episodes shorter than a rollout, a sample biased to failures. J_v includes the
    transitions that terminated (the critic's value of the terminal state is an
    extrapolation, but it is where the design matters most for balancing tasks).

    Args:
        actor, critic, storage: As rsl_rl's PPO.
        design_lr: Learning rate L_v of the design parameters (thesis 7e-2): with ``"sgd"``
            the step is ``design_lr * dJ/dparam`` (parameters in units of each entry's
            ``scale``), with ``"adam"`` about ``design_lr`` scale units per update.
        horizon: Gradient horizon k of J_v [steps]: an int >= 1 or ``"episode"``.
        value_design_coef: Weight of J_v.
        direct_design_coef: Weight of J_vd.
        critic_design_gradient: ``False``: J_v's gradient through the re-simulated dynamics
            only (the observation's kinematics and the critic's design input see the design
            detached, ``--physics-gradient-only``). With one 0.02 s step the dynamics path
            is small (ds'/dv ~ 1e-4 on CartPole).
        design_min_std: Floor of the design std [units of ``scale``].
        design_samples: J_v over this many of the rollout's transitions, drawn at random
            without replacement from torch's generator (an unbiased estimate of the
            rollout's mean, at a fraction of the re-simulation's cost); ``None``: all of
            them. Horizon 1 only.
        design_optimizer: The design step rule, :data:`DESIGN_OPTIMIZERS`.
        design_max_step: Cap of an SGD step's norm per parameter tensor [scale units];
            ``None``: none.
        direct_samples: J_vd's use of episodes drawn from an older distribution,
            :data:`DIRECT_SAMPLES`.
        direct_clip: PPO's clip ``eps`` of J_vd's ratio (``"clip"``).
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
        design_optimizer: str = "sgd",
        design_max_step: float | None = 7e-2,
        direct_samples: str = "clip",
        direct_clip: float = 0.2,
        **kwargs: Any,
    ) -> None:
        super().__init__(actor, critic, storage, **kwargs)
        if not (horizon == EPISODE or (isinstance(horizon, int) and horizon >= 1)):
            raise ValueError(f"horizon={horizon!r}; allowed: an int >= 1 or {EPISODE!r}")
        _check_design_samples(design_samples, horizon)
        if design_optimizer not in DESIGN_OPTIMIZERS:
            raise ValueError(f"design_optimizer={design_optimizer!r}; allowed: {DESIGN_OPTIMIZERS}")
        if direct_samples not in DIRECT_SAMPLES:
            raise ValueError(f"direct_samples={direct_samples!r}; allowed: {DIRECT_SAMPLES}")
        self.design_optimizer_rule = design_optimizer
        self.design_max_step = design_max_step
        self.direct_samples = direct_samples
        self.direct_clip = float(direct_clip)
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
        self.design_optimizer = make_design_optimizer(
            self.design_dist.parameters(), self.design_optimizer_rule, self.design_lr
        )
        self._ep_return = torch.zeros(env.num_envs, device=self.device)
        self._finished_u: list[torch.Tensor] = []
        self._finished_return: list[torch.Tensor] = []
        self._finished_logq: list[torch.Tensor] = []
        env.set_sampler(self.design_dist.sample, getattr(self.actor, "sample_gains", None))
        # every env's current episode: its design sample and log q(u) at its draw
        self._ep_u = env._u.clone()
        with torch.no_grad():
            self._ep_logq = self.design_dist.log_prob(self._ep_u)

    # ------------------------------------------------------------------ rollout bookkeeping

    def _register_draws(self, u: torch.Tensor) -> None:
        """Rows whose episode's design sample ``u`` ``(N, D)`` is not the registered one were
        redrawn outside a step (``set_sampler``: a shared or loaded distribution): a new
        episode, drawn from the current distribution, with no return yet."""
        new = (u != self._ep_u.to(u)).any(-1)
        if bool(new.any()):
            self._ep_u[new] = u[new].to(self._ep_u)
            self._ep_logq[new] = self.design_dist.log_prob(u[new]).to(self._ep_logq)
            self._ep_return[new.to(self._ep_return.device)] = 0.0

    def process_env_step(self, obs, rewards, dones, extras) -> None:
        """rsl_rl's bookkeeping plus the episode returns and design samples for J_vd (with
        ``log q(u)``, the log density of each episode's design under the distribution it was
        drawn from)."""
        u = self.transition.observations["design_sample"]
        self._register_draws(u)
        self._ep_return += rewards
        done = dones.bool()
        if bool(done.any()):
            self._finished_u.append(u[done].clone())
            self._finished_return.append(self._ep_return[done].clone())
            self._finished_logq.append(self._ep_logq[done].clone())
            self._ep_return[done] = 0.0
            # the next episodes' designs, drawn at the resets inside this step
            new_u = obs["design_sample"][done]
            self._ep_u[done] = new_u.to(self._ep_u)
            self._ep_logq[done] = self.design_dist.log_prob(new_u).to(self._ep_logq)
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

    def _transition(
        self,
        state: torch.Tensor,
        action: torch.Tensor,
        design: torch.Tensor,
        context: torch.Tensor | None,
    ) -> torch.Tensor:
        """The env's differentiable step; with the stored ``context`` of those rows where
        there is one (the space robot: the payload's latched pose of each stored step)."""
        env = self.env.env
        if context is None:
            return env.transition(state, action, design)
        return env.transition(state, action, design, context=context)

    def _groups(
        self,
        state: torch.Tensor,
        design: torch.Tensor,
        stored: TensorDict,
        model: torch.nn.Module,
        input_design: torch.Tensor | None = None,
    ) -> TensorDict:
        """The observation groups ``model`` reads, for re-simulated ``state`` ``(B, S)`` with
        ``design`` ``(B, D_env)`` (the observation's, e.g. its forward kinematics) and
        ``input_design`` (the ``"design"`` group; default ``design``), in the model's dtype;
        groups that depend on neither are taken from ``stored`` (as are the env's per-step
        flags, ``"context"``)."""
        input_design = design if input_design is None else input_design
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
                out[name] = input_design.to(dtype)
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
        *,
        detach: Sequence[str] = (),
        paths: dict[str, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """J_v (eq. 5.11): mean critic value of the re-simulated next states.

        The design reaches J_v along the :data:`VALUE_PATHS`, each through its own copy of the
        design rows, so the gradient splits exactly into their sum.

        Args:
            u: ``(T, N, D)`` unbounded design samples [entry units]; differentiable (use
                :meth:`DesignDistribution.reparameterise` for gradients on the parameters).
            observations: ``(T, N)`` stored observation groups (needs ``"state"``).
            actions: ``(T, N, A)`` stored rsl_rl actions.
            dones: ``(T, N)`` bool, episode ended after the step.
            action_mean, action_std: ``(T, N, A)`` stored action distribution (needed for
                ``horizon > 1``).
            horizon: k (default the algorithm's).
            detach: Paths (:data:`VALUE_PATHS`) that see the design detached; with
                ``critic_design_gradient=False`` ``"observation"`` and ``"critic_design"``
                are always detached.
            paths: A dict that receives, per path not detached, its copy of the ``(B,
                D_env)`` design rows (``autograd.grad(J_v, paths[name])`` is that path's part).

        Returns:
            Scalar J_v.
        """
        bad = sorted(set(detach) - set(VALUE_PATHS))
        if bad:
            raise ValueError(f"detach={tuple(detach)!r}; allowed: names among {VALUE_PATHS}")
        off = set(detach)
        if not self.critic_design_gradient:  # the dynamics only
            off |= {"observation", "critic_design"}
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
        copies = {}  # one copy of the rows per path: its gradient is that path's part
        for name in VALUE_PATHS:
            copies[name] = design.detach() if name in off else design.clone()
            if paths is not None and name not in off:
                paths[name] = copies[name]
        # the step's own flags (payload attached, grasp phase): the next state is simulated
        # and observed with them (an attach *during* the step is not part of P)
        ctx = self._context(flat)
        env = self.env.env
        if k == 1:
            s_next = self._transition(
                states.reshape(b, -1),
                self.env.env_actions(actions.reshape(b, -1)),
                self._with_context(copies["dynamics"], ctx),
                ctx,
            )
        else:
            s_next = self._resimulate(
                states,
                copies["dynamics"],
                observations,
                actions,
                dones,
                action_mean,
                action_std,
                k,
                obs_design=copies["observation"],
            )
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
        nxt = self._groups(
            s_next,
            self._with_context(copies["observation"], ctx),
            flat,
            self.critic,
            input_design=self._with_context(copies["critic_design"], ctx),
        )
        values = self.critic(nxt).to(torch.float64).squeeze(-1)
        return (values * ok).sum() / ok.sum().clamp(min=1)

    def _resimulate(
        self, states, design, observations, actions, dones, mean, std, k, obs_design=None
    ):
        """``(T N, S)`` next states from k-step windows with policy-recomputed actions;
        ``design`` drives the transitions, ``obs_design`` (default ``design``) the actor's
        observation (and design group) inside the window."""
        obs_design = design if obs_design is None else obs_design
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
            ctx_j = self._context(flat_obs[rows])
            design_j = self._with_context(design, ctx_j)
            if j == 0:
                # the window's first state is stored: its stored action (of step `start`)
                a = actions.reshape(b, -1)[rows]
            else:
                obs_j = self._with_context(obs_design, ctx_j)
                grp = self._groups(x, obs_j, flat_obs[rows], self.actor)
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
            x_new = self._transition(x, self.env.env_actions(a), design_j, ctx_j)
            x = torch.where(active, x_new, x)
        return x

    def direct_objective(self) -> tuple[torch.Tensor, int]:
        """J_vd (eq. 5.12) over the episodes finished since the last update, and their count.

        ``sum_i s_i / max(episodes, N)`` with ``A_i`` the standardised return of episode ``i``
        and, by ``direct_samples`` (:data:`DIRECT_SAMPLES`): ``"clip"`` ``s_i = min(r_i A_i,
        clip(r_i, 1 - eps, 1 + eps) A_i)`` (for ``A_i < 0`` at least ``3 A_i``), ``r_i = p(u_i)
        / q(u_i)`` with ``q`` the distribution episode ``i``'s design was drawn from (its
        gradient at ``r = 1`` is ``A grad log p``); ``"current"`` ``s_i = log p(u_i) A_i`` over
        the episodes drawn from the current distribution only; ``"unweighted"`` ``s_i = log
        p(u_i) A_i`` over all. The count is of the episodes used.
        """
        zero = torch.zeros((), dtype=torch.float64)
        if not self._finished_return:
            return zero, 0
        ret = torch.cat(self._finished_return).clone().to(torch.float64)
        u = torch.cat(self._finished_u).clone()
        logq = torch.cat(self._finished_logq).clone().to(torch.float64)
        self._finished_u, self._finished_return, self._finished_logq = [], [], []
        dist = self.design_dist
        logp = dist.log_prob(u)
        if self.direct_samples == "current":  # drawn from these very parameters: p == q
            keep = logp.detach() == logq.to(logp)
            ret, logp, logq = ret[keep], logp[keep], logq[keep]
        if ret.numel() < 2:
            return zero, int(ret.numel())
        adv = (ret - ret.mean()) / (ret.std() + 1e-8)
        if self.direct_samples == "clip":
            ratio = torch.exp(logp - logq.to(logp))
            eps = self.direct_clip
            surr = torch.minimum(ratio * adv, ratio.clamp(1 - eps, 1 + eps) * adv)
            terms = torch.where(adv < 0, torch.maximum(surr, DUAL_CLIP * adv), surr)
        else:
            terms = logp * adv
        # a sum over episodes per env (not a mean over episodes): a rollout in which only a
        # few episodes ended carries little evidence and moves the design little
        per = max(int(ret.numel()), self.env.num_envs)
        return terms.sum() / per, int(ret.numel())

    # ------------------------------------------------------------------ update

    def design_gradients(self) -> tuple[float, tuple[torch.Tensor | None, ...], dict[str, Any]]:
        """The design objective ``value_design_coef * J_v + direct_design_coef * J_vd`` of the
        stored rollout, its gradient in the distribution's parameters (``parameters()``
        order; ``None``: no dependence) and the log entries: ``J_v``, ``J_vd``,
        ``episodes`` and, per part, its gradient in the design mean (one entry per design
        entry, weighted by its coefficient): ``grad_<path>`` for the :data:`VALUE_PATHS`
        (their sum is ``grad_J_v``) and ``grad_J_vd``.

        Pops the episodes finished since the last call (J_vd's data).
        """
        st = self.storage
        obs = st.observations.clone()  # rollout tensors: clone before autograd
        actions = st.actions.clone()
        dones = st.dones.clone().bool().squeeze(-1)
        mean, std = (p.clone() for p in st.distribution_params[:2])
        dist = self.design_dist
        params = list(dist.parameters())
        u = dist.reparameterise(obs["design_sample"])
        taps: dict[str, torch.Tensor] = {}
        if self.value_design_coef > 0:
            j_v = self.value_objective(u, obs, actions, dones, mean, std, paths=taps)
        else:  # weight 0 (e.g. a fixed-design baseline): skip the re-simulation
            j_v = torch.zeros((), dtype=torch.float64)
        j_vd, episodes = self.direct_objective()  # also forgets the finished episodes
        total: list[torch.Tensor | None] = [None] * len(params)

        def add(parts) -> torch.Tensor:
            for i, g in enumerate(parts):
                if g is not None:
                    total[i] = g if total[i] is None else total[i] + g
            return torch.zeros_like(dist.mean) if parts[0] is None else parts[0].detach()

        per_path = {name: torch.zeros_like(dist.mean) for name in VALUE_PATHS}
        if self.value_design_coef > 0 and j_v.requires_grad and taps:
            names = list(taps)
            obj = self.value_design_coef * j_v
            at = torch.autograd.grad(obj, [taps[n] for n in names], allow_unused=True)
            for name, g in zip(names, at):
                if g is not None:
                    per_path[name] = add(
                        torch.autograd.grad(
                            taps[name], params, g, retain_graph=True, allow_unused=True
                        )
                    )
        grad_vd = torch.zeros_like(dist.mean)
        if self.direct_design_coef > 0 and j_vd.requires_grad:
            obj = self.direct_design_coef * j_vd
            grad_vd = add(torch.autograd.grad(obj, params, allow_unused=True))
        j_v, j_vd = float(j_v.detach()), float(j_vd.detach())
        info: dict[str, Any] = {"J_v": j_v, "J_vd": j_vd, "episodes": episodes}
        info["grad_J_v"] = sum(per_path.values()).tolist()
        for name, g in per_path.items():
            info[f"grad_{name}"] = g.tolist()
        info["grad_J_vd"] = grad_vd.tolist()
        objective = self.value_design_coef * j_v + self.direct_design_coef * j_vd
        return objective, tuple(total), info

    def design_step(self) -> dict[str, float]:
        """One gradient-ascent step on ``J_v + J_vd`` (algorithm 1, lines 12-14) by
        :func:`design_step_update`.

        Appends the history entry (``mean``, ``std``, ``J_v``, ``J_vd``, ``episodes``, the
        parts' gradients of :meth:`design_gradients`); returns the log entries (objectives,
        the gradient norm of each part, design mean and std per entry); the wall time is
        added to :attr:`design_seconds`.
        """
        t0 = time.perf_counter()
        dist = self.design_dist
        _, grads, info = self.design_gradients()
        design_step_update(
            self.design_optimizer, list(dist.parameters()), grads, self.design_max_step
        )
        with torch.no_grad():
            design, design_std = dist.design(), dist.design_std()
        self.design_history.append({"mean": design.tolist(), "std": design_std.tolist(), **info})
        out = {"design_J_v": info["J_v"], "design_J_vd": info["J_vd"]}
        out.update(gradient_norms(info))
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
    """Learning rate L_v of the design distribution (thesis 7e-2): ``"sgd"`` steps
    ``design_lr * gradient`` [scale units per unit of dJ/dparam], ``"adam"`` about
    ``design_lr`` scale units per update."""

    horizon: int | str = 1
    """Gradient horizon k [steps] of J_v: 1, 3, 5, 10, ... or ``"episode"`` (sec. 5.2.3)."""

    value_design_coef: float = 1.0
    """Weight of J_v (eq. 5.11) in the design objective."""

    direct_design_coef: float = 1.0
    """Weight of J_vd (eq. 5.12) in the design objective."""

    design_min_std: float = 1e-3
    """Floor of the design std [units of each entry's scale]."""

    critic_design_gradient: bool = True
    """J_v's gradient flows along every path (:data:`VALUE_PATHS`; the critic's design input
    only where the critic reads the design, see ``critic_design_input``); ``False``: through
    the re-simulated dynamics only (``--physics-gradient-only``)."""

    design_samples: int | None = None
    """J_v over this many random transitions of each rollout (horizon 1); ``None``: all
    (see :class:`OrchidPPO`)."""

    design_optimizer: str = "sgd"
    """Design step rule (:data:`DESIGN_OPTIMIZERS`): ``"sgd"`` algorithm 1's
    ``v <- v + L_v grad``, capped by ``design_max_step``; ``"adam"`` the rule of the runs
    before issue 28 (a stored config without this field ran with it)."""

    design_max_step: float | None = 7e-2
    """Cap of one SGD design step's norm per parameter tensor (mean; log std) [scale units]:
    never faster than Adam's rate ``L_v``, as slow as the gradient says; ``None``: no cap."""

    direct_samples: str = "clip"
    """J_vd's use of episodes drawn from an older design distribution (:data:`DIRECT_SAMPLES`):
    ``"clip"`` PPO's clipped ratio, ``"current"`` only the current distribution's episodes,
    ``"unweighted"`` the rule before issue 28 (a stored config without this field ran with
    it)."""

    direct_clip: float = 0.2
    """PPO's clip ``eps`` of J_vd's ratio ``p(u) / q(u)`` (``direct_samples="clip"``)."""

    @property
    def critic_design_input(self) -> bool:
        """Whether the critic reads the ``"design"`` group (a design-input critic, not the
        thesis's state-only ORCHID critic); subclasses with a ``ppo`` field answer."""
        ppo = getattr(self, "ppo", None)
        return ppo is not None and "design" in ppo.critic_obs_groups

    def __post_init__(self) -> None:
        _check_design_samples(self.design_samples, self.horizon, type(self).__name__)
        check_field(
            self, "design_optimizer", self.design_optimizer in DESIGN_OPTIMIZERS,
            f"one of {DESIGN_OPTIMIZERS}",
        )  # fmt: skip
        check_field(
            self, "direct_samples", self.direct_samples in DIRECT_SAMPLES,
            f"one of {DIRECT_SAMPLES}",
        )  # fmt: skip
        m = self.design_max_step
        check_field(
            self, "design_max_step",
            m is None or (isinstance(m, (int, float)) and math.isfinite(m) and m > 0),
            "None or a finite number > 0",
        )  # fmt: skip
        c = self.direct_clip
        check_field(
            self, "direct_clip",
            isinstance(c, (int, float)) and math.isfinite(c) and 0 < c < 1, "a number in (0, 1)",
        )  # fmt: skip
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
        """The :class:`OrchidPPO` keyword arguments of these fields (all of them)."""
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
    """Actor-critic training. Its ``critic_obs_groups``: the state's (``("critic",)``, the
    thesis's ORCHID) or with ``"design"`` (the design-input critic, an option:
    ``orchid_config(..., critic_design_input=True)``)."""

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


def critic_groups(base: Sequence[str], critic_design_input: bool) -> tuple[str, ...]:
    """The critic's observation groups: ``base`` (the task's, the state) without
    ``"design"``, plus ``"design"`` for the design-input critic."""
    groups = tuple(g for g in base if g != "design")
    return (*groups, "design") if critic_design_input else groups


def orchid_config(
    task: str = "CartPole-Thesis-v0",
    preset: str = "quick",
    *,
    critic_design_input: bool = False,
    **overrides: Any,
) -> OrchidConfig:
    """An :class:`OrchidConfig` for ``task`` from the task's PPO config and a preset.

    Args:
        task: Registered task name.
        preset: ``"quick"`` or ``"thesis"`` (see :data:`PRESETS`).
        critic_design_input: The critic also reads the design (the design-input critic, not
            the thesis's ORCHID, whose critic reads the state only, sec. 5.1.2); default
            ``False``.
        **overrides: :class:`OrchidConfig` fields (``ppo`` replaces the whole PPO config).
    """
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r}; allowed: {sorted(PRESETS)}")
    base = get_task(task).make_train_cfg()
    groups = critic_groups(base.critic_obs_groups, critic_design_input)
    ppo = dataclasses.replace(base, critic_obs_groups=groups, **PRESETS[preset])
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
        history: Per-iteration ``{"mean", "std", "J_v", "J_vd", "episodes", "grad_J_v",
            "grad_dynamics", "grad_observation", "grad_critic_design", "grad_J_vd"}`` (the
            gradient decomposition of :meth:`OrchidPPO.design_gradients`).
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
        f"Critic: {report['critic']}; design step: {report['design_step']}; J_vd: "
        f"{report['direct_samples']}.\n\n"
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
    distribution, its optimiser and trajectory, the training clock, every RNG stream, the envs'
    buffers and ORCHID's running episodes) up to ``iterations`` in all: a resumed seed ends
    bit-identical to the uninterrupted run. ``seconds`` and ``env_steps`` both span all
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
            "critic": critic_label(cfg),
            "design_step": design_step_label(cfg),
            "direct_samples": cfg.direct_samples,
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


def critic_label(cfg: DesignUpdateConfig) -> str:
    """``"state only (thesis)"`` or ``"state + design input (option)"``."""
    if cfg.critic_design_input:
        return "state + design input (the design-input critic, an option)"
    return "state only (thesis sec. 5.1.2)"


def design_step_label(cfg: DesignUpdateConfig) -> str:
    """The design step rule in words."""
    if cfg.design_optimizer == "adam":
        return f"Adam, lr {cfg.design_lr:g}"
    cap = "no cap" if cfg.design_max_step is None else f"step norm <= {cfg.design_max_step:g}"
    return f"gradient ascent, lr {cfg.design_lr:g}, {cap}"


def run_tag(
    task: str,
    controller: str,
    horizon: int | str,
    seed: int,
    physics_only: bool = False,
    critic_design: bool = False,
) -> str:
    """The default run-folder name of ``spacebot orchid`` (under ``runs/orchid/``)."""
    tag = ("_physics" if physics_only else "") + ("_critic-design" if critic_design else "")
    return f"{task.replace('/', '-')}_{controller}_k{horizon}{tag}_s{seed}"


def run(args: argparse.Namespace) -> int:
    """Run ``spacebot orchid`` from parsed arguments (``args.out``: the run folder)."""
    from warp_spacebot.cli import check_out_folder, user_errors

    physics = getattr(args, "physics_gradient_only", False)
    critic_design = getattr(args, "critic_design_input", False)
    with user_errors():  # every argument is checked before the training starts
        cfg = orchid_config(
            args.task,
            args.preset,
            critic_design_input=critic_design,
            horizon=args.horizon,
            controller=args.controller,
            critic_design_gradient=not physics,
        )
        ppo_over = {"seed": args.seed}
        if getattr(args, "save_interval", None) is not None:
            ppo_over["save_interval"] = args.save_interval
        cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **ppo_over))
        from warp_spacebot.tadah.design_file import design_option
        from warp_spacebot.training.design_space import apply_design

        cfg = apply_design(cfg, design_option(getattr(args, "design", None)))
        if args.controller == "pid":
            pid_spec_for(get_task(args.task).env_class)
    out = args.out or os.path.join(
        "runs",
        "orchid",
        run_tag(args.task, args.controller, args.horizon, args.seed, physics, critic_design),
    )
    check_out_folder(out)
    from warp_spacebot.training.run_lock import run_lock

    with run_lock(out, "orchid"):  # one writer per run folder
        res = train_orchid(cfg, iterations=args.iterations, out_dir=out, preset=args.preset)
    design = ", ".join(f"{k} {v:.3f} (std {res.design_std[k]:.3f})" for k, v in res.design.items())
    print(
        f"ORCHID {args.task} k={args.horizon}: {res.env_steps} env steps in "
        f"{res.seconds:.1f} s; final design {design}; eval mean return "
        f"{res.metrics['mean_return']:.1f}; report in {out}"
    )
    return 0
