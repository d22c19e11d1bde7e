"""Atomic file writes: a failed or interrupted write never leaves a half-written file.

Everything the package writes (reports, checkpoints, stages, figures) goes through
:func:`atomic_path`: the content is written to a temporary file in the destination folder
and moved into place with ``os.replace``, which is atomic on POSIX and Windows.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from warp_spacebot.config_io import json_default

__all__ = ["atomic_path", "json_out_path", "write_json", "write_text"]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it onto ``path``.

    On an exception the temporary file is removed and ``path`` is left as it was. The
    destination folder is created if needed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=suffix or path.suffix or ".tmp", dir=path.parent
    )
    os.close(fd)
    # mkstemp creates 0600 files; give the result the permissions a plain open() would.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json(path: str | os.PathLike, data, indent: int = 2, allow_nan: bool = True) -> Path:
    """Write ``data`` as JSON to ``path`` atomically (numpy scalars and arrays allowed)."""
    text = json.dumps(data, indent=indent, default=json_default, allow_nan=allow_nan)
    return write_text(path, text + "\n")


def json_out_path(out: str | os.PathLike | None, default: Path, name: str) -> Path:
    """Resolve an ``--out`` option that may name a JSON file or a folder (then ``folder/name``).

    Args:
        out: The option's value; None gives ``default``.
        default: Default file path.
        name: File name used inside a folder, e.g. ``"dynamics.json"``.
    """
    if out is None:
        return Path(default)
    p = Path(out)
    if p.is_dir() or p.suffix.lower() != ".json":
        return p / name
    return p
