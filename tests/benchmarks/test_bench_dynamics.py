"""``spacebot bench dynamics --quick`` (:mod:`warp_spacebot.benchmarks.bench_dynamics`) runs end
to end and writes a well-formed JSON report.

Structure and sanity only (positive, finite numbers; every engine present): no timing
assertions, the machine may be shared.
"""

from __future__ import annotations

import importlib.util
import json
import math

import pytest

from warp_spacebot import cli
from warp_spacebot.cli import bench


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    code = cli.main(["bench", "dynamics", "--quick", "--out", str(out)])
    path = out / "dynamics.json"
    assert path.is_file()
    data = json.loads(path.read_text())
    return code, data


@pytest.mark.slow
def test_exit_code_and_no_errors(report):
    code, data = report
    assert data["errors"] == []
    assert code == 0


@pytest.mark.slow
def test_config(report):
    _, data = report
    assert data["benchmark"] == "dynamics"
    cfg = data["config"]
    assert cfg["quick"] is True
    assert cfg["robots"] == [1, 64]
    assert cfg["steps"] == 20
    assert cfg["nm"] == 5 and cfg["dt"] == 0.01


@pytest.mark.slow
def test_warp_rows(report):
    _, data = report
    rows = [r for r in data["results"] if r["engine"] == "warp"]
    for dtype in ("float32", "float64"):
        for n in (1, 64):
            paths = {r["path"]: r for r in rows if r["dtype"] == dtype and r["robots"] == n}
            assert set(paths) == {"kernel", "simulate", "step", "tape"}
            for r in paths.values():
                assert r["steps"] == 20
                assert _positive(r["seconds"]) and _positive(r["robot_steps_per_s"])
                assert _positive(r["ratio_to_warp_f32_forward"])
            assert paths["simulate"]["finite"] is True
            tape = paths["tape"]
            assert tape["mode"] == "forward+backward"
            assert _positive(tape["forward_s"]) and _positive(tape["backward_s"])
            assert _positive(tape["backward_forward_ratio"])
            assert tape["grads_finite"] is True
            assert all(_positive(g) for g in tape["grad_norms"].values())


@pytest.mark.slow
def test_baseline_rows(report):
    _, data = report
    engines = {(r["engine"], r["mode"]) for r in data["results"]}
    assert {
        ("torch", "forward"),
        ("torch", "forward+backward"),
        ("newton", "forward"),
        ("newton", "forward+backward"),
    } <= engines
    if importlib.util.find_spec("mujoco") is not None:
        assert ("mujoco", "forward") in engines
    else:
        assert "mujoco" in data["skipped"]
    for r in data["results"]:
        assert _positive(r["robot_steps_per_s"]), r
        assert 1 <= r["steps"] <= 20
        if r["mode"] == "forward+backward":
            assert _positive(r["backward_forward_ratio"]), r


@pytest.mark.slow
def test_compile_targets_agreement(report):
    _, data = report
    for dtype in ("float32", "float64"):
        load = data["compile"]["warp"][dtype]
        assert load["codegen_s"] >= 0 and load["load_s"] >= 0
    assert "skipped" in data["compile"]["warp_cold"]
    assert _positive(data["compile"]["newton_first_step_s"])
    assert "backward_ratio_float32" in data["targets"]
    agree = data["agreement"]
    # Same equations in float64: Warp and the torch reference agree to round-off.
    assert agree["torch float64"]["max_abs_dq"] < 1e-9
    assert agree["torch float64"]["max_rel_du"] < 1e-9
    assert agree["warp float32"]["max_rel_du"] < 1e-3


def test_missing_benchmark_package(monkeypatch, tmp_path, capsys):
    """An install without the benchmarks package: one line, exit code 2, nothing written."""
    monkeypatch.setattr(bench, "PACKAGE", "warp_spacebot.no_such_benchmarks")
    assert cli.main(["bench", "dynamics", "--quick", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "needs the package warp_spacebot.no_such_benchmarks" in err
    assert not (tmp_path / "b").exists()
