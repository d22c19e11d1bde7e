"""``spacebot bench``: run the benchmarks of :mod:`warp_spacebot.benchmarks`.

``spacebot bench [dynamics|classic|space_robot|tadah|orchid|bipedal|all] [--quick] [--out
DIR]`` runs ``warp_spacebot.benchmarks.bench_dynamics``, ``bench_classic``,
``bench_space_robot_env``, ``bench_tadah``, ``bench_orchid`` and/or ``bench_bipedal``. Each
module has a ``main(argv) -> int`` taking ``--quick`` and ``--out FILE``; this command passes
``--out DIR/<name>.json``. The benchmarks are installed with the package (the source tree's
``benchmarks/`` folder is the package ``warp_spacebot.benchmarks``), so they run from a wheel
too; their helpers are :mod:`warp_spacebot.benchmarks.common`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from types import ModuleType

from warp_spacebot.cli.common import add_command

__all__ = ["BENCHMARKS", "PACKAGE", "load_benchmark", "register", "run"]

#: The package of the benchmark modules.
PACKAGE = "warp_spacebot.benchmarks"

#: Benchmark name -> module of :data:`PACKAGE`.
BENCHMARKS = {
    "dynamics": "bench_dynamics",
    "classic": "bench_classic",
    "space_robot": "bench_space_robot_env",
    "tadah": "bench_tadah",
    "orchid": "bench_orchid",
    "bipedal": "bench_bipedal",
}
DEFAULT_OUT = Path("bench_results")


def _package_missing() -> str | None:
    """Why :data:`PACKAGE` cannot be imported (an install without the benchmarks), or None."""
    try:
        importlib.import_module(PACKAGE)
    except ModuleNotFoundError as exc:
        return (
            f"spacebot bench needs the package {PACKAGE} (the benchmarks/ folder of the source "
            f"tree), which is not installed ({exc}); reinstall warp-spacebot"
        )
    return None


def load_benchmark(name: str) -> ModuleType | None:
    """Import benchmark ``name``'s module; None when that module does not exist.

    Raises:
        ModuleNotFoundError: No :data:`PACKAGE` (an install without the benchmarks).
    """
    missing = _package_missing()
    if missing:
        raise ModuleNotFoundError(missing)
    module = f"{PACKAGE}.{BENCHMARKS[name]}"
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name == module:  # the module itself, not one of its imports
            return None
        raise


def run(args: argparse.Namespace) -> int:
    """Run the selected benchmarks; the exit code is the worst of theirs."""
    missing = _package_missing()
    if missing:
        print(f"spacebot bench: {missing}", file=sys.stderr)
        return 2
    names = list(BENCHMARKS) if args.which == "all" else [args.which]
    out_dir = Path(args.out)
    code = 0
    for name in names:
        module = load_benchmark(name)
        if module is None:
            msg = f"spacebot bench: {PACKAGE}.{BENCHMARKS[name]} does not exist"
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
    p = add_command(subparsers, "bench", __doc__.splitlines()[0])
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
