"""One writer per run folder: :func:`run_lock`, the lock every run command holds.

Two commands on the same ``--out`` would duplicate the work and interleave their checkpoints,
so every command that writes a run folder (``train``, ``mission``, ``orchid``, ``baselines``,
``harl``, ``experiment``) holds ``<folder>/.spacebot.lock`` while it runs:

* the lock is an exclusive ``flock`` on that file (a byte-range lock on Windows), taken
  without waiting; the operating system drops it when its process ends in any way
  (``SIGKILL`` included), so a lock is never left held by a dead process and no pid has to
  be trusted to decide (a reused pid, a pid of another host);
* the file holds the owner's pid, host, command and start time (JSON), what a refused second
  run reports: :class:`RunLockedError`, ``spacebot <cmd>: error: ...`` (exit 2);
* a lock file whose owner is gone (its ``flock`` is free: a killed run) is taken over with a
  ``UserWarning`` naming the old pid and host;
* on exit the file is removed while still locked (a run that opened the old file then sees
  it is no longer the folder's lock file and opens the new one: two runs never both hold it);
* a process may take the lock of a folder it holds already (an experiment's job that
  locks its own run folder inside the experiment's is another folder; the same one nests).

Example::

    with run_lock(out, "orchid"):
        train_orchid(cfg, out_dir=out)
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

from warp_spacebot.errors import UserError

try:  # POSIX
    import fcntl
except ImportError:  # Windows: a byte-range lock of the same meaning
    fcntl = None
    import msvcrt

__all__ = ["LOCK_FILE", "RunLockedError", "run_lock", "read_lock"]

#: The lock file in a run folder.
LOCK_FILE = ".spacebot.lock"

#: Folders this process holds, by real path: the open lock file and a nesting count.
_HELD: dict[str, list] = {}


class RunLockedError(UserError, RuntimeError):
    """Another live run writes the folder; the message names it, its pid and host."""


def read_lock(folder: str | os.PathLike) -> dict | None:
    """The owner a folder's lock file names (``{"pid", "host", "command", "started"}``), or
    None without a readable one (no file, empty, damaged)."""
    try:
        text = (Path(folder) / LOCK_FILE).read_text(encoding="utf-8")
        info = json.loads(text)
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return info if isinstance(info, dict) else None


def _owner(info: dict | None) -> str:
    if not info:
        return "an unknown process"
    since = info.get("started")
    when = "" if not isinstance(since, str) else f", since {since}"
    return (
        f"pid {info.get('pid')!r} on host {info.get('host')!r} "
        f"(spacebot {info.get('command')}{when})"
    )


def _try_lock(fd: int) -> None:
    """Lock the open file ``fd`` exclusively without waiting; ``BlockingIOError`` if another
    process holds it."""
    if fcntl is not None:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return
    os.lseek(fd, 0, os.SEEK_SET)
    try:
        msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
    except OSError:
        raise BlockingIOError from None


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except FileNotFoundError:
        return False


def _acquire(folder: Path, command: str) -> int:
    """Lock ``folder`` for this process; the open lock file's descriptor."""
    path = folder / LOCK_FILE
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            _try_lock(fd)
        except BlockingIOError:
            os.close(fd)
            owner = _owner(read_lock(folder))
            raise RunLockedError(
                f"run folder {str(folder)!r} is in use by another run: {owner}; allowed: wait "
                "for that run to end, or another --out"
            ) from None
        except BaseException:
            os.close(fd)
            raise
        if _same_file(fd, path):
            break
        os.close(fd)  # the owner removed it as we opened it: lock the folder's new file
    try:
        before = read_lock(folder)
        if before or os.fstat(fd).st_size:
            warnings.warn(
                f"run folder {str(folder)!r}: taking over the lock left by "
                f"{_owner(before)}, which holds it no more (the run ended without "
                "releasing it: killed, or the machine stopped)",
                UserWarning,
                stacklevel=4,
            )
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": command,
            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, (json.dumps(info) + "\n").encode())
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        raise
    return fd


@contextlib.contextmanager
def run_lock(folder: str | os.PathLike, command: str) -> Iterator[Path]:
    """Hold the lock of run folder ``folder`` (created if needed, and removed again if the
    block wrote nothing there) for the ``with`` block.

    Args:
        folder: The run folder.
        command: The ``spacebot`` command that writes it (``"orchid"``, ...), for the message
            a second run gets.

    Yields:
        The folder as a ``Path``.

    Raises:
        RunLockedError: A live process holds it (the message names its pid and host).
    """
    folder = Path(folder)
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    real = os.path.realpath(folder)
    held = _HELD.get(real)
    if held is not None:  # nested in this process: one lock, counted
        held[1] += 1
        try:
            yield folder
        finally:
            held[1] -= 1
        return
    fd = _acquire(folder, command)
    _HELD[real] = [fd, 1]
    try:
        yield folder
    finally:
        del _HELD[real]
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)  # where the file cannot be removed, it names no owner
        with contextlib.suppress(OSError):
            os.unlink(folder / LOCK_FILE)  # still locked: nobody can hold it in between
        os.close(fd)  # releases the lock
        if created:  # a run refused before writing anything leaves no empty folder behind
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty
