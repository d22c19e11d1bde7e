"""ORCHID's design space: named, bounded design entries and a learnable design distribution.

Thesis sec. 5.1.3 and 5.1.6:

* The design vector ``v`` (eq. 5.19's third argument) has one named entry per designable
  parameter, each with physical bounds and an initial value (:class:`DesignEntry`,
  :class:`DesignSpace`, :func:`design_space_for`).
* Bounds are enforced by a smooth, differentiable CELU bounding (eq. 5.20), so gradient steps
  can never leave the allowed box and the gradient is never zero inside it
  (:func:`celu_bound`).
* The design is a *distribution*: a Gaussian over the unbounded design ``u`` with a learnable
  mean and log standard deviation; ``v = bound(u)``. Every env draws its own design at the
  start of every episode; the final design is ``bound(mean)`` (:class:`DesignDistribution`).

The space-robot pattern of eq. 5.21 ``[l2, l3, l4, dx, dy, dz, m_SC]`` (for 5 joints; the same
pattern for 6 and 7) is :func:`space_robot_design_space`. Its entry names are the env's
:class:`~warp_spacebot.sim.DesignLayout` column names (``l2..l_{Nm-1}``, ``dx``, ``dy``,
``dz``, ``m_sc``), so it maps onto the space-robot design rows directly; the columns it does
not list (``l1 = 0``, the last link ``l_Nm``, the payload columns, which the env owns) keep
the env's values. :func:`design_space_for` gives every ``space-robot/<mission>/...`` task the
space for its joint count, started at the mission's Ta-DAH design (sec. 5.2.7's baseline).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from warp_spacebot.validation import is_finite_number

__all__ = [
    "DesignEntry",
    "DesignSpace",
    "DesignDistribution",
    "celu_bound",
    "celu_unbound",
    "design_space_for",
    "space_robot_design_space",
    "space_robot_design_space_at",
    "apply_design",
    "DESIGN_SPACES",
    "TASK_DESIGN_SPACES",
]


@dataclass(frozen=True)
class DesignEntry:
    """One designable parameter.

    Attributes:
        name: Env design column name (e.g. ``"pole_length"``).
        low: Lower bound [entry unit]; ``-inf`` for none.
        high: Upper bound [entry unit]; ``inf`` for none.
        init: Initial mean of the design distribution [entry unit], strictly inside the bounds.
        init_std: Initial standard deviation of the design distribution [entry unit].
        scale: Unit of the learnable parameters [entry unit]: the distribution's mean and std
            are stored divided by ``scale``, so one optimiser step moves every entry by about
            ``lr * scale`` (a 97 kg base mass and a 0.5 m link move comparably).
        alpha: CELU width ``alpha`` of eq. 5.20 [entry unit]; ``None``: 5 % of ``high - low``
            (or of ``scale`` with a single bound). Within ``alpha`` of a bound the mapping
            bends; further inside it is the identity.
    """

    name: str
    low: float
    high: float
    init: float
    init_std: float
    scale: float = 1.0
    alpha: float | None = None

    def __post_init__(self) -> None:
        if not (self.low < self.init < self.high):
            raise ValueError(
                f"DesignEntry {self.name!r}: need low < init < high, got "
                f"{self.low!r} < {self.init!r} < {self.high!r}"
            )
        for key in ("init_std", "scale"):
            v = getattr(self, key)
            if not (is_finite_number(v, numpy_scalars=False) and v > 0):
                raise ValueError(f"DesignEntry {self.name!r}: {key}={v!r}; allowed: finite > 0")
        alpha = self.alpha
        if alpha is not None and not (is_finite_number(alpha, numpy_scalars=False) and alpha > 0):
            raise ValueError(f"DesignEntry {self.name!r}: alpha={self.alpha!r}; allowed: > 0")
        a = self.resolved_alpha
        if math.isfinite(self.low) and math.isfinite(self.high) and 2 * a > self.high - self.low:
            raise ValueError(
                f"DesignEntry {self.name!r}: alpha={a!r} must be at most (high - low) / 2"
            )

    @property
    def resolved_alpha(self) -> float:
        """The CELU width actually used [entry unit]."""
        if self.alpha is not None:
            return float(self.alpha)
        if math.isfinite(self.low) and math.isfinite(self.high):
            return 0.05 * (self.high - self.low)
        return 0.05 * self.scale


@dataclass(frozen=True)
class DesignSpace:
    """An ordered set of :class:`DesignEntry`, one per optimised env design column.

    Env design columns that are not listed keep the env's default value (see
    :meth:`full_design`).

    Attributes:
        entries: The optimised entries, in the order of the design vector ``v``.
    """

    entries: tuple[DesignEntry, ...]

    def __post_init__(self) -> None:
        names = [e.name for e in self.entries]
        if not names or len(set(names)) != len(names):
            raise ValueError(f"DesignSpace needs distinct entry names, got {names}")

    @property
    def names(self) -> tuple[str, ...]:
        """Entry names, in order."""
        return tuple(e.name for e in self.entries)

    @property
    def dim(self) -> int:
        """D, the number of optimised entries."""
        return len(self.entries)

    def tensor(self, field: str, dtype=torch.float64) -> torch.Tensor:
        """``(D,)`` tensor of one :class:`DesignEntry` field (``alpha`` resolved)."""
        key = "resolved_alpha" if field == "alpha" else field
        return torch.tensor([float(getattr(e, key)) for e in self.entries], dtype=dtype)

    def columns(self, env_design_names: Sequence[str]) -> list[int]:
        """Indices of the entries in the env's design columns; ``ValueError`` if one is absent."""
        missing = [n for n in self.names if n not in env_design_names]
        if missing:
            raise ValueError(
                f"design entries {missing} are not env design columns {tuple(env_design_names)}"
            )
        return [list(env_design_names).index(n) for n in self.names]

    def full_design(
        self, v: torch.Tensor, default: torch.Tensor, env_design_names: Sequence[str]
    ) -> torch.Tensor:
        """The env's ``(B, D_env)`` design rows: ``default`` with the optimised columns set to v.

        Differentiable in ``v``.

        Args:
            v: ``(B, D)`` bounded designs (entry units).
            default: ``(D_env,)`` the env's design row for the columns not optimised.
            env_design_names: The env's design column names.
        """
        cols = self.columns(env_design_names)
        if cols == list(range(len(env_design_names))):
            return v.to(default.dtype)
        out = default.to(v.device).expand(v.shape[0], -1).clone().to(v.dtype)
        out[:, cols] = v
        return out


def celu_bound(
    u: torch.Tensor, low: torch.Tensor, high: torch.Tensor, alpha: torch.Tensor
) -> torch.Tensor:
    """Smooth bounding of eq. 5.20: maps any real ``u`` into the open box ``(low, high)``.

    ``CELU(x, a) = x`` for ``x >= 0`` and ``a (exp(x / a) - 1)`` otherwise (the thesis prints
    the switch at ``v >= 1``; CELU's definition, Barron 2017, switches at 0, which makes the
    map C1). A lower bound: ``low + a + CELU(u - low - a, a)``; an upper bound mirrors it;
    both are applied in turn. Inside ``[low + a, high - a]`` the result is ``u`` itself
    (gradient 1); outside it approaches the bound exponentially, with a positive gradient
    everywhere. Infinite bounds are skipped.

    Args:
        u: ``(..., D)`` unbounded designs.
        low, high, alpha: ``(D,)`` bounds and CELU widths, broadcast against ``u``.

    Returns:
        ``(..., D)`` designs strictly inside the bounds (to floating-point precision).
    """
    low, high, alpha = (t.to(u) for t in (low, high, alpha))
    fin_lo, fin_hi = torch.isfinite(low), torch.isfinite(high)
    lo = torch.where(fin_lo, low, torch.zeros_like(low))
    hi = torch.where(fin_hi, high, torch.zeros_like(high))
    # torch.celu takes a scalar alpha: use x / a so that a * celu(x / a, 1) = celu(x, a)
    lower = lo + alpha + alpha * torch.celu((u - lo - alpha) / alpha)
    v = torch.where(fin_lo, lower, u)
    upper = hi - alpha - alpha * torch.celu((hi - alpha - v) / alpha)
    return torch.where(fin_hi, upper, v)


def celu_unbound(
    v: torch.Tensor, low: torch.Tensor, high: torch.Tensor, alpha: torch.Tensor
) -> torch.Tensor:
    """Inverse of :func:`celu_bound` for ``v`` strictly inside ``(low, high)``.

    Used to start the distribution's mean exactly at the initial design.
    """
    low, high, alpha = (t.to(v) for t in (low, high, alpha))
    fin_lo, fin_hi = torch.isfinite(low), torch.isfinite(high)
    lo = torch.where(fin_lo, low, torch.zeros_like(low))
    hi = torch.where(fin_hi, high, torch.zeros_like(high))
    # undo the upper bound: v = hi - a - a celu((hi - a - x) / a)  ->  x
    y = (hi - alpha - v) / alpha
    x = hi - alpha - alpha * torch.where(y >= 0, y, torch.log1p(y.clamp(min=-1 + 1e-15)))
    x = torch.where(fin_hi, x, v)
    # undo the lower bound: x = lo + a + a celu((u - lo - a) / a)  ->  u
    z = (x - lo - alpha) / alpha
    u = lo + alpha + alpha * torch.where(z >= 0, z, torch.log1p(z.clamp(min=-1 + 1e-15)))
    return torch.where(fin_lo, u, x)


class DesignDistribution(nn.Module):
    """The Gaussian design distribution of sec. 5.1.3 over the unbounded design ``u``.

    Parameters (learnable, dimensionless, in units of each entry's ``scale``):
    ``mean`` ``(D,)`` and ``log_std`` ``(D,)``. ``u = scale * (mean + exp(log_std) * eps)``
    with ``eps ~ N(0, 1)``; the design is ``v = celu_bound(u)``. Everything is float64.

    Args:
        space: The design space (bounds, initial mean and std).
        min_std: Floor of the std [in units of ``scale``] (keeps ``log p`` finite).
    """

    def __init__(self, space: DesignSpace, min_std: float = 1e-3) -> None:
        super().__init__()
        self.space = space
        self.min_log_std = math.log(min_std)
        scale = space.tensor("scale")
        self.register_buffer("scale", scale)
        self.register_buffer("low", space.tensor("low"))
        self.register_buffer("high", space.tensor("high"))
        self.register_buffer("alpha", space.tensor("alpha"))
        init = celu_unbound(space.tensor("init"), self.low, self.high, self.alpha)
        self.mean = nn.Parameter(init / scale)
        self.log_std = nn.Parameter(torch.log(space.tensor("init_std") / scale))

    @property
    def std(self) -> torch.Tensor:
        """``(D,)`` std of ``u / scale`` (clamped at ``min_std``)."""
        return torch.exp(self.log_std.clamp(min=self.min_log_std))

    def bound(self, u: torch.Tensor) -> torch.Tensor:
        """``(..., D)`` unbounded ``u`` [entry units] -> designs ``v`` inside the bounds."""
        return celu_bound(u, self.low, self.high, self.alpha)

    @torch.no_grad()
    def sample(
        self, n: int, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Draw ``n`` designs.

        Returns:
            ``(v, u)``, both ``(n, D)`` float64 [entry units]: the bounded designs and the
            unbounded samples they came from (kept to reproduce ``v`` differentiably).
        """
        eps = torch.randn(n, self.mean.shape[0], dtype=self.mean.dtype, generator=generator)
        u = self.scale * (self.mean + self.std * eps)
        return self.bound(u), u

    def reparameterise(self, u: torch.Tensor) -> torch.Tensor:
        """Differentiable ``u``: the same values, as a function of ``mean`` and ``log_std``.

        The stored sample ``u`` fixes the noise ``eps = (u / scale - mean) / std`` at the
        current parameters (detached), so the result equals ``u`` and carries the
        reparameterisation gradients ``du/dmean = scale``, ``du/dlog_std = scale std eps``.

        Args:
            u: ``(..., D)`` stored unbounded samples.
        """
        u = u.to(self.mean.dtype)
        eps = ((u / self.scale - self.mean) / self.std).detach()
        return self.scale * (self.mean + self.std * eps)

    def log_prob(self, u: torch.Tensor) -> torch.Tensor:
        """``(...,)`` Gaussian log density of the unbounded samples ``u`` (of ``u / scale``)."""
        z = u.to(self.mean.dtype) / self.scale
        std = self.std
        return (
            -0.5 * ((z - self.mean) / std) ** 2 - torch.log(std) - 0.5 * math.log(2 * math.pi)
        ).sum(-1)

    def design(self) -> torch.Tensor:
        """The final design ``bound(scale * mean)``, ``(D,)`` [entry units] (sec. 5.1.3)."""
        return self.bound(self.scale * self.mean)

    def design_std(self) -> torch.Tensor:
        """``(D,)`` std of ``u`` [entry units] (before bounding)."""
        return self.scale * self.std


# ---------------------------------------------------------------------------------------------
# Per-task design spaces
# ---------------------------------------------------------------------------------------------

INF = math.inf


def _cartpole() -> DesignSpace:
    """CartPole [cart_mass [kg], pole_length [m] (full)], gymnasium's design as the start."""
    return DesignSpace(
        (
            DesignEntry("cart_mass", 0.1, 20.0, 1.0, 0.1, alpha=0.05),
            DesignEntry("pole_length", 0.1, 20.0, 1.0, 0.1, alpha=0.05),
        )
    )


def _pendulum() -> DesignSpace:
    """Pendulum [mass [kg], length [m]], gymnasium's design as the start (sec. 5.2.1)."""
    return DesignSpace(
        (
            DesignEntry("mass", 0.05, 20.0, 1.0, 0.1, alpha=0.025),
            # no upper bound: the thesis found lengths beyond 45 units (sec. 5.2.4)
            DesignEntry("length", 0.1, INF, 1.0, 0.1, alpha=0.05),
        )
    )


def _mountain_car() -> DesignSpace:
    """MountainCar [car_mass [-] relative to gymnasium's car]."""
    return DesignSpace((DesignEntry("car_mass", 0.1, 10.0, 1.0, 0.1, alpha=0.05),))


def space_robot_design_space(num_joints: int = 5, init=None) -> DesignSpace:
    """Eq. 5.21's pattern ``[l2, ..., l_{nm-1}, dx, dy, dz, m_SC]`` for ``num_joints`` joints.

    For 5 joints: ``[l2, l3, l4, dx, dy, dz, m_SC]``: the link lengths [m] of the middle
    links, the base dimensions [m] and the base mass [kg]; the names are the space-robot
    env's design columns. Bounds follow the ranges of the thesis's ORCHID designs (sec.
    5.2.7: links 0-0.6 m, bases up to 1.8 m and about 100 kg).

    Args:
        num_joints: Arm joints Nm (>= 3).
        init: Initial design ``{name: value}`` (e.g. a Ta-DAH robot's columns); entries not
            given start at a mid-size base (0.3 m, 20 kg) and 0.3 m links. A value within the
            CELU width ``alpha`` of a bound (a zero-length link) starts ``alpha`` inside it,
            where the bounding is still the identity up to ``exp(-1)``, so that its gradient
            is not vanishing.
    """
    if not isinstance(num_joints, int) or num_joints < 3:
        raise ValueError(f"num_joints={num_joints!r}; allowed: an int >= 3")
    init = dict(init or {})

    def entry(name, low, high, default, std, scale, alpha=None):
        v = float(init.pop(name, default))
        a = alpha if alpha is not None else 0.05 * scale
        if not math.isfinite(v):
            raise ValueError(f"init[{name!r}]={v!r}; allowed: a finite number")
        v = min(max(v, low + a), high - a)
        return DesignEntry(name, low, high, v, std, scale=scale, alpha=alpha)

    links = tuple(entry(f"l{i}", 0.0, 1.0, 0.3, 0.05, 0.1, 0.02) for i in range(2, num_joints))
    base = tuple(entry(f"d{ax}", 0.1, 2.0, 0.3, 0.05, 0.1, 0.02) for ax in "xyz")
    mass = entry("m_sc", 1.0, 150.0, 20.0, 2.0, 10.0)
    if init:
        raise ValueError(
            f"init has entries {sorted(init)} that are not in the space-robot "
            f"design space for {num_joints} joints"
        )
    return DesignSpace(links + base + (mass,))


def space_robot_design_space_at(design) -> DesignSpace:
    """Eq. 5.21's space for ``design.nm`` joints, started at ``design`` (a
    :class:`~warp_spacebot.design.RobotDesign`, e.g. a mission's Ta-DAH robot)."""
    names = ["dx", "dy", "dz", "m_sc"] + [f"l{i + 1}" for i in range(design.nm)]
    row = dict(zip(names, [*design.base_dims, design.base_mass, *design.link_lengths]))
    space = space_robot_design_space(design.nm)
    return space_robot_design_space(design.nm, {n: row[n] for n in space.names})


def _space_robot_for_task(spec) -> DesignSpace:
    """Eq. 5.21's space for a space-robot task: its joint count, started at its env config's
    robot (the mission's Ta-DAH design unless the config says otherwise)."""
    return space_robot_design_space_at(spec.make_env_cfg().resolved_design())


#: Design space factory per env class name.
DESIGN_SPACES = {
    "CartPole": _cartpole,
    "Pendulum": _pendulum,
    "MountainCar": _mountain_car,
    "MountainCarContinuous": _mountain_car,
}


#: Design space factories that need the task (its config: joint count, initial robot), by
#: env class name; they take the registry's ``TaskSpec``.
TASK_DESIGN_SPACES = {
    "SpaceRobotEnv": _space_robot_for_task,
}


def design_space_for(task: str) -> DesignSpace:
    """The default design space of a registered task (by its env class)."""
    from warp_spacebot.envs.registry import get_task

    spec = get_task(task)
    cls = spec.env_class
    for klass in cls.__mro__:
        if klass.__name__ in TASK_DESIGN_SPACES:
            return TASK_DESIGN_SPACES[klass.__name__](spec)
        if klass.__name__ in DESIGN_SPACES:
            return DESIGN_SPACES[klass.__name__]()
    raise ValueError(
        f"task {task!r} ({cls.__name__}) has no ORCHID design space; known env "
        f"classes: {sorted({**DESIGN_SPACES, **TASK_DESIGN_SPACES})}"
    )


def apply_design(cfg, design):
    """An ORCHID config (:class:`~warp_spacebot.training.orchid.OrchidConfig` or the
    mission's) that starts from ``design``: its envs fly it and the design distribution's
    initial mean is it (eq. 5.21 space at ``design``, a
    :class:`~warp_spacebot.design.RobotDesign`, e.g. Ta-DAH's design file read by
    :func:`warp_spacebot.tadah.design_file.design_option`); unchanged when ``design`` is None."""
    if design is None:
        return cfg
    over = {
        "design_space": space_robot_design_space_at(design),
        "env_overrides": {**dict(cfg.env_overrides), "design": design},
    }
    if any(f.name == "nm" for f in dataclasses.fields(cfg)):
        over["nm"] = design.nm
    return dataclasses.replace(cfg, **over)
