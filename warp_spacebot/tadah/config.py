"""Configuration of a Ta-DAH Design run (frozen; one docstring per field with its unit)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from warp_spacebot.design import FORM_FACTORS
from warp_spacebot.tadah.objectives import DEFAULT_WEIGHTS, check_weights
from warp_spacebot.tadah.pid import BASE_MODES, PIDConfig

__all__ = ["TadahConfig", "resolve_mission_name"]


def resolve_mission_name(name: str) -> str:
    """``"inner-bp"`` / ``"Inner BP"`` -> ``"inner_bp"``; raises ValueError for unknown ones."""
    from warp_spacebot.missions import MISSION_NAMES

    key = str(name).strip().lower().replace("-", "_").replace(" ", "_")
    if key not in MISSION_NAMES:
        allowed = ", ".join(m.replace("_", "-") for m in MISSION_NAMES)
        raise ValueError(f"mission={name!r} is not allowed: choose one of {allowed}")
    return key


@dataclass(frozen=True)
class TadahConfig:
    """A Ta-DAH Design run (thesis sec. 4.3, fig. 4.1).

    Attributes:
        mission: ``"inner_bp"``, ``"outer_bp"`` or ``"pm"`` (``-`` accepted for ``_``).
        joints: Arm joint counts Nm to design, one design each (table 3.3 covers 5, 6, 7).
        weights: Eq. 4.13 weights (w1..w5), finite and >= 0.
        duration: Duration of every sub-mission trajectory [s] (thesis: 200 x 0.01 s).
        dt: Integration step and reference sample interval [s].
        grid_min: Smallest grid link length [m] (sec. 4.4.1: 0.1).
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
        form_factors: Form factors tried for the base, smallest first (table 3.4 order).
        check_torque: Enable condition 1 (reaction-wheel torque, eqs. 4.14-4.16).
        check_power: Enable condition 2 (table 4.5 power). Off by default: the thesis had to
            drop it (no form factor had enough power, sec. 4.4.3); it is always reported.
        check_fuel: Enable condition 3 (fuel by eq. 4.17 with table 4.6 thrusters).
        max_base_mass: DR_01: base + thruster + fuel mass limit [kg] used by condition 3.
        random_trajectories: Random trajectories for figs. 4.6 / 4.7 (thesis: 6).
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
    duration: float = 2.0
    dt: float = 0.01
    grid_min: float = 0.1
    grid_max: float = 0.3
    grid_step: float = 0.05
    max_reach: float = 1.0
    max_arm_mass: float = 10.0
    arm_form_factor: str = "24U"
    arm_mode: str = "free_flying"
    nm_maxfev: int = 60
    nm_xatol: float = 1e-3
    nm_fatol: float = 1e-4
    form_factors: tuple[str, ...] = tuple(FORM_FACTORS)
    check_torque: bool = True
    check_power: bool = False
    check_fuel: bool = True
    max_base_mass: float = 100.0
    random_trajectories: int = 6
    random_joint_range_deg: float = 45.0
    seed: int = 0
    pid: PIDConfig = field(default_factory=PIDConfig)
    out: str | None = None
    usd: bool = True
    plots: bool = True

    def __post_init__(self):
        object.__setattr__(self, "mission", resolve_mission_name(self.mission))
        object.__setattr__(self, "weights", check_weights(self.weights))
        joints = tuple(int(j) for j in self.joints)
        if not joints or any(j not in (5, 6, 7) for j in joints):
            raise ValueError(f"joints={self.joints!r} is not allowed: table 3.3 gives "
                             "trajectories for 5, 6 and 7 joints")
        object.__setattr__(self, "joints", joints)
        ffs = tuple(self.form_factors)
        for f in (*ffs, self.arm_form_factor):
            if f not in FORM_FACTORS:
                raise ValueError(f"form factor {f!r} is not allowed: choose from "
                                 f"{list(FORM_FACTORS)}")
        if not ffs:
            raise ValueError("form_factors=() is not allowed: give at least one")
        order = list(FORM_FACTORS)
        object.__setattr__(self, "form_factors", tuple(sorted(ffs, key=order.index)))
        if self.arm_mode not in BASE_MODES:
            raise ValueError(f"arm_mode={self.arm_mode!r} is not allowed: {list(BASE_MODES)}")
        for name in ("duration", "dt", "grid_min", "grid_max", "grid_step", "max_reach",
                     "max_arm_mass", "max_base_mass", "nm_xatol", "nm_fatol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r} is not allowed: give a finite number > 0")
        if self.grid_min > self.grid_max:
            raise ValueError(f"grid_min={self.grid_min} > grid_max={self.grid_max} is not allowed")
        if self.nm_maxfev < 0 or self.random_trajectories < 1:
            raise ValueError("nm_maxfev must be >= 0 and random_trajectories >= 1")

    def replace(self, **changes) -> TadahConfig:
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """The resolved config as plain JSON data."""
        return dataclasses.asdict(self)
