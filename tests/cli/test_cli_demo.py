"""``spacebot demo`` end to end: report, figure and USD rollout in a run folder."""

import json

from pxr import Usd

from warp_spacebot.cli import main
from warp_spacebot.usd import validate_stage


def test_demo_writes_report_figure_and_rollout(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--form-factors", "3U", "12U", "27U"]) == 0
    assert "Free-floating base" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    robots = {r["form_factor"]: r for r in report["robots"]}
    assert list(robots) == ["3U", "12U", "27U"] and report["steps"] == 200
    # Dynamic coupling: the smallest base moves most; internal torques conserve momentum.
    dev = [robots[f]["max_base_attitude_deviation_deg"] for f in robots]
    assert dev[0] > dev[1] > dev[2] > 0.1
    for r in robots.values():
        assert r["linear_momentum_drift_Ns"] < 1e-8 and r["angular_momentum_drift_Nms"] < 1e-8
        assert r["max_joint_tracking_error_rad"] < 1e-3
    assert (out / "base_deviation.png").stat().st_size > 10_000
    stage = Usd.Stage.Open(str(out / "rollout.usda"))
    assert validate_stage(stage) == []
    assert stage.GetEndTimeCode() - stage.GetStartTimeCode() == 200
    # the run folder is self-contained: a copy elsewhere still opens the telescope and validates
    import shutil

    copy = tmp_path / "elsewhere" / "copied"
    shutil.copytree(out, copy)
    shutil.rmtree(out)
    moved = Usd.Stage.Open(str(copy / "rollout.usda"))
    assert validate_stage(moved) == []
    assert moved.GetPrimAtPath("/Rollout/Telescope").GetChildren()  # the reference resolved
    assert "telescope.usda" in report["files"]["telescope"]
