"""The hard-gated mission's config: presets, :class:`MissionOrchidConfig`, its design space
and robot.

:data:`MISSION_PRESETS` (``quick``, ``tiny``, ``thesis``) and :func:`mission_orchid_config`
build a :class:`MissionOrchidConfig` (the design-update fields are
:class:`~warp_spacebot.training.orchid.config.DesignUpdateConfig`'s);
:func:`mission_config_as_stored` reads back what a stored run ran with;
:func:`mission_design_space` is eq. 5.21's space at the mission's Ta-DAH robot and
:func:`mission_robot` the :class:`~warp_spacebot.design.RobotDesign` of a design. The trainer
is :mod:`warp_spacebot.training.orchid.mission`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from warp_spacebot.design import RobotDesign
from warp_spacebot.envs.registry import get_task
from warp_spacebot.envs.space_robot import SUB_MISSION_KEYS, default_design, task_name
from warp_spacebot.missions.names import MISSION_TASK_NAMES, is_mission, mission_key
from warp_spacebot.training.orchid.config import (
    DesignUpdateConfig,
    critic_groups,
    design_update_as_stored,
)
from warp_spacebot.training.orchid.design_space import DesignSpace, space_robot_design_space_at
from warp_spacebot.training.ppo import PPOConfig
from warp_spacebot.validation import check_field

__all__ = [
    "MISSION_PRESETS",
    "MissionOrchidConfig",
    "mission_config_as_stored",
    "mission_design_space",
    "mission_orchid_config",
    "mission_robot",
]


def _mission_ppo(**kw: Any) -> PPOConfig:
    """The space robot's PPO settings (:func:`~warp_spacebot.training.ppo.space_robot_ppo`)
    at a mission-run budget; the critic reads the state only (the thesis's ORCHID critic,
    sec. 5.1.2; ``mission_orchid_config(..., critic_design_input=True)`` adds the design)."""
    from warp_spacebot.training.ppo import space_robot_ppo

    base = dict(max_iterations=40, save_interval=10, seed=0, critic_obs_groups=("critic",))
    return dataclasses.replace(space_robot_ppo(), **{**base, **kw})


def _thesis_env() -> dict[str, Any]:
    from warp_spacebot.envs.space_robot import THESIS_SETTINGS

    return dict(THESIS_SETTINGS)


#: Preset -> ``(PPOConfig factory, env overrides factory)``. ``quick``: the registry's
#: default sub-missions, 40 iterations of the space robot's PPO config per sub-mission (a
#: smoke-to-minutes budget: it does not complete the sub-missions, ``spacebot train`` does).
#: ``tiny``: a smoke run of seconds (8-step episodes). ``thesis``: the thesis env and sec.
#: 5.1.6's budget (4000 updates of 25 x 100 steps, 4 epochs, 3 x 64 tanh layers,
#: L_a = L_c = 7e-4).
MISSION_PRESETS: dict[str, tuple[Callable[[], PPOConfig], Callable[[], dict[str, Any]]]] = {
    "quick": (lambda: _mission_ppo(), dict),
    "tiny": (
        lambda: _mission_ppo(
            num_envs=4,
            num_steps_per_env=8,
            max_iterations=2,
            save_interval=1,
            actor_hidden_dims=(16,),
            critic_hidden_dims=(16,),
            num_mini_batches=2,
        ),
        lambda: {"max_episode_steps": 8, "check_feasibility": False},
    ),
    "thesis": (
        lambda: PPOConfig(
            num_envs=25,
            num_steps_per_env=100,
            max_iterations=4000,
            num_learning_epochs=4,
            learning_rate=7e-4,
            schedule="fixed",
            actor_hidden_dims=(64, 64, 64),
            critic_hidden_dims=(64, 64, 64),
            activation="tanh",
            save_interval=100,
            init_noise_std=0.5,
            critic_obs_groups=("critic",),
        ),
        _thesis_env,
    ),
}


@dataclass(frozen=True, kw_only=True)
class MissionOrchidConfig(DesignUpdateConfig):
    """One hard-gated ORCHID run on a mission; variants by ``dataclasses.replace``.

    The design-update fields (``design_lr``, ``horizon``, ...) are
    :class:`~warp_spacebot.training.orchid.DesignUpdateConfig`'s, for the shared design."""

    mission: str = "inner-bp"
    """``"inner-bp"``, ``"outer-bp"`` or ``"pm"`` (underscores allowed)."""

    sub_missions: tuple[str, ...] = tuple(SUB_MISSION_KEYS)
    """Sub-missions trained (registry keys, table 5.4 order); each gets its own actor-critic."""

    nm: int = 5
    """Arm joints Nm (5, 6 or 7)."""

    ppo: PPOConfig = dataclasses.field(default_factory=_mission_ppo)
    """Per-sub-mission actor-critic training; ``max_iterations`` is the mission's iteration
    count (one rollout per sub-mission and one design step each); ``seed`` + k seeds
    sub-mission k."""

    design_space: DesignSpace | None = None
    """Optimised entries; ``None``: :func:`mission_design_space` (eq. 5.21, at Ta-DAH)."""

    env_overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    """:class:`~warp_spacebot.envs.space_robot.SpaceRobotConfig` fields for every
    sub-mission."""

    sub_mission_overrides: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)
    """Sub-mission key -> extra config fields for that sub-mission only (e.g. a
    ``start_radius``)."""

    eval_episodes: int = 32
    """Episodes per sub-mission of the final evaluation (one per env, deterministic actor)."""

    preset: str = ""
    """Name of the preset this config came from (recorded in the report)."""

    def __post_init__(self) -> None:
        check_field(self, "mission", is_mission(self.mission), f"one of {MISSION_TASK_NAMES}")
        subs = self.sub_missions
        check_field(
            self,
            "sub_missions",
            isinstance(subs, tuple)
            and len(subs) > 0
            and len(set(subs)) == len(subs)
            and all(s in SUB_MISSION_KEYS for s in subs),
            f"a non-empty tuple of distinct keys of {tuple(SUB_MISSION_KEYS)}",
        )
        check_field(self, "nm", isinstance(self.nm, int) and 5 <= self.nm <= 7, "5, 6 or 7")
        check_field(self, "ppo", isinstance(self.ppo, PPOConfig), "a PPOConfig")
        super().__post_init__()
        check_field(
            self,
            "eval_episodes",
            isinstance(self.eval_episodes, int) and self.eval_episodes >= 1,
            "an int >= 1",
        )
        check_field(
            self,
            "sub_mission_overrides",
            all(k in SUB_MISSION_KEYS for k in self.sub_mission_overrides),
            f"keys among {tuple(SUB_MISSION_KEYS)}",
        )
        check_field(
            self,
            "design_space",
            self.design_space is None or isinstance(self.design_space, DesignSpace),
            "None or a DesignSpace",
        )

    def resolved_design_space(self) -> DesignSpace:
        """``design_space`` or :func:`mission_design_space` for the mission and ``nm``."""
        if self.design_space is not None:
            return self.design_space
        return mission_design_space(self.mission, self.nm)

    def env_cfg(self, key: str, **extra: Any):
        """The :class:`SpaceRobotConfig` of sub-mission ``key`` (``extra`` replaces fields)."""
        over = {
            **dict(self.env_overrides),
            **dict(self.sub_mission_overrides.get(key, {})),
            **extra,
        }
        own = {
            "num_envs": self.ppo.num_envs,
            "device": self.ppo.device,
            "nm": self.nm,
            "seed": self.ppo.seed + list(SUB_MISSION_KEYS).index(key),
            "design_low": None,
            "design_high": None,
        }
        return get_task(task_name(mission_key(self.mission), key)).make_env_cfg(**{**own, **over})


def mission_config_as_stored(
    cfg: MissionOrchidConfig, stored: Mapping[str, Any]
) -> MissionOrchidConfig:
    """``cfg`` with what a stored run (its ``config.json``, ``stored``) says about the critic
    and the design update: the critic's observation groups of ``stored["mission_orchid"]
    ["ppo"]`` (the runs before issue 28 wrote ``("critic", "design")``: the design-input
    critic) and the design-update fields, those it lacks at the values it ran with
    (:func:`~warp_spacebot.training.orchid.design_update_as_stored`: Adam, unweighted J_vd),
    so that a checkpoint of that run loads and means what it ran."""
    section = stored["mission_orchid"]
    groups = tuple(section.get("ppo", {}).get("critic_obs_groups", cfg.ppo.critic_obs_groups))
    ppo = dataclasses.replace(cfg.ppo, critic_obs_groups=groups)
    return dataclasses.replace(cfg, ppo=ppo, **design_update_as_stored(section))


def mission_design_space(mission: str = "inner-bp", nm: int = 5) -> DesignSpace:
    """Eq. 5.21's space for ``nm`` joints, started at the mission's Ta-DAH robot (table 4.7)."""
    return space_robot_design_space_at(default_design(mission_key(mission), nm))


def mission_orchid_config(
    mission: str = "inner-bp",
    preset: str = "quick",
    *,
    critic_design_input: bool = False,
    **overrides: Any,
) -> MissionOrchidConfig:
    """A :class:`MissionOrchidConfig` for ``mission`` from a preset (:data:`MISSION_PRESETS`).

    Args:
        mission: Mission name.
        preset: ``"quick"``, ``"tiny"`` or ``"thesis"``.
        critic_design_input: Every sub-mission's critic also reads the design (the
            design-input critic, an option; the thesis's critic reads the state only).
        **overrides: :class:`MissionOrchidConfig` fields; ``seed`` and ``iterations`` are
            shortcuts for ``ppo.seed`` and ``ppo.max_iterations``; ``env_overrides`` are
            merged into the preset's.
    """
    if preset not in MISSION_PRESETS:
        raise ValueError(f"preset={preset!r}; allowed: {sorted(MISSION_PRESETS)}")
    mission_key(mission)  # ValueError naming the mission and the allowed ones
    make_ppo, env = MISSION_PRESETS[preset]
    given = overrides.pop("ppo", None)
    ppo = make_ppo() if given is None else given
    shortcuts = {}
    if "seed" in overrides:
        shortcuts["seed"] = int(overrides.pop("seed"))
    if "iterations" in overrides:
        shortcuts["max_iterations"] = int(overrides.pop("iterations"))
    if given is None or critic_design_input:  # a given ppo keeps its critic unless asked
        shortcuts["critic_obs_groups"] = critic_groups(ppo.critic_obs_groups, critic_design_input)
    if shortcuts:
        ppo = dataclasses.replace(ppo, **shortcuts)
    env = {**env(), **dict(overrides.pop("env_overrides", {}))}
    subs = dict(overrides.pop("sub_mission_overrides", {}))
    if preset == "thesis":  # table 5.4's scores are averages of 100 episodes
        overrides.setdefault("eval_episodes", 100)
    return MissionOrchidConfig(
        mission=mission,
        ppo=ppo,
        env_overrides=env,
        preset=preset,
        sub_mission_overrides=subs,
        **overrides,
    )


def mission_robot(mission: str, design: Mapping[str, float], nm: int = 5) -> RobotDesign:
    """The :class:`RobotDesign` of a design ``{name: value}`` (eq. 5.21 entries; the other
    parameters, e.g. ``l1``, ``l_Nm`` and the link model, are the mission's Ta-DAH robot's)."""
    base = default_design(mission_key(mission), nm)
    dims = tuple(float(design.get(n, v)) for n, v in zip(("dx", "dy", "dz"), base.base_dims))
    links = tuple(float(design.get(f"l{i + 1}", v)) for i, v in enumerate(base.link_lengths))
    return base.replace(
        base_dims=dims,
        base_mass=float(design.get("m_sc", base.base_mass)),
        link_lengths=links,
        form_factor=None,
    )
