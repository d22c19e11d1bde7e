"""Config I/O: frozen config dataclasses to JSON-ready data and back (the one place).

* :func:`to_jsonable`: a config (dataclasses, mappings, sequences, classes) as JSON-ready
  data. Every run writes its resolved config with it (``config.json``), and the run-config
  hash of :mod:`warp_spacebot.training.checkpoint` is taken over its output, so its format is
  frozen: changing it would make every older run folder refuse to resume.
* :func:`from_jsonable`: the inverse for a declared type, through ``dacite`` (dataclasses
  from dicts by their type hints, tuples from lists, ints as floats where a float is
  declared; unknown keys are an error, values are validated by the configs themselves).
* :func:`json_default` / :func:`json_default_repr`: the ``default=`` of ``json.dumps`` for
  NumPy and torch values (``.tolist()``), raising or falling back to ``repr``.
* :func:`load_json`: a JSON file (a run's ``config.json``) read back, a file that cannot be
  read or parsed raising the caller's error.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
from collections.abc import Callable, Mapping
from typing import Any

import dacite

__all__ = ["to_jsonable", "from_jsonable", "json_default", "json_default_repr", "load_json"]


def to_jsonable(x: Any) -> Any:
    """Copy a config as JSON-ready data: dataclasses as dicts, classes as ``"module:Name"``.

    Mappings become dicts with ``str`` keys, lists and tuples lists; ``str``, ``int``,
    ``float``, ``bool`` and ``None`` are kept, anything else becomes its ``repr``.
    """
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: to_jsonable(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, Mapping):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, type):
        return f"{x.__module__}:{x.__qualname__}"
    return x if isinstance(x, (str, int, float, bool, type(None))) else repr(x)


def _int_as_float(value: Any) -> Any:
    if isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


#: dacite's settings: lists to tuples, JSON ints to declared floats, unknown keys an error;
#: no type check (the configs' own ``__post_init__`` checks give the clearer messages).
DACITE_CONFIG = dacite.Config(
    cast=[tuple], strict=True, check_types=False, type_hooks={float: _int_as_float}
)


@functools.cache
def _box(tp: Any) -> type:
    # dacite builds dataclasses; one field of type ``tp`` lets it build any declared type
    return dataclasses.make_dataclass("_Box", [("value", tp)])


def from_jsonable(tp: Any, value: Any) -> Any:
    """``value`` (JSON data as :func:`to_jsonable` writes it) as the declared type ``tp``.

    Args:
        tp: A type or type hint: a config dataclass, ``tuple[float, ...]``, ``X | None``, ...
        value: The JSON data (dicts, lists, numbers, strings, None).

    Returns:
        Dataclasses built from dicts (recursively, by their type hints; missing keys take
        the field defaults), tuples from lists, ints as floats where a float is declared;
        other values as they are.

    Raises:
        ValueError: A dict has a key that is not a field of its dataclass, or lacks a field
            without a default (the message names the type and the field).

    """
    if value is None:
        return None
    try:
        return dacite.from_dict(_box(tp), {"value": value}, DACITE_CONFIG).value
    except dacite.DaciteError as exc:
        name = getattr(tp, "__name__", repr(tp))
        raise ValueError(f"cannot read {name} from {value!r}: {exc}") from None


def json_default(o: Any) -> Any:
    """``json.dumps(..., default=json_default)``: NumPy and torch values as ``.tolist()``.

    Raises:
        TypeError: ``o`` has no ``tolist`` (as ``json.dumps`` itself would).

    """
    if hasattr(o, "tolist"):  # numpy and torch scalars and arrays
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def json_default_repr(o: Any) -> Any:
    """As :func:`json_default`, with ``repr(o)`` for anything without ``tolist``."""
    return o.tolist() if hasattr(o, "tolist") else repr(o)


def load_json(path: str | os.PathLike, error: Callable[[str], Exception]) -> Any:
    """``json.load`` of the file ``path``.

    Args:
        path: The JSON file.
        error: Builds the exception of a file that cannot be opened, decoded or parsed from
            the reason ``"<exception class>: <message>"``; it is raised ``from None``.

    Returns:
        The parsed JSON data (any JSON value: the caller checks its shape).
    """
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{type(exc).__name__}: {exc}") from None
