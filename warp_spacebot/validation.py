"""Config validation helpers shared by the envs, the missions and the training code.

A neutral, dependency-light module (NumPy only): ``envs/`` and ``training/`` both import it,
so neither has to import the other for a type check. The messages name the field, its value
and what is allowed (``errors.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "BOUNDS",
    "Bound",
    "check_field",
    "env_indices",
    "in_bounds",
    "bound_text",
    "is_finite_number",
    "is_int",
]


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


# ---------------------------------------------------------------------------------------------
# Physical bounds (issue 30, item 6)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Bound:
    """The largest magnitude a quantity of one kind may take, with its unit.

    Attributes:
        high: Upper bound [``unit``].
        unit: SI unit shown in the error.
    """

    high: float
    unit: str


#: Generous physical bounds of every design and config quantity, in one place. A finite
#: number past them is a typo or an overflow in the making (the USD attributes and the Warp
#: state are float32, max 3.4e38: 1e300 kg would come out as inf, and an inertia m * L^2 of
#: 1e5 kg * (100 m)^2 = 1e9 kg m^2 is still exact enough); no real free-flying robot, thesis
#: design, preset or test comes near them (the heaviest payload is the 76.65 kg mirror
#: sub-assembly of table A.3, the CubeSat bases are at most 40 kg and 0.4 m, the baselines
#: search masses up to 40 kg). Checked by ``RobotDesign``, ``ActuatorLimits`` and
#: ``SpaceRobotConfig``; sample counts of the command lines have their own limits where
#: they are used (``MAX_TRAJECTORY_STEPS``, ``MAX_TRIALS``, ``MAX_SEEDS``, ...).
BOUNDS: dict[str, Bound] = {
    # 100 t: the ISS's largest modules are ~20 t; a space robot or payload heavier than
    # 1e5 kg is not one this package models
    "mass": Bound(1e5, "kg"),
    # 100 m: the ISS's truss is ~110 m long; a base, link, payload, reach, tolerance or
    # start distance above 100 m is not a robot arm's
    "length": Bound(100.0, "m"),
    # osmium, the densest element, is 22.6e3 kg/m^3
    "density": Bound(1e5, "kg/m^3"),
    # 1000 g: a gravity or acceleration beyond is no task's
    "acceleration": Bound(1e4, "m/s^2"),
    # 1 MN: a large rocket engine; cold-gas thrusters give mN to N
    "force": Bound(1e6, "N"),
    # 1 MN m: far above any reaction wheel or joint motor (mN m to kN m)
    "torque": Bound(1e6, "N m"),
    # 1e4 rad/s (~95,000 rpm): above any joint, wheel or servo bandwidth
    "rate": Bound(1e4, "rad/s"),
    # speeds of the arm and base: orbital speed is 7.7e3 m/s
    "speed": Bound(1e4, "m/s"),
    # angles (joint limits, targets, their noise): two turns each way; more is a unit error
    # (170, degrees given where radians are meant, is refused)
    "angle": Bound(4 * math.pi, "rad"),
    # durations and time steps: 1e7 s is ~116 days of simulated time
    "time": Bound(1e7, "s"),
    # dimensionless ratios (damping ratios, fractions, scales)
    "ratio": Bound(1e6, "-"),
    # counts of samples, steps, points or episodes one run holds in memory: 1e8 float64
    # samples of one state entry are 0.8 GB, more cannot fit a machine of our kind per entry
    "count": Bound(1e8, "samples"),
}


def in_bounds(x: Any, kind: str, *, low: float = 0.0, low_open: bool = True) -> bool:
    """Whether ``x`` is a finite real number (not a bool) in ``(low, high]`` (``[low,
    high]`` without ``low_open``), ``high`` the :data:`BOUNDS` of ``kind``."""
    if not is_finite_number(x):
        return False
    hi = BOUNDS[kind].high
    return (x > low if low_open else x >= low) and x <= hi


def bound_text(kind: str, *, low: float = 0.0, low_open: bool = True) -> str:
    """The allowed range of :func:`in_bounds` as text: ``"a finite number in (0, 1e+05]
    kg"``."""
    b = BOUNDS[kind]
    left = "(" if low_open else "["
    return f"a finite number in {left}{low:g}, {b.high:g}] {b.unit}"


def env_indices(env_ids: Any, n: int, device: Any, *, unique: bool = False):
    """``env_ids`` as a 1-D int64 torch tensor of env indices in ``[0, n)`` on ``device``.

    Args:
        env_ids: Anything ``torch.as_tensor`` reads as integers (a list, an array, a tensor).
        n: The number of envs.
        device: The torch device of the result.
        unique: Refuse an index that appears twice.

    Raises:
        ValueError: Not integers (booleans and floats included), an index outside ``[0, n)``
            (negative ones too), or, with ``unique``, a repeated index; the message names
            ``env_ids``, its value and what is allowed.
    """
    import torch  # only the callers that hold torch tensors need it

    allowed = f"allowed: integer env indices in [0, {n})"
    try:
        raw = torch.as_tensor(env_ids, device=device).reshape(-1)
    except (TypeError, ValueError, RuntimeError):
        raise ValueError(f"env_ids={env_ids!r} is not allowed; {allowed}") from None
    if raw.dtype == torch.bool or raw.is_floating_point() or raw.is_complex():
        raise ValueError(
            f"env_ids={env_ids!r} is not allowed; {allowed} (a boolean selection is a mask)"
        )
    ids = raw.to(torch.long)
    if ids.numel() and (int(ids.min()) < 0 or int(ids.max()) >= n):
        raise ValueError(
            f"env_ids={ids.tolist()} is not allowed; {allowed} (negative indices are not accepted)"
        )
    if unique and ids.unique().numel() != ids.numel():
        raise ValueError(f"env_ids={ids.tolist()} is not allowed: an index appears twice")
    return ids
