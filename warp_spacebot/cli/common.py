"""Helpers shared by the command modules of ``warp_spacebot.cli``: the options several
commands take, with the same names, types and checks everywhere. Parsing stays light: nothing
here imports torch or Warp.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from warp_spacebot.arguments import bounded_int, positive_int, seed_int
from warp_spacebot.cli import COMMANDS

__all__ = [
    "BACKENDS",
    "MAX_EPISODES",
    "MISSIONS",
    "add_command",
    "add_design",
    "add_episodes",
    "add_form_factors",
    "add_out",
    "add_parallel",
    "add_preset",
    "add_seed",
    "options",
]

#: The thesis missions of ``spacebot mission`` (as ``warp_spacebot.missions.names``; a copy,
#: so that parsing imports no library module).
MISSIONS = ("inner-bp", "outer-bp", "pm")

#: Most ``--episodes``: a mission flies them all as parallel envs (their state, trajectory
#: record and rollout in memory), the oracle 64 at a time; the thesis evaluates 64-100.
MAX_EPISODES = 10_000

#: As ``warp_spacebot.training.parallel.BACKENDS`` (not imported here: parsing stays light).
BACKENDS = ("auto", "ray", "process", "serial")


def add_command(subparsers, name: str, description: str, **kwargs) -> argparse.ArgumentParser:
    """``subparsers.add_parser(name)`` with the command's one-line help of :data:`COMMANDS`."""
    return subparsers.add_parser(name, help=COMMANDS[name][1], description=description, **kwargs)


def add_seed(p: argparse.ArgumentParser, default: int = 0,
             help: str = "seed of torch and the envs") -> None:  # fmt: skip
    """``--seed``: an int in [0, MAX_SEED]."""
    p.add_argument("--seed", type=seed_int, default=default, help=help)


def add_preset(p: argparse.ArgumentParser, help: str, choices: Sequence[str] = ("quick", "thesis"),
               default: str | None = None) -> None:  # fmt: skip
    """``--preset``: a budget (default the first of ``choices``)."""
    p.add_argument("--preset", default=default or choices[0], choices=tuple(choices), help=help)


def add_out(p: argparse.ArgumentParser, help: str, default: str | None = None) -> None:
    """``--out``: the command's run folder (checked before any work by ``spacebot``'s main)."""
    p.add_argument("--out", default=default, help=help)


def add_design(p: argparse.ArgumentParser, help: str) -> None:
    """``--design FILE``: a robot design file (of ``spacebot tadah``)."""
    p.add_argument("--design", default=None, metavar="FILE", help=help)


def add_form_factors(p: argparse.ArgumentParser, default: Sequence[str], help: str,
                     **kwargs) -> None:  # fmt: skip
    """``--form-factors FF ...``: base form factors of table 3.4."""
    from warp_spacebot.design import FORM_FACTORS  # the design module: no torch, no Warp

    p.add_argument("--form-factors", nargs="+", default=list(default), choices=list(FORM_FACTORS),
                   help=help, **kwargs)  # fmt: skip


def add_episodes(p: argparse.ArgumentParser, default: int, help: str) -> None:
    """``--episodes`` (at most :data:`MAX_EPISODES`) and ``--seed`` of the start states."""
    p.add_argument("--episodes", type=bounded_int(MAX_EPISODES), default=default, help=help)
    add_seed(p, 1, "seed of the start states")


def add_parallel(p: argparse.ArgumentParser, workers_help: str) -> None:
    """``--workers`` and ``--backend`` of the commands that run many trainings."""
    p.add_argument("--workers", type=positive_int, default=1, help=workers_help)
    p.add_argument(
        "--backend",
        default="auto",
        choices=BACKENDS,
        help="auto: Ray if installed and workers > 1, else processes, else serial",
    )


def options(args: argparse.Namespace, *names: str) -> dict:
    """``{name: args.<name>}`` of the options a config takes under the same names."""
    return {n: getattr(args, n) for n in names}
