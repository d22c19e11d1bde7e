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
* ``end_to_end`` (issue 27): on ``space-robot/outer-bp/grasp`` with the task's own PPO config
  (256 envs x 32 steps, 2 x 128 MLPs), in one run and interleaved (each repeat times every
  row once): env-only (the rsl_rl adapter, random actions, 32 steps), the raw-dynamics
  reference (as ``dynamics_raw``) and PPO end to end (one rsl_rl ``learn`` iteration: rollout
  + update), the update on 1 torch thread (the baseline) and on 2
  (:func:`~warp_spacebot.training.rsl_compat.update_on_threads`). It prints and writes the
  ratios env / reference, PPO / env and end to end (PPO / reference), each by wall time and
  by the main thread's CPU time (``time.thread_time``): on a machine others load the CPU
  time is the steadier measure, and for the 2-thread update it is what the wall time would
  be with the second core free (the worker thread's share is not counted). ``--quick``: 16
  envs x 8 steps, the 1-thread update only. libgomp spin-waits by default: on a loaded
  machine the 2-thread row is many times slower unless ``OMP_WAIT_POLICY=PASSIVE`` is set
  before the run;
* ``ppo``: that baseline PPO iteration split into rollout ("collection": env + policy
  inference) and learning time, as rsl_rl measures them.

Timings are the best of 3 repeats (1 with ``--quick``): the machine may be shared. Output: a
table on stdout and a JSON file (``--out FILE`` or ``--out DIR`` -> ``DIR/space_robot.json``).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

from warp_spacebot.benchmarks.common import best_time

SIZES = (256, 1024, 4096)
QUICK_SIZES = (64,)
STEPS = 100
QUICK_STEPS = 10
TASK = "space-robot/inner-bp/grasp"
E2E_TASK = "space-robot/outer-bp/grasp"
E2E_ENVS, E2E_STEPS = 256, 32
QUICK_E2E_ENVS, QUICK_E2E_STEPS = 16, 8
UPDATE_THREADS = (1, 2)
#: Issue 27's targets: env >= 1.5 x the reference; PPO end to end >= 0.67 of env-only.
TARGETS = {"env_to_reference": 1.5, "ppo_to_env": 0.67}
DEFAULT_OUT = Path("bench_results") / "space_robot.json"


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

    t_env = best_time(env_roll, repeats)
    substeps = vec.env.cfg.substeps
    sim = SpaceRobotSim(vec.env.robot_design, num_envs=n, dt=vec.env.cfg.dt)
    tau = torch.zeros((n, sim.nv), dtype=torch.float64)
    tau[:, 6:] = 0.01
    sim.step(tau)

    def raw_roll():
        for _ in range(steps * substeps):
            sim.step(tau)

    t_raw = best_time(raw_roll, repeats)
    env_rate, raw_rate = n * steps / t_env, n * steps / t_raw
    return {
        "envs": n,
        "steps": steps,
        "substeps": substeps,
        "rsl_rl_env_steps_per_s": env_rate,
        "dynamics_raw_steps_per_s": raw_rate,
        "ratio_env_to_raw": env_rate / raw_rate,
    }


class _Best:
    """Best (shortest) wall and main-thread CPU time of each named row over the repeats."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}

    def time(self, name: str, fn) -> None:
        w, c = time.perf_counter(), time.thread_time()
        fn()
        w, c = time.perf_counter() - w, time.thread_time() - c
        self.wall[name] = min(self.wall.get(name, float("inf")), w)
        self.cpu[name] = min(self.cpu.get(name, float("inf")), c)


def _run_quiet(fn):
    """``fn()`` with rsl_rl's console output sent to /dev/null; returns its result."""
    stdout = sys.stdout
    with open(os.devnull, "w") as devnull:
        sys.stdout = devnull
        try:
            return fn()
        finally:
            sys.stdout = stdout


def _quiet(fn):
    """``fn`` run by :func:`_run_quiet`."""
    return lambda: _run_quiet(fn)


def bench_end_to_end(
    task: str, n: int, steps: int, repeats: int, update_threads: tuple[int, ...] = UPDATE_THREADS
) -> dict[str, Any]:
    """Env-only, the raw-dynamics reference and PPO end to end (the update on each of
    ``update_threads`` torch threads; the first is the baseline) on ``task`` with its own PPO
    config at ``n`` envs x ``steps``, interleaved."""
    import torch

    from warp_spacebot.envs.factory import make_rsl_rl
    from warp_spacebot.envs.registry import get_task
    from warp_spacebot.sim import SpaceRobotSim
    from warp_spacebot.training.ppo import make_runner
    from warp_spacebot.training.rsl_compat import after_each_log

    cfg = dataclasses.replace(
        get_task(task).make_train_cfg(), num_envs=n, num_steps_per_env=steps, max_iterations=1
    )
    vec = make_rsl_rl(task, num_envs=n, seed=cfg.seed)
    g = torch.Generator().manual_seed(0)
    acts = torch.rand((steps, n, vec.num_actions), generator=g) * 2 - 1
    substeps = vec.env.cfg.substeps
    sim = SpaceRobotSim(vec.env.robot_design, num_envs=n, dt=vec.env.cfg.dt)
    tau = torch.zeros((n, sim.nv), dtype=torch.float64)
    tau[:, 6:] = 0.01

    def env_roll() -> None:
        for k in range(steps):
            vec.step(acts[k])

    def raw_roll() -> None:
        for _ in range(steps * substeps):
            sim.step(tau)

    rows = {"env": env_roll, "reference": raw_roll}
    split: dict[str, dict[str, list[float]]] = {}
    for threads in update_threads:
        name = f"ppo_update_threads_{threads}"
        runner = _run_quiet(lambda threads=threads: make_runner(task, cfg, update_threads=threads))
        times = split[name] = {"collection": [], "learn": []}

        def log(it: int, collect: float, learn: float, times=times) -> None:
            times["collection"].append(collect)  # rsl_rl's own timings
            times["learn"].append(learn)

        after_each_log(runner, log)
        rows[name] = _quiet(lambda runner=runner: runner.learn(num_learning_iterations=1))
    for fn in rows.values():  # warm-up (compiles on a cold cache)
        fn()
    for times in split.values():
        times["collection"].clear()
        times["learn"].clear()
    best = _Best()
    for _ in range(repeats):
        for name, fn in rows.items():
            best.time(name, fn)
    steps_total = n * steps

    def rates(name: str) -> dict[str, float]:
        return {"wall": steps_total / best.wall[name], "cpu": steps_total / best.cpu[name]}

    speed = {name: rates(name) for name in rows}

    def ratio(a: str, b: str) -> dict[str, float]:
        return {k: speed[a][k] / speed[b][k] for k in ("wall", "cpu")}

    ratios = {"env_to_reference": ratio("env", "reference")}
    for threads in update_threads:
        name = f"ppo_update_threads_{threads}"
        suffix = "" if threads == update_threads[0] else f"_update_threads_{threads}"
        ratios[f"ppo_to_env{suffix}"] = ratio(name, "env")
        ratios[f"ppo_to_reference{suffix}"] = ratio(name, "reference")
    first = f"ppo_update_threads_{update_threads[0]}"
    base = split[first]
    c, lr = min(base["collection"]), min(base["learn"])
    return {
        "task": task,
        "envs": n,
        "steps_per_env": steps,
        "substeps": substeps,
        "repeats": repeats,
        "ppo_config": {
            "actor_hidden_dims": list(cfg.actor_hidden_dims),
            "critic_hidden_dims": list(cfg.critic_hidden_dims),
            "num_learning_epochs": cfg.num_learning_epochs,
            "num_mini_batches": cfg.num_mini_batches,
        },
        "update_threads": list(update_threads),
        "steps_per_s": speed,
        "ratios": ratios,
        "targets": dict(TARGETS),
        "ppo_split": {
            "envs": n,
            "steps_per_env": steps,
            "collection_s": c,
            "learn_s": lr,
            "simulation_fraction": c / (c + lr),
            "iteration_wall_s": best.wall[first],
            "env_steps_per_s_in_rollout": steps_total / c,
        },
    }


_ROW_LABELS = {
    "env": "env-only (rsl_rl adapter, random)",
    "reference": "reference (raw RK4 dynamics)",
}
_RATIO_LABELS = {
    "env_to_reference": "env / reference",
    "ppo_to_env": "PPO / env",
    "ppo_to_reference": "end to end (PPO / reference)",
}


def _row_label(name: str) -> str:
    if name.startswith("ppo_update_threads_"):
        return f"PPO end to end, update on {name.rsplit('_', 1)[1]} thread(s)"
    return _ROW_LABELS.get(name, name)


def _ratio_label(name: str) -> str:
    base, _, threads = name.partition("_update_threads_")
    if not threads:
        return _RATIO_LABELS.get(base, base)
    short = {"ppo_to_env": "PPO / env", "ppo_to_reference": "end to end"}.get(base, base)
    return f"{short}, update on {threads} threads"


def format_table(result: dict[str, Any]) -> str:
    lines = [
        f"{'envs':>6} {'rsl_rl env-steps/s':>19} {'raw dynamics (same time)/s':>27} {'ratio':>6}"
    ]
    for r in result["env"]:
        lines.append(
            f"{r['envs']:>6} {r['rsl_rl_env_steps_per_s']:>19,.0f} "
            f"{r['dynamics_raw_steps_per_s']:>27,.0f} {r['ratio_env_to_raw']:>6.2f}"
        )
    e = result["end_to_end"]
    lines.append(
        f"end to end: {e['task']}, {e['envs']} envs x {e['steps_per_env']} steps, the task's "
        f"PPO config (best of {e['repeats']}, interleaved)"
    )
    w = 38
    lines.append(f"  {'env-steps/s':<{w}} {'wall':>9} {'thread CPU':>11}")
    for name, v in e["steps_per_s"].items():
        lines.append(f"  {_row_label(name):<{w}} {v['wall']:>9,.0f} {v['cpu']:>11,.0f}")
    lines.append(f"  {'ratio':<{w}} {'wall':>9} {'thread CPU':>11} {'target':>7}")
    for name, v in e["ratios"].items():
        target = e["targets"].get(name.split("_update_threads_")[0])
        t = f"{target:>7.2f}" if target is not None else ""
        label = _ratio_label(name)
        lines.append(f"  {label:<{w}} {v['wall']:>9.2f} {v['cpu']:>11.2f} {t}".rstrip())
    p = result["ppo"]
    lines.append(
        f"PPO iteration ({p['envs']} envs x {p['steps_per_env']} steps): "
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
    p.add_argument(
        "--ppo-envs", type=int, default=None, help=f"envs of the end-to-end rows ({E2E_ENVS})"
    )
    p.add_argument("--ppo-task", default=E2E_TASK, help=f"task of the end-to-end rows ({E2E_TASK})")
    p.add_argument(
        "--update-threads",
        type=int,
        nargs="+",
        default=None,
        help=f"torch threads of the PPO update, baseline first ({UPDATE_THREADS}; --quick: 1)",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; writes the JSON report and prints the table. Returns 0."""
    args = build_parser().parse_args(argv)
    import torch
    import warp as wp

    from warp_spacebot.io import json_out_path, write_json

    wp.config.log_level = wp.LOG_WARNING
    torch.set_num_threads(1)
    sizes = tuple(args.envs) if args.envs else (QUICK_SIZES if args.quick else SIZES)
    steps = args.steps or (QUICK_STEPS if args.quick else STEPS)
    repeats = 1 if args.quick else 3
    ppo_envs = args.ppo_envs or (QUICK_E2E_ENVS if args.quick else E2E_ENVS)
    ppo_steps = QUICK_E2E_STEPS if args.quick else E2E_STEPS
    t0 = time.perf_counter()
    rows = [bench_env(n, steps, repeats) for n in sizes]
    threads = tuple(args.update_threads or ((1,) if args.quick else UPDATE_THREADS))
    e2e = bench_end_to_end(args.ppo_task, ppo_envs, ppo_steps, repeats, threads)
    ppo = e2e.pop("ppo_split")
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
        "end_to_end": e2e,
        "ppo": ppo,
        "wall_s": time.perf_counter() - t0,
    }
    out = json_out_path(args.out, DEFAULT_OUT, "space_robot.json")
    write_json(out, result)
    print(format_table(result))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
