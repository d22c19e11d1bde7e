"""Design files: a Ta-DAH robot as JSON that ``spacebot train / orchid / mission`` fly.

``spacebot tadah`` writes ``design_nmN.json`` per joint count and ``design.json`` (the
selected joint count) into its run folder; ``--design FILE`` of ``spacebot train``,
``spacebot orchid`` and ``spacebot mission`` reads one back. The format::

    {"format": "warp-spacebot-design", "version": 1,
     "design": {<every RobotDesign field, SI units>},
     "provenance": {"tool": "spacebot tadah", "mission": ..., "nm": ..., "command": ...,
                    "form_factor": ..., "wheel": ..., "thruster": ..., "duration_s": ...,
                    "cost": ..., "selected_because": ..., "config": {...}}}

``design`` holds :class:`~warp_spacebot.design.RobotDesign`'s fields as
:func:`~warp_spacebot.config_io.to_jsonable` writes them (missing nested fields take their
defaults); ``provenance`` is free-form and only recorded. :func:`read_design_file` refuses a
bad file with one line naming the file and the field.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from warp_spacebot.design import RobotDesign

__all__ = ["FORMAT", "VERSION", "design_file_data", "write_design_file", "read_design_file"]

FORMAT = "warp-spacebot-design"
VERSION = 1


def design_file_data(design: RobotDesign, provenance: dict[str, Any] | None = None) -> dict:
    """The JSON data of a design file for ``design`` (module docstring)."""
    from warp_spacebot.config_io import to_jsonable

    return {
        "format": FORMAT,
        "version": VERSION,
        "design": to_jsonable(design),
        "provenance": to_jsonable(dict(provenance or {})),
    }


def write_design_file(
    path: str | os.PathLike, design: RobotDesign, provenance: dict[str, Any] | None = None
) -> Path:
    """Write ``design`` (and its provenance) as a design file; returns the path."""
    from warp_spacebot.io import write_json

    return write_json(path, design_file_data(design, provenance), allow_nan=False)


def read_design_file(path: str | os.PathLike) -> RobotDesign:
    """Read a design file back as a :class:`RobotDesign`.

    Raises:
        ValueError: One line naming the file and the field: not a file, not JSON, another
            format or version, an unknown or missing field, or a value RobotDesign refuses.

    """
    from warp_spacebot.config_io import from_jsonable

    p = Path(path)
    if not p.is_file():
        raise ValueError(
            f"design file {str(p)!r}: no such file (give a JSON file that "
            "spacebot tadah wrote, e.g. runs/tadah/design.json)"
        )
    try:
        data = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"design file {str(p)!r}: not readable JSON ({exc})") from None
    where = f"design file {str(p)!r}"
    if not isinstance(data, dict):
        raise ValueError(f"{where}: the top level is {type(data).__name__}, allowed: an object")
    if data.get("format") != FORMAT:
        raise ValueError(f"{where}: field 'format'={data.get('format')!r}, allowed: {FORMAT!r}")
    if data.get("version") != VERSION:
        raise ValueError(f"{where}: field 'version'={data.get('version')!r}, allowed: {VERSION}")
    d = data.get("design")
    if not isinstance(d, dict):
        raise ValueError(
            f"{where}: field 'design' is {type(d).__name__}, allowed: an object "
            "of RobotDesign fields"
        )
    fields = {f.name: f for f in dataclasses.fields(RobotDesign)}
    for name in d:
        if name not in fields:
            raise ValueError(f"{where}: field 'design.{name}' is unknown, allowed: {list(fields)}")
    for name in ("base_dims", "base_mass", "link_lengths"):
        if name not in d:
            raise ValueError(f"{where}: field 'design.{name}' is missing (required)")
    for name in ("link_model", "end_effector", "payload"):
        v = d.get(name)
        if v is None:
            continue
        if not isinstance(v, dict):
            raise ValueError(f"{where}: field 'design.{name}'={v!r}, allowed: an object")
        sub = [f.name for f in dataclasses.fields(fields[name].default_factory())]
        for k in v:
            if k not in sub:
                raise ValueError(f"{where}: field 'design.{name}.{k}' is unknown, allowed: {sub}")
    try:
        design = from_jsonable(RobotDesign, d)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}: field 'design': {exc}") from None
    if not isinstance(design, RobotDesign):  # pragma: no cover - from_jsonable's contract
        raise ValueError(f"{where}: field 'design' is not a RobotDesign")
    return design


def design_option(path: str | os.PathLike | None) -> RobotDesign | None:
    """``--design FILE`` of the training commands: the file's robot, or None without one.

    Raises:
        UsageError: The one-line message of :func:`read_design_file` (the command exits 2).

    """
    if path is None:
        return None
    from warp_spacebot.errors import UsageError

    try:
        return read_design_file(path)
    except ValueError as exc:
        raise UsageError(f"--design: {exc}") from None
