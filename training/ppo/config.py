"""PPO's typed config: :class:`PPOConfig`, its one conversion to rsl_rl and the presets.

* :class:`PPOConfig`: the frozen training config (runner, algorithm and model options).
* :func:`to_rsl_rl`: the one place that knows rsl_rl 5.5.1's cfg dict schema.
* :data:`TINY`: the overrides of the tiny-budget mode; ``cartpole_ppo`` ... ``bipedal_walker_ppo``:
  the per-task configs the task registry names.

ORCHID and HARL-A plug in without forking: subclass rsl_rl's ``PPO`` (or ``MLPModel``) and
pass the class (or ``"module:Class"``) as ``algorithm_class`` (``actor_class``), with their
extra constructor arguments in ``algorithm_kwargs``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from warp_spacebot.training.class_names import check_class_name
from warp_spacebot.validation import BOUNDS, check_field, is_finite_number, is_int

SCHEDULES = ("adaptive", "fixed")
NOISE_STD_TYPES = ("scalar", "log")


def _positive_int(x: Any) -> bool:
    return is_int(x) and x >= 1


def _positive_float(x: Any) -> bool:
    return is_finite_number(x, numpy_scalars=False) and x > 0


def _tuple_of(x: Any, ok: Callable[[Any], bool]) -> bool:
    return isinstance(x, tuple) and len(x) > 0 and all(map(ok, x))


#: The :class:`PPOConfig` fields checked alike, in the order checked: (fields, whether a value
#: is valid, what is allowed).
_FIELD_CHECKS: tuple[tuple[tuple[str, ...], Callable[[Any], bool], str], ...] = (
    (("clip_param", "learning_rate", "max_grad_norm", "desired_kl", "init_noise_std"),
     _positive_float, "a finite number > 0"),
    (("gamma", "lam"), lambda v: _positive_float(v) and v <= 1, "a number in (0, 1]"),
    (("value_loss_coef", "entropy_coef"), lambda v: _positive_float(v) or v == 0,
     "a finite number >= 0"),
    (("schedule",), lambda v: v in SCHEDULES, f"one of {SCHEDULES}"),
    (("noise_std_type",), lambda v: v in NOISE_STD_TYPES, f"one of {NOISE_STD_TYPES}"),
    (("actor_hidden_dims", "critic_hidden_dims"), lambda v: _tuple_of(v, _positive_int),
     "a non-empty tuple of ints >= 1"),
    (("actor_obs_groups", "critic_obs_groups"),
     lambda v: _tuple_of(v, lambda g: isinstance(g, str)),
     "a non-empty tuple of observation-group names"),
    (("seed",), is_int, "an int"),
)  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class PPOConfig:
    """Everything a PPO run needs besides the task; variants by ``dataclasses.replace``."""

    num_envs: int = 64
    """Parallel envs N (overrides the task's env config)."""

    num_steps_per_env: int = 32
    """Roll-out length per iteration [steps]; a batch is ``num_envs * num_steps_per_env``."""

    max_iterations: int = 100
    """Learning iterations of :func:`train`."""

    save_interval: int = 50
    """Checkpoint every this many iterations [iterations] (only with a log dir)."""

    seed: int = 0
    """Seeds torch (network init, action noise) and the env's RNG streams."""

    device: str = "cpu"
    """Device of the networks and the env."""

    actor_obs_groups: tuple[str, ...] = ("policy",)
    """Observation groups concatenated into the actor input."""

    critic_obs_groups: tuple[str, ...] = ("critic",)
    """Observation groups concatenated into the critic input."""

    algorithm_class: str | type = "PPO"
    """rsl_rl algorithm: a name, ``"module:Class"`` or a class (an ORCHID/HARL-A PPO subclass)."""

    algorithm_kwargs: Mapping[str, Any] = field(default_factory=dict)
    """Extra keyword arguments of ``algorithm_class`` (e.g. a design learning rate)."""

    num_learning_epochs: int = 5
    """PPO epochs over each batch."""

    num_mini_batches: int = 4
    """Mini-batches per epoch."""

    clip_param: float = 0.2
    """PPO ratio clip [-]."""

    gamma: float = 0.99
    """Discount per step [-]."""

    lam: float = 0.95
    """GAE lambda [-]."""

    value_loss_coef: float = 1.0
    """Weight of the value loss [-]."""

    entropy_coef: float = 0.01
    """Weight of the entropy bonus [-]."""

    learning_rate: float = 1e-3
    """Adam learning rate (initial value with the adaptive schedule)."""

    max_grad_norm: float = 1.0
    """Gradient-norm clip."""

    schedule: str = "adaptive"
    """``"adaptive"`` (KL-driven learning rate) or ``"fixed"``."""

    desired_kl: float = 0.01
    """Target KL of the adaptive schedule."""

    actor_class: str | type = "MLPModel"
    """rsl_rl actor model class (name, ``"module:Class"`` or class)."""

    critic_class: str | type = "MLPModel"
    """rsl_rl critic model class."""

    actor_hidden_dims: tuple[int, ...] = (64, 64)
    """Actor MLP widths."""

    critic_hidden_dims: tuple[int, ...] = (64, 64)
    """Critic MLP widths."""

    activation: str = "elu"
    """Activation of both MLPs (an rsl_rl activation name)."""

    obs_normalization: bool = True
    """Running mean/std normalisation of the network inputs."""

    init_noise_std: float = 1.0
    """Initial standard deviation of the Gaussian actions [action units]."""

    noise_std_type: str = "scalar"
    """``"scalar"`` or ``"log"`` parameterisation of the action std."""

    logger: str = "tensorboard"
    """rsl_rl log writer (used only with a log dir)."""

    check_for_nan: bool = True
    """Let rsl_rl check observations and rewards for NaN every step."""

    run_name: str = ""
    """Shown in rsl_rl's console log."""

    def __post_init__(self) -> None:
        for name in ("num_envs", "num_steps_per_env", "max_iterations", "save_interval",
                     "num_learning_epochs", "num_mini_batches"):  # fmt: skip
            check_field(self, name, _positive_int(getattr(self, name)), "an int >= 1")
            object.__setattr__(self, name, int(getattr(self, name)))  # np.int64 -> int (JSON)
        # rsl_rl's rollout storage holds num_envs x num_steps_per_env transitions at once
        most = int(BOUNDS["count"].high)
        check_field(
            self,
            "num_steps_per_env",
            self.num_envs * self.num_steps_per_env <= most,
            f"num_envs x num_steps_per_env <= {most} transitions (num_envs={self.num_envs})",
        )
        for names, ok, allowed in _FIELD_CHECKS:
            for name in names:
                check_field(self, name, ok(getattr(self, name)), allowed)
        object.__setattr__(self, "seed", int(self.seed))
        for name in ("algorithm_class", "actor_class", "critic_class"):
            # a name read from a run folder's JSON reaches rsl_rl's importer: allow-listed
            check_class_name(getattr(self, name), f"{type(self).__name__}.{name}")


def _current(cfg: PPOConfig, name: str) -> str | type:
    """The class field ``name`` of ``cfg`` as rsl_rl can import it (a moved module's stored
    name in its current spelling, :func:`~warp_spacebot.training.class_names.check_class_name`)."""
    return check_class_name(getattr(cfg, name), f"{type(cfg).__name__}.{name}")


def to_rsl_rl(cfg: PPOConfig) -> dict[str, Any]:
    """The rsl_rl 5.5.1 ``train_cfg`` dict for ``cfg`` (a fresh dict; rsl_rl mutates it)."""
    model = {"activation": cfg.activation, "obs_normalization": cfg.obs_normalization}
    return {
        "num_steps_per_env": cfg.num_steps_per_env,
        "save_interval": cfg.save_interval,
        "check_for_nan": cfg.check_for_nan,
        "logger": cfg.logger,
        "run_name": cfg.run_name,
        "obs_groups": {"actor": list(cfg.actor_obs_groups), "critic": list(cfg.critic_obs_groups)},
        "algorithm": {
            "class_name": _current(cfg, "algorithm_class"),
            "num_learning_epochs": cfg.num_learning_epochs,
            "num_mini_batches": cfg.num_mini_batches,
            "clip_param": cfg.clip_param,
            "gamma": cfg.gamma,
            "lam": cfg.lam,
            "value_loss_coef": cfg.value_loss_coef,
            "entropy_coef": cfg.entropy_coef,
            "learning_rate": cfg.learning_rate,
            "max_grad_norm": cfg.max_grad_norm,
            "schedule": cfg.schedule,
            "desired_kl": cfg.desired_kl,
            **dict(cfg.algorithm_kwargs),
        },
        "actor": {
            "class_name": _current(cfg, "actor_class"),
            "hidden_dims": list(cfg.actor_hidden_dims),
            **model,
            "distribution_cfg": {
                "class_name": "GaussianDistribution",
                "init_std": cfg.init_noise_std,
                "std_type": cfg.noise_std_type,
            },
        },
        "critic": {
            "class_name": _current(cfg, "critic_class"),
            "hidden_dims": list(cfg.critic_hidden_dims),
            **model,
        },
    }


#: Overrides of the tiny-budget mode (a smoke run of a few seconds).
TINY = {
    "num_envs": 4,
    "num_steps_per_env": 8,
    "max_iterations": 2,
    "save_interval": 1,
    "actor_hidden_dims": (16,),
    "critic_hidden_dims": (16,),
}


# ---------------------------------------------------------------------------------------------
# Per-task training configs (the registry names them "warp_spacebot.training.ppo:<name>")
# ---------------------------------------------------------------------------------------------


def cartpole_ppo() -> PPOConfig:
    """CartPole-v1 (500 steps). Measured (seed 0, one torch thread): every evaluation episode
    lasts 500 steps after 50 iterations (102k env steps, about 5 s); CartPoleContinuous-v1
    after 60."""
    return PPOConfig(num_envs=32, num_steps_per_env=64, max_iterations=80)


def cartpole_thesis_ppo() -> PPOConfig:
    """The thesis cart-pole (1000 steps, 15 deg). Measured: 1000 steps in every evaluation
    episode after 40 iterations (discrete) and 50 (continuous force)."""
    return dataclasses.replace(cartpole_ppo(), max_iterations=100, gamma=0.995)


def pendulum_ppo() -> PPOConfig:
    """Pendulum swing-up. Measured: evaluation mean return -159 after 150 iterations (1.9M env
    steps, about 40 s on one core)."""
    return PPOConfig(num_envs=64, num_steps_per_env=200, max_iterations=150, init_noise_std=0.5)


def mountain_car_ppo() -> PPOConfig:
    """MountainCar-v0: sparse reward. Not tuned or verified: plain PPO rarely finds the goal."""
    return PPOConfig(num_envs=64, num_steps_per_env=200, max_iterations=200, entropy_coef=0.02)


def mountain_car_continuous_ppo() -> PPOConfig:
    """MountainCarContinuous-v0: sparse goal bonus. Measured: plain PPO settles on doing
    nothing (return about 0, goal never reached) after 200 iterations; this config is a
    starting point, not a solution."""
    return PPOConfig(num_envs=64, num_steps_per_env=200, max_iterations=200, init_noise_std=1.0)


def space_robot_ppo() -> PPOConfig:
    """The space-robot sub-missions at their registry defaults (``spacebot train``).

    256 envs x 32 steps per iteration, 2 x 128 ELU MLPs, action std 0.3 (the commands are
    fractions of the actuator limits), no entropy bonus, the adaptive learning rate. Measured
    (``benchmarks/bench_space_learning.py`` has the table): with the start-radius curriculum
    inner-BP relocate goes from 0 to 100 % success in about 1.1 M env steps.
    """
    return PPOConfig(
        num_envs=256,
        num_steps_per_env=32,
        max_iterations=240,
        actor_hidden_dims=(128, 128),
        critic_hidden_dims=(128, 128),
        init_noise_std=0.3,
        entropy_coef=0.0,
    )


def bipedal_walker_ppo() -> PPOConfig:
    """BipedalWalker-v3 (Box2D, 1600 steps) and its HARL leg morphologies (thesis sec. 6.2.1).

    Not tuned or verified (no training run yet): rsl_rl's usual locomotion settings
    scaled to a CPU, a starting point. Batch 32 x 128 = 4096 steps per iteration, gamma 0.99,
    lambda 0.95, adaptive learning rate from 3e-4, a small entropy bonus and action std 0.5
    (the hip/knee commands live in [-1, 1]).
    """
    return PPOConfig(
        num_envs=32,
        num_steps_per_env=128,
        max_iterations=500,
        learning_rate=3e-4,
        entropy_coef=0.001,
        init_noise_std=0.5,
        actor_hidden_dims=(128, 128),
        critic_hidden_dims=(128, 128),
    )
