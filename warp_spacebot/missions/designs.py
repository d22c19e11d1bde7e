"""The thesis's robot designs for the three assembly missions, as :class:`RobotDesign` s.

* Ta-DAH Design (ch. 4): the final 5-joint arms of table 4.7 on the form factors of fig. 4.8
  (24U for the inner and outer BP missions, 27U for the PM mission). The thesis does not give
  the base mass inside the form factor's range; we use the middle of the range of table 3.4
  (:meth:`RobotDesign.from_form_factor`). The 6-joint arms of table 4.7 lost to the 5-joint
  ones (sec. 4.5) and are not included. Thesis slips, noted and left: table 4.7 prints a total
  reach of 0.615 m for the PM arm whose links sum to 0.515 m (we use the links); sec. 5.2.7
  quotes a 3 : 1 base-to-payload mass ratio for the BP robots, i.e. about 40 kg, above the
  24U range of table 3.4 (30-35 kg).
* ORCHID (sec. 5.2.7): the design vectors ``v = [l_2, l_3, l_4, d_x, d_y, d_z, m_sc]``
  (eq. 5.21) of the 11-DOF system (a 5-joint arm, l_1 = l_5 = 0), with no form factor (the
  bases are outside table 3.4, as the thesis says).
"""

from __future__ import annotations

from warp_spacebot.design import RobotDesign

__all__ = ["TADAH_FINAL", "ORCHID_V", "thesis_designs", "orchid_design"]

#: Table 4.7 'Final' 5-joint arms: mission -> (form factor of fig. 4.8, (l_2, l_3, l_4) [m]).
TADAH_FINAL: dict[str, tuple[str, tuple[float, float, float]]] = {
    "inner_bp": ("24U", (0.298, 0.252, 0.052)),
    "outer_bp": ("24U", (0.298, 0.252, 0.052)),
    "pm": ("27U", (0.315, 0.151, 0.049)),
}

#: Sec. 5.2.7 ORCHID design vectors [l_2, l_3, l_4 [m], d_x, d_y, d_z [m], m_sc [kg]].
ORCHID_V: dict[str, tuple[float, ...]] = {
    "inner_bp": (0.0, 0.0, 0.5, 0.8, 0.8, 0.3, 97.0),
    "outer_bp": (0.4, 0.4, 0.1, 1.3, 1.1, 0.7, 80.0),
    "pm": (0.6, 0.0, 0.0, 1.5, 1.8, 1.3, 81.0),
}


def orchid_design(v) -> RobotDesign:
    """A 5-joint robot from an ORCHID design vector ``v`` (eq. 5.21), 7 values."""
    v = tuple(float(x) for x in v)
    if len(v) != 7:
        raise ValueError(f"v={v!r} is not allowed: give 7 values [l2, l3, l4, dx, dy, dz, m_sc]")
    l2, l3, l4, dx, dy, dz, m = v
    return RobotDesign(base_dims=(dx, dy, dz), base_mass=m, link_lengths=(0.0, l2, l3, l4, 0.0))


def thesis_designs() -> dict[str, RobotDesign]:
    """``{"tadah_inner_bp", "tadah_outer_bp", "tadah_pm", "orchid_inner_bp",
    "orchid_outer_bp", "orchid_pm"} -> RobotDesign`` (module docstring)."""
    out = {}
    for mission, (ff, (l2, l3, l4)) in TADAH_FINAL.items():
        out[f"tadah_{mission}"] = RobotDesign.from_form_factor(
            ff, link_lengths=(0.0, l2, l3, l4, 0.0)
        )
    for mission, v in ORCHID_V.items():
        out[f"orchid_{mission}"] = orchid_design(v)
    return out
