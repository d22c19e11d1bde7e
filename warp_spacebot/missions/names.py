"""The thesis missions' names, in their two spellings (no heavy imports).

A mission has a *key*, the Python spelling used by the mission data, the env configs and the
run configs (``"inner_bp"``), and a *name*, the spelling of task names and the command line
(``"inner-bp"``, as in ``space-robot/inner-bp/relocate``). :func:`mission_key` and
:func:`mission_name` take either spelling (any case, ``-``, ``_`` or a space between the
words), check it and return the one asked for; everything else in the package converts
through them.
"""

from __future__ import annotations

from typing import Any

__all__ = ["MISSION_NAMES", "MISSION_TASK_NAMES", "is_mission", "mission_key", "mission_name"]

#: The thesis missions (sec. 3.3) as keys: inner BP, outer BP, PM.
MISSION_NAMES: tuple[str, ...] = ("inner_bp", "outer_bp", "pm")

#: The same missions as task and command-line names.
MISSION_TASK_NAMES: tuple[str, ...] = tuple(k.replace("_", "-") for k in MISSION_NAMES)


def _normalise(name: Any) -> str | None:
    if not isinstance(name, str):
        return None
    return name.strip().lower().replace("-", "_").replace(" ", "_")


def is_mission(name: Any) -> bool:
    """Whether ``name`` is a thesis mission in either spelling (``"inner-bp"``, ``"inner_bp"``)."""
    return _normalise(name) in MISSION_NAMES


def mission_key(name: Any) -> str:
    """``"inner-bp"`` / ``"inner_bp"`` / ``"Inner BP"`` -> ``"inner_bp"``.

    Raises:
        ValueError: ``name`` is not a thesis mission; the message names it and the allowed
            missions.

    """
    key = _normalise(name)
    if key not in MISSION_NAMES:
        raise ValueError(
            f"mission={name!r} is not a thesis mission; allowed: "
            f"{', '.join(MISSION_TASK_NAMES)} (or {', '.join(MISSION_NAMES)})"
        )
    return key


def mission_name(name: Any) -> str:
    """``"inner_bp"`` / ``"inner-bp"`` / ``"Inner BP"`` -> ``"inner-bp"`` (the task-name spelling).

    Raises:
        ValueError: As :func:`mission_key`.

    """
    return mission_key(name).replace("_", "-")
