"""The space-robot experiment's jobs (table 5.4, sec. 5.2.7), their plan and the experiment run.

One job per (mission, robot, seed), :func:`space_job`:

* ``orchid``: hard-gated ORCHID on the mission
  (:func:`~warp_spacebot.training.orchid.mission.train_mission_orchid`; one design shared by
  the four sub-missions, one actor-critic each, the run's checkpoint resumes);
* ``tadah``: the mission's Ta-DAH robot with plain PPO per sub-mission
  (:func:`~warp_spacebot.training.orchid.mission.train_mission_ppo`), the same PPO config, env
  settings and iterations.

Both are then scored the same way, on the same evaluation starts (seeded by the run's seed):
every sub-mission from its own starts with the learned policy and with the oracle
(:class:`~warp_spacebot.control.Oracle`) on the same robot (how much of a gap is the design,
how much the controller), and the whole mission flown by ``mission_robots`` robots with the
state carried (:func:`~warp_spacebot.training.ppo.space.fly_mission`), with the policies
and with the oracle. ORCHID's robots fly with the final design set at every reset, as in
its training. An ORCHID job writes the best whole-mission flight of its policies and of the
oracle (where a robot completed the mission) as USD rollouts over the telescope with picture
strips.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

from warp_spacebot.config_io import to_jsonable
from warp_spacebot.io import write_json, write_text
from warp_spacebot.training.experiments.common import (
    _PACKAGE,
    RunOptions,
    _console_log,
    _run,
    _run_dir,
    _torch_one_thread,
    load_results,
    provenance,
    read_experiment,
    run_entries,
    select,
    start_experiment,
)
from warp_spacebot.training.experiments.space_config import SpaceExperimentConfig, space_settings
from warp_spacebot.training.experiments.space_report import (
    aggregate_space,
    plot_space,
    space_markdown,
    write_design_stages,
)
from warp_spacebot.training.parallel import Job, read_result

__all__ = ["space_job", "plan_space", "run_space_experiment", "gradient_split"]

#: Offset of the evaluation seeds (run seed s evaluates on starts seeded 1000 + s).
EVAL_SEED = 1000


def _summary_row(s: Mapping[str, Any]) -> dict[str, Any]:
    keep = ("episodes", "success_rate", "mean_return", "max_return", "mean_final_distance")
    return {**{k: s[k] for k in keep}, "end_causes": dict(s["end_causes"])}


def _score(cfg, design, policies, episodes: int, seed: int) -> dict[str, dict[str, Any]]:
    """Per sub-mission ``{"ppo": summary, "oracle": summary}`` on the same starts."""
    from warp_spacebot.control import Oracle
    from warp_spacebot.envs.rollout import rollout, rsl_rl_policy, summarize
    from warp_spacebot.envs.space_robot import SpaceRobotEnv

    out = {}
    n = min(episodes, 100)
    for k, key in enumerate(cfg.sub_missions):
        row = {}
        for who in ("ppo", "oracle"):  # a fresh env each: both see the same seeded starts
            env = SpaceRobotEnv(cfg.env_cfg(key, num_envs=n, seed=seed + k, curriculum=False))
            reset = {"design": env.design_row(design or {})}
            policy = rsl_rl_policy(policies[key], env) if who == "ppo" else Oracle(env)
            row[who] = _summary_row(summarize(rollout(env, policy, episodes, reset_kwargs=reset)))
        out[key] = row
    return out


def _fly(mission, design, policies, robots: int, seed: int, overrides, out, usd: bool):
    """Whole missions with the policies and with the oracle (``fly_mission``'s summaries)."""
    from tensordict import TensorDict

    from warp_spacebot.training.ppo.space import fly_mission

    wrapped = {
        k: (lambda obs, p=p: p(TensorDict(obs, batch_size=[robots]))) for k, p in policies.items()
    }
    res = {}
    for who, pols in (("ppo", wrapped), ("oracle", {k: "oracle" for k in policies})):
        s = fly_mission(
            mission,
            pols,
            None if out is None else os.path.join(out, f"mission-{who}"),
            episodes=robots,
            seed=seed,
            usd=usd,
            design=design,
            overrides=overrides,
        )
        s.pop("policies", None)
        res[who] = s
    return res


def _mission_cfg(
    mission,
    seed,
    preset,
    iterations,
    eval_episodes,
    curriculum,
    design_samples,
    physics_gradient_only=False,
):
    """The :class:`~warp_spacebot.training.orchid.mission.MissionOrchidConfig` of a job (both
    robots train with its PPO config and env settings)."""
    from warp_spacebot.training.orchid.mission import mission_orchid_config

    return mission_orchid_config(
        mission,
        preset,
        seed=seed,
        iterations=iterations,
        eval_episodes=eval_episodes,
        env_overrides={"curriculum": True} if curriculum else {},
        design_samples=design_samples,
        critic_design_gradient=not physics_gradient_only,
    )


def space_job(
    *,
    mission: str,
    method: str,
    seed: int,
    preset: str,
    iterations: int,
    eval_episodes: int,
    mission_robots: int,
    curriculum: bool,
    design_samples: int | None,
    out_root: str,
    key: str,
    physics_gradient_only: bool = False,
) -> dict[str, Any]:
    """One robot of table 5.4 on one mission and seed: train, score, fly (module docstring).

    Args:
        mission: Mission name.
        method: ``"orchid"`` or ``"tadah"``.
        seed: Seed of the training (sub-mission k: ``seed + k``) and of the evaluation starts
            (``EVAL_SEED + seed``).
        preset: :data:`~warp_spacebot.training.orchid.mission.MISSION_PRESETS` key.
        iterations: Learning iterations per sub-mission.
        eval_episodes: Episodes per sub-mission evaluation.
        mission_robots: Robots of the whole-mission flights.
        curriculum: Train with the start-radius curriculum.
        design_samples: ORCHID's J_v transitions per rollout (None: all).
        physics_gradient_only: ORCHID's J_v through the physics alone (the critic's design
            input detached).
        out_root: Experiment folder.
        key: Job key (its run folder ``runs/<key>``).

    Returns:
        ``{"experiment": "space", "mission", "method", "seed", "iterations",
        "env_steps_per_sub_mission", "seconds", "nm", "initial_design", "design", "design_std",
        "trajectory", "design_names", "sub_missions": {key: {"ppo", "oracle"}},
        "whole_mission": {"ppo", "oracle"}, "run"}``.
    """
    from warp_spacebot.training.orchid.mission import train_mission_orchid, train_mission_ppo

    _torch_one_thread()
    run_dir = _run_dir(out_root, key)
    cfg = _mission_cfg(
        mission,
        seed,
        preset,
        iterations,
        eval_episodes,
        curriculum,
        design_samples,
        physics_gradient_only,
    )
    space = cfg.resolved_design_space()
    initial = dict(zip(space.names, space.tensor("init").tolist()))
    with _console_log(run_dir):
        if method == "orchid":
            res = train_mission_orchid(cfg, out_dir=run_dir, evaluate=False)
            design, design_std, seconds = res.design, res.design_std, res.seconds
            policies = res.trainer.policies()
            trajectory = [h["mean"] for h in res.trainer.history]
        elif method == "tadah":
            runners, seconds = train_mission_ppo(cfg, out_dir=run_dir)
            design, design_std, trajectory = dict(initial), {n: 0.0 for n in initial}, []
            policies = {k: r.get_inference_policy() for k, r in runners.items()}
        else:
            raise ValueError(f"method={method!r}; allowed: 'orchid', 'tadah'")
        eval_seed = EVAL_SEED + seed
        scores = _score(
            cfg, design if method == "orchid" else None, policies, eval_episodes, eval_seed
        )
        overrides = {k: v for k, v in cfg.env_overrides.items() if k != "curriculum"}
        whole = _fly(
            mission,
            design if method == "orchid" else None,
            policies,
            mission_robots,
            eval_seed,
            overrides,
            run_dir,
            usd=method == "orchid",
        )
    for flight in whole.values():
        roll = flight.get("rollout")
        if roll:  # paths relative to the experiment folder (it may move; results/ is committed)
            for k in ("stage", "strip"):
                roll[k] = os.path.relpath(roll[k], out_root).replace(os.sep, "/")
    p = cfg.ppo
    return to_jsonable(
        {
            "experiment": "space",
            "mission": mission,
            "method": method,
            "seed": seed,
            "run": key,
            "iterations": iterations,
            "env_steps_per_sub_mission": iterations * p.num_envs * p.num_steps_per_env,
            "seconds": seconds,
            "nm": cfg.nm,
            "design_names": list(space.names),
            "initial_design": initial,
            "design": design,
            "design_std": design_std,
            "trajectory": trajectory,
            "sub_missions": scores,
            "whole_mission": whole,
        }
    )


def gradient_split(out_root: str, seed: int = 0) -> dict[str, Any]:
    """Where the final ORCHID designs' gradients come from: for every finished ORCHID run of
    the experiment folder (its checkpoint in ``runs/<key>``),
    :func:`~warp_spacebot.training.orchid.mission.design_gradient_split` at its final state,
    written to ``design_gradients.json`` (the report shows it when present).

    Args:
        out_root: The experiment folder.
        seed: Torch seed of the probing rollouts.

    Returns:
        Job key -> sub-mission -> the split.
    """
    import torch

    from warp_spacebot.training.orchid.mission import (
        CHECKPOINT,
        MissionOrchid,
        design_gradient_split,
    )
    from warp_spacebot.training.orchid.mission_config import mission_config_as_stored

    planned = (read_experiment(out_root) or {}).get("jobs", [])  # keys checked again
    out = {}
    for job in planned:
        kw = job["kwargs"]
        ckpt = os.path.join(_run_dir(out_root, job["key"]), CHECKPOINT)
        done = read_result(os.path.join(out_root, "jobs", f"{job['key']}.json"))[0] is not None
        if kw["method"] != "orchid" or not done or not os.path.isfile(ckpt):
            continue
        cfg = _mission_cfg(
            kw["mission"],
            kw["seed"],
            kw["preset"],
            kw["iterations"],
            kw["eval_episodes"],
            kw["curriculum"],
            kw["design_samples"],
            kw.get("physics_gradient_only", False),  # absent from earlier experiment folders
        )
        stored = os.path.join(_run_dir(out_root, job["key"]), "config.json")
        if os.path.isfile(stored):  # the critic and design update the run trained with
            with open(stored) as f:
                cfg = mission_config_as_stored(cfg, json.load(f))
        torch.manual_seed(seed)
        trainer = MissionOrchid(cfg)
        trainer.load(ckpt)
        out[job["key"]] = {
            "names": list(trainer.space.names),
            "sub_missions": design_gradient_split(trainer),
        }
    write_json(os.path.join(out_root, "design_gradients.json"), out)
    return out


def plan_space(
    cfg: SpaceExperimentConfig, out_root: str, only: Sequence[str] | None = None
) -> list[Job]:
    """The jobs of the space-robot experiment; ``only`` (see
    :func:`~warp_spacebot.training.experiments.select`) chooses settings
    ``"<mission>.<method>"`` (e.g. ``inner-bp``, ``orchid``, ``pm.tadah``)."""
    out_root = os.path.abspath(out_root)
    chosen = select(space_settings(cfg.missions), only)
    jobs = []
    # mission by mission (a cut-short experiment has whole missions), ORCHID first in each
    # (the long runs start first)
    for sid in chosen:
        for seed in range(cfg.seeds):
            mission, method = sid.split(".")
            key = f"{sid}.s{seed}"
            kwargs = {
                "mission": mission,
                "method": method,
                "seed": seed,
                "preset": cfg.mission_preset,
                "iterations": cfg.iterations,
                "eval_episodes": cfg.eval_episodes,
                "mission_robots": cfg.mission_robots,
                "curriculum": cfg.curriculum,
                "design_samples": cfg.design_samples,
                "out_root": out_root,
                "key": key,
            }
            if cfg.physics_gradient_only:  # earlier folders' job kwargs stay as they were
                kwargs["physics_gradient_only"] = True
            jobs.append(Job(key, f"{_PACKAGE}:space_job", kwargs))
    return jobs


def write_space_report(out_root: str, cfg: SpaceExperimentConfig, **extra: Any) -> dict[str, Any]:
    """Aggregate every finished job in ``out_root`` into ``report.json``, ``report.md``, the
    figures and the final ORCHID designs as USD robots (``designs/``); returns the report."""
    report = aggregate_space(load_results(out_root, "space"))
    report.update(config=to_jsonable(cfg), **extra)
    grads = os.path.join(out_root, "design_gradients.json")
    found, why = read_result(grads)  # gradient_split's, where it was run
    if why is not None:
        warnings.warn(f"leaving out the damaged {grads!r} ({why}); rerun with "
                      "--design-gradients to rewrite it", UserWarning, stacklevel=2)  # fmt: skip
    elif found is not None:
        report["design_gradients"] = found
    report["figures"] = plot_space(report, out_root)
    report["usd_designs"] = write_design_stages(report, out_root)
    write_json(os.path.join(out_root, "report.json"), report)
    write_text(os.path.join(out_root, "report.md"), space_markdown(report))
    return report


def run_space_experiment(
    cfg: SpaceExperimentConfig,
    out_root: str,
    options: RunOptions | None = None,
    *,
    design_gradients: bool = False,
) -> dict[str, Any]:
    """Run (or resume) the space-robot experiment into ``out_root`` and write its report.

    Returns:
        The report (:func:`aggregate_space` of every finished job in the folder) with
        ``"failures"`` ``{key: traceback}``, ``"provenance"``
        (:func:`~warp_spacebot.training.experiments.common.provenance`: command, commit,
        machine; ``options.command``: the command line as a list, default ``sys.argv``),
        ``"wall_seconds"`` of this invocation and ``"workers"``. With ``design_gradients``
        :func:`gradient_split` runs on the finished ORCHID runs first (about half a minute a
        run) and the report shows it.
    """
    options = options or RunOptions()
    t0 = time.perf_counter()
    prov = provenance(options.command)  # the code that runs is the checkout's at the start
    jobs = plan_space(cfg, out_root, options.only)  # bad --only: an error, nothing written
    start_experiment(out_root, "space", cfg, jobs, {})
    _, failures = _run(jobs, out_root, options, "space runs")
    if design_gradients:
        gradient_split(out_root)
    return write_space_report(
        out_root, cfg, failures=failures, **run_entries(prov, options.command, t0, options.workers)
    )
