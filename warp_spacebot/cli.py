"""The ``spacebot`` command line.

Each feature module contributes its subcommands through a ``register(subparsers)`` function;
:data:`COMMANDS` maps every subcommand to its module and one-line help, so that only the
module of the command being run (or whose ``--help`` is shown) is imported: ``spacebot
--help`` starts neither Warp nor torch.

Rules every subcommand follows (issue 16):

* A user error (a bad argument, a missing or corrupt input file, a run folder of another
  config: :class:`~warp_spacebot.errors.UserError`) is one line ``spacebot <cmd>: error:
  <message>`` naming the argument, the value and what is allowed, with exit code 2, and it is
  found before any work: outputs are checked first (:func:`check_out_folder`,
  :func:`check_out_file`), and nothing is written. Tracebacks are for bugs, or ``--debug``.
* ``--out`` is the folder the command writes into (its run folder); a rerun with the same
  folder resumes where the command supports it.
* Warp is quiet (no banner, no CUDA-driver warning, no module-cache lines) unless
  ``--verbose``.
* Help shows every option's default, in plain text.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import os
import re
import sys
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from warp_spacebot.errors import UsageError, UserError

__all__ = [
    "COMMANDS",
    "build_parser",
    "main",
    "check_out_folder",
    "check_out_file",
    "check_in_file",
    "check_task",
    "user_errors",
    "os_error_text",
    "positive_int",
    "nonnegative_int",
    "positive_float",
    "seed_int",
    "bounded_int",
    "MAX_SEED",
]

#: Subcommand -> (module defining ``register(subparsers)``, one-line help). A module may
#: register several commands (``orchid_cli``: ``orchid`` and ``baselines``).
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": (
        "warp_spacebot.demo",
        "dynamic coupling across base form factors (thesis figs. 4.5, 4.6)",
    ),
    "bench": (
        "warp_spacebot.bench",
        "run the benchmarks (robot-steps/s of the Warp dynamics and baselines)",
    ),
    "usd": (
        "warp_spacebot.usd_cli",
        "write, render and validate USD stages (telescope, robots, rollouts)",
    ),
    "tadah": (
        "warp_spacebot.tadah.cli",
        "Ta-DAH Design: arm and base sizing for a mission (thesis ch. 4)",
    ),
    "orchid": (
        "warp_spacebot.training.orchid_cli",
        "ORCHID: co-optimise a task's design and its policy (thesis ch. 5)",
    ),
    "baselines": (
        "warp_spacebot.training.orchid_cli",
        "design search with a PPO or PID inner loop: grid, CMA-ES, random (thesis sec. 5.2.2)",
    ),
    "harl": (
        "warp_spacebot.training.harl_cli",
        "HARL / HARL-A: one policy for many morphologies (thesis ch. 6)",
    ),
    "experiment": (
        "warp_spacebot.training.experiment_cli",
        "the thesis's experiments: many seeds, tables and figures",
    ),
    "train": (
        "warp_spacebot.training.space_cli",
        "PPO (rsl_rl) on a task, the oracle beside it (space-robot sub-missions)",
    ),
    "oracle": (
        "warp_spacebot.training.space_cli",
        "the reference controller on a space-robot sub-mission",
    ),
    "mission": (
        "warp_spacebot.training.space_cli",
        "fly a whole mission (four sub-missions, state carried) with the oracle or "
        "trained policies",
    ),
    "tasks": (
        "warp_spacebot.cli",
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
# Argument types and checks for the subcommands
# ---------------------------------------------------------------------------------------------


def positive_int(text: str) -> int:
    """``argparse`` type: an int >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an int; allowed: an int >= 1") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v}; allowed: an int >= 1")
    return v


def nonnegative_int(text: str) -> int:
    """``argparse`` type: an int >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an int; allowed: an int >= 0") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{v}; allowed: an int >= 0")
    return v


#: Largest ``--seed`` (2**31 - 1): every RNG the package seeds (torch, NumPy, Warp's uint32
#: streams) takes it, with room for the derived seeds (``seed + 1`` of an evaluation env,
#: ``seed + k`` of a job) in a signed 32-bit int.
MAX_SEED = 2**31 - 1


def _int_in(text: str, low: int, high: int, allowed: str) -> int:
    """``text`` as an int in [``low``, ``high``], else argparse's error naming ``allowed``."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an int; allowed: {allowed}") from None
    if not low <= v <= high:
        raise argparse.ArgumentTypeError(f"{v}; allowed: {allowed}")
    return v


def seed_int(text: str) -> int:
    """``argparse`` type: a seed, an int in [0, :data:`MAX_SEED`]."""
    return _int_in(text, 0, MAX_SEED, f"an int in [0, {MAX_SEED}]")


def bounded_int(high: int, what: str = ""):
    """``argparse`` type factory: an int in [1, ``high``]; ``what`` says why the bound (shown
    in the error)."""
    allowed = f"an int >= 1 and <= {high}" + (f" ({what})" if what else "")

    def parse(text: str) -> int:
        return _int_in(text, 1, high, allowed)

    parse.__name__ = "int"  # argparse names the type in its messages
    return parse


def positive_float(text: str) -> float:
    """``argparse`` type: a finite number > 0."""
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a number; allowed: a finite number > 0"
        ) from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{v}; allowed: a finite number > 0")
    return v


def _short(path: Any, width: int = 120) -> str:
    """``repr`` of a path, its middle elided past ``width`` characters (a too-long path
    would otherwise fill the one-line error)."""
    text = str(path)
    if len(text) > width:
        text = f"{text[: width // 2]}...{text[-width // 3 :]}"
    return repr(text)


def _stat_error(p: Path, arg: str, shown: Path) -> None:
    """``UsageError`` for a path that cannot be looked up for a reason other than "it does not
    exist" (a symlink loop, a too-long name, a folder without search permission, ...)."""
    try:
        os.stat(p)
    except FileNotFoundError:
        if os.path.lexists(p):  # a symlink to nothing: mkdir would fail on it later
            raise UsageError(
                f"{arg} {_short(shown)}: {_short(p)} is a broken symbolic link; allowed: a "
                "folder or a new path"
            ) from None
    except NotADirectoryError:
        pass  # reported by the caller: lies under a file
    except OSError as exc:
        exc.filename = None  # named once, shortened
        raise UsageError(f"{arg} {_short(shown)}: {os_error_text(exc)}") from None


def _first_existing_parent(path: Path, arg: str = "--out") -> Path:
    p = path.absolute()
    _stat_error(p, arg, path)
    while not p.exists() and p != p.parent:
        p = p.parent
        _stat_error(p, arg, path)
    return p


def check_out_folder(path: str | os.PathLike, arg: str = "--out") -> Path:
    """``UsageError`` unless ``path`` can be a command's output folder (before any work).

    Allowed: an existing folder or a path that does not exist yet, whose nearest existing
    ancestor is a writable folder. Refused: an empty path (it would be the current folder),
    a path through a symlink loop or a broken symlink, a name too long for the file system.
    Nothing is created here.
    """
    if not str(path).strip():
        raise UsageError(
            f"{arg} {str(path)!r} is empty; allowed: a folder path (e.g. runs/x; '.' for the "
            "current folder)"
        )
    p = Path(path)
    anchor = _first_existing_parent(p, arg)  # also a loop or a too-long name, named here
    if p.exists() and not p.is_dir():
        raise UsageError(
            f"{arg} {str(p)!r} is an existing file; allowed: a folder (new, or a "
            "run folder to resume)"
        )
    if not anchor.is_dir():
        raise UsageError(
            f"{arg} {str(p)!r} lies under the file {str(anchor)!r}; allowed: a "
            "path whose parents are folders"
        )
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise UsageError(f"{arg} {str(p)!r}: the folder {str(anchor)!r} is not writable")
    _check_name_lengths(p, anchor, arg)
    return p


def _check_name_lengths(p: Path, anchor: Path, arg: str) -> None:
    """``UsageError`` for a part of ``p`` below ``anchor`` (not created yet, so no lookup
    has told) longer than the file system allows."""
    try:
        name_max = os.pathconf(anchor, "PC_NAME_MAX")
        path_max = os.pathconf(anchor, "PC_PATH_MAX")
    except (OSError, ValueError, AttributeError):  # no pathconf (Windows): the OS tells later
        return
    full = p.absolute()
    for part in full.relative_to(anchor.absolute()).parts if full != anchor else ():
        if len(os.fsencode(part)) > name_max:
            raise UsageError(
                f"{arg} {_short(p)}: the name {_short(part, 40)} has "
                f"{len(os.fsencode(part))} bytes; allowed: at most {name_max} (ENAMETOOLONG)"
            )
    if len(os.fsencode(str(full))) >= path_max:
        raise UsageError(
            f"{arg} {_short(p)}: the path has {len(os.fsencode(str(full)))} bytes; "
            f"allowed: fewer than {path_max} (ENAMETOOLONG)"
        )


def check_out_file(path: str | os.PathLike, arg: str, suffixes: Sequence[str] = ()) -> Path:
    """``UsageError`` unless ``path`` can be written as a file (checked before any work)."""
    p = Path(path)
    if suffixes and p.suffix.lower() not in suffixes:
        raise UsageError(
            f"{arg} {str(p)!r} has the suffix {p.suffix!r}; allowed: {', '.join(suffixes)}"
        )
    if p.is_dir():
        raise UsageError(f"{arg} {str(p)!r} is a folder; allowed: a file path")
    check_out_folder(p.parent if str(p.parent) else ".", arg=f"{arg}'s folder")
    return p


def check_in_file(path: str | os.PathLike, arg: str, what: str = "a file") -> Path:
    """``UsageError`` unless ``path`` is an existing readable file."""
    p = Path(path)
    if not p.is_file():
        state = "a folder" if p.is_dir() else "missing"
        raise UsageError(f"{arg} {str(p)!r} is {state}; allowed: {what}")
    if not os.access(p, os.R_OK):
        raise UsageError(f"{arg} {str(p)!r} is not readable")
    return p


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


#: errno -> what the user can do about it (the OS errors :func:`main` reports as one line:
#: the environment's, not a bug's).
_OS_ERRORS: dict[int, str] = {
    errno.ENOSPC: "free some space or choose another folder",
    errno.EDQUOT: "free some space or choose another folder",
    errno.EFBIG: "choose another folder",
    errno.EROFS: "the file system is read-only; choose a writable folder",
    errno.EACCES: "check the permissions or choose another folder",
    errno.EPERM: "check the permissions or choose another folder",
    errno.ENAMETOOLONG: "choose a shorter path",
    errno.ELOOP: "a symbolic link in the path points back at itself; fix or remove it",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EISDIR: "the path is a folder, not a file",
    errno.ENOENT: "a folder of the path is missing (was it removed?)",
    errno.EIO: "the device reported an I/O error",
    errno.EMFILE: "too many open files; raise the limit (ulimit -n)",
    errno.ENFILE: "too many open files in the system",
    errno.EXDEV: "choose a folder on one file system",
}


def os_error_text(exc: OSError, path: str | os.PathLike | None = None) -> str:
    """One line for an ``OSError``: the path, the system's words, the errno name and the
    remedy (``'runs/x/report.json': No space left on device (ENOSPC); free some space ...``)."""
    where = exc.filename if exc.filename is not None else path
    name = errno.errorcode.get(exc.errno or 0, "")
    text = exc.strerror or str(exc)
    remedy = _OS_ERRORS.get(exc.errno or -1)
    line = f"{_short(where)}: {text}" if where is not None else text
    if exc.filename2 is not None:
        line += f" (to {_short(exc.filename2)})"
    if name:
        line += f" ({name})"
    return line + (f"; {remedy}" if remedy else "")


@contextlib.contextmanager
def user_errors() -> Iterator[None]:
    """Turn the ``ValueError``/``TypeError`` of config validation into :class:`UsageError`.

    Wrap only the part of a command that checks arguments and builds configs, before any
    work: an error raised there is the user's input, one raised later is a bug.
    """
    try:
        yield
    except UserError:
        raise
    except (ValueError, TypeError) as exc:
        raise UsageError(str(exc)) from exc


# ---------------------------------------------------------------------------------------------
# spacebot tasks
# ---------------------------------------------------------------------------------------------


def register(subparsers) -> None:
    """Add ``spacebot tasks``."""
    p = subparsers.add_parser(
        "tasks",
        help=COMMANDS["tasks"][1],
        description="The task registry, one task per line: name, "
        "observation and action sizes, description.",
    )
    p.set_defaults(func=_tasks)


def _tasks(args: argparse.Namespace) -> int:
    import gymnasium as gym

    from warp_spacebot.envs import get_task, names

    rows = []
    for name in names():
        spec = get_task(name)
        env = spec.make_env(num_envs=1)
        space = env.single_action_space
        act = (
            f"Discrete({space.n})"
            if isinstance(space, gym.spaces.Discrete)
            else f"Box({env.num_actions})"
        )
        rows.append((name, f"obs {env.obs_dim}", f"act {act}", spec.description))
        env.close()
    width = [max(len(r[k]) for r in rows) for k in range(3)]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r[:3], width, strict=True)) + "  " + r[3])
    return 0


# ---------------------------------------------------------------------------------------------
# Parser and entry point
# ---------------------------------------------------------------------------------------------


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("warp-spacebot")
    except Exception:  # noqa: BLE001 - not installed (a source tree on sys.path)
        import warp_spacebot

        return warp_spacebot.__version__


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
        if name == __name__:
            register(sub)
        else:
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
        if debug or exc.errno not in _OS_ERRORS:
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
