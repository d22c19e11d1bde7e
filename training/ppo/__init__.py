"""PPO on rsl_rl 5.5.1 for any registered task: one typed config, one conversion, one runner.

The facade of :mod:`~warp_spacebot.training.ppo.config` (:class:`PPOConfig`,
:func:`to_rsl_rl`, :data:`TINY`, the per-task presets) and
:mod:`~warp_spacebot.training.ppo.runner` (:func:`make_runner`, :func:`learn_to`,
:func:`evaluate`, :func:`train`, :func:`main`). ``spacebot train`` and ``spacebot mission``
live in :mod:`~warp_spacebot.training.ppo.space`.
"""

from warp_spacebot.training.ppo.config import (
    TINY,
    PPOConfig,
    bipedal_walker_ppo,
    cartpole_ppo,
    cartpole_thesis_ppo,
    mountain_car_continuous_ppo,
    mountain_car_ppo,
    pendulum_ppo,
    space_robot_ppo,
    to_rsl_rl,
)
from warp_spacebot.training.ppo.runner import (
    TrainResult,
    evaluate,
    learn_to,
    main,
    make_runner,
    train,
)

__all__ = [
    "PPOConfig",
    "TrainResult",
    "TINY",
    "to_rsl_rl",
    "make_runner",
    "learn_to",
    "evaluate",
    "train",
    "main",
    "cartpole_ppo",
    "cartpole_thesis_ppo",
    "pendulum_ppo",
    "mountain_car_ppo",
    "mountain_car_continuous_ppo",
    "space_robot_ppo",
    "bipedal_walker_ppo",
]
