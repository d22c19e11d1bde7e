"""The ORCHID experiment's jobs (sec. 5.2), their plan and the experiment run.

One job per (setting, seed): :func:`orchid_job` (ORCHID at a gradient horizon, or ORCHID-PID),
:func:`ppo_job` (PPO alone on the initial design), :func:`baseline_job` (a design search with
a PPO or PID inner loop); :func:`plan_orchid` lists them
and :func:`run_orchid_experiment` runs (or resumes) them into an experiment folder and writes
the report.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from warp_spacebot.config_io import to_jsonable
from warp_spacebot.io import write_json, write_text
from warp_spacebot.training.experiments.common import (
    _PACKAGE,
    RunOptions,
    _console_log,
    _run,
    _run_dir,
    _tiny_ppo,
    _torch_one_thread,
    load_results,
    provenance,
    run_entries,
    select,
    start_experiment,
)
from warp_spacebot.training.experiments.orchid_config import (
    ORCHID_SYSTEMS,
    OrchidExperimentConfig,
    _horizon_method,
    orchid_settings,
)
from warp_spacebot.training.experiments.orchid_report import (
    aggregate_orchid,
    orchid_markdown,
    plot_orchid,
)
from warp_spacebot.training.parallel import Job

__all__ = [
    "orchid_job",
    "ppo_job",
    "baseline_job",
    "plan_orchid",
    "run_orchid_experiment",
]


def _grid_points(dim: int, designs: int) -> int:
    return max(1, round(designs ** (1.0 / dim)))


def _grid_designs(space, points: int, unbounded_high: float = 40.0) -> list[dict[str, float]]:
    """The baseline grid (interior points, as :func:`run_baseline`'s ``grid``), in its order."""
    import itertools

    from warp_spacebot.training.orchid.baselines import search_box

    low, high = search_box(space, unbounded_high)
    axes = [lo + (hi - lo) * (np.arange(points) + 0.5) / points for lo, hi in zip(low, high)]
    return [dict(zip(space.names, map(float, d))) for d in itertools.product(*axes)]


def _halton_design(space, seed: int, unbounded_high: float = 40.0) -> dict[str, float]:
    """Point ``seed + 1`` of the (unscrambled) Halton sequence, bases 2, 3, 5, ... per entry
    (``scipy.stats.qmc.Halton``), in the baselines' search box: two seeds' points differ in
    every entry, and adding seeds keeps the earlier seeds' starts."""
    from scipy.stats import qmc

    from warp_spacebot.training.orchid.baselines import search_box

    low, high = search_box(space, unbounded_high)
    halton = qmc.Halton(d=len(space.entries), scramble=False)
    halton.fast_forward(seed + 1)
    u = halton.random(1)[0]
    return {name: float(lo + (hi - lo) * x) for name, lo, hi, x in zip(space.names, low, high, u)}


def _start_design(task: str, starts: str, seed: int, grid_designs: int) -> dict[str, float]:
    """The initial design of seed ``seed`` (``OrchidExperimentConfig.starts``)."""
    from warp_spacebot.training.orchid.design_space import design_space_for

    space = design_space_for(task)
    if starts == "init":
        return {e.name: float(e.init) for e in space.entries}
    if starts == "halton":
        return _halton_design(space, seed)
    grid = _grid_designs(space, _grid_points(len(space.entries), grid_designs))
    return grid[seed % len(grid)]


def _learning_curve(run_dir: str, iterations: int) -> list[float | None]:
    """The run's training return per iteration: rsl_rl's ``Train/mean_reward`` (the mean
    return of the last 100 finished training episodes) from the tensorboard files in
    ``run_dir`` (for an iteration logged twice, by a resumed run, the later entry); None where
    an iteration logged none (no training episode had finished yet)."""
    import glob

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    by_step: dict[int, tuple[float, float]] = {}  # step -> (wall time, value)
    for path in glob.glob(os.path.join(glob.escape(run_dir), "events.out.tfevents.*")):
        acc = EventAccumulator(path, size_guidance={"scalars": 0})
        acc.Reload()
        if "Train/mean_reward" in acc.Tags().get("scalars", []):
            for e in acc.Scalars("Train/mean_reward"):
                if int(e.step) not in by_step or e.wall_time >= by_step[int(e.step)][0]:
                    by_step[int(e.step)] = (float(e.wall_time), float(e.value))
    return [by_step[i][1] if i in by_step else None for i in range(iterations)]


def _orchid_cfg(
    task: str,
    controller: str,
    horizon,
    seed: int,
    preset: str,
    tiny: bool,
    start: Mapping[str, float],
):
    from warp_spacebot.training.orchid import orchid_config

    cfg = orchid_config(task, preset, horizon=horizon, controller=controller)
    ppo = _tiny_ppo(cfg.ppo) if tiny else cfg.ppo
    space = cfg.resolved_design_space()
    entries = tuple(dataclasses.replace(e, init=float(start[e.name])) for e in space.entries)
    return dataclasses.replace(
        cfg,
        ppo=dataclasses.replace(ppo, seed=seed),
        design_space=dataclasses.replace(space, entries=entries),
    )


def _ident(system: str, control: str, method: str, task: str, seed: int) -> dict[str, Any]:
    return {
        "experiment": "orchid",
        "system": system,
        "control": control,
        "method": method,
        "task": task,
        "seed": seed,
    }


def orchid_job(
    *,
    system: str,
    control: str,
    method: str,
    task: str,
    horizon: int | str | None = None,
    seed: int,
    preset: str,
    tiny: bool,
    iterations: int | None,
    start: Mapping[str, float],
    eval_envs: int,
    out_root: str,
    key: str,
) -> dict[str, Any]:
    """One ORCHID run (:func:`~warp_spacebot.training.orchid.train_orchid`) into
    ``out_root/runs/key``; without a ``horizon``, PPO alone (:func:`ppo_job`).

    Returns:
        ``{experiment, system, control, method, task, seed, horizon, run, final_return
        (evaluation mean return with the final design), metrics, initial_design, design,
        design_std {name: value}, seconds (learning wall time [s]), env_steps, curve (the
        training return per iteration, :func:`_learning_curve`: ``env_steps / len(curve)``
        steps each)}`` (PPO alone: no ``horizon``; ``design`` is ``start``, ``design_std``
        zeros).
    """
    _torch_one_thread()
    head = _ident(system, control, method, task, seed)
    run_dir = _run_dir(out_root, key)
    if horizon is None:  # PPO alone on the initial design, with ORCHID's PPO budget
        from warp_spacebot.envs.registry import get_task
        from warp_spacebot.training.ppo import evaluate, learn_to, make_runner

        spec = get_task(task)
        ocfg = _orchid_cfg(task, "ppo", 1, seed, preset, tiny, start)
        base = spec.make_train_cfg()
        ppo = dataclasses.replace(ocfg.ppo, critic_obs_groups=base.critic_obs_groups)
        iterations = ppo.max_iterations if iterations is None else iterations
        overrides = {k: float(v) for k, v in start.items()}
        with _console_log(run_dir):  # a killed job resumes from its newest intact checkpoint
            runner = make_runner(task, ppo, log_dir=run_dir, env_overrides=overrides, resume=True)
            learn_to(runner, iterations)
            seconds = runner.train_seconds  # all iterations, resumed ones included
            env = spec.make_env(num_envs=eval_envs, seed=seed + 1, device=ppo.device, **overrides)
            metrics = evaluate(runner.get_inference_policy(), env)
        design, design_std = dict(overrides), {k: 0.0 for k in overrides}
        env_steps = iterations * ppo.num_envs * ppo.num_steps_per_env
    else:
        from warp_spacebot.training.orchid import train_orchid

        cfg = _orchid_cfg(task, control, horizon, seed, preset, tiny, start)
        with _console_log(run_dir):
            res = train_orchid(
                cfg, iterations=iterations, out_dir=run_dir, preset=preset, eval_envs=eval_envs
            )
        head["horizon"] = horizon
        metrics, design, design_std = res.metrics, res.design, res.design_std
        seconds, env_steps = res.seconds, res.env_steps
        iterations = env_steps // (cfg.ppo.num_envs * cfg.ppo.num_steps_per_env)
    return {
        **head,
        "run": key,
        "final_return": float(metrics["mean_return"]),
        "metrics": metrics,
        "initial_design": dict(start),
        "design": design,
        "design_std": design_std,
        "seconds": seconds,
        "env_steps": env_steps,
        "curve": _learning_curve(run_dir, iterations),
    }


def ppo_job(**job: Any) -> dict[str, Any]:
    """PPO alone on the initial design ``start`` with ORCHID's PPO budget: :func:`orchid_job`
    without a ``horizon`` (its other keyword arguments; the same keys less ``horizon``,
    ``design`` is ``start``, ``design_std`` zeros)."""
    if "horizon" in job:
        raise TypeError("ppo_job() got an unexpected keyword argument 'horizon'")
    return orchid_job(**job)


def baseline_job(
    *,
    system: str,
    control: str,
    method: str,
    task: str,
    seed: int,
    preset: str,
    tiny: bool,
    inner_iterations: int,
    trials: int,
    points: int,
    eval_envs: int,
    out_root: str,
    key: str,
) -> dict[str, Any]:
    """One design search (:func:`~warp_spacebot.training.orchid.baselines.run_baseline`) whose inner
    loop is the controller ``control`` (``"ppo"`` or ``"pid"``) trained with ORCHID's PPO of
    the preset for that controller (without the design critic input: the design is fixed).

    Returns:
        As :func:`orchid_job`; ``final_return`` and ``design`` are the best trial's,
        ``design_std`` is None (a search ends on a point), ``seconds``/``env_steps`` the sums
        over trials, ``curve`` the best evaluation return after each trial (``env_steps /
        trials`` steps each), ``trials`` ``[{design, mean_return}]`` (PID: with the trained
        ``gains``).
    """
    from warp_spacebot.envs.registry import get_task
    from warp_spacebot.training.orchid.baselines import BaselineConfig, run_baseline

    _torch_one_thread()
    spec = get_task(task)
    ocfg = _orchid_cfg(task, control, 1, seed, preset, tiny, _start_design(task, "init", 0, 1))
    ppo = dataclasses.replace(ocfg.ppo, critic_obs_groups=spec.make_train_cfg().critic_obs_groups)
    cfg = BaselineConfig(
        task=task,
        method=method,
        controller=control,
        ppo=ppo,
        inner_iterations=inner_iterations,
        trials=trials,
        points=points,
        eval_envs=eval_envs,
        seed=seed,
    )
    run_dir = _run_dir(out_root, key)
    with _console_log(run_dir):  # run_baseline writes (and on a rerun checks) config.json
        rep = run_baseline(cfg, out_dir=run_dir)
    best = rep["best"]
    return {
        **_ident(system, control, method, task, seed),
        "run": key,
        "final_return": float(best["mean_return"]),
        "design": dict(best["design"]),
        "design_std": None,
        "seconds": float(rep["seconds"]),
        "env_steps": int(rep["env_steps"]),
        # the search's best evaluation return so far after each trial (equal steps each)
        "curve": [
            float(v) for v in np.maximum.accumulate([t["mean_return"] for t in rep["trials"]])
        ],
        "trials": [
            {
                "design": t["design"],
                "mean_return": t["mean_return"],
                **({"gains": t["gains"]} if "gains" in t else {}),
            }
            for t in rep["trials"]
        ],
    }


def plan_orchid(
    cfg: OrchidExperimentConfig, out_root: str, only: Sequence[str] | None = None
) -> tuple[list[Job], dict[str, str]]:
    """The jobs of the ORCHID experiment and the skipped parts with their reasons.

    ``only`` (see :func:`select`) chooses settings ``"<system>.<control>.<method>"`` (table
    5.4, the space robot, is ``spacebot experiment space``'s: :func:`plan_space`).
    """
    out_root = os.path.abspath(out_root)
    methods_k = {_horizon_method(k) for k in cfg.horizons}
    ids = [
        i
        for i in orchid_settings()
        if not (
            i.split(".")[2].startswith("orchid-")
            and i.split(".")[1] == "ppo"
            and i.split(".")[2] not in methods_k
        )
    ]
    chosen = select(ids, only)
    skipped: dict[str, str] = {}
    jobs: list[Job] = []
    for seed in range(cfg.seeds):
        for sid in chosen:
            system, control, method = sid.split(".")
            key = f"{sid}.s{seed}"
            task = ORCHID_SYSTEMS[system][1][control]
            common = {
                "system": system,
                "control": control,
                "method": method,
                "task": task,
                "seed": seed,
                "preset": cfg.preset,
                "tiny": cfg.tiny,
                "eval_envs": cfg.eval_envs,
                "out_root": out_root,
                "key": key,
            }
            start = _start_design(task, cfg.starts, seed, cfg.grid_designs)
            if method.startswith("orchid-"):
                k = method[len("orchid-k") :] if method != "orchid-episode" else "episode"
                horizon = int(k) if k != "episode" else "episode"
                jobs.append(
                    Job(
                        key,
                        f"{_PACKAGE}:orchid_job",
                        {
                            **common,
                            "horizon": horizon,
                            "iterations": cfg.iterations,
                            "start": start,
                        },
                    )
                )
            elif method == "ppo":
                jobs.append(
                    Job(
                        key,
                        f"{_PACKAGE}:ppo_job",
                        {**common, "iterations": cfg.iterations, "start": start},
                    )
                )
            else:
                dim = len(start)
                jobs.append(
                    Job(
                        key,
                        f"{_PACKAGE}:baseline_job",
                        {
                            **common,
                            "inner_iterations": cfg.baseline_inner_iterations,
                            "trials": cfg.baseline_trials,
                            "points": _grid_points(dim, cfg.grid_designs),
                        },
                    )
                )
    return jobs, skipped


def run_orchid_experiment(
    cfg: OrchidExperimentConfig,
    out_root: str,
    options: RunOptions | None = None,
) -> dict[str, Any]:
    """Run (or resume) the ORCHID experiment into ``out_root`` and write its report.

    Returns:
        The report (:func:`aggregate_orchid` of every finished job in the folder) with
        ``"skipped"``, ``"failures"`` ``{key: traceback}``, ``"provenance"``
        (:func:`provenance`; ``options.command``: the command line as a list, default
        ``sys.argv``),
        ``"wall_seconds"`` of this invocation and ``"workers"``.
    """
    options = options or RunOptions()
    t0 = time.perf_counter()
    prov = provenance(options.command)  # the code that runs is the checkout's at the start
    jobs, skipped = plan_orchid(
        cfg, out_root, options.only
    )  # bad --only: an error, nothing written
    start_experiment(out_root, "orchid", cfg, jobs, skipped)
    _, failures = _run(jobs, out_root, options, "orchid runs")
    report = aggregate_orchid(load_results(out_root, "orchid"))
    report.update(config=to_jsonable(cfg), skipped=skipped, failures=failures)
    report.update(run_entries(prov, options.command, t0, options.workers))
    report["figures"] = plot_orchid(report, out_root)
    write_json(os.path.join(out_root, "report.json"), report)
    write_text(os.path.join(out_root, "report.md"), orchid_markdown(report))
    return report
