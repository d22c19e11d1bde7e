"""RobotDesign: table 3.4 form factors, validation errors, and the derived body properties."""

import math

import numpy as np
import pytest
import torch

from warp_spacebot import FORM_FACTORS, RobotDesign
from warp_spacebot.design import TADAH_INNER_BP_ARM, Payload
from warp_spacebot.kernels.articulation import joint_axes
from warp_spacebot.sim import SpaceRobotSim


def test_form_factors_follow_table_3_4():
    assert list(FORM_FACTORS) == ["3U", "6U", "12U", "18U", "24U", "27U"]
    assert FORM_FACTORS["24U"].dims == (0.4, 0.2, 0.3)
    assert FORM_FACTORS["27U"].mass_range == (35.0, 40.0)
    for name, ff in FORM_FACTORS.items():
        d = RobotDesign.from_form_factor(name)
        lo, hi = ff.mass_range
        assert lo < d.base_mass <= hi and d.base_dims == ff.dims and d.form_factor == name
        assert d.link_lengths == TADAH_INNER_BP_ARM and d.nm == 5


def test_default_arm_meets_requirements():
    d = RobotDesign.from_form_factor("24U")
    assert d.reach == pytest.approx(0.602)  # table 4.7 final, inner BP, 5 d.o.f.
    assert d.reach < 1.0 and d.arm_mass < 10.0  # PR_03, DR_02
    assert joint_axes(5) == (0, 2, 2, 2, 0) and joint_axes(2) == (0, 0)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(base_dims=(0.0, 0.1, 0.1), base_mass=5.0), r"base_dims\.dx=0\.0.*> 0"),
        (dict(base_dims=(0.1, -0.1, 0.1), base_mass=5.0), r"base_dims\.dy=-0\.1"),
        (dict(base_dims=(0.1, 0.1, 0.1), base_mass=0.0), r"base_mass=0\.0.*> 0"),
        (dict(base_dims=(0.1, 0.1, 0.1), base_mass=float("nan")), r"base_mass=nan.*finite"),
        (dict(base_dims=(0.1, 0.1, float("inf")), base_mass=5.0), r"base_dims\.dz=inf.*finite"),
        (dict(base_dims=(0.1, 0.1, 0.1), base_mass=5.0, link_lengths=(0.0,)), r"Nm >= 2"),
        (
            dict(base_dims=(0.1, 0.1, 0.1), base_mass=5.0, link_lengths=(0.0, -0.2, 0.1)),
            r"l_2\)=-0\.2.*>= 0",
        ),
        (
            dict(base_dims=(0.1, 0.1, 0.1), base_mass=5.0, link_lengths=(0.1, 0.2, 0.1)),
            r"l_1\)=0\.1.*must be 0",
        ),
        (
            dict(base_dims=(0.1, 0.1, 0.1), base_mass=5.0, payload=Payload(-1.0, (0.1, 0.1, 0.1))),
            r"payload\.mass=-1\.0",
        ),
        (
            dict(base_dims=(0.1, 0.1, 0.1), base_mass=5.0, payload=Payload(2.0, (0.0, 0.1, 0.1))),
            r"payload\.size\.x=0\.0",
        ),
        (
            dict(base_dims=(0.1, 0.1, 0.1), base_mass=5.0, link_lengths=(0.0, float("nan"), 0.1)),
            r"l_2\)=nan",
        ),
    ],
)
def test_bad_designs_raise_with_field_value_and_range(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RobotDesign(**kwargs)


def test_form_factor_errors():
    with pytest.raises(ValueError, match=r"form_factor='5U'.*3U"):
        RobotDesign.from_form_factor("5U")
    with pytest.raises(ValueError, match=r"base_mass=8\.5.*3U.*4\.0 < base_mass <= 8\.0"):
        RobotDesign.from_form_factor("3U", base_mass=8.5)
    with pytest.raises(ValueError, match=r"base_mass=4\.0"):  # the range is open at the bottom
        RobotDesign.from_form_factor("3U", base_mass=4.0)


def test_body_properties_match_closed_form():
    """The design kernel against hand formulas: box inertia, total masses, COM of the arm."""
    d = RobotDesign.from_form_factor("12U").with_payload(13.2, (0.5, 0.4, 0.3))
    props = SpaceRobotSim(d).body_properties()
    dx, dy, dz = d.base_dims
    m = d.base_mass
    box = [m / 12 * (dy**2 + dz**2), m / 12 * (dx**2 + dz**2), m / 12 * (dx**2 + dy**2)]
    assert np.allclose(props["inertia"][0, 0].numpy(), box)
    assert math.isclose(float(props["mass"][0, 1:].sum()), d.arm_mass + 13.2, rel_tol=1e-12)
    assert math.isclose(float(props["mass"].sum()), d.total_mass, rel_tol=1e-12)
    # Joint frames: the shoulder at the +X face, then one link length per joint.
    offs = props["joint_offset"][0].numpy()
    assert np.allclose(offs[0], [dx / 2, 0, 0])
    assert np.allclose(offs[1:, 0], d.link_lengths[:-1]) and np.allclose(offs[:, 1:], 0)
    ee = props["ee_offset"][0].numpy()
    assert np.allclose(ee, [d.link_lengths[-1] + d.end_effector.height, 0, 0])
    # Last body: the payload box centre sits half its x size past the iSSI face.
    lm = d.link_model
    parts = [
        (lm.actuator_mass, 0.0),
        (0.9, d.link_lengths[-1] + 0.024),
        (13.2, d.link_lengths[-1] + 0.048 + 0.25),
    ]
    x_c = sum(mi * xi for mi, xi in parts) / sum(mi for mi, _ in parts)
    assert math.isclose(float(props["com"][0, -1, 0]), x_c, rel_tol=1e-12)
    assert (props["inertia"] > 0).all()
    assert torch.equal(props["joint_axis"], torch.tensor([0, 2, 2, 2, 0]))


@pytest.mark.parametrize(
    "field, value", [("base_dims", "abc"), ("base_dims", "123"), ("link_lengths", 5)]
)
def test_non_numeric_sequences_name_the_field(field, value):
    kw = {"base_dims": (0.4, 0.2, 0.3), "base_mass": 30.0, field: value}
    with pytest.raises(ValueError, match=rf"{field}=.*is not allowed: give a sequence"):
        RobotDesign(**kw)
