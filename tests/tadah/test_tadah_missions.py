"""Every mission x joint count of ``spacebot tadah`` completes (issue 29, item 1).

A tracked run that goes non-finite (an unstable design) is a scored, reported infeasible
design: before the fix, PM with 6 or 7 joints handed the zero quaternion of a blown-up run
to the Jacobian and the run exited 2.
"""

import math

import numpy as np
import pytest
from tadah_helpers import SMALL, small_command

from warp_spacebot.cli import main
from warp_spacebot.tadah import TadahConfig, run_tadah


@pytest.mark.parametrize("joints", [5, 6, 7])
@pytest.mark.parametrize("mission", ["inner_bp", "outer_bp", "pm"])
def test_every_mission_and_joint_count_completes(mission, joints):
    """Each of the 9 runs returns a finite, feasible arm and a reported base outcome."""
    r = run_tadah(
        TadahConfig(mission=mission, joints=(joints,), **SMALL),
        show_progress=False,
        console=False,
    )
    oc = r.outcomes[joints]
    a = oc.arm
    assert math.isfinite(a.final_cost) and a.final_cost <= a.pre_cost
    assert a.constraints["feasible"] and len(a.final_links) == joints
    assert np.isfinite(a.final_F).all()
    # unstable grid designs are scored +inf, never chosen, and counted
    assert 0 <= a.grid_unstable < len(a.grid_links)
    assert np.isinf(a.grid_cost).sum() >= a.grid_unstable
    assert oc.base.chosen is not None or oc.base.message


def test_pm_unstable_designs_are_scored_infeasible():
    """PM, 7 joints: some grid designs blow up; they cost +inf and the run still completes."""
    r = run_tadah(
        TadahConfig(mission="pm", joints=(7,), **SMALL), show_progress=False, console=False
    )
    a = r.outcomes[7].arm
    assert a.grid_unstable > 0
    d = a.to_dict()
    assert d["grid"]["unstable"] == a.grid_unstable
    bad = ~np.isfinite(a.grid_F).all(1)
    assert np.isinf(a.grid_cost[bad]).all()
    assert np.isfinite(a.grid_cost[~bad]).any()


def test_cli_pm_6_joints_exits_0(tmp_path):
    """``spacebot tadah --mission pm --joints 6`` (the run that exited 2) exits 0."""
    assert main(small_command(tmp_path / "run", joints="6")) == 0
    md = (tmp_path / "run" / "report.md").read_text()
    assert "unstable (non-finite) runs scored infeasible" in md


def test_mission_all_writes_one_summary_beside_the_thesis(tmp_path):
    """``--mission all --compare-objectives``: three run folders, README and summary.json with
    the command that made them, ours beside tables 4.7 / 4.8, every reading measured."""
    import json
    import shlex

    from warp_spacebot.cli import build_parser
    from warp_spacebot.tadah.objectives import OBJECTIVES

    out = tmp_path / "all"
    args = small_command(out, mission="all", maxfev="4")
    assert main([*args, "--compare-objectives"]) == 0
    for m in ("inner-bp", "outer-bp", "pm"):
        assert (out / m / "report.md").is_file() and (out / m / "design.json").is_file()
    data = json.loads((out / "summary.json").read_text())
    cmd = shlex.split(data["command"])
    assert cmd[:4] == ["spacebot", "tadah", "--mission", "all"] and "--compare-objectives" in cmd
    parsed = build_parser().parse_args(cmd[1:])
    assert parsed.mission == "all" and parsed.grid_step == 0.125 and parsed.maxfev == 4
    assert set(data["missions"]) == {"inner-bp", "outer-bp", "pm"}
    arm = data["missions"]["pm"]["arms"]["5"]
    assert arm["thesis"]["final"] == [0.315, 0.151, 0.049]
    assert len(arm["power_electrical_W"]) == 4 and arm["thesis_table_4_8"]
    rows = data["objective_comparison"]["pm"]
    assert {r["objective"] for r in rows} == set(OBJECTIVES) and len(rows) == 2 * len(OBJECTIVES)
    md = (out / "README.md").read_text()
    assert "## Table 4.7" in md and "## Table 4.8" in md and "## Objective readings" in md
    assert md.count("| pm | ") >= 1 + 4 + len(rows)  # table 4.7, table 4.8, readings
    assert "## Why ours differs from the thesis, measured" in md and "### Figs. 4.6" in md
    assert set(data["reasons"]) == {"base", "power", "sweep"}


def test_no_stable_design_is_a_reported_infeasible_joint_count(tmp_path):
    """Every grid design unstable (a step too coarse for the PID): exit 0, the joint count
    scored infeasible (+inf, no base sized), and the reason in the report."""
    assert main(small_command(tmp_path / "run", duration="1.0", dt="0.05")) == 0
    md = (tmp_path / "run" / "report.md").read_text()
    assert "the joint count is infeasible" in md and "unstable (non-finite)" in md
    r = run_tadah(
        TadahConfig(
            mission="pm",
            joints=(5,),
            **{**SMALL, "duration": 1.0, "dt": 0.05},
        ),
        show_progress=False,
        console=False,
    )
    a = r.outcomes[5].arm
    assert not a.feasible and a.grid_unstable == len(a.grid_links) and not a.nm_history
    assert r.outcomes[5].base.chosen is None and r.outcomes[5].base.checks == []
