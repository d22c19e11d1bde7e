"""``spacebot train``, ``spacebot oracle`` and ``spacebot mission``: options only; the work is
imported when run (:mod:`warp_spacebot.training.space_train`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from warp_spacebot.cli import (
    bounded_int,
    check_out_file,
    check_out_folder,
    check_task,
    positive_int,
    seed_int,
    user_errors,
)
from warp_spacebot.errors import UsageError

__all__ = ["register"]

MISSIONS = ("inner-bp", "outer-bp", "pm")

#: Most ``--episodes``: a mission flies them all as parallel envs (their state, trajectory
#: record and rollout in memory), the oracle 64 at a time; the thesis evaluates 64-100.
MAX_EPISODES = 10_000


def register(subparsers) -> None:
    """Add ``train``, ``oracle`` and ``mission`` to the ``spacebot`` command line."""
    fmt = argparse.ArgumentDefaultsHelpFormatter
    t = subparsers.add_parser(
        "train",
        help="PPO (rsl_rl) on a task, the oracle beside it (space-robot sub-missions)",
        description="Train PPO on a registered task into a run folder (resumable: a rerun "
        "with the same folder continues), then evaluate the deterministic policy "
        "and, for space-robot tasks, the oracle on the same starts; writes "
        "report.json.",
        formatter_class=fmt,
    )
    t.add_argument("--task", default="space-robot/inner-bp/relocate", help="registered task")
    t.add_argument(
        "--preset",
        default="quick",
        choices=("tiny", "quick", "full"),
        help="budget: tiny (seconds), quick (about 15 min of one core), full (4x)",
    )
    t.add_argument(
        "--out",
        default=None,
        help="run folder (default runs/train/<task>); an existing run resumes",
    )
    t.add_argument(
        "--iterations", type=positive_int, default=None, help="override the preset's PPO iterations"
    )
    t.add_argument("--seed", type=seed_int, default=0, help="seed of torch and the envs")
    t.add_argument(
        "--no-curriculum",
        action="store_true",
        help="space robot: train on the full start shell from the first "
        "iteration (by default the start radius grows with the success rate)",
    )
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument(
        "--design",
        default=None,
        metavar="FILE",
        help="space robot: fly this robot (a design file of spacebot tadah, e.g. "
        "runs/tadah/design.json) instead of the mission's default",
    )
    t.set_defaults(func=_train)
    o = subparsers.add_parser(
        "oracle",
        help="the reference controller on a space-robot sub-mission",
        description="Run the oracle (warp_spacebot.control.Oracle) on a space-robot task and "
        "print (and write) its success rate, mean return and final distance.",
        formatter_class=fmt,
    )
    o.add_argument(
        "--task",
        default="space-robot/inner-bp/relocate",
        help="space-robot/<mission>/<sub-mission>",
    )
    o.add_argument(
        "--episodes",
        type=bounded_int(MAX_EPISODES),
        default=64,
        help=f"episodes (64 envs at a time), at most {MAX_EPISODES}",
    )
    o.add_argument("--seed", type=seed_int, default=1, help="seed of the start states")
    o.add_argument("--json", default=None, help="also write the result to this JSON file")
    o.set_defaults(func=_oracle)
    m = subparsers.add_parser(
        "mission",
        help="fly a whole mission (four sub-missions, state carried) with the "
        "oracle or trained policies",
        description="Fly every robot through a mission's four sub-missions with the oracle "
        "or trained policies; writes mission.json and, for the best successful "
        "robot, rollout.usda over the telescope and strip.png.",
        formatter_class=fmt,
    )
    m.add_argument("--mission", default="inner-bp", choices=MISSIONS)
    m.add_argument(
        "--policies",
        nargs=4,
        default=["oracle"] * 4,
        metavar=("RELOCATE", "GRASP", "RELOCATE_PAYLOAD", "FINE"),
        help="per sub-mission: 'oracle' or a spacebot train run folder",
    )
    m.add_argument(
        "--episodes",
        type=bounded_int(MAX_EPISODES),
        default=8,
        help=f"robots, one mission each (all in parallel), at most {MAX_EPISODES}",
    )
    m.add_argument("--seed", type=seed_int, default=1, help="seed of the start states")
    m.add_argument("--out", default="runs/mission", help="run folder")
    m.add_argument("--no-usd", action="store_true", help="no rollout stage and strip")
    m.add_argument(
        "--design",
        default=None,
        metavar="FILE",
        help="fly this robot (a design file of spacebot tadah) instead of the mission's default",
    )
    m.set_defaults(func=_mission)


def _train(args) -> int:
    task = check_task(args.task)
    out = check_out_folder(args.out or Path("runs") / "train" / task.replace("/", "_"))
    from warp_spacebot.training.space_train import report_line, train_space

    env = {} if args.no_curriculum or not task.startswith("space-robot/") else {"curriculum": True}
    if getattr(args, "design", None) is not None:
        if not task.startswith("space-robot/"):
            raise UsageError(f"--design needs a space-robot task; got --task {task!r}")
        from warp_spacebot.tadah.design_file import design_option

        env["design"] = design_option(args.design)
    from warp_spacebot.training.run_lock import run_lock

    with run_lock(out, "train"):  # one writer per run folder
        report = train_space(
            task,
            out,
            args.preset,
            seed=args.seed,
            iterations=args.iterations,
            env_overrides=env,
            progress=not args.no_progress,
        )
    print(report_line(report))
    print(f"wrote {out / 'report.json'}")
    return 0


def _oracle(args) -> int:
    task = check_task(args.task)
    if not task.startswith("space-robot/"):
        raise UsageError(
            f"--task {task!r} is not a space-robot task; allowed: "
            "space-robot/<mission>/<sub-mission> (see spacebot tasks)"
        )
    if args.json is not None:
        check_out_file(args.json, "--json", (".json",))
    import json

    from warp_spacebot.io import write_json
    from warp_spacebot.training.space_train import evaluate_oracle

    s = evaluate_oracle(task, args.episodes, args.seed)
    result = {
        "task": task,
        "episodes": s["episodes"],
        "success_rate": s["success_rate"],
        "mean_return": s["mean_return"],
        "mean_final_distance": s["mean_final_distance"],
        "end_causes": s["end_causes"],
        "mean_length": s["mean_length"],
    }
    print(json.dumps(result))
    if args.json:
        write_json(args.json, result)
    return 0


def _mission(args) -> int:
    for p in args.policies:
        if p != "oracle" and not (Path(p) / "run.json").is_file():
            raise UsageError(
                f"--policies {p!r} is neither 'oracle' nor a spacebot train run "
                "folder (with run.json); allowed: 'oracle' or such a folder"
            )
    from warp_spacebot.tadah.design_file import design_option

    robot = design_option(getattr(args, "design", None))
    out = check_out_folder(args.out)
    from warp_spacebot.envs.registry import get_task
    from warp_spacebot.training.space_train import read_train_run, trained_robot

    nm = (
        robot or get_task(f"space-robot/{args.mission}/relocate").make_env_cfg().resolved_design()
    ).nm
    for p in args.policies:  # every run.json checked (class names included) before flying
        if p != "oracle":
            with user_errors():
                trained = trained_robot(read_train_run(p)[0]).nm
            if trained != nm:  # its observations and actions are another robot's
                raise UsageError(
                    f"--policies {p!r} was trained on a {trained}-joint robot and this mission "
                    f"flies a {nm}-joint one"
                    + (f" (--design {args.design})" if robot is not None else "")
                    + "; allowed: a run of a robot with the mission's joint count"
                )
    from warp_spacebot.envs.space_robot import SUB_MISSION_KEYS
    from warp_spacebot.training.run_lock import run_lock
    from warp_spacebot.training.space_train import fly_mission

    with run_lock(out, "mission"):  # one writer per run folder
        s = fly_mission(
            args.mission,
            dict(zip(SUB_MISSION_KEYS, args.policies, strict=True)),
            out,
            episodes=args.episodes,
            seed=args.seed,
            usd=not args.no_usd,
            **({} if robot is None else {"overrides": {"design": robot}}),
        )
    t = s["mean_mission_time"]
    print(
        f"{args.mission}: mission success {s['mission_success_rate']:.2f} over "
        f"{s['episodes']} robots" + (f", mean time {t:.0f} s" if t is not None else "")
    )
    for k, v in s["sub_missions"].items():
        ends = ", ".join(f"{c} {f:.2f}" for c, f in v.get("end_causes", {}).items())
        print(
            f"  {k:<18} success {v['success_rate']:.2f}  mean return {v['avg']:.1f}  ends: {ends}"
        )
    if robot is not None:
        print(f"robot: {args.design} ({robot.nm} joints, base {robot.form_factor or 'custom'})")
    print(f"wrote {out / 'mission.json'}")
    return 0
