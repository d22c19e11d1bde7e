"""The space robot's config: :class:`SpaceRobotConfig` (one sub-mission of one mission), the
one builder :func:`sub_mission_config` that every registry task, arm task and mission flight
goes through, and the naming helpers :func:`task_name` / :func:`default_design`.

Where a default comes from (field, then the defaults table, then a preset):
:mod:`warp_spacebot.envs.space_robot.defaults`. The settings themselves are described in the
family's docstring (:mod:`warp_spacebot.envs.space_robot`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from warp_spacebot.design import ActuatorLimits, RobotDesign
from warp_spacebot.envs.config import EnvConfig
from warp_spacebot.envs.space_robot.defaults import (
    ARM_TASK_DEFAULTS,
    PRESETS,
    START_DEFAULTS,
    SUB_MISSION_DEFAULTS,
    THESIS_SETTINGS,
    StartSpec,
)
from warp_spacebot.envs.space_robot.rewards import ProgressRewardScales, RewardScales
from warp_spacebot.envs.space_robot.task import (
    ARM_TASKS,
    SUB_MISSION_KEYS,
    default_actuator_limits,
)
from warp_spacebot.kernels import space_robot as K
from warp_spacebot.missions.designs import TADAH_FINAL
from warp_spacebot.missions.missions import ISSI_ANGLE_TOLERANCE_DEG, ISSI_AXIAL_TOLERANCE
from warp_spacebot.missions.names import is_mission, mission_key, mission_name
from warp_spacebot.validation import BOUNDS, bound_text, check_field, in_bounds, is_finite_number

__all__ = [
    "OBSERVATIONS",
    "REWARDS",
    "STARTS",
    "MAX_SUBSTEPS",
    "SpaceRobotConfig",
    "sub_mission_config",
    "arm_task_config",
    "task_name",
    "default_design",
]

OBSERVATIONS = ("relative", "thesis")
REWARDS = ("progress", "thesis")
STARTS = ("shell", "mission", "arm")
#: Most RK4 steps per env step (``substeps``): the thesis uses 1, the defaults 10; every
#: one is a kernel launch per env step, so 1e4 is already a 100 s control period at 0.01 s.
MAX_SUBSTEPS = 10_000


def task_name(mission: str, sub_mission: str) -> str:
    """Registry name ``space-robot/<mission>/<sub-mission>``, e.g.
    ``space-robot/inner-bp/grasp``."""
    return f"space-robot/{mission_name(mission)}/{sub_mission}"


def default_design(mission: str = "inner_bp", nm: int = 5) -> RobotDesign:
    """Ta-DAH Design's robot for ``mission`` (table 4.7, fig. 4.8) with ``nm`` joints.

    For 6 and 7 joints zero-length links are inserted before joint Nm-1 (docs/CONVENTIONS.md: extra
    joints are added there), so the reach stays the thesis's.
    """
    ff, (l2, l3, l4) = TADAH_FINAL[mission]
    if not isinstance(nm, int) or nm < 5:
        raise ValueError(f"nm={nm!r} is not allowed: the default designs have 5, 6 or 7 joints")
    links = (0.0, l2, l3) + (0.0,) * (nm - 5) + (l4, 0.0)
    return RobotDesign.from_form_factor(ff, link_lengths=links)


_SUB_NAMES = {
    "relocate_to_payload": "relocate",
    "grasp_payload": "grasp",
    "relocate_payload": "relocate-payload",
    "connect_payload": "fine-manipulation",
}


@dataclass(frozen=True, kw_only=True)
class SpaceRobotConfig(EnvConfig):
    """One sub-mission of one mission; defaults feasible and learnable (module docstring),
    :meth:`thesis` for the thesis's settings."""

    max_episode_steps: int | None = None
    """Time limit [steps]; ``None``: ``EPISODE_MARGIN`` (3) times the feasibility bound,
    at least 10 s (:func:`~warp_spacebot.envs.space_robot.task.episode_steps`)."""

    mission: str = "inner_bp"
    """``"inner_bp"``, ``"outer_bp"`` or ``"pm"`` (hyphens allowed)."""

    sub_mission: str = "relocate"
    """One of :data:`SUB_MISSION_KEYS` (or the mission data's name, e.g. ``"grasp_payload"``)."""

    nm: int | None = None
    """Arm joints Nm (5, 6 or 7 for the default designs); ``None``: ``design.nm``, or 5."""

    design: RobotDesign | None = None
    """Robot every env starts with; default :func:`default_design` (Ta-DAH, table 4.7)."""

    dt: float = 0.01
    """RK4 integration step [s]."""

    substeps: int = 10
    """RK4 steps per env step: the control period is ``substeps * dt`` (0.1 s; thesis 1)."""

    action_mode: str = "joint_position"
    """Joint commands: ``"joint_position"``, ``"joint_velocity"`` or ``"torque"``
    (:data:`~warp_spacebot.kernels.space_robot.ACTION_MODES`); base commands are forces and
    torques in every mode."""

    joint_target_range: float = math.pi / 2
    """Joint position target at ``|a| = 1`` [rad] (``"joint_position"``; 0 is the zero pose)."""

    actuator_limits: ActuatorLimits | None = None
    """Actuators; ``None``: :func:`~warp_spacebot.envs.space_robot.task.default_actuator_limits`
    of the mission's Ta-DAH robot with this joint count, whatever ``design`` is (the hardware
    does not change with the design rows ORCHID and HARL draw; size it for another robot with
    ``default_actuator_limits(design, mission)``)."""

    limit_margin: float = 0.02
    """A joint counts as past its hard stop beyond ``(1 + limit_margin)`` times its position
    or rate limit [-] (the servo keeps it inside; 0 in the thesis settings)."""

    link_radius: float = 0.025
    """Link capsule radius [m] (the link tube's outer radius)."""

    tolerance: float | None = None
    """Move-within / disconnect distance [m]; default the sub-mission's (0.05 m / 0.1 m)."""

    axial_tolerance: float = ISSI_AXIAL_TOLERANCE
    """iSSI connection: distance between the interface centres [m] (table A.1: 3 mm)."""

    angle_tolerance_deg: float = ISSI_ANGLE_TOLERANCE_DEG
    """iSSI connection (and relocation pose): angle between the axes [deg] (table A.1: 15)."""

    speed_tolerance: float = 0.05
    """iSSI connection (and relocation pose): largest speed of the moving element [m/s]
    (ours)."""

    relocate_pose: bool = True
    """Relocations also require facing the target and ``speed_tolerance`` (module docstring)."""

    terminate_on_collision: bool = True
    """End the episode on a collision."""

    terminate_on_actuator_limit: bool = False
    """End the episode when a joint passes its hard stop (the thesis settings do)."""

    rate_limit_event: bool = False
    """A joint faster than ``(1 + limit_margin)`` times its rate limit also counts as
    exceeding the actuator limits (the thesis settings; by default only the position hard
    stop does, the servo holds the rate)."""

    observation: str = "relative"
    """``"relative"`` or ``"thesis"`` (module docstring)."""

    reward: str = "progress"
    """``"progress"`` or ``"thesis"`` (module docstring)."""

    thesis_reward: RewardScales = field(default_factory=RewardScales)
    """Scales of ``reward="thesis"``."""

    progress_reward: ProgressRewardScales = field(default_factory=ProgressRewardScales)
    """Scales of ``reward="progress"``."""

    start: str = "shell"
    """``"shell"`` or ``"mission"`` (module docstring)."""

    start_radius: tuple[float, float] | None = None
    """Shell radius ``(r_min, r_max)`` [m]; ``None``: :data:`START_DEFAULTS`."""

    start_cone_deg: float | None = None
    """Half-angle of the shell's approach cone [deg]; ``None``: :data:`START_DEFAULTS`."""

    start_attitude_deg: float | None = None
    """Largest random start rotation [deg]; ``None``: :data:`START_DEFAULTS`."""

    curriculum: bool = False
    """Start on a shell scaled by 0.08 and grow it to ``start_radius`` in 5 steps, one each
    time the success rate over 128 episodes reaches 0.7 (logged as ``/curriculum/radius``,
    the largest start radius drawn now); for fine manipulation the start turn away from the
    goal attitude is scaled alike (:data:`START_DEFAULTS`)."""

    reset_noise_position: float = 0.01
    """``start="mission"`` / ``"arm"``: uniform noise on the base start position per axis
    [m]."""

    reset_noise_joint: float = 0.01
    """``start="mission"`` / ``"arm"``: uniform noise on the start joint angles [rad]."""

    base_position_bound: float | None = None
    """Largest distance of the base (its centre of mass) from where the episode started [m]
    (the thesis's base deviation, sec. 4.4.1); past it the episode ends as a failure and a
    success needs it held. ``None``: no bound (the registry's arm tasks: 0.02 m)."""

    base_attitude_bound_deg: float | None = None
    """Largest rotation of the base's attitude from its start attitude [deg], as
    ``base_position_bound`` (the registry's arm tasks: 2 deg)."""

    joint_deviation_bound_deg: float | None = None
    """Largest change of any joint angle from its start angle [deg]: a relocation that keeps
    the arm in its initial pose (table 3.2), as ``base_position_bound``. ``None``: no bound."""

    observe_target: bool = False
    """Add the ``"target"`` observation group (module docstring)."""

    check_feasibility: bool = True
    """Raise ``ValueError`` when the episode is shorter than the feasibility bound (turn off
    for experiments that want an infeasible task)."""

    @classmethod
    def thesis(cls, **overrides: Any) -> SpaceRobotConfig:
        """The thesis's settings (sec. 3.2.4, :data:`THESIS_SETTINGS`); ``overrides`` replace
        fields."""
        return cls(**{**THESIS_SETTINGS, **overrides})

    def __post_init__(self) -> None:
        super().__post_init__()
        from warp_spacebot.missions import MISSION_NAMES

        check_field(self, "mission", is_mission(self.mission), f"one of {MISSION_NAMES}")
        mission = mission_key(self.mission)
        sub = _SUB_NAMES.get(self.sub_mission, self.sub_mission)
        check_field(
            self,
            "sub_mission",
            sub in SUB_MISSION_KEYS,
            f"one of {tuple(SUB_MISSION_KEYS)} (or {tuple(_SUB_NAMES)})",
        )
        object.__setattr__(self, "mission", mission)
        object.__setattr__(self, "sub_mission", sub)
        check_field(
            self,
            "design",
            self.design is None or isinstance(self.design, RobotDesign),
            "None or a RobotDesign",
        )
        # nm stays as given (None: follow the design), so that replace(design=...) works
        if self.design is None:
            check_field(
                self,
                "nm",
                self.nm is None or (isinstance(self.nm, int) and 5 <= self.nm <= 7),
                "None, 5, 6 or 7 (the default designs)",
            )
        else:
            check_field(
                self,
                "nm",
                self.nm is None or self.nm == self.design.nm,
                f"None or the joint count of design ({self.design.nm})",
            )
        # physical bounds (validation.BOUNDS): a finite 1e30 would reach float32 as inf
        for name, kind in (
            ("dt", "time"),
            ("link_radius", "length"),
            ("axial_tolerance", "length"),
            ("angle_tolerance_deg", None),
            ("speed_tolerance", "speed"),
            ("joint_target_range", "angle"),
        ):
            v = getattr(self, name)
            check_field(self, name, is_finite_number(v) and v > 0, "a finite number > 0")
            if kind is not None:
                check_field(self, name, in_bounds(v, kind), bound_text(kind))
        check_field(self, "angle_tolerance_deg", self.angle_tolerance_deg < 180, "< 180")
        check_field(
            self,
            "substeps",
            isinstance(self.substeps, int)
            and not isinstance(self.substeps, bool)
            and self.substeps >= 1,
            "an int >= 1",
        )
        for name, kind in (
            ("reset_noise_position", "length"),
            ("reset_noise_joint", "angle"),
            ("limit_margin", "ratio"),
        ):
            v = getattr(self, name)
            check_field(self, name, is_finite_number(v) and v >= 0, "a finite number >= 0")
            check_field(
                self, name, in_bounds(v, kind, low_open=False), bound_text(kind, low_open=False)
            )
        check_field(
            self,
            "tolerance",
            self.tolerance is None or in_bounds(self.tolerance, "length"),
            f"None or {bound_text('length')}",
        )
        check_field(
            self,
            "substeps",
            not is_finite_number(self.substeps) or self.substeps <= MAX_SUBSTEPS,
            f"an int in [1, {MAX_SUBSTEPS}] (RK4 steps per env step)",
        )
        check_field(
            self,
            "action_mode",
            self.action_mode in K.ACTION_MODES,
            f"one of {tuple(K.ACTION_MODES)}",
        )
        check_field(self, "observation", self.observation in OBSERVATIONS, f"one of {OBSERVATIONS}")
        check_field(self, "reward", self.reward in REWARDS, f"one of {REWARDS}")
        check_field(self, "start", self.start in STARTS, f"one of {STARTS}")
        check_field(
            self,
            "start",
            self.start != "arm" or sub in ARM_TASKS,
            f"'shell' or 'mission' for {sub!r} (start='arm' is for {tuple(ARM_TASKS)})",
        )
        for name, hi in (
            ("base_position_bound", BOUNDS["length"].high),
            ("base_attitude_bound_deg", 180.0),
            ("joint_deviation_bound_deg", 360.0),
        ):
            v = getattr(self, name)
            check_field(
                self,
                name,
                v is None or (is_finite_number(v) and 0 < v <= hi),
                f"None or a number in (0, {hi:g}]",
            )
        r = self.start_radius
        if r is not None:
            if isinstance(r, (int, float)) and not isinstance(r, bool):
                r = (float(r), float(r))
                object.__setattr__(self, "start_radius", r)
            check_field(
                self,
                "start_radius",
                isinstance(r, tuple)
                and len(r) == 2
                and all(in_bounds(x, "length") for x in r)
                and r[0] <= r[1],
                "None, a radius > 0 or (r_min, r_max) with 0 < r_min <= r_max <= "
                f"{BOUNDS['length'].high:g} [m]",
            )
        for name, hi in (("start_cone_deg", 90.0), ("start_attitude_deg", 180.0)):
            v = getattr(self, name)
            check_field(
                self,
                name,
                v is None or (is_finite_number(v) and 0 <= v <= hi),
                f"None or a number in [0, {hi:g}] [deg]",
            )
        for name in (
            "terminate_on_collision",
            "terminate_on_actuator_limit",
            "rate_limit_event",
            "observe_target",
            "relocate_pose",
            "curriculum",
            "check_feasibility",
        ):
            check_field(self, name, isinstance(getattr(self, name), bool), "True or False")
        check_field(
            self,
            "curriculum",
            not self.curriculum or self.start == "shell",
            "False unless start='shell' (the curriculum grows the shell radius)",
        )
        check_field(
            self,
            "actuator_limits",
            self.actuator_limits is None or isinstance(self.actuator_limits, ActuatorLimits),
            "None or an ActuatorLimits",
        )
        for name, cls in (
            ("thesis_reward", RewardScales),
            ("progress_reward", ProgressRewardScales),
        ):
            scales = getattr(self, name)
            check_field(self, name, isinstance(scales, cls), f"a {cls.__name__}")
            for f in dataclasses.fields(cls):
                v = getattr(scales, f.name)
                check_field(
                    self,
                    name,
                    is_finite_number(v) and v >= 0,
                    f"finite scales >= 0 (got {f.name}={v!r})",
                )
        check_field(
            self,
            "progress_reward",
            self.progress_reward.log_scale > 0 and self.progress_reward.slow_scale > 0,
            "log_scale > 0 and slow_scale > 0",
        )

    @property
    def control_period(self) -> float:
        """Seconds per env step: ``substeps * dt``."""
        return self.substeps * self.dt

    def resolved_design(self) -> RobotDesign:
        """``design`` or the mission's default design with ``nm`` joints (default 5)."""
        if self.design is not None:
            return self.design
        return default_design(self.mission, 5 if self.nm is None else self.nm)

    def resolved_actuators(self) -> ActuatorLimits:
        """``actuator_limits`` or the sized defaults of the mission's Ta-DAH robot."""
        if self.actuator_limits is not None:
            return self.actuator_limits
        return default_actuator_limits(
            default_design(self.mission, self.resolved_design().nm), self.mission
        )

    def start_spec(self) -> StartSpec:
        """The shell start of this sub-mission: :data:`START_DEFAULTS` with this config's
        ``start_radius`` / ``start_cone_deg`` / ``start_attitude_deg`` where given."""
        d = START_DEFAULTS[self.sub_mission]
        return StartSpec(
            self.start_radius or d.radius,
            d.cone_deg if self.start_cone_deg is None else self.start_cone_deg,
            d.attitude_deg if self.start_attitude_deg is None else self.start_attitude_deg,
            d.curriculum_turn,
        )


def sub_mission_config(
    mission: str,
    sub_mission: str,
    *,
    preset: str | None = None,
    flight: bool = False,
    **overrides: Any,
) -> SpaceRobotConfig:
    """The one builder of a sub-mission's config: the field defaults, then the defaults
    table's registry fields of ``sub_mission``
    (:data:`~warp_spacebot.envs.space_robot.defaults.SUB_MISSION_DEFAULTS`), then with
    ``flight`` those of a whole-mission flight, then the named ``preset``
    (:data:`~warp_spacebot.envs.space_robot.defaults.PRESETS`, e.g. ``"thesis"``), then
    ``overrides`` (:class:`SpaceRobotConfig` fields). ``space-robot/<mission>/<sub-mission>``
    is ``sub_mission_config(mission, sub_mission)``.

    Raises:
        ValueError: An unknown ``preset`` (or a field the config refuses).
    """
    if preset is not None and preset not in PRESETS:
        raise ValueError(f"preset={preset!r} is not allowed: choose among {tuple(PRESETS)}")
    row = SUB_MISSION_DEFAULTS.get(sub_mission)
    table = {} if row is None else {**row.registry, **(row.flight if flight else {})}
    fields = {**table, **(PRESETS[preset] if preset is not None else {}), **overrides}
    return SpaceRobotConfig(mission=mission, sub_mission=sub_mission, **fields)


def arm_task_config(mission: str, sub_mission: str, **overrides: Any) -> SpaceRobotConfig:
    """The config of ``space-robot/<mission>/<sub-mission>-arm`` (a grasp or a fine
    manipulation done by the arm, table 3.2): ``start="arm"`` (table 3.3's arm pose, the base
    placed so that the arm reaches the target,
    :func:`~warp_spacebot.envs.space_robot.task.arm_task_poses`), the base free-floating and
    held within :data:`~warp_spacebot.envs.space_robot.defaults.ARM_TASK_DEFAULTS`' bounds
    (0.02 m, 2 deg), starts drawn within 0.03 rad per joint of the table's pose (the base
    exactly where the table's goal pose reaches the target), episodes of 80 s; ``overrides``
    replace fields."""
    row = SUB_MISSION_DEFAULTS.get(sub_mission)
    # a sub-mission without an arm variant is refused by the config (start="arm")
    spec = row.arm if row is not None and row.arm is not None else ARM_TASK_DEFAULTS
    arm = dict(
        start="arm",
        base_position_bound=spec.base_position_bound,
        base_attitude_bound_deg=spec.base_attitude_bound_deg,
        reset_noise_joint=spec.joint_noise,
        reset_noise_position=spec.base_noise,
    )
    cfg = sub_mission_config(mission, sub_mission, **{**arm, **overrides})
    if "max_episode_steps" not in overrides:
        steps = math.ceil(spec.episode_time / cfg.control_period - 1e-9)
        cfg = dataclasses.replace(cfg, max_episode_steps=steps)
    return cfg
