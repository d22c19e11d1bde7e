"""The benchmarks are an installed package: ``spacebot bench`` imports them by module name (no
file paths, so a wheel runs them too), and their shared helpers are
:mod:`warp_spacebot.benchmarks.common`."""

import argparse
import importlib
import json

import pytest

from warp_spacebot.benchmarks import common
from warp_spacebot.cli import bench


def test_every_benchmark_imports_by_module_name():
    mod = importlib.import_module("warp_spacebot.benchmarks.bench_classic")
    assert mod.__name__ == "warp_spacebot.benchmarks.bench_classic" and callable(mod.main)
    assert mod.__file__.endswith("bench_classic.py")
    for name, module in bench.BENCHMARKS.items():
        loaded = bench.load_benchmark(name)
        assert loaded is not None and loaded.__name__ == f"{bench.PACKAGE}.{module}"
        assert callable(loaded.main)


def test_a_missing_benchmark_module_is_none(monkeypatch):
    monkeypatch.setitem(bench.BENCHMARKS, "nosuch", "bench_nosuch")
    assert bench.load_benchmark("nosuch") is None


def test_a_missing_package_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(bench, "PACKAGE", "warp_spacebot.no_such_benchmarks")
    with pytest.raises(ModuleNotFoundError, match="needs the package"):
        bench.load_benchmark("classic")


def test_the_helpers(tmp_path, capsys):
    rows = [
        {"backend": "ours", "envs": 1, "env_steps_per_s": 30.0},
        {"backend": "base", "envs": 1, "env_steps_per_s": 10.0},
        {"backend": "ours", "envs": 4, "env_steps_per_s": 80.0},
    ]
    common.add_ratios(rows, ["ours"], ["base"])
    assert rows[0]["ratio_to_base"] == 3.0 and "ratio_to_base" not in rows[2]
    args = argparse.Namespace(quick=True, seed=3, out=str(tmp_path), no_table=False)
    result = common.ratio_result(
        "x", "T", args, {"envs": [1, 4]}, rows, [], ["a note"], None, lib="1.0"
    )
    assert list(result["config"]) == ["quick", "envs", "seed", "torch_threads"]
    assert result["machine"]["lib"] == "1.0" and result["notes"] == ["a note"]
    assert "ratio to base:" in common.ratio_table(result, ["ours"], ["base"])
    table = lambda r: common.ratio_table(r, ["ours"], ["base"])  # noqa: E731
    assert common.finish(args, result, tmp_path / "d.json", "x.json", table) == 0
    assert json.loads((tmp_path / "x.json").read_text())["benchmark"] == "x"
    assert "wrote" in capsys.readouterr().out
    assert common.best_time(lambda: None, 3) >= 0
    assert common.load_note((0.5, 0, 0)) is None and "load average 9.0" in common.load_note(
        (9, 0, 0)
    )


def test_a_ratio_bench(tmp_path, capsys):
    rb = common.RatioBench("x", (1, 4), 50, (1,), 5, ("ours",), ("base",), repeats_option=True)
    assert rb.default_out.as_posix() == "bench_results/x.json"
    p = rb.parser("Title line.\n\nmore")
    assert p.prog == "bench_x" and p.description == "Title line."
    assert rb.resolve(p.parse_args([])) == ((1, 4), 50, 3)
    assert rb.resolve(p.parse_args(["--quick"])) == ((1,), 5, 1)
    assert rb.resolve(p.parse_args(["--envs", "2", "--steps", "7", "--repeats", "2"])) == (
        (2,),
        7,
        2,
    )
    no_repeats = common.RatioBench("y", (1,), 5, (1,), 2, ("ours",), ("base",))
    with pytest.raises(SystemExit):
        no_repeats.parser("Y").parse_args(["--repeats", "2"])
    assert no_repeats.resolve(no_repeats.parser("Y").parse_args([])) == ((1,), 5, 3)

    def run(args):
        rows, errors = rb.measure(
            [
                ("a", lambda: {"backend": "ours", "envs": 1, "env_steps_per_s": 30.0}),
                ("b", lambda: [{"backend": "base", "envs": 1, "env_steps_per_s": 10.0}]),
            ]
        )
        assert rows[0]["ratio_to_base"] == 3.0 and errors == []
        return rb.result("T", args, rows, errors, [], None, lib="1.0")

    assert rb.main("X", run, ["--quick", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "x.json").read_text())
    assert data["benchmark"] == "x" and data["task"] == "T"
    assert data["config"] == {
        "quick": True,
        "envs": [1],
        "steps": 5,
        "repeats": 1,
        "seed": 0,
        "torch_threads": 1,
    }
    assert "ratio to base:" in capsys.readouterr().out
