"""``make_gym`` and ``make_rsl_rl``: a task of the one task registry
(:mod:`warp_spacebot.envs.registry`, which defines ``make`` and ``names``) behind the gymnasium
or the rsl_rl adapter, for every task, classic and space robot.

Example::

    from warp_spacebot import envs
    env = envs.make("space-robot/inner-bp/grasp", num_envs=256, nm=6)   # native env
    vec = envs.make_rsl_rl("CartPole-v1", num_envs=64)                   # rsl_rl VecEnv
    gym_env = envs.make_gym("space-robot/pm/relocate", num_envs=8)       # gymnasium VectorEnv

Overrides are fields of the task's env config (``dataclasses.replace``); an unknown field
raises ``ValueError`` listing the allowed ones. For the space robot, ``nm`` (joint count) and
``design`` (a :class:`~warp_spacebot.design.RobotDesign`) are such fields.
"""

from __future__ import annotations

from typing import Any

from gymnasium.vector import AutoresetMode

from warp_spacebot.envs.adapters import GymVectorEnv, RslRlVecEnv
from warp_spacebot.envs.registry import make

__all__ = ["make_gym", "make_rsl_rl"]


def make_gym(
    name: str,
    num_envs: int | None = None,
    device: str | None = None,
    *,
    autoreset_mode: AutoresetMode = AutoresetMode.NEXT_STEP,
    **overrides: Any,
) -> GymVectorEnv:
    """Task ``name`` as a ``gymnasium.vector.VectorEnv`` (autoreset mode in its metadata)."""
    return GymVectorEnv(make(name, num_envs, device, **overrides), autoreset_mode=autoreset_mode)


def make_rsl_rl(
    name: str, num_envs: int | None = None, device: str | None = None, **overrides: Any
) -> RslRlVecEnv:
    """Task ``name`` as an ``rsl_rl.env.VecEnv`` (TensorDict groups, dones, time_outs)."""
    return RslRlVecEnv(make(name, num_envs, device, **overrides))
