"""The reference results committed under ``results/``: small files, commands the CLI accepts,
tables that parse, design tables that match the USD robots beside them."""

from __future__ import annotations

import json
import shlex
import subprocess
from pathlib import Path

import numpy as np
import pytest

from warp_spacebot import cli
from warp_spacebot.training.experiments import parse_markdown_tables

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
REPORTS = sorted(RESULTS.glob("*/report.json"))


def _committed() -> list[Path]:
    """The files under results/ that git tracks (all of them outside a checkout)."""
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "ls-files", "-z", "results"], capture_output=True, check=True
        ).stdout.decode()
    except (OSError, subprocess.CalledProcessError):
        return [p for p in RESULTS.rglob("*") if p.is_file()]
    return [ROOT / p for p in out.split("\0") if p]


def _strings(node):
    if isinstance(node, str):
        yield node
    elif isinstance(node, dict):
        for k, v in node.items():
            yield k
            yield from _strings(v)
    elif isinstance(node, list):
        for v in node:
            yield from _strings(v)


def test_results_hold_reports_and_small_files_only():
    assert REPORTS, "results/ holds no report.json"
    files = _committed()
    assert files
    for path in files:
        rel = path.relative_to(RESULTS)
        allowed = {".json", ".md", ".png", ".usda"}
        if "runs" in rel.parts:  # only an expert run that a committed command reads
            allowed = {".json", ".pt"}
        assert path.suffix in allowed, path
        assert path.stat().st_size < 5 * 2**20, path
        if path.suffix == ".json":  # no path of the machine that produced it
            bad = [s for s in _strings(json.loads(path.read_text())) if s.startswith("/")]
            assert not bad, (path, bad[:3])


@pytest.mark.parametrize("report", REPORTS, ids=lambda p: p.parent.name)
def test_report_names_a_command_the_cli_accepts(report, monkeypatch, capsys):
    r = json.loads(report.read_text())
    prov = r["provenance"]
    assert prov["commit"] and prov["machine"] and r["wall_seconds"] > 0
    argv = shlex.split(prov["command"])
    assert argv[0] == "spacebot"
    monkeypatch.chdir(ROOT)  # the commands name folders relative to the repository
    assert cli.main([*argv[1:], "--dry-run"]) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "dry run:" in out
    jobs = {p.stem for p in _committed() if p.parent == report.parent / "jobs"}
    planned = dict(line.strip().split(": ", 1) for line in out.splitlines()[1:])
    assert jobs <= set(planned)  # every committed job is one the command runs
    # and the dry run read the folder: every committed result is reused, not rerun
    assert {k: planned[k] for k in jobs} == {k: "done (its result is reused)" for k in jobs}


@pytest.mark.parametrize("report", REPORTS, ids=lambda p: p.parent.name)
def test_committed_tables_parse(report):
    tables = parse_markdown_tables((report.parent / "report.md").read_text())
    assert tables and all(tables)


@pytest.mark.parametrize(
    "report",
    [p for p in REPORTS if "usd_designs" in json.loads(p.read_text())],
    ids=lambda p: p.parent.name,
)
def test_design_tables_match_the_usd_robots(report):
    from pxr import Usd

    r = json.loads(report.read_text())
    assert r["usd_designs"]["designs"]
    for m, block in r["missions"].items():
        for entry in block["orchid_designs"]:
            stage = Usd.Stage.Open(str(report.parent / "designs" / f"{m}_s{entry['seed']}.usda"))
            prim = stage.GetDefaultPrim()
            d = entry["design"]
            np.testing.assert_allclose(
                prim.GetAttribute("spacebot:baseDims").Get(), [d["dx"], d["dy"], d["dz"]], rtol=1e-6
            )
            assert prim.GetAttribute("spacebot:baseMass").Get() == pytest.approx(d["m_sc"])
            links = list(prim.GetAttribute("spacebot:linkLengths").Get())
            for i, v in enumerate(links):
                if f"l{i + 1}" in d:
                    assert v == pytest.approx(d[f"l{i + 1}"], rel=1e-6)
    # the design tables of report.md show the same seed means, mission by mission
    means = {
        (m, n): s["mean"]
        for m, b in r["missions"].items()
        for n, s in b["designs"]["orchid"].items()
    }
    cells = [
        float(row["ORCHID final"].split(" +- ")[0])
        for t in parse_markdown_tables((report.parent / "report.md").read_text())
        if t and "ORCHID final" in t[0]
        for row in t
        if row["ORCHID final"] != "n/a"  # a mission without finished ORCHID runs
    ]
    assert cells == pytest.approx([round(v, 3) for v in means.values()], abs=1e-9)
