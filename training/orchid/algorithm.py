"""ORCHID's algorithm (thesis ch. 5, algorithm 1): rsl_rl's PPO plus the design update.

:class:`OrchidPPO` (selected through ``class_name``; canonical path
``warp_spacebot.training.orchid.algorithm:OrchidPPO``): after every rollout, gradient ascent
on ``J_v + J_vd`` (eqs. 5.11, 5.12) with its own optimiser, then rsl_rl's unchanged
actor-critic epochs. Its env is a :class:`~warp_spacebot.training.orchid.env.DesignVecEnv`.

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
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from rsl_rl.algorithms import PPO
from tensordict import TensorDict

from warp_spacebot.training.orchid.config import (
    DESIGN_OPTIMIZERS,
    DIRECT_SAMPLES,
    EPISODE,
    VALUE_PATHS,
    check_design_samples,
)
from warp_spacebot.training.orchid.design_space import DesignDistribution
from warp_spacebot.training.orchid.env import DesignVecEnv
from warp_spacebot.training.orchid.pid_policy import integrate_error

__all__ = [
    "DUAL_CLIP",
    "OrchidPPO",
    "design_step_update",
    "gradient_norms",
    "make_design_optimizer",
]

#: Dual clip of J_vd's ratio for negative advantages (``max(surrogate, c A)``, c = 3).
DUAL_CLIP = 3.0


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
        check_design_samples(design_samples, horizon)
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
