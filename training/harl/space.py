"""HARL on the space robot (sec. 6.2.7, table 6.5), optionally with ORCHID as the expert.

* :func:`space_robot_setting`: the space robot's eq. 5.21 morphology within +-2 % of a design
  (sec. 6.2.7), as :class:`~warp_spacebot.training.harl.HarlConfig` overrides; with
  ``orchid_run`` centred on a hard-gated ORCHID mission run's final design, its sub-mission
  policy the expert.
* :func:`orchid_expert`: that run's final robot and frozen sub-mission actor
  (:class:`OrchidExpert`).
"""

from __future__ import annotations

import json
import os
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDict

from warp_spacebot.config_io import from_jsonable, load_json, to_jsonable
from warp_spacebot.envs.base import BatchedEnv
from warp_spacebot.envs.registry import get_task
from warp_spacebot.missions.names import mission_name
from warp_spacebot.training.checkpoint import CheckpointError, load_checkpoint
from warp_spacebot.training.class_names import check_class_names
from warp_spacebot.training.harl.env import _nominal_overrides
from warp_spacebot.training.harl.expert import build_expert
from warp_spacebot.training.ppo import PPOConfig

__all__ = ["SPACE_ROBOT_MORPHOLOGY", "OrchidExpert", "orchid_expert", "space_robot_setting"]


#: The space robot's morphology v (eq. 5.21), by env design-column name.
SPACE_ROBOT_MORPHOLOGY: tuple[str, ...] = ("l2", "l3", "l4", "dx", "dy", "dz", "m_sc")


def _space_robot_env(quick: bool) -> dict[str, Any]:
    """Env overrides of the space-robot setting: none with ``quick`` (the registry defaults
    are the feasible, learnable sub-missions), else the thesis's settings
    (:data:`~warp_spacebot.envs.space_robot.THESIS_SETTINGS`: 200 steps of 0.01 s)."""
    from warp_spacebot.envs.space_robot import THESIS_SETTINGS

    return {} if quick else dict(THESIS_SETTINGS)


@dataclass(frozen=True)
class OrchidExpert:
    """A hard-gated ORCHID mission run's final robot and one sub-mission policy, as HARL's
    centre design and frozen expert (:func:`orchid_expert`).

    Attributes:
        mission_dir: The mission run folder (absolute).
        mission: Its mission (``"inner-bp"``, ...).
        sub_mission: The sub-mission key (``"relocate"``, ...).
        task: The sub-mission's registered task, ``space-robot/<mission>/<sub-mission>``.
        iteration: ORCHID iterations in the checkpoint.
        design: The final design ``{name: value}``: the shared distribution's mean (bounded)
            after the last iteration, eq. 5.21's entries [m, kg].
        actor: The sub-mission's actor, frozen (an rsl_rl model: TensorDict of the env's
            groups -> deterministic actions ``(B, A)`` float32 in [-1, 1] units of the env).
        spec: Its network spec, :class:`ModificationActor`'s ``expert_cfg`` /
            :attr:`HarlConfig.expert_spec` (the mission's rsl_rl actor config, ``obs_groups``,
            ``state_dict_key`` into ``checkpoint``, ``source``).
        checkpoint: The run's ``checkpoint.pt`` (the actor's weights).
        obs_groups: The observation groups the actor reads, in order.
        env_overrides: Env config fields of the run's sub-mission env (its ``config.json``,
            plus any ``env_overrides`` given), with the ORCHID robot as the env's ``design``:
            :attr:`HarlConfig.env_overrides`.
        ppo: The mission's PPO options as written in ``config.json`` (JSON).
    """

    mission_dir: str
    mission: str
    sub_mission: str
    task: str
    iteration: int
    design: dict[str, float]
    actor: torch.nn.Module
    spec: dict[str, Any]
    checkpoint: str
    obs_groups: tuple[str, ...]
    env_overrides: dict[str, Any]
    ppo: dict[str, Any]


def _normalised(x: Any) -> Any:
    return json.loads(json.dumps(to_jsonable(x)))


def _diff(a: Mapping[str, Any], b: Mapping[str, Any], skip: Sequence[str] = ()) -> dict:
    """``{field: (a's, b's)}`` of the top-level fields that differ."""
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b))
            if k not in skip and a.get(k) != b.get(k)}  # fmt: skip


#: Env config fields a mission run's env sets that HARL sets itself (batch, seeds, device,
#: design sampling, failures) or that the task name fixes.
_HARL_OWN_ENV_FIELDS = (
    "num_envs",
    "seed",
    "device",
    "design_low",
    "design_high",
    "failure",
    "mission",
    "sub_mission",
)


def _mission_env_overrides(task: str, stored: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Env overrides that rebuild the sub-mission env config ``stored`` (its JSON in a mission
    run's ``config.json``) on ``task``, less :data:`_HARL_OWN_ENV_FIELDS`. ``ValueError`` when
    the rebuilt config differs from ``stored`` (a field this package no longer has, or whose
    default changed since the run), naming the fields."""
    spec = get_task(task)
    cls = type(spec.make_env_cfg())
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(stored) - set(hints))
    if unknown:
        raise ValueError(f"{where}: env fields {unknown} are not fields of {cls.__name__}; the "
                         "run was made with another version of the env config")  # fmt: skip
    full = {k: from_jsonable(hints[k], v) for k, v in stored.items()}
    rebuilt = _normalised(spec.make_env_cfg(**full))
    diff = _diff(_normalised(stored), rebuilt)
    if diff:
        raise ValueError(f"{where}: the env settings cannot be rebuilt on {task!r}; fields "
                         f"{{name: (config.json, rebuilt)}} differ: {diff}")  # fmt: skip
    return {k: v for k, v in full.items() if k not in _HARL_OWN_ENV_FIELDS}


def _robot_at(probe: BatchedEnv, design: Mapping[str, float]):
    """``probe``'s robot with the entries of ``design`` (``{env design-column name: value}``:
    ``dx, dy, dz [m], m_sc [kg], l1..l<Nm> [m]``) replaced."""
    design = {str(k): float(v) for k, v in dict(design).items()}
    robot = probe.robot_design
    nm = robot.nm
    settable = ["dx", "dy", "dz", "m_sc", *(f"l{i + 1}" for i in range(nm))]
    unknown = sorted(set(design) - set(settable))
    if unknown:
        raise ValueError(f"design has unknown entries {unknown}; allowed: {settable}")
    nominal = dict(zip(probe.design_names, probe.design[0].tolist()))
    nominal.update(design)
    return robot.replace(
        base_dims=(nominal["dx"], nominal["dy"], nominal["dz"]),
        base_mass=nominal["m_sc"],
        link_lengths=tuple(nominal[f"l{i + 1}"] for i in range(nm)),
    )


def orchid_expert(
    mission_dir: str | os.PathLike, sub_mission: str, *,
    env_overrides: Mapping[str, Any] | None = None,
) -> OrchidExpert:  # fmt: skip
    """The final robot and the frozen ``sub_mission`` actor of a hard-gated ORCHID mission run
    (:func:`~warp_spacebot.training.orchid.mission.train_mission_orchid`), for HARL-A on the
    space robot with ORCHID as the expert (sec. 6.2.7: "the space-robot experiments use
    ORCHID's designs and policies as experts").

    Reads ``mission_dir/config.json`` (the sub-mission's env settings, the rsl_rl actor config
    and its obs groups) and ``mission_dir/checkpoint.pt`` (finished or interrupted: its last
    iteration's design and actor). The actor is built on the sub-mission env with the run's
    settings, ``env_overrides`` on top and the ORCHID robot, and must fit it: every obs group
    it reads must be offered and have the width it was trained on, and the action count must
    agree; otherwise ``ValueError`` naming the groups, the shapes and the env settings that
    differ from the run's.

    Args:
        mission_dir: The mission run folder (``train_mission_orchid(cfg, out_dir=...)``).
        sub_mission: One of the run's sub-missions (``"relocate"``, ``"grasp"``, ...).
        env_overrides: Env config fields to change from the run's (checked as above).

    Returns:
        :class:`OrchidExpert`.
    """
    from warp_spacebot.envs.space_robot import task_name
    from warp_spacebot.training.orchid.mission import CHECKPOINT

    root = os.path.abspath(os.fspath(mission_dir))
    cfg_path, ckpt = os.path.join(root, "config.json"), os.path.join(root, CHECKPOINT)
    for path in (cfg_path, ckpt):
        if not os.path.isfile(path):
            raise ValueError(
                f"mission_dir={os.fspath(mission_dir)!r} has no "
                f"{os.path.basename(path)}; allowed: the out_dir of a "
                "train_mission_orchid run (config.json and checkpoint.pt)"
            )
    conf = load_json(
        cfg_path,
        lambda why: CheckpointError(
            f"{cfg_path} cannot be read ({why}); allowed: the config.json a "
            "train_mission_orchid run wrote"
        ),
    )
    if not isinstance(conf, dict) or not all(
        k in conf for k in ("mission", "mission_orchid", "env", "rsl_rl")
    ):
        keys = sorted(conf) if isinstance(conf, dict) else type(conf).__name__
        raise CheckpointError(f"{cfg_path} is not a hard-gated ORCHID mission config (keys "
                              f"{keys}; allowed: one with mission, mission_orchid, env, "
                              "rsl_rl)")  # fmt: skip
    try:  # an edited config.json names no class outside the allow-list (before any load)
        check_class_names(conf["rsl_rl"], f"{cfg_path} rsl_rl")
    except ValueError as exc:
        raise CheckpointError(str(exc)) from None
    envs = conf["env"]
    if sub_mission not in envs:
        raise ValueError(f"sub_mission={sub_mission!r} is not in the run {root}; allowed: "
                         f"{sorted(envs)}")  # fmt: skip
    state = load_checkpoint(ckpt)  # weights only; CheckpointError names a bad file
    if sub_mission not in state.get("runners", {}):
        raise ValueError(f"{ckpt} holds no runner of sub-mission {sub_mission!r} (it has "
                         f"{sorted(state.get('runners', {}))})")  # fmt: skip
    if not state.get("history"):
        raise ValueError(f"{ckpt} holds no finished ORCHID iteration: no trained design yet")
    design = dict(zip(state["design_names"], (float(v) for v in state["history"][-1]["mean"])))
    mission = mission_name(conf["mission"])
    task = task_name(mission, sub_mission)
    stored = envs[sub_mission]
    env_over = _mission_env_overrides(task, stored, f"{cfg_path} (sub-mission {sub_mission!r})")
    env_over.update(dict(env_overrides or {}))
    spec_task = get_task(task)
    probe = spec_task.make_env(num_envs=1, **_nominal_overrides(env_over))
    env_over["design"] = _robot_at(probe, design)
    rsl = conf["rsl_rl"]
    groups = tuple(rsl["obs_groups"]["actor"])
    spec = {**rsl["actor"], "obs_groups": list(groups),
            "state_dict_key": ["runners", sub_mission, "actor_state_dict"],
            "source": {"orchid_run": root, "sub_mission": sub_mission,
                       "iteration": int(state["iteration"])}}  # fmt: skip
    env = spec_task.make_env(num_envs=1, **_nominal_overrides(env_over))
    obs = TensorDict(env.get_observations(), batch_size=[1])
    try:
        actor = build_expert(
            obs, env.num_actions, spec, state_dict=state["runners"][sub_mission]["actor_state_dict"]
        )
    except ValueError as exc:
        differs = _diff(_normalised(stored), _normalised(env.cfg),
                        skip=(*_HARL_OWN_ENV_FIELDS, "design"))  # fmt: skip
        raise ValueError(
            f"the ORCHID actor of sub-mission {sub_mission!r} in {root} does not fit the HARL "
            f"env of {task!r}: {exc}; env settings that differ from the mission run's "
            f"{{field: (mission run, HARL env)}}: {differs or 'none'}"
        ) from None
    return OrchidExpert(
        mission_dir=root, mission=mission, sub_mission=sub_mission, task=task,
        iteration=int(state["iteration"]), design=design, actor=actor, spec=spec,
        checkpoint=ckpt, obs_groups=groups, env_overrides=env_over,
        ppo=dict(conf["mission_orchid"].get("ppo", {})),
    )  # fmt: skip


def space_robot_setting(
    task: str = "space-robot/inner-bp/relocate", design: Mapping[str, float] | None = None,
    fraction: float = 0.02, *, quick: bool = True, orchid_run: str | os.PathLike | None = None,
) -> dict[str, Any]:  # fmt: skip
    """HARL-A on the space robot (sec. 6.2.7): every entry of v = [l2, l3, l4, dx, dy, dz,
    m_sc] (eq. 5.21) within ``+-fraction`` of a design; :class:`HarlConfig` overrides.

    Use as ``harl_config(algo="harl-a", **space_robot_setting())`` (or
    ``dataclasses.replace(cfg, **...)``).

    Args:
        task: A registered space-robot task (``space-robot/<mission>/<sub-mission>``).
        design: The centre design as ``{env design-column name: value}`` (names as
            ``SpaceRobotEnv.design_names``: ``dx, dy, dz [m], m_sc [kg], l1..l<Nm> [m]``;
            e.g. an ORCHID result); columns not named keep the env's. ``None``: the env's
            nominal design. A given design also becomes the env's (and the expert's)
            nominal design, through ``env_overrides["design"]``.
        fraction: Half-width of the range relative to the design [-], in (0, 1); thesis 0.02.
        quick: The registry's default env (:func:`_space_robot_env`), small PPO configs for
            the policy and the expert and a short schedule; ``False``: the thesis env
            (200-step episodes, the task's PPO config). With
            ``orchid_run`` it picks the PPO budget only (the env is the run's).
        orchid_run: A hard-gated ORCHID mission run folder of the task's mission
            (:func:`orchid_expert`): the centre is its final design, the expert its frozen
            policy of the task's sub-mission (``expert_checkpoint`` + ``expert_spec``: no
            expert is trained), the env settings the run's (its ``config.json``), and the
            policy reads the same groups as the expert (``obs_groups_extra``). Not together
            with ``design``.

    Returns:
        ``task``, ``columns`` (the env columns of eq. 5.21's entries, in that order), ``low``
        and ``high`` (``design * (1 -+ fraction)``), ``env_overrides``, ``lp_episode_steps``
        (None: the env's episodes) and, with ``quick``, ``obs_groups_extra``, ``ppo``,
        ``expert_ppo``, ``expert_iterations``, ``system_updates``, ``policy_iterations``,
        ``lp_steps_per_env``, ``lp_iterations``. With ``orchid_run``: ``expert_checkpoint``,
        ``expert_spec`` and ``obs_groups_extra`` instead of ``expert_ppo`` and
        ``expert_iterations``.

    Measured with ``quick`` on inner-BP relocate (seed 0, one core of a busy machine, 500 test
    designs): HARL 33 s, mean return -80.3; HARL-A 78 s, -80.9; their frozen expert (30 PPO
    iterations) -81.5. With ``orchid_run`` = a quick relocate-only inner-BP mission run (40
    iterations, 21 s): HARL-A 37 s (no expert training), -77.6; the frozen ORCHID policy -78.4
    (another centre, so another test set than the nominal rows). A smoke-scale setting, not
    table 6.5: +-2 % designs barely change relocate, and this budget does not solve it (the
    arm is passive, the base flies).
    """
    ok = isinstance(fraction, (int, float)) and 0.0 < fraction < 1.0
    if not ok:
        raise ValueError(f"fraction={fraction!r} is invalid; allowed: a number in (0, 1)")
    spec = get_task(task)
    if not (isinstance(task, str) and task.startswith("space-robot/") and task.count("/") == 2):
        raise ValueError(
            f"task={task!r} is invalid; allowed: a space-robot task "
            "(space-robot/<mission>/<sub-mission>)"
        )
    orchid = None
    if orchid_run is not None:
        if design is not None:
            raise ValueError("design and orchid_run are both given; allowed: one of them (the "
                             "centre is the ORCHID run's final design)")  # fmt: skip
        _, mission, sub_mission = task.split("/")
        orchid = orchid_expert(orchid_run, sub_mission)
        if orchid.task != task:
            raise ValueError(
                f"orchid_run={os.fspath(orchid_run)!r} is a {orchid.mission!r} "
                f"mission run; task={task!r} is of mission {mission!r}; allowed: "
                f"a task space-robot/{orchid.mission}/<sub-mission>"
            )
        env_over = dict(orchid.env_overrides)
        design = orchid.design
    else:
        env_over = _space_robot_env(quick)
    try:
        probe = spec.make_env(num_envs=1, **_nominal_overrides(env_over))
    except ValueError as exc:
        raise ValueError(f"task={task!r} is not a space-robot task ({exc})") from None
    names = tuple(getattr(probe, "design_names", ()))
    if not hasattr(probe, "robot_design") or not set(SPACE_ROBOT_MORPHOLOGY) <= set(names):
        raise ValueError(f"task={task!r} is invalid; allowed: a space-robot task whose design "
                         f"has the columns {SPACE_ROBOT_MORPHOLOGY}")  # fmt: skip
    nominal = dict(zip(names, probe.design[0].tolist()))
    if design is not None:
        env_over["design"] = _robot_at(probe, design)
        nominal.update({str(k): float(v) for k, v in dict(design).items()})
    centre = [nominal[n] for n in SPACE_ROBOT_MORPHOLOGY]
    out: dict[str, Any] = {
        "task": task,
        "columns": tuple(names.index(n) for n in SPACE_ROBOT_MORPHOLOGY),
        "low": tuple(c * (1.0 - fraction) for c in centre),
        "high": tuple(c * (1.0 + fraction) for c in centre),
        "env_overrides": env_over,
        "lp_episode_steps": None,  # the cart-pole's 250-step cap would lengthen 50/200 steps
    }
    if quick:
        small = PPOConfig(num_envs=64, num_steps_per_env=50, save_interval=1000,
                          actor_hidden_dims=(32, 32), critic_hidden_dims=(32, 32),
                          init_noise_std=0.5, entropy_coef=0.0, learning_rate=3e-3,
                          num_learning_epochs=4, num_mini_batches=4)  # fmt: skip
        out.update(ppo=small, expert_ppo=small,
                   expert_iterations=30, system_updates=8, policy_iterations=4,
                   lp_steps_per_env=50, lp_iterations=2)  # fmt: skip
    if orchid is not None:
        for k in ("expert_ppo", "expert_iterations"):
            out.pop(k, None)
        # the policy observes s as the expert does: its groups after "policy"
        out.update(
            expert_checkpoint=orchid.checkpoint,
            expert_spec=dict(orchid.spec),
            obs_groups_extra=tuple(g for g in orchid.obs_groups if g != "policy"),
        )
    return out
