"""``spacebot tadah`` on a tiny configuration: every promised file, clear errors, same API."""

import json

import numpy as np
import pytest

from warp_spacebot.cli import main
from warp_spacebot.tadah import TadahConfig, run_tadah
from warp_spacebot.tadah.report import expected_files

TINY = [
    "--duration",
    "2.0",
    "--dt",
    "0.02",
    "--grid-step",
    "0.1",
    "--maxfev",
    "3",
    "--random-trajectories",
    "2",
    "--form-factors",
    "24U",
    "27U",
    "--no-progress",
]


def test_cli_writes_every_promised_file(tmp_path, capsys):
    """``spacebot tadah`` writes every promised file and the API gives the same result."""
    out = tmp_path / "run"
    rc = main(["tadah", "--mission", "inner-bp", "--joints", "5", "--out", str(out), *TINY])
    assert rc == 0
    for name in expected_files([5]):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    result = json.loads((out / "result.json").read_text())
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["mission"] == "inner_bp" and cfg["joints"] == [5]
    oc = result["outcomes"]["5"]
    assert oc["arm"]["final_cost"] <= oc["arm"]["pre_cost"]
    assert len(oc["base"]["checks"]) == 2
    md = (out / "report.md").read_text()
    assert "| 5 | Pre |" in md and "| 5 | Final |" in md and "table 4.8" in md
    # the base stage: the duration is a design output, with margins and the fastest base
    chosen = oc["base"]["chosen"]
    assert chosen["form_factor"] == "24U" and 20.0 < chosen["duration_s"] <= 60.0
    assert f"at **{chosen['duration_s']:.2f} s**" in md and "Fastest feasible base: 27U" in md
    assert set(chosen["margins"]) == {"1_torque", "2_power", "3_fuel"}
    assert "table 4.7, Final" in md and "Table 4.7 prints costs 436" in md
    for c in oc["base"]["checks"]:
        assert c["form_factor"] in md
        if not c["passed"]:
            assert c["failed"] and c["failed"][0] in md  # the reason, per form factor
    if oc["base"]["chosen"] is None:
        assert "no form factor satisfies the enabled conditions" in md
    assert (out / "robot_nm5.usda").read_text().startswith("#usda")

    # the Python API gives the same result object
    api = run_tadah(
        TadahConfig(
            mission="inner-bp",
            joints=(5,),
            duration=2.0,
            dt=0.02,
            grid_step=0.1,
            nm_maxfev=3,
            random_trajectories=2,
            form_factors=("24U", "27U"),
        ),
        show_progress=False,
        console=False,
    )
    np.testing.assert_allclose(api.outcomes[5].arm.final_links, oc["arm"]["final_links_m"])
    assert api.to_dict()["outcomes"]["5"]["base"]["checks"][0]["form_factor"] == "24U"
    assert api.outcomes[5].base.duration == pytest.approx(chosen["duration_s"])


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--mission", "mars"], "mission"),
        (["--weights", "1", "1", "-1", "1", "1"], "weights"),
        (["--weights", "1", "1"], "weights"),
        (["--max-duration", "-5"], "max_duration"),
        (["--max-duration", "100", "--duration-search-max", "50"], "max_duration"),
        (["--seed", str(2**31)], "--seed"),
        (["--seed", "-1"], "--seed"),
    ],
)
def test_cli_clear_errors(tmp_path, capsys, args, needle):
    """Bad input exits with status 2 and a message naming the field."""
    rc = main(["tadah", "--out", str(tmp_path / "x"), *args, *TINY])
    assert rc == 2
    err = capsys.readouterr().err
    assert "spacebot tadah: error:" in err and needle in err
    assert not (tmp_path / "x").exists()


def test_api_errors():
    """The Python API raises ValueError naming the field."""
    with pytest.raises(ValueError, match="inner-bp, outer-bp, pm"):
        TadahConfig(mission="moon")
    with pytest.raises(ValueError, match="joints"):
        TadahConfig(joints=(4,))


def test_impossible_constraints_give_a_report_not_a_crash(tmp_path):
    """An impossible DR_01 gives a report with the reasons, not an exception."""
    cfg = TadahConfig(
        mission="outer_bp",
        joints=(5,),
        duration=2.0,
        dt=0.02,
        grid_step=0.1,
        nm_maxfev=0,
        random_trajectories=1,
        check_torque=False,
        max_base_mass=1.0,
        out=str(tmp_path / "r"),
        usd=False,
        plots=False,
        form_factors=("3U", "27U"),
        mounts=("face_centre",),
    )
    res = run_tadah(cfg, show_progress=False, console=False)
    base = res.outcomes[5].base
    assert base.chosen is None
    for c in base.checks:
        assert c.form_factor in base.message and not c.passed
    assert "infeasible at any duration" in base.message and base.fastest is None
    md = (tmp_path / "r" / "report.md").read_text()
    assert "No form factor is feasible within 60 s" in md and "condition 3" in md


def test_progress_never_goes_backwards(monkeypatch):
    """The progress bar only moves forward, for erratic callbacks and a real run."""
    from warp_spacebot.tadah import pipeline

    bar = pipeline.Progress(False, {"a": 1.0, "b": 3.0})
    cb = bar.stage("a", 10)
    for k in (1, 5, 3, 20, -4):  # erratic and excessive stage progress
        cb(k)
    assert bar.positions[-1] == 250  # stage a: the first quarter, clipped
    cb_b = bar.stage("b", 100)
    cb_b(50)
    bar.end("a")  # a late end of an earlier stage cannot move the bar back
    bar.close()
    assert bar.positions == sorted(bar.positions) and bar.positions[-1] == bar.TOTAL

    seen = []

    class Recording(pipeline.Progress):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            seen.append(self)

    monkeypatch.setattr(pipeline, "Progress", Recording)
    run_tadah(
        TadahConfig(
            joints=(5,),
            duration=2.0,
            dt=0.02,
            grid_step=0.1,
            nm_maxfev=3,
            random_trajectories=1,
            form_factors=("27U",),
            max_duration=60.0,
        ),
        show_progress=False,
        console=False,
    )
    pos = seen[0].positions
    assert len(pos) > 10 and pos == sorted(pos) and pos[-1] == pipeline.Progress.TOTAL
