"""Issue 30, item 6: physical bounds (``warp_spacebot.validation.BOUNDS``) on the design and
config quantities, stated in the error; a design field's value of the wrong type (a string,
a bool) is refused naming the field, not converted or left to a bare ``TypeError``."""

import math

import numpy as np
import pytest

from warp_spacebot.cli import main
from warp_spacebot.design import ActuatorLimits, EndEffector, LinkMassModel, Payload, RobotDesign
from warp_spacebot.validation import BOUNDS, bound_text, in_bounds

BASE = {"base_dims": (0.4, 0.2, 0.3), "base_mass": 30.0}


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"base_mass": "30"}, r"base_mass='30' is not allowed: it must be a number, not a str"),
        ({"base_mass": True}, r"base_mass=True is not allowed: it must be a number, not a bool"),
        ({"base_mass": np.bool_(True)}, r"base_mass=.*not a bool"),
        ({"base_mass": None}, r"base_mass=None is not allowed: it must be a number, not a None"),
        ({"joint_limits": "3"}, r"joint_limits='3' is not allowed"),
        ({"base_dims": (0.4, True, 0.3)}, r"base_dims=\(0\.4, True, 0\.3\) is not allowed"),
        ({"base_dims": ("0.4", 0.2, 0.3)}, r"base_dims=.* give a sequence of numbers"),
        ({"link_lengths": (0.0, "0.3", 0.2, 0.05, 0.0)}, r"link_lengths=.* is not allowed"),
        ({"payload": Payload("13", (0.1, 0.1, 0.1))}, r"payload\.mass='13' is not allowed"),
        ({"payload": Payload(1.0, (0.1, False, 0.1))}, r"payload\.size=.* is not allowed"),
    ],
)
def test_a_value_of_the_wrong_type_names_the_field(changes, match):
    with pytest.raises(ValueError, match=match):
        RobotDesign(**{**BASE, **changes})


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"base_mass": 1e300}, r"base_mass=1e\+300 .* \(0, 100000\] kg"),
        ({"base_mass": 1e5 * (1 + 1e-9)}, r"base_mass=.* \(0, 100000\] kg"),
        ({"base_dims": (1e300, 0.2, 0.3)}, r"base_dims\.dx=1e\+300 .* \(0, 100\] m"),
        ({"base_dims": (0.4, 0.2, 101.0)}, r"base_dims\.dz=101\.0 .* \(0, 100\] m"),
        ({"link_lengths": (0.0, 1e200, 0.2, 0.05, 0.0)}, r"l_2\)=1e\+200 .* \[0, 100\] m"),
        ({"link_lengths": (0.0, 0.3, 0.2, 0.05, 150.0)}, r"l_5\)=150\.0 .*\[0, 100\] m"),
        ({"payload": Payload(1e30, (0.5, 0.5, 0.5))}, r"payload\.mass=1e\+30 .* kg"),
        ({"payload": Payload(10.0, (0.5, 1e30, 0.5))}, r"payload\.size\.y=1e\+30 .* m"),
        ({"link_model": LinkMassModel(tube_density=1e9)}, r"tube_density=.* kg/m\^3"),
        ({"link_model": LinkMassModel(actuator_mass=1e6)}, r"actuator_mass=.* kg"),
        ({"end_effector": EndEffector(diameter=1e3)}, r"end_effector\.diameter=1000\.0 .* m"),
        ({"mount_offset": (0.0, 1e40, 0.0)}, r"mount_offset=.* \[-100, 100\] m"),
        ({"joint_limits": 170.0}, r"joint_limits=170\.0 .* rad"),  # degrees given as radians
    ],
)
def test_huge_finite_values_are_refused_with_the_bound(changes, match):
    with pytest.raises(ValueError, match=match):
        RobotDesign(**{**BASE, **changes})


def test_the_bounds_are_inclusive_and_cover_every_thesis_design():
    RobotDesign(base_dims=(100.0, 100.0, 100.0), base_mass=1e5, link_lengths=(0.0, 100.0))
    from warp_spacebot.missions.designs import thesis_designs

    for name, d in thesis_designs().items():  # built, so validated: every one in bounds
        assert d.base_mass <= BOUNDS["mass"].high and max(d.base_dims) <= 100, name
    assert in_bounds(0.0, "length", low_open=False) and not in_bounds(0.0, "length")
    assert not in_bounds(True, "mass") and not in_bounds(float("inf"), "mass")
    assert bound_text("mass") == "a finite number in (0, 100000] kg"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"base_force": 1e30}, r"ActuatorLimits\.base_force=1e\+30 .* N"),
        ({"base_torque": 2e6}, r"ActuatorLimits\.base_torque=.* N m"),
        ({"servo_bandwidth": 1e9}, r"servo_bandwidth=.* rad/s"),
        ({"joint_torque": (30.0, 30.0, 1e30, 30.0, 30.0)}, r"joint_torque=.* N m"),
        ({"joint_rate": 1e12}, r"joint_rate=.* rad/s"),
        ({"base_force": "5"}, r"ActuatorLimits\.base_force='5' .* not a str"),
    ],
)
def test_actuator_limits_are_bounded(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ActuatorLimits(**kwargs)


@pytest.mark.parametrize(
    ("field", "value", "allowed"),
    [
        ("reset_noise_position", 1e30, "[0, 100] m"),
        ("reset_noise_position", 101.0, "[0, 100] m"),
        ("reset_noise_joint", 1e30, "rad"),
        ("tolerance", 1e30, "None or a finite number in (0, 100] m"),
        ("start_radius", (0.1, 1e20), "r_max <= 100 [m]"),
        ("dt", 1e9, "(0, 1e+07] s"),
        ("speed_tolerance", 1e5, "m/s"),
        ("substeps", 10**9, "an int in [1, 10000]"),
    ],
)
def test_space_robot_config_bounds(field, value, allowed):
    from warp_spacebot.envs.space_robot import SpaceRobotConfig

    with pytest.raises(ValueError, match=rf"SpaceRobotConfig\.{field}=") as info:
        SpaceRobotConfig(**{field: value})
    assert allowed in str(info.value)
    SpaceRobotConfig(reset_noise_position=100.0)  # the edge itself is allowed


@pytest.mark.parametrize(
    ("cls", "field", "value", "allowed"),
    [
        ("CartPoleConfig", "pole_length", 1e200, "(0, 100] m"),
        ("CartPoleConfig", "cart_mass", 2e5, "(0, 100000] kg"),
        ("CartPoleConfig", "gravity", 1e9, "m/s^2"),
        ("PendulumConfig", "dt", 1e9, "(0, 1e+07] s"),
        ("MountainCarConfig", "car_mass", 1e30, "kg"),
    ],
)
def test_classic_config_bounds(cls, field, value, allowed):
    import warp_spacebot.envs.classic as classic

    with pytest.raises(ValueError, match=rf"{cls}\.{field}=") as info:
        getattr(classic, cls)(**{field: value})
    assert allowed in str(info.value)
    getattr(classic, cls)()  # the defaults are inside


@pytest.mark.parametrize(
    ("argv", "text"),
    [
        (["--base-dims", "1e300", "0.2", "0.3", "--base-mass", "30"], "base_dims.dx=1e+300"),
        (["--base-dims", "0.4", "0.2", "0.3", "--base-mass", "1e300"], "base_mass=1e+300"),
        (["--base-dims", "0.4", "0.2", "0.3", "--base-mass", "4e38"], "(0, 100000] kg"),
        (["--form-factor", "24U", "--links", "0", "1e200", "0.2", "0.05", "0"], "l_2)=1e+200"),
    ],
)
def test_usd_robot_refuses_values_that_would_overflow_float32(tmp_path, capsys, argv, text):
    out = tmp_path / "r.usda"
    assert main(["usd", "robot", *argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spacebot usd robot: error: ") and text in err[0]
    assert list(tmp_path.iterdir()) == []  # no stage, no temporary file
    assert math.isfinite(float(np.float32(BOUNDS["mass"].high)))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_envs": 10**9}, r"num_envs=1000000000 is invalid; allowed: int >= 1 and <= 1000000"),
        ({"num_envs": True}, r"num_envs=True is invalid"),
        ({"max_episode_steps": 10**12}, r"max_episode_steps=.* <= 100000000"),
    ],
)
def test_env_sizes_are_bounded(kwargs, match):
    from warp_spacebot.envs.classic import CartPoleConfig

    with pytest.raises(ValueError, match=match):
        CartPoleConfig(**kwargs)
    CartPoleConfig(num_envs=1_000_000, max_episode_steps=10**8)  # the edges themselves


def test_ppo_rollout_storage_is_bounded():
    from warp_spacebot.training.ppo import PPOConfig

    with pytest.raises(ValueError, match=r"num_envs x num_steps_per_env <= 100000000"):
        PPOConfig(num_envs=100_000, num_steps_per_env=10_000)
    PPOConfig(num_envs=10_000, num_steps_per_env=10_000)
