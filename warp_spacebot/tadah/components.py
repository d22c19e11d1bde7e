"""Ta-DAH Design data as printed: base components (tables 4.4-4.6), results (4.7, 4.8).

Notes on the printed tables (decisions, listed in the report):

* Table 4.4 lists a "Microsat CMG array" row with no values; it is kept with ``None`` torque
  and never selected.
* "Required Form Factor" of table 4.4 is read as the smallest form factor (in U) that can
  house the wheel; a wheel fits a base of ``n`` U when ``required_u <= n``.
* Table 4.5's 27U power (14.28 W) is lower than 24U's (17.9 W), as printed (27U is a cube
  with less face area on the powered faces).
* Table 4.6 gives I_sp in N s/kg (so 40-70 N s/kg, i.e. 4-7 s: cold gas, approximated).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "ReactionWheel",
    "Thruster",
    "REACTION_WHEELS",
    "FORM_FACTOR_POWER",
    "THRUSTERS",
    "form_factor_units",
    "THESIS_TABLE_4_7",
    "THESIS_TABLE_4_8",
]


@dataclass(frozen=True)
class ReactionWheel:
    """A COTS reaction wheel (table 4.4).

    Attributes:
        name: System name.
        max_torque: Max torque per axis [N m] (printed in mN m), None where not printed.
        max_speed_rpm: Max speed [rpm], None where not printed.
        required_u: Smallest form factor that houses it [U], None where not printed.

    """

    name: str
    max_torque: float | None
    max_speed_rpm: float | None
    required_u: int | None


@dataclass(frozen=True)
class Thruster:
    """A cold-gas linear thruster (table 4.6).

    Attributes:
        name: System name.
        isp: Specific impulse [N s/kg].
        wet_mass: Wet mass [kg] (printed in g).
        max_power: Max power consumption [W].

    """

    name: str
    isp: float
    wet_mass: float
    max_power: float


#: Table 4.4: reaction wheels (torque converted from mN m to N m).
REACTION_WHEELS: tuple[ReactionWheel, ...] = (
    ReactionWheel("UniSat-7", 3.7e-3, 7000.0, 12),
    ReactionWheel("SatBus 4RW0", 5.9e-3, 6500.0, 12),
    ReactionWheel("RSI 12-75", 90e-3, 7500.0, 24),
    ReactionWheel("HoneyBee Robotics", 112e-3, 12000.0, 24),
    ReactionWheel("Microsat CMG array", None, None, None),
    ReactionWheel("Bradford RW", 265e-3, 4000.0, 27),
)

#: Table 4.5: orbit-average power of body-mounted panels in GEO per form factor [W].
FORM_FACTOR_POWER: dict[str, float] = {
    "3U": 4.76,
    "6U": 8.97,
    "12U": 9.52,
    "18U": 13.7,
    "24U": 17.9,
    "27U": 14.28,
}

#: Table 4.6: cold-gas thrusters (wet mass converted from g to kg).
THRUSTERS: tuple[Thruster, ...] = (
    Thruster("NASA's C-Pod Micro", 40.0, 1.244, 5.0),
    Thruster("CuSP", 70.0, 0.690, 11.0),
    Thruster("AFRL Propulsion Unit", 70.0, 1.005, 15.0),
)


def form_factor_units(name: str) -> int:
    """``"24U"`` -> 24."""
    return int(str(name).rstrip("Uu"))


def _table_4_7_row(pre, final, pre_cost: float, final_cost: float, reach: float) -> dict:
    return {
        "pre": pre,
        "final": final,
        "pre_cost": pre_cost,
        "final_cost": final_cost,
        "reach": reach,
    }


#: Table 4.7 as printed: ``THESIS_TABLE_4_7[mission][nm]`` = ``{"pre": (l2, ..), "final":
#: (l2, ..), "pre_cost", "final_cost", "reach"}`` [m]. Outer BP repeats inner BP. The PM
#: 5-joint 'Final' reach is printed as 0.615 m, its links sum to 0.515 m (a thesis slip,
#: noted in :mod:`warp_spacebot.missions.designs`); ``reach`` is the printed value.
THESIS_TABLE_4_7: dict[str, dict[int, dict]] = {
    m: {
        5: _table_4_7_row((0.3, 0.25, 0.05), (0.298, 0.252, 0.052), 436.0, 424.0, 0.602),
        6: _table_4_7_row(
            (0.25, 0.15, 0.2, 0.15), (0.246, 0.158, 0.21, 0.151), 6685.0, 1673.0, 0.765
        ),
    }
    for m in ("inner_bp", "outer_bp")
}
THESIS_TABLE_4_7["pm"] = {
    5: _table_4_7_row((0.3, 0.15, 0.05), (0.315, 0.151, 0.049), 500.0, 439.0, 0.615),
    6: _table_4_7_row(
        (0.25, 0.15, 0.15, 0.15), (0.263, 0.151, 0.151, 0.139), 4270.0, 1475.0, 0.704
    ),
}

#: Table 4.8 as printed: ``THESIS_TABLE_4_8[mission][nm]`` = ((power [W], fuel [kg]) per
#: sub-task: relocate, grasp, relocate, fine manipulation). The thesis lists the grasp
#: without payload; ours carries it (table 5.4, :mod:`warp_spacebot.missions.missions`).
THESIS_TABLE_4_8: dict[str, dict[int, tuple]] = {
    m: {
        5: ((297, 5.9), (94, 0.3), (297, 4.2), (73, 0.2)),
        6: ((441, 2.1), (26418, 16.5), (441, 2.4), (309650, 10.63)),
    }
    for m in ("inner_bp", "outer_bp")
}
THESIS_TABLE_4_8["pm"] = {
    5: ((297, 6.3), (89, 0.2), (297, 4.5), (272, 0.18)),
    6: ((441, 2.5), (33034, 11.9), (442, 1.83), (755890, 10.59)),
}
