"""The HARL experiment's budget and settings (sec. 6.2): algorithms, presets, table 6.1 / 6.5.

:data:`HARL_ALGOS` and their labels, :class:`HarlExperimentConfig` with its presets
(:func:`harl_experiment_config`, :data:`QUICK_HARL_OVERRIDES`), and the settings of table 6.1
(cart-pole, BipedalWalker, failure modes) and 6.5 (the space robot, centred on the env's
nominal design or on a hard-gated ORCHID mission run, :func:`orchid_runs_by_mission`) as
:class:`HarlSetting` objects (:func:`harl_settings`, :func:`harl_setting_names`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from warp_spacebot.envs.bipedal_walker import morphology
from warp_spacebot.missions.names import mission_name
from warp_spacebot.training.experiments.common import PRESETS
from warp_spacebot.training.harl.settings import VARY
from warp_spacebot.validation import check_field

__all__ = [
    "HARL_ALGOS",
    "ALGO_LABELS",
    "HarlExperimentConfig",
    "QUICK_HARL_OVERRIDES",
    "harl_experiment_config",
    "HarlSetting",
    "harl_setting_names",
    "orchid_runs_by_mission",
    "harl_settings",
    "QUICK_HARL_SETTINGS",
]

#: Algorithms of ch. 6, in the thesis's column order.
HARL_ALGOS = ("ppo", "hcp", "hcp-a", "harl", "harl-a")

ALGO_LABELS = {"ppo": "PPO", "hcp": "HCP", "hcp-a": "HCP-A", "harl": "HARL", "harl-a": "HARL-A"}


@dataclass(frozen=True, kw_only=True)
class HarlExperimentConfig:
    """Budget of the HARL experiment (sec. 6.2); variants by ``dataclasses.replace``."""

    preset: str = "quick"
    """``"quick"`` or ``"thesis"`` (:func:`~warp_spacebot.training.harl.harl_config`)."""

    seeds: int = 2
    """Independent runs per (setting, algo) (thesis: 3)."""

    tiny: bool = False
    """Seconds-long smoke budget (:data:`~warp_spacebot.training.harl.TINY_HARL`)."""

    algos: tuple[str, ...] = HARL_ALGOS
    """Algorithms run in every setting."""

    overrides: Mapping[str, Any] = field(default_factory=dict)
    """:class:`~warp_spacebot.training.harl.HarlConfig` fields applied to every run on top of
    the preset (budget only: the settings set task and morphology)."""

    orchid_runs: tuple[str, ...] = ()
    """Hard-gated ORCHID mission run folders, at most one per mission (``--orchid-run``): the
    space-robot settings of a mission with a run are centred on its final design and use its
    sub-mission policies as the frozen experts (sec. 6.2.7; no expert is trained for them);
    the space-robot settings of the other missions are skipped. Empty: the env's nominal
    (Ta-DAH) design is the centre and the expert is PPO trained there."""

    def __post_init__(self) -> None:
        check_field(
            self,
            "orchid_runs",
            isinstance(self.orchid_runs, tuple)
            and all(isinstance(r, str) and r for r in self.orchid_runs),
            "a tuple of mission run folders",
        )
        check_field(self, "preset", self.preset in PRESETS, str(PRESETS))
        check_field(self, "seeds", isinstance(self.seeds, int) and self.seeds >= 1, "an int >= 1")
        bad = [a for a in self.algos if a not in HARL_ALGOS]
        check_field(self, "algos", bool(self.algos) and not bad, f"a subset of {HARL_ALGOS}")
        fixed = {
            "task",
            "algo",
            "columns",
            "low",
            "high",
            "failure_modes",
            "seed",
            "expert_checkpoint",
        }
        check_field(
            self,
            "overrides",
            not (set(self.overrides) & fixed),
            f"budget fields only (not {sorted(fixed)})",
        )

    def budget(self) -> dict[str, Any]:
        """The fields that make two runs of a job comparable (not ``seeds``/``algos``);
        ``orchid_runs`` only where given (folders of earlier versions stay comparable)."""
        out = {"preset": self.preset, "tiny": self.tiny, "overrides": dict(self.overrides)}
        if self.orchid_runs:
            out["orchid_runs"] = [os.path.abspath(r) for r in self.orchid_runs]
        return out


#: The quick experiment's budget on top of harl_config's quick preset: 10 outer updates of 5
#: PPO iterations of 2048 steps (1e5 policy steps; harl_config's quick has 100 iterations)
#: and F = 5 learning-potential pairs of 1 iteration per adversary update (harl_config's
#: quick HARL-A takes ~140 s a run; this one ~15 s on an idle core, HARL ~6 s).
QUICK_HARL_OVERRIDES: dict[str, Any] = {
    "system_updates": 10,
    "policy_iterations": 5,
    "adversary_pairs": 5,
    "lp_iterations": 1,
    "eval_designs": 64,
}


def harl_experiment_config(
    preset: str = "quick", *, seeds: int | None = None, tiny: bool = False, **fields: Any
) -> HarlExperimentConfig:
    """The HARL experiment budget of a preset.

    ``quick``: 2 seeds, :data:`QUICK_HARL_OVERRIDES`. ``thesis``: 3 seeds and harl_config's
    thesis preset (about 1e6 policy steps, F = 15, n = 64, 500 test morphologies).
    """
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r}; allowed: {PRESETS}")
    over = dict(QUICK_HARL_OVERRIDES) if preset == "quick" else {}
    base: dict[str, Any] = {"seeds": 3 if preset == "thesis" else 2, "overrides": over}
    if seeds is not None:
        base["seeds"] = seeds
    if "overrides" in fields:
        base["overrides"] = {**over, **dict(fields.pop("overrides"))}
    return HarlExperimentConfig(preset=preset, tiny=tiny, **{**base, **fields})


@dataclass(frozen=True)
class HarlSetting:
    """One experiment of table 6.1 / 6.5.

    Attributes:
        name: Setting id (job keys, ``--only``).
        label: Table row label, e.g. ``"Cart Pole / Pole / C"``.
        table: ``"morphology"`` (tables 6.2, 6.3), ``"failure"`` (6.4) or ``"space"`` (6.5).
        overrides: :class:`~warp_spacebot.training.harl.HarlConfig` fields (task, columns,
            low, high, failure_modes, ...).
    """

    name: str
    label: str
    table: str
    overrides: Mapping[str, Any]

    @property
    def one_d(self) -> bool:
        """A 1-D morphology (figs. 6.4-6.6 are drawn for these)."""
        return (
            not self.overrides.get("failure_modes", False)
            and len(self.overrides.get("columns", (1,))) == 1
        )


_CARTPOLE_TASK = "CartPoleSameMaterial-Thesis-v0"
_BIPEDAL_TASK = "BipedalWalker-v3"


def _space_robot_tasks() -> dict[str, str]:
    """``{setting name: task}`` of table 6.5, one per registered
    ``space-robot/<mission>/<sub-mission>`` task of the four sub-missions (not their
    variants, e.g. the ``-arm`` tasks)."""
    from warp_spacebot.envs import names
    from warp_spacebot.envs.space_robot.task import SUB_MISSION_KEYS

    out = {}
    for task in names():
        parts = task.split("/")
        if len(parts) == 3 and parts[0] == "space-robot" and parts[2] in SUB_MISSION_KEYS:
            out[f"space-{parts[1]}-{parts[2]}"] = task
    return out


def _space_robot_setting(
    name: str, task: str, preset: str, orchid_run: str | None = None
) -> HarlSetting:
    """Table 6.5's setting from ``harl.space_robot_setting`` (centre: the env's nominal design,
    or with ``orchid_run`` the ORCHID run's final design, its sub-mission policy the expert;
    +-2 %), scored on 500 test morphologies at every preset (the quick preset's 64 are for
    the cheap tables; table 6.5 reports success rates, which need the larger set)."""
    from warp_spacebot.training.harl import space_robot_setting

    over = dict(space_robot_setting(task=task, quick=preset == "quick", orchid_run=orchid_run))
    over.setdefault("task", task)
    over["eval_designs"] = 500
    _, mission, sub = task.split("/")
    return HarlSetting(name, f"Space robot / {mission} / {sub}", "space", over)


def harl_setting_names() -> list[str]:
    """Every setting name (cheap: nothing is built)."""
    names = list(_CHEAP_SETTINGS)
    names += [f"bipedal-{w}-{r}" for w in ("whole", "individual") for r in "ABC"]
    names.append("bipedal-failure")
    names += list(_space_robot_tasks())
    return names


_CHEAP_SETTINGS = ("cartpole-pole", "cartpole-2d", "cartpole-failure")


def orchid_runs_by_mission(runs: Iterable[str]) -> dict[str, str]:
    """``{mission: run folder}`` of hard-gated ORCHID mission runs (their ``config.json``'s
    ``mission``, hyphenated); ``ValueError`` for a folder that is not one, or two runs of
    one mission."""
    out: dict[str, str] = {}
    for run in runs:
        path = os.path.join(run, "config.json")
        conf = None
        if os.path.isfile(path):
            with open(path) as f:
                conf = json.load(f)
        if not isinstance(conf, dict) or "mission_orchid" not in conf or "mission" not in conf:
            raise ValueError(
                f"--orchid-run {run!r} is not a hard-gated ORCHID mission run "
                "folder; allowed: the out_dir of train_mission_orchid (spacebot "
                "orchid --task space-robot/<mission>), with config.json and "
                "checkpoint.pt"
            )
        mission = mission_name(conf["mission"])
        if mission in out:
            raise ValueError(
                f"--orchid-run {out[mission]!r} and {run!r} are both {mission!r} "
                "runs; allowed: one run per mission"
            )
        out[mission] = os.path.abspath(run)
    return out


def _bipedal_ranges(dim: int, rng: str) -> dict[str, tuple]:
    """``columns``, ``low``, ``high`` of the Bipedal Walker morphology ``(dim, rng)``
    (:func:`~warp_spacebot.envs.bipedal_walker.morphology`) as plain ints and floats."""
    cols, lo, hi = morphology(dim, rng)
    return {
        "columns": tuple(int(c) for c in cols),
        "low": tuple(float(x) for x in lo),
        "high": tuple(float(x) for x in hi),
    }


def harl_settings(
    preset: str = "quick", names: Iterable[str] | None = None, orchid_runs: Sequence[str] = ()
) -> tuple[dict[str, HarlSetting], dict[str, str]]:
    """The settings ``names`` (default: all of :func:`harl_setting_names`) and, per
    unavailable group or setting, the reason it is skipped. With ``orchid_runs``
    (:attr:`HarlExperimentConfig.orchid_runs`) the space-robot settings are ORCHID-centred.

    Returns:
        ``({name: HarlSetting}, {group or name: reason})``.
    """
    every, skipped = harl_setting_names(), {}
    wanted = every if names is None else [n for n in every if n in set(names)]
    s: dict[str, HarlSetting] = {}
    for name, vary, label in (
        ("cartpole-pole", "pole", "Cart Pole / Pole / C"),
        ("cartpole-2d", "cart-pole", "Cart Pole / Cart, Pole / C"),
    ):
        cols, lo, hi = VARY[vary]
        s[name] = HarlSetting(
            name,
            label,
            "morphology",
            {"task": _CARTPOLE_TASK, "columns": cols, "low": lo, "high": hi},
        )
    s["cartpole-failure"] = HarlSetting(
        "cartpole-failure", "Cart Pole", "failure", {"task": _CARTPOLE_TASK, "failure_modes": True}
    )
    for dim, word in ((1, "whole"), (8, "individual")):
        for rng in ("A", "B", "C"):
            name = f"bipedal-{word}-{rng}"
            s[name] = HarlSetting(
                name,
                f"Bipedal Walker / {word.capitalize()} / {rng}",
                "morphology",
                {"task": _BIPEDAL_TASK, **_bipedal_ranges(dim, rng)},
            )
    s["bipedal-failure"] = HarlSetting(
        "bipedal-failure",
        "Bipedal Walker",
        "failure",
        {"task": _BIPEDAL_TASK, "failure_modes": True, **_bipedal_ranges(1, "C")},
    )
    space = _space_robot_tasks()
    by_mission = orchid_runs_by_mission(orchid_runs)
    for name, task in space.items():
        if name in wanted:
            mission = task.split("/")[1]
            if by_mission and mission not in by_mission:
                skipped[name] = (
                    f"no --orchid-run of the {mission} mission (given: {sorted(by_mission)})"
                )
                continue
            try:
                s[name] = _space_robot_setting(name, task, preset, by_mission.get(mission))
            except Exception as exc:  # noqa: BLE001 - reported as a skipped setting
                skipped[name] = f"space_robot_setting({task!r}) failed: {exc}"
    return {n: s[n] for n in wanted if n in s}, skipped


#: Settings run by default by the quick preset (the others via ``--only``).
QUICK_HARL_SETTINGS = ("cartpole-pole", "cartpole-2d", "cartpole-failure")
