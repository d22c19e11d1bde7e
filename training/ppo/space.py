"""``spacebot train``: PPO (rsl_rl ``OnPolicyRunner``) on one space-robot sub-mission, with the
oracle beside it.

:func:`train_space` runs rsl_rl's own runner on the registry task (its env defaults and its
train config :func:`~warp_spacebot.training.ppo.space_robot_ppo`) in chunks of
``save_interval`` iterations, evaluating the deterministic policy after every chunk
(success rate against env steps, the learning curve) and writing a checkpoint, so a killed
run resumes from its newest intact checkpoint and loses at most one chunk. At the end it
evaluates the policy and the oracle (:class:`~warp_spacebot.control.Oracle`) on the same
evaluation starts and writes the run folder:

* ``run.json``: task, preset, seed, resolved train and env configs and their hash (a
  resumed run refuses another config; the iterations may grow); ``config.json`` as
  :func:`~warp_spacebot.training.ppo.make_runner` writes it;
* ``model_<it>.pt``: checkpoints after ``it`` iterations (plain data, written atomically by
  :func:`~warp_spacebot.training.checkpoint.save_checkpoint`, loaded with
  ``weights_only=True``; a truncated newest one is skipped on resume);
* tensorboard event files (rsl_rl's logger), ``curve.json`` (the learning curve to read; the
  checkpoint holds the same curve and is what a resume trusts);
* ``report.json``: ``{"task", "episodes", "success_rate", "mean_return",
  "mean_final_distance", "end_causes", "env_steps", "seconds", "iterations", "oracle":
  {...}, "curve": [...]}``.

:func:`fly_mission` flies whole missions with the oracle or trained policies (``spacebot
mission``) and writes the best flight as a USD rollout over the telescope and a picture strip.

Presets (:data:`PRESETS`): ``tiny`` (a seconds-long smoke run for tests), ``quick`` (the
budget of the issue: about 15 minutes of one core per sub-mission), ``full`` (4x quick).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict

from warp_spacebot.config_io import from_jsonable, to_jsonable
from warp_spacebot.envs.registry import get_task
from warp_spacebot.envs.rollout import rollout, rsl_rl_policy, summarize
from warp_spacebot.io import write_json
from warp_spacebot.training.checkpoint import (
    check_run_config,
    latest_intact,
    load_checkpoint,
    save_checkpoint,
    write_run_config,
)
from warp_spacebot.training.ppo import PPOConfig, make_runner
from warp_spacebot.training.rsl_compat import start_next_learn_at

__all__ = [
    "PRESETS",
    "TrainPreset",
    "train_space",
    "evaluate_oracle",
    "policy_fn",
    "trained_robot",
    "policy_from_run",
    "read_train_run",
    "fly_mission",
]


@dataclass(frozen=True)
class TrainPreset:
    """A training budget.

    Attributes:
        iterations: PPO iterations (each ``num_envs * num_steps_per_env`` env steps).
        eval_every: Evaluate and checkpoint every this many iterations.
        eval_episodes: Episodes of every evaluation (and of the final one).
        overrides: :class:`~warp_spacebot.training.ppo.PPOConfig` fields replaced.
    """

    iterations: int
    eval_every: int
    eval_episodes: int
    overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)


#: Budgets. ``quick``: 3.3 M env steps (400 iterations of 256 x 32), about 13 minutes of one
#: free core (1.6 s an iteration and 7 s an evaluation of 64 episodes, measured on
#: outer-BP relocate-payload); relocate-payload was still climbing at 320.
PRESETS: dict[str, TrainPreset] = {
    "tiny": TrainPreset(
        2,
        1,
        4,
        {
            "num_envs": 4,
            "num_steps_per_env": 8,
            "actor_hidden_dims": (16,),
            "critic_hidden_dims": (16,),
        },
    ),
    "quick": TrainPreset(400, 20, 64),
    "full": TrainPreset(1280, 40, 100),
}


#: The run's config file (``config.json`` is the one :func:`make_runner` writes).
RUN_FILE = "run.json"


class _Runner(OnPolicyRunner):
    """rsl_rl's runner without its own checkpoint files: :func:`train_space` writes them
    (atomically, with the run's wall time) after every chunk."""

    def save(self, path: str, infos: dict | None = None) -> None:
        """Write nothing (see the class docstring)."""


def policy_fn(runner, env=None) -> Callable[[dict], torch.Tensor]:
    """The runner's deterministic policy as an ``obs dict -> actions`` callable.

    With ``env`` (the native env it acts on), a ``Discrete`` env gets the action index
    (:func:`~warp_spacebot.envs.rollout.rsl_rl_policy`, the mapping of training); without it
    the raw continuous actions (the space robot's).
    """
    if env is not None:
        return rsl_rl_policy(runner.get_inference_policy(), env)
    pol = runner.get_inference_policy()

    def act(obs: dict) -> torch.Tensor:
        n = next(iter(obs.values())).shape[0]
        return pol(TensorDict(obs, batch_size=[n]))

    return act


def evaluate_oracle(
    task: str, episodes: int = 64, seed: int = 1, **env_overrides: Any
) -> dict[str, Any]:
    """The task's reference controller's (:func:`~warp_spacebot.control.reference_controller`:
    the arm oracle on the ``-arm`` tasks) :func:`~warp_spacebot.envs.rollout.summarize` on
    ``task``."""
    from warp_spacebot.control import reference_controller

    env = get_task(task).make_env(num_envs=min(episodes, 64), seed=seed, **env_overrides)
    return summarize(rollout(env, reference_controller(env), episodes))


def train_space(
    task: str,
    out: str | os.PathLike,
    preset: str = "quick",
    *,
    seed: int = 0,
    iterations: int | None = None,
    env_overrides: Mapping[str, Any] | None = None,
    train_overrides: Mapping[str, Any] | None = None,
    oracle: bool = True,
    progress: bool = True,
) -> dict[str, Any]:
    """Train PPO on ``task`` into the run folder ``out`` (module docstring).

    Args:
        task: A registered task (any, the space robot's sub-missions in particular).
        out: Run folder; an existing run of the same config resumes.
        preset: A :data:`PRESETS` key.
        seed: Seed of torch and the envs.
        iterations: Override the preset's iterations.
        env_overrides: Env config fields (e.g. ``{"curriculum": True}``).
        train_overrides: :class:`~warp_spacebot.training.ppo.PPOConfig` fields.
        oracle: Also evaluate the oracle (space-robot tasks) for the report.
        progress: Show a progress bar.

    Returns:
        The report (also written as ``report.json``).

    Raises:
        ValueError: Unknown preset, bad iterations, or ``out`` holds another config's run.
    """
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r} is not allowed: choose one of {list(PRESETS)}")
    p = PRESETS[preset]
    iterations = p.iterations if iterations is None else iterations
    if not (isinstance(iterations, int) and iterations >= 1):
        raise ValueError(f"iterations={iterations!r} is not allowed: give an int >= 1")
    spec = get_task(task)
    cfg: PPOConfig = spec.make_train_cfg()
    cfg = dataclasses.replace(
        cfg,
        seed=seed,
        save_interval=p.eval_every,
        **dict(p.overrides),
        **dict(train_overrides or {}),
    )
    env_overrides = dict(env_overrides or {})
    out = Path(out)
    config = {
        "task": task,
        "preset": preset,
        "seed": seed,
        "iterations": iterations,
        "train": to_jsonable(cfg),
        "env": to_jsonable(spec.make_env_cfg(num_envs=cfg.num_envs, seed=seed, **env_overrides)),
    }
    # refuses a folder of another config; the iterations may grow on a resume
    check_run_config(out, config, ignore=("iterations",), filename=RUN_FILE)
    out.mkdir(parents=True, exist_ok=True)
    with contextlib.redirect_stdout(io.StringIO()):
        runner = make_runner(
            task, cfg, log_dir=str(out), env_overrides=env_overrides, runner_class=_Runner
        )
    write_run_config(out, config, ignore=("iterations",), filename=RUN_FILE)
    # evaluated on the task's own start distribution (no curriculum)
    eval_overrides = {k: v for k, v in env_overrides.items() if k != "curriculum"}
    eval_env = spec.make_env(num_envs=min(p.eval_episodes, 64), seed=seed + 1, **eval_overrides)
    curve_path = out / "curve.json"
    curve: list[dict[str, Any]] = []
    done, seconds = 0, 0.0
    newest = latest_intact(out)  # a truncated newest file is skipped (with a warning)
    if newest is not None:
        state = load_checkpoint(newest)
        runner.alg.load(state, None, True)
        done = int(state["iter"])
        infos = state.get("infos") or {}
        seconds = float(infos.get("seconds", 0.0))
        # the checkpoint is the commit point: the curve travels in it, so a kill between the
        # checkpoint and curve.json (a view for readers) loses no entry
        curve = [dict(c) for c in infos.get("curve", [])]
    steps_per_it = cfg.num_envs * cfg.num_steps_per_env
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=iterations, initial=done, desc=task, unit="it", leave=False)
    while done < iterations:
        chunk = min(p.eval_every, iterations - done)
        start_next_learn_at(runner, done)  # rsl_rl would redo the last one
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            runner.learn(num_learning_iterations=chunk)
        seconds += time.perf_counter() - t0
        done += chunk
        s = summarize(rollout(eval_env, policy_fn(runner, eval_env), p.eval_episodes))
        curve.append(
            {
                "iteration": done,
                "env_steps": done * steps_per_it,
                "seconds": seconds,
                "success_rate": s["success_rate"],
                "mean_return": s["mean_return"],
                "mean_final_distance": s["mean_final_distance"],
            }
        )
        runner.alg.train_mode()
        save_checkpoint(
            out / f"model_{done}.pt",
            {**runner.alg.save(), "iter": done, "infos": {"seconds": seconds, "curve": curve}},
        )
        write_json(curve_path, curve)
        if bar is not None:
            bar.update(chunk)
            bar.set_postfix(success=f"{s['success_rate']:.2f}")
    if bar is not None:
        bar.close()
    final = summarize(rollout(eval_env, policy_fn(runner, eval_env), p.eval_episodes))
    report: dict[str, Any] = {
        "task": task,
        **final,
        "env_steps": done * steps_per_it,
        "seconds": seconds,
        "iterations": done,
        "preset": preset,
        "seed": seed,
        "curve": curve,
    }
    if oracle and task.startswith("space-robot/"):
        report["oracle"] = evaluate_oracle(task, p.eval_episodes, seed + 1, **eval_overrides)
    write_json(out / "report.json", report, allow_nan=False)
    return report


def report_line(report: Mapping[str, Any]) -> str:
    """One line: policy (and oracle) success, return, distance [m], env steps, time [s]; for a
    classic (non-space-robot) task the return and mean episode length [steps]."""
    if not str(report["task"]).startswith("space-robot/"):
        # a classic task has no success event nor target distance: its score is the return
        return (
            f"{report['task']}: return {report['mean_return']:.1f}, episode length "
            f"{report['mean_length']:.1f} steps, {report['env_steps']} env steps, "
            f"{report['seconds']:.0f} s"
        )
    dist = report["mean_final_distance"]
    line = (
        f"{report['task']}: success {report['success_rate']:.2f}, return "
        f"{report['mean_return']:.1f}, final distance "
        f"{'n/a' if dist is None or math.isnan(dist) else f'{dist:.3f} m'}, "
        f"{report['env_steps']} env steps, {report['seconds']:.0f} s"
    )
    if "oracle" in report:
        o = report["oracle"]
        line += f"; oracle success {o['success_rate']:.2f}, return {o['mean_return']:.1f}"
    return line


# ---------------------------------------------------------------------------------------------
# Whole missions
# ---------------------------------------------------------------------------------------------


def read_train_run(run_dir: str | os.PathLike) -> tuple[dict[str, Any], PPOConfig]:
    """``run.json`` of a ``spacebot train`` run folder and its train config, checked before
    any model is built: readable JSON, a registered task, a valid
    :class:`~warp_spacebot.training.ppo.PPOConfig` whose class names are allow-listed
    (:mod:`~warp_spacebot.training.class_names`: an edited file imports nothing else).

    Raises:
        ValueError: No ``run.json``, or one that is unreadable or not a train run's (the
            message names the file and the field).
    """
    from warp_spacebot.envs.registry import names

    meta = Path(run_dir) / RUN_FILE
    if not meta.is_file():
        raise ValueError(
            f"{str(run_dir)!r} has no {RUN_FILE}; allowed: a spacebot train run folder"
        )
    try:
        info = json.loads(meta.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(
            f"{str(meta)!r} cannot be read ({type(exc).__name__}: {exc}); allowed: the "
            f"{RUN_FILE} spacebot train wrote"
        ) from None
    if not (isinstance(info, dict) and isinstance(info.get("train"), dict)):
        raise ValueError(
            f"{str(meta)!r} has no 'train' object; allowed: the {RUN_FILE} spacebot train wrote"
        )
    if info.get("task") not in names():
        raise ValueError(
            f"{str(meta)!r}: task={info.get('task')!r} is not a registered task "
            "(see spacebot tasks)"
        )
    unknown = sorted(set(info["train"]) - {f.name for f in dataclasses.fields(PPOConfig)})
    if unknown:
        raise ValueError(f"{str(meta)!r}: train has unknown fields {unknown}")
    try:  # the one JSON -> config path
        cfg = from_jsonable(PPOConfig, info["train"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{str(meta)!r}: {exc}") from None
    return info, cfg


def trained_robot(info: Mapping[str, Any]):
    """The :class:`~warp_spacebot.design.RobotDesign` a ``spacebot train`` run flew (its
    ``run.json`` ``info``, :func:`read_train_run`): the stored design file's robot, else its
    task's registry robot."""
    from warp_spacebot.design import RobotDesign

    stored = (info.get("env") or {}).get("design")
    if stored is not None:
        return from_jsonable(RobotDesign, stored)
    return get_task(info["task"]).make_env_cfg().resolved_design()


def policy_from_run(run_dir: str | os.PathLike) -> Callable[[dict], torch.Tensor]:
    """The deterministic policy of a ``spacebot train`` run folder (its newest intact
    checkpoint, loaded with ``weights_only=True``).

    Raises:
        ValueError: No ``run.json`` or a bad one (:func:`read_train_run`), or no loadable
            checkpoint in ``run_dir``.
    """
    run_dir = Path(run_dir)
    info, cfg = read_train_run(run_dir)
    newest = latest_intact(run_dir)
    if newest is None:
        raise ValueError(f"{str(run_dir)!r} holds no loadable model_<it>.pt checkpoint")
    env_overrides = {}
    stored = (info.get("env") or {}).get("design")
    if stored is not None:  # trained on a design file's robot (spacebot train --design)
        from warp_spacebot.design import RobotDesign

        env_overrides["design"] = from_jsonable(RobotDesign, stored)
    with contextlib.redirect_stdout(io.StringIO()):
        runner = make_runner(
            info["task"],
            dataclasses.replace(cfg, num_envs=1),
            env_overrides=env_overrides,
            runner_class=_Runner,
        )
    runner.alg.load(load_checkpoint(newest), None, True)
    return policy_fn(runner)


def fly_mission(
    mission: str,
    policies: Mapping[str, Any],
    out: str | os.PathLike | None = None,
    *,
    episodes: int = 8,
    seed: int = 1,
    usd: bool = True,
    design: Mapping[str, float] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Fly whole missions (:class:`~warp_spacebot.control.mission_runner.MissionRunner`):
    every robot through the four sub-missions, the state carried.

    Args:
        mission: ``"inner-bp"``, ``"outer-bp"`` or ``"pm"``.
        policies: Sub-mission key -> ``"oracle"``, a ``spacebot train`` run folder, or a
            policy callable.
        out: Folder for ``mission.json`` and, with ``usd``, the best successful robot's
            ``rollout.usda`` (over the telescope) and ``strip.png``; ``None``: nothing written.
        episodes: Robots (one mission each, in parallel).
        seed: Seed of the start states.
        usd: Write the rollout stage and its picture strip.
        design: Design entries ``{name: value}`` of
            :attr:`~warp_spacebot.envs.space_robot.SpaceRobotEnv.design_names` (e.g. an
            ORCHID design: ``l2``, ``dx``, ``m_sc``) that every robot flies with, set at each
            reset as in ORCHID's training; ``None``: the mission's Ta-DAH robot.
        overrides: :class:`~warp_spacebot.envs.space_robot.SpaceRobotConfig` fields for
            every sub-mission (:func:`~warp_spacebot.control.mission_runner.mission_configs`).

    Returns:
        :meth:`MissionReport.summary` plus ``"policies"`` (what flew each sub-mission) and
        the written files.
    """
    from warp_spacebot.control.mission_runner import MissionRunner, mission_configs
    from warp_spacebot.missions.names import mission_key

    pols, names = {}, {}
    for key, p in policies.items():
        if isinstance(p, (str, os.PathLike)) and str(p) != "oracle":
            pols[key], names[key] = policy_from_run(p), str(p)
        else:
            pols[key], names[key] = p, (p if isinstance(p, str) else "callable")
    # configs built here: a ``design`` override (a RobotDesign) is a config field, while
    # MissionRunner's own ``design`` argument is a design row
    configs = mission_configs(mission_key(mission), episodes, seed=seed, **dict(overrides or {}))
    runner = MissionRunner(mission, pols, num_envs=episodes, configs=configs)
    robot = runner.envs["relocate"].robot_design
    if design is not None:
        from warp_spacebot.training.orchid.mission import mission_robot

        runner.design = runner.envs["relocate"].design_row(design)
        robot = mission_robot(mission, design, robot.nm)
    report = runner.run(record=usd and out is not None)
    summary = {**report.summary(), "policies": names, "seed": seed}
    if design is not None:
        summary["design"] = dict(design)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        ok = report.mission_success
        if usd and ok.any():
            from warp_spacebot.usd import render_stage, write_rollout_stage

            best = int(np.argmin(np.where(ok, report.mission_time, np.inf)))
            env = runner.envs["relocate"]
            stage = write_rollout_stage(
                out / "rollout.usda",
                robot.replace(payload=type(robot.payload)()),
                runner.trajectory,
                env.cfg.control_period,
                env_ids=[best],
                placement=np.array([0, 0, 0, 0, 0, 0, 1.0]),
            )
            summary["rollout"] = {
                "robot": best,
                "stage": str(stage),
                "strip": str(render_stage(stage, out / "strip.png")),
            }
        write_json(out / "mission.json", summary)
    return summary
