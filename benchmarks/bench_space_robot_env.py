"""Space-robot environment benchmark: env-steps/s through the rsl_rl adapter (issue 4).

Rows (CPU device; a Warp CPU launch is a serial loop on one core; torch on one thread):

* ``rsl_rl_step``: :class:`RslRlVecEnv` over :class:`SpaceRobotEnv`
  (``space-robot/inner-bp/grasp``, Ta-DAH 24U + 5-joint arm, float64, random actions in
  [-1, 1], autoreset inside ``step``) at 256, 1024 and 4096 envs (``--quick``: 64);
* ``dynamics_raw``: the dynamics core's raw RK4 steps (``SpaceRobotSim.step``) at the same env
  count in the same run, as many per env step as the env's control period holds (10 substeps
  of 0.01 s by default), so both rows simulate the same time; ``ratio_env_to_raw`` is the
  env's rate over it (the env adds the joint servo's model and a per-substep actuator launch,
  kinematics, requirement, collision, reward and observation launches and the adapter's
  TensorDict and resets);
* ``ppo_iteration``: one rsl_rl ``OnPolicyRunner`` iteration (PPO, 2 x 64 MLPs, 32 steps per
  env) split into rollout ("collection": env + policy inference) and learning time, as rsl_rl
  measures them.

Timings are the best of 3 repeats (1 with ``--quick``): the machine may be shared. Output: a
table on stdout and a JSON file (``--out FILE`` or ``--out DIR`` -> ``DIR/space_robot.json``).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

SIZES = (256, 1024, 4096)
QUICK_SIZES = (64,)
STEPS = 100
QUICK_STEPS = 10
TASK = "space-robot/inner-bp/grasp"
DEFAULT_OUT = Path("bench_results") / "space_robot.json"


def _resolve_out(out: str | None) -> Path:
    if out is None:
        return DEFAULT_OUT
    p = Path(out)
    if p.is_dir() or p.suffix.lower() != ".json":
        return p / "space_robot.json"
    return p


def _best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def bench_env(n: int, steps: int, repeats: int) -> dict[str, Any]:
    """Env-steps/s of the rsl_rl adapter and of the raw dynamics at ``n`` envs."""
    import torch

    from warp_spacebot.envs.factory import make_rsl_rl
    from warp_spacebot.sim import SpaceRobotSim

    vec = make_rsl_rl(TASK, num_envs=n)
    g = torch.Generator().manual_seed(0)
    acts = torch.rand((steps, n, vec.num_actions), generator=g) * 2 - 1
    vec.step(acts[0])  # warm-up (compiles on a cold cache)

    def env_roll():
        for k in range(steps):
            vec.step(acts[k])

    t_env = _best(env_roll, repeats)
    substeps = vec.env.cfg.substeps
    sim = SpaceRobotSim(vec.env.robot_design, num_envs=n, dt=vec.env.cfg.dt)
    tau = torch.zeros((n, sim.nv), dtype=torch.float64)
    tau[:, 6:] = 0.01
    sim.step(tau)

    def raw_roll():
        for _ in range(steps * substeps):
            sim.step(tau)

    t_raw = _best(raw_roll, repeats)
    env_rate, raw_rate = n * steps / t_env, n * steps / t_raw
    return {
        "envs": n,
        "steps": steps,
        "substeps": substeps,
        "rsl_rl_env_steps_per_s": env_rate,
        "dynamics_raw_steps_per_s": raw_rate,
        "ratio_env_to_raw": env_rate / raw_rate,
    }


def bench_ppo(n: int, iterations: int) -> dict[str, Any]:
    """Split of an OnPolicyRunner iteration between simulation (rollout) and learning."""
    import torch

    import warp_spacebot.envs.factory  # noqa: F401  (registers the tasks)
    from warp_spacebot.training.ppo import PPOConfig, make_runner
    from warp_spacebot.training.rsl_compat import after_each_log

    cfg = PPOConfig(num_envs=n, num_steps_per_env=32, max_iterations=1, logger="tensorboard")
    runner = make_runner(TASK, cfg)
    times = {"collection": [], "learn": []}

    def log(it: int, collect_time: float, learn_time: float) -> None:  # rsl_rl's own timings
        times["collection"].append(collect_time)
        times["learn"].append(learn_time)

    after_each_log(runner, log)
    wall = []
    devnull = open(os.devnull, "w")  # noqa: SIM115
    stdout = sys.stdout
    try:
        for _ in range(iterations + 1):
            sys.stdout = devnull
            t = time.perf_counter()
            runner.learn(num_learning_iterations=1)
            wall.append(time.perf_counter() - t)
            sys.stdout = stdout
    finally:
        sys.stdout = stdout
        devnull.close()
    del torch
    k = slice(1, None)  # drop the first (warm-up) iteration
    coll = times["collection"][k] or [float("nan")]
    learn = times["learn"][k] or [float("nan")]
    c, lr = min(coll), min(learn)
    return {
        "envs": n,
        "steps_per_env": 32,
        "collection_s": c,
        "learn_s": lr,
        "simulation_fraction": c / (c + lr),
        "iteration_wall_s": min(wall[k]),
        "env_steps_per_s_in_rollout": n * 32 / c,
    }


def format_table(result: dict[str, Any]) -> str:
    lines = [
        f"{'envs':>6} {'rsl_rl env-steps/s':>19} {'raw dynamics (same time)/s':>27} {'ratio':>6}"
    ]
    for r in result["env"]:
        lines.append(
            f"{r['envs']:>6} {r['rsl_rl_env_steps_per_s']:>19,.0f} "
            f"{r['dynamics_raw_steps_per_s']:>27,.0f} {r['ratio_env_to_raw']:>6.2f}"
        )
    p = result["ppo"]
    lines.append(
        f"PPO iteration ({p['envs']} envs x 32 steps): "
        f"collection {p['collection_s']:.3f} s,"
        f" learning {p['learn_s']:.3f} s, simulation fraction "
        f"{p['simulation_fraction']:.2f}"
    )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bench_space_robot_env", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="64 envs x 10 steps, one repeat")
    p.add_argument("--out", default=None, help=f"JSON file or directory (default {DEFAULT_OUT})")
    p.add_argument("--envs", type=int, nargs="+", default=None, help=f"env counts ({SIZES})")
    p.add_argument("--steps", type=int, default=None, help=f"steps per rollout ({STEPS})")
    p.add_argument("--ppo-envs", type=int, default=None, help="envs of the PPO split (1024)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; writes the JSON report and prints the table. Returns 0."""
    args = build_parser().parse_args(argv)
    import torch
    import warp as wp

    from warp_spacebot.io import write_json

    wp.config.log_level = wp.LOG_WARNING
    torch.set_num_threads(1)
    sizes = tuple(args.envs) if args.envs else (QUICK_SIZES if args.quick else SIZES)
    steps = args.steps or (QUICK_STEPS if args.quick else STEPS)
    repeats = 1 if args.quick else 3
    ppo_envs = args.ppo_envs or (64 if args.quick else 1024)
    t0 = time.perf_counter()
    rows = [bench_env(n, steps, repeats) for n in sizes]
    ppo = bench_ppo(ppo_envs, 1 if args.quick else 3)
    result = {
        "benchmark": "space_robot_env",
        "task": TASK,
        "quick": bool(args.quick),
        "config": {
            "sizes": list(sizes),
            "steps": steps,
            "repeats": repeats,
            "dtype": "float64",
            "device": "cpu",
            "torch_threads": 1,
        },
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpu_count": os.cpu_count(),
        },
        "env": rows,
        "ppo": ppo,
        "wall_s": time.perf_counter() - t0,
    }
    out = _resolve_out(args.out)
    write_json(out, result)
    print(format_table(result))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
