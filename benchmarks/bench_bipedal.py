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
import sys
import warnings
from typing import Any

import numpy as np

from warp_spacebot.benchmarks.common import RatioBench, best_time, load_average

OURS = ("ours_native", "ours_rsl_rl", "ours_gym")
BASELINES = ("gym_sync",)
#: 1, 16 and 64 envs x 500 steps (``--quick``: 1 and 4 x 20); ``--repeats`` is an option.
BENCH = RatioBench("bipedal", (1, 16, 64), 500, (1, 4), 20, OURS, BASELINES, repeats_option=True)
TASK = "BipedalWalker-v3"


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
def run(args: argparse.Namespace) -> dict[str, Any]:
    """Measure every contender at every size; errors are recorded, not raised."""
    import torch

    sizes, steps, repeats = BENCH.resolve(args)
    load_start = load_average()
    contenders = BASELINES + OURS
    rows, errors = BENCH.measure(
        (f"n={n}", lambda n=n: bench_size(contenders, n, steps, repeats, args.seed)) for n in sizes
    )
    import Box2D
    import gymnasium

    notes = ["all contenders autoreset finished walkers (random actions fall every few dozen "
             "steps), so resets are part of the timings"]  # fmt: skip
    box2d = getattr(Box2D, "__version__", "unknown")
    versions = {"gymnasium": gymnasium.__version__, "box2d": box2d}
    return BENCH.result(TASK, args, rows, errors, notes, load_start, **versions,
                        torch=torch.__version__)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, write the JSON; 0 on success, 1 if a part failed."""
    return BENCH.main(__doc__, run, argv)


if __name__ == "__main__":
    sys.exit(main())
