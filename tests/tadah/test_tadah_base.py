"""Ta-DAH base sizing: conditions 1-3 and the smallest feasible form factor."""

import math

import pytest
import torch

from warp_spacebot.design import FORM_FACTORS
from warp_spacebot.tadah.arm import mission_cases
from warp_spacebot.tadah.base import (
    base_requirements,
    check_form_factor,
    select_form_factor,
    size_base,
)
from warp_spacebot.tadah.components import REACTION_WHEELS, THRUSTERS
from warp_spacebot.tadah.config import TadahConfig

SUBS = ["a", "b"]


def _req(torque, impulse=1.0, power=1.0):
    t = torch.tensor([torque, 0.5 * torque], dtype=torch.float64)
    return {"torque": t, "impulse": torch.tensor([impulse, impulse], dtype=torch.float64),
            "arm_power": torch.tensor([power, power], dtype=torch.float64),
            "fires": torch.tensor([True, False])}


def _checks(cfg, **req):
    return [check_form_factor(f, FORM_FACTORS[f].default_mass, _req(**req), True, cfg, SUBS)
            for f in cfg.form_factors]


@pytest.mark.parametrize("torque,form_factor,wheel", [
    (0.001, "12U", "UniSat-7"),           # 3U, 6U have no wheel (table 4.4 starts at 12U)
    (0.005, "12U", "SatBus 4RW0"),
    (0.08, "24U", "RSI 12-75"),
    (0.1, "24U", "HoneyBee Robotics"),
    (0.2, "27U", "Bradford RW"),
])
def test_smallest_feasible_form_factor(torque, form_factor, wheel):
    chosen, msg = select_form_factor(_checks(TadahConfig(), torque=torque))
    assert msg == ""
    assert chosen.form_factor == form_factor and chosen.wheel == wheel


def test_impossible_torque_reports_every_form_factor():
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
    off = _checks(TadahConfig(), torque=0.2, power=1000.0)
    assert not off[-1].conditions["2_power"] and off[-1].passed  # reported, not enforced
    on = _checks(TadahConfig(check_power=True), torque=0.2, power=1000.0)
    chosen, msg = select_form_factor(on)
    assert chosen is None and "condition 2" in msg


def test_unstable_form_factor_fails_with_a_reason():
    cfg = TadahConfig(check_torque=False)
    c = check_form_factor("3U", 6.0, _req(torque=0.0), False, cfg, SUBS)
    assert not c.passed and "unstable" in c.failed[0] and math.isinf(c.torque_required)


def test_base_requirements_from_forces():
    T, N = 4, 1
    tau = torch.zeros(T, N, 11, dtype=torch.float64)
    tau[:, 0, 0] = 2.0  # 2 N along x
    tau[1, 0, 4] = -0.3  # wheel torque
    u = torch.zeros(T + 1, N, 11, dtype=torch.float64)
    r = base_requirements(tau, u, dt=0.5)
    assert float(r["torque"][0]) == pytest.approx(0.3)
    assert float(r["impulse"][0]) == pytest.approx(4 * 0.5 * 2.0)
    assert bool(r["fires"][0])


def test_size_base_simulates_all_form_factors_in_one_batch():
    cfg = TadahConfig(duration=2.0, dt=0.02, check_torque=False)
    cases = mission_cases(cfg.mission, 5, cfg.duration, cfg.dt)
    res = size_base([0.0, 0.3, 0.25, 0.05, 0.0], cases, cfg)
    assert res.batch_size == len(FORM_FACTORS) * len(cases)
    assert [c.form_factor for c in res.checks] == list(FORM_FACTORS)
    first = next(c for c in res.checks if c.passed)
    assert res.chosen is first
    stable = [c for c in res.checks if c.stable]
    assert stable and all(c.torque_required > 0 for c in stable)


def test_component_tables_as_printed():
    assert [w.max_torque for w in REACTION_WHEELS if w.max_torque] == \
        pytest.approx([3.7e-3, 5.9e-3, 90e-3, 112e-3, 265e-3])
    assert {t.name: t.isp for t in THRUSTERS}["AFRL Propulsion Unit"] == 70.0
