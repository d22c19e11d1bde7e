"""The one resolver of stored ``"module:Name"`` strings, with the one table of moved modules.

Run folders store classes and functions by name: ``config.json`` / ``run.json`` hold the
``class_name`` strings rsl_rl imports (``"module:Class"``, as
:func:`~warp_spacebot.config_io.to_jsonable` writes a class), job lists hold
``"module:function"``. A module that moves keeps those files readable through one entry of
:data:`ALIASES` (old module -> new module, like rsl_rl's ``resolve_callable`` plus an alias
table), not through a shim module left at the old path (``docs/ARCHITECTURE.md``).

* :func:`canonical_module`: a module name with the aliases applied (a submodule of a moved
  module moves with it).
* :func:`split`: ``(module, attribute path)`` of ``"module:Attr.Nested"`` or
  ``"module.Name"``, the module canonical.
* :func:`canonical`: a stored reference in its current spelling (what rsl_rl can import):
  unchanged unless its module moved.
* :func:`resolve`: the object a reference names (imports its module).

A leaf utility: nothing here imports a package module at import time.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["ALIASES", "canonical_module", "split", "canonical", "resolve"]

#: Old module -> the module it moved to (the architecture move, issue 25). Stored strings
#: name the old paths; no module is left there.
ALIASES: dict[str, str] = {
    "warp_spacebot.training.pid": "warp_spacebot.training.orchid.pid_policy",
    "warp_spacebot.training.pid_policy": "warp_spacebot.training.orchid.pid_policy",
    "warp_spacebot.training.orchid_mission": "warp_spacebot.training.orchid.mission",
    "warp_spacebot.training.design_space": "warp_spacebot.training.orchid.design_space",
    "warp_spacebot.training.baselines": "warp_spacebot.training.orchid.baselines",
    "warp_spacebot.training.space_train": "warp_spacebot.training.ppo.space",
    "warp_spacebot.training.flows": "warp_spacebot.training.harl.flows",
    "warp_spacebot.training.harl_settings": "warp_spacebot.training.harl.settings",
    "warp_spacebot.kernels.pid": "warp_spacebot.kernels.pid_tracking",
    "warp_spacebot.tadah.base": "warp_spacebot.tadah.spacecraft",
    "warp_spacebot.tadah.pid": "warp_spacebot.tadah.tracking",
    "warp_spacebot.envs.mission_runner": "warp_spacebot.control.mission_runner",
    "warp_spacebot.envs.space_robot_task": "warp_spacebot.envs.space_robot.task",
    "warp_spacebot.telescope": "warp_spacebot.missions.telescope",
}


def canonical_module(module: str) -> str:
    """``module`` with :data:`ALIASES` applied: the longest moved prefix is replaced
    (``"warp_spacebot.training.flows"`` -> ``"warp_spacebot.training.harl.flows"``); a module
    that did not move comes back unchanged."""
    parts = module.split(".")
    for i in range(len(parts), 0, -1):
        new = ALIASES.get(".".join(parts[:i]))
        if new is not None:
            return ".".join([new, *parts[i:]])
    return module


def split(ref: str) -> tuple[str, str]:
    """``(module, attribute path)`` of ``ref``, the module canonical.

    Args:
        ref: ``"module:Attr"`` or ``"module:Attr.Nested"`` (explicit), or ``"module.Attr"``
            (the last dot splits).

    Raises:
        ValueError: ``ref`` is not a string with a module and an attribute.
    """
    if isinstance(ref, str) and ":" in ref:
        module, attr = ref.rsplit(":", 1)
    elif isinstance(ref, str) and "." in ref:
        module, attr = ref.rsplit(".", 1)
    else:
        module = attr = ""
    if not (module and attr):
        raise ValueError(f"{ref!r} is not a reference; allowed: 'module:Name' or 'module.Name'")
    return canonical_module(module), attr


def canonical(ref: str) -> str:
    """``ref`` in its current spelling: as written when its module has not moved, else
    ``"new.module:Name"`` (also for a stored ``"old.module.Name"``).

    Raises:
        ValueError: ``ref`` is not a reference (:func:`split`).
    """
    module, attr = split(ref)
    sep = ":" if ":" in ref else "."
    return ref if ref == f"{module}{sep}{attr}" else f"{module}:{attr}"


def resolve(ref: str) -> Any:
    """The object ``ref`` names (``"module:Attr.Nested"`` or ``"module.Name"``, old module
    names through :data:`ALIASES`); imports its module.

    Raises:
        ValueError: ``ref`` is not a reference (:func:`split`).
        ImportError, AttributeError: No such module or attribute.
    """
    module, attr = split(ref)
    target: Any = importlib.import_module(module)
    for part in attr.split("."):
        target = getattr(target, part)
    return target
