"""``spacebot mission``: options only; the flight is imported when run
(:func:`warp_spacebot.training.ppo.space.fly_mission`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from warp_spacebot.arguments import check_out_folder, user_errors
from warp_spacebot.cli.common import MAX_EPISODES, MISSIONS, add_command, add_design, add_episodes
from warp_spacebot.errors import UsageError

__all__ = ["register"]


def register(subparsers) -> None:
    """Add ``mission`` to the ``spacebot`` command line."""
    m = add_command(
        subparsers,
        "mission",
        "Fly every robot through a mission's four sub-missions with the oracle "
        "or trained policies; writes mission.json and, for the best successful "
        "robot, rollout.usda over the telescope and strip.png.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    m.add_argument("--mission", default="inner-bp", choices=MISSIONS)
    m.add_argument(
        "--policies",
        nargs=4,
        default=["oracle"] * 4,
        metavar=("RELOCATE", "GRASP", "RELOCATE_PAYLOAD", "FINE"),
        help="per sub-mission: 'oracle' or a spacebot train run folder",
    )
    add_episodes(m, 8, f"robots, one mission each (all in parallel), at most {MAX_EPISODES}")
    m.add_argument("--out", default="runs/mission", help="run folder")
    m.add_argument("--no-usd", action="store_true", help="no rollout stage and strip")
    add_design(
        m, "fly this robot (a design file of spacebot tadah) instead of the mission's default"
    )
    m.set_defaults(func=_mission)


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
    from warp_spacebot.training.ppo.space import read_train_run, trained_robot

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
    from warp_spacebot.training.ppo.space import fly_mission
    from warp_spacebot.training.run_lock import run_lock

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
