"""ORCHID's runner: the rsl_rl train cfg, the runner on a design env, and the training entry.

:func:`rsl_rl_cfg` turns an :class:`~warp_spacebot.training.orchid.config.OrchidConfig` into
rsl_rl's dict (:class:`~warp_spacebot.training.orchid.algorithm.OrchidPPO` through
``class_name``); :func:`make_orchid_runner` builds the checkpointing runner on a
:class:`~warp_spacebot.training.orchid.env.DesignVecEnv`; :func:`train_orchid` trains,
resumes, evaluates and writes the run folder (config, logs, checkpoints, design trajectory
figure, JSON + Markdown report).
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass
from typing import Any

import torch
from rsl_rl.runners import OnPolicyRunner

from warp_spacebot.config_io import to_jsonable
from warp_spacebot.envs.registry import get_task
from warp_spacebot.io import write_json, write_text
from warp_spacebot.training.checkpoint import (
    CheckpointRunner,
    check_run_config,
    resume_runner,
    write_run_config,
)
from warp_spacebot.training.orchid.algorithm import OrchidPPO
from warp_spacebot.training.orchid.config import OrchidConfig
from warp_spacebot.training.orchid.env import DesignVecEnv
from warp_spacebot.training.orchid.pid_policy import (
    PIDController,
    evaluate_controller,
    pid_spec_for,
)
from warp_spacebot.training.orchid.report import (
    critic_label,
    design_step_label,
    plot_design_trajectory,
    report_markdown,
)
from warp_spacebot.training.ppo import to_rsl_rl

__all__ = ["OrchidResult", "make_orchid_runner", "rsl_rl_cfg", "run_config", "train_orchid"]


def rsl_rl_cfg(cfg: OrchidConfig) -> dict[str, Any]:
    """The rsl_rl train cfg: :func:`~warp_spacebot.training.ppo.to_rsl_rl` with OrchidPPO
    (and, for ``controller="pid"``, the PID actor on its observation groups)."""
    base = cfg.ppo
    if cfg.controller == "pid":
        base = dataclasses.replace(
            base,
            actor_class=PIDController,
            actor_obs_groups=("policy", "pid_gains", "pid_integral"),
        )
    ppo = dataclasses.replace(
        base,
        algorithm_class=OrchidPPO,
        algorithm_kwargs={**dict(cfg.ppo.algorithm_kwargs), **cfg.design_kwargs()},
    )
    out = to_rsl_rl(ppo)
    if cfg.controller == "pid":
        out["actor"]["pid_task"] = pid_spec_for(get_task(cfg.task).env_class)[0]
    return out


def run_config(cfg: OrchidConfig) -> dict[str, Any]:
    """The run's resolved config as written to ``config.json`` (and compared on resume):
    ``{"task", "orchid", "design_space", "env"}``."""
    env_cfg = cfg.env_cfg()
    return {
        "task": cfg.task,
        "orchid": to_jsonable(cfg),
        "design_space": to_jsonable(cfg.resolved_design_space()),
        "env": to_jsonable(env_cfg),
    }


def make_orchid_runner(cfg: OrchidConfig, *, log_dir: str | None = None) -> OnPolicyRunner:
    """A runner (:class:`~warp_spacebot.training.checkpoint.CheckpointRunner`: atomic,
    weights-only checkpoints) with :class:`OrchidPPO` on a :class:`DesignVecEnv` of
    ``cfg.task``.

    Writes the resolved config (:func:`run_config`) to ``log_dir/config.json`` when
    ``log_dir`` is given.
    """
    spec = get_task(cfg.task)
    p = cfg.ppo
    env_cfg = cfg.env_cfg()
    space = cfg.resolved_design_space()
    torch.manual_seed(p.seed)
    pid = pid_spec_for(spec.env_class)[1] if cfg.controller == "pid" else None
    env = DesignVecEnv(spec.env_class(env_cfg), space, seed=p.seed, pid=pid)
    train_cfg = rsl_rl_cfg(cfg)
    if log_dir is not None:
        os.makedirs(log_dir, exist_ok=True)
        write_run_config(log_dir, run_config(cfg))
    return CheckpointRunner(env, train_cfg, log_dir=log_dir, device=p.device)


@dataclass(frozen=True)
class OrchidResult:
    """What :func:`train_orchid` returns.

    Attributes:
        runner: The trained runner (``runner.alg`` is the :class:`OrchidPPO`).
        design: Final design ``{name: value}`` (the distribution mean, bounded).
        design_std: Final design std ``{name: value}`` [entry units].
        history: Per-iteration ``{"mean", "std", "J_v", "J_vd", "episodes", "grad_J_v",
            "grad_dynamics", "grad_observation", "grad_critic_design", "grad_J_vd"}`` (the
            gradient decomposition of :meth:`OrchidPPO.design_gradients`).
        metrics: :func:`~warp_spacebot.training.ppo.evaluate` with the final design.
        seconds: Training time of all ``iterations`` [s] (collection + update of each
            iteration, as rsl_rl times them; a resumed run counts the iterations of the
            interrupted call that its checkpoint holds, not the ones it redoes).
        env_steps: Environment steps of all ``iterations`` (the same span as ``seconds``).
        resumed_iterations: Iterations loaded from a checkpoint (0 for a fresh run).
    """

    runner: OnPolicyRunner
    design: dict[str, float]
    design_std: dict[str, float]
    history: list[dict[str, Any]]
    metrics: dict[str, float]
    seconds: float
    env_steps: int
    resumed_iterations: int = 0


def train_orchid(
    cfg: OrchidConfig,
    *,
    iterations: int | None = None,
    out_dir: str | None = None,
    preset: str = "",
    eval_envs: int = 16,
    resume: bool = True,
) -> OrchidResult:
    """Train ORCHID and evaluate the deterministic policy on the final design.

    With ``out_dir``: ``config.json`` (resolved), rsl_rl tensorboard logs and checkpoints
    ``model_<it>.pt`` (design distribution and optimiser included), ``design_trajectory.png``,
    ``report.json`` and ``report.md``. With ``resume`` and an ``out_dir`` that holds
    checkpoints of the same config, training continues from the newest intact one (a truncated
    or corrupt newer file is skipped with a warning; actor, critic, their optimiser, the design
    distribution, its optimiser and trajectory, the training clock, every RNG stream, the envs'
    buffers and ORCHID's running episodes) up to ``iterations`` in all: a resumed seed ends
    bit-identical to the uninterrupted run. ``seconds`` and ``env_steps`` both span all
    ``iterations`` (the report's ``env_steps_per_s`` is their ratio; ``seconds_this_call``
    is this call's share).

    Args:
        cfg: The run's config.
        iterations: Learning iterations (default ``cfg.ppo.max_iterations``).
        out_dir: Output folder, or ``None`` for nothing on disk.
        preset: Preset name, recorded in the report.
        eval_envs: Episodes of the final evaluation.
        resume: Continue from the checkpoints in ``out_dir`` (see above).

    Raises:
        ConfigMismatchError: ``resume`` and ``out_dir`` holds the checkpoints of another
            config (a ``ValueError``).
        ValueError: ``iterations`` < 1.
    """
    iterations = cfg.ppo.max_iterations if iterations is None else iterations
    if not (isinstance(iterations, int) and not isinstance(iterations, bool) and iterations >= 1):
        raise ValueError(f"iterations={iterations!r} is invalid; allowed: an int >= 1")
    resumable = resume and out_dir is not None and check_run_config(out_dir, run_config(cfg))
    runner = make_orchid_runner(cfg, log_dir=out_dir)
    alg: OrchidPPO = runner.alg
    names = alg.design_dist.space.names
    initial = dict(zip(names, alg.design_dist.design().tolist()))
    done = resume_runner(runner, out_dir) if resumable else 0
    t0 = time.perf_counter()
    if iterations > done:
        runner.learn(num_learning_iterations=iterations - done)
    this_call = time.perf_counter() - t0
    seconds = runner.train_seconds
    with torch.no_grad():
        design = alg.design_dist.design()
        design_std = alg.design_dist.design_std()
    spec = get_task(cfg.task)
    eval_env = spec.make_env(
        num_envs=eval_envs,
        seed=cfg.ppo.seed + 1,
        device=cfg.ppo.device,
        design_low=None,
        design_high=None,
        **dict(cfg.env_overrides),
    )
    full = alg.env.space.full_design(
        design.unsqueeze(0), alg.env.default_design, eval_env.design_names
    )[0]
    eval_env.set_design(full)
    metrics = evaluate_controller(runner.get_inference_policy(), eval_env)  # PID: with I
    steps = iterations * cfg.ppo.num_envs * cfg.ppo.num_steps_per_env
    result = OrchidResult(
        runner,
        dict(zip(names, design.tolist())),
        dict(zip(names, design_std.tolist())),
        list(alg.design_history),
        metrics,
        seconds,
        steps,
        done,
    )
    if out_dir is not None:
        plot_design_trajectory(
            result.history,
            names,
            os.path.join(out_dir, "design_trajectory.png"),
            title=f"ORCHID {cfg.task}, k = {cfg.horizon}",
        )
        report = {
            "task": cfg.task,
            "controller": cfg.controller,
            "preset": preset,
            "horizon": cfg.horizon,
            "critic": critic_label(cfg),
            "design_step": design_step_label(cfg),
            "direct_samples": cfg.direct_samples,
            "seed": cfg.ppo.seed,
            "iterations": iterations,
            "env_steps": steps,
            "seconds": seconds,
            "env_steps_per_s": steps / max(seconds, 1e-9),
            "resumed_iterations": done,
            "seconds_this_call": this_call,
            "initial_design": initial,
            "design": result.design,
            "design_std": result.design_std,
            "metrics": metrics,
            "history": result.history,
        }
        write_json(os.path.join(out_dir, "report.json"), report)
        write_text(os.path.join(out_dir, "report.md"), report_markdown(report))
    return result
