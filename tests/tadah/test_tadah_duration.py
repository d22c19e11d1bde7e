"""Trajectory duration as a design output: the minimum-duration search, the chosen base."""

import math

import numpy as np
import pytest

from warp_spacebot.design import FORM_FACTORS
from warp_spacebot.tadah.arm import mission_cases
from warp_spacebot.tadah.config import TadahConfig
from warp_spacebot.tadah.duration import (
    DurationSearch,
    form_factor_limits,
    margins,
    power_law_fit,
)
from warp_spacebot.tadah.spacecraft import check_form_factor, size_base

LINKS = (0.0, 0.3, 0.25, 0.05, 0.0)  # table 4.7's 5-joint 'Pre' arm


@pytest.fixture(scope="module")
def cfg():
    """Return a small base-stage config: three form factors, dt = 0.02 s, 100 s searched."""
    return TadahConfig(
        mission="inner_bp",
        dt=0.02,
        form_factors=("18U", "24U", "27U"),
        max_duration=60.0,
        duration_search_max=100.0,
    )


@pytest.fixture(scope="module")
def cases():
    """Return the inner-BP sub-missions for 5 joints."""
    return mission_cases("inner_bp", 5)


@pytest.fixture(scope="module")
def search(cfg, cases):
    """One duration search over the fixture's form factors, shared by the tests."""
    s = DurationSearch(LINKS, cases, cfg)
    return s, s.run()


def _passes(search, f, T, condition="1_torque"):
    return search.evaluation(f, T).margins[condition] >= 0


def test_search_agrees_with_a_brute_force_sweep(search, cfg):
    """The searched minimum lies where a brute-force sweep changes from fail to pass."""
    s, out = search
    grid = np.arange(20.0, 50.0, 2.0)  # coarse, across the 24U and 27U minima
    for f in ("24U", "27U"):
        m = out[f].minima["1_torque"]
        assert m.status == "found"
        t_fail, t_pass = m.bracket
        assert t_pass / t_fail - 1 <= cfg.duration_rtol
        assert _passes(s, f, t_pass) and not _passes(s, f, t_fail)
        brute = [_passes(s, f, T) for T in grid]
        assert any(brute) and not all(brute), f  # the grid straddles the minimum
        first = brute.index(True)
        assert all(brute[first:]), "the condition must hold at every longer duration"
        assert grid[first - 1] < t_pass <= grid[first] + 1e-9, (f, t_pass, grid[first])
    # the larger wheel (Bradford, 27U) lets the 27U fly faster than the 24U (HoneyBee)
    assert out["27U"].minima["1_torque"].duration < out["24U"].minima["1_torque"].duration


def test_required_torque_falls_monotonically_and_as_one_over_t_squared(search):
    """Required wheel torque falls with duration, as 1/T^2 past the short durations."""
    s, out = search
    for f in ("18U", "24U", "27U"):
        evs = [e for e in out[f].evaluations if e.stable and e.duration >= 2.0]
        T = np.array([e.duration for e in evs])
        tau = np.array([float(np.max(e.torque)) for e in evs])
        assert len(T) >= 4 and np.all(np.diff(T) > 0)
        assert np.all(np.diff(tau) < 0), (f, tau)
        fit = out[f].fit
        assert fit["exponent"] == pytest.approx(-2.0, abs=0.02)
        assert fit["holds_from_s"] is not None and fit["holds_from_s"] <= 6.0


def test_infeasible_and_beyond_search_are_told_apart(search, cfg):
    """No wheel is infeasible; too slow for the search is beyond it."""
    s, out = search
    m = out["18U"].minima["1_torque"]  # 5.9 mN m wheels: ~165 s, beyond the 100 s searched
    assert m.status == "beyond_search" and not m.feasible and math.isinf(m.duration)
    assert "100" in m.reason
    assert _passes(s, "18U", 100.0, "3_fuel")  # fuel is no problem there
    small = TadahConfig(form_factors=("3U",))
    lim = form_factor_limits("3U", small)
    assert lim.wheel_torque == 0.0 and lim.wheel is None
    probe = DurationSearch(LINKS, [], small)
    assert "no table 4.4 wheel" in probe.infeasible_reason("3U", "1_torque")
    assert "table 4.5" in probe.infeasible_reason("3U", "2_power")  # 5 W thruster > 4.76 W
    assert probe.minimum("3U", "all").status == "infeasible"


def test_chosen_base_meets_every_condition_and_fails_at_nine_tenths(cfg, cases):
    """The chosen base passes at the chosen duration and fails at 0.9x its minimum."""
    res = size_base(LINKS, cases, cfg)
    c = res.chosen
    assert c is not None and c.form_factor == "24U" and c.passed
    T_min = res.durations["24U"].minima["all"].duration
    assert res.duration == pytest.approx(T_min) and res.duration <= cfg.max_duration
    assert res.fastest[0] == "27U" and res.fastest[1] < T_min
    assert c.margins["1_torque"] >= 0 and c.margins["1_torque"] < 0.01  # binding
    assert c.margins["3_fuel"] > 0
    names = [k.name for k in cases]
    s = DurationSearch(LINKS, cases, cfg)
    for T, want in ((res.duration, True), (0.9 * T_min, False)):
        ev = s.evaluation("24U", T)
        check = check_form_factor(
            "24U", FORM_FACTORS["24U"].default_mass, ev.loads(), ev.stable, cfg, names, ev.duration
        )
        assert check.passed is want, (T, check.failed)
        if not want:
            assert "condition 1" in check.failed[0]
    assert [k.form_factor for k in res.checks] == list(cfg.form_factors)
    assert all(k.duration == pytest.approx(res.duration) for k in res.checks)


def test_no_base_within_a_short_budget_names_the_fastest(cfg, cases):
    """A budget below every minimum chooses nothing and names the fastest base."""
    tight = cfg.replace(max_duration=15.0, duration_search_max=60.0)
    res = size_base(LINKS, cases, tight)
    assert res.chosen is None and res.duration is None
    assert res.fastest[0] == "27U" and res.fastest[1] > 15.0
    assert "max_duration = 15" in res.message and "fastest feasible base: 27U" in res.message
    assert res.check_duration == pytest.approx(15.0)


def test_margins_from_known_loads():
    """Fractional margins of conditions 1-3 from loads worked out by hand."""
    cfg = TadahConfig(check_power=True)
    lim = form_factor_limits("24U", cfg)
    loads = {
        "torque": np.array([0.056, 0.01]),
        "impulse": np.array([7.0, 7.0]),
        "power": np.array([1.0, 2.0]),
        "fires": np.array([True, True]),
    }
    m = margins(lim, loads, True, cfg)
    assert m["1_torque"] == pytest.approx(0.5)  # 56 of the HoneyBee's 112 mN m
    # power: the 5 W C-Pod + 2 W of 17.9 W; fuel: lightest wet + fuel of 100 - 32.5 kg
    assert m["2_power"] == pytest.approx((17.9 - 7.0) / 17.9)
    best_fuel = min(t for t in (1.244 + 14 / 40, 0.690 + 14 / 70, 1.005 + 14 / 70))
    assert m["3_fuel"] == pytest.approx((67.5 - best_fuel) / 67.5)
    # 'all': torque binds; one thruster must meet power and fuel together
    assert m["all"] == pytest.approx(min(0.5, m["2_power"], m["3_fuel"]), rel=0.05)
    bad = margins(lim, loads, False, cfg)
    assert all(bad[k] == -math.inf for k in ("1_torque", "2_power", "3_fuel", "all"))


def test_power_law_fit():
    """The 1/T^2 fit and where the law starts to hold."""
    T = np.array([1.0, 2.0, 4.0, 8.0, 16.0])
    exact = power_law_fit(T, 3.0 / T**2)
    assert exact["exponent"] == pytest.approx(-2.0) and exact["holds_from_s"] == 1.0
    assert exact["max_rel_dev"] == pytest.approx(0.0, abs=1e-12)
    v = 3.0 / T**2
    v[0] *= 1.5  # a PID transient at the shortest duration breaks the law there
    bent = power_law_fit(T, v)
    assert bent["holds_from_s"] == 2.0 and bent["exponent"] == pytest.approx(-2.0)
    assert bent["deviation"][0] == pytest.approx(0.5)
    assert power_law_fit([1.0], [1.0])["exponent"] is None


def test_config_validates_the_duration_fields():
    """Duration fields are validated with messages that name them."""
    assert TadahConfig().search_max == 300.0
    assert TadahConfig(max_duration=100.0).search_max == 500.0
    for bad in (
        dict(max_duration=0.0),
        dict(max_duration=math.nan),
        dict(max_duration=50.0, duration_search_max=40.0),
        dict(duration_search_min=0.0),
        dict(duration_rtol=0.2),
        dict(duration_sweep=()),
        dict(nm_radius=-1.0),
    ):
        with pytest.raises(ValueError, match=next(iter(bad)).split("_")[0]):
            TadahConfig(**bad)
