"""The ``spacebot`` command line.

Each feature module contributes its own subcommands through a ``register(subparsers)``
function listed in :data:`SUBCOMMAND_MODULES`, so this file stays a thin dispatcher.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: Modules that define ``register(subparsers)``; each adds one or more subcommands whose
#: parsers set ``func`` to a callable taking the parsed namespace and returning an exit code.
SUBCOMMAND_MODULES = (
    "warp_spacebot.demo",
    "warp_spacebot.bench",
    "warp_spacebot.usd_cli",
    "warp_spacebot.tadah.cli",
    "warp_spacebot.training.orchid_cli",
    "warp_spacebot.training.harl_cli",
    "warp_spacebot.training.experiment_cli",
    "warp_spacebot.training.space_cli",
)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="spacebot", description="Design and control free-flying space robots."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a feature module that is not installed yet
            if exc.name != name:
                raise
            continue
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``spacebot`` console script."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
