"""The package's import layering, read from the source with ``ast`` (nothing is imported).

Layers, bottom up: ``warp_spacebot.kernels`` (Warp kernels) and the core modules
(``design``, ``sim``, ``tape``, ``validation``, ...), ``warp_spacebot.envs`` and
``warp_spacebot.missions``, then ``warp_spacebot.training``, and on top the command-line
modules (``*_cli``, ``tadah.cli``). Every import counts, also one inside a function: a lazy
import hides a cycle from the interpreter, not from the design.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Import name -> folder (pyproject.toml's package-dir).
PACKAGE_DIRS = {
    "warp_spacebot": ROOT / "warp_spacebot",
    "warp_spacebot.kernels": ROOT / "kernels",
    "warp_spacebot.training": ROOT / "training",
}

#: Cycles that exist and are not fixed yet (each one a frozenset of module names). Do not add
#: to this list: move the shared piece into a lower module instead.
KNOWN_CYCLES = {
    # space_robot re-exports MissionRunner at its end; mission_runner drives SpaceRobotEnv
    frozenset({"warp_spacebot.envs.mission_runner", "warp_spacebot.envs.space_robot"}),
}


def package_modules(dirs: dict[str, Path] = PACKAGE_DIRS) -> dict[str, Path]:
    """Module name -> source file for every module of the package."""
    mods: dict[str, Path] = {}
    for pkg, folder in dirs.items():
        for f in sorted(folder.rglob("*.py")):
            parts = list(f.relative_to(folder).with_suffix("").parts)
            if pkg == "warp_spacebot" and parts[0] in ("kernels", "training"):
                continue  # not installed from there
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join([pkg, *parts])] = f
    return mods


def imported_modules(name: str, path: Path, known: set[str]) -> set[str]:
    """The package modules that module ``name`` imports anywhere in its source."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the module's package
                base = name.split(".")
                base = base if path.name == "__init__.py" else base[:-1]
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            subs = {f"{mod}.{a.name}" for a in node.names} & known
            if len(subs) < len(node.names):  # names from the module itself
                out.add(mod)
            out |= subs
    return (out & known) - {name}


def import_graph(dirs: dict[str, Path] = PACKAGE_DIRS) -> dict[str, set[str]]:
    """Module -> the package modules it imports."""
    mods = package_modules(dirs)
    return {m: imported_modules(m, f, set(mods)) for m, f in mods.items()}


def cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(frozenset(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def is_cli(module: str) -> bool:
    """A per-command command-line module (``*_cli``, ``tadah.cli``).

    ``warp_spacebot.cli`` (the ``spacebot`` entry point and its shared argument checks) is not
    counted: library run functions use its checks.
    """
    last = module.rsplit(".", 1)[-1]
    return last.endswith("_cli") or (last == "cli" and module != "warp_spacebot.cli")


def _violations(graph: dict[str, set[str]], source, target) -> list[str]:
    return sorted(f"{m} imports {t}" for m in graph if source(m) for t in graph[m] if target(t))


def _in(*packages: str):
    return lambda m: any(m == p or m.startswith(p + ".") for p in packages)


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph()


def test_the_graph_sees_the_package(graph):
    """Guard against a vacuous pass: the walk finds the modules and their imports."""
    assert {
        "warp_spacebot.kernels.rng",
        "warp_spacebot.envs.base",
        "warp_spacebot.validation",
        "warp_spacebot.training.harl",
        "warp_spacebot.training.harl_cli",
    } <= set(graph)
    assert "warp_spacebot.kernels.rng" in graph["warp_spacebot.envs.base"]
    assert "warp_spacebot.validation" in graph["warp_spacebot.training.ppo"]
    assert "warp_spacebot.training.orchid" in graph["warp_spacebot.training.orchid_cli"]


def test_kernels_import_only_kernels_and_core(graph):
    """Kernels sit at the bottom: no envs, missions, training or CLI above them."""
    above = _in(
        "warp_spacebot.envs",
        "warp_spacebot.missions",
        "warp_spacebot.training",
        "warp_spacebot.tadah",
        "warp_spacebot.cli",
    )
    assert _violations(graph, _in("warp_spacebot.kernels"), lambda t: above(t) or is_cli(t)) == []


def test_envs_and_core_do_not_import_training_or_cli(graph):
    lower = lambda m: not _in("warp_spacebot.training")(m) and not is_cli(m)  # noqa: E731
    above = lambda t: _in("warp_spacebot.training")(t) or is_cli(t)  # noqa: E731
    assert _violations(graph, lower, above) == []
    envs = _in("warp_spacebot.envs", "warp_spacebot.kernels")
    assert _violations(graph, envs, _in("warp_spacebot.cli")) == []


def test_library_modules_do_not_import_cli_modules(graph):
    """A library module never imports a command line (the CLI imports the library)."""
    assert _violations(graph, lambda m: not is_cli(m), is_cli) == []


def test_no_new_import_cycles(graph):
    """Also cycles through lazy (function-level) imports, e.g. autograd <-> sim."""
    new = [sorted(c) for c in cycles(graph) if c not in KNOWN_CYCLES]
    assert new == []


def test_the_checks_can_fail():
    """The helpers report an upward edge and a cycle in a made-up graph."""
    g = {
        "warp_spacebot.envs.a": {"warp_spacebot.training.b"},
        "warp_spacebot.training.b": {"warp_spacebot.training.b_cli"},
        "warp_spacebot.training.b_cli": {"warp_spacebot.training.b"},
    }
    assert _violations(g, lambda m: not is_cli(m), is_cli) == [
        "warp_spacebot.training.b imports warp_spacebot.training.b_cli"
    ]
    assert cycles(g) == [frozenset({"warp_spacebot.training.b", "warp_spacebot.training.b_cli"})]
