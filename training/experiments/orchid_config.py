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

#: Missions of table 5.4 (``spacebot experiment space``).
MISSIONS = MISSION_TASK_NAMES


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


def orchid_settings() -> list[str]:
    """Every ORCHID setting id ``"<system>.<control>.<method>"`` (without missions)."""
    return [
        f"{s}.{c}.{m}"
        for s, (_, tasks) in ORCHID_SYSTEMS.items()
        for c in tasks
        for m in ORCHID_METHODS[c]
    ]
