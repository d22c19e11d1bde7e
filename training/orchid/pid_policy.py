"""ORCHID's PID controller (thesis sec. 5.1.2 and algorithm 2) as an rsl_rl actor model.

The policy is a Gaussian over the gains ``K = (k_P, k_I, k_D)`` (eq. 5.10's parameters
``k_mu``, ``k_sigma``), sampled once per env per episode; within the episode the action is
the PID law of eq. 5.6 ``a = sign (k_P e + k_I int e dt + k_D de/dt)`` on the task's error
``e`` (the pole angle from upright for CartPole and Pendulum). rsl_rl's PPO trains it
unchanged: the log-probability of a stored step is that of its episode's gains, so the
clipped surrogate is the advantage-weighted ``log p(K)`` gradient of J_PID (eq. 5.10); the
critic is still trained (eq. 5.9).

The sampled gains and the error integral are observation groups (``"pid_gains"`` ``(N, 3)``,
``"pid_integral"`` ``(N, 1)``) kept by :class:`~warp_spacebot.training.orchid.DesignVecEnv`,
so they are stored with every transition. Without them (e.g. a plain env in
:func:`~warp_spacebot.training.ppo.evaluate`) the model uses the mean gains and no integral
term; :func:`evaluate_controller` evaluates a PID actor with its error integral, kept as
during training (:class:`IntegratingPolicy`), and any other policy as ``evaluate`` does.

The integral of a step includes that step's error: ``I_t = sum_{i <= t} e_i dt`` from the
episode's first observation (:func:`integrate_error`, the rule of
:class:`~warp_spacebot.training.orchid.DesignVecEnv`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from tensordict import TensorDict
from torch import nn

from warp_spacebot.envs.base import BatchedEnv
from warp_spacebot.training.ppo import evaluate

__all__ = [
    "PIDSpec",
    "PID_SPECS",
    "PIDController",
    "pid_spec_for",
    "integrate_error",
    "IntegratingPolicy",
    "evaluate_controller",
]


def _cartpole_error(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return obs[:, 2], obs[:, 3]  # theta [rad] (0 upright), theta_dot [rad/s]


def _pendulum_error(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.atan2(obs[:, 1], obs[:, 0]), obs[:, 2]  # wrapped theta, theta_dot


@dataclass(frozen=True)
class PIDSpec:
    """How a task's observation maps to the PID error.

    Attributes:
        error: ``policy obs (B, O) -> (e (B,), de/dt (B,))``.
        sign: +1 if a positive action drives a positive error back to zero's side as
            ``a = +K e`` (CartPole: pushing right under a pole leaning right), -1 otherwise
            (Pendulum: the torque opposes the angle).
        dt_field: Env config field holding the step [s] of the integral (``tau``, ``dt``).
        init_gains: Initial mean ``(k_P, k_I, k_D)``.
        init_std: Initial std of each gain.
    """

    error: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
    sign: float
    dt_field: str
    init_gains: tuple[float, float, float]
    init_std: tuple[float, float, float]


#: Env class name -> PID spec.
PID_SPECS = {
    "CartPole": PIDSpec(_cartpole_error, 1.0, "tau", (1.0, 0.0, 0.1), (0.5, 0.1, 0.1)),
    "Pendulum": PIDSpec(_pendulum_error, -1.0, "dt", (2.0, 0.0, 0.5), (0.5, 0.1, 0.2)),
}


def pid_spec_for(env_class: type) -> tuple[str, PIDSpec]:
    """``(name, spec)`` for an env class (by its class hierarchy)."""
    for klass in env_class.__mro__:
        if klass.__name__ in PID_SPECS:
            return klass.__name__, PID_SPECS[klass.__name__]
    raise ValueError(f"{env_class.__name__} has no PID spec; known: {sorted(PID_SPECS)}")


class PIDController(nn.Module):
    """The rsl_rl actor interface over a Gaussian distribution of PID gains.

    Args:
        obs: Observation TensorDict (rsl_rl passes it to every model).
        obs_groups: rsl_rl's resolved observation sets.
        obs_set: This model's set (``"actor"``); it must list ``"policy"``, and should list
            ``"pid_gains"`` and ``"pid_integral"``.
        output_dim: Action width (1).
        pid_task: Key of :data:`PID_SPECS`.
        min_std: Floor of the gain std.
        **unused: The MLP options rsl_rl passes to every actor (ignored).
    """

    is_recurrent = False

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict,
        obs_set: str,
        output_dim: int,
        pid_task: str = "CartPole",
        min_std: float = 1e-3,
        **unused,
    ) -> None:
        super().__init__()
        if output_dim != 1:
            raise ValueError(f"PIDController drives one actuator, got output_dim={output_dim}")
        self.obs_groups = list(obs_groups[obs_set])
        if "policy" not in self.obs_groups:
            raise ValueError(f"PIDController needs the 'policy' group, got {self.obs_groups}")
        self.obs_dim = sum(obs[g].shape[-1] for g in self.obs_groups)
        self.spec = PID_SPECS[pid_task]
        self.gain_mean = nn.Parameter(torch.tensor(self.spec.init_gains))
        self.gain_log_std = nn.Parameter(torch.log(torch.tensor(self.spec.init_std)))
        self.min_log_std = math.log(min_std)
        self._gains: torch.Tensor | None = None

    # ------------------------------------------------------------------ distribution
    @property
    def gain_std(self) -> torch.Tensor:
        """``(3,)`` std of the gains."""
        return torch.exp(self.gain_log_std.clamp(min=self.min_log_std))

    @torch.no_grad()
    def sample_gains(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """``(n, 3)`` gains ``(k_P, k_I, k_D)`` drawn for ``n`` new episodes."""
        eps = torch.randn(n, 3, generator=generator, dtype=self.gain_mean.dtype)
        return self.gain_mean + self.gain_std * eps

    def _normal(self, n: int) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.gain_mean.expand(n, 3), self.gain_std.expand(n, 3))

    # ------------------------------------------------------------------ the control law
    def pid_action(self, obs: TensorDict, gains: torch.Tensor | None = None) -> torch.Tensor:
        """Eq. 5.6: ``(B, 1)`` action from the episode's gains (the mean gains without them)."""
        x = obs["policy"]
        dtype = self.gain_mean.dtype
        e, de = (t.to(dtype) for t in self.spec.error(x))
        if gains is None:
            gains = (
                obs["pid_gains"].to(dtype)
                if "pid_gains" in obs.keys()
                else self.gain_mean.expand(x.shape[0], 3)
            )
        integral = (
            obs["pid_integral"][:, 0].to(dtype)
            if "pid_integral" in obs.keys()
            else torch.zeros_like(e)
        )
        a = gains[:, 0] * e + gains[:, 1] * integral + gains[:, 2] * de
        return (self.spec.sign * a).unsqueeze(-1)

    def forward(
        self, obs: TensorDict, masks=None, hidden_state=None, stochastic_output: bool = False
    ) -> torch.Tensor:
        """``(B, 1)`` PID action; with ``stochastic_output`` the stored episode gains are used
        and remembered for :meth:`get_output_log_prob`, else the mean gains."""
        n = obs["policy"].shape[0]
        if stochastic_output and "pid_gains" in obs.keys():
            self._gains = obs["pid_gains"].to(self.gain_mean.dtype)
            return self.pid_action(obs, self._gains)
        self._gains = None
        return self.pid_action(obs, self.gain_mean.expand(n, 3))

    def get_output_log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """``(B,)`` log-probability of the episode gains behind the last stochastic forward."""
        if self._gains is None:
            raise RuntimeError("call forward(obs, stochastic_output=True) with 'pid_gains' first")
        return self._normal(self._gains.shape[0]).log_prob(self._gains).sum(-1)

    @property
    def output_entropy(self) -> torch.Tensor:
        """``(B,)`` entropy of the gain distribution."""
        n = 1 if self._gains is None else self._gains.shape[0]
        return self._normal(n).entropy().sum(-1)

    @property
    def output_distribution_params(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(mean (B, 3), std (B, 3))`` of the gains."""
        n = 1 if self._gains is None else self._gains.shape[0]
        return self.gain_mean.expand(n, 3), self.gain_std.expand(n, 3)

    @property
    def output_mean(self) -> torch.Tensor:
        """``(3,)`` mean gains."""
        return self.gain_mean

    @property
    def output_std(self) -> torch.Tensor:
        """``(3,)`` gain std (rsl_rl logs its mean as the action std)."""
        return self.gain_std

    def get_kl_divergence(self, old_params, new_params) -> torch.Tensor:
        """``(B,)`` KL(old || new) of the gain Gaussians."""
        (m0, s0), (m1, s1) = old_params, new_params
        kl = torch.log(s1 / s0) + (s0**2 + (m0 - m1) ** 2) / (2 * s1**2) - 0.5
        return kl.sum(-1)

    # ------------------------------------------------------------------ rsl_rl no-ops
    def update_normalization(self, obs: TensorDict) -> None:
        """No observation normalisation."""

    def reset(self, dones=None, hidden_state=None) -> None:
        """Not recurrent."""

    def get_hidden_state(self):
        """Not recurrent: ``None``."""
        return None

    def detach_hidden_state(self, dones=None) -> None:
        """Not recurrent."""


# ---------------------------------------------------------------------------------------------
# The error integral outside the training env
# ---------------------------------------------------------------------------------------------


def integrate_error(
    spec: PIDSpec, integral: torch.Tensor | None, policy_obs: torch.Tensor, dt: float
) -> torch.Tensor:
    """``I + e dt`` for the next observation (``e dt`` at an episode's first, ``integral=None``).

    Differentiable in ``policy_obs`` (the error path of a re-simulated window).

    Args:
        spec: The task's PID spec.
        integral: ``(B, 1)`` the integral up to the previous step, or ``None``.
        policy_obs: ``(B, O)`` this step's ``"policy"`` observation.
        dt: The env step [s] (``getattr(env.cfg, spec.dt_field)``).

    Returns:
        ``(B, 1)`` the integral including this step's error [error unit x s], in the dtype of
        ``integral`` (of ``policy_obs`` when ``None``).
    """
    e, _ = spec.error(policy_obs)
    inc = (e * dt).unsqueeze(-1)
    return inc if integral is None else integral + inc.to(integral.dtype)


class IntegratingPolicy:
    """A PID actor with its error integral on an env that provides no ``"pid_integral"``.

    Call it on every observation of one roll-out from a fresh reset (as
    :func:`~warp_spacebot.training.ppo.evaluate` does): it adds ``"pid_integral"``
    ``(N, 1)``, integrated as in training, and returns the actor's deterministic action (the
    mean gains). One instance per roll-out; :meth:`reset` starts over.

    Args:
        actor: The trained :class:`PIDController`.
        dt: The env step [s].
    """

    def __init__(self, actor: PIDController, dt: float) -> None:
        if not isinstance(actor, PIDController):
            raise TypeError(f"IntegratingPolicy needs a PIDController, got {type(actor).__name__}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"IntegratingPolicy: dt={dt!r}; allowed: a finite number > 0 [s]")
        self.actor = actor
        self.dt = float(dt)
        self.integral: torch.Tensor | None = None
        """``(N, 1)`` float32 integral after the last call, ``None`` before the first."""

    def reset(self) -> None:
        """Forget the integral (the next call is an episode's first step)."""
        self.integral = None

    def __call__(self, obs: TensorDict) -> torch.Tensor:
        """``(N, 1)`` action for ``obs`` (the ``"policy"`` group is read)."""
        x = obs["policy"]
        self.integral = integrate_error(
            self.actor.spec, self.integral, x.to(torch.float32), self.dt
        )
        groups = {k: obs[k] for k in obs.keys()}
        groups["pid_integral"] = self.integral
        return self.actor(TensorDict(groups, batch_size=[x.shape[0]]))


def evaluate_controller(
    policy: Callable[[TensorDict], torch.Tensor], env: BatchedEnv, max_steps: int | None = None
) -> dict[str, float]:
    """:func:`~warp_spacebot.training.ppo.evaluate`, with the error integral for a PID actor.

    A :class:`PIDController` runs through an :class:`IntegratingPolicy` (its ``k_I`` term
    acts as in training); any other policy is evaluated unchanged.

    Args:
        policy: rsl_rl's inference policy (``runner.get_inference_policy()``).
        env: The native env (reset here).
        max_steps: Roll-out cap [steps]; default the env's episode length.

    Returns:
        ``evaluate``'s ``mean_return``, ``mean_length``, ``min_length``.
    """
    if isinstance(policy, PIDController):
        policy = IntegratingPolicy(policy, getattr(env.cfg, policy.spec.dt_field))
    return evaluate(policy, env, max_steps)
