"""The measured reasons of ``results/tadah`` (issue 29): each a checkable fact.

The arms are results/tadah's Nelder-Mead arms (rounded to the mm, so the facts do not depend on
a rerun of the arm stage); every number below is simulated here.
"""

import math

import numpy as np
import pytest

from warp_spacebot.design import RobotDesign
from warp_spacebot.tadah import TadahConfig
from warp_spacebot.tadah.arm import full_links, mission_cases
from warp_spacebot.tadah.components import REACTION_WHEELS
from warp_spacebot.tadah.reasons import THESIS_STEPS, _runs, budget_window
from warp_spacebot.tadah.spacecraft import coupling_sweep, size_base

WHEEL = {w.name: w.max_torque for w in REACTION_WHEELS}
HONEYBEE, BRADFORD = WHEEL["HoneyBee Robotics"], WHEEL["Bradford RW"]
#: results/tadah's arms (free links l2.., m).
BP5 = full_links(np.array([0.984, 0.016, 0.0]))
BP6 = full_links(np.array([0.927, 0.052, 0.021, 0.0]))
PM6 = full_links(np.array([0.441, 0.548, 0.008, 0.002]))


def _torque(mission, links, ff, T, pid=None):
    run = _runs(mission, links, ff, T, 0.01, pid or TadahConfig().pid)
    assert not run.nonfinite.any()
    return float(run["torque"].numpy().max())


def test_budget_window_is_the_interval_that_picks_the_target():
    ffs = ("18U", "24U", "27U")
    t = {"18U": 200.0, "24U": 49.0, "27U": 31.5}
    assert budget_window(t, "27U", ffs) == (31.5, 49.0)
    assert budget_window(t, "24U", ffs) == (49.0, 200.0)
    assert budget_window(t, "18U", ffs) == (200.0, math.inf)
    lo, hi = budget_window({"24U": 30.0, "27U": 40.0}, "27U", ffs)
    assert lo >= hi  # 27U is never the smallest feasible: empty
    assert budget_window(t, "3U", ffs) == (math.inf, -math.inf)


def test_bp_6_joints_24u_is_decided_by_the_budget_on_condition_1():
    """(a) 24U passes for 6 joints only because the duration may stretch to 49 s; at a budget
    of 45 s (inside the measured window) the base stage returns the thesis's 27U."""
    cases = mission_cases("inner_bp", 6)
    cfg = TadahConfig(mission="inner_bp", joints=(6,), form_factors=("24U", "27U"))
    ours = size_base(BP6, cases, cfg)
    assert ours.chosen.form_factor == "24U" and ours.chosen.wheel == "HoneyBee Robotics"
    assert 0 <= ours.chosen.margins["1_torque"] < 0.01  # condition 1 binds
    assert ours.chosen.margins["3_fuel"] > 0.5 and not cfg.check_power
    t24 = ours.durations["24U"].minima["all"].duration
    t27 = ours.durations["27U"].minima["all"].duration
    assert 45.0 < t24 <= cfg.max_duration and t27 < 45.0
    tight = size_base(BP6, cases, cfg.replace(max_duration=45.0))
    assert tight.chosen.form_factor == "27U"


def test_one_shared_duration_gives_fig_4_8_bases():
    """(a) At 48 s for every design: 5-joint BP fits 24U's HoneyBee, 6-joint BP does not
    (so 27U, whose Bradford suffices), PM needs more than HoneyBee on 24U."""
    T = 48.0
    assert _torque("inner_bp", BP5, "24U", T) <= HONEYBEE
    assert _torque("inner_bp", BP6, "24U", T) > HONEYBEE
    assert _torque("inner_bp", BP6, "27U", T) <= BRADFORD
    assert _torque("pm", PM6, "24U", T) > HONEYBEE
    assert _torque("pm", PM6, "27U", T) <= BRADFORD


def test_pm_wheel_is_picked_by_torque():
    """(b) PM on 27U needs more than HoneyBee's 112 mN m anywhere within the 60 s budget."""
    assert _torque("pm", PM6, "27U", TadahConfig().max_duration) > HONEYBEE
    assert _torque("pm", PM6, "27U", 80.0) <= HONEYBEE  # slow enough, HoneyBee would do


def test_6_joint_power_readings_do_not_give_table_4_8_order():
    """(c) Peak joint power of sub-task 4 stays below sub-task 2's in the thesis's 200 steps;
    the relocations do not move the joints; unscaled gains blow up."""
    from dataclasses import replace

    pid = TadahConfig().pid
    run = _runs("inner_bp", BP6, "24U", THESIS_STEPS * 0.01, 0.01, pid)
    peak = run["joint_power_peak"].numpy()
    assert not run.nonfinite.any() and int(run.steps[0]) == THESIS_STEPS
    assert 0 < peak[3] < peak[1] < 26418.0
    assert peak[0] < 1e-6 and peak[2] < 1e-6
    bad = _runs("inner_bp", BP6, "24U", 2.0, 0.01, replace(pid, scale_by_inertia=False))
    assert bad.nonfinite.all()


@pytest.mark.parametrize("ffs", [("3U", "27U")])
def test_control_force_does_not_depend_on_base_or_mount(ffs):
    """(d) A held base feels the arm's reaction: same force on every base and mount; the
    face-centre torque grows with the lever dx/2, the base-CoM one does not."""
    cfg = TadahConfig(form_factors=ffs, random_trajectories=1, dt=0.02)
    links = np.asarray(cfg.sweep_links)
    face = coupling_sweep(links, cfg, "face_centre")
    com = coupling_sweep(links, cfg, "base_com")
    f = np.array([face["max_control_force_N"], com["max_control_force_N"]]).ravel()
    assert np.ptp(f) / f.max() < 1e-3 and f.min() > 0
    tf = np.asarray(face["max_control_torque_Nm"]).ravel()
    tc = np.asarray(com["max_control_torque_Nm"]).ravel()
    assert tf[1] > tf[0] * 1.05 and abs(tc[1] - tc[0]) < 1e-3 * tc[0]
    # the arm is what is held fixed: same mass on every base, a smaller share of a bigger one
    d = [RobotDesign.from_form_factor(x).replace(link_lengths=tuple(links)) for x in ffs]
    assert d[0].arm_mass == pytest.approx(d[1].arm_mass)
    assert d[0].arm_mass / d[0].total_mass > 3 * d[1].arm_mass / d[1].total_mass
