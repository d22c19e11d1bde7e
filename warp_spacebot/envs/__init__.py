"""Batched environments with gymnasium and rsl_rl adapters.

* :mod:`~warp_spacebot.envs.base`: :class:`BatchedEnv`, the one env base class, and its
  :class:`EnvConfig` / :class:`FailureConfig`.
* :mod:`~warp_spacebot.envs.classic`: CartPole, Pendulum, MountainCar(Continuous) with
  morphology parameters, gymnasium-exact at their defaults.
* :mod:`~warp_spacebot.envs.adapters`: :class:`GymVectorEnv` and :class:`RslRlVecEnv`.
* :mod:`~warp_spacebot.envs.registry`: task names -> env and train config factories.
* :mod:`~warp_spacebot.envs.space_robot`: :class:`SpaceRobotEnv` (the assembly
  sub-missions, registered as ``space-robot/<mission>/<sub-mission>``) and
  :class:`MissionRunner`.
* :mod:`~warp_spacebot.envs.bipedal_walker`: :class:`BipedalWalkerEnv`, gymnasium's Box2D
  walker with per-env leg morphology (HARL, thesis sec. 6.2.1), registered as
  ``BipedalWalker-v3`` and ``BipedalWalker-Thesis-v0``.
* :mod:`~warp_spacebot.envs.factory`: :func:`make`, :func:`make_gym`, :func:`make_rsl_rl`,
  :func:`names` over the one registry.
"""

from warp_spacebot.envs.adapters import GymVectorEnv, RslRlVecEnv, continuous_to_discrete
from warp_spacebot.envs.base import BatchedEnv, EnvConfig, FailureConfig

# registers BipedalWalker-v3 and BipedalWalker-Thesis-v0
from warp_spacebot.envs.bipedal_walker import (  # noqa: E402
    BipedalWalkerConfig,
    BipedalWalkerEnv,
)
from warp_spacebot.envs.classic import (
    CartPole,
    CartPoleConfig,
    MountainCar,
    MountainCarConfig,
    MountainCarContinuous,
    MountainCarContinuousConfig,
    Pendulum,
    PendulumConfig,
)
from warp_spacebot.envs.factory import make, make_gym, make_rsl_rl, names  # noqa: E402
from warp_spacebot.envs.registry import (
    TaskSpec,
    get_task,
    make_env,
    make_env_cfg,
    register_task,
    task_names,
)

# last: registers the space-robot tasks in the registry imported above
from warp_spacebot.envs.space_robot import (  # noqa: E402
    MissionReport,
    MissionRunner,
    SpaceRobotConfig,
    SpaceRobotEnv,
)

__all__ = [
    "BipedalWalkerEnv",
    "BipedalWalkerConfig",
    "SpaceRobotEnv",
    "SpaceRobotConfig",
    "MissionRunner",
    "MissionReport",
    "make",
    "make_gym",
    "make_rsl_rl",
    "names",
    "BatchedEnv",
    "EnvConfig",
    "FailureConfig",
    "CartPole",
    "CartPoleConfig",
    "Pendulum",
    "PendulumConfig",
    "MountainCar",
    "MountainCarConfig",
    "MountainCarContinuous",
    "MountainCarContinuousConfig",
    "GymVectorEnv",
    "RslRlVecEnv",
    "continuous_to_discrete",
    "TaskSpec",
    "get_task",
    "make_env",
    "make_env_cfg",
    "register_task",
    "task_names",
]
