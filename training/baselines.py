"""ORCHID's baselines (thesis sec. 5.2.2): design search with a PPO inner loop.

Every trial fixes one design, trains PPO on it from scratch (the package's
:func:`~warp_spacebot.training.ppo.make_runner`) and scores it by the deterministic policy's
mean evaluation return on that design. Three outer loops over the :class:`DesignSpace`:

* ``grid``: every point of a per-entry grid (``points`` per entry, inside the bounds);
* ``random``: ``trials`` designs drawn uniformly inside the bounds;
* ``cmaes``: CMA-ES (the ``cma`` package) over the design, ``trials`` evaluations in
  generations of ``popsize``, in coordinates normalised to the search box.

Entries without a finite upper bound are searched up to ``unbounded_high`` (the thesis capped
its baselines at 40, sec. 5.2.4). Each finished trial is written to
``out_dir/trials/<index>.json``; a rerun with the same ``out_dir`` skips those (resumable).
Trials run one after the other in this process (the thesis's parallel inner runs, Ray or
local processes, are not implemented yet).

Design entry names must be fields of the task's env config (``cart_mass``, ``pole_length``,
``mass``, ``length``, ``car_mass`` for the classic tasks): a trial's design is an env config
override, so it is every env's design from the first reset.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import itertools
import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from warp_spacebot.envs.registry import get_task
from warp_spacebot.io import write_json
from warp_spacebot.training.design_space import DesignSpace, design_space_for
from warp_spacebot.training.ppo import PPOConfig, evaluate, make_runner

__all__ = ["METHODS", "BaselineConfig", "search_box", "run_trial", "run_baseline", "run_cli"]

METHODS = ("grid", "random", "cmaes")


@dataclass(frozen=True, kw_only=True)
class BaselineConfig:
    """One baseline search; variants by ``dataclasses.replace``."""

    task: str = "CartPole-Thesis-v0"
    """Registered task name."""

    method: str = "random"
    """``"grid"``, ``"random"`` or ``"cmaes"``."""

    ppo: PPOConfig | None = None
    """Inner-loop PPO (``None``: the task's training config)."""

    inner_iterations: int = 40
    """PPO iterations per trial (thesis: 1e6 env steps per trial)."""

    trials: int = 20
    """Designs evaluated by ``random`` and ``cmaes`` (thesis: 20)."""

    points: int = 4
    """Grid points per design entry (``grid``: ``points ** D`` trials)."""

    popsize: int = 4
    """CMA-ES population per generation."""

    sigma0: float = 0.25
    """CMA-ES initial step size in normalised coordinates (box = [0, 1]^D)."""

    unbounded_high: float = 40.0
    """Upper end of the search box for entries without a finite upper bound."""

    eval_envs: int = 16
    """Evaluation episodes per trial."""

    seed: int = 0
    """Seeds the outer loop; trial ``i`` trains with PPO seed ``seed + i``."""

    design_space: DesignSpace | None = None
    """Searched entries (``None``: the task's ORCHID design space)."""

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"BaselineConfig.method={self.method!r}; allowed: {METHODS}")
        for name in ("inner_iterations", "trials", "points", "popsize", "eval_envs"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"BaselineConfig.{name}={v!r}; allowed: an int >= 1")


def search_box(space: DesignSpace, unbounded_high: float) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` ``(D,)`` of the searched box [entry units]."""
    low = np.array([e.low for e in space.entries], float)
    high = np.array([e.high if math.isfinite(e.high) else unbounded_high
                     for e in space.entries], float)
    if not np.isfinite(low).all() or not (high > low).all():
        raise ValueError(f"need finite low < high for every searched entry, got {low}, {high}")
    return low, high


def run_trial(cfg: BaselineConfig, design: Sequence[float], index: int) -> dict[str, Any]:
    """Train PPO on one design and evaluate it.

    Returns:
        ``{"index", "design" {name: value}, "mean_return", "mean_length", "seconds",
        "env_steps"}``.
    """
    space = cfg.design_space or design_space_for(cfg.task)
    spec = get_task(cfg.task)
    ppo = dataclasses.replace(cfg.ppo or spec.make_train_cfg(), seed=cfg.seed + index)
    overrides = {e.name: float(v) for e, v in zip(space.entries, design)}
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints every iteration
        runner = make_runner(cfg.task, ppo, env_overrides=overrides)
        runner.learn(num_learning_iterations=cfg.inner_iterations)
    seconds = time.perf_counter() - t0
    eval_env = spec.make_env(num_envs=cfg.eval_envs, seed=ppo.seed + 1, device=ppo.device,
                             **overrides)
    metrics = evaluate(runner.get_inference_policy(), eval_env)
    return {
        "index": index, "design": overrides, "mean_return": metrics["mean_return"],
        "mean_length": metrics["mean_length"], "seconds": seconds,
        "env_steps": cfg.inner_iterations * ppo.num_envs * ppo.num_steps_per_env,
    }


def _cached(out_dir: str | None, index: int) -> dict[str, Any] | None:
    if out_dir is None:
        return None
    path = os.path.join(out_dir, "trials", f"{index:04d}.json")
    if os.path.isfile(path):
        with open(path) as f:
            return json.load(f)
    return None


def _trial(cfg: BaselineConfig, design, index: int, out_dir: str | None) -> dict[str, Any]:
    done = _cached(out_dir, index)
    if done is not None:
        return done
    result = run_trial(cfg, design, index)
    if out_dir is not None:
        write_json(os.path.join(out_dir, "trials", f"{index:04d}.json"), result)
    return result


def run_baseline(cfg: BaselineConfig, out_dir: str | None = None) -> dict[str, Any]:
    """Run the search; with ``out_dir`` write per-trial JSON (resumable) and ``report.json``.

    Returns:
        ``{"task", "method", "trials" [per-trial dicts], "best" (the highest mean return),
        "seconds" (sum of the inner runs), "env_steps" (sum)}``.
    """
    space = cfg.design_space or design_space_for(cfg.task)
    low, high = search_box(space, cfg.unbounded_high)
    rng = np.random.default_rng(cfg.seed)
    results: list[dict[str, Any]] = []
    if cfg.method == "grid":
        # interior points: the bounds themselves are excluded (open design box)
        axes = [lo + (hi - lo) * (np.arange(cfg.points) + 0.5) / cfg.points
                for lo, hi in zip(low, high)]
        for i, d in enumerate(itertools.product(*axes)):
            results.append(_trial(cfg, d, i, out_dir))
    elif cfg.method == "random":
        for i in range(cfg.trials):
            results.append(_trial(cfg, rng.uniform(low, high), i, out_dir))
    else:
        import cma

        es = cma.CMAEvolutionStrategy(
            [0.5] * len(low), cfg.sigma0,
            {"bounds": [0.0, 1.0], "popsize": cfg.popsize, "seed": cfg.seed + 1,
             "verbose": -9},
        )
        i = 0
        while i < cfg.trials:
            xs = es.ask()[: cfg.trials - i]
            scores = []
            for x in xs:
                r = _trial(cfg, low + (high - low) * np.asarray(x), i, out_dir)
                results.append(r)
                scores.append(-r["mean_return"])  # cma minimises
                i += 1
            if len(xs) == cfg.popsize:
                es.tell(xs, scores)
    best = max(results, key=lambda r: r["mean_return"])
    report = {
        "task": cfg.task, "method": cfg.method, "trials": results, "best": best,
        "seconds": sum(r["seconds"] for r in results),
        "env_steps": sum(r["env_steps"] for r in results),
    }
    if out_dir is not None:
        write_json(os.path.join(out_dir, "report.json"), report)
    return report


def run_cli(args) -> int:
    """``spacebot baselines`` from parsed arguments (options in ``orchid_cli``)."""
    torch.set_num_threads(1)
    cfg = BaselineConfig(task=args.task, method=args.method, trials=args.trials,
                         inner_iterations=args.inner_iterations, points=args.points,
                         seed=args.seed)
    out = os.path.join(args.out, f"{args.task}_{args.method}_s{args.seed}")
    report = run_baseline(cfg, out_dir=out)
    best = report["best"]
    design = ", ".join(f"{k} {v:.3f}" for k, v in best["design"].items())
    print(f"{args.method} on {args.task}: {len(report['trials'])} trials, "
          f"{report['env_steps']} env steps, {report['seconds']:.1f} s; best design {design} "
          f"(mean return {best['mean_return']:.1f}); report in {out}")
    return 0
