"""``spacebot tadah`` on a tiny configuration: every promised file, clear errors, same API."""

import json

import numpy as np
import pytest

from warp_spacebot.cli import main
from warp_spacebot.tadah import TadahConfig, run_tadah
from warp_spacebot.tadah.report import expected_files

TINY = ["--duration", "2.0", "--dt", "0.02", "--grid-step", "0.1", "--maxfev", "3",
        "--random-trajectories", "2", "--no-progress"]


def test_cli_writes_every_promised_file(tmp_path, capsys):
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
    assert len(oc["base"]["checks"]) == 6
    md = (out / "report.md").read_text()
    assert "| 5 | Pre |" in md and "| 5 | Final |" in md and "table 4.8" in md
    for c in oc["base"]["checks"]:
        assert c["form_factor"] in md
        if not c["passed"]:
            assert c["failed"] and c["failed"][0] in md  # the reason, per form factor
    if oc["base"]["chosen"] is None:
        assert "no form factor satisfies the enabled conditions" in md
    assert (out / "robot_nm5.usda").read_text().startswith("#usda")

    # the Python API gives the same result object
    api = run_tadah(TadahConfig(mission="inner-bp", joints=(5,), duration=2.0, dt=0.02,
                                grid_step=0.1, nm_maxfev=3, random_trajectories=2),
                    show_progress=False, console=False)
    np.testing.assert_allclose(api.outcomes[5].arm.final_links, oc["arm"]["final_links_m"])
    assert api.to_dict()["outcomes"]["5"]["base"]["checks"][0]["form_factor"] == "3U"


@pytest.mark.parametrize("args,needle", [
    (["--mission", "mars"], "mission"),
    (["--weights", "1", "1", "-1", "1", "1"], "weights"),
    (["--weights", "1", "1"], "weights"),
])
def test_cli_clear_errors(tmp_path, capsys, args, needle):
    rc = main(["tadah", "--out", str(tmp_path / "x"), *args, *TINY])
    assert rc == 2
    err = capsys.readouterr().err
    assert "spacebot tadah: error:" in err and needle in err
    assert not (tmp_path / "x").exists()


def test_api_errors():
    with pytest.raises(ValueError, match="inner-bp, outer-bp, pm"):
        TadahConfig(mission="moon")
    with pytest.raises(ValueError, match="joints"):
        TadahConfig(joints=(4,))


def test_impossible_constraints_give_a_report_not_a_crash(tmp_path):
    cfg = TadahConfig(mission="outer_bp", joints=(5,), duration=2.0, dt=0.02, grid_step=0.1,
                      nm_maxfev=0, random_trajectories=1, check_torque=False,
                      max_base_mass=1.0, out=str(tmp_path / "r"), usd=False, plots=False)
    res = run_tadah(cfg, show_progress=False, console=False)
    base = res.outcomes[5].base
    assert base.chosen is None
    for c in base.checks:
        assert c.form_factor in base.message and not c.passed
    md = (tmp_path / "r" / "report.md").read_text()
    assert "no form factor satisfies" in md and "condition 3" in md
