"""Batched environments with gymnasium and rsl_rl adapters.

* :mod:`~warp_spacebot.envs.base`: :class:`BatchedEnv`, the one env base class, and its
  :class:`EnvConfig` / :class:`FailureConfig`.
* :mod:`~warp_spacebot.envs.classic`: CartPole, Pendulum, MountainCar(Continuous) with
  morphology parameters, gymnasium-exact at their defaults.
* :mod:`~warp_spacebot.envs.adapters`: :class:`GymVectorEnv` and :class:`RslRlVecEnv`.
* :mod:`~warp_spacebot.envs.registry`: the one literal task table, task names -> env and
  train config factories (env modules imported when a task is built).
* :mod:`~warp_spacebot.envs.space_robot`: :class:`SpaceRobotEnv` (the assembly
  sub-missions, tasks ``space-robot/<mission>/<sub-mission>``); whole missions run in
  :class:`~warp_spacebot.control.mission_runner.MissionRunner` (the control layer).
* :mod:`~warp_spacebot.envs.bipedal_walker`: :class:`BipedalWalkerEnv`, gymnasium's Box2D
  walker with per-env leg morphology (HARL, thesis sec. 6.2.1), tasks ``BipedalWalker-v3``
  and ``BipedalWalker-Thesis-v0``.
* :mod:`~warp_spacebot.envs.registry`: the one literal task table, :func:`make`,
  :func:`names`; :mod:`~warp_spacebot.envs.factory`: :func:`make_gym`, :func:`make_rsl_rl`.
"""

from warp_spacebot.envs import classic
from warp_spacebot.envs.adapters import GymVectorEnv, RslRlVecEnv, continuous_to_discrete
from warp_spacebot.envs.base import BatchedEnv
from warp_spacebot.envs.bipedal_walker import BipedalWalkerConfig, BipedalWalkerEnv
from warp_spacebot.envs.classic import *  # noqa: F403  (the classic tasks: classic.__all__)
from warp_spacebot.envs.config import EnvConfig, FailureConfig
from warp_spacebot.envs.factory import make_gym, make_rsl_rl
from warp_spacebot.envs.registry import (
    TASKS,
    TaskSpec,
    get_task,
    make,
    make_env,
    make_env_cfg,
    names,
    register_task,
    task_names,
)
from warp_spacebot.envs.space_robot import SpaceRobotConfig, SpaceRobotEnv

__all__ = [
    "BipedalWalkerEnv",
    "BipedalWalkerConfig",
    "SpaceRobotEnv",
    "SpaceRobotConfig",
    "make",
    "make_gym",
    "make_rsl_rl",
    "names",
    "BatchedEnv",
    "EnvConfig",
    "FailureConfig",
    "GymVectorEnv",
    "RslRlVecEnv",
    "continuous_to_discrete",
    "TASKS",
    "TaskSpec",
    "get_task",
    "make_env",
    "make_env_cfg",
    "register_task",
    "task_names",
]
__all__ += classic.__all__
