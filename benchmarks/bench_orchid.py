"""ORCHID benchmark: wall time and env-steps/s of ORCHID against plain PPO (issue 7).

Both train the same task with the same :class:`~warp_spacebot.training.ppo.PPOConfig`
(envs, steps per iteration, epochs, networks, seed) for the same number of iterations; PPO
through :func:`~warp_spacebot.training.ppo.make_runner`, ORCHID through
:func:`~warp_spacebot.training.orchid.make_orchid_runner` at gradient horizons k = 1 and 3.
Rows: ``seconds`` (``runner.learn`` wall time), ``env_steps_per_s``, ``design_seconds`` (the
design update alone) and ``ratio_to_ppo`` (ORCHID time / PPO time; the thesis found ORCHID
about as fast as training the controller alone, i.e. about 1). One torch thread; the machine
may be shared, so each row is the best of the repeats. ``--quick``: a few iterations.

Not measured yet: the baselines (grid search, CMA-ES, random search) at an equal sample
budget, which are not implemented.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import math
import platform
import sys
import time
from pathlib import Path

import torch

from warp_spacebot.io import json_out_path, write_json

DEFAULT_OUT = Path("bench_results") / "orchid.json"


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _time_learn(make, iterations: int, repeats: int) -> tuple[float, float]:
    """Best ``(learn seconds, design seconds)`` over ``repeats`` fresh runners."""
    best, best_design = math.inf, 0.0
    for _ in range(repeats):
        with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints every iteration
            runner = make()
            t0 = time.perf_counter()
            runner.learn(num_learning_iterations=iterations)
            dt = time.perf_counter() - t0
        if dt < best:
            best, best_design = dt, float(getattr(runner.alg, "design_seconds", 0.0))
    return best, best_design


def main(argv: list[str] | None = None) -> int:
    """``python benchmarks/bench_orchid.py [--quick] [--out PATH] [--task NAME]``."""
    from warp_spacebot.training.orchid import make_orchid_runner, orchid_config
    from warp_spacebot.training.ppo import make_runner

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a few iterations, one repeat")
    p.add_argument("--out", default=None, help="JSON file or folder (default bench_results/)")
    p.add_argument("--task", default="CartPole-Thesis-v0")
    p.add_argument("--iterations", type=int, default=None)
    args = p.parse_args(argv)
    iterations = args.iterations or (3 if args.quick else 20)
    repeats = 1 if args.quick else 3
    torch.set_num_threads(1)
    base = orchid_config(args.task, "quick")
    ppo_cfg = dataclasses.replace(base.ppo, logger="tensorboard")
    steps = iterations * ppo_cfg.num_envs * ppo_cfg.num_steps_per_env
    rows, errors = [], []
    ppo_s, _ = _time_learn(lambda: make_runner(args.task, ppo_cfg), iterations, repeats)
    rows.append({"name": "ppo", "seconds": ppo_s, "env_steps_per_s": steps / ppo_s,
                 "design_seconds": 0.0, "ratio_to_ppo": 1.0})
    _log(f"ppo: {ppo_s:.2f} s")
    for k in (1, 3):
        cfg = dataclasses.replace(base, horizon=k, ppo=ppo_cfg)
        try:
            s, ds = _time_learn(lambda cfg=cfg: make_orchid_runner(cfg), iterations, repeats)
        except Exception as exc:  # keep the other rows
            errors.append(f"orchid_k{k}: {exc!r}")
            continue
        rows.append({"name": f"orchid_k{k}", "seconds": s, "env_steps_per_s": steps / s,
                     "design_seconds": ds, "ratio_to_ppo": s / ppo_s})
        _log(f"orchid k={k}: {s:.2f} s (design update {ds:.2f} s), {s / ppo_s:.2f}x PPO")
    report = {
        "benchmark": "orchid", "task": args.task, "quick": args.quick,
        "iterations": iterations, "env_steps": steps, "repeats": repeats,
        "num_envs": ppo_cfg.num_envs, "num_steps_per_env": ppo_cfg.num_steps_per_env,
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "torch_threads": 1},
        "rows": rows, "errors": errors,
    }
    path = json_out_path(args.out, DEFAULT_OUT, "orchid.json")
    write_json(path, report)
    for r in rows:
        print(f"{r['name']:>10}: {r['seconds']:6.2f} s  {r['env_steps_per_s']:8.0f} env steps/s  "
              f"design {r['design_seconds']:5.2f} s  x{r['ratio_to_ppo']:.2f} PPO")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
