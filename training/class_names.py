"""The allow-list of the class names a config may give rsl_rl (issue 30, item 7).

rsl_rl builds its algorithm, models and distributions from ``class_name`` strings through
``rsl_rl.utils.resolve_callable``, which imports any module on the path and returns any
attribute of it; the object is then called with keywords from the same config. The configs
of a run folder (``run.json``, ``config.json``) are files a user may edit or receive, so a
class name read from one reaches that importer only through :func:`check_class_name`: it
allows rsl_rl's own algorithms, models and distributions and the package's subclasses of
them (:data:`ALLOWED`), under the spellings rsl_rl and :func:`~warp_spacebot.config_io.
to_jsonable` write (``"PPO"``, ``"module:Class"``, ``"module.Class"``), and refuses anything
else before an import. A class object given in code is trusted and passes unchanged.

Nothing here imports a listed module at import time (and ``ast`` sees no import of one), so
the module sits below every module that uses it.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

from warp_spacebot.resolve import canonical, resolve, split

__all__ = ["ALLOWED", "check_class_name", "check_class_names", "resolve_class_name"]

_RSL_ALGORITHMS = ("PPO", "Distillation")
_RSL_MODELS = ("MLPModel", "CNNModel", "RNNModel")
_RSL_DISTRIBUTIONS = (
    "GaussianDistribution",
    "HeteroscedasticGaussianDistribution",
    "BetaDistribution",
)

#: Module -> the class names allowed from it: rsl_rl's classes (by their defining module
#: and the packages that re-export them) and the package's rsl_rl subclasses (ORCHID's
#: PPO, the hard-gated mission's PPO, the PID actor, HARL's modification network).
ALLOWED: dict[str, frozenset[str]] = {
    "rsl_rl.algorithms": frozenset(_RSL_ALGORITHMS),
    "rsl_rl.algorithms.ppo": frozenset({"PPO"}),
    "rsl_rl.algorithms.distillation": frozenset({"Distillation"}),
    "rsl_rl.models": frozenset(_RSL_MODELS),
    "rsl_rl.models.mlp_model": frozenset({"MLPModel"}),
    "rsl_rl.models.cnn_model": frozenset({"CNNModel"}),
    "rsl_rl.models.rnn_model": frozenset({"RNNModel"}),
    "rsl_rl.modules": frozenset(_RSL_DISTRIBUTIONS),
    "rsl_rl.modules.distribution": frozenset(_RSL_DISTRIBUTIONS),
    "warp_spacebot.training.orchid": frozenset({"OrchidPPO"}),
    "warp_spacebot.training.orchid.mission": frozenset({"MissionOrchidPPO"}),
    "warp_spacebot.training.orchid.pid_policy": frozenset({"PIDController"}),
    "warp_spacebot.training.harl": frozenset({"ModificationActor"}),
    "warp_spacebot.training.harl.expert": frozenset({"ModificationActor"}),
}

#: Bare names rsl_rl looks up inside its own package.
_BARE = frozenset(_RSL_ALGORITHMS + _RSL_MODELS + _RSL_DISTRIBUTIONS)


def _split(name: str) -> tuple[str, str] | None:
    """``(module, attribute)`` of an allowed qualified name (the module current), else None.

    A name outside :data:`ALLOWED` as written is allowed when its module is a package (or
    rsl_rl) module and holds one of the allowed class objects under an allowed name (the
    module is imported for that check; any other module is not).
    """
    try:
        module, attr = split(name)
    except ValueError:
        return None
    if attr in ALLOWED.get(module, ()):
        return module, attr
    same = [m for m, names in ALLOWED.items() if attr in names]
    if not same or module.split(".")[0] not in ("warp_spacebot", "rsl_rl"):
        return None
    obj = _attribute(module, attr)
    allowed = obj is not None and any(obj is _attribute(m, attr) for m in same)
    return (module, attr) if allowed else None


def _attribute(module: str, attr: str) -> Any:
    """``module.attr`` (importing ``module``), or None where there is no such thing."""
    try:
        return getattr(importlib.import_module(module), attr, None)
    except ImportError:
        return None


def _allowed_text() -> str:
    bare = ", ".join(sorted(_BARE))
    own = ", ".join(
        f"{m}:{n}" for m, names in ALLOWED.items() if m.startswith("warp_spacebot") for n in names
    )
    return f"rsl_rl's {bare} (bare or 'module:Class'), or the package's {own}"


def check_class_name(value: Any, field: str) -> Any:
    """``value`` in its current spelling if it may reach rsl_rl's importer, else
    ``ValueError`` naming ``field``, the value and what is allowed.

    Args:
        value: A ``class_name``: a class object (code, trusted) or a string (a config file).
        field: What to name in the error (``"run.json train.actor_class"``).

    Returns:
        A class object or a bare rsl_rl name unchanged; a qualified name as written, or,
        when its module has moved (:data:`warp_spacebot.resolve.ALIASES`), as
        ``"new.module:Class"``.

    Raises:
        ValueError: A string outside :data:`ALLOWED`, or neither a string nor a class.
    """
    if isinstance(value, type):
        return value
    if isinstance(value, str) and value in _BARE:
        return value
    if isinstance(value, str) and _split(value) is not None:
        return canonical(value)
    raise ValueError(f"{field}={value!r} is not an allowed class; allowed: {_allowed_text()}")


def resolve_class_name(value: Any, field: str) -> type:
    """The class :func:`check_class_name` allows for ``value`` (imported only then)."""
    value = check_class_name(value, field)
    if isinstance(value, type):
        return value
    if value in _BARE:  # a bare rsl_rl name: the package that exports it
        module = next(m for m in ("rsl_rl.algorithms", "rsl_rl.models", "rsl_rl.modules")
                      if value in ALLOWED[m])  # fmt: skip
        return getattr(importlib.import_module(module), value)
    return resolve(value)


def check_class_names(cfg: Any, where: str) -> None:
    """Check every ``class_name`` entry of ``cfg`` (nested dicts and lists) with
    :func:`check_class_name`; the error names ``where`` and the entry's key path."""

    def walk(x: Any, path: str) -> None:
        if isinstance(x, Mapping):
            for k, v in x.items():
                sub = f"{path}.{k}" if path else str(k)
                if k == "class_name":
                    check_class_name(v, f"{where} {sub}")
                else:
                    walk(v, sub)
        elif isinstance(x, (list, tuple)):
            for i, v in enumerate(x):
                walk(v, f"{path}[{i}]")

    walk(cfg, "")
