"""Classic-control benchmark: env-steps per second of the Warp CartPole vs gymnasium (issue 5).

All contenders step CartPole-v1 (gymnasium's dynamics, float64 unless noted) with the same
pre-drawn random actions, at 1, 256 and 4096 envs x 1000 steps (``--quick``: 1 and 64 envs x
20 steps). Throughput counts env-steps (envs x steps) per second of wall time.

Warp (CPU device, one core: a Warp CPU launch is a serial loop; torch limited to one thread):

* ``warp_native``: :meth:`BatchedEnv.step` on torch tensors (no resets: the raw step);
  ``warp_native_f32`` the same with float32 physics (not gymnasium-exact);
* ``warp_gym``: :class:`GymVectorEnv` (NumPy in and out, NEXT_STEP autoreset), the
  like-for-like comparison with gymnasium's vector env;
* ``warp_rsl_rl``: :class:`RslRlVecEnv` (TensorDict out, reset inside step), the path PPO uses.

gymnasium 1.4 baselines (NumPy, single-threaded):

* ``gym_vector``: ``CartPoleVectorEnv`` (vectorised NumPy, NEXT_STEP autoreset);
* ``gym_sync``: ``SyncVectorEnv`` of ``gym.make("CartPole-v1")`` (one Python env per slot);
  its steps are capped at ``SYNC_BUDGET / envs`` (at least 20) because it is slow at 4096.

Each Warp row carries ``ratio_to_gym_vector`` and ``ratio_to_gym_sync`` (> 1: Warp is faster)
at the same env count. Timings are the best of 3 repeats (1 with ``--quick``): the machine may
be shared. ``python benchmarks/bench_classic.py --help`` lists the options.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from typing import Any

import numpy as np

from warp_spacebot.benchmarks.common import RatioBench, best_time, load_average

SYNC_BUDGET = 200_000  # env-steps per gym_sync measurement
WARP_ROWS = ("warp_native", "warp_native_f32", "warp_gym", "warp_rsl_rl")
BASELINES = ("gym_vector", "gym_sync")
#: 1, 256 and 4096 envs x 1000 steps (``--quick``: 1 and 64 x 20).
BENCH = RatioBench("classic", (1, 256, 4096), 1000, (1, 64), 20, WARP_ROWS, BASELINES, width=16)


# ---------------------------------------------------------------------------- contenders
def _make(name: str, n: int):
    """``(step(actions_index), reset())`` closures for contender ``name`` at ``n`` envs."""
    import gymnasium as gym
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    from warp_spacebot.envs import CartPole, CartPoleConfig, GymVectorEnv, RslRlVecEnv

    if name.startswith("warp"):
        dtype = "float32" if name.endswith("_f32") else "float64"
        env = CartPole(CartPoleConfig(num_envs=n, dtype=dtype))
        if name.startswith("warp_native"):
            return env.step, env.reset, "torch"
        if name == "warp_gym":
            vec = GymVectorEnv(env)
            return vec.step, lambda: vec.reset(seed=0), "numpy"
        vec = RslRlVecEnv(env)
        return vec.step, vec.get_observations, "torch"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if name == "gym_vector":
            vec = CartPoleVectorEnv(num_envs=n)
        else:
            vec = gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1") for _ in range(n)])
    return vec.step, lambda: vec.reset(seed=0), "numpy"


def bench_one(name: str, n: int, steps: int, repeats: int, seed: int) -> dict[str, Any]:
    import torch

    if name == "gym_sync":
        steps = max(20, min(steps, SYNC_BUDGET // n))
    step, reset, kind = _make(name, n)
    rng = np.random.default_rng(seed)
    acts = rng.integers(0, 2, size=(steps, n))
    if kind == "torch":
        acts = torch.as_tensor(acts, dtype=torch.float32).unsqueeze(-1)

    def rollout():
        for t in range(steps):
            step(acts[t])

    reset()
    with torch.inference_mode():  # as rsl_rl rolls out; no effect on the NumPy contenders
        for t in range(min(steps, 5)):  # warm-up (kernel load, first-call paths)
            step(acts[t])
        seconds = best_time(rollout, repeats)
    return {
        "backend": name,
        "envs": n,
        "steps": steps,
        "seconds": seconds,
        "env_steps_per_s": n * steps / seconds,
        "us_per_step": seconds / steps * 1e6,
    }


# ---------------------------------------------------------------------------- driver
def run(args: argparse.Namespace) -> dict[str, Any]:
    """Measure every contender at every size; errors are recorded, not raised."""
    import torch

    sizes, steps, repeats = BENCH.resolve(args)
    load_start = load_average()
    rows, errors = BENCH.measure(
        (f"{name} n={n}", lambda name=name, n=n: bench_one(name, n, steps, repeats, args.seed))
        for n in sizes
        for name in WARP_ROWS + BASELINES
    )
    import gymnasium
    import warp as wp

    notes = ["gym_sync steps are capped at SYNC_BUDGET / envs (>= 20)"]
    versions = {"warp": wp.__version__, "gymnasium": gymnasium.__version__}
    return BENCH.result("CartPole-v1", args, rows, errors, notes, load_start, **versions,
                        torch=torch.__version__)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, write the JSON; 0 on success, 1 if a part failed."""
    return BENCH.main(__doc__, run, argv)


if __name__ == "__main__":
    sys.exit(main())
