"""Argument types and checks of the command line, as a leaf utility (stdlib only).

The ``argparse`` types (:func:`positive_int`, :func:`nonnegative_int`, :func:`seed_int`,
:func:`bounded_int`, :func:`positive_float`), the checks of input and output paths made before
any work (:func:`check_out_folder`, :func:`check_out_file`, :func:`check_in_file`), the one-line
text of an ``OSError`` (:func:`os_error_text`) and :func:`user_errors`, which turns a config's
``ValueError`` into a :class:`~warp_spacebot.errors.UsageError`. Library code that checks a
user's arguments (a run folder, a file) imports them from here, never from the CLI
(``docs/ARCHITECTURE.md``: the CLI is the top layer and nothing imports it).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import math
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from warp_spacebot.errors import UsageError, UserError

__all__ = [
    "MAX_SEED",
    "OS_ERRORS",
    "bounded_int",
    "check_in_file",
    "check_out_file",
    "check_out_folder",
    "nonnegative_int",
    "os_error_text",
    "positive_float",
    "positive_int",
    "seed_int",
    "user_errors",
]


#: Largest ``--seed`` (2**31 - 1): every RNG the package seeds (torch, NumPy, Warp's uint32
#: streams) takes it, with room for the derived seeds (``seed + 1`` of an evaluation env,
#: ``seed + k`` of a job) in a signed 32-bit int.
MAX_SEED = 2**31 - 1


def _int_in(text: str, low: float, high: float, allowed: str) -> int:
    """``text`` as an int in [``low``, ``high``], else argparse's error naming ``allowed``."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an int; allowed: {allowed}") from None
    if not low <= v <= high:
        raise argparse.ArgumentTypeError(f"{v}; allowed: {allowed}")
    return v


def positive_int(text: str) -> int:
    """``argparse`` type: an int >= 1."""
    return _int_in(text, 1, math.inf, "an int >= 1")


def nonnegative_int(text: str) -> int:
    """``argparse`` type: an int >= 0."""
    return _int_in(text, 0, math.inf, "an int >= 0")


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


#: errno -> what the user can do about it (the OS errors ``spacebot`` reports as one line: the
#: environment's, not a bug's).
OS_ERRORS: dict[int, str] = {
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
    remedy = OS_ERRORS.get(exc.errno or -1)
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
