"""The ORCHID experiment's tables and budget (sec. 5.2): systems, methods, missions, presets.

:data:`ORCHID_SYSTEMS` (sec. 5.2.1), the gradient horizons :data:`HORIZONS` (sec. 5.2.3), the
methods per controller :data:`ORCHID_METHODS` and their table labels, the missions of table 5.4
(:data:`MISSIONS`, run by ``spacebot experiment space``),
:class:`OrchidExperimentConfig` with its presets (:func:`orchid_experiment_config`) and the
setting ids :func:`orchid_settings`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from warp_spacebot.missions.names import MISSION_TASK_NAMES
from warp_spacebot.training.experiments.common import PRESETS
from warp_spacebot.validation import check_field

__all__ = [
    "HORIZONS",
    "ORCHID_SYSTEMS",
    "ORCHID_METHODS",
    "METHOD_LABELS",
    "MISSIONS",
    "OrchidExperimentConfig",
    "orchid_experiment_config",
    "orchid_settings",
    "orchid_rule",
    "design_rule",
    "BASELINE_STEP_RATIO",
    "BASELINE_TRIALS",
    "RETURN_THRESHOLDS",
]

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

#: ``OrchidExperimentConfig.starts`` values.
STARTS = ("halton", "grid", "init")

#: Missions of table 5.4 (``spacebot experiment space``).
MISSIONS = MISSION_TASK_NAMES

#: Table 5.2's budget ratio: a random / CMA-ES search's env steps in all over one ORCHID run's
#: (thesis sec. 5.2.2: 20 trials of 1e6 steps against o x p = 4000 x 2500 = 1e7 steps).
BASELINE_STEP_RATIO = 2

#: Designs per random / CMA-ES search (thesis sec. 5.2.2), in every preset but ``tiny``.
BASELINE_TRIALS = 20

#: Learning-speed threshold per system [episode return]: the env steps a method needs until its
#: return first reaches it (a measure that does not saturate where the final return does:
#: CartPole-Thesis caps at 1000). About the quick preset's median final return.
RETURN_THRESHOLDS: dict[str, float] = {"cartpole": 250.0, "pendulum": -800.0, "mountaincar": 50.0}


def design_rule(cfg: Any) -> dict[str, Any]:
    """The ORCHID algorithm of a run config (an :class:`~warp_spacebot.training.orchid.
    OrchidConfig` or a hard-gated mission's config), as the experiments' budgets record it:
    the critic's input (``critic_design_input``: False = the thesis's state-only critic) and
    every :class:`~warp_spacebot.training.orchid.DesignUpdateConfig` field
    (``design_optimizer``, ``design_max_step``, ``direct_samples``, ``direct_clip``,
    ``design_lr``, the objective weights, ``design_min_std``, ``critic_design_gradient``)
    but ``horizon`` and ``design_samples``, which the budgets record per method or field."""
    from warp_spacebot.training.orchid import DesignUpdateConfig

    rule: dict[str, Any] = {"critic_design_input": bool(cfg.critic_design_input)}
    for f in dataclasses.fields(DesignUpdateConfig):
        if f.name not in ("horizon", "design_samples"):
            rule[f.name] = getattr(cfg, f.name)
    return rule


def orchid_rule() -> dict[str, Any]:
    """:func:`design_rule` of the ORCHID experiment's jobs (``orchid_config``'s defaults):
    recorded in its budget, so that a folder made under another rule (or before the rule was
    recorded) is refused, not silently reused."""
    from warp_spacebot.training.orchid import orchid_config

    return design_rule(orchid_config())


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

    baseline_trials: int = BASELINE_TRIALS
    """Designs per random / CMA-ES search (thesis: 20)."""

    baseline_inner_iterations: int = 4
    """PPO iterations per baseline trial (thesis: 1e6 steps = 400 iterations of 2500). The
    presets set it by table 5.2's rule, ``round(BASELINE_STEP_RATIO x iterations /
    baseline_trials)``: a search gets :data:`BASELINE_STEP_RATIO` (2) times one ORCHID run's
    env steps, as in the thesis (20 x 1e6 against 1e7); the default is the rule's value for
    the ORCHID quick preset's 40 iterations."""

    grid_designs: int = 4
    """About this many grid-search designs per search: ``round(grid_designs ** (1 / D))``
    points per entry (thesis: 10 runs; 3 x 3 in 2-D, 10 in 1-D)."""

    starts: str = "halton"
    """ORCHID's (and PPO-alone's) initial design of seed ``s``: ``"halton"`` = point ``s + 1``
    of the Halton sequence (bases 2, 3, 5, ... per entry) in the baselines' search box, so any
    two seeds' starts differ in every entry and more seeds keep the earlier seeds' starts
    (table 5.3 then measures agreement from different starts); ``"grid"`` = grid design
    ``s mod n`` (sec. 5.2.2: "the designs used in the grid search are used as the starting
    points for the runs with ORCHID"; in 2-D two seeds share an entry), ``"init"`` = the
    design space's ``init`` (every seed the same)."""

    eval_envs: int = 16
    """Evaluation episodes of each final policy (and of each baseline trial)."""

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
        check_field(self, "starts", self.starts in STARTS, " or ".join(map(repr, STARTS)))

    def budget(self) -> dict[str, Any]:
        """The fields that make two runs of a job comparable (not ``seeds``), with the ORCHID
        rule the jobs train with (:func:`orchid_rule`): a folder made under another rule (or by
        a version before the rule was recorded) is refused, not silently reused."""
        d = dataclasses.asdict(self)
        d.pop("seeds")
        d["orchid_rule"] = orchid_rule()
        return d


def orchid_experiment_config(
    preset: str = "quick", *, seeds: int | None = None, tiny: bool = False, **overrides: Any
) -> OrchidExperimentConfig:
    """The ORCHID experiment budget of a preset.

    ``quick``: 2 seeds; ORCHID/PPO 30 iterations of 32 x 64 steps (61k steps), baselines 20
    designs x 3 iterations (123k steps = 2 x ORCHID's), grid 4 designs (2 x 2 in 2-D, 4 x 3
    iterations). ``thesis``: 10 seeds; 4000 iterations of 25 x 100 steps (1e7 steps),
    baselines 20 designs x 400 iterations (1e6 steps each, 2e7 in all), grid about 10
    designs, 100 evaluation episodes. The baselines' budget is the same for the PPO and the
    PID inner loop (and ORCHID-PID's is ORCHID's).

    Table 5.2's rule, in every preset: ``baseline_trials`` = :data:`BASELINE_TRIALS` (20) and
    ``baseline_inner_iterations = max(1, round(BASELINE_STEP_RATIO x iterations / 20))``, so
    a random / CMA-ES search gets :data:`BASELINE_STEP_RATIO` (2) times the env steps of one
    ORCHID run, the thesis's ratio (20 trials x 1e6 steps against 4000 x 2500 = 1e7) at the
    preset's ORCHID budget (an ``iterations`` override moves the baselines with it). The grid
    search's ``grid_designs`` trials get the same iterations each (thesis: 10 x 1e6 = 1e7).
    ``tiny`` keeps 2 trials of 1 iteration.

    Args:
        preset: ``"quick"`` or ``"thesis"``.
        seeds: Seeds (default: the preset's).
        tiny: Seconds-long smoke budget.
        **overrides: Other :class:`OrchidExperimentConfig` fields (``baseline_trials`` or
            ``baseline_inner_iterations`` given here replace the rule's).
    """
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r}; allowed: {PRESETS}")
    if preset == "thesis":
        base: dict[str, Any] = dict(seeds=10, grid_designs=10, eval_envs=100)
        orchid_iterations = 4000  # sec. 5.1.6: o = 4000 (the ORCHID thesis preset's)
    else:
        base = dict(seeds=2, iterations=30, grid_designs=4, eval_envs=16)
        orchid_iterations = 30
    if tiny:
        base.update(iterations=2, grid_designs=1, eval_envs=2)
    if seeds is not None:
        base["seeds"] = seeds
    merged = {**base, **overrides}
    if tiny:
        rule = dict(baseline_trials=2, baseline_inner_iterations=1)
    else:
        trials = merged.get("baseline_trials", BASELINE_TRIALS)
        its = merged.get("iterations") or orchid_iterations
        rule = dict(
            baseline_trials=trials,
            baseline_inner_iterations=max(1, round(BASELINE_STEP_RATIO * its / trials)),
        )
    return OrchidExperimentConfig(preset=preset, tiny=tiny, **{**rule, **merged})


def orchid_settings() -> list[str]:
    """Every ORCHID setting id ``"<system>.<control>.<method>"`` (without missions)."""
    return [
        f"{s}.{c}.{m}"
        for s, (_, tasks) in ORCHID_SYSTEMS.items()
        for c in tasks
        for m in ORCHID_METHODS[c]
    ]
