"""ORCHID benchmark: wall time of ORCHID against plain PPO and the baselines (issue 7, "ORCHID").

Both ORCHID and PPO train the same task with the same
:class:`~warp_spacebot.training.ppo.PPOConfig` (envs, steps per iteration, epochs, networks,
seed) for the same number of iterations, i.e. the same sample budget ``B`` env steps; PPO
through :func:`~warp_spacebot.training.ppo.make_runner`, ORCHID through
:func:`~warp_spacebot.training.orchid.make_orchid_runner` at gradient horizons k = 1 and 3.
Rows: ``seconds`` (``runner.learn`` wall time), ``env_steps_per_s``, ``design_seconds`` (the
design update alone) and ``ratio_to_ppo`` (ORCHID time / PPO time; the thesis found ORCHID
about as fast as training the controller alone, i.e. about 1). One torch thread; the machine
may be shared, so each row is the best of the repeats.

Baseline rows (``baseline_rows``, sec. 5.2.2, thesis table 5.2): grid search, random search
and CMA-ES (:mod:`warp_spacebot.training.orchid.baselines`) whose trials *together* use the same
``B`` env steps: ``--trials`` designs (grid: ``points ** D`` closest to it), each trained
with the same PPO config for ``iterations // trials`` iterations (``B / trials`` env steps)
and evaluated. Each search runs serially (``*_serial``) and with ``--workers`` parallel
workers (``*_w<workers>``, :mod:`warp_spacebot.training.parallel`: Ray if installed, else
spawn processes). ``seconds`` is the search's wall time (worker start-up and the per-trial
evaluation included), ``inner_seconds`` the sum of the trials' PPO runs, ``ratio_to_orchid``
``seconds`` / ORCHID k = 1's. One repeat each. When ``B`` is below one PPO iteration per
trial the baselines are skipped (``baseline_skipped`` says why).

``--quick``: 4 iterations (1 per baseline trial), one repeat; ``--no-baselines`` times ORCHID
and PPO only.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import math
import os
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


def baseline_configs(task: str, ppo, iterations: int, trials: int, dim: int, seed: int = 0):
    """Return ``{method: BaselineConfig}`` whose trials together use ``iterations`` iterations.

    Args:
        task: Registered task name.
        ppo: The PPO config of every trial (the one ORCHID and PPO use).
        iterations: ORCHID's iterations (the budget ``B`` in PPO iterations).
        trials: Designs per search (grid: the ``points ** dim`` closest to it).
        dim: Design dimension D.
        seed: Search seed.

    Returns:
        The configs (``workers`` 1); empty if the budget is below one iteration per trial.
    """
    from warp_spacebot.training.orchid.baselines import BaselineConfig

    points = max(1, round(trials ** (1.0 / dim)))
    counts = {"grid": points**dim, "random": trials, "cmaes": trials}
    out = {}
    for method, n in counts.items():
        inner = iterations // n
        if inner < 1:
            return {}
        out[method] = BaselineConfig(
            task=task,
            method=method,
            ppo=ppo,
            inner_iterations=inner,
            trials=n,
            points=points,
            popsize=max(2, n // 2),
            seed=seed,
            workers=1,
            backend="serial",
        )
    return out


def main(argv: list[str] | None = None) -> int:
    """``python benchmarks/bench_orchid.py [--quick] [--out PATH] [--task NAME] ...``."""
    from warp_spacebot.training.orchid import make_orchid_runner, orchid_config
    from warp_spacebot.training.orchid.baselines import run_baseline
    from warp_spacebot.training.parallel import BACKENDS, resolve_backend
    from warp_spacebot.training.ppo import make_runner

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a few iterations, one repeat")
    p.add_argument("--out", default=None, help="JSON file or folder (default bench_results/)")
    p.add_argument("--task", default="CartPole-Thesis-v0")
    p.add_argument(
        "--iterations",
        type=int,
        default=None,
        help="ORCHID / PPO iterations, the sample budget (default 20, quick 4)",
    )
    p.add_argument("--trials", type=int, default=4, help="designs per baseline search")
    p.add_argument(
        "--workers",
        type=int,
        default=min(4, os.cpu_count() or 1),
        help="parallel workers of the baselines' parallel rows",
    )
    p.add_argument(
        "--backend",
        default="auto",
        choices=BACKENDS,
        help="backend of the parallel rows (auto: Ray if installed, else processes)",
    )
    p.add_argument("--no-baselines", action="store_true", help="ORCHID and PPO only")
    args = p.parse_args(argv)
    iterations = args.iterations or (4 if args.quick else 20)
    if iterations < 1 or args.trials < 1 or args.workers < 1:
        p.error(
            f"--iterations {iterations}, --trials {args.trials}, --workers {args.workers}: "
            "each must be >= 1"
        )
    repeats = 1 if args.quick else 3
    torch.set_num_threads(1)
    base = orchid_config(args.task, "quick")
    ppo_cfg = dataclasses.replace(base.ppo, logger="tensorboard")
    batch = ppo_cfg.num_envs * ppo_cfg.num_steps_per_env
    steps = iterations * batch
    rows, errors = [], []
    ppo_s, _ = _time_learn(lambda: make_runner(args.task, ppo_cfg), iterations, repeats)
    rows.append(
        {
            "name": "ppo",
            "seconds": ppo_s,
            "env_steps_per_s": steps / ppo_s,
            "design_seconds": 0.0,
            "ratio_to_ppo": 1.0,
        }
    )
    _log(f"ppo: {ppo_s:.2f} s")
    for k in (1, 3):
        cfg = dataclasses.replace(base, horizon=k, ppo=ppo_cfg)
        try:
            s, ds = _time_learn(lambda cfg=cfg: make_orchid_runner(cfg), iterations, repeats)
        except Exception as exc:  # keep the other rows
            errors.append(f"orchid_k{k}: {exc!r}")
            continue
        rows.append(
            {
                "name": f"orchid_k{k}",
                "seconds": s,
                "env_steps_per_s": steps / s,
                "design_seconds": ds,
                "ratio_to_ppo": s / ppo_s,
            }
        )
        _log(f"orchid k={k}: {s:.2f} s (design update {ds:.2f} s), {s / ppo_s:.2f}x PPO")
    orchid_s = next((r["seconds"] for r in rows if r["name"] == "orchid_k1"), math.nan)

    baseline_rows, skipped = [], None
    parallel_kind = resolve_backend(args.backend, args.workers)
    configs = (
        {}
        if args.no_baselines
        else baseline_configs(
            args.task, ppo_cfg, iterations, args.trials, base.resolved_design_space().dim
        )
    )
    if args.no_baselines:
        skipped = "--no-baselines"
    elif not configs:
        skipped = (
            f"budget of {iterations} iteration(s) is below one PPO iteration per trial "
            f"({args.trials} trials)"
        )
        _log(f"baselines skipped: {skipped}")
    modes = [("serial", 1, "serial")]
    if args.workers > 1:
        modes.append((f"w{args.workers}", args.workers, args.backend))
    for method, bcfg in configs.items():
        for label, workers, backend in modes:
            name = f"{method}_{label}"
            run_cfg = dataclasses.replace(bcfg, workers=workers, backend=backend)
            try:
                with contextlib.redirect_stdout(io.StringIO()):
                    rep = run_baseline(run_cfg, progress=False)
            except Exception as exc:  # keep the other rows
                errors.append(f"{name}: {exc!r}")
                continue
            wall = rep["wall_seconds"]
            baseline_rows.append(
                {
                    "name": name,
                    "method": method,
                    "workers": workers,
                    "backend": rep["backend"],
                    "trials": len(rep["trials"]),
                    "inner_iterations": bcfg.inner_iterations,
                    "env_steps": rep["env_steps"],
                    "seconds": wall,
                    "inner_seconds": rep["seconds"],
                    "env_steps_per_s": rep["env_steps"] / wall,
                    "ratio_to_orchid": wall / orchid_s,
                    "ratio_to_ppo": wall / ppo_s,
                    "best_mean_return": rep["best"]["mean_return"],
                }
            )
            _log(
                f"{name}: {wall:.2f} s wall ({rep['seconds']:.2f} s of inner runs, "
                f"{rep['env_steps']} env steps), {wall / orchid_s:.2f}x ORCHID k=1"
            )
    report = {
        "benchmark": "orchid",
        "task": args.task,
        "quick": args.quick,
        "iterations": iterations,
        "env_steps": steps,
        "repeats": repeats,
        "num_envs": ppo_cfg.num_envs,
        "num_steps_per_env": ppo_cfg.num_steps_per_env,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "torch_threads": 1,
            "cpu_count": os.cpu_count(),
        },
        "rows": rows,
        "baselines": {
            "trials": args.trials,
            "workers": args.workers,
            "parallel_backend": parallel_kind,
            "skipped": skipped,
        },
        "baseline_rows": baseline_rows,
        "errors": errors,
    }
    path = json_out_path(args.out, DEFAULT_OUT, "orchid.json")
    write_json(path, report)
    print(f"budget B = {steps} env steps ({iterations} iterations of {batch})")
    for r in rows:
        print(
            f"{r['name']:>14}: {r['seconds']:7.2f} s  {r['env_steps_per_s']:8.0f} env steps/s  "
            f"design {r['design_seconds']:5.2f} s  x{r['ratio_to_ppo']:.2f} PPO"
        )
    for r in baseline_rows:
        print(
            f"{r['name']:>14}: {r['seconds']:7.2f} s  {r['env_steps_per_s']:8.0f} env steps/s  "
            f"inner {r['inner_seconds']:6.2f} s  {r['trials']} x {r['inner_iterations']} it  "
            f"x{r['ratio_to_orchid']:.2f} ORCHID k=1  x{r['ratio_to_ppo']:.2f} PPO"
        )
    if skipped:
        print(f"baselines skipped: {skipped}")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
