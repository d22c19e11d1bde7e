"""The space-robot family's defaults: one table, per sub-mission, and the named presets.

Where a setting of a space-robot config comes from, in order (each level replaces the one
before; ``docs/ARCHITECTURE.md``):

1. the :class:`~warp_spacebot.envs.space_robot.config.SpaceRobotConfig` field default (a
   ``None`` sentinel reads this table: the start shell, the episode length);
2. this family's one defaults table, :data:`SUB_MISSION_DEFAULTS` (per sub-mission; the same
   for every mission): the start shell, the fields the registry sets
   (``space-robot/<mission>/<sub-mission>``), the arm task's settings
   (``...-arm``) and the fields of a whole-mission flight
   (:func:`~warp_spacebot.control.mission_runner.mission_configs`);
3. a named preset of :data:`PRESETS` (the thesis's settings, :data:`THESIS_SETTINGS`, are one);
4. the caller's overrides.

Every config is built by the one builder
:func:`~warp_spacebot.envs.space_robot.config.sub_mission_config` (the registry, the arm
tasks and the mission flights call it). :data:`START_DEFAULTS` and :data:`REGISTRY_OVERRIDES`
are read-only views of the table, under the names that stored notes and tests use.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from warp_spacebot.design import ActuatorLimits
from warp_spacebot.envs.space_robot.rewards import ProgressRewardScales

__all__ = [
    "StartSpec",
    "ArmTaskSpec",
    "ARM_TASK_DEFAULTS",
    "SubMissionDefaults",
    "SUB_MISSION_DEFAULTS",
    "START_DEFAULTS",
    "REGISTRY_OVERRIDES",
    "MISSION_RELOCATE_PAYLOAD_STEPS",
    "THESIS_SETTINGS",
    "PRESETS",
]


@dataclass(frozen=True)
class StartSpec:
    """A shell start distribution around a sub-mission's target.

    Attributes:
        radius: ``(r_min, r_max)`` distance of the moving element from the target [m].
        cone_deg: Half-angle of the cone about the target's approach axis (its interface
            normal, the side the stand-off lies on) the start directions are drawn in [deg].
        attitude_deg: Largest random rotation of the start attitude away from the goal
            attitude (the one the requirement ends in) about a random axis [deg].
        curriculum_turn: With the env's start curriculum, also scale each start's rotation
            away from the goal attitude by the curriculum's scale (not only the radius).
    """

    radius: tuple[float, float]
    cone_deg: float
    attitude_deg: float
    curriculum_turn: bool = False


#: Default starts per sub-mission (ours). Relocations start 0.5-3 m (with the payload 2.5 m)
#: from the stand-off target on its approach side, turned up to 90 deg (with the payload
#: 60 deg) from the goal attitude (the mission's


@dataclass(frozen=True)
class ArmTaskSpec:
    """The registry settings of an arm task (``space-robot/<mission>/<sub-mission>-arm``).

    Attributes:
        base_position_bound: Largest drift of the base's position from its start [m].
        base_attitude_bound_deg: Largest rotation of the base's attitude from its start [deg].
        joint_noise: Uniform noise on each start joint angle [rad] (training starts around
            table 3.3's pose).
        base_noise: Uniform noise on the base's start position along its x and y axes [m]
            (the arm then makes up for it). 0 by default: a grasp ends in the stretched zero
            pose at the arm's full reach (singular), where an offset is mostly out of reach,
            and PM's fine manipulation held its 2 deg bound in fewer episodes with it
            (measured).
        episode_time: Time limit [s]. The feasibility bound's arm time (the joints at their
            rate limits, 3.1 s for a grasp) ignores that the base must take the arm's
            reaction within the deviation bounds: the oracle moves a heavy payload slowly
            (the BP module's 1.7 m swing in fine manipulation) and needs up to about 57 s,
            measured.
    """

    base_position_bound: float = 0.02
    base_attitude_bound_deg: float = 2.0
    joint_noise: float = 0.03
    base_noise: float = 0.0
    episode_time: float = 80.0


#: The arm tasks' registry settings (ours; measured in
#: ``tests/envs/space_robot/test_space_robot_arm.py`` and, the arm oracle's episodes,
#: ``tests/control/test_oracle.py``).
ARM_TASK_DEFAULTS = ArmTaskSpec()


#: Episode length of a whole mission's relocation with the payload [steps]: 300 s at 10 Hz
#: (ours). It carries the payload from the transport satellite round the hub, a route
#: about twice the straight 6-10 m and a half turn of the 50-100 kg robot and payload.
MISSION_RELOCATE_PAYLOAD_STEPS = 3000


@dataclass(frozen=True)
class SubMissionDefaults:
    """One row of :data:`SUB_MISSION_DEFAULTS`: the defaults of one sub-mission.

    Attributes:
        start: The shell start (``start="shell"``) where the config leaves ``start_radius``,
            ``start_cone_deg`` and ``start_attitude_deg`` at ``None``.
        registry: :class:`~warp_spacebot.envs.space_robot.config.SpaceRobotConfig` fields the
            registry's task ``space-robot/<mission>/<sub-mission>`` sets (and its ``-arm``
            variant, and a whole-mission flight); a config built by hand keeps the field
            defaults.
        arm: The settings of the arm variant ``space-robot/<mission>/<sub-mission>-arm``, or
            ``None`` where there is none.
        flight: Fields a whole-mission flight sets on top of ``registry``
            (:func:`~warp_spacebot.control.mission_runner.mission_configs`).
    """

    start: StartSpec
    registry: Mapping[str, Any] = field(default_factory=dict)
    arm: ArmTaskSpec | None = None
    flight: Mapping[str, Any] = field(default_factory=dict)


#: The family's one defaults table: registry key -> :class:`SubMissionDefaults` (ours).
#:
#: Starts: relocations start 0.5-3 m (with the payload 2.5 m) from the stand-off target on its
#: approach side, turned up to 90 deg (with the payload 60 deg) from the goal attitude (the
#: mission's own start lies 3.3-9.8 m away, behind obstacles for two of them, and turned
#: 90-180 deg: see the env docstring); the grasp starts where a relocation ends (the 0.3 m
#: stand-off, within its 0.05 m and 15 deg tolerances); fine manipulation where a relocation
#: with payload ends. Fine manipulation's curriculum also shrinks the start turn (1.2 deg on
#: the first shell, 2-3 cm from the port, where PM's 3 m sub-assembly meets its neighbours
#: when tilted about 10 deg). Measured together with fine manipulation's axis weight 10
#: (PM 0.02 -> 1.00); the scaling alone still left 67-85 % of the first shell's episodes in
#: collisions, the weight alone was not tried. For relocate-payload the scaling measured
#: worse (0.52-0.55 against 0.66-0.95 on inner and outer BP), so it is fine manipulation's
#: alone.
#:
#: Registry fields: fine manipulation weights the axis error 10 per rad (not 2): PM's 3 m
#: sub-assembly meets its neighbours near the port once tilted about 10 deg, inside the
#: connect test's 15 deg, and at weight 2 PPO's first episodes there drifted to 12 deg and
#: ended in collisions (PM fine manipulation: 0.02 success at 2.6 M steps; with weight 10
#: 0.89, and 1.00 at 3.3 M).
#:
#: Flights: each sub-mission after the first starts where the previous one ended, which its
#: default start shell covers, except the relocation with payload, which flies the mission's
#: own way from the transport satellite to the destination
#: (:data:`MISSION_RELOCATE_PAYLOAD_STEPS`).
SUB_MISSION_DEFAULTS: Mapping[str, SubMissionDefaults] = MappingProxyType(
    {
        "relocate": SubMissionDefaults(StartSpec((0.5, 3.0), 30.0, 90.0)),
        "grasp": SubMissionDefaults(StartSpec((0.25, 0.35), 10.0, 15.0), arm=ARM_TASK_DEFAULTS),
        "relocate-payload": SubMissionDefaults(
            StartSpec((0.5, 2.5), 30.0, 60.0),
            flight={"start": "mission", "max_episode_steps": MISSION_RELOCATE_PAYLOAD_STEPS},
        ),
        "fine-manipulation": SubMissionDefaults(
            StartSpec((0.25, 0.35), 10.0, 15.0, curriculum_turn=True),
            registry={"progress_reward": ProgressRewardScales(orientation=10.0)},
            arm=ARM_TASK_DEFAULTS,
        ),
    }
)

#: Registry key -> the default shell start (a view of :data:`SUB_MISSION_DEFAULTS`).
START_DEFAULTS: Mapping[str, StartSpec] = MappingProxyType(
    {k: d.start for k, d in SUB_MISSION_DEFAULTS.items()}
)

#: Registry key -> the fields the registry sets, where it sets any (a view of
#: :data:`SUB_MISSION_DEFAULTS`).
REGISTRY_OVERRIDES: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {k: d.registry for k, d in SUB_MISSION_DEFAULTS.items() if d.registry}
)

#: The fields :meth:`SpaceRobotConfig.thesis` sets (sec. 3.2.4): 200 steps of 0.01 s, joint
#: torques with the single 30 N m limit and no servo, the thesis's events (a joint past its
#: position or rate limit ends the episode), the mission's start, the 2N + 10 observation and
#: the thesis reward; its relocations cannot be reached in 2 s, so no feasibility check.
THESIS_SETTINGS: dict[str, Any] = dict(
    max_episode_steps=200,
    substeps=1,
    action_mode="torque",
    actuator_limits=ActuatorLimits.thesis(),
    limit_margin=0.0,
    relocate_pose=False,
    terminate_on_actuator_limit=True,
    rate_limit_event=True,
    observation="thesis",
    reward="thesis",
    start="mission",
    check_feasibility=False,
)

#: Named presets: preset name -> the config fields it sets (on top of the defaults table).
PRESETS: Mapping[str, Mapping[str, Any]] = MappingProxyType({"thesis": THESIS_SETTINGS})
