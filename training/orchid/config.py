"""ORCHID's configs: the design update's options, one run's config and the presets.

:class:`DesignUpdateConfig` holds the design update's fields (shared with the hard-gated
mission's config, :mod:`warp_spacebot.training.orchid.mission_config`); :class:`OrchidConfig`
is one single-task run; :func:`orchid_config` builds one from the task's PPO config and a
preset (:data:`PRESETS`). The option tables (:data:`CONTROLLERS`, :data:`DIRECT_SAMPLES`,
:data:`DESIGN_OPTIMIZERS`, :data:`VALUE_PATHS`) are what :class:`~warp_spacebot.training.orchid.
algorithm.OrchidPPO` accepts and logs.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from warp_spacebot.envs.registry import get_task
from warp_spacebot.training.orchid.design_space import DesignSpace, design_space_for
from warp_spacebot.training.ppo import PPOConfig
from warp_spacebot.validation import check_field

__all__ = [
    "EPISODE",
    "CONTROLLERS",
    "DIRECT_SAMPLES",
    "DESIGN_OPTIMIZERS",
    "VALUE_PATHS",
    "LEGACY_DESIGN_UPDATE",
    "PRESETS",
    "DesignUpdateConfig",
    "OrchidConfig",
    "check_design_samples",
    "critic_groups",
    "design_update_as_stored",
    "orchid_config",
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


def check_design_samples(v: Any, horizon: int | str, owner: str = "OrchidPPO") -> None:
    """``ValueError`` (naming ``owner``) unless ``design_samples`` ``v`` is None or an int >= 1
    with horizon 1."""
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
        check_design_samples(self.design_samples, self.horizon, type(self).__name__)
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
        # rates and floors > 0, objective weights >= 0 (a weight 0 drops that objective)
        for name, zero in (("design_lr", False), ("design_min_std", False),
                           ("value_design_coef", True), ("direct_design_coef", True)):  # fmt: skip
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and math.isfinite(v) and (v >= 0 if zero else v > 0)
            check_field(self, name, ok, "a finite number >= 0" if zero else "a finite number > 0")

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
    :class:`~warp_spacebot.training.orchid.pid_policy.PIDController`)."""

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

    def env_cfg(self):
        """The task's env config of the run's envs: ``num_envs``, ``seed`` and ``device`` from
        ``ppo``, the env's own design sampling off (the design distribution draws), then
        ``env_overrides``."""
        p = self.ppo
        own = {
            "num_envs": p.num_envs,
            "seed": p.seed,
            "device": p.device,
            "design_low": None,
            "design_high": None,
        }
        return get_task(self.task).make_env_cfg(**{**own, **dict(self.env_overrides)})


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
