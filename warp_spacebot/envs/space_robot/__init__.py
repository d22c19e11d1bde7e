"""The batched space-robot environment of the assembly sub-missions (thesis sec. 3.2.4, 5.2.1).

:class:`SpaceRobotEnv` is a :class:`~warp_spacebot.envs.base.BatchedEnv`: ``num_envs`` robots
of one joint count, each with its own design row, all running one sub-mission (task +
payload + requirement, table 3.1) of one mission (:mod:`warp_spacebot.missions`). The world
frame is the telescope frame of :mod:`warp_spacebot.missions.telescope`. The sub-mission geometry,
the start distribution, the feasibility bound and the sized actuators live in
:mod:`warp_spacebot.envs.space_robot.task`.

Two settings (``SpaceRobotConfig()`` and ``SpaceRobotConfig.thesis()``):

* **defaults** (the registry's ``space-robot/<mission>/<sub-mission>``): physically feasible
  and learnable. Sized actuators (per-joint torques from each joint's load, the form
  factor's thrusters and table 4.4 wheel, a joint servo that holds the rate and position
  limits), joint position targets, a 10 Hz policy over RK4 substeps of 0.01 s, episodes of
  3 times the feasibility bound, shell starts around the target on its collision-free
  approach side, the relative observation and the progress reward (below).
* **thesis** (sec. 3.2.4): 200 steps of 0.01 s, joint torques with one 30 N m limit and no
  servo (exceeding a limit ends the episode), the mission's own start, the 2N + 10
  observation and the thesis reward. Kept to reproduce the thesis; its relocations cannot
  be reached in 2 s (the feasibility check is off there).

**State** ``(N, nq + nv)``: ``[q, u]`` of the dynamics core (:mod:`warp_spacebot.sim`): base
position [m], base quaternion (x, y, z, w), joint angles [rad]; base COM velocity in world
[m/s], base angular velocity in the base frame [rad/s], joint rates [rad/s]. The grasp state
(payload attached or not) is part of the env (:attr:`SpaceRobotEnv.attached`), not of ``s``.

**Design** ``(N, 8 + Nm)``: :class:`~warp_spacebot.sim.DesignLayout`
``[dx, dy, dz [m], m_sc [kg], l_1..l_Nm [m], m_payload [kg], px, py, pz [m]]``. The payload
columns belong to the env: it writes the sub-mission's payload there while the payload is
attached and zeros otherwise, so attaching a payload changes the dynamics.

**Observation** ``"policy"``/``"critic"``, float32. ``observation="relative"`` (default,
27 + 3 Nm + 2 entries; "moving element" is the end-effector face, or the payload's
connecting iSSI once the payload is carried; "target" the current requirement's point and
interface; ``R`` the base rotation):

====================  =========================================================================
``0:3``               target minus moving element, base frame [m]
``3:6``               the same divided by ``max(|.|, 0.1 m)`` (unit far away, fine near) [-]
``6:9``               goal axis of the moving element (minus the target interface's axis),
                      base frame [-]
``9:12``              the moving element's axis, base frame [-]
``12:18``             base attitude: the first two columns of ``R`` (world) [-]
``18:21``             base COM velocity, base frame [m/s]
``21:24``             base angular velocity, base frame [rad/s]
``24:27``             moving element velocity, base frame [m/s]
``27:27+Nm``          sin(theta_j)
``27+Nm:27+2Nm``      cos(theta_j)
``27+2Nm:27+3Nm``     joint rates [rad/s]
``27+3Nm``            payload attached (0/1)
``28+3Nm``            grasp phase (0 before the latch, 1 after)
====================  =========================================================================

Every entry is a smooth function of the state (no Euler angles, no angle wrap), so a small
attitude change is a small observation change everywhere, pole and +-pi included.
``observation="thesis"`` is the thesis's 2N + 10 layout (N = 6 + Nm):

====================  =========================================================================
``0:3``               base position x, y, z in world [m]
``3:6``               base attitude, Euler angles (alpha, beta, gamma), Z-Y-X [rad]
``6:N``               joint angles theta_1..theta_Nm [rad]
``N:N+3``             base COM velocity in world [m/s]
``N+3:N+6``           base angular velocity in the base frame [rad/s]
``N+6:2N``            joint rates [rad/s]
``2N:2N+3``           payload box centre in world [m]
``2N+3:2N+6``         payload frame Euler angles (Z-Y-X) [rad]
``2N+6:2N+9``         payload size (the dynamics' box) [m]
``2N+9``              payload mass [kg]
====================  =========================================================================

The ``"target"`` group (6: target minus moving element in world [m], target interface axis)
is added with ``observe_target=True``; :meth:`SpaceRobotEnv.target_observation` reads it any
time. ``"design"`` and ``"failure_mask"`` as in the base class.

**Action** ``(N, nv)`` in [-1, 1] (clipped): thrusters (base force along the base axes,
``base_force`` [N]), reaction wheels (base torque, ``base_torque`` [N m]), and per joint,
by ``action_mode``: ``"joint_position"`` (default) a target angle ``a * joint_target_range``
[rad], ``"joint_velocity"`` a target rate ``a * joint_rate``, ``"torque"`` (the thesis) a
torque ``a * joint_torque``; see :mod:`warp_spacebot.kernels.space_robot` for the servo.

**Reward** (each term a named ``@wp.func``; per-term batch means in
``extras["log"]["/reward/<term>"]``). ``reward="progress"`` (default,
:class:`ProgressRewardScales`): the change of a potential of the position error and the
axis error and of the speed near the target (so its sum over an episode is how much closer
the robot got, and how much it slowed down on arrival), +100 on
completion, +50 when a grasp latches, -50 for a collision, -1 per step past a joint's hard
stop, and a small effort cost. Ending early never pays, the time limit costs nothing beyond
what was not achieved, zero action beats random action and hovering next to the target
beats crashing into it (tested). ``reward="thesis"`` (sec. 3.2.4, :class:`RewardScales`):
every step minus the distance [m] to the target; +1000 on completion; -30 for exceeding the
actuator limits; -30 for a collision; -30 at the time limit; minus the final base speed.

**Requirements** (sub-missions, registry keys; data :func:`warp_spacebot.missions.build_missions`):

* ``relocate`` (relocate, none, move within): the end effector must come within
  ``tolerance`` (0.05 m) of the stand-off in front of the payload's grasp iSSI; by default
  (``relocate_pose``) also facing it within ``angle_tolerance_deg`` and slower than
  ``speed_tolerance``, so a grasp can follow.
* ``grasp`` (grasp + disconnect): phase 0: connect the end-effector iSSI to the grasp iSSI
  (table A.1: 3 mm, 15 deg, speed below ``speed_tolerance``); the payload is then attached
  where it is (its pose in the end effector at that instant, :attr:`SpaceRobotEnv.payload_pose`:
  turned by up to the 15 deg the latch accepts) with a momentum-conserving (perfectly
  inelastic) velocity update ``u+ = D_new^-1 D_old u-``. Phase 1: pull the payload's
  connecting iSSI more than the disconnect distance (0.1 m) off its port along the port's
  axis.
* ``relocate-payload`` (relocate, payload, move within): the payload's connecting iSSI must
  reach the stand-off of its destination (with the pose, as for ``relocate``).
* ``fine-manipulation`` (fine manipulation, payload, connect): connect the payload's iSSI to
  the destination within the table A.1 tolerances.

**Starts.** ``start="shell"`` (default): the moving element starts at a random point of a
shell ``start_radius`` around the first target, in a cone of ``start_cone_deg`` about the
target interface's axis (its collision-free approach side), in the goal attitude (the one
the requirement ends in) turned by up to ``start_attitude_deg`` about a random axis, with
the arm in its zero pose, at rest. The pool of
such starts is checked collision-free along the straight path to the target when the env is
built (nominal design), every start pose again at reset for the env's own design. With
``curriculum`` the shell starts scaled by 0.08 (a grasp 2-3 cm from its iSSI) and grows to
full size as the success rate rises (fine manipulation's start turn with it).
``start="mission"``: the mission's start condition (the thesis; table 3.3's arm pose for
the grasp) with ``reset_noise_*``. ``start="arm"`` (grasp and fine manipulation only): the
arm does the motion (table 3.2): it starts in table 3.3's start pose (a grasp: e.g. 5, -5, 0,
-45, -90 deg, back toward zero; fine manipulation: zero, toward its final pose) with
``reset_noise_joint``, the base at rest where table 3.3's goal pose puts the moving element
on the target (:func:`~warp_spacebot.envs.space_robot.task.arm_task_poses`).

**Deviation bounds** (the thesis's base deviation, sec. 4.4.1: the base should remain
stable): with ``base_position_bound`` / ``base_attitude_bound_deg`` the base's drift from
where the episode started (:meth:`SpaceRobotEnv.deviation`), with
``joint_deviation_bound_deg`` the arm's (a relocation that keeps its initial pose), ends the
episode as a failure once past the bound (the collision penalty, end cause ``"deviation"``,
``extras["deviated"]``), and outranks a success on the same step. The registry's arm tasks
``space-robot/<mission>/<grasp|fine-manipulation>-arm`` (:func:`arm_task_config`, not yet
the defaults) hold the base within 0.02 m and 2 deg.

Non-finite states or actions (or a speed above 1e4 m/s or rad/s, a blown-up integration)
terminate the env (its previous state is kept, its reward is 0), are flagged in
``extras["nonfinite"]`` and counted in :attr:`SpaceRobotEnv.nonfinite_count`; the adapters
reset it like any finished env; the other envs are untouched.

**Modules** (this package's ``__init__`` is a facade over them): ``config`` (the config, the
one builder :func:`sub_mission_config`), ``defaults`` (the one defaults table and the named
presets), ``rewards`` (the reward scales), ``task`` (sub-mission geometry, feasibility bound,
sized actuators), ``env`` (:class:`SpaceRobotEnv`), ``starts`` (its resets and collision
checks) and ``differentiable`` (its taped transition and observation). The registry's task
table (:mod:`warp_spacebot.envs.registry`) names the space-robot tasks; whole missions run in
:class:`~warp_spacebot.control.mission_runner.MissionRunner`.
"""

from warp_spacebot.envs.space_robot.config import (
    SpaceRobotConfig,
    arm_task_config,
    default_design,
    sub_mission_config,
    task_name,
)
from warp_spacebot.envs.space_robot.defaults import (
    ARM_TASK_DEFAULTS,
    PRESETS,
    REGISTRY_OVERRIDES,
    START_DEFAULTS,
    SUB_MISSION_DEFAULTS,
    THESIS_SETTINGS,
    StartSpec,
)
from warp_spacebot.envs.space_robot.env import SpaceRobotEnv
from warp_spacebot.envs.space_robot.rewards import ProgressRewardScales, RewardScales
from warp_spacebot.envs.space_robot.task import SUB_MISSION_KEYS

__all__ = [
    "SUB_MISSION_KEYS",
    "RewardScales",
    "ProgressRewardScales",
    "SpaceRobotConfig",
    "SpaceRobotEnv",
    "SUB_MISSION_DEFAULTS",
    "START_DEFAULTS",
    "REGISTRY_OVERRIDES",
    "ARM_TASK_DEFAULTS",
    "StartSpec",
    "THESIS_SETTINGS",
    "PRESETS",
    "sub_mission_config",
    "default_design",
    "task_name",
    "arm_task_config",
]
