"""Config validation helpers shared by the envs, the missions and the training code.

A neutral, dependency-light module (NumPy only): ``envs/`` and ``training/`` both import it,
so neither has to import the other for a type check. The messages name the field, its value
and what is allowed (``errors.py``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["check_field", "is_finite_number", "is_int"]


def check_field(owner: Any, name: str, ok: bool, allowed: str) -> None:
    """Raise ``ValueError`` naming ``owner.name``, its value and what is allowed unless ``ok``.

    Args:
        owner: The config instance (its class name prefixes the message).
        name: Field name; its current value is read from ``owner``.
        ok: Whether the value is valid.
        allowed: Human-readable description of the valid values.

    Raises:
        ValueError: ``ok`` is false.

    """
    if not ok:
        value = getattr(owner, name)
        raise ValueError(f"{type(owner).__name__}.{name}={value!r} is invalid; allowed: {allowed}")


def is_int(x: Any) -> bool:
    """Whether ``x`` is an int (also a NumPy integer such as ``np.int64(4)``), not a bool."""
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def is_finite_number(x: Any, *, numpy_scalars: bool = True) -> bool:
    """Whether ``x`` is a finite real number, not a bool.

    Args:
        x: The value to check.
        numpy_scalars: Also accept NumPy scalars (``np.float32(1.0)``, ``np.int64(2)``).
            False accepts Python ``int`` and ``float`` only (``np.float64`` is a ``float``).

    """
    kinds = (int, float, np.number) if numpy_scalars else (int, float)
    return isinstance(x, kinds) and not isinstance(x, bool) and math.isfinite(x)
