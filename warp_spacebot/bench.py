"""``spacebot bench``: run the benchmark scripts of ``benchmarks/``.

``spacebot bench [dynamics|classic|space_robot|tadah|orchid|all] [--quick] [--out DIR]`` runs
``benchmarks/bench_dynamics.py``, ``bench_classic.py``, ``bench_space_robot_env.py`` and/or
``bench_tadah.py``, ``bench_orchid.py``. Each script has a
``main(argv) -> int`` taking ``--quick`` and ``--out FILE``; this command passes
``--out DIR/<name>.json``. ``benchmarks/`` is a folder of the source tree, not an installed
package, so the scripts are loaded by path from the repository this package sits in; a wheel
install (no source tree next to the package) gets a clear error.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = [
    "BENCHMARKS",
    "benchmarks_dir",
    "load_benchmark",
    "register",
    "run",
    "best_time",
    "add_ratios",
    "ratio_table",
    "machine_info",
    "load_note",
    "finish",
]

#: Benchmark name -> script file in ``benchmarks/``.
BENCHMARKS = {
    "dynamics": "bench_dynamics.py",
    "classic": "bench_classic.py",
    "space_robot": "bench_space_robot_env.py",
    "tadah": "bench_tadah.py",
    "orchid": "bench_orchid.py",
    "bipedal": "bench_bipedal.py",
}
DEFAULT_OUT = Path("bench_results")


def benchmarks_dir() -> Path:
    """The repository's ``benchmarks/`` folder (next to the ``warp_spacebot`` package)."""
    return Path(__file__).resolve().parents[1] / "benchmarks"


def load_benchmark(name: str) -> ModuleType | None:
    """Import ``benchmarks/<script>`` by path; None when that script does not exist.

    Raises:
        FileNotFoundError: No ``benchmarks/`` folder (a wheel install, not a source checkout).
    """
    folder = benchmarks_dir()
    if not folder.is_dir():
        raise FileNotFoundError(
            f"spacebot bench needs the source tree's benchmarks/ folder, expected at {folder}: "
            "benchmarks are not part of the wheel. Clone the repository and install it with "
            "`pip install -e .` to run them."
        )
    path = folder / BENCHMARKS[name]
    if not path.is_file():
        return None
    mod_name = f"warp_spacebot_benchmarks_{path.stem}"
    if mod_name in sys.modules:
        return sys.modules[mod_name]
    spec = importlib.util.spec_from_file_location(mod_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module  # Warp names kernel modules after the defining module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[mod_name]
        raise
    return module


# ------------------------------------------------------------------ helpers of the scripts


def best_time(fn: Callable[[], Any], repeats: int) -> float:
    """The shortest of ``repeats`` wall times of ``fn()`` [s] (the least disturbed run)."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def add_ratios(rows: list[dict[str, Any]], ours: Sequence[str], baselines: Sequence[str]) -> None:
    """Add ``ratio_to_<baseline>`` (env-steps/s of ours over the baseline's at the same
    ``envs``) to every row of ``ours``, in place."""
    base = {(r["backend"], r["envs"]): r["env_steps_per_s"] for r in rows
            if r["backend"] in baselines}  # fmt: skip
    for r in rows:
        if r["backend"] in ours:
            for b in baselines:
                ref = base.get((b, r["envs"]))
                if ref is not None:
                    r[f"ratio_to_{b}"] = r["env_steps_per_s"] / ref


def ratio_table(
    result: dict[str, Any], ours: Sequence[str], baselines: Sequence[str], width: int = 14
) -> str:
    """Plain-text table of ``result["results"]`` rows (``backend``, ``envs``,
    ``env_steps_per_s``, ``ratio_to_<baseline>``): env-steps/s per contender and size, then
    the ratios of ``ours`` to every baseline."""
    sizes = result["config"]["envs"]
    by = {(r["backend"], r["envs"]): r for r in result["results"]}
    lines = [f"{'env-steps/s':<18}" + "".join(f"{f'{n} envs':>{width}}" for n in sizes)]
    for name in [*ours, *baselines]:
        cells = [by.get((name, n)) for n in sizes]
        row = (f"{c['env_steps_per_s']:>{width},.0f}" if c else f"{'-':>{width}}" for c in cells)
        lines.append(f"{name:<18}" + "".join(row))
    for b in baselines:
        lines.append(f"ratio to {b}:")
        for name in ours:
            cells = [by.get((name, n), {}).get(f"ratio_to_{b}") for n in sizes]
            row = (f"{c:>{width}.2f}" if c else f"{'-':>{width}}" for c in cells)
            lines.append(f"  {name:<16}" + "".join(row))
    return "\n".join(lines)


def machine_info(load_start: tuple[float, ...] | None, **versions: str) -> dict[str, Any]:
    """The ``"machine"`` record of a result: platform, Python, cores, the given package
    ``versions`` and the load average at the start and now (None where unknown)."""
    end = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        **versions,
        "loadavg_start_end": [list(load_start), list(end)] if load_start and end else None,
    }


def load_note(load_start: tuple[float, ...] | None) -> str | None:
    """A note for the result when the machine was busy at the start (load average > 1.5)."""
    if load_start is None or load_start[0] <= 1.5:
        return None
    return (
        f"load average {load_start[0]:.1f} at the start on {os.cpu_count()} cores: other "
        "processes compete for the CPU; best-of-k repeats reduce, but do not remove, the "
        "noise"
    )


def finish(
    args: argparse.Namespace,
    result: dict[str, Any],
    default_out: Path,
    filename: str,
    format_table: Callable[[dict[str, Any]], str],
) -> int:
    """The end of every script's ``main``: write the JSON (atomic) to ``args.out`` (a file, a
    folder, or ``default_out``), print the table unless ``args.no_table``; 0 on success, 1 if
    ``result["errors"]`` lists a failed part."""
    from warp_spacebot.io import json_out_path, write_json

    out = json_out_path(args.out, default_out, filename)
    write_json(out, result, allow_nan=False)
    if not getattr(args, "no_table", False):
        print(format_table(result))
    print(f"wrote {out}")
    return 1 if result["errors"] else 0


def run(args: argparse.Namespace) -> int:
    """Run the selected benchmarks; the exit code is the worst of theirs."""
    names = list(BENCHMARKS) if args.which == "all" else [args.which]
    out_dir = Path(args.out)
    code = 0
    for name in names:
        try:
            module = load_benchmark(name)
        except FileNotFoundError as exc:
            print(f"spacebot bench: {exc}", file=sys.stderr)
            return 2
        if module is None:
            msg = f"spacebot bench: benchmarks/{BENCHMARKS[name]} does not exist"
            if args.which == "all":
                print(f"{msg}; skipping {name}", file=sys.stderr)
                continue
            print(msg, file=sys.stderr)
            return 2
        argv = ["--out", str(out_dir / f"{name}.json")]
        if args.quick:
            argv.append("--quick")
        code = max(code, int(module.main(argv) or 0))
    return code


def register(subparsers) -> None:
    """Add ``spacebot bench`` to the CLI."""
    p = subparsers.add_parser(
        "bench",
        help="run the benchmarks (robot-steps/s of the Warp dynamics and baselines)",
        description=__doc__.splitlines()[0],
    )
    p.add_argument(
        "which",
        nargs="?",
        default="dynamics",
        choices=[*BENCHMARKS, "all"],
        help="which benchmark (default: dynamics)",
    )
    p.add_argument("--quick", action="store_true", help="tiny sizes, a smoke test")
    p.add_argument(
        "--out",
        default=str(DEFAULT_OUT),
        help=f"directory for the JSON results (default {DEFAULT_OUT}/)",
    )
    p.set_defaults(func=run)
