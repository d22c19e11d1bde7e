"""Configuration of a Ta-DAH Design run (frozen; one docstring per field with its unit)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from warp_spacebot.design import FORM_FACTORS
from warp_spacebot.tadah.objectives import (
    DEFAULT_OBJECTIVE,
    DEFAULT_WEIGHTS,
    check_objective,
    check_weights,
)
from warp_spacebot.tadah.tracking import BASE_MODES, PIDConfig

__all__ = ["TadahConfig", "resolve_mission_name", "MOUNTS", "DEFAULT_MAX_DURATION"]

#: Arm mounts of the figs. 4.6 / 4.7 sweep: joint 1 at the centre of the +X face
#: (``docs/CONVENTIONS.md``, the text's "forward-facing panel (+X) free to mount the arm",
#: sec. 4.3.2) or at the base centre of mass (the usual simplification of free-flyer models,
#: no lever arm).
MOUNTS = ("face_centre", "base_com")

#: Default mission time budget per sub-mission trajectory [s] (TadahConfig.max_duration).
DEFAULT_MAX_DURATION = 60.0


def resolve_mission_name(name: str) -> str:
    """``"inner-bp"`` / ``"Inner BP"`` -> ``"inner_bp"``; raises ValueError for unknown ones."""
    from warp_spacebot.missions.names import mission_key

    return mission_key(name)


#: Most grid arms of the arm stage (``n ** (Nm - 3)`` for ``n`` lengths per link): the
#: defaults give 6^4 = 1296 for 7 joints; each arm is simulated on every trajectory.
MAX_GRID_ROWS = 20_000

#: Most random trajectories of the figs. 4.6 / 4.7 sweep (thesis: 6).
MAX_RANDOM_TRAJECTORIES = 1000

#: Most Nelder-Mead cost evaluations (default 60; each one simulates every trajectory).
MAX_NM_EVALUATIONS = 100_000


@dataclass(frozen=True)
class TadahConfig:
    """A Ta-DAH Design run (thesis sec. 4.3, fig. 4.1).

    Attributes:
        mission: ``"inner_bp"``, ``"outer_bp"`` or ``"pm"`` (``-`` accepted for ``_``).
        joints: Arm joint counts Nm to design, one design each (table 3.3 covers 5, 6, 7).
        weights: Eq. 4.13 weights (w1..w5), finite and >= 0.
        objective: Reading of eqs. 4.5 / 4.12 (:data:`~.objectives.OBJECTIVES`): how the
            objectives are normalised and what F2 is. Default ``"max_printed_f2"`` (eq. 4.12
            by the grid maxima, F2 as eq. 4.5 prints it, which is 0 for these arms): of the
            candidates it reproduces most of table 4.7 (results/tadah/README.md).
        duration: Duration of the arm stage's trajectories and of the figs. 4.6 / 4.7 sweeps
            [s] (the thesis's 200 steps of 0.01 s). The arm objectives enter eq. 4.13
            normalised by the grid's maxima, in which the duration's scale divides out; the
            base stage searches its duration (``max_duration``).
        max_duration: Mission time budget: the longest trajectory duration one sub-mission
            may take [s]. The base is the smallest form factor whose minimum feasible
            duration is within it. Default 60 s, derived from the assembly timeline: the
            telescope needs 18 BP modules + 108 PM sub-assemblies = 126 missions of 4
            sub-missions, 504 trajectories, i.e. 8.4 h of robot motion at 60 s each, under
            half of the ~20 h the thesis (sec. A.5) quotes as the reason not to assemble one
            8 m truss from struts; and 60 s is 0.07 % of a GEO orbit (86 164 s), which keeps
            sec. 3.2's assumption "arm actuation time is short, so orbital effects are
            negligible".
        duration_search_min: Shortest duration the search tries [s]; a condition that holds
            there is reported as holding at "<= duration_search_min".
        duration_search_max: Longest duration the search tries [s]; a condition that fails
            there is reported as beyond the search. None (default): 5 x ``max_duration``
            (durations far past the budget do not change the design; they cost the most).
        duration_rtol: Relative width of the final bracket of each minimum duration [-].
        duration_sweep: Durations at which every form factor is simulated for the torque vs
            duration figure and the 1/T^2 fit [s] (the search adds its own evaluations).
        dt: Integration step and reference sample interval [s].
        grid_min: Smallest grid link length [m] (default 0.05: table 4.7's 'Pre' l4 = 0.05 m
            is on the grid, so it starts at 0.05, not at the 0.1 m of fig. 4.4's grid).
        grid_max: Largest grid link length [m] (sec. 4.4.1: 0.3).
        grid_step: Grid increment [m] (sec. 4.4.1: 0.05).
        max_reach: PR_03: reach must be < this [m]; also sets link 2 = min(grid_max,
            max_reach / (Nm - 2)) (sec. 4.4.1; Nm - 2 links have a length, l_1 = l_Nm = 0).
        max_arm_mass: DR_02: arm mass must be < this [kg].
        arm_form_factor: Base the arm is optimised on (table 3.4 name).
        arm_mode: Base mode of the arm stage, ``"free_flying"`` (FR_02) or ``"free_floating"``.
        nm_maxfev: Nelder-Mead budget of cost evaluations (0 skips the refinement).
        nm_xatol: Nelder-Mead link-length tolerance [m].
        nm_fatol: Nelder-Mead cost tolerance [-].
        nm_radius: Half-width of an optional refinement box around the best grid point, in
            grid steps per free link. 0 (default): no box, Nelder-Mead finds the minimum
            bounded only by l >= 0, PR_03 and DR_02 (issue 29: the 0.3-step box of table 4.7's
            |Final - Pre| <= 0.015 m stopped the search on the box in every link; with our
            objectives the unboxed minimum lies on the PR_03 bound, results/tadah).
        form_factors: Form factors tried for the base, smallest first (table 3.4 order).
        check_torque: Enable condition 1 (reaction-wheel torque, eqs. 4.14-4.16).
        check_power: Enable condition 2 (table 4.5 power). Off by default: the thesis had to
            drop it (no form factor had enough power, sec. 4.4.3); it is always reported.
        check_fuel: Enable condition 3 (fuel by eq. 4.17 with table 4.6 thrusters).
        max_base_mass: DR_01: base + thruster + fuel mass limit [kg] used by condition 3.
        random_trajectories: Random trajectories for figs. 4.6 / 4.7 (thesis: 6).
        sweep_links: Arm of the figs. 4.6 / 4.7 sweep [m] (sec. 4.4.2's "arbitrary 5 d.o.f.
            manipulator": l1 = 0, l2 = 0.2, l3 = 0.2, l4 = 0.1, l5 = 0).
        mounts: Arm mounts compared in the sweep (:data:`MOUNTS`).
        random_joint_range_deg: Random final joint angles are uniform in +-this [deg].
        seed: Seed of the random trajectories.
        pid: The PID tuning (eq. 4.1).
        out: Run folder (None: no files).
        usd: Write the optimal robot as USD.
        plots: Write the figures.

    """

    mission: str = "inner_bp"
    joints: tuple[int, ...] = (5,)
    weights: tuple[float, ...] = DEFAULT_WEIGHTS
    objective: str = DEFAULT_OBJECTIVE
    duration: float = 2.0
    max_duration: float = DEFAULT_MAX_DURATION
    duration_search_min: float = 1.0
    duration_search_max: float | None = None
    duration_rtol: float = 0.005
    duration_sweep: tuple[float, ...] = (2.0, 6.0, 20.0)
    dt: float = 0.01
    grid_min: float = 0.05
    grid_max: float = 0.3
    grid_step: float = 0.05
    max_reach: float = 1.0
    max_arm_mass: float = 10.0
    arm_form_factor: str = "24U"
    arm_mode: str = "free_flying"
    nm_maxfev: int = 300
    nm_xatol: float = 1e-3
    nm_fatol: float = 1e-4
    nm_radius: float = 0.0
    form_factors: tuple[str, ...] = tuple(FORM_FACTORS)
    check_torque: bool = True
    check_power: bool = False
    check_fuel: bool = True
    max_base_mass: float = 100.0
    random_trajectories: int = 6
    random_joint_range_deg: float = 45.0
    sweep_links: tuple[float, ...] = (0.0, 0.2, 0.2, 0.1, 0.0)
    mounts: tuple[str, ...] = MOUNTS
    seed: int = 0
    pid: PIDConfig = field(default_factory=PIDConfig)
    out: str | None = None
    usd: bool = True
    plots: bool = True

    def __post_init__(self):
        object.__setattr__(self, "mission", resolve_mission_name(self.mission))
        object.__setattr__(self, "weights", check_weights(self.weights))
        check_objective(self.objective)
        joints = tuple(int(j) for j in self.joints)
        if not joints or any(j not in (5, 6, 7) for j in joints):
            raise ValueError(
                f"joints={self.joints!r} is not allowed: table 3.3 gives "
                "trajectories for 5, 6 and 7 joints"
            )
        object.__setattr__(self, "joints", joints)
        ffs = tuple(self.form_factors)
        for f in (*ffs, self.arm_form_factor):
            if f not in FORM_FACTORS:
                raise ValueError(
                    f"form factor {f!r} is not allowed: choose from {list(FORM_FACTORS)}"
                )
        if not ffs:
            raise ValueError("form_factors=() is not allowed: give at least one")
        order = list(FORM_FACTORS)
        object.__setattr__(self, "form_factors", tuple(sorted(ffs, key=order.index)))
        if self.arm_mode not in BASE_MODES:
            raise ValueError(f"arm_mode={self.arm_mode!r} is not allowed: {list(BASE_MODES)}")
        names = [
            "duration",
            "max_duration",
            "duration_search_min",
            "duration_rtol",
            "dt",
            "grid_min",
            "grid_max",
            "grid_step",
            "max_reach",
            "max_arm_mass",
            "max_base_mass",
            "nm_xatol",
            "nm_fatol",
        ]
        if self.duration_search_max is not None:
            names.append("duration_search_max")
        for name in names:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r} is not allowed: give a finite number > 0")
        hi = self.search_max
        if not self.duration_search_min < hi:
            raise ValueError(
                f"duration_search_min={self.duration_search_min} must be < duration_search_max={hi}"
            )
        if not self.duration_search_min <= self.max_duration <= hi:
            raise ValueError(
                f"max_duration={self.max_duration} is not allowed: it must lie in "
                f"[duration_search_min, duration_search_max] = "
                f"[{self.duration_search_min}, {hi}] s"
            )
        if self.duration_rtol >= 0.05:
            raise ValueError(
                f"duration_rtol={self.duration_rtol} is not allowed: give < 0.05 "
                "(the chosen base must fail at 0.9x its minimum duration)"
            )
        for name in ("duration", "max_duration", "duration_search_min"):
            if getattr(self, name) < self.dt:
                raise ValueError(
                    f"{name}={getattr(self, name)} is not allowed: it must be at "
                    f"least one step dt={self.dt} s"
                )
        sweep = tuple(float(x) for x in self.duration_sweep)
        if not sweep or any(not (math.isfinite(x) and x >= self.dt) for x in sweep):
            raise ValueError(
                f"duration_sweep={self.duration_sweep!r} is not allowed: give "
                f"one or more finite durations >= dt = {self.dt} s"
            )
        object.__setattr__(self, "duration_sweep", tuple(sorted(set(sweep))))
        if not (
            isinstance(self.nm_radius, (int, float))
            and math.isfinite(self.nm_radius)
            and self.nm_radius >= 0
        ):
            raise ValueError(
                f"nm_radius={self.nm_radius!r} is not allowed: give a finite "
                "number of grid steps >= 0 (0: no refinement box)"
            )
        links = tuple(float(x) for x in self.sweep_links)
        if (
            len(links) < 2
            or links[0] != 0.0
            or any(not (math.isfinite(x) and x >= 0) for x in links)
        ):
            raise ValueError(
                f"sweep_links={self.sweep_links!r} is not allowed: give Nm >= 2 "
                "finite lengths >= 0 [m] with l1 = 0 (fig. 4.2)"
            )
        object.__setattr__(self, "sweep_links", links)
        mounts = tuple(self.mounts)
        if not mounts or any(m not in MOUNTS for m in mounts):
            raise ValueError(f"mounts={self.mounts!r} is not allowed: choose from {list(MOUNTS)}")
        object.__setattr__(self, "mounts", mounts)
        if self.grid_min > self.grid_max:
            raise ValueError(f"grid_min={self.grid_min} > grid_max={self.grid_max} is not allowed")
        if self.nm_maxfev < 0 or self.random_trajectories < 1:
            raise ValueError("nm_maxfev must be >= 0 and random_trajectories >= 1")
        self._check_sizes()

    def _check_sizes(self) -> None:
        """Bound what the run would simulate (issue 30): trajectory samples (``duration /
        dt`` of every trajectory, :data:`~warp_spacebot.missions.trajectories.
        MAX_TRAJECTORY_STEPS`), grid rows, random trajectories and Nelder-Mead evaluations;
        a typo past them would run out of memory or for days instead of failing here."""
        from warp_spacebot.missions.trajectories import MAX_TRAJECTORY_STEPS

        for name, v in (
            ("duration", self.duration),
            ("max_duration", self.max_duration),
            ("duration_search_max", self.search_max),
            *(("duration_sweep", x) for x in self.duration_sweep),
        ):
            steps = float(v) / float(self.dt)
            if steps > MAX_TRAJECTORY_STEPS + 0.5:
                raise ValueError(
                    f"{name}={v!r} with dt={self.dt!r} is not allowed: {steps:.6g} steps; "
                    f"allowed: at most {MAX_TRAJECTORY_STEPS} steps per trajectory ({name} / dt)"
                )
        n = int(math.floor((self.grid_max - self.grid_min) / self.grid_step + 1e-9)) + 1
        rows = n ** max(max(self.joints) - 3, 0)
        if rows > MAX_GRID_ROWS:
            raise ValueError(
                f"grid_step={self.grid_step!r} gives {n} values per link on "
                f"[{self.grid_min}, {self.grid_max}] m, {rows} grid arms for "
                f"{max(self.joints)} joints; allowed: at most {MAX_GRID_ROWS} arms (a larger "
                "grid_step, or fewer joints)"
            )
        for name, v, hi in (
            ("random_trajectories", self.random_trajectories, MAX_RANDOM_TRAJECTORIES),
            ("nm_maxfev", self.nm_maxfev, MAX_NM_EVALUATIONS),
        ):
            if v > hi:
                raise ValueError(f"{name}={v!r} is not allowed: at most {hi}")

    @property
    def search_max(self) -> float:
        """The resolved ``duration_search_max`` [s] (5 x ``max_duration`` when None)."""
        return (
            5.0 * float(self.max_duration)
            if self.duration_search_max is None
            else float(self.duration_search_max)
        )

    def replace(self, **changes) -> TadahConfig:
        """Return a validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """Return the resolved config as plain JSON data."""
        return dataclasses.asdict(self)
