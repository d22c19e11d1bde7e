"""Robot description: the free-flying base, the arm, the end effector and the payload.

Thesis references are to ch. 3 (table 3.4, fig. 3.4), fig. 4.2, table 4.7 and table A.1.
Everything here is plain data (no Warp): the derived body properties (masses, centres of
mass, inertias, joint frames) are computed from these numbers by the Warp kernel in
:mod:`warp_spacebot.kernels.design`, on the tape, so gradients reach the raw design numbers.

Geometry convention (fig. 4.2, docs/CONVENTIONS.md):

* The base is a uniform box (dx, dy, dz) [m] of mass ``base_mass`` [kg]; its frame sits at its
  centre of mass with the axes along the box edges. The arm mounts at the centre of the +X face.
* Joint 1 and joint 2 sit at the same point (a two-axis shoulder, ``l_1 = 0``). Joint 1 and
  joint Nm rotate about their link's x axis (the direction the link points); every other joint
  about its link's z axis. Extra joints are added before joint Nm-1.
* Link i runs from joint i to joint i+1 along its local x axis with length ``l_i``; the last
  link (length ``l_Nm``, 0 for the thesis arms) carries the end-effector iSSI and any payload.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from warp_spacebot.validation import BOUNDS, bound_text, in_bounds, is_finite_number

__all__ = [
    "FORM_FACTORS",
    "FormFactor",
    "LinkMassModel",
    "EndEffector",
    "Payload",
    "ActuatorLimits",
    "BaseActuators",
    "BASE_ACTUATORS",
    "base_form_factor",
    "RobotDesign",
    "TADAH_INNER_BP_ARM",
]


@dataclass(frozen=True)
class FormFactor:
    """One CubeSat base size of thesis table 3.4.

    Attributes:
        name: Form factor name, e.g. ``"12U"``.
        dims: Box dimensions (dx, dy, dz) [m].
        mass_range: Open-closed mass interval (low, high] [kg].
    """

    name: str
    dims: tuple[float, float, float]
    mass_range: tuple[float, float]

    @property
    def default_mass(self) -> float:
        """Mid-range base mass [kg], the value :meth:`RobotDesign.from_form_factor` uses."""
        return 0.5 * (self.mass_range[0] + self.mass_range[1])


#: Thesis table 3.4: CubeSat form factors with their dims [m] and mass range (low, high] [kg].
FORM_FACTORS: dict[str, FormFactor] = {
    ff.name: ff
    for ff in (
        FormFactor("3U", (0.1, 0.1, 0.3), (4.0, 8.0)),
        FormFactor("6U", (0.2, 0.1, 0.3), (8.0, 16.0)),
        FormFactor("12U", (0.2, 0.2, 0.3), (16.0, 24.0)),
        FormFactor("18U", (0.3, 0.2, 0.3), (24.0, 30.0)),
        FormFactor("24U", (0.4, 0.2, 0.3), (30.0, 35.0)),
        FormFactor("27U", (0.3, 0.3, 0.3), (35.0, 40.0)),
    )
}

#: Ta-DAH Design's final 5-joint inner-BP arm (thesis table 4.7): l1..l5 [m].
TADAH_INNER_BP_ARM: tuple[float, ...] = (0.0, 0.298, 0.252, 0.052, 0.0)


@dataclass(frozen=True)
class LinkMassModel:
    """Mass model of one arm link (ours: the thesis gives none).

    A link is an aluminium tube of its length plus one joint actuator at its proximal joint.
    The tube is a thick-walled cylinder along the link's x axis; the actuator is a solid
    cylinder, also along x, centred on the joint. With the defaults a link weighs
    0.3 kg + 1.2 kg/m, so the table 4.7 arm weighs about 3.1 kg with its iSSI (DR_02: < 10 kg).

    Attributes:
        tube_density: Tube material density [kg/m^3] (aluminium).
        tube_outer_radius: Tube outer radius [m].
        tube_wall: Tube wall thickness [m].
        actuator_mass: Mass of one joint actuator [kg].
        actuator_radius: Actuator cylinder radius [m].
        actuator_length: Actuator cylinder length [m].
    """

    tube_density: float = 2700.0
    tube_outer_radius: float = 0.025
    tube_wall: float = 0.003
    actuator_mass: float = 0.3
    actuator_radius: float = 0.03
    actuator_length: float = 0.06

    @property
    def tube_linear_density(self) -> float:
        """Tube mass per unit length [kg/m]."""
        ri = self.tube_outer_radius - self.tube_wall
        return self.tube_density * math.pi * (self.tube_outer_radius**2 - ri**2)


@dataclass(frozen=True)
class EndEffector:
    """The end-effector iSSI interface (thesis table A.1), a solid cylinder along the last
    link's x axis whose far face is the end-effector frame.

    Attributes:
        mass: Interface mass [kg].
        diameter: Interface diameter [m].
        height: Interface height along its axis [m].
    """

    mass: float = 0.9
    diameter: float = 0.199
    height: float = 0.048


@dataclass(frozen=True)
class Payload:
    """A grasped payload: a uniform rigid box fixed to the end effector.

    Its near face touches the end-effector frame; its centre lies ``size[0] / 2`` further
    along the last link's x axis. Examples: a back-plane module (13.2 kg), primary-mirror
    sub-assemblies (57.69 kg and 76.65 kg, table A.3).

    Attributes:
        mass: Payload mass [kg] (0 means no payload).
        size: Box dimensions along the end-effector x, y, z axes [m].
    """

    mass: float = 0.0
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class BaseActuators:
    """The base's actuators for one form factor: linear thrusters and reaction wheels.

    Attributes:
        form_factor: Table 3.4 name.
        thruster_force: Largest thruster force along each base axis [N] (ours, see
            :data:`BASE_ACTUATORS`).
        wheel: Reaction wheel (table 4.4 name, or ours where no listed wheel fits).
        wheel_torque: Its largest torque about each base axis [N m].
        thruster_couple: Largest torque of the thruster cluster about each base axis [N m]:
            opposed thrusters at the base's edges, ``thruster_force`` times half the base's
            smallest dimension (ours).
    """

    form_factor: str
    thruster_force: float
    wheel: str
    wheel_torque: float
    thruster_couple: float

    @property
    def base_torque(self) -> float:
        """Wheels and thruster couples together, per base axis [N m]."""
        return self.wheel_torque + self.thruster_couple


#: Thruster force per base axis [N] of every form factor (ours; the thesis names cold-gas
#: units, table 4.6, without a thrust). 5 N moves the 35.6 kg Ta-DAH robot 5 m from rest to
#: rest in about 12 s (bang-bang), which is what real free-flyers do (metres in tens of
#: seconds), and stays below the 10 N class of a CubeSat cold-gas cluster firing in pairs.
THRUSTER_FORCE_OURS = 5.0
#: Reaction-wheel torque [N m] for the 3U and 6U bases, which no wheel of table 4.4 fits
#: (all need >= 12U): a 0.5U CubeSat wheel of the 1-2 mN m class (ours).
SMALL_WHEEL_TORQUE_OURS = 1.5e-3

#: Table 4.4 wheel per form factor: the strongest whose "required form factor" the base
#: meets (UniSat-7 / SatBus 4RW0 need 12U, RSI 12-75 / HoneyBee 24U, Bradford 27U).
_WHEELS = {
    "3U": ("CubeSat 0.5U wheel (ours)", SMALL_WHEEL_TORQUE_OURS),
    "6U": ("CubeSat 0.5U wheel (ours)", SMALL_WHEEL_TORQUE_OURS),
    "12U": ("SatBus 4RW0", 5.9e-3),
    "18U": ("SatBus 4RW0", 5.9e-3),
    "24U": ("HoneyBee Robotics", 112e-3),
    "27U": ("Bradford RW", 265e-3),
}

#: Form factor -> base actuators (tests check the wheels against
#: :mod:`warp_spacebot.tadah.components`). Why thruster couples: the thrust acts at the
#: base's centre of mass, the robot's centre of mass sits up to 0.6 m ahead of it once a
#: payload is held, so sideways thrust turns the robot with ``r x F`` (0.25-3 N m at 5 N),
#: which the wheels alone (at most 0.265 N m) cannot hold; a cold-gas cluster's couples can.
BASE_ACTUATORS: dict[str, BaseActuators] = {
    ff.name: BaseActuators(
        ff.name, THRUSTER_FORCE_OURS, *_WHEELS[ff.name], THRUSTER_FORCE_OURS * 0.5 * min(ff.dims)
    )
    for ff in FORM_FACTORS.values()
}


def base_form_factor(dims: Sequence[float]) -> str:
    """The table 3.4 form factor of a base: the exact dims if they match one, else the
    largest form factor whose volume (1 U = 1 l) the box reaches."""
    d = tuple(float(x) for x in dims)
    for ff in FORM_FACTORS.values():
        if np.allclose(ff.dims, d, rtol=1e-9, atol=1e-12):
            return ff.name
    units = d[0] * d[1] * d[2] / 1e-3
    fit = [ff for ff in FORM_FACTORS.values() if int(ff.name[:-1]) <= units + 1e-9]
    return fit[-1].name if fit else "3U"


def _per_joint(name: str, value, nm: int, kind: str | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size == 1:
        arr = np.full(nm, float(arr[0]))
    if arr.size != nm:
        raise ValueError(
            f"{name}={value!r} is not allowed: give one number or one per joint ({nm} values)"
        )
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise ValueError(f"{name}={value!r} is not allowed: every entry must be finite and > 0")
    if kind is not None and not all(in_bounds(float(x), kind) for x in arr):
        raise ValueError(f"{name}={value!r} is not allowed: every entry must be {bound_text(kind)}")
    return arr


@dataclass(frozen=True)
class ActuatorLimits:
    """The robot's actuators: what a normalised command of 1 means, and the joint servo.

    Commands ``a`` in [-1, 1] (:mod:`warp_spacebot.kernels.space_robot`): thrusters
    ``base_force * a[0:3]`` along the base axes, wheels ``base_torque * a[3:6]``, and per
    joint a torque ``joint_torque[j] * a`` (action mode ``"torque"``), or a position /
    velocity target tracked by the joint servo, whose torque never exceeds
    ``joint_torque[j]``.

    With ``servo`` on, the joint motor enforces the joint's rate and position limits the way
    a real servo does: the torque is clipped so that the rate stays within
    ``joint_rate`` and within the braking envelope ``sqrt(2 a_brake (limit - |theta|))`` of
    the position limit, ``a_brake = brake_fraction * joint_torque / I`` (I the joint's
    effective inertia, other joints held and the base free). Without it (the thesis
    settings) commands act unclipped and exceeding a limit is an event of the env.

    Use :func:`warp_spacebot.envs.space_robot.task.default_actuator_limits` for the sized
    defaults of a design (thrusters and wheels of :data:`BASE_ACTUATORS`, joint torques from
    each joint's load); :meth:`thesis` for the thesis's single limits.

    Attributes:
        base_force: Largest thruster force along each base axis [N].
        base_torque: Largest torque about each base axis [N m]: reaction wheels (and, in
            the sized defaults, the thruster couples, :class:`BaseActuators`).
        joint_torque: Largest joint motor torque [N m], one number for every joint or a
            tuple with one per joint.
        joint_rate: Joint rate limit [rad/s], a number or one per joint.
        joint_limit: Joint position limit |theta| [rad], a number or one per joint;
            ``None``: the design's ``joint_limits``.
        servo: Enforce the rate and position limits by clipping the torque (above).
        servo_bandwidth: Natural frequency of the position / velocity servo [rad/s]; its
            gains are this times the joint's effective inertia (an inertia-scaled PD).
        servo_damping: Damping ratio of the position servo [-].
        rate_time_constant: Time constant [s] with which the torque clip pulls the rate back
            inside its envelope (>= the integration step).
        brake_fraction: Share of the joint torque [-] the envelope keeps for braking before
            the position limit.
    """

    base_force: float = THRUSTER_FORCE_OURS
    base_torque: float = 112e-3
    joint_torque: float | tuple[float, ...] = 30.0
    joint_rate: float | tuple[float, ...] = 0.5
    joint_limit: float | tuple[float, ...] | None = None
    servo: bool = True
    servo_bandwidth: float = 8.0
    servo_damping: float = 1.0
    rate_time_constant: float = 0.05
    brake_fraction: float = 0.5

    def __post_init__(self) -> None:
        for name in ("joint_torque", "joint_rate", "joint_limit"):
            v = getattr(self, name)
            if isinstance(v, (list, np.ndarray)):
                object.__setattr__(self, name, tuple(float(x) for x in v))
        for name, kind in (
            ("base_force", "force"),
            ("base_torque", "torque"),
            ("servo_bandwidth", "rate"),
            ("servo_damping", "ratio"),
            ("rate_time_constant", "time"),
            ("brake_fraction", None),
        ):
            _check_finite_positive(f"ActuatorLimits.{name}", getattr(self, name), kind=kind)
        if self.brake_fraction > 1.0:
            raise ValueError(
                f"ActuatorLimits.brake_fraction={self.brake_fraction!r} is not "
                "allowed: it must be in (0, 1]"
            )
        if not isinstance(self.servo, bool):
            raise ValueError(f"ActuatorLimits.servo={self.servo!r} is not allowed: True or False")
        kinds = {"joint_torque": "torque", "joint_rate": "rate", "joint_limit": "angle"}
        for name in ("joint_torque", "joint_rate") + (
            ("joint_limit",) if self.joint_limit is not None else ()
        ):
            v = getattr(self, name)
            _per_joint(f"ActuatorLimits.{name}", v, np.asarray(v).size, kinds[name])

    @classmethod
    def thesis(cls) -> ActuatorLimits:
        """The thesis-era settings: one 30 N m limit for every joint (PR_02: 50 N at a 0.6 m
        reach), 5 N thrusters, table 4.4's strongest wheel (265 mN m), a 2 rad/s joint rate
        (ours) and no servo: exceeding a limit is an event of the env."""
        return cls(
            base_force=5.0, base_torque=0.265, joint_torque=30.0, joint_rate=2.0, servo=False
        )

    def joint_arrays(self, nm: int, design_limit: float) -> dict[str, np.ndarray]:
        """``{"torque", "rate", "limit"}``, (Nm,) float64 each [N m, rad/s, rad].

        Raises:
            ValueError: A tuple whose length is not ``nm``.
        """
        limit = design_limit if self.joint_limit is None else self.joint_limit
        return {
            "torque": _per_joint("ActuatorLimits.joint_torque", self.joint_torque, nm),
            "rate": _per_joint("ActuatorLimits.joint_rate", self.joint_rate, nm),
            "limit": _per_joint("ActuatorLimits.joint_limit", limit, nm),
        }


def _check_finite_positive(
    name: str, value: float, *, allow_zero: bool = False, kind: str | None = None
) -> None:
    """``ValueError`` naming ``name`` unless ``value`` is a finite number (not a bool nor a
    string), > 0 (>= 0 with ``allow_zero``) and, with ``kind``, within its physical bound
    (:data:`warp_spacebot.validation.BOUNDS`)."""
    if not is_finite_number(value):
        number = _is_number(value)
        what = "a finite number" if number else f"a number, not a {type(value).__name__}"
        raise ValueError(
            f"{name}={value!r} is not allowed: it must be {what}"
            + (f" ({bound_text(kind, low_open=not allow_zero)})" if kind else "")
        )
    if allow_zero:
        if value < 0.0:
            raise ValueError(f"{name}={value!r} is not allowed: it must be >= 0")
    elif value <= 0.0:
        raise ValueError(f"{name}={value!r} is not allowed: it must be > 0")
    if kind is not None and not in_bounds(value, kind, low_open=not allow_zero):
        allowed = bound_text(kind, low_open=not allow_zero)
        raise ValueError(
            f"{name}={value!r} is not allowed: it must be {allowed} (the physical bound of "
            "validation.BOUNDS)"
        )


def _is_number(x) -> bool:
    """A real number (NumPy scalars and 0-d arrays too), not a bool nor a string."""
    if isinstance(x, np.ndarray) and x.ndim == 0:
        x = x.item()
    return isinstance(x, (int, float, np.number)) and not isinstance(x, (bool, np.bool_))


@dataclass(frozen=True)
class RobotDesign:
    """One space robot: a box base, an Nm-joint arm, an iSSI end effector and a payload.

    Attributes:
        base_dims: Base box dimensions (dx, dy, dz) [m], all > 0.
        base_mass: Base mass m_sc [kg], > 0. Any positive value is accepted here (ORCHID grows
            bases past table 3.4); :meth:`from_form_factor` checks the table range.
        link_lengths: Lengths l_1..l_Nm [m], each >= 0, with l_1 = 0 (fig. 4.2). Nm >= 2.
        link_model: Link mass model.
        end_effector: End-effector iSSI.
        payload: Grasped payload (mass 0: none).
        joint_limits: Symmetric joint position limit [rad] (documented default 170 deg); the
            dynamics do not enforce it, the environments do.
        form_factor: Name of the table 3.4 form factor this base came from, or None.
        mount_offset: Position of joint 1 relative to the centre of the +X face, in the base
            frame [m]; default (0, 0, 0), the docs/CONVENTIONS.md mount. A study option (Ta-DAH's
            fig. 4.6 mount comparison): e.g. ``(-dx / 2, 0, 0)`` mounts the arm at the base
            centre of mass.
    """

    base_dims: tuple[float, float, float]
    base_mass: float
    link_lengths: tuple[float, ...] = TADAH_INNER_BP_ARM
    link_model: LinkMassModel = field(default_factory=LinkMassModel)
    end_effector: EndEffector = field(default_factory=EndEffector)
    payload: Payload = field(default_factory=Payload)
    joint_limits: float = math.radians(170.0)
    form_factor: str | None = None
    mount_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        # Normalise sequences to tuples of floats so designs hash and compare by value.
        # Strings and bools are refused, not converted: float("30") and float(True) would
        # hide a wrong config (a quoted JSON number, a flag in the wrong field).
        for name in ("base_dims", "link_lengths", "mount_offset"):
            value = getattr(self, name)
            try:
                if isinstance(value, str) or not all(_is_number(x) for x in value):
                    raise TypeError
                numbers = tuple(float(x) for x in value)
            except (TypeError, ValueError):
                raise ValueError(
                    f"{name}={value!r} is not allowed: give a sequence of numbers [m]"
                ) from None
            object.__setattr__(self, name, numbers)
        for name in ("base_mass", "joint_limits"):
            _check_finite_positive(name, getattr(self, name))  # a number before any arithmetic
        if not isinstance(self.payload, Payload):
            raise ValueError(f"payload={self.payload!r} is not allowed: give a Payload")
        size = self.payload.size
        if not _is_number(self.payload.mass):
            raise ValueError(
                f"payload.mass={self.payload.mass!r} is not allowed: give a number [kg]"
            )
        if isinstance(size, str) or not all(_is_number(x) for x in size):
            raise ValueError(f"payload.size={size!r} is not allowed: give 3 numbers [m]")
        object.__setattr__(
            self, "payload", Payload(float(self.payload.mass), tuple(float(x) for x in size))
        )
        self.validate()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_form_factor(
        cls,
        form_factor: str,
        base_mass: float | None = None,
        link_lengths: Sequence[float] | None = None,
        **kwargs,
    ) -> RobotDesign:
        """A robot on a table 3.4 base.

        Args:
            form_factor: One of ``"3U", "6U", "12U", "18U", "24U", "27U"``.
            base_mass: Base mass [kg]; must lie in the form factor's (low, high] range.
                Default: the middle of the range.
            link_lengths: Arm link lengths [m]; default: the Ta-DAH 5-joint inner-BP arm of
                table 4.7 (0, 0.298, 0.252, 0.052, 0).
            **kwargs: Any other :class:`RobotDesign` field.

        Raises:
            ValueError: Unknown form factor, or a mass outside its range.
        """
        if form_factor not in FORM_FACTORS:
            raise ValueError(
                f"form_factor={form_factor!r} is not allowed: choose one of {list(FORM_FACTORS)}"
            )
        ff = FORM_FACTORS[form_factor]
        mass = ff.default_mass if base_mass is None else float(base_mass)
        lo, hi = ff.mass_range
        if not (math.isfinite(mass) and lo < mass <= hi):
            raise ValueError(
                f"base_mass={mass!r} is not allowed for form factor {form_factor}: "
                f"table 3.4 gives {lo} < base_mass <= {hi} kg"
            )
        return cls(
            base_dims=ff.dims,
            base_mass=mass,
            link_lengths=TADAH_INNER_BP_ARM if link_lengths is None else tuple(link_lengths),
            form_factor=form_factor,
            **kwargs,
        )

    def replace(self, **changes) -> RobotDesign:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def with_payload(self, mass: float, size: Sequence[float]) -> RobotDesign:
        """A copy holding a box payload of ``mass`` [kg] and ``size`` (3,) [m]."""
        return self.replace(payload=Payload(float(mass), tuple(float(s) for s in size)))

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        """Raise ``ValueError`` naming the field, the value and the allowed range."""
        if len(self.base_dims) != 3:
            raise ValueError(f"base_dims={self.base_dims!r} is not allowed: give (dx, dy, dz) in m")
        for name, v in zip(("dx", "dy", "dz"), self.base_dims):
            _check_finite_positive(f"base_dims.{name}", v, kind="length")
        _check_finite_positive("base_mass", self.base_mass, kind="mass")
        nm = len(self.link_lengths)
        if nm < 2:
            raise ValueError(
                f"link_lengths={self.link_lengths!r} is not allowed: the arm needs Nm >= 2 joints"
                " (one length per joint)"
            )
        for i, v in enumerate(self.link_lengths):
            _check_finite_positive(
                f"link_lengths[{i}] (l_{i + 1})", v, allow_zero=True, kind="length"
            )
        if self.link_lengths[0] != 0.0:
            raise ValueError(
                f"link_lengths[0] (l_1)={self.link_lengths[0]!r} is not allowed: joints 1 and 2"
                " share the shoulder point (fig. 4.2), so l_1 must be 0"
            )
        lm = self.link_model
        # The actuator keeps every link body massive, also the zero-length shoulder link.
        for name, kind in (
            ("tube_density", "density"),
            ("tube_outer_radius", "length"),
            ("tube_wall", "length"),
            ("actuator_mass", "mass"),
            ("actuator_radius", "length"),
            ("actuator_length", "length"),
        ):
            _check_finite_positive(f"link_model.{name}", getattr(lm, name), kind=kind)
        if lm.tube_wall > lm.tube_outer_radius:
            raise ValueError(
                f"link_model.tube_wall={lm.tube_wall!r} is not allowed: it must be <= "
                f"tube_outer_radius={lm.tube_outer_radius!r}"
            )
        ee = self.end_effector
        kinds = {"mass": "mass", "diameter": "length", "height": "length"}
        for name in ("mass", "diameter", "height"):
            _check_finite_positive(f"end_effector.{name}", getattr(ee, name), kind=kinds[name])
        _check_finite_positive("payload.mass", self.payload.mass, allow_zero=True, kind="mass")
        if len(self.payload.size) != 3:
            raise ValueError(
                f"payload.size={self.payload.size!r} is not allowed: give 3 values in m"
            )
        for name, v in zip("xyz", self.payload.size):
            if self.payload.mass > 0.0:
                _check_finite_positive(f"payload.size.{name}", v, kind="length")
            else:
                _check_finite_positive(f"payload.size.{name}", v, allow_zero=True, kind="length")
        reach = BOUNDS["length"].high
        if len(self.mount_offset) != 3 or not all(
            math.isfinite(v) and abs(v) <= reach for v in self.mount_offset
        ):
            raise ValueError(
                f"mount_offset={self.mount_offset!r} is not allowed: give 3 finite "
                f"numbers (x, y, z) in [-{reach:g}, {reach:g}] m, relative to the centre of "
                "the +X face"
            )
        _check_finite_positive("joint_limits", self.joint_limits, kind="angle")

    # ------------------------------------------------------------------ sizes
    @property
    def nm(self) -> int:
        """Number of arm joints Nm."""
        return len(self.link_lengths)

    @property
    def nq(self) -> int:
        """Position coordinates: base position (3) + quaternion xyzw (4) + joints (Nm)."""
        return 7 + self.nm

    @property
    def nv(self) -> int:
        """Velocity coordinates: base linear (3, world) + angular (3, body) + joints (Nm)."""
        return 6 + self.nm

    @property
    def num_bodies(self) -> int:
        """Rigid bodies: the base and one per link (the iSSI and payload ride on the last)."""
        return 1 + self.nm

    @property
    def reach(self) -> float:
        """Arm reach: sum of link lengths [m] (Ta-DAH objective F1, eq. 4.4)."""
        return float(sum(self.link_lengths))

    @property
    def arm_mass(self) -> float:
        """Arm mass without payload: links, actuators and the iSSI [kg] (DR_02: < 10 kg)."""
        lm = self.link_model
        return float(
            self.nm * lm.actuator_mass
            + lm.tube_linear_density * self.reach
            + self.end_effector.mass
        )

    @property
    def total_mass(self) -> float:
        """Whole-system mass including the payload [kg]."""
        return self.base_mass + self.arm_mass + self.payload.mass

    def model_key(self) -> tuple:
        """Fields that must agree between designs simulated in one batch (the compiled model).

        Designs in one batch may differ in their raw design numbers (link lengths, base dims,
        base mass, payload), not in their joint count.
        """
        return (self.nm,)

    def raw_arrays(self) -> dict[str, np.ndarray]:
        """The raw design numbers as float64 numpy arrays, the inputs of the design kernel.

        Returns:
            ``base_dims`` (3,) [m], ``base_mass`` () [kg], ``link_lengths`` (Nm,) [m],
            ``payload_mass`` () [kg], ``payload_size`` (3,) [m], and ``model`` (12,): the
            link, end-effector and mount constants packed as in :func:`model_constants`.
        """
        return {
            "base_dims": np.asarray(self.base_dims, dtype=np.float64),
            "base_mass": np.asarray(self.base_mass, dtype=np.float64),
            "link_lengths": np.asarray(self.link_lengths, dtype=np.float64),
            "payload_mass": np.asarray(self.payload.mass, dtype=np.float64),
            "payload_size": np.asarray(self.payload.size, dtype=np.float64),
            "model": model_constants(self),
        }


#: Order of the constants in :func:`model_constants`.
MODEL_CONSTANT_NAMES = (
    "tube_linear_density",
    "tube_outer_radius",
    "tube_inner_radius",
    "actuator_mass",
    "actuator_radius",
    "actuator_length",
    "ee_mass",
    "ee_radius",
    "ee_height",
    "mount_x",
    "mount_y",
    "mount_z",
)


def model_constants(design: RobotDesign) -> np.ndarray:
    """Return the link, end-effector and mount constants as float64 (MODEL_CONSTANT_NAMES)."""
    lm, ee = design.link_model, design.end_effector
    return np.array(
        [
            lm.tube_linear_density,
            lm.tube_outer_radius,
            lm.tube_outer_radius - lm.tube_wall,
            lm.actuator_mass,
            lm.actuator_radius,
            lm.actuator_length,
            ee.mass,
            0.5 * ee.diameter,
            ee.height,
            *design.mount_offset,
        ],
        dtype=np.float64,
    )
