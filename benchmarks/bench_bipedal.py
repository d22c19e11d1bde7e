"""BipedalWalker benchmark: env-steps per second of our morphology env vs gymnasium's.

Every contender steps N Box2D walkers of BipedalWalker-v3 (nominal legs, design 1.0: the
same physics as gymnasium's) with the same pre-drawn uniform random actions in [-1, 1], at
1, 16 and 64 envs x 500 steps (``--quick``: 1 and 4 envs x 20 steps). Random actions make
walkers fall every few dozen steps, so every contender also pays for resets (terrain and legs
rebuilt). Throughput counts env-steps (envs x steps) per second of wall time.

Ours (:class:`~warp_spacebot.envs.bipedal_walker.BipedalWalkerEnv`, torch limited to one
thread):

* ``ours_native``: :meth:`BipedalWalkerEnv.step` on torch tensors, finished envs restarted
  with ``reset(mask=...)`` after the step (what :class:`RslRlVecEnv` does, without TensorDicts);
* ``ours_rsl_rl``: :class:`~warp_spacebot.envs.RslRlVecEnv` (TensorDict out, reset inside
  step), the path PPO and HARL use;
* ``ours_gym``: :class:`~warp_spacebot.envs.GymVectorEnv` (NumPy in and out, NEXT_STEP
  autoreset), like for like with the baseline.

Baseline (gymnasium 1.4): ``gym_sync``, ``SyncVectorEnv`` of ``gym.make("BipedalWalker-v3")``
(NEXT_STEP autoreset), one Python env per slot. Our env runs the same Box2D walkers through a
``SyncVectorEnv`` of its own, so ratios near 1 are expected: the benchmark measures the
overhead of the morphology walker and the torch interface.

Each of our rows carries ``ratio_to_gym_sync`` (> 1: ours is faster) at the same env count.
Timings are the best of 3 repeats (1 with ``--quick``), interleaved across the contenders:
the machine may be shared.
``python benchmarks/bench_bipedal.py --help`` lists the options.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import traceback
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from warp_spacebot.bench import add_ratios, best_time, finish, load_note, machine_info, ratio_table

SIZES = (1, 16, 64)
STEPS = 500
QUICK_SIZES = (1, 4)
QUICK_STEPS = 20
DEFAULT_OUT = Path("bench_results") / "bipedal.json"
OURS = ("ours_native", "ours_rsl_rl", "ours_gym")
BASELINES = ("gym_sync",)
TASK = "BipedalWalker-v3"


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------- contenders
def _make(name: str, n: int, seed: int):
    """``(step(actions), reset(), kind)`` for contender ``name`` at ``n`` envs."""
    import gymnasium as gym

    from warp_spacebot.envs import GymVectorEnv, RslRlVecEnv, make

    if name.startswith("ours"):
        env = make(TASK, num_envs=n, seed=seed)
        if name == "ours_native":

            def step(actions):
                _, _, term, trunc, _ = env.step(actions)
                done = term | trunc
                if bool(done.any()):
                    env.reset(mask=done)

            return step, env.reset, "torch"
        if name == "ours_rsl_rl":
            vec = RslRlVecEnv(env)
            return vec.step, vec.get_observations, "torch"
        vec = GymVectorEnv(env)
        return vec.step, lambda: vec.reset(seed=seed), "numpy"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vec = gym.vector.SyncVectorEnv([lambda: gym.make(TASK) for _ in range(n)])
    return vec.step, lambda: vec.reset(seed=seed), "numpy"


def bench_size(names: tuple[str, ...], n: int, steps: int, repeats: int,
               seed: int) -> list[dict[str, Any]]:  # fmt: skip
    """Best-of-``repeats`` wall time of ``steps`` steps of ``n`` envs per contender.

    The repeats are interleaved (contender 1, 2, ..., 1, 2, ...), so a change of machine load
    during the run hits every contender alike.
    """
    import torch

    acts_np = np.random.default_rng(seed).uniform(-1, 1, (steps, n, 4)).astype(np.float32)
    contenders = {}
    for name in names:
        step, reset, kind = _make(name, n, seed)
        acts = torch.as_tensor(acts_np) if kind == "torch" else acts_np
        reset()
        with torch.inference_mode():
            for t in range(min(steps, 5)):  # warm-up (first-call paths)
                step(acts[t])
        contenders[name] = (step, acts)
    best = dict.fromkeys(names, math.inf)
    for _ in range(repeats):
        for name, (step, acts) in contenders.items():

            def rollout(step=step, acts=acts):
                for t in range(steps):
                    step(acts[t])

            with torch.inference_mode():  # as rsl_rl rolls out; no effect on NumPy contenders
                best[name] = min(best[name], best_time(rollout, 1))
    return [
        {
            "backend": name,
            "envs": n,
            "steps": steps,
            "seconds": sec,
            "env_steps_per_s": n * steps / sec,
            "us_per_env_step": sec / (steps * n) * 1e6,
        }
        for name, sec in best.items()
    ]


# ---------------------------------------------------------------------------- driver
def build_parser() -> argparse.ArgumentParser:
    """The command-line options (``--quick``, ``--out``, sizes, steps)."""
    p = argparse.ArgumentParser(prog="bench_bipedal", description=__doc__.splitlines()[0])
    p.add_argument(
        "--quick", action="store_true", help=f"tiny run: {QUICK_SIZES} envs x {QUICK_STEPS} steps"
    )
    p.add_argument(
        "--out", default=None, help=f"JSON file, or a directory for bipedal.json ({DEFAULT_OUT})"
    )
    p.add_argument("--envs", type=int, nargs="+", default=None, help=f"env counts ({SIZES})")
    p.add_argument("--steps", type=int, default=None, help=f"steps per rollout (default {STEPS})")
    p.add_argument("--repeats", type=int, default=None, help="best of this many (default 3)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-table", action="store_true", help="do not print the table")
    return p


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Measure every contender at every size; errors are recorded, not raised."""
    import torch

    sizes = tuple(args.envs or (QUICK_SIZES if args.quick else SIZES))
    steps = args.steps or (QUICK_STEPS if args.quick else STEPS)
    repeats = args.repeats or (1 if args.quick else 3)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # gymnasium and Box2D are single-threaded: one core to one core
    rows: list[dict] = []
    errors: list[str] = []
    load_start = os.getloadavg() if hasattr(os, "getloadavg") else None
    try:
        for n in sizes:
            _log(f"bench_bipedal: {BASELINES + OURS} at n={n}")
            try:
                rows.extend(bench_size(BASELINES + OURS, n, steps, repeats, args.seed))
            except Exception as exc:  # keep measuring the other sizes
                errors.append(f"n={n}: {type(exc).__name__}: {exc}")
                _log(traceback.format_exc())
    finally:
        torch.set_num_threads(threads)
    add_ratios(rows, OURS, BASELINES)
    import Box2D
    import gymnasium

    notes = ["all contenders autoreset finished walkers (random actions fall every few dozen "
             "steps), so resets are part of the timings"]  # fmt: skip
    if load_note(load_start):
        notes.append(load_note(load_start))
    return {
        "benchmark": "bipedal",
        "task": TASK,
        "config": {
            "quick": bool(args.quick),
            "envs": list(sizes),
            "steps": steps,
            "repeats": repeats,
            "seed": args.seed,
            "torch_threads": 1,
        },
        "machine": machine_info(
            load_start,
            gymnasium=gymnasium.__version__,
            box2d=getattr(Box2D, "__version__", "unknown"),
            torch=torch.__version__,
        ),
        "results": rows,
        "errors": errors,
        "notes": notes,
    }


def format_table(result: dict[str, Any]) -> str:
    """Plain-text table: env-steps/s per contender and size, then our ratios."""
    return ratio_table(result, OURS, BASELINES, width=14)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, write the JSON; 0 on success, 1 if a part failed."""
    args = build_parser().parse_args(argv)
    return finish(args, run(args), DEFAULT_OUT, "bipedal.json", format_table)


if __name__ == "__main__":
    sys.exit(main())
