"""The space-robot experiment's budget (``spacebot experiment space``, table 5.4 and sec. 5.2.7).

:class:`SpaceExperimentConfig` with its presets (:func:`space_experiment_config`), the methods
compared (:data:`SPACE_METHODS`), the thesis's ORCHID designs (:data:`THESIS_DESIGNS`) and the
setting ids :func:`space_settings` (``"<mission>.<method>"``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from warp_spacebot.missions.names import MISSION_TASK_NAMES
from warp_spacebot.validation import check_field

__all__ = [
    "SPACE_PRESETS",
    "SPACE_METHODS",
    "THESIS_DESIGNS",
    "SpaceExperimentConfig",
    "space_experiment_config",
    "space_settings",
]

#: Presets of ``experiment space``: ``medium`` (about 2.5 h of the 2-core machine for all three
#: missions, see :func:`space_experiment_config`) and ``thesis`` (sec. 5.1.6 on a cluster).
SPACE_PRESETS = ("medium", "thesis")

#: The two robots of table 5.4: ``orchid`` (hard-gated ORCHID: one design shared by the four
#: sub-missions, one actor-critic each) and ``tadah`` (the mission's Ta-DAH robot, table 4.7,
#: with plain PPO per sub-mission at the same env-step budget).
SPACE_METHODS = ("orchid", "tadah")

#: ORCHID's final designs in the thesis (sec. 5.2.7), eq. 5.21's order ``[l2, l3, l4, dx, dy,
#: dz, m_sc]`` [m, m, m, m, m, m, kg].
THESIS_DESIGNS: dict[str, dict[str, float]] = {
    "inner-bp": dict(l2=0.0, l3=0.0, l4=0.5, dx=0.8, dy=0.8, dz=0.3, m_sc=97.0),
    "outer-bp": dict(l2=0.4, l3=0.4, l4=0.1, dx=1.3, dy=1.1, dz=0.7, m_sc=80.0),
    "pm": dict(l2=0.6, l3=0.0, l4=0.0, dx=1.5, dy=1.8, dz=1.3, m_sc=81.0),
}


@dataclass(frozen=True, kw_only=True)
class SpaceExperimentConfig:
    """Budget of the space-robot experiment; variants by ``dataclasses.replace``."""

    preset: str = "medium"
    """``"medium"`` or ``"thesis"`` (:data:`SPACE_PRESETS`)."""

    seeds: int = 3
    """Independent runs per (mission, method)."""

    tiny: bool = False
    """A seconds-long smoke budget (8-step episodes, every stage and output)."""

    iterations: int = 80
    """Learning iterations per run; every sub-mission of both robots gets this many rollouts of
    ``num_envs x num_steps_per_env`` env steps (the same env-step budget for ORCHID and
    Ta-DAH + PPO)."""

    eval_episodes: int = 100
    """Episodes per sub-mission of every evaluation (table 5.4: averages of 100 episodes)."""

    mission_robots: int = 16
    """Robots flying the whole mission (state carried) per run, with the policies and with
    the oracle."""

    design_samples: int | None = 2048
    """ORCHID's J_v over this many random transitions of each 8192-step rollout
    (:class:`~warp_spacebot.training.orchid.OrchidPPO`; the thesis's rollouts were 2500
    steps); ``None``: all of them. It halves the ORCHID iteration's time."""

    curriculum: bool = True
    """Train with the start-radius curriculum (as ``spacebot train``); evaluations never use
    it. The thesis preset trains without ("without any additional aids", sec. 5.2.7)."""

    physics_gradient_only: bool = False
    """ORCHID's J_v through the re-simulated physics alone, the critic's design input detached
    (``critic_design_gradient=False``, ``spacebot orchid --physics-gradient-only``): the
    issue-15 check of how much of the design's motion the critic's slope causes. Ta-DAH + PPO
    runs are unaffected (the field still keeps such an experiment in its own folder)."""

    missions: tuple[str, ...] = MISSION_TASK_NAMES
    """Missions of table 5.4."""

    def __post_init__(self) -> None:
        check_field(self, "preset", self.preset in SPACE_PRESETS, str(SPACE_PRESETS))
        for name in ("seeds", "iterations", "eval_episodes", "mission_robots"):
            v = getattr(self, name)
            check_field(self, name, isinstance(v, int) and v >= 1, "an int >= 1")
        v = self.design_samples
        check_field(
            self,
            "design_samples",
            v is None or (isinstance(v, int) and v >= 1),
            "None or an int >= 1",
        )
        bad = [m for m in self.missions if m not in MISSION_TASK_NAMES]
        check_field(
            self, "missions", bool(self.missions) and not bad, f"a subset of {MISSION_TASK_NAMES}"
        )
        check_field(
            self, "physics_gradient_only", isinstance(self.physics_gradient_only, bool), "a bool"
        )

    @property
    def mission_preset(self) -> str:
        """The :data:`~warp_spacebot.training.orchid.mission.MISSION_PRESETS` key of the runs'
        PPO config and env settings."""
        return "tiny" if self.tiny else ("thesis" if self.preset == "thesis" else "quick")

    def budget(self) -> dict[str, Any]:
        """The fields that make two runs of a job comparable (not ``seeds``), with the ORCHID
        rule the jobs train with (:func:`~warp_spacebot.training.experiments.orchid_config.
        design_rule` of the runs' mission config: critic input, design step, J_vd's
        weighting): a folder made under another rule, or before the rule was recorded, is
        refused rather than its finished jobs reused."""
        from warp_spacebot.training.experiments.orchid_config import design_rule
        from warp_spacebot.training.orchid.mission import mission_orchid_config

        d = dataclasses.asdict(self)
        d.pop("seeds")
        d.pop("missions")
        if not d["physics_gradient_only"]:  # the rule below records it as well
            d.pop("physics_gradient_only")
        cfg = mission_orchid_config(  # as space_jobs._mission_cfg builds the jobs' configs
            self.missions[0],
            self.mission_preset,
            design_samples=self.design_samples,
            critic_design_gradient=not self.physics_gradient_only,
        )
        d["orchid_rule"] = design_rule(cfg)
        return d


def space_experiment_config(
    preset: str = "medium", *, seeds: int | None = None, tiny: bool = False, **overrides: Any
) -> SpaceExperimentConfig:
    """The space-robot experiment budget of a preset.

    ``medium``: 3 seeds x 3 missions x 2 robots, 80 iterations of 256 x 32 steps per
    sub-mission (0.66 M env steps each, 2.6 M per run), the registry's sub-missions trained
    with the start curriculum, ORCHID's J_v on 2048 transitions per rollout, 100 evaluation
    episodes per sub-mission and 16 whole-mission robots. Measured on the 2-core machine
    with ``--workers 2`` (``results/space-medium``): an ORCHID run trains in 825-1030 s (an
    iteration about 10.5 s with two runs at a time, 9.8 s alone, 17.5 s with J_v on all
    8192 transitions: the re-simulation through the differentiable simulator and its
    backward pass), a Ta-DAH + PPO run in 509-782 s, and each run's evaluations take about
    2.5-3 min (PM's about 7 min: its whole missions' 300 s relocation with the payload, routed
    round the hub). Inner and outer BP (12 runs) took 97 min, so all three missions take
    about 2.5 h; the sub-missions are not learned at this budget (relocate at most, 9-27 %).

    ``thesis``: the thesis env and sec. 5.1.6's budget (4000 updates of 25 x 100 steps per
    sub-mission, J_v on the whole rollout), no curriculum, 100 evaluation episodes and 100
    whole-mission robots; 3 seeds (the thesis does not say how many runs table 5.4
    averages). Days of one core per run: a cluster's budget.

    Args:
        preset: ``"medium"`` or ``"thesis"``.
        seeds: Seeds (default 3).
        tiny: Seconds-long smoke budget (1 seed, 1 iteration, 2 episodes, 2 robots, J_v on
            8 transitions).
        **overrides: Other :class:`SpaceExperimentConfig` fields.
    """
    if preset not in SPACE_PRESETS:
        raise ValueError(f"preset={preset!r}; allowed: {SPACE_PRESETS}")
    if preset == "thesis":
        base: dict[str, Any] = dict(
            iterations=4000, mission_robots=100, curriculum=False, design_samples=None
        )
    else:
        base = dict(iterations=80)
    if tiny:
        base.update(seeds=1, iterations=1, eval_episodes=2, mission_robots=2, design_samples=8)
    if seeds is not None:
        base["seeds"] = seeds
    return SpaceExperimentConfig(preset=preset, tiny=tiny, **{**base, **overrides})


def space_settings(missions: tuple[str, ...] = MISSION_TASK_NAMES) -> list[str]:
    """Every setting id ``"<mission>.<method>"`` of ``missions``."""
    return [f"{m}.{method}" for m in missions for method in SPACE_METHODS]
