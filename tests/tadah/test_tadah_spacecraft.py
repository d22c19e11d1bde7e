"""Ta-DAH base sizing: conditions 1-3, thruster choice, arm mounts and the figs. 4.6 / 4.7 sweep."""

import math

import numpy as np
import pytest
import torch

from warp_spacebot.design import FORM_FACTORS, RobotDesign
from warp_spacebot.tadah.components import REACTION_WHEELS, THRUSTERS
from warp_spacebot.tadah.config import TadahConfig
from warp_spacebot.tadah.spacecraft import (
    base_requirements,
    check_form_factor,
    coupling_sweep,
    select_form_factor,
)

SUBS = ["a", "b"]


def _req(torque, impulse=1.0, power=1.0):
    t = torch.tensor([torque, 0.5 * torque], dtype=torch.float64)
    return {
        "torque": t,
        "impulse": torch.tensor([impulse, impulse], dtype=torch.float64),
        "arm_power": torch.tensor([power, power], dtype=torch.float64),
        "fires": torch.tensor([True, False]),
    }


def _checks(cfg, **req):
    return [
        check_form_factor(f, FORM_FACTORS[f].default_mass, _req(**req), True, cfg, SUBS)
        for f in cfg.form_factors
    ]


@pytest.mark.parametrize(
    "torque,form_factor,wheel",
    [
        (0.001, "12U", "UniSat-7"),  # 3U, 6U have no wheel (table 4.4 starts at 12U)
        (0.005, "12U", "SatBus 4RW0"),
        (0.08, "24U", "RSI 12-75"),
        (0.1, "24U", "HoneyBee Robotics"),
        (0.2, "27U", "Bradford RW"),
    ],
)
def test_smallest_feasible_form_factor(torque, form_factor, wheel):
    """The smallest base whose table 4.4 wheel suffices wins, with the weakest such wheel."""
    chosen, msg = select_form_factor(_checks(TadahConfig(), torque=torque))
    assert msg == ""
    assert chosen.form_factor == form_factor and chosen.wheel == wheel


def test_impossible_torque_reports_every_form_factor():
    """A torque no wheel gives: no base, a reason per form factor."""
    checks = _checks(TadahConfig(), torque=1.0)
    chosen, msg = select_form_factor(checks)
    assert chosen is None
    for f in FORM_FACTORS:
        assert f in msg
    assert all("condition 1" in c.failed[0] for c in checks)
    # with condition 1 off the smallest base wins
    chosen, _ = select_form_factor(_checks(TadahConfig(check_torque=False), torque=1.0))
    assert chosen.form_factor == "3U"


def test_fuel_condition_eq_4_17_and_dr01():
    """Fuel by eq. 4.17 with the lightest thruster; DR_01 bounds base + thruster + fuel."""
    cfg = TadahConfig(check_torque=False)
    c = _checks(cfg, torque=0.0, impulse=70.0)[0]
    best = min(THRUSTERS, key=lambda t: t.wet_mass + 2 * 70.0 / t.isp)
    assert c.thruster == best.name
    assert c.fuel_total == pytest.approx(2 * 70.0 / best.isp)  # m_f = impulse / I_sp
    assert c.conditions["3_fuel"]
    # 3U (6 kg) + fuel over 100 kg fails; 27U too: impossible, with the reason
    checks = _checks(cfg, torque=0.0, impulse=4000.0)
    assert select_form_factor(checks)[0] is None
    assert "condition 3" in checks[0].failed[0]


def test_power_condition_is_reported_and_switchable():
    """Condition 2 is always reported and enforced only when enabled."""
    off = _checks(TadahConfig(), torque=0.2, power=1000.0)
    assert not off[-1].conditions["2_power"] and off[-1].passed  # reported, not enforced
    on = _checks(TadahConfig(check_power=True), torque=0.2, power=1000.0)
    chosen, msg = select_form_factor(on)
    assert chosen is None and "condition 2" in msg


def test_unstable_form_factor_fails_with_a_reason():
    """An unstable simulation fails the base with a reason."""
    cfg = TadahConfig(check_torque=False)
    c = check_form_factor("3U", 6.0, _req(torque=0.0), False, cfg, SUBS)
    assert not c.passed and "unstable" in c.failed[0] and math.isinf(c.torque_required)


def test_base_requirements_from_forces():
    """Worst wheel torque, impulse and firing from recorded forces."""
    T, N = 4, 1
    tau = torch.zeros(T, N, 11, dtype=torch.float64)
    tau[:, 0, 0] = 2.0  # 2 N along x
    tau[1, 0, 4] = -0.3  # wheel torque
    u = torch.zeros(T + 1, N, 11, dtype=torch.float64)
    r = base_requirements(tau, u, dt=0.5)
    assert float(r["torque"][0]) == pytest.approx(0.3)
    assert float(r["impulse"][0]) == pytest.approx(4 * 0.5 * 2.0)
    assert bool(r["fires"][0])


def test_power_and_fuel_pick_one_thruster_that_meets_both():
    """With condition 2 on, the lightest thruster meeting 2 and 3 is chosen, not the lightest.

    18U (13.7 W) with 4 W of arm power fails with AFRL (15 W) and CuSP (11 W) but passes with
    C-Pod (5 W), the heaviest.
    """
    cfg = TadahConfig(check_power=True, check_torque=False)
    req = _req(torque=0.0, impulse=1.0, power=4.0)
    c = check_form_factor("18U", FORM_FACTORS["18U"].default_mass, req, True, cfg, SUBS)
    assert c.thruster == "NASA's C-Pod Micro" and c.conditions["2_power"] and c.passed
    off = check_form_factor(
        "18U", FORM_FACTORS["18U"].default_mass, req, True, cfg.replace(check_power=False), SUBS
    )
    assert off.thruster == "CuSP" and not off.conditions["2_power"]
    assert off.margins["2_power"] == pytest.approx((13.7 - 15.0) / 13.7)


def test_mount_offset_moves_joint_one():
    """The mount option puts joint 1 at the +X face centre or at the base centre."""
    from warp_spacebot.sim import SpaceRobotSim
    from warp_spacebot.tadah.spacecraft import mount_offset

    for f in ("3U", "24U", "27U"):
        dx = FORM_FACTORS[f].dims[0]
        designs = [
            RobotDesign.from_form_factor(f, mount_offset=mount_offset(f, m))
            for m in ("face_centre", "base_com")
        ]
        j1 = SpaceRobotSim(designs).body_properties()["joint_offset"][:, 0]
        assert torch.allclose(j1[0], torch.tensor([dx / 2, 0, 0], dtype=torch.float64))
        assert torch.allclose(j1[1], torch.zeros(3, dtype=torch.float64), atol=1e-15)
    with pytest.raises(ValueError, match="mount"):
        mount_offset("24U", "top")
    with pytest.raises(ValueError, match="mount_offset"):
        RobotDesign.from_form_factor("24U", mount_offset=(0.0, math.nan, 0.0))


def test_sweep_reaction_torque_grows_with_the_mount_lever_only():
    """Fig. 4.7: the reaction torque on a held base grows with the mount's lever only.

    The base held on its reference takes the arm's reaction. About the base centre of mass
    that wrench is the same on every base; with the arm on the +X face its torque grows with
    the lever dx / 2 (3U 0.05 m ... 24U 0.2 m).
    """
    cfg = TadahConfig(random_trajectories=2, dt=0.02)
    com = coupling_sweep(cfg.sweep_links, cfg, "base_com")
    face = coupling_sweep(cfg.sweep_links, cfg, "face_centre")
    t_com = np.asarray(com["max_control_torque_Nm"])
    t_face = np.asarray(face["max_control_torque_Nm"])
    np.testing.assert_allclose(t_com, t_com[:1].repeat(len(t_com), 0), rtol=2e-3)
    dx = np.array([FORM_FACTORS[f].dims[0] for f in face["form_factors"]])
    order = np.argsort(dx, kind="stable")
    assert np.all(np.diff(t_face[order], axis=0) >= -1e-4 * t_face.max())  # same dx: equal
    assert np.all(t_face[dx == 0.4] > t_face[dx == 0.1][0] * 1.1)
    f_all = np.asarray(face["max_control_force_N"])
    np.testing.assert_allclose(f_all, f_all[:1].repeat(len(f_all), 0), rtol=2e-3)
    assert np.all(np.asarray(com["stable_free_floating"]))


def test_stiffer_base_rotates_less_and_translates_more():
    """Fig. 4.6: a stiffer base rotates less and translates more, for both mounts.

    The linear deviation does not fall with form factor in our model; the cause is the base's
    inertia, not the mount: at a fixed base mass, a larger box (more inertia) rotates less
    under the same arm motion and so translates more.
    """
    from warp_spacebot.tadah.rollout import tracked_runs
    from warp_spacebot.tadah.spacecraft import random_cases

    cfg = TadahConfig(random_trajectories=2, dt=0.02)
    cases = random_cases(5, cfg)
    scales = (0.5, 1.0, 2.0)
    for com_mount in (False, True):
        designs, start, final = [], [], []
        for s_ in scales:
            dims = (0.4 * s_, 0.2 * s_, 0.3 * s_)
            off = (-0.2 * s_, 0.0, 0.0) if com_mount else (0.0, 0.0, 0.0)
            for c in cases:
                designs.append(
                    RobotDesign(
                        base_dims=dims,
                        base_mass=32.5,
                        link_lengths=cfg.sweep_links,
                        mount_offset=off,
                    )
                )
                start.append(c.start)
                final.append(c.final)
        run = tracked_runs(
            designs, np.stack(start), np.stack(final), cfg.duration, cfg.dt, mode="free_floating"
        )
        att = run["base_attitude_error"].numpy().reshape(len(scales), -1)
        lin = run["base_position_error"].numpy().reshape(len(scales), -1)
        assert np.all(np.diff(att, axis=0) < 0), att
        assert np.all(np.diff(lin, axis=0) > 0), lin


def test_component_tables_as_printed():
    """Tables 4.4 and 4.6 as printed."""
    assert [w.max_torque for w in REACTION_WHEELS if w.max_torque] == pytest.approx(
        [3.7e-3, 5.9e-3, 90e-3, 112e-3, 265e-3]
    )
    assert {t.name: t.isp for t in THRUSTERS}["AFRL Propulsion Unit"] == 70.0


def test_electrical_power_from_table_4_4_wheel_speed():
    """Electrical power = joint peak + wheel torque x the chosen wheel's max speed + thruster."""
    cfg = TadahConfig(form_factors=("24U",))
    req = _req(torque=0.1)
    req["joint_power_peak"] = torch.tensor([3.0, 4.0], dtype=torch.float64)
    req["wheel_torque_l1"] = torch.tensor([0.1, 0.02], dtype=torch.float64)
    c = check_form_factor("24U", FORM_FACTORS["24U"].default_mass, req, True, cfg, SUBS)
    assert c.wheel == "HoneyBee Robotics"  # 112 mN m at 12 000 rpm
    omega = 12000 * 2 * math.pi / 60
    thr = next(t for t in THRUSTERS if t.name == c.thruster).max_power
    assert c.power_electrical == pytest.approx([3.0 + 0.1 * omega + thr, 4.0 + 0.02 * omega])
    assert c.power_model["wheel_speed_rad_s"] == pytest.approx(omega)
    # without the peak columns (older loads) there is no electrical power, not an error
    plain = check_form_factor("24U", 30.0, _req(torque=0.1), True, cfg, SUBS)
    assert plain.power_electrical is None
