"""The one task registry: one literal table, task name -> env, env config builder, train
config, description (MuJoCo Playground's registry style).

Gymnasium-exact tasks keep gymnasium's names (``CartPole-v1``, ``Pendulum-v1``,
``MountainCar-v0``, ``MountainCarContinuous-v0``); the thesis variants are named configs next
to them; then the BipedalWalker and the space-robot tasks (``space-robot/<mission>/<key>``).
Every entry names its env class and config builder as ``"module:Name"`` strings
(:func:`warp_spacebot.resolve.resolve`), so nothing is registered by importing a module and
an env module is imported only when its task is built; the train config factory is a
``"module:function"`` string too, so this module (the env layer) never imports the training
code.

Example::

    env = make("CartPole-v1", num_envs=64)              # overrides go to dataclasses.replace
    train_cfg = get_task("CartPole-v1").make_train_cfg()

:func:`make` and :func:`names` are also exported by the :mod:`warp_spacebot.envs` facade
(:mod:`warp_spacebot.envs.factory` adds ``make_gym`` and ``make_rsl_rl``); ``make_env`` and
``task_names`` are their older names (aliases, the same functions). :func:`register_task`
adds a task at run time (an experiment's own).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from warp_spacebot.envs.base import BatchedEnv
from warp_spacebot.envs.config import EnvConfig
from warp_spacebot.resolve import resolve

__all__ = [
    "TaskSpec",
    "TASKS",
    "register_task",
    "get_task",
    "names",
    "make",
    "make_env_cfg",
    "task_names",
    "make_env",
]


def _resolve(ref: str | Callable[..., Any]) -> Any:
    return ref if not isinstance(ref, str) else resolve(ref)


def _check_override_names(task: str, kind: str, cfg: Any, overrides: dict[str, Any]) -> None:
    """``ValueError`` naming the override fields that ``cfg``'s dataclass does not have."""
    fields = sorted(f.name for f in dataclasses.fields(cfg))
    unknown = sorted(set(overrides) - set(fields))
    if unknown:
        raise ValueError(
            f"task {task!r}: {kind} config override(s) {unknown} are not fields of "
            f"{type(cfg).__name__}; allowed fields: {fields}"
        )


@dataclass(frozen=True)
class TaskSpec:
    """One task of the table.

    Attributes:
        name: Registry name.
        env: The :class:`BatchedEnv` subclass, or ``"module:Class"`` (imported when used).
        env_cfg: Factory of the task's env config (called with ``env_cfg_args``), or
            ``"module:function"``.
        train_cfg: Zero-argument factory of its training config, or ``"module:function"``.
        description: One line for listings.
        env_cfg_args: Keyword arguments of ``env_cfg`` (e.g. the space robot's mission and
            sub-mission).
    """

    name: str
    env: str | type[BatchedEnv]
    env_cfg: str | Callable[..., EnvConfig]
    train_cfg: str | Callable[[], Any]
    description: str = ""
    env_cfg_args: Mapping[str, Any] = field(default_factory=dict)

    @property
    def env_class(self) -> type[BatchedEnv]:
        """The env class (its module imported on first use)."""
        return _resolve(self.env)

    def make_env_cfg(self, **overrides: Any) -> EnvConfig:
        """The env config with ``overrides`` applied by ``dataclasses.replace``."""
        cfg = _resolve(self.env_cfg)(**self.env_cfg_args)
        _check_override_names(self.name, "env", cfg, overrides)
        return dataclasses.replace(cfg, **overrides)

    def make_env(self, **overrides: Any) -> BatchedEnv:
        """Build the env (``overrides`` as for :meth:`make_env_cfg`)."""
        return self.env_class(self.make_env_cfg(**overrides))

    def make_train_cfg(self, **overrides: Any) -> Any:
        """The training config with ``overrides`` applied by ``dataclasses.replace``."""
        cfg = _resolve(self.train_cfg)()
        _check_override_names(self.name, "train", cfg, overrides)
        return dataclasses.replace(cfg, **overrides)


_PPO = "warp_spacebot.training.ppo"
_CLASSIC = "warp_spacebot.envs.classic"
_WALKER = "warp_spacebot.envs.bipedal_walker"
_SPACE = "warp_spacebot.envs.space_robot"
_SPACE_PPO = f"{_PPO}:space_robot_ppo"
#: The space robot's missions: (config name, registry name), in ``MISSION_NAMES`` order.
_MISSIONS = (("inner_bp", "inner-bp"), ("outer_bp", "outer-bp"), ("pm", "pm"))
#: Its sub-missions (``SUB_MISSION_KEYS``) and those with an arm variant (``ARM_TASKS``).
_SUB_MISSIONS = ("relocate", "grasp", "relocate-payload", "fine-manipulation")
_ARM_SUB_MISSIONS = ("grasp", "fine-manipulation")


def _space_tasks(mission: str, label: str) -> tuple[TaskSpec, ...]:
    """The space-robot rows of one mission: its four sub-missions
    (:func:`~warp_spacebot.envs.space_robot.config.sub_mission_config`), then the arm variants
    (:func:`~warp_spacebot.envs.space_robot.config.arm_task_config`)."""
    env = f"{_SPACE}:SpaceRobotEnv"
    return tuple(
        TaskSpec(
            f"space-robot/{label}/{key}",
            env,
            f"{_SPACE}:sub_mission_config",
            _SPACE_PPO,
            f"space robot, {mission} mission, sub-mission {key} (thesis sec. 5.2.1)",
            {"mission": mission, "sub_mission": key},
        )
        for key in _SUB_MISSIONS
    ) + tuple(
        TaskSpec(
            f"space-robot/{label}/{key}-arm",
            env,
            f"{_SPACE}:arm_task_config",
            _SPACE_PPO,
            f"space robot, {mission} mission, {key} by the arm with a stable base "
            "(table 3.3 poses, base-deviation bound; not yet the default)",
            {"mission": mission, "sub_mission": key},
        )
        for key in _ARM_SUB_MISSIONS
    )


#: The task table, in listing order: classic control, the BipedalWalker, the space robot.
_TABLE: tuple[TaskSpec, ...] = (
    TaskSpec("CartPole-v1", f"{_CLASSIC}:CartPole", f"{_CLASSIC}:CartPoleConfig",
             f"{_PPO}:cartpole_ppo", "gymnasium CartPole-v1"),
    TaskSpec("CartPoleContinuous-v1", f"{_CLASSIC}:CartPole", f"{_CLASSIC}:CartPoleConfig",
             f"{_PPO}:cartpole_ppo", "CartPole-v1 with a continuous force in [-10, 10] N",
             {"continuous": True}),
    TaskSpec("CartPole-Thesis-v0", f"{_CLASSIC}:CartPole",
             f"{_CLASSIC}:cartpole_thesis_config", f"{_PPO}:cartpole_thesis_ppo",
             "thesis sec. 5.2.1: +1 within 15 deg, 1000 steps"),
    TaskSpec("CartPoleContinuous-Thesis-v0", f"{_CLASSIC}:CartPole",
             f"{_CLASSIC}:cartpole_continuous_thesis_config", f"{_PPO}:cartpole_thesis_ppo",
             "thesis sec. 5.2.1 with a continuous force"),
    TaskSpec("CartPoleSameMaterial-Thesis-v0", f"{_CLASSIC}:CartPole",
             f"{_CLASSIC}:cartpole_same_material_thesis_config", f"{_PPO}:cartpole_thesis_ppo",
             "thesis sec. 6.2.1: pole mass ~ length, cart mass and pole length in [0.5, 10]"),
    TaskSpec("Pendulum-v1", f"{_CLASSIC}:Pendulum", f"{_CLASSIC}:PendulumConfig",
             f"{_PPO}:pendulum_ppo", "gymnasium Pendulum-v1"),
    TaskSpec("MountainCar-v0", f"{_CLASSIC}:MountainCar", f"{_CLASSIC}:MountainCarConfig",
             f"{_PPO}:mountain_car_ppo", "gymnasium MountainCar-v0"),
    TaskSpec("MountainCarContinuous-v0", f"{_CLASSIC}:MountainCarContinuous",
             f"{_CLASSIC}:MountainCarContinuousConfig", f"{_PPO}:mountain_car_continuous_ppo",
             "gymnasium MountainCarContinuous-v0"),
    TaskSpec("BipedalWalker-v3", f"{_WALKER}:BipedalWalkerEnv", f"{_WALKER}:BipedalWalkerConfig",
             f"{_PPO}:bipedal_walker_ppo",
             "gymnasium BipedalWalker-v3 with per-env leg scales (thesis sec. 6.2.1)"),
    TaskSpec("BipedalWalker-Thesis-v0", f"{_WALKER}:BipedalWalkerEnv",
             f"{_WALKER}:bipedal_walker_thesis_config", f"{_PPO}:bipedal_walker_ppo",
             "thesis sec. 6.2.1: BipedalWalker-v3 legs, 250-step episodes"),
    *(spec for mission, label in _MISSIONS for spec in _space_tasks(mission, label)),
)  # fmt: skip

_TASKS: dict[str, TaskSpec] = {spec.name: spec for spec in _TABLE}

#: Every task, name -> :class:`TaskSpec` (a read-only view; :func:`register_task` adds).
TASKS: Mapping[str, TaskSpec] = MappingProxyType(_TASKS)


def register_task(
    name: str,
    env_class: str | type[BatchedEnv],
    env_cfg: str | Callable[..., EnvConfig],
    train_cfg: str | Callable[[], Any],
    description: str = "",
) -> TaskSpec:
    """Add a task at run time (after the table's); ``ValueError`` if the name is taken."""
    if name in _TASKS:
        raise ValueError(f"task name {name!r} is already registered")
    spec = TaskSpec(name, env_class, env_cfg, train_cfg, description)
    _TASKS[name] = spec
    return spec


def get_task(name: str) -> TaskSpec:
    """The task ``name``; ``ValueError`` listing the known names otherwise."""
    try:
        return _TASKS[name]
    except KeyError:
        raise ValueError(f"task={name!r} is not registered; allowed: {names()}") from None


def names() -> tuple[str, ...]:
    """Every task name, in table order (classic control first, then the BipedalWalker, then
    ``space-robot/...``)."""
    return tuple(_TASKS)


#: The older name of :func:`names` (an alias: the same function).
task_names = names


def make_env_cfg(name: str, **overrides: Any) -> EnvConfig:
    """Shorthand for ``get_task(name).make_env_cfg(**overrides)``."""
    return get_task(name).make_env_cfg(**overrides)


def _overrides(num_envs: int | None, device: str | None, overrides: dict) -> dict:
    out = dict(overrides)
    if num_envs is not None:
        out["num_envs"] = num_envs
    if device is not None:
        out["device"] = device
    return out


def make(
    name: str, num_envs: int | None = None, device: str | None = None, **overrides: Any
) -> BatchedEnv:
    """The native batched env of task ``name`` (see :func:`names`).

    ``get_task(name).make_env(**overrides)``, with ``num_envs`` and ``device`` (when given)
    among the overrides.
    """
    return get_task(name).make_env(**_overrides(num_envs, device, overrides))


#: The older name of :func:`make` (an alias: the same function).
make_env = make
