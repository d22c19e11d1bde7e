"""PPO on rsl_rl 5.5.1 for any registered task: one typed config, one conversion, one runner.

* :class:`PPOConfig`: the frozen training config (runner, algorithm and model options).
* :func:`to_rsl_rl`: the one place that knows rsl_rl's cfg dict schema.
* :func:`make_runner`: env from the task registry -> :class:`~warp_spacebot.envs.RslRlVecEnv`
  -> ``OnPolicyRunner`` (:class:`~warp_spacebot.training.checkpoint.CheckpointRunner`: atomic,
  weights-only checkpoints), resumable from its log dir.
* :func:`evaluate`: deterministic roll-out of a policy, one episode per env.
* :func:`train` / :func:`main`: the entrypoint, with a tiny-budget mode for tests.

ORCHID and HARL-A plug in without forking: subclass rsl_rl's ``PPO`` (or ``MLPModel``) and
pass the class (or ``"module:Class"``) as ``algorithm_class`` (``actor_class``), with their
extra constructor arguments in ``algorithm_kwargs``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict

from warp_spacebot.config_io import to_jsonable
from warp_spacebot.envs.adapters import RslRlVecEnv
from warp_spacebot.envs.base import BatchedEnv
from warp_spacebot.envs.registry import get_task
from warp_spacebot.envs.rollout import rollout, rsl_rl_policy
from warp_spacebot.training.checkpoint import (
    CheckpointRunner,
    check_run_config,
    resume_runner,
    write_run_config,
)
from warp_spacebot.training.class_names import check_class_name
from warp_spacebot.training.rsl_compat import update_on_threads
from warp_spacebot.validation import BOUNDS, check_field, is_finite_number, is_int

__all__ = [
    "PPOConfig",
    "TrainResult",
    "to_rsl_rl",
    "jsonable",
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

SCHEDULES = ("adaptive", "fixed")
NOISE_STD_TYPES = ("scalar", "log")


def _positive_int(x: Any) -> bool:
    return is_int(x) and x >= 1


def _positive_float(x: Any) -> bool:
    return is_finite_number(x, numpy_scalars=False) and x > 0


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
        for name in ("clip_param", "learning_rate", "max_grad_norm", "desired_kl",
                     "init_noise_std"):  # fmt: skip
            check_field(self, name, _positive_float(getattr(self, name)), "a finite number > 0")
        for name in ("gamma", "lam"):
            v = getattr(self, name)
            check_field(self, name, _positive_float(v) and v <= 1, "a number in (0, 1]")
        for name in ("value_loss_coef", "entropy_coef"):
            v = getattr(self, name)
            check_field(self, name, _positive_float(v) or v == 0, "a finite number >= 0")
        check_field(self, "schedule", self.schedule in SCHEDULES, f"one of {SCHEDULES}")
        ok = self.noise_std_type in NOISE_STD_TYPES
        check_field(self, "noise_std_type", ok, f"one of {NOISE_STD_TYPES}")
        for name in ("actor_hidden_dims", "critic_hidden_dims"):
            v = getattr(self, name)
            check_field(
                self,
                name,
                isinstance(v, tuple) and len(v) > 0 and all(map(_positive_int, v)),
                "a non-empty tuple of ints >= 1",
            )
        for name in ("actor_obs_groups", "critic_obs_groups"):
            v = getattr(self, name)
            check_field(
                self,
                name,
                isinstance(v, tuple) and len(v) > 0 and all(isinstance(g, str) for g in v),
                "a non-empty tuple of observation-group names",
            )
        check_field(self, "seed", is_int(self.seed), "an int")
        object.__setattr__(self, "seed", int(self.seed))
        for name in ("algorithm_class", "actor_class", "critic_class"):
            # a name read from a run folder's JSON reaches rsl_rl's importer: allow-listed
            check_class_name(getattr(self, name), f"{type(self).__name__}.{name}")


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
            "class_name": cfg.algorithm_class,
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
            "class_name": cfg.actor_class,
            "hidden_dims": list(cfg.actor_hidden_dims),
            **model,
            "distribution_cfg": {
                "class_name": "GaussianDistribution",
                "init_std": cfg.init_noise_std,
                "std_type": cfg.noise_std_type,
            },
        },
        "critic": {
            "class_name": cfg.critic_class,
            "hidden_dims": list(cfg.critic_hidden_dims),
            **model,
        },
    }


#: A JSON-ready copy of a config (:func:`warp_spacebot.config_io.to_jsonable`, kept here by
#: its older name).
jsonable = to_jsonable


def make_runner(
    task: str,
    cfg: PPOConfig | None = None,
    *,
    log_dir: str | None = None,
    env_overrides: Mapping[str, Any] | None = None,
    resume: bool = False,
    on_iteration: Callable[[int], None] | None = None,
    runner_class: type[OnPolicyRunner] = CheckpointRunner,
    update_threads: int | None = None,
) -> OnPolicyRunner:
    """Build a runner on ``task`` (a registry name); ``runner.env`` is the adapter.

    Args:
        task: Registered task name.
        cfg: Training config; default: the task's own (``get_task(task).make_train_cfg()``).
        log_dir: rsl_rl log and checkpoint folder; the resolved configs are written there as
            ``config.json``. ``None``: no logs, no checkpoints.
        env_overrides: Extra env config fields (``num_envs``, ``seed`` and ``device`` come
            from ``cfg``).
        resume: Load the newest intact ``model_<it>.pt`` of ``log_dir`` (its next ``learn``
            continues after it; ``runner.resumed_iterations`` says how many were done). The
            folder's ``config.json`` must hold the same config.
        on_iteration: Called with each learning iteration's index (progress bars).
        runner_class: :class:`~warp_spacebot.training.checkpoint.CheckpointRunner` or a
            subclass of it (``resume`` and ``on_iteration`` need one), or another
            ``OnPolicyRunner`` subclass.
        update_threads: Torch threads of the PPO update only
            (:func:`~warp_spacebot.training.rsl_compat.update_on_threads`; the rollout keeps
            the caller's); ``None``: the caller's for both. Not part of the run's config: it
            changes the speed, not the algorithm.

    Raises:
        ConfigMismatchError: ``resume`` and ``log_dir`` holds a run of another config.
    """
    spec = get_task(task)
    cfg = spec.make_train_cfg() if cfg is None else cfg
    own = {"num_envs": cfg.num_envs, "seed": cfg.seed, "device": cfg.device}
    env_cfg = spec.make_env_cfg(**{**own, **(env_overrides or {})})
    config = {"task": task, "train": to_jsonable(cfg), "env": to_jsonable(env_cfg)}
    resumable = resume and log_dir is not None and check_run_config(log_dir, config)
    torch.manual_seed(cfg.seed)
    env = RslRlVecEnv(spec.env_class(env_cfg))
    if log_dir is not None:
        os.makedirs(log_dir, exist_ok=True)
        write_run_config(log_dir, config)
    safe = issubclass(runner_class, CheckpointRunner)
    if not safe and (resume or on_iteration is not None):
        raise TypeError(
            f"runner_class={runner_class.__name__} is not a CheckpointRunner; "
            "resume and on_iteration need one"
        )
    kw = {"on_iteration": on_iteration} if safe else {}
    runner = runner_class(env, to_rsl_rl(cfg), log_dir=log_dir, device=cfg.device, **kw)
    runner.resumed_iterations = resume_runner(runner, log_dir) if resumable else 0
    if update_threads is not None:
        update_on_threads(runner, update_threads)
    return runner


def learn_to(runner: OnPolicyRunner, iterations: int) -> int:
    """Learn until ``iterations`` are done in all (a resumed runner has some already).

    Returns:
        The iterations learned by this call.
    """
    todo = iterations - int(getattr(runner, "resumed_iterations", 0))
    if todo > 0:
        runner.learn(num_learning_iterations=todo)
    return max(todo, 0)


@torch.inference_mode()
def evaluate(
    policy: Callable[[TensorDict], torch.Tensor], env: BatchedEnv, max_steps: int | None = None
) -> dict[str, float]:
    """Roll ``policy`` out from a fresh reset of every env, one episode each.

    Args:
        policy: TensorDict of observation groups -> ``(N, A)`` actions (e.g. rsl_rl's
            inference policy); ``Discrete`` envs get
            :func:`~warp_spacebot.envs.adapters.continuous_to_discrete`.
        env: The native env (reset here; its designs and failure masks are kept or redrawn
            as its config says).
        max_steps: Roll-out cap [steps]; default the env's episode length.

    Returns:
        ``mean_return``, ``mean_length``, ``min_length`` over the N episodes (an episode still
        running at ``max_steps`` counts with its length so far): float32 sums and means of the
        per-episode records of :func:`warp_spacebot.envs.rollout.rollout`.
    """
    records = rollout(
        env, rsl_rl_policy(policy, env), max_steps=max_steps or None, return_dtype=torch.float32
    )
    ret = torch.tensor([r.episode_return for r in records], dtype=torch.float32)
    length = torch.tensor([r.length for r in records], dtype=torch.float32)
    return {
        "mean_return": float(ret.mean()),
        "mean_length": float(length.mean()),
        "min_length": float(length.min()),
    }


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` returns.

    Attributes:
        runner: The trained ``OnPolicyRunner``.
        metrics: :func:`evaluate` on fresh envs after training.
        iterations: Learning iterations run.
        seconds: Wall time of ``learn`` [s].
        env_steps: Environment steps collected.
    """

    runner: OnPolicyRunner
    metrics: dict[str, float]
    iterations: int
    seconds: float
    env_steps: int


#: Overrides of the tiny-budget mode (a smoke run of a few seconds).
TINY = {
    "num_envs": 4,
    "num_steps_per_env": 8,
    "max_iterations": 2,
    "save_interval": 1,
    "actor_hidden_dims": (16,),
    "critic_hidden_dims": (16,),
}


def train(
    task: str,
    cfg: PPOConfig | None = None,
    *,
    iterations: int | None = None,
    log_dir: str | None = None,
    tiny: bool = False,
    eval_envs: int = 16,
    eval_every: int | None = None,
    target_length: float | None = None,
) -> TrainResult:
    """Train PPO on ``task`` and evaluate the deterministic policy.

    Args:
        task: Registered task name.
        cfg: Training config (default: the task's).
        iterations: Most learning iterations (default ``cfg.max_iterations``).
        log_dir: rsl_rl logs, checkpoints and ``config.json``; ``None`` for none.
        tiny: Apply :data:`TINY` (a seconds-long smoke run).
        eval_envs: Envs (episodes) per evaluation.
        eval_every: Evaluate every this many iterations (default: only at the end).
        target_length: Stop early once every evaluation episode lasts at least this many
            steps (e.g. the task's maximum episode length).
    """
    spec = get_task(task)
    cfg = spec.make_train_cfg() if cfg is None else cfg
    if tiny:
        cfg = dataclasses.replace(cfg, **TINY)
    iterations = cfg.max_iterations if iterations is None else iterations
    runner = make_runner(task, cfg, log_dir=log_dir)
    eval_env = spec.make_env(num_envs=eval_envs, seed=cfg.seed + 1, device=cfg.device)
    done, seconds = 0, 0.0
    while done < iterations:
        chunk = iterations - done if eval_every is None else min(eval_every, iterations - done)
        t0 = time.perf_counter()
        runner.learn(num_learning_iterations=chunk)
        seconds += time.perf_counter() - t0
        done += chunk
        metrics = evaluate(runner.get_inference_policy(), eval_env)
        if target_length is not None and metrics["min_length"] >= target_length:
            break
    steps = done * cfg.num_envs * cfg.num_steps_per_env
    return TrainResult(runner, metrics, done, seconds, steps)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m warp_spacebot.training.ppo --task CartPole-v1 [--tiny]``."""
    p = argparse.ArgumentParser(description="PPO (rsl_rl) on a warp-spacebot task.")
    p.add_argument("--task", default="CartPole-v1", help="registered task name")
    p.add_argument("--iterations", type=int, default=None, help="learning iterations")
    p.add_argument("--seed", type=int, default=None, help="seed (default: the task config's)")
    p.add_argument("--log-dir", default=None, help="rsl_rl logs and checkpoints")
    p.add_argument("--tiny", action="store_true", help="a seconds-long smoke run")
    args = p.parse_args(argv)
    cfg = get_task(args.task).make_train_cfg()
    if args.seed is not None:
        cfg = dataclasses.replace(cfg, seed=args.seed)
    res = train(args.task, cfg, iterations=args.iterations, log_dir=args.log_dir, tiny=args.tiny)
    m = res.metrics
    print(
        f"{args.task}: {res.iterations} iterations, {res.env_steps} env steps, "
        f"{res.seconds:.1f} s; eval mean return {m['mean_return']:.1f}, "
        f"mean length {m['mean_length']:.1f}, min length {m['min_length']:.0f}"
    )
    return 0


# ---------------------------------------------------------------------------------------------
# Per-task training configs (referenced by the registry as "warp_spacebot.training.ppo:<name>")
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


if __name__ == "__main__":
    sys.exit(main())
