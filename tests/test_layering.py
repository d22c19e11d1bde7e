"""The package's import layering, read from the source with ``ast`` (nothing is imported).

The layers, bottom up (``docs/ARCHITECTURE.md``): ``kernels`` (all Warp device code) ->
leaf utilities (``config_io``, ``validation``, ``errors``, ``arguments``, ...) -> dynamics
(``design``, ``sim``, ``tape``, ``autograd``, the references) -> ``missions`` -> ``envs`` ->
``control``, ``tadah``, ``usd`` -> ``training`` -> ``benchmarks`` -> ``cli``. A module imports
only modules of its own layer or below. Every import counts, also one inside a function: a lazy
import hides a cycle from the interpreter, not from the design. No module is longer than
:data:`MAX_LINES`.
"""

from __future__ import annotations

import ast
import contextlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Import name -> folder (pyproject.toml's package-dir).
PACKAGE_DIRS = {
    "warp_spacebot": ROOT / "warp_spacebot",
    "warp_spacebot.kernels": ROOT / "kernels",
    "warp_spacebot.training": ROOT / "training",
    "warp_spacebot.benchmarks": ROOT / "benchmarks",
}

#: The layers, bottom up: a module's layer is the first whose prefixes match its name (a
#: prefix matches the module and everything below it).
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("kernels", ("warp_spacebot.kernels",)),
    (
        "leaf utilities",
        (
            "warp_spacebot.errors",
            "warp_spacebot.validation",
            "warp_spacebot.config_io",
            "warp_spacebot.io",
            "warp_spacebot.reproducibility",
            "warp_spacebot.arguments",
            "warp_spacebot.resolve",
        ),
    ),
    (
        "dynamics",
        (
            "warp_spacebot.design",
            "warp_spacebot.sim",
            "warp_spacebot.tape",
            "warp_spacebot.autograd",
            "warp_spacebot.torch_reference",
            "warp_spacebot.newton_bridge",
        ),
    ),
    ("missions", ("warp_spacebot.missions",)),
    ("envs", ("warp_spacebot.envs",)),
    (
        "control, tadah, usd",
        ("warp_spacebot.control", "warp_spacebot.tadah", "warp_spacebot.usd", "warp_spacebot.demo"),
    ),
    ("training", ("warp_spacebot.training",)),
    ("benchmarks", ("warp_spacebot.benchmarks",)),
    ("cli", ("warp_spacebot.cli",)),
    # the package's own facade (``import warp_spacebot``) sits on top; nothing imports it
    ("facade", ("warp_spacebot",)),
)

#: No module of the package is longer than this (lines).
MAX_LINES = 900


def package_modules(dirs: dict[str, Path] = PACKAGE_DIRS) -> dict[str, Path]:
    """Module name -> source file for every module of the package."""
    mods: dict[str, Path] = {}
    for pkg, folder in dirs.items():
        for f in sorted(folder.rglob("*.py")):
            parts = list(f.relative_to(folder).with_suffix("").parts)
            if pkg == "warp_spacebot" and parts[0] in ("kernels", "training", "benchmarks"):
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


def layer(module: str) -> int:
    """The index in :data:`LAYERS` of ``module``'s layer."""
    for i, (_, prefixes) in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return i
    raise KeyError(module)


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """Every import of a module from a higher layer, as ``"a (layer) imports b (layer)"``."""
    name = lambda m: f"{m} ({LAYERS[layer(m)][0]})"  # noqa: E731
    return sorted(
        f"{name(m)} imports {name(t)}" for m in graph for t in graph[m] if layer(t) > layer(m)
    )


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
        "warp_spacebot.cli.harl",
        "warp_spacebot.benchmarks",
    } <= set(graph)
    assert "warp_spacebot.kernels.rng" in graph["warp_spacebot.envs.base"]
    assert any(
        t.startswith("warp_spacebot.training.orchid") for t in graph["warp_spacebot.cli.orchid"]
    )


def test_every_module_has_a_layer(graph):
    for m in graph:
        layer(m)


def test_no_import_runs_back_up(graph):
    """A module imports only its own layer and those below (the CLI imports the library)."""
    assert upward_imports(graph) == []


def test_no_import_cycles(graph):
    """Also cycles through lazy (function-level) imports."""
    assert [sorted(c) for c in cycles(graph)] == []


def test_no_module_is_longer_than_the_limit():
    long = {
        str(f.relative_to(ROOT)): n
        for f in package_modules().values()
        if (n := len(f.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert long == {}


def test_the_checks_can_fail():
    """The helpers report an upward edge and a cycle in a made-up graph."""
    g = {
        "warp_spacebot.envs.a": {"warp_spacebot.training.b"},
        "warp_spacebot.training.b": {"warp_spacebot.cli.c"},
        "warp_spacebot.cli.c": {"warp_spacebot.training.b"},
    }
    assert upward_imports(g) == [
        "warp_spacebot.envs.a (envs) imports warp_spacebot.training.b (training)",
        "warp_spacebot.training.b (training) imports warp_spacebot.cli.c (cli)",
    ]
    assert cycles(g) == [frozenset({"warp_spacebot.training.b", "warp_spacebot.cli.c"})]
    assert layer("warp_spacebot.kernels.space_robot.step") == 0
    assert layer("warp_spacebot") == len(LAYERS) - 1


def _defined_and_exported(path: Path) -> tuple[set[str], list[str]]:
    """The names a module's top level defines (defs, classes, assignments, also under
    ``if`` / ``try``), and its literal ``__all__``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    defined: set[str] = set()
    exported: list[str] = []
    for node in tree.body:
        for sub in ast.walk(node) if isinstance(node, (ast.If, ast.Try)) else [node]:
            if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                defined.add(sub.name)
            elif isinstance(sub, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
                targets = sub.targets if isinstance(sub, ast.Assign) else [sub.target]
                for t in targets:
                    defined |= {n.id for n in ast.walk(t) if isinstance(n, ast.Name)}
                    if isinstance(t, ast.Name) and t.id == "__all__" and sub.value is not None:
                        with contextlib.suppress(ValueError):
                            exported += list(ast.literal_eval(sub.value))
    return defined, exported


def reexports(modules: dict[str, Path]) -> dict[str, list[str]]:
    """Module -> the names its ``__all__`` exports without defining them (re-exports), for
    every module but the package ``__init__`` facades."""
    out = {}
    for name, path in modules.items():
        if path.name == "__init__.py":
            continue
        defined, exported = _defined_and_exported(path)
        if missing := [n for n in exported if n not in defined]:
            out[name] = missing
    return out


def test_only_package_facades_re_export():
    """A name has one home; ``__init__.py`` facades may gather names, no other module may."""
    assert reexports(package_modules()) == {}


def test_the_re_export_check_can_fail(tmp_path):
    (tmp_path / "a.py").write_text("from b import x\nY = 1\n__all__ = ['x', 'Y']\n")
    (tmp_path / "__init__.py").write_text("from a import Y\n__all__ = ['Y']\n")
    mods = {"p.a": tmp_path / "a.py", "p": tmp_path / "__init__.py"}
    assert reexports(mods) == {"p.a": ["x"]}
