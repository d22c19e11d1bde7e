"""``warp_spacebot.benchmarks.bench_tadah --quick`` writes a well-formed report (no timing
asserts)."""

import json
import math

from warp_spacebot.benchmarks import bench_tadah


def test_bench_tadah_quick(tmp_path):
    """The quick benchmark runs and reports the grid and the full run."""
    out = tmp_path / "tadah.json"
    assert bench_tadah.main(["--quick", "--out", str(out), "--no-table"]) == 0
    data = json.loads(out.read_text())
    assert data["errors"] == []
    g = data["results"]["grid"]
    assert g["designs"] == 9 and g["envs_batched"] == 36
    for k in ("grid_batched_s", "grid_sequential_s", "speedup"):
        assert math.isfinite(g[k]) and g[k] > 0
    f = data["results"]["full_run"]
    assert f["wall_s"] > 0 and f["joints"] == [5]
    assert f["nm5"]["form_factor"] == "24U" and f["nm5"]["duration_s"] > 0
