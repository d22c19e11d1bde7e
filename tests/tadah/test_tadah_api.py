"""Ta-DAH's Python API on a tiny configuration: clear errors, a report (not a crash) for
impossible constraints, a progress bar that never goes backwards (``spacebot tadah`` itself:
tests/cli/test_cli_tadah.py)."""

import pytest

from warp_spacebot.benchmarks.bench_tadah import QUICK
from warp_spacebot.tadah import TadahConfig, run_tadah


def test_api_errors():
    """The Python API raises ValueError naming the field."""
    with pytest.raises(ValueError, match="inner-bp, outer-bp, pm"):
        TadahConfig(mission="moon")
    with pytest.raises(ValueError, match="joints"):
        TadahConfig(joints=(4,))


def test_impossible_constraints_give_a_report_not_a_crash(tmp_path):
    """An impossible DR_01 gives a report with the reasons, not an exception."""
    cfg = TadahConfig(
        **{
            **QUICK,
            "mission": "outer_bp",
            "nm_maxfev": 0,
            "random_trajectories": 1,
            "form_factors": ("3U", "27U"),
        },
        check_torque=False,
        max_base_mass=1.0,
        out=str(tmp_path / "r"),
        usd=False,
        plots=False,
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
            **{**QUICK, "random_trajectories": 1, "form_factors": ("27U",)}, max_duration=60.0
        ),
        show_progress=False,
        console=False,
    )
    pos = seen[0].positions
    assert len(pos) > 10 and pos == sorted(pos) and pos[-1] == pipeline.Progress.TOTAL
