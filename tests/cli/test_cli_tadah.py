"""``spacebot tadah`` on a tiny configuration: every promised file, clear errors, the same
result as the API (whose own tests are tests/tadah/test_tadah_api.py)."""

import json

import numpy as np
import pytest

from warp_spacebot.benchmarks.bench_tadah import QUICK
from warp_spacebot.cli import main
from warp_spacebot.tadah import TadahConfig, run_tadah
from warp_spacebot.tadah.report import expected_files

#: ``bench_tadah --quick``'s config (:data:`~warp_spacebot.benchmarks.bench_tadah.QUICK`) as
#: options.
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
    api = run_tadah(TadahConfig(**QUICK), show_progress=False, console=False)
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
