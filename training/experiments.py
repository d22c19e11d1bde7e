"""The thesis experiments: ORCHID (sec. 5.2) and HARL (sec. 6.2), from runs to tables and figures.

``spacebot experiment orchid`` (tables 5.1-5.4, figs. 5.4-5.5) runs, for every classic task of
sec. 5.2 and every seed, one job per method:

* ``orchid-k1`` ... ``orchid-k10``, ``orchid-episode``: ORCHID with the PPO controller and
  gradient horizon k (sec. 5.2.3; ``orchid-k1`` is "ORCHID" in tables 5.2-5.3);
  ``orchid-k1`` with ``control="pid"``: ORCHID-PID (algorithm 2) on CartPole and Pendulum;
* ``ppo``: PPO on the initial design alone (the controller without design updates, sec. 5.2.5);
* ``grid``, ``random``, ``cmaes``: the design searches of sec. 5.2.2
  (:func:`~warp_spacebot.training.baselines.run_baseline`), with a PPO inner loop and, where
  ORCHID-PID runs, with a PID inner loop too ("the same baselines are used for the PPO and
  PID control options"); their results fill the PID rows of tables 5.2-5.3 and fig. 5.5;
* table 5.4 (space robot): one job per (mission, seed) through
  ``warp_spacebot.training.orchid_mission.compare_mission`` (ORCHID design vs the Ta-DAH robot).

``spacebot experiment harl`` (tables 6.2-6.5, figs. 6.4-6.6) runs, per setting of table 6.1
(cart-pole pole length, cart-pole cart mass and pole length, failure modes, BipedalWalker 1-D
and 8-D over ranges A/B/C, the space robot at +-2 %), every algorithm of
:data:`~warp_spacebot.training.harl.ALGOS` and every seed through
:func:`~warp_spacebot.training.harl.run_harl`. One frozen expert per task (and budget) is
trained first and shared by all runs on that task, as in sec. 6.2.1 ("the same expert network
is used for all experiments"). With ``orchid_runs`` (``--orchid-run DIR``, one hard-gated ORCHID
mission run per mission) the space-robot settings are centred on the run's final design and
use its sub-mission policies as the experts (sec. 6.2.7), with the run's env settings; without,
their centre is the env's nominal design and their expert is trained there.

Layout of an experiment folder ``out``::

    experiment.json        resolved experiment config, the planned jobs, skipped settings
    jobs/<key>.json        each finished job's result (run_jobs: a rerun skips these)
    runs/<key>/            each run's own config, tensorboard logs, checkpoints, console.log
    report.json, report.md the aggregated tables (every finished job in jobs/)
    *.png                  the figures

Every job is a :class:`~warp_spacebot.training.parallel.Job` of a module-level function of this
module (``orchid_job``, ``ppo_job``, ``baseline_job``, ``mission_job``, ``expert_job``,
``harl_job``) returning a JSON-able dict that names its setting (``system``/``control``/
``method`` or ``setting``/``algo``) and ``seed``, so the aggregation works on the job files
alone. The aggregation functions (:func:`aggregate_orchid`, :func:`aggregate_harl`, the
Markdown and plot functions) take lists of such dicts and are usable on their own.

Numbers in tables are the mean and the sample standard deviation (``ddof=1``; 0 for a single
run) over seeds.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fnmatch
import glob
import hashlib
import json
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from warp_spacebot.config_io import json_default_repr, to_jsonable
from warp_spacebot.envs.bipedal_walker import morphology
from warp_spacebot.io import atomic_path, write_json, write_text
from warp_spacebot.missions.names import MISSION_TASK_NAMES, mission_name
from warp_spacebot.training.harl import expert_ppo_config
from warp_spacebot.training.harl_settings import VARY
from warp_spacebot.training.parallel import Job, JobError, run_jobs
from warp_spacebot.validation import check_field

__all__ = [
    "HORIZONS",
    "ORCHID_SYSTEMS",
    "ORCHID_METHODS",
    "HARL_ALGOS",
    "MISSIONS",
    "OrchidExperimentConfig",
    "HarlExperimentConfig",
    "HarlSetting",
    "orchid_experiment_config",
    "harl_experiment_config",
    "orchid_settings",
    "harl_settings",
    "harl_setting_names",
    "select",
    "plan_orchid",
    "plan_harl",
    "run_orchid_experiment",
    "run_harl_experiment",
    "orchid_job",
    "ppo_job",
    "baseline_job",
    "mission_job",
    "expert_job",
    "harl_job",
    "summarise",
    "aggregate_orchid",
    "orchid_markdown",
    "plot_orchid",
    "aggregate_harl",
    "harl_markdown",
    "plot_harl",
    "load_results",
]

_THIS = __name__

#: Gradient horizons k of sec. 5.2.3 (fig. 5.4, table 5.1).
HORIZONS: tuple[int | str, ...] = (1, 3, 5, 10, "episode")

#: Classic systems of sec. 5.2.1: id -> (table label, {controller: registered task}). CartPole
#: uses the thesis variant (1000 steps, +-15 deg); its PID controller needs the continuous-force
#: twin. MountainCar is the continuous one ("a negative reward for all engine output").
ORCHID_SYSTEMS: dict[str, tuple[str, dict[str, str]]] = {
    "cartpole": ("Cart Pole", {"ppo": "CartPole-Thesis-v0", "pid": "CartPoleContinuous-Thesis-v0"}),
    "pendulum": ("Pendulum", {"ppo": "Pendulum-v1", "pid": "Pendulum-v1"}),
    "mountaincar": ("Mountain Car", {"ppo": "MountainCarContinuous-v0"}),
}


def _horizon_method(k: int | str) -> str:
    return f"orchid-k{k}" if k != "episode" else "orchid-episode"


#: Methods per controller. With the PID controller: ORCHID-PID (k = 1) and the three design
#: searches with a PID inner loop (sec. 5.2.2; table 5.2 has no PID-alone column).
ORCHID_METHODS: dict[str, tuple[str, ...]] = {
    "ppo": (*(_horizon_method(k) for k in HORIZONS), "ppo", "grid", "random", "cmaes"),
    "pid": ("orchid-k1", "grid", "random", "cmaes"),
}

#: Table labels of the methods.
METHOD_LABELS = {
    **{_horizon_method(k): f"ORCHID k={k}" for k in HORIZONS},
    "orchid-k1": "ORCHID",
    "orchid-episode": "ORCHID k=episode",
    "ppo": "PPO (initial design)",
    "grid": "Grid Search",
    "random": "RS",
    "cmaes": "CMA-ES",
}

#: Missions of table 5.4.
MISSIONS = MISSION_TASK_NAMES

#: Algorithms of ch. 6, in the thesis's column order.
HARL_ALGOS = ("ppo", "hcp", "hcp-a", "harl", "harl-a")

ALGO_LABELS = {"ppo": "PPO", "hcp": "HCP", "hcp-a": "HCP-A", "harl": "HARL", "harl-a": "HARL-A"}


# ---------------------------------------------------------------------------------------------
# Small helpers
# ---------------------------------------------------------------------------------------------


def _slug(text: str) -> str:
    """A job-key-safe version of ``text`` (task names contain ``/``)."""
    return re.sub(r"[^A-Za-z0-9_.=+-]+", "-", text).strip("-.")


def _fingerprint(data: Any) -> str:
    return hashlib.sha1(json.dumps(data, sort_keys=True, default=repr).encode()).hexdigest()[:8]


def _run_dir(out_root: str, key: str) -> str:
    return os.path.join(out_root, "runs", key)


@contextlib.contextmanager
def _console_log(run_dir: str):
    """Send the run's console output to ``run_dir/console.log``: rsl_rl prints every
    iteration, and the runs' own tqdm bars (stderr) would garble the experiment's bar.

    A streamed log, not a result: it is written as the run goes so that a long run can be
    followed with ``tail -f``; results go through atomic writes.
    """
    os.makedirs(run_dir, exist_ok=True)
    with (
        open(os.path.join(run_dir, "console.log"), "w") as f,
        contextlib.redirect_stdout(f),
        contextlib.redirect_stderr(f),
    ):
        yield


def _torch_one_thread() -> None:
    import torch

    torch.set_num_threads(1)


# ---------------------------------------------------------------------------------------------
# Configs
# ---------------------------------------------------------------------------------------------

PRESETS = ("quick", "thesis")


@dataclass(frozen=True, kw_only=True)
class OrchidExperimentConfig:
    """Budget of the ORCHID experiment (sec. 5.2); variants by ``dataclasses.replace``."""

    preset: str = "quick"
    """``"quick"`` (minutes on 2 cores) or ``"thesis"`` (sec. 5.1.6, 5.2.2)."""

    seeds: int = 2
    """Independent runs per (task, method) (thesis: 10)."""

    tiny: bool = False
    """A seconds-long smoke budget (every stage, no learning to speak of)."""

    iterations: int | None = None
    """ORCHID and PPO-alone learning iterations (None: the ORCHID preset's ``max_iterations``,
    thesis o = 4000 updates of p = 2500 steps)."""

    horizons: tuple[int | str, ...] = HORIZONS
    """Gradient horizons k run with the PPO controller [steps]."""

    baseline_trials: int = 4
    """Designs per random / CMA-ES search (thesis: 20)."""

    baseline_inner_iterations: int = 8
    """PPO iterations per baseline trial (thesis: 1e6 steps = 400 iterations of 2500)."""

    grid_designs: int = 4
    """About this many grid-search designs per search: ``round(grid_designs ** (1 / D))``
    points per entry (thesis: 10 runs; 3 x 3 in 2-D, 10 in 1-D)."""

    starts: str = "grid"
    """ORCHID's (and PPO-alone's) initial design of seed ``s``: ``"grid"`` = grid design
    ``s mod n`` (sec. 5.2.2: "the designs used in the grid search are used as the starting
    points for the runs with ORCHID"), ``"init"`` = the design space's ``init``."""

    eval_envs: int = 16
    """Evaluation episodes of each final policy (and of each baseline trial)."""

    missions: tuple[str, ...] = MISSIONS
    """Space-robot missions of table 5.4."""

    def __post_init__(self) -> None:
        check_field(self, "preset", self.preset in PRESETS, str(PRESETS))
        for name in (
            "seeds",
            "baseline_trials",
            "baseline_inner_iterations",
            "grid_designs",
            "eval_envs",
        ):
            v = getattr(self, name)
            check_field(self, name, isinstance(v, int) and v >= 1, "an int >= 1")
        v = self.iterations
        check_field(
            self, "iterations", v is None or (isinstance(v, int) and v >= 1), "None or an int >= 1"
        )
        bad = [k for k in self.horizons if k not in HORIZONS]
        check_field(self, "horizons", bool(self.horizons) and not bad, f"a subset of {HORIZONS}")
        check_field(self, "starts", self.starts in ("grid", "init"), "'grid' or 'init'")
        bad = [m for m in self.missions if m not in MISSIONS]
        check_field(self, "missions", not bad, f"a subset of {MISSIONS}")

    def budget(self) -> dict[str, Any]:
        """The fields that make two runs of a job comparable (not ``seeds``)."""
        d = dataclasses.asdict(self)
        d.pop("seeds")
        return d


def orchid_experiment_config(
    preset: str = "quick", *, seeds: int | None = None, tiny: bool = False, **overrides: Any
) -> OrchidExperimentConfig:
    """The ORCHID experiment budget of a preset.

    ``quick``: 2 seeds; ORCHID/PPO 30 iterations of 32 x 64 steps (61k steps), baselines 4
    designs x 8 iterations (65k steps), grid 4 designs (2 x 2 in 2-D). ``thesis``: 10 seeds;
    4000 iterations of 25 x 100 steps (1e7 steps), baselines 20 designs x 400 iterations (1e6
    steps each), grid about 10 designs, 100 evaluation episodes. The baselines' budget is the
    same for the PPO and the PID inner loop (and ORCHID-PID's is ORCHID's).

    Args:
        preset: ``"quick"`` or ``"thesis"``.
        seeds: Seeds (default: the preset's).
        tiny: Seconds-long smoke budget.
        **overrides: Other :class:`OrchidExperimentConfig` fields.
    """
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r}; allowed: {PRESETS}")
    if preset == "thesis":
        base = dict(
            seeds=10,
            baseline_trials=20,
            baseline_inner_iterations=400,
            grid_designs=10,
            eval_envs=100,
        )
    else:
        base = dict(
            seeds=2,
            iterations=30,
            baseline_trials=4,
            baseline_inner_iterations=8,
            grid_designs=4,
            eval_envs=16,
        )
    if tiny:
        base.update(
            iterations=2,
            baseline_trials=2,
            baseline_inner_iterations=1,
            grid_designs=1,
            eval_envs=2,
        )
    if seeds is not None:
        base["seeds"] = seeds
    return OrchidExperimentConfig(preset=preset, tiny=tiny, **{**base, **overrides})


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


# ---------------------------------------------------------------------------------------------
# Settings and selection
# ---------------------------------------------------------------------------------------------


def orchid_settings() -> list[str]:
    """Every ORCHID setting id ``"<system>.<control>.<method>"`` (without missions)."""
    return [
        f"{s}.{c}.{m}"
        for s, (_, tasks) in ORCHID_SYSTEMS.items()
        for c in tasks
        for m in ORCHID_METHODS[c]
    ]


def select(ids: Sequence[str], only: Sequence[str] | None) -> list[str]:
    """The ids that ``only`` selects (all of them for ``None``).

    A token selects an id when it equals the id, equals one of its ``.``-separated parts
    (``cartpole``, ``pid``, ``orchid-k1``, ``harl-a``, ``cartpole-pole``), is the first part's
    ``-``-separated prefix (``bipedal`` for ``bipedal-whole-A.*``, ``space`` for
    ``space-pm-grasp.*``), or matches it as a shell pattern (``cartpole.ppo.orchid-*``). A token
    that selects nothing is an error.
    """
    if not only:
        return list(ids)
    chosen: set[str] = set()
    for token in only:
        hit = [
            i
            for i in ids
            if token == i
            or token in i.split(".")
            or i.split(".")[0].startswith(token + "-")
            or fnmatch.fnmatchcase(i, token)
        ]
        if not hit:
            raise ValueError(f"--only {token!r} selects nothing; known settings: {list(ids)}")
        chosen.update(hit)
    return [i for i in ids if i in chosen]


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
    ``space-robot/<mission>/<sub-mission>`` task."""
    from warp_spacebot.envs import names

    out = {}
    for task in names():
        parts = task.split("/")
        if len(parts) == 3 and parts[0] == "space-robot":
            out[f"space-{parts[1]}-{parts[2]}"] = task
    return out


def _space_robot_setting(
    name: str, task: str, preset: str, orchid_run: str | None = None
) -> HarlSetting:
    """Table 6.5's setting from ``harl.space_robot_setting`` (centre: the env's nominal design,
    or with ``orchid_run`` the ORCHID run's final design, its sub-mission policy the expert;
    +-2 %)."""
    from warp_spacebot.training.harl import space_robot_setting

    over = dict(space_robot_setting(task=task, quick=preset == "quick", orchid_run=orchid_run))
    over.setdefault("task", task)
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
    cols, lo, hi = VARY["pole"]
    s["cartpole-pole"] = HarlSetting(
        "cartpole-pole",
        "Cart Pole / Pole / C",
        "morphology",
        {"task": _CARTPOLE_TASK, "columns": cols, "low": lo, "high": hi},
    )
    cols, lo, hi = VARY["cart-pole"]
    s["cartpole-2d"] = HarlSetting(
        "cartpole-2d",
        "Cart Pole / Cart, Pole / C",
        "morphology",
        {"task": _CARTPOLE_TASK, "columns": cols, "low": lo, "high": hi},
    )
    s["cartpole-failure"] = HarlSetting(
        "cartpole-failure", "Cart Pole", "failure", {"task": _CARTPOLE_TASK, "failure_modes": True}
    )
    for dim, word in ((1, "whole"), (8, "individual")):
        for rng in ("A", "B", "C"):
            cols, lo, hi = morphology(dim, rng)
            name = f"bipedal-{word}-{rng}"
            s[name] = HarlSetting(
                name,
                f"Bipedal Walker / {word.capitalize()} / {rng}",
                "morphology",
                {
                    "task": _BIPEDAL_TASK,
                    "columns": tuple(int(c) for c in cols),
                    "low": tuple(float(x) for x in lo),
                    "high": tuple(float(x) for x in hi),
                },
            )
    cols, lo, hi = morphology(1, "C")
    s["bipedal-failure"] = HarlSetting(
        "bipedal-failure",
        "Bipedal Walker",
        "failure",
        {
            "task": _BIPEDAL_TASK,
            "failure_modes": True,
            "columns": tuple(int(c) for c in cols),
            "low": tuple(float(x) for x in lo),
            "high": tuple(float(x) for x in hi),
        },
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


# ---------------------------------------------------------------------------------------------
# ORCHID jobs
# ---------------------------------------------------------------------------------------------


def _grid_points(dim: int, designs: int) -> int:
    return max(1, round(designs ** (1.0 / dim)))


def _grid_designs(space, points: int, unbounded_high: float = 40.0) -> list[dict[str, float]]:
    """The baseline grid (interior points, as :func:`run_baseline`'s ``grid``), in its order."""
    import itertools

    from warp_spacebot.training.baselines import search_box

    low, high = search_box(space, unbounded_high)
    axes = [lo + (hi - lo) * (np.arange(points) + 0.5) / points for lo, hi in zip(low, high)]
    return [dict(zip(space.names, map(float, d))) for d in itertools.product(*axes)]


def _start_design(task: str, starts: str, seed: int, grid_designs: int) -> dict[str, float]:
    """The initial design of seed ``seed`` (``OrchidExperimentConfig.starts``)."""
    from warp_spacebot.training.design_space import design_space_for

    space = design_space_for(task)
    if starts == "init":
        return {e.name: float(e.init) for e in space.entries}
    grid = _grid_designs(space, _grid_points(len(space.entries), grid_designs))
    return grid[seed % len(grid)]


def _tiny_ppo(ppo):
    from warp_spacebot.training.ppo import TINY

    return dataclasses.replace(ppo, **{k: v for k, v in TINY.items() if k != "max_iterations"})


def _orchid_cfg(
    task: str,
    controller: str,
    horizon,
    seed: int,
    preset: str,
    tiny: bool,
    start: Mapping[str, float],
):
    from warp_spacebot.training.orchid import orchid_config

    cfg = orchid_config(task, preset, horizon=horizon, controller=controller)
    ppo = _tiny_ppo(cfg.ppo) if tiny else cfg.ppo
    space = cfg.resolved_design_space()
    entries = tuple(dataclasses.replace(e, init=float(start[e.name])) for e in space.entries)
    return dataclasses.replace(
        cfg,
        ppo=dataclasses.replace(ppo, seed=seed),
        design_space=dataclasses.replace(space, entries=entries),
    )


def _ident(system: str, control: str, method: str, task: str, seed: int) -> dict[str, Any]:
    return {
        "experiment": "orchid",
        "system": system,
        "control": control,
        "method": method,
        "task": task,
        "seed": seed,
    }


def orchid_job(
    *,
    system: str,
    control: str,
    method: str,
    task: str,
    horizon: int | str,
    seed: int,
    preset: str,
    tiny: bool,
    iterations: int | None,
    start: Mapping[str, float],
    eval_envs: int,
    out_root: str,
    key: str,
) -> dict[str, Any]:
    """One ORCHID run (:func:`~warp_spacebot.training.orchid.train_orchid`) into
    ``out_root/runs/key``.

    Returns:
        ``{experiment, system, control, method, task, seed, horizon, run, final_return
        (evaluation mean return with the final design), metrics, initial_design, design,
        design_std {name: value}, seconds (learning wall time [s]), env_steps}``.
    """
    from warp_spacebot.training.orchid import train_orchid

    _torch_one_thread()
    cfg = _orchid_cfg(task, control, horizon, seed, preset, tiny, start)
    run_dir = _run_dir(out_root, key)
    with _console_log(run_dir):
        res = train_orchid(
            cfg, iterations=iterations, out_dir=run_dir, preset=preset, eval_envs=eval_envs
        )
    return {
        **_ident(system, control, method, task, seed),
        "horizon": horizon,
        "run": key,
        "final_return": float(res.metrics["mean_return"]),
        "metrics": res.metrics,
        "initial_design": dict(start),
        "design": res.design,
        "design_std": res.design_std,
        "seconds": res.seconds,
        "env_steps": res.env_steps,
    }


def ppo_job(
    *,
    system: str,
    control: str,
    method: str,
    task: str,
    seed: int,
    preset: str,
    tiny: bool,
    iterations: int | None,
    start: Mapping[str, float],
    eval_envs: int,
    out_root: str,
    key: str,
) -> dict[str, Any]:
    """PPO alone on the initial design ``start`` with ORCHID's PPO budget (same keys as
    :func:`orchid_job`; ``design`` is ``start``, ``design_std`` zeros)."""
    from warp_spacebot.envs.registry import get_task
    from warp_spacebot.training.ppo import evaluate, learn_to, make_runner

    _torch_one_thread()
    spec = get_task(task)
    ocfg = _orchid_cfg(task, "ppo", 1, seed, preset, tiny, start)
    base = spec.make_train_cfg()
    ppo = dataclasses.replace(ocfg.ppo, critic_obs_groups=base.critic_obs_groups)
    iterations = ppo.max_iterations if iterations is None else iterations
    overrides = {k: float(v) for k, v in start.items()}
    run_dir = _run_dir(out_root, key)
    with _console_log(run_dir):  # a killed job resumes from its newest intact checkpoint
        runner = make_runner(task, ppo, log_dir=run_dir, env_overrides=overrides, resume=True)
        learn_to(runner, iterations)
        seconds = runner.train_seconds  # all iterations, resumed ones included
        env = spec.make_env(num_envs=eval_envs, seed=seed + 1, device=ppo.device, **overrides)
        metrics = evaluate(runner.get_inference_policy(), env)
    return {
        **_ident(system, control, method, task, seed),
        "run": key,
        "final_return": float(metrics["mean_return"]),
        "metrics": metrics,
        "initial_design": dict(start),
        "design": dict(overrides),
        "design_std": {k: 0.0 for k in overrides},
        "seconds": seconds,
        "env_steps": iterations * ppo.num_envs * ppo.num_steps_per_env,
    }


def baseline_job(
    *,
    system: str,
    control: str,
    method: str,
    task: str,
    seed: int,
    preset: str,
    tiny: bool,
    inner_iterations: int,
    trials: int,
    points: int,
    eval_envs: int,
    out_root: str,
    key: str,
) -> dict[str, Any]:
    """One design search (:func:`~warp_spacebot.training.baselines.run_baseline`) whose inner
    loop is the controller ``control`` (``"ppo"`` or ``"pid"``) trained with ORCHID's PPO of
    the preset for that controller (without the design critic input: the design is fixed).

    Returns:
        As :func:`orchid_job`; ``final_return`` and ``design`` are the best trial's,
        ``design_std`` is None (a search ends on a point), ``seconds``/``env_steps`` the sums
        over trials, ``trials`` ``[{design, mean_return}]`` (PID: with the trained ``gains``).
    """
    from warp_spacebot.envs.registry import get_task
    from warp_spacebot.training.baselines import BaselineConfig, run_baseline

    _torch_one_thread()
    spec = get_task(task)
    ocfg = _orchid_cfg(task, control, 1, seed, preset, tiny, _start_design(task, "init", 0, 1))
    ppo = dataclasses.replace(ocfg.ppo, critic_obs_groups=spec.make_train_cfg().critic_obs_groups)
    cfg = BaselineConfig(
        task=task,
        method=method,
        controller=control,
        ppo=ppo,
        inner_iterations=inner_iterations,
        trials=trials,
        points=points,
        eval_envs=eval_envs,
        seed=seed,
    )
    run_dir = _run_dir(out_root, key)
    with _console_log(run_dir):  # run_baseline writes (and on a rerun checks) config.json
        rep = run_baseline(cfg, out_dir=run_dir)
    best = rep["best"]
    return {
        **_ident(system, control, method, task, seed),
        "run": key,
        "final_return": float(best["mean_return"]),
        "design": dict(best["design"]),
        "design_std": None,
        "seconds": float(rep["seconds"]),
        "env_steps": int(rep["env_steps"]),
        "trials": [
            {
                "design": t["design"],
                "mean_return": t["mean_return"],
                **({"gains": t["gains"]} if "gains" in t else {}),
            }
            for t in rep["trials"]
        ],
    }


def mission_job(
    *, mission: str, seed: int, preset: str, tiny: bool, out_root: str, key: str
) -> dict[str, Any]:
    """Table 5.4 for one mission: ``compare_mission`` (ORCHID design vs the Ta-DAH robot)."""
    from warp_spacebot.training.orchid_mission import compare_mission

    _torch_one_thread()
    run_dir = _run_dir(out_root, key)
    with _console_log(run_dir):
        scores = compare_mission(
            mission=mission, preset=preset, seed=seed, out_dir=run_dir, tiny=tiny
        )
    return {
        "experiment": "orchid-mission",
        "mission": mission,
        "seed": seed,
        "run": key,
        "scores": json.loads(json.dumps(scores, default=json_default_repr)),
    }


def plan_orchid(
    cfg: OrchidExperimentConfig, out_root: str, only: Sequence[str] | None = None
) -> tuple[list[Job], dict[str, str]]:
    """The jobs of the ORCHID experiment and the skipped parts with their reasons.

    ``only`` (see :func:`select`) chooses settings ``"<system>.<control>.<method>"``; the
    missions of table 5.4 are settings ``"space.mission.<mission>"`` (run by default with the
    thesis preset only; the quick preset runs them with ``only=["space"]``).
    """
    out_root = os.path.abspath(out_root)
    methods_k = {_horizon_method(k) for k in cfg.horizons}
    ids = [
        i
        for i in orchid_settings()
        if not (
            i.split(".")[2].startswith("orchid-")
            and i.split(".")[1] == "ppo"
            and i.split(".")[2] not in methods_k
        )
    ]
    mission_ids = [f"space.mission.{m}" for m in cfg.missions]
    if not only and cfg.preset == "quick":
        mission_ids = []  # table 5.4 trains space robots: with --only space in quick
    chosen = select(ids + mission_ids, only)
    skipped: dict[str, str] = {}
    jobs: list[Job] = []
    for seed in range(cfg.seeds):
        for sid in chosen:
            system, control, method = sid.split(".")
            key = f"{sid}.s{seed}"
            if system == "space":
                jobs.append(
                    Job(
                        key,
                        f"{_THIS}:mission_job",
                        {
                            "mission": method,
                            "seed": seed,
                            "preset": cfg.preset,
                            "tiny": cfg.tiny,
                            "out_root": out_root,
                            "key": key,
                        },
                    )
                )
                continue
            task = ORCHID_SYSTEMS[system][1][control]
            common = {
                "system": system,
                "control": control,
                "method": method,
                "task": task,
                "seed": seed,
                "preset": cfg.preset,
                "tiny": cfg.tiny,
                "eval_envs": cfg.eval_envs,
                "out_root": out_root,
                "key": key,
            }
            start = _start_design(task, cfg.starts, seed, cfg.grid_designs)
            if method.startswith("orchid-"):
                k = method[len("orchid-k") :] if method != "orchid-episode" else "episode"
                horizon = int(k) if k != "episode" else "episode"
                jobs.append(
                    Job(
                        key,
                        f"{_THIS}:orchid_job",
                        {
                            **common,
                            "horizon": horizon,
                            "iterations": cfg.iterations,
                            "start": start,
                        },
                    )
                )
            elif method == "ppo":
                jobs.append(
                    Job(
                        key,
                        f"{_THIS}:ppo_job",
                        {**common, "iterations": cfg.iterations, "start": start},
                    )
                )
            else:
                dim = len(start)
                jobs.append(
                    Job(
                        key,
                        f"{_THIS}:baseline_job",
                        {
                            **common,
                            "inner_iterations": cfg.baseline_inner_iterations,
                            "trials": cfg.baseline_trials,
                            "points": _grid_points(dim, cfg.grid_designs),
                        },
                    )
                )
    return jobs, skipped


# ---------------------------------------------------------------------------------------------
# HARL jobs
# ---------------------------------------------------------------------------------------------


def _harl_cfg(
    setting: Mapping[str, Any],
    algo: str,
    seed: int,
    preset: str,
    tiny: bool,
    overrides: Mapping[str, Any],
    expert_checkpoint: str | None = None,
):
    """The run's :class:`HarlConfig`. ``tiny`` is applied here (not through ``run_harl``'s
    flag) so that a shared expert is trained with exactly the config its runs load it with."""
    from warp_spacebot.training.harl import TINY_HARL, harl_config

    over = {k: (tuple(v) if isinstance(v, list) else v) for k, v in setting.items()}
    task = over.pop("task")
    cfg = harl_config(task, algo, preset, seed=seed, **{**dict(overrides), **over})
    if tiny:
        cfg = dataclasses.replace(
            cfg, ppo=_tiny_ppo(cfg.ppo), expert_ppo=_tiny_ppo(cfg.expert_ppo), **TINY_HARL
        )
    if expert_checkpoint is not None:
        cfg = dataclasses.replace(cfg, expert_checkpoint=expert_checkpoint)
    return cfg


def _latest_checkpoint(folder: str) -> str:
    """The newest intact ``model_<it>.pt`` of ``folder`` (broken ones skipped)."""
    from warp_spacebot.training.checkpoint import CheckpointError, latest_intact

    found = latest_intact(folder)
    if found is None:
        raise CheckpointError(f"no intact model_<it>.pt in {folder}")
    return str(found)


def expert_job(
    *,
    task: str,
    setting: Mapping[str, Any],
    preset: str,
    tiny: bool,
    overrides: Mapping[str, Any],
    out_root: str,
    key: str,
) -> dict[str, Any]:
    """Train the frozen expert of ``task`` at its nominal design (seed 0, shared by all runs).

    Returns:
        ``{experiment: "harl-expert", task, run, checkpoint (relative to out_root), seconds}``.
    """
    import time

    from warp_spacebot.training.harl import train_expert

    _torch_one_thread()
    cfg = _harl_cfg(setting, "harl", 0, preset, tiny, overrides)
    run_dir = _run_dir(out_root, key)
    t0 = time.perf_counter()
    with _console_log(run_dir):  # a killed expert job resumes from its newest checkpoint
        train_expert(
            cfg.task,
            expert_ppo_config(cfg),
            cfg.expert_iterations,
            log_dir=run_dir,
            env_overrides=cfg.env_overrides,
            resume=True,
        )
    ckpt = _latest_checkpoint(run_dir)
    return {
        "experiment": "harl-expert",
        "task": task,
        "run": key,
        "checkpoint": os.path.relpath(ckpt, out_root),
        "seconds": time.perf_counter() - t0,
    }


def harl_job(
    *,
    setting: str,
    label: str,
    table: str,
    overrides_setting: Mapping[str, Any],
    algo: str,
    seed: int,
    preset: str,
    tiny: bool,
    overrides: Mapping[str, Any],
    expert_key: str | None,
    out_root: str,
    key: str,
) -> dict[str, Any]:
    """One :func:`~warp_spacebot.training.harl.run_harl` into ``out_root/runs/key``, with the
    shared expert of the finished job ``expert_key`` (its ``jobs/<expert_key>.json`` names the
    checkpoint), or none.

    Returns:
        ``{experiment: "harl", setting, label, table, algo, seed, task, run, mean_return,
        returns, expert_mean_return (None without an expert), sweep (1-D only), history,
        seconds, env_steps}``.
    """
    from warp_spacebot.training.harl import run_harl

    _torch_one_thread()
    ckpt = None
    if expert_key is not None:
        with open(os.path.join(out_root, "jobs", f"{expert_key}.json")) as f:
            ckpt = os.path.join(out_root, json.load(f)["checkpoint"])
    cfg = _harl_cfg(overrides_setting, algo, seed, preset, tiny, overrides, ckpt)
    run_dir = _run_dir(out_root, key)
    with _console_log(run_dir):  # run_jobs' bar is the experiment's progress
        rep = run_harl(cfg, run_dir, max_eval_steps=50 if tiny else None, show_progress=False)
    return {
        "experiment": "harl",
        "setting": setting,
        "label": label,
        "table": table,
        "algo": algo,
        "seed": seed,
        "task": cfg.task,
        "run": key,
        "mean_return": float(rep["mean_return"]),
        "returns": rep["returns"],
        "expert_mean_return": rep.get("expert_mean_return"),
        "sweep": rep.get("sweep"),
        "expert_source": rep.get("expert_source"),
        "history": rep["history"],
        "seconds": float(rep["seconds"]),
        "env_steps": int(rep["env_steps"]),
    }


def _uses_expert(algo: str) -> bool:
    from warp_spacebot.training.harl import ALGOS

    return ALGOS[algo][0]


def _expert_identity(setting: HarlSetting, cfg: HarlExperimentConfig) -> tuple[str, dict]:
    """Key and kwargs of the expert a setting's runs share (one per task and budget)."""
    hc = _harl_cfg(setting.overrides, "harl", 0, cfg.preset, cfg.tiny, cfg.overrides)
    ident = {
        "task": hc.task,
        "expert_ppo": to_jsonable(expert_ppo_config(hc)),
        "expert_iterations": hc.expert_iterations,
        "env_overrides": to_jsonable(getattr(hc, "env_overrides", None)),
    }
    return f"expert.{_slug(hc.task)}.{_fingerprint(ident)}", ident


def plan_harl(
    cfg: HarlExperimentConfig, out_root: str, only: Sequence[str] | None = None
) -> tuple[list[Job], list[Job], dict[str, str]]:
    """``(expert jobs, run jobs, skipped)`` of the HARL experiment.

    ``only`` (see :func:`select`) chooses among ``"<setting>.<algo>"``; without it the quick
    preset runs :data:`QUICK_HARL_SETTINGS` (and, with ``cfg.orchid_runs``, the space-robot
    settings of their missions), the thesis preset every available setting. A run job's
    ``expert_key`` names the expert job it needs (run first).
    """
    out_root = os.path.abspath(out_root)
    names = harl_setting_names()
    if not only and cfg.preset == "quick":
        # with ORCHID runs given, their missions' table 6.5 settings are what was asked for
        missions = orchid_runs_by_mission(cfg.orchid_runs)
        names = [
            n
            for n in names
            if n in QUICK_HARL_SETTINGS or any(n.startswith(f"space-{m}-") for m in missions)
        ]
    ids = [f"{n}.{a}" for n in names for a in cfg.algos]
    chosen = select(ids, only) if only else ids
    settings, skipped = harl_settings(
        cfg.preset, {i.rsplit(".", 1)[0] for i in chosen}, cfg.orchid_runs
    )
    chosen = [i for i in chosen if i.rsplit(".", 1)[0] in settings]
    experts: dict[str, Job] = {}
    runs: list[Job] = []
    for seed in range(cfg.seeds):
        for sid in chosen:
            name, algo = sid.rsplit(".", 1)
            st = settings[name]
            ekey = None
            if _uses_expert(algo) and "expert_checkpoint" not in st.overrides:
                ekey, ident = _expert_identity(st, cfg)
                experts.setdefault(
                    ekey,
                    Job(
                        ekey,
                        f"{_THIS}:expert_job",
                        {
                            "task": ident["task"],
                            "setting": dict(st.overrides),
                            "preset": cfg.preset,
                            "tiny": cfg.tiny,
                            "overrides": dict(cfg.overrides),
                            "out_root": out_root,
                            "key": ekey,
                        },
                    ),
                )
            key = f"{sid}.s{seed}"
            runs.append(
                Job(
                    key,
                    f"{_THIS}:harl_job",
                    {
                        "setting": name,
                        "label": st.label,
                        "table": st.table,
                        "overrides_setting": dict(st.overrides),
                        "algo": algo,
                        "seed": seed,
                        "preset": cfg.preset,
                        "tiny": cfg.tiny,
                        "overrides": dict(cfg.overrides),
                        "expert_key": ekey,
                        "out_root": out_root,
                        "key": key,
                    },
                )
            )
    return list(experts.values()), runs, skipped


# ---------------------------------------------------------------------------------------------
# Running an experiment
# ---------------------------------------------------------------------------------------------


def load_results(out_root: str, experiment: str) -> list[dict[str, Any]]:
    """Every finished job result in ``out_root/jobs`` whose ``experiment`` is ``experiment``,
    sorted by file name."""
    out = []
    for path in sorted(glob.glob(os.path.join(out_root, "jobs", "*.json"))):
        with open(path) as f:
            d = json.load(f)
        if d.get("experiment") == experiment:
            out.append(d)
    return out


def _write_experiment(
    out_root: str, name: str, cfg, jobs: Iterable[Job], skipped: Mapping[str, str]
) -> None:
    """Write ``experiment.json``; refuse a folder that holds the same experiment at another
    budget (its finished jobs would be reused as if they were comparable)."""
    path = os.path.join(out_root, "experiment.json")
    budget = cfg.budget()
    if os.path.isfile(path):
        with open(path) as f:
            old = json.load(f)
        if old.get("experiment") != name or old.get("budget") != json.loads(
            json.dumps(to_jsonable(budget))
        ):
            from warp_spacebot.training.checkpoint import ConfigMismatchError

            raise ConfigMismatchError(
                f"--out {out_root} holds a {old.get('experiment')!r} experiment with budget "
                f"{old.get('budget')}; this one is {name!r} with {budget}: use another --out"
            )
    planned = {} if not os.path.isfile(path) else {j["key"]: j for j in old["jobs"]}
    for j in jobs:  # the union over invocations (--only subsets, more --seeds)
        planned[j.key] = {"key": j.key, "fn": j.fn, "kwargs": to_jsonable(dict(j.kwargs))}
    write_json(
        path,
        {
            "experiment": name,
            "budget": to_jsonable(budget),
            "config": to_jsonable(cfg),
            "jobs": list(planned.values()),
            "skipped": dict(skipped),
        },
    )


def _run(
    jobs: list[Job], out_root: str, workers: int, backend: str, desc: str, progress: bool
) -> tuple[dict[str, dict], dict[str, str]]:
    """run_jobs, with the failures returned rather than raised."""
    try:
        return run_jobs(
            jobs,
            out_dir=os.path.join(out_root, "jobs"),
            workers=workers,
            backend=backend,
            progress=progress,
            desc=desc,
        ), {}
    except JobError as exc:
        return {}, exc.failures


def run_orchid_experiment(
    cfg: OrchidExperimentConfig,
    out_root: str,
    *,
    only: Sequence[str] | None = None,
    workers: int = 1,
    backend: str = "auto",
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) the ORCHID experiment into ``out_root`` and write its report.

    Returns:
        The report (:func:`aggregate_orchid` of every finished job in the folder) with
        ``"skipped"`` and ``"failures"`` ``{key: traceback}``.
    """
    jobs, skipped = plan_orchid(cfg, out_root, only)  # bad --only: an error, nothing written
    os.makedirs(out_root, exist_ok=True)
    for sid, reason in skipped.items():
        print(f"skipping {sid}: {reason}")
    _write_experiment(out_root, "orchid", cfg, jobs, skipped)
    _, failures = _run(jobs, out_root, workers, backend, "orchid runs", progress)
    report = aggregate_orchid(
        load_results(out_root, "orchid"), load_results(out_root, "orchid-mission")
    )
    report.update(config=to_jsonable(cfg), skipped=skipped, failures=failures)
    report["figures"] = plot_orchid(report, out_root)
    write_json(os.path.join(out_root, "report.json"), report)
    write_text(os.path.join(out_root, "report.md"), orchid_markdown(report))
    return report


def run_harl_experiment(
    cfg: HarlExperimentConfig,
    out_root: str,
    *,
    only: Sequence[str] | None = None,
    workers: int = 1,
    backend: str = "auto",
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) the HARL experiment into ``out_root`` and write its report.

    Experts first (one per task and budget), then every (setting, algo, seed) run.

    Returns:
        The report (:func:`aggregate_harl` of every finished run in the folder) with
        ``"skipped"`` and ``"failures"``.
    """
    experts, runs, skipped = plan_harl(cfg, out_root, only)  # bad --only: nothing written
    os.makedirs(out_root, exist_ok=True)
    for sid, reason in skipped.items():
        print(f"skipping {sid}: {reason}")
    _write_experiment(out_root, "harl", cfg, [*experts, *runs], skipped)
    _, failures = _run(experts, out_root, workers, backend, "harl experts", progress)
    ready = []
    for job in runs:  # the runs whose expert finished (its result is on disk)
        ekey = job.kwargs["expert_key"]
        if ekey in failures:
            failures.setdefault(job.key, f"its expert {ekey} failed")
            continue
        ready.append(job)
    _, more = _run(ready, out_root, workers, backend, "harl runs", progress)
    failures.update(more)
    report = aggregate_harl(load_results(out_root, "harl"))
    report.update(config=to_jsonable(cfg), skipped=skipped, failures=failures)
    report["figures"] = plot_harl(load_results(out_root, "harl"), out_root)
    write_json(os.path.join(out_root, "report.json"), report)
    write_text(os.path.join(out_root, "report.md"), harl_markdown(report))
    return report


# ---------------------------------------------------------------------------------------------
# Aggregation: ORCHID
# ---------------------------------------------------------------------------------------------


def summarise(values: Iterable[float | None]) -> dict[str, Any]:
    """``{"mean", "std" (ddof 1; 0 for one value), "n", "values"}`` of the non-None values
    (mean and std None when there are none)."""
    vals = [float(v) for v in values if v is not None]
    if not vals:
        return {"mean": None, "std": None, "n": 0, "values": []}
    arr = np.asarray(vals)
    std = float(arr.std(ddof=1)) if len(arr) > 1 else 0.0
    return {"mean": float(arr.mean()), "std": std, "n": len(vals), "values": vals}


def _group(results: Iterable[Mapping[str, Any]], *fields_: str) -> dict[tuple, list]:
    out: dict[tuple, list] = {}
    for r in results:
        out.setdefault(tuple(r[f] for f in fields_), []).append(r)
    for rs in out.values():
        rs.sort(key=lambda r: r.get("seed", 0))
    return out


def _method_order(m: str) -> int:
    order = ORCHID_METHODS["ppo"]
    return order.index(m) if m in order else len(order)


def _system_order(s: str) -> int:
    keys = list(ORCHID_SYSTEMS)
    return keys.index(s) if s in keys else len(keys)


def aggregate_orchid(
    results: Sequence[Mapping[str, Any]], missions: Sequence[Mapping[str, Any]] = ()
) -> dict[str, Any]:
    """Tables 5.1-5.4 from job results (:func:`orchid_job` / :func:`ppo_job` /
    :func:`baseline_job` / :func:`mission_job` dicts).

    Returns:
        ``{"cells": [{system, control, method, task, return, seconds, env_steps, design {name:
        summary over seeds of the final design}, design_std_mean {name: mean of the runs' own
        design std}}], "table_5_1": {system: {method: seconds summary}}, "missions":
        {mission: [scores per seed]}, "runs": n}``; summaries are :func:`summarise` dicts.
    """
    cells = []
    groups = _group(results, "system", "control", "method")
    for (system, control, method), rs in sorted(
        groups.items(), key=lambda kv: (_system_order(kv[0][0]), kv[0][1], _method_order(kv[0][2]))
    ):
        names = list(rs[0]["design"])
        design = {n: summarise(r["design"][n] for r in rs) for n in names}
        own = {n: summarise((r.get("design_std") or {}).get(n) for r in rs) for n in names}
        cells.append(
            {
                "system": system,
                "control": control,
                "method": method,
                "task": rs[0]["task"],
                "seeds": [r["seed"] for r in rs],
                "return": summarise(r["final_return"] for r in rs),
                "seconds": summarise(r["seconds"] for r in rs),
                "env_steps": summarise(r["env_steps"] for r in rs),
                "design": design,
                "design_std_mean": {n: s["mean"] for n, s in own.items()},
            }
        )
    t51: dict[str, dict[str, Any]] = {}
    for c in cells:
        if c["control"] == "ppo" and c["method"].startswith("orchid-"):
            t51.setdefault(c["system"], {})[c["method"]] = c["seconds"]
    by_mission: dict[str, list] = {}
    for m in sorted(missions, key=lambda r: (r["mission"], r["seed"])):
        by_mission.setdefault(m["mission"], []).append({"seed": m["seed"], **m["scores"]})
    return {
        "cells": cells,
        "table_5_1": t51,
        "missions": by_mission,
        "runs": len(results) + len(missions),
    }


def _fmt(s: Mapping[str, Any] | None, digits: int = 1) -> str:
    if not s or s.get("mean") is None:
        return "n/a"
    return f"{s['mean']:.{digits}f} +- {s['std']:.{digits}f}"


def _hms(seconds: float | None) -> str:
    if seconds is None:
        return "n/a"
    if seconds < 3600:
        return f"{seconds:.1f} s"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _label(system: str) -> str:
    return ORCHID_SYSTEMS.get(system, (system,))[0]


def _mark_smallest(values: Sequence[float | None]) -> list[str]:
    """Table 5.3's marks: the smallest in bold, the next smallest in italics."""
    finite = sorted({v for v in values if v is not None})
    out = []
    for v in values:
        if v is None:
            out.append("n/a")
        elif v == finite[0]:
            out.append(f"**{v:.3g}**")
        elif len(finite) > 1 and v == finite[1]:
            out.append(f"*{v:.3g}*")
        else:
            out.append(f"{v:.3g}")
    return out


def orchid_markdown(report: Mapping[str, Any]) -> str:
    """``report.md``: tables in the form of 5.1-5.4 (one row per system, method or entry)."""
    cells = report["cells"]
    lines = ["# ORCHID experiment (thesis sec. 5.2)", ""]
    cfg = report.get("config")
    if cfg:
        lines += [
            f"Preset `{cfg['preset']}`{' (tiny)' if cfg.get('tiny') else ''}, "
            f"{cfg['seeds']} seed(s); {report['runs']} finished run(s). Mean +- sample "
            "std over seeds.",
            "",
        ]
    lines += [
        "## Final return (figs. 5.4-5.5)",
        "",
        "| system | control | method | return | run time | env steps | seeds |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c in cells:
        lines.append(
            f"| {_label(c['system'])} | {c['control'].upper()} | "
            f"{METHOD_LABELS.get(c['method'], c['method'])} | {_fmt(c['return'])} | "
            f"{_hms(c['seconds']['mean'])} | {c['env_steps']['mean']:.0f} | "
            f"{c['return']['n']} |"
        )
    t51 = report["table_5_1"]
    if t51:
        horizons = [
            m
            for m in ORCHID_METHODS["ppo"]
            if m.startswith("orchid-") and any(m in row for row in t51.values())
        ]
        lines += [
            "",
            "## Table 5.1: ORCHID run time per gradient horizon k (mean over seeds)",
            "",
            "| system | "
            + " | ".join(m.replace("orchid-k", "k=").replace("orchid-", "k=") for m in horizons)
            + " |",
            "| --- |" + " --- |" * len(horizons),
        ]
        for system, row in t51.items():
            lines.append(
                f"| {_label(system)} | "
                + " | ".join(_hms(row[m]["mean"]) if m in row else "n/a" for m in horizons)
                + " |"
            )
    base = ("grid", "cmaes", "random", "orchid-k1", "ppo")
    t52 = [c for c in cells if c["method"] in base]
    if t52:
        lines += [
            "",
            "## Table 5.2: run time of ORCHID and the baselines (mean over seeds; a "
            "grid search is the whole grid)",
            "",
            "| system | control | " + " | ".join(METHOD_LABELS[m] for m in base) + " |",
            "| --- | --- |" + " --- |" * len(base),
        ]
        for (system, control), rs in _group(t52, "system", "control").items():
            by = {c["method"]: c for c in rs}
            lines.append(
                f"| {_label(system)} | {control.upper()} | "
                + " | ".join(_hms(by[m]["seconds"]["mean"]) if m in by else "n/a" for m in base)
                + " |"
            )
    lines += [
        "",
        "## Table 5.3: final designs (mean +- std across seeds; the std marked: "
        "smallest **bold**, next *italic*)",
        "",
    ]
    t53 = [c for c in cells if c["method"] in ("cmaes", "random", "orchid-k1")]
    for (system, control), rs in _group(t53, "system", "control").items():
        rs = sorted(rs, key=lambda c: _method_order(c["method"]))
        lines += [
            f"### {_label(system)}, {control.upper()}",
            "",
            "| entry | "
            + " | ".join(METHOD_LABELS[c["method"]] for c in rs)
            + " | std: "
            + " | std: ".join(METHOD_LABELS[c["method"]] for c in rs)
            + " |",
            "| --- |" + " --- |" * (2 * len(rs)),
        ]
        for name in rs[0]["design"]:
            means = [f"{c['design'][name]['mean']:.3g}" for c in rs]
            stds = _mark_smallest([c["design"][name]["std"] for c in rs])
            lines.append(f"| {name} | " + " | ".join(means) + " | " + " | ".join(stds) + " |")
        lines.append("")
    missions = report.get("missions") or {}
    lines += ["## Table 5.4: space robot (ORCHID design vs Ta-DAH design, PPO)", ""]
    if missions:
        for mission, rows in missions.items():
            lines += _mission_table(mission, rows)
    else:
        reason = "; ".join(
            f"{k}: {v}" for k, v in (report.get("skipped") or {}).items() if k.startswith("space.")
        )
        why = reason or ("the quick preset runs the missions only when asked: `--only space`")
        lines += [f"Not run: {why}.", ""]
    if report.get("failures"):
        lines += (
            ["## Failed jobs", ""]
            + [
                f"- `{k}`: {v.strip().splitlines()[-1] if v.strip() else '?'}"
                for k, v in report["failures"].items()
            ]
            + [""]
        )
    return "\n".join(lines).rstrip() + "\n"


def _mission_table(mission: str, rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Table 5.4's block of one mission: per robot and sub-mission the evaluation's average
    return (mean +- std over seeds) and maximum return (max over seeds); the raw JSON if the
    scores are not in ``compare_mission``'s documented form."""
    try:
        subs = list(rows[0]["orchid"]["scores"])
        out = [
            f"### {mission}",
            "",
            "| robot | " + " | ".join(f"{s} avg | {s} max" for s in subs) + " | wins |",
            "| --- |" + " --- | --- |" * len(subs) + " --- |",
        ]
        for robot, label in (("tadah", "Ta-DAH Design"), ("orchid", "ORCHID")):
            cells = []
            for sub in subs:
                sc = [r[robot]["scores"][sub] for r in rows]
                cells.append(_fmt(summarise(x["mean_return"] for x in sc)))
                cells.append(f"{max(x['max_return'] for x in sc):.1f}")
            wins = summarise(r.get("wins") for r in rows) if robot == "orchid" else None
            out.append(f"| {label} | " + " | ".join(cells) + f" | {_fmt(wins)} |")
        return out + [""]
    except (KeyError, IndexError, TypeError):
        return [
            f"### {mission}",
            "",
            "```json",
            json.dumps(list(rows), indent=1, default=str)[:4000],
            "```",
            "",
        ]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str) -> str:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    _pyplot().close(fig)
    return path


def _panels(n: int, ncols: int, width: float, height: float):
    """A figure with ``n`` panels in rows of at most ``ncols`` (unused panels hidden)."""
    plt = _pyplot()
    cols = min(n, ncols)
    rows = -(-n // cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(width * cols, height * rows), squeeze=False, constrained_layout=True
    )
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def _boxes(ax, data: list[list[float]], labels: list[str]) -> None:
    ax.boxplot(data, showmeans=True)
    ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right")
    for i, ys in enumerate(data, start=1):  # the runs themselves, jittered
        xs = i + 0.08 * np.linspace(-1, 1, len(ys)) if len(ys) > 1 else [i]
        ax.plot(xs, ys, "k.", alpha=0.5)
    ax.grid(alpha=0.3, axis="y")


def plot_orchid(report: Mapping[str, Any], out_root: str) -> list[str]:
    """Figures of the ORCHID experiment as PNG files in ``out_root``; returns their paths.

    * ``fig_5_4_horizons.png``: returns over seeds per gradient horizon, one panel per system;
    * ``fig_5_5_methods.png``: returns per method (ORCHID k=1, PPO alone, baselines, PID), one
      panel per (system, controller);
    * ``final_designs.png``: each run's final design per method, one panel per (system, design
      entry): the spread of table 5.3.
    """
    plt = _pyplot()
    cells = report["cells"]
    paths = []
    horizon_cells = [
        c for c in cells if c["control"] == "ppo" and c["method"].startswith("orchid-")
    ]
    if horizon_cells:
        systems = sorted({c["system"] for c in horizon_cells}, key=_system_order)
        fig, axes = plt.subplots(
            1,
            len(systems),
            figsize=(4.2 * len(systems), 3.6),
            squeeze=False,
            constrained_layout=True,
        )
        for ax, system in zip(axes[0], systems):
            cs = [c for c in horizon_cells if c["system"] == system]
            _boxes(
                ax,
                [c["return"]["values"] for c in cs],
                [c["method"].replace("orchid-k", "k=").replace("orchid-", "") for c in cs],
            )
            ax.set(title=_label(system), ylabel="return")
        fig.suptitle("ORCHID per gradient horizon (fig. 5.4)")
        paths.append(_save(fig, os.path.join(out_root, "fig_5_4_horizons.png")))
    main = [
        c
        for c in cells
        if not (
            c["control"] == "ppo"
            and c["method"].startswith("orchid-")
            and c["method"] != "orchid-k1"
        )
    ]
    if main:
        panels = sorted(
            {(c["system"], c["control"]) for c in main}, key=lambda p: (_system_order(p[0]), p[1])
        )
        fig, axes = _panels(len(panels), 3, 4.6, 3.8)
        for ax, (system, control) in zip(axes, panels):
            cs = [c for c in main if (c["system"], c["control"]) == (system, control)]
            _boxes(
                ax,
                [c["return"]["values"] for c in cs],
                [METHOD_LABELS.get(c["method"], c["method"]) for c in cs],
            )
            ax.set(title=f"{_label(system)}, {control.upper()}", ylabel="return")
        fig.suptitle("ORCHID and baselines (fig. 5.5)")
        paths.append(_save(fig, os.path.join(out_root, "fig_5_5_methods.png")))
    if cells:
        panels = []
        for (system, control), cs in _group(main or cells, "system", "control").items():
            for name in cs[0]["design"]:
                panels.append((system, control, name, cs))
        fig, axes = _panels(len(panels), 4, 4.2, 3.6)
        for ax, (system, control, name, cs) in zip(axes, panels):
            cs = sorted(cs, key=lambda c: _method_order(c["method"]))
            for i, c in enumerate(cs):
                ys = c["design"][name]["values"]
                ax.plot(
                    np.full(len(ys), i) + 0.06 * np.linspace(-1, 1, len(ys)), ys, "o", alpha=0.7
                )
                ax.errorbar(
                    i + 0.25,
                    c["design"][name]["mean"],
                    c["design"][name]["std"],
                    fmt="k_",
                    capsize=4,
                )
            ax.set_xticks(
                range(len(cs)),
                [METHOD_LABELS.get(c["method"], c["method"]) for c in cs],
                rotation=30,
                ha="right",
            )
            ax.set(
                title=f"{_label(system)}, {control.upper()}",
                ylabel=name,
                xlim=(-0.5, len(cs) - 0.5),
            )
            ax.grid(alpha=0.3, axis="y")
        fig.suptitle("Final designs across seeds (table 5.3: mean +- std)")
        paths.append(_save(fig, os.path.join(out_root, "final_designs.png")))
    return paths


# ---------------------------------------------------------------------------------------------
# Aggregation: HARL
# ---------------------------------------------------------------------------------------------

#: The thesis's HARL tables: (key, title, setting table, algos).
HARL_TABLES = (
    (
        "table_6_2",
        "Table 6.2: HARL against the baselines (uniform morphology)",
        "morphology",
        ("ppo", "hcp", "harl"),
    ),
    (
        "table_6_3",
        "Table 6.3: intelligent morphology sampling",
        "morphology",
        ("hcp", "hcp-a", "harl", "harl-a"),
    ),
    ("table_6_4", "Table 6.4: failure modes", "failure", HARL_ALGOS),
    (
        "table_6_5",
        "Table 6.5: space robot, every design entry within +-2 % of the centre design",
        "space",
        HARL_ALGOS,
    ),
)


#: Row order of the HARL tables (table 6.1's order); other settings follow by name.
_SETTING_ORDER = (
    *_CHEAP_SETTINGS,
    *(f"bipedal-{w}-{r}" for w in ("whole", "individual") for r in "ABC"),
    "bipedal-failure",
)


def _setting_order(name: str) -> tuple[int, str]:
    i = _SETTING_ORDER.index(name) if name in _SETTING_ORDER else len(_SETTING_ORDER)
    return i, name


def aggregate_harl(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Tables 6.2-6.5 from :func:`harl_job` results.

    Returns:
        ``{"cells": {setting: {algo: summary of the test-set mean return over seeds}},
        "expert": {setting: summary of the frozen expert's test-set mean return},
        "settings": {setting: {label, table}}, "tables": {table key: {title, algos, rows
        [setting]}}, "runs": n}``.
    """
    cells: dict[str, dict[str, Any]] = {}
    expert: dict[str, Any] = {}
    meta: dict[str, dict[str, str]] = {}
    for (setting,), rs in sorted(
        _group(results, "setting").items(), key=lambda kv: _setting_order(kv[0][0])
    ):
        meta[setting] = {"label": rs[0]["label"], "table": rs[0]["table"]}
        cells[setting] = {}
        for (algo,), ars in sorted(
            _group(rs, "algo").items(),
            key=lambda kv: HARL_ALGOS.index(kv[0][0]) if kv[0][0] in HARL_ALGOS else 99,
        ):
            cells[setting][algo] = summarise(r["mean_return"] for r in ars)
        # one frozen expert per task: every expert run scores it on the same test set
        ex = [r for r in rs if r.get("expert_mean_return") is not None]
        by_seed = {r["seed"]: r["expert_mean_return"] for r in ex}
        expert[setting] = summarise(by_seed.values())
    tables = {}
    for key, title, kind, algos in HARL_TABLES:
        rows = [s for s, m in meta.items() if m["table"] == kind]
        if rows:
            tables[key] = {"title": title, "algos": list(algos), "rows": rows}
    return {
        "cells": cells,
        "expert": expert,
        "settings": meta,
        "tables": tables,
        "runs": len(results),
    }


def harl_markdown(report: Mapping[str, Any]) -> str:
    """``report.md``: tables in the form of 6.2-6.5 plus every algo per setting."""
    lines = ["# HARL experiment (thesis sec. 6.2)", ""]
    cfg = report.get("config")
    if cfg:
        lines += [
            f"Preset `{cfg['preset']}`{' (tiny)' if cfg.get('tiny') else ''}, "
            f"{cfg['seeds']} seed(s); {report['runs']} finished run(s). Each cell: mean "
            "+- sample std over seeds of the deterministic mean return on the fixed "
            "seeded test set of morphologies (sec. 6.2.2).",
            "",
        ]
    cells, expert, meta = report["cells"], report["expert"], report["settings"]
    for key, t in report["tables"].items():
        algos = t["algos"]
        lines += [
            f"## {t['title']}",
            "",
            "| experiment | " + " | ".join(ALGO_LABELS[a] for a in algos) + " | frozen expert |",
            "| --- |" + " --- |" * (len(algos) + 1),
        ]
        for s in t["rows"]:
            lines.append(
                f"| {meta[s]['label']} | "
                + " | ".join(_fmt(cells[s].get(a)) for a in algos)
                + f" | {_fmt(expert.get(s))} |"
            )
        lines.append("")
        if key == "table_6_5":
            lines += [_space_centre_note((cfg or {}).get("orchid_runs")), ""]
    lines += [
        "## Every setting and algorithm",
        "",
        "| setting | experiment | algo | mean return | seeds |",
        "| --- | --- | --- | --- | --- |",
    ]
    for s, row in cells.items():
        for a, summ in row.items():
            lines.append(
                f"| {s} | {meta[s]['label']} | {ALGO_LABELS.get(a, a)} | "
                f"{_fmt(summ)} | {summ['n']} |"
            )
    if report.get("skipped"):
        lines += ["", "## Skipped", ""] + [f"- {k}: {v}" for k, v in report["skipped"].items()]
    if report.get("failures"):
        lines += ["", "## Failed jobs", ""] + [
            f"- `{k}`: {v.strip().splitlines()[-1] if v.strip() else '?'}"
            for k, v in report["failures"].items()
        ]
    return "\n".join(lines).rstrip() + "\n"


def _space_centre_note(orchid_runs: Sequence[str] | None) -> str:
    """Table 6.5's centre design and expert, in words."""
    if orchid_runs:
        return (
            "Centre design and expert: each mission's hard-gated ORCHID run (its final "
            "design is the centre of the +-2 % range, its sub-mission policy the frozen "
            "expert, its env settings the env's; sec. 6.2.7): "
            + ", ".join(f"`{r}`" for r in orchid_runs)
            + "."
        )
    return (
        "Centre design and expert: the env's nominal (Ta-DAH) design, and a PPO expert "
        "trained there (no `--orchid-run` given; the thesis uses ORCHID's designs and "
        "policies, sec. 6.2.7)."
    )


def plot_harl(results: Sequence[Mapping[str, Any]], out_root: str) -> list[str]:
    """Figures of the HARL experiment as PNG files in ``out_root``; returns their paths.

    * ``fig_6_4_6_5_<setting>.png`` (1-D settings): return against morphology for every algo
      and the frozen expert, mean +- std over seeds, beyond the training range (dotted);
    * ``fig_6_6_<setting>.png`` (1-D settings with HARL-A runs): the adversary density after
      every update of the first seed's HARL-A run, lighter = older; panels: all updates, the
      first 10, the last 10.
    """
    plt = _pyplot()
    paths = []
    for (setting,), rs in _group(results, "setting").items():
        sweeps = [r for r in rs if r.get("sweep")]
        if sweeps:
            fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
            v = np.asarray(sweeps[0]["sweep"]["v"])
            curves: dict[str, list] = {}
            for r in sweeps:
                sw = r["sweep"]
                if len(sw["v"]) != len(v):
                    continue  # a run with another sweep grid (another budget) is not mixed in
                curves.setdefault(r["algo"], []).append(sw[r["algo"]])
                if "expert" in sw:
                    curves.setdefault("expert", []).append(sw["expert"])
            order = [a for a in HARL_ALGOS if a in curves] + (
                ["expert"] if "expert" in curves else []
            )
            for a in order:
                ys = np.asarray(curves[a], float)
                m, s = ys.mean(0), ys.std(0, ddof=1) if len(ys) > 1 else np.zeros(len(v))
                style = dict(ls="--", c="k") if a == "expert" else {}
                (line,) = ax.plot(
                    v, m, marker=".", label=ALGO_LABELS.get(a, "frozen expert"), **style
                )
                ax.fill_between(v, m - s, m + s, alpha=0.12, color=line.get_color(), lw=0)
            for x in sweeps[0]["sweep"]["range"]:
                ax.axvline(x, ls=":", c="k")
            ax.set(
                xlabel="morphology v",
                ylabel="return",
                title=f"{rs[0]['label']}: return against morphology (figs. 6.4-6.5)",
            )
            ax.legend()
            ax.grid(alpha=0.3)
            paths.append(_save(fig, os.path.join(out_root, f"fig_6_4_6_5_{setting}.png")))
        adv = [r for r in rs if r["algo"] == "harl-a" and any("density" in h for h in r["history"])]
        if adv:
            dens = [
                h["density"] for h in min(adv, key=lambda r: r["seed"])["history"] if "density" in h
            ]
            parts = [("all updates", dens), ("first 10", dens[:10]), ("last 10", dens[-10:])]
            fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
            for ax, (title, ds) in zip(axes, parts):
                for i, d in enumerate(ds):
                    ax.plot(d["v"], d["p"], c=plt.cm.Blues(0.25 + 0.75 * (i + 1) / len(ds)))
                ax.set(title=title, xlabel="morphology v", ylabel="adversary density")
                ax.grid(alpha=0.3)
            fig.suptitle(f"{rs[0]['label']}: HARL-A adversary over training (fig. 6.6)")
            paths.append(_save(fig, os.path.join(out_root, f"fig_6_6_{setting}.png")))
    return paths
