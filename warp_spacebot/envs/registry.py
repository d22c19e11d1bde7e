"""The one task registry: a task name -> env class, env config factory, train config factory.

Gymnasium-exact tasks keep gymnasium's names (``CartPole-v1``, ``Pendulum-v1``,
``MountainCar-v0``, ``MountainCarContinuous-v0``); the thesis variants are named configs next
to them. The train config factory is stored as ``"module:function"`` and imported only when
asked for, so this module (the env layer) never imports the training code.

Example::

    env = make("CartPole-v1", num_envs=64)              # overrides go to dataclasses.replace
    train_cfg = get_task("CartPole-v1").make_train_cfg()

:func:`make` and :func:`names` are also exported by :mod:`warp_spacebot.envs.factory` and
:mod:`warp_spacebot.envs`; ``make_env`` and ``task_names`` are their older names (aliases,
the same functions).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from warp_spacebot.envs.base import BatchedEnv, EnvConfig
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

__all__ = [
    "TaskSpec",
    "register_task",
    "get_task",
    "names",
    "make",
    "make_env_cfg",
    "task_names",
    "make_env",
]


def _resolve(ref: str | Callable[..., Any]) -> Callable[..., Any]:
    if callable(ref):
        return ref
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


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
    """One registered task.

    Attributes:
        name: Registry name.
        env_class: The :class:`BatchedEnv` subclass.
        env_cfg: Zero-argument factory of the task's env config.
        train_cfg: Zero-argument factory of its training config, or ``"module:function"``.
        description: One line for listings.
    """

    name: str
    env_class: type[BatchedEnv]
    env_cfg: Callable[[], EnvConfig]
    train_cfg: str | Callable[[], Any]
    description: str = ""

    def make_env_cfg(self, **overrides: Any) -> EnvConfig:
        """The env config with ``overrides`` applied by ``dataclasses.replace``."""
        cfg = self.env_cfg()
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


_TASKS: dict[str, TaskSpec] = {}


def register_task(
    name: str,
    env_class: type[BatchedEnv],
    env_cfg: Callable[[], EnvConfig],
    train_cfg: str | Callable[[], Any],
    description: str = "",
) -> TaskSpec:
    """Add a task; ``ValueError`` if the name is taken."""
    if name in _TASKS:
        raise ValueError(f"task name {name!r} is already registered")
    spec = TaskSpec(name, env_class, env_cfg, train_cfg, description)
    _TASKS[name] = spec
    return spec


def get_task(name: str) -> TaskSpec:
    """The registered task ``name``; ``ValueError`` listing the known names otherwise."""
    try:
        return _TASKS[name]
    except KeyError:
        raise ValueError(f"task={name!r} is not registered; allowed: {names()}") from None


def names() -> tuple[str, ...]:
    """Every registered task name, in registration order (classic control first, then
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


# ---------------------------------------------------------------------------------------------
# Classic-control tasks
# ---------------------------------------------------------------------------------------------

_PPO = "warp_spacebot.training.ppo"
_THESIS_THETA = 15 * 2 * math.pi / 360  # sec. 5.2.1: "remains above the cart (+-15 deg)"


def cartpole_thesis_config() -> CartPoleConfig:
    """ORCHID's cart-pole (sec. 5.2.1): +1 while within 15 deg, at most 1000 steps."""
    return CartPoleConfig(
        max_episode_steps=1000, theta_threshold=_THESIS_THETA, upright_reward_only=True
    )


def cartpole_continuous_thesis_config() -> CartPoleConfig:
    """The thesis cart-pole with a continuous force in [-10, 10] N (PID, Gaussian PPO)."""
    return dataclasses.replace(cartpole_thesis_config(), continuous=True)


def cartpole_same_material_thesis_config() -> CartPoleConfig:
    """HARL-A's cart-pole (sec. 6.2.1): pole mass proportional to length, designs in [0.5, 10].

    Every reset draws the cart mass and the pole length uniformly in [0.5, 10) (table 6.1,
    "Cart, Pole"); for the pole-only experiment pass ``design_low=(1.0, 0.5)`` and
    ``design_high=(1.0, 10.0)``; to choose designs yourself (an adversary), pass
    ``design_low=None, design_high=None`` and give ``reset(design=...)``.
    """
    return dataclasses.replace(
        cartpole_thesis_config(),
        pole_mass_model="same_material",
        design_low=(0.5, 0.5),
        design_high=(10.0, 10.0),
    )


for _name, _cls, _cfg, _train, _doc in (
    ("CartPole-v1", CartPole, CartPoleConfig, "cartpole_ppo", "gymnasium CartPole-v1"),
    (
        "CartPoleContinuous-v1",
        CartPole,
        lambda: CartPoleConfig(continuous=True),
        "cartpole_ppo",
        "CartPole-v1 with a continuous force in [-10, 10] N",
    ),
    (
        "CartPole-Thesis-v0",
        CartPole,
        cartpole_thesis_config,
        "cartpole_thesis_ppo",
        "thesis sec. 5.2.1: +1 within 15 deg, 1000 steps",
    ),
    (
        "CartPoleContinuous-Thesis-v0",
        CartPole,
        cartpole_continuous_thesis_config,
        "cartpole_thesis_ppo",
        "thesis sec. 5.2.1 with a continuous force",
    ),
    (
        "CartPoleSameMaterial-Thesis-v0",
        CartPole,
        cartpole_same_material_thesis_config,
        "cartpole_thesis_ppo",
        "thesis sec. 6.2.1: pole mass ~ length, cart mass and pole length in [0.5, 10]",
    ),
    ("Pendulum-v1", Pendulum, PendulumConfig, "pendulum_ppo", "gymnasium Pendulum-v1"),
    (
        "MountainCar-v0",
        MountainCar,
        MountainCarConfig,
        "mountain_car_ppo",
        "gymnasium MountainCar-v0",
    ),
    (
        "MountainCarContinuous-v0",
        MountainCarContinuous,
        MountainCarContinuousConfig,
        "mountain_car_continuous_ppo",
        "gymnasium MountainCarContinuous-v0",
    ),
):
    register_task(_name, _cls, _cfg, f"{_PPO}:{_train}", _doc)
del _name, _cls, _cfg, _train, _doc
