"""The three kinds of sub-mission component of thesis table 3.1: tasks, payloads, requirements.

A sub-mission is one *task* + one *payload* + one *requirement* (sec. 3.1.2). The motion each
task stands for is given by table 3.2:

* fine manipulation: a small end-effector motion away from the arm's 'zero' position, base
  stable;
* grasp: a large arm motion back towards the 'zero' position, base stable;
* relocate: a large base motion with the arm held in its initial position.

Names are parsed leniently (case, spaces and hyphens do not matter, and table 3.1's
"Relocation" is accepted for table 3.2's "Relocate"); an unknown name raises ``ValueError``
naming it and listing the allowed names.
"""

from __future__ import annotations

import enum

__all__ = ["Task", "PayloadKind", "Requirement", "parse_task", "parse_payload", "parse_requirement"]


class Task(str, enum.Enum):
    """Desired motion of a sub-mission (tables 3.1 and 3.2)."""

    FINE_MANIPULATION = "fine_manipulation"
    GRASP = "grasp"
    RELOCATE = "relocate"


class PayloadKind(str, enum.Enum):
    """What the robot carries during a sub-mission (table 3.1).

    Table 3.1 lists "PM module"; the PM is mounted as option-a sub-assemblies of 3 or 4
    segments (tables A.2, A.3), so it is split into the two sub-assembly kinds here.
    """

    NONE = "none"
    BP_MODULE = "bp_module"
    PM_SUBASSEMBLY_3 = "pm_subassembly_3"
    PM_SUBASSEMBLY_4 = "pm_subassembly_4"


class Requirement(str, enum.Enum):
    """Success requirement of a sub-mission (table 3.1)."""

    CONNECT_ISSI = "connect_issi"
    DISCONNECT_ISSI = "disconnect_issi"
    MOVE_WITHIN = "move_within"


_ALIASES = {
    "relocation": "relocate",
    "fine": "fine_manipulation",
    "nothing": "none",
    "bp": "bp_module",
    "pm_3": "pm_subassembly_3",
    "pm_4": "pm_subassembly_4",
    "connect": "connect_issi",
    "disconnect": "disconnect_issi",
}


def _normalise(name: str) -> str:
    key = str(name).strip().lower().replace("-", "_").replace(" ", "_")
    return _ALIASES.get(key, key)


def _parse(enum_cls, kind: str, name):
    if isinstance(name, enum_cls):
        return name
    if not isinstance(name, str):
        raise ValueError(
            f"{kind}={name!r} is not allowed: give a name, one of {[m.value for m in enum_cls]}"
        )
    key = _normalise(name)
    for member in enum_cls:
        if member.value == key:
            return member
    raise ValueError(f"{kind}={name!r} is not allowed: choose one of {[m.value for m in enum_cls]}")


def parse_task(name: str | Task) -> Task:
    """The :class:`Task` called ``name``.

    Raises:
        ValueError: Unknown task name (the message lists the allowed names).
    """
    return _parse(Task, "task", name)


def parse_payload(name: str | PayloadKind) -> PayloadKind:
    """The :class:`PayloadKind` called ``name``.

    Raises:
        ValueError: Unknown payload name (the message lists the allowed names).
    """
    return _parse(PayloadKind, "payload", name)


def parse_requirement(name: str | Requirement) -> Requirement:
    """The :class:`Requirement` called ``name``.

    Raises:
        ValueError: Unknown requirement name (the message lists the allowed names).
    """
    return _parse(Requirement, "requirement", name)
