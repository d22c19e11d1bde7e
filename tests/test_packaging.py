"""pyproject's explicit package list covers every package folder (else wheels drop modules)."""

from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_folder_is_listed_in_pyproject():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    mapping = cfg["package-dir"]  # import name -> folder
    found = set()
    for name, folder in mapping.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            found.add(".".join([name, *rel.parts]))
    missing = found - set(cfg["packages"])
    assert not missing, f"add to [tool.setuptools] packages: {sorted(missing)}"


def test_the_readme_runs_the_fast_tier_and_ci_adds_the_slow_one():
    """Two tiers: the README's test command (which ``.ci/run`` runs verbatim) deselects the
    ``slow`` marker, ``.ci/run`` then runs it; the marker is declared and strict."""
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    fast = 'python -m pytest -q tests -m "not slow"'
    test_line = next(line for line in readme.splitlines() if "pytest" in line)
    assert test_line.endswith(fast)
    assert test_line in ci
    assert "python -m pytest -q tests -m slow" in ci.split(fast, 1)[1]
    ini = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert "--strict-markers" in ini["addopts"]
    assert any(m.startswith("slow:") for m in ini["markers"])


def test_the_slow_tier_is_used():
    """The marker is used (a tier that marks nothing is not a tier)."""
    marked = [f for f in (ROOT / "tests").rglob("test_*.py") if "mark.slow" in f.read_text()]
    assert len(marked) >= 5
