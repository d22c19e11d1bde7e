"""The ``spacebot`` command line.

Each feature module contributes its subcommands through a ``register(subparsers)`` function;
:data:`COMMANDS` maps every subcommand to its module and one-line help, so that only the
module of the command being run (or whose ``--help`` is shown) is imported: ``spacebot
--help`` starts neither Warp nor torch.

Rules every subcommand follows (issue 16):

* A user error (a bad argument, a missing or corrupt input file, a run folder of another
  config: :class:`~warp_spacebot.errors.UserError`) is one line ``spacebot <cmd>: error:
  <message>`` naming the argument, the value and what is allowed, with exit code 2, and it is
  found before any work: outputs are checked first
  (:func:`~warp_spacebot.arguments.check_out_folder`,
  :func:`~warp_spacebot.arguments.check_out_file`), and nothing is written. Tracebacks are for
  bugs, or ``--debug``.
* ``--out`` is the folder the command writes into (its run folder); a rerun with the same
  folder resumes where the command supports it.
* Warp is quiet (no banner, no CUDA-driver warning, no module-cache lines) unless
  ``--verbose``.
* Help shows every option's default, in plain text.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import re
import sys
import tempfile
from collections.abc import Iterator, Sequence
from typing import Any

# The argument types and checks are the leaf module warp_spacebot.arguments (library code
# imports them from there, as the command modules do).
from warp_spacebot.arguments import OS_ERRORS, check_out_folder, os_error_text
from warp_spacebot.errors import UsageError, UserError

__all__ = ["COMMANDS", "HelpFormatter", "Parser", "build_parser", "check_task", "main"]

#: Subcommand -> (module defining ``register(subparsers)``, one-line help): one module per
#: command, ``warp_spacebot.cli.<command>`` (``baselines``, ORCHID's outer-loop baselines, is
#: registered by ``warp_spacebot.cli.orchid`` beside ``orchid``). The commands take their
#: ``help`` from here.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": (
        "warp_spacebot.cli.demo",
        "dynamic coupling across base form factors (thesis figs. 4.5, 4.6)",
    ),
    "bench": (
        "warp_spacebot.cli.bench",
        "run the benchmarks (robot-steps/s of the Warp dynamics and baselines)",
    ),
    "usd": (
        "warp_spacebot.cli.usd",
        "write, render and validate USD stages (telescope, robots, rollouts)",
    ),
    "tadah": (
        "warp_spacebot.cli.tadah",
        "Ta-DAH Design: arm and base sizing for a mission (thesis ch. 4)",
    ),
    "orchid": (
        "warp_spacebot.cli.orchid",
        "ORCHID: co-optimise a task's design and its policy (thesis ch. 5)",
    ),
    "baselines": (
        "warp_spacebot.cli.orchid",
        "design search with a PPO or PID inner loop: grid, CMA-ES, random (thesis sec. 5.2.2)",
    ),
    "harl": (
        "warp_spacebot.cli.harl",
        "HARL / HARL-A: one policy for many morphologies (thesis ch. 6)",
    ),
    "experiment": (
        "warp_spacebot.cli.experiment",
        "the thesis's experiments: many seeds, tables and figures",
    ),
    "train": (
        "warp_spacebot.cli.train",
        "PPO (rsl_rl) on a task, the oracle beside it (space-robot sub-missions)",
    ),
    "oracle": (
        "warp_spacebot.cli.oracle",
        "the reference controller on a space-robot sub-mission",
    ),
    "mission": (
        "warp_spacebot.cli.mission",
        "fly a whole mission (four sub-missions, state carried) with the oracle or "
        "trained policies",
    ),
    "tasks": (
        "warp_spacebot.cli.tasks",
        "list the registered tasks with their observation and action sizes",
    ),
}

_ROLES = re.compile(r":(?:func|class|meth|mod|attr|data|obj|exc):`~?([^`]+)`")


def _plain(text: str) -> str:
    """Turn reST into plain text: ``x`` -> x, :func:`~a.b.c` -> c (a.b.c without the tilde)."""

    def role(m: re.Match) -> str:
        target = m.group(1)
        return target.rsplit(".", 1)[-1] if m.group(0).find("`~") >= 0 else target

    return _ROLES.sub(role, text).replace("``", "")


class HelpFormatter(argparse.HelpFormatter):
    """Adds ``(default: X)`` to every option with a default (also those without help)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        shown = not (default is None or default is False or default == argparse.SUPPRESS)
        if (
            shown
            and action.option_strings
            and "%(default)" not in text
            and "default" not in text.lower()
        ):
            text = f"{text} (default: %(default)s)" if text else "(default: %(default)s)"
        return text or None


class Parser(argparse.ArgumentParser):
    """``argparse`` with one-line errors, plain-text help and :class:`HelpFormatter`."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        if "description" in kwargs and kwargs["description"]:
            kwargs["description"] = _plain(kwargs["description"])
        super().__init__(*args, **kwargs)

    def format_help(self) -> str:
        """Format the help text without reST markup."""
        return _plain(super().format_help())

    def error(self, message: str):
        """One line ``<prog>: error: <message>``, exit code 2 (argparse prints usage too)."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# ---------------------------------------------------------------------------------------------
# The CLI's own check (it reads the env registry, so it is no leaf utility)
# ---------------------------------------------------------------------------------------------


def check_task(name: str, arg: str = "--task", missions: bool = False) -> str:
    """Raise ``UsageError`` unless ``name`` is a registered task.

    With ``missions``, a ``space-robot/<mission>`` of the hard-gated mission runs is allowed
    too.
    """
    from warp_spacebot.envs.registry import names

    known = names()
    if name in known:
        return name
    parts = str(name).split("/")
    if missions and len(parts) == 2 and parts[0] == "space-robot":
        from warp_spacebot.missions.names import MISSION_TASK_NAMES

        allowed = [f"space-robot/{m}" for m in MISSION_TASK_NAMES]
        if name in allowed:
            return name
        raise UsageError(
            f"{arg} {name!r}: {parts[1]!r} is not a thesis mission; allowed: {', '.join(allowed)}"
        )
    extra = " or space-robot/<mission>" if missions else ""
    raise UsageError(
        f"{arg} {name!r} is not a registered task; allowed: {', '.join(known)}"
        f"{extra} (see spacebot tasks)"
    )


# ---------------------------------------------------------------------------------------------
# Parser and entry point
# ---------------------------------------------------------------------------------------------


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("warp-spacebot")
    except Exception:  # noqa: BLE001 - not installed (a source tree on sys.path)
        # the package's facade is loaded before any of its modules: read, not imported (it is
        # the layer above the CLI)
        return sys.modules["warp_spacebot"].__version__


def _top_parser() -> tuple[Parser, Any]:
    parser = Parser(
        prog="spacebot",
        description="Design and control free-flying space robots (Warp dynamics, "
        "Ta-DAH, ORCHID, HARL).",
        epilog="Run 'spacebot <command> --help' for a command's options.",
    )
    parser.add_argument("--version", action="version", version=f"spacebot {_version()}")
    _global_options(parser, False)
    sub = parser.add_subparsers(dest="command", required=True, metavar="<command>")
    return parser, sub


def _global_options(parser: argparse.ArgumentParser, default: Any) -> None:
    parser.add_argument(
        "--debug", action="store_true", default=default, help="show the full traceback of any error"
    )
    parser.add_argument(
        "--verbose",
        action="store_true",
        default=default,
        help="let Warp print its banner and module-cache lines",
    )


def _walk(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    """Every parser below ``parser`` (depth first), ``parser`` excluded."""
    for action in parser._actions:  # argparse has no public accessor
        if isinstance(action, argparse._SubParsersAction):
            for child in dict.fromkeys(action.choices.values()):
                yield child
                yield from _walk(child)


def build_parser(command: str | None = None) -> Parser:
    """Build the parser of every command, or of ``command`` alone.

    With ``command`` only its module is imported; the other commands are listed by name and
    help.
    """
    parser, sub = _top_parser()
    wanted = list(COMMANDS) if command is None else [command]
    modules = dict.fromkeys(COMMANDS[c][0] for c in wanted)
    for name in modules:
        importlib.import_module(name).register(sub)
    for name, (_, text) in COMMANDS.items():
        if name not in sub.choices:  # listed for the top-level help, never run from here
            sub.add_parser(name, help=text, description=text)
    for child in _walk(parser):
        for action in child._actions:  # an option without help text still shows its default
            if action.help is None and action.option_strings:
                action.help = HelpFormatter._get_help_string(None, action) or None
        _global_options(child, argparse.SUPPRESS)
        has_sub = any(isinstance(a, argparse._SubParsersAction) for a in child._actions)
        if not has_sub:
            child.set_defaults(_parser=child)
    return parser


#: Commands whose runs are pinned to reproducible CPU math (MKL's ``MKL_CBWR=COMPATIBLE`` and
#: ATen's AVX2 kernels, as the tests' conftest: :mod:`warp_spacebot.reproducibility`): a PPO
#: run is chaotic, so without it one experiment gives other numbers on an AVX2 and an AVX-512
#: host of the same kind. A user's own values are kept. The experiment reports record the
#: mode and the instruction sets (``training.experiments.common.provenance``).
REPRODUCIBLE_MATH_COMMANDS = frozenset({"experiment"})


def _command_of(argv: Sequence[str]) -> str | None:
    for a in argv:
        if a in COMMANDS:
            return a
        if not a.startswith("-"):
            return None  # an unknown command: the stub parser reports it
    return None


@contextlib.contextmanager
def _quiet_warp(verbose: bool) -> Iterator[None]:
    """Initialise Warp without its banner, CUDA-driver warning and module-cache lines.

    They go to stdout/stderr from Python and C; other messages of the initialisation are kept.
    """
    if verbose:
        yield
        return
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    sys.stderr.flush()
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        saved = os.dup(2)
        try:
            os.dup2(tmp.fileno(), 2)
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        for line in tmp.read().decode(errors="replace").splitlines():
            if line.strip() and "CUDA driver" not in line:
                print(line, file=sys.stderr)
    yield


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``spacebot`` console script; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = _command_of(argv)
    if command in REPRODUCIBLE_MATH_COMMANDS:
        # before the command's module imports torch: see the constant
        from warp_spacebot.reproducibility import pin_reproducible_math

        pin_reproducible_math()
    parser = build_parser(command) if command is not None else build_parser_stub()
    try:
        args, extra = parser.parse_known_args(argv)
        leaf = getattr(args, "_parser", parser)
        if extra:  # reported by the command's own parser, not the top level's
            leaf.error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # --help, --version, or a one-line argparse error (code 2)
        return exc.code if isinstance(exc.code, int) else 0 if exc.code is None else 2
    prog = leaf.prog
    args.command_line = ["spacebot", *argv]  # what the reports record as their command
    debug = bool(getattr(args, "debug", False))
    try:
        out = getattr(args, "out", None)
        if out is not None:  # every --out is the command's folder: check it before any work
            check_out_folder(out)
        with _quiet_warp(bool(getattr(args, "verbose", False))):
            return int(args.func(args) or 0)
    except UserError as exc:
        if debug:
            raise
        message = str(exc).strip().replace("\n", " ") or type(exc).__name__
        print(f"{prog}: error: {message}", file=sys.stderr)
        return 2
    except OSError as exc:
        # the environment's errors (full disk, read-only or vanished folder, too-long path,
        # symlink loop, permissions), wherever in a command they happen: mapped here, once
        if debug or exc.errno not in OS_ERRORS:
            raise
        # a failed write() on an open file names no file: then name the command's output
        outputs = (getattr(args, k, None) for k in ("out", "output", "json"))
        where = next((o for o in outputs if isinstance(o, (str, os.PathLike))), None)
        print(f"{prog}: error: {os_error_text(exc, where)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def build_parser_stub() -> Parser:
    """Build the top-level parser with every command listed by name and help (no imports)."""
    parser, sub = _top_parser()
    for name, (_, text) in COMMANDS.items():
        sub.add_parser(name, help=text, description=text)
    return parser


if __name__ == "__main__":
    sys.exit(main())
