"""PPO's runner: env from the task registry -> rsl_rl ``OnPolicyRunner``, evaluation, training.

* :func:`make_runner`: env from the task registry -> :class:`~warp_spacebot.envs.RslRlVecEnv`
  -> ``OnPolicyRunner`` (:class:`~warp_spacebot.training.checkpoint.CheckpointRunner`: atomic,
  weights-only checkpoints), resumable from its log dir.
* :func:`learn_to`: learn up to a total iteration count (a resumed runner has some done).
* :func:`evaluate`: deterministic roll-out of a policy, one episode per env.
* :func:`train` / :func:`main`: the entrypoint, with a tiny-budget mode for tests
  (``python -m warp_spacebot.training.ppo``).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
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
from warp_spacebot.training.ppo.config import TINY, PPOConfig, to_rsl_rl
from warp_spacebot.training.rsl_compat import update_on_threads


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
