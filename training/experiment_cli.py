"""``spacebot experiment orchid|harl|space``: options only; the experiments are imported when
run."""

from __future__ import annotations

import argparse
import os
import time

from warp_spacebot.cli import bounded_int, check_out_folder, positive_int, user_errors
from warp_spacebot.training.run_lock import run_lock

#: Most ``--seeds`` per setting: the thesis runs 10; every seed is a run of every setting
#: (and a job file), so more than 1000 is a typo, not a plan.
MAX_SEEDS = 1000

#: As ``warp_spacebot.training.parallel.BACKENDS`` (not imported here: parsing stays light).
BACKENDS = ("auto", "ray", "process", "serial")


def _tokens(text: str) -> list[str]:
    out = [t.strip() for t in text.split(",") if t.strip()]
    if not out:
        raise argparse.ArgumentTypeError(f"{text!r}; allowed: comma-separated setting names")
    return out


def add_arguments(p: argparse.ArgumentParser, name: str) -> None:
    """The options shared by ``experiment orchid``, ``harl`` and ``space``."""
    seeds = {"orchid": "thesis 10, quick 2", "harl": "thesis 3, quick 2", "space": "3"}[name]
    if name == "space":
        p.add_argument(
            "--preset",
            default="medium",
            choices=("medium", "thesis"),
            help="budget: medium (about 2.5 h of 2 cores for the three missions) or thesis "
            "(sec. 5.1.6, a cluster's)",
        )
    else:
        p.add_argument(
            "--preset",
            default="quick",
            choices=("quick", "thesis"),
            help="budget: quick (minutes on 2 cores) or thesis (the thesis's budgets)",
        )
    p.add_argument(
        "--seeds",
        type=bounded_int(MAX_SEEDS, "each seed is a whole run of every setting"),
        default=None,
        help=f"seeds per setting, at most {MAX_SEEDS} (default: {seeds})",
    )
    p.add_argument(
        "--workers", type=positive_int, default=1, help="parallel runs (processes or Ray CPUs)"
    )
    p.add_argument(
        "--backend",
        default="auto",
        choices=BACKENDS,
        help="auto: Ray if installed and workers > 1, else processes, else serial",
    )
    p.add_argument(
        "--out",
        default=os.path.join("runs", f"experiment-{name}"),
        help="experiment folder (a rerun with the same folder resumes)",
    )
    examples = {
        "orchid": "pendulum, pid, orchid-k1, cmaes; a pattern: 'cartpole.ppo.orchid-*'",
        "harl": "cartpole-pole, harl-a, hcp; a prefix: bipedal, space; a pattern: "
        "'cartpole-*.harl'",
        "space": "inner-bp, orchid, tadah, pm.orchid",
    }[name]
    p.add_argument(
        "--only",
        type=_tokens,
        default=None,
        help="comma-separated settings to run (ids: --list): a full id, one of its "
        f"'.'-parts or a prefix or shell pattern (e.g. {examples})",
    )
    p.add_argument("--tiny", action="store_true", help="a seconds-long smoke budget")
    p.add_argument(
        "--list", action="store_true", help="print the setting ids (for --only) and exit"
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="check every argument, print the runs it would start, run and write nothing",
    )


def register(subparsers) -> None:
    """Add ``experiment`` with ``orchid`` and ``harl`` to the ``spacebot`` command line."""
    p = subparsers.add_parser(
        "experiment",
        help="the thesis's experiments: many seeds, tables and figures",
        description="The thesis's experiments as resumable batches of runs: 'orchid' (sec. "
        "5.2 on the classic tasks), 'harl' (sec. 6.2) and 'space' (table 5.4, the space "
        "robot), each writing report.json, report.md and the figures into --out.",
    )
    sub = p.add_subparsers(dest="experiment", required=True, metavar="<experiment>")
    text = (
        "sec. 5.2: ORCHID per horizon, ORCHID-PID, PPO alone, grid / random / CMA-ES on "
        "CartPole, Pendulum, MountainCar (tables 5.1-5.3, figs. 5.4-5.5; table 5.4 is "
        "'experiment space')"
    )
    o = sub.add_parser("orchid", help=text, description=text[0].upper() + text[1:] + ".")
    add_arguments(o, "orchid")
    o.add_argument(
        "--starts",
        default=None,
        choices=("halton", "grid", "init"),
        help="ORCHID's initial designs: Halton points of the search box, different in every "
        "entry per seed (default), the grid-search designs (thesis sec. 5.2.2) or the "
        "design space's initial value",
    )
    o.set_defaults(func=_run_orchid)
    text = (
        "sec. 6.2: HARL-A, HARL, HCP, HCP-A, PPO per setting of table 6.1 (tables "
        "6.2-6.5, figs. 6.4-6.6)"
    )
    h = sub.add_parser("harl", help=text, description=text[0].upper() + text[1:] + ".")
    add_arguments(h, "harl")
    h.add_argument(
        "--orchid-run",
        action="append",
        default=None,
        metavar="DIR",
        help="a hard-gated ORCHID mission run folder (repeat for several missions): "
        "table 6.5's settings of its mission are centred on its final design "
        "and use its sub-mission policies as frozen experts (sec. 6.2.7); the "
        "other missions' space-robot settings are skipped. Default: the "
        "nominal design and a PPO expert trained there",
    )
    h.set_defaults(func=_run_harl)
    text = (
        "table 5.4 and sec. 5.2.7 on the space robot: hard-gated ORCHID against the Ta-DAH "
        "robot with PPO at the same env-step budget, per mission and seed, both beside the "
        "oracle, whole missions flown by both; the final designs as a table, USD robots and "
        "figures"
    )
    sp = sub.add_parser("space", help=text, description=text[0].upper() + text[1:] + ".")
    add_arguments(sp, "space")
    sp.add_argument(
        "--design-gradients",
        action="store_true",
        help="after the runs, measure where each final ORCHID design's gradient comes from "
        "(J_v through the critic's design input vs the physics alone, J_vd; about 30 s a "
        "run) and add it to the report",
    )
    sp.add_argument(
        "--physics-gradient-only",
        action="store_true",
        help="ORCHID's design gradient through the re-simulated physics alone (the critic's "
        "design input detached; Ta-DAH + PPO unchanged): the check of what the critic's "
        "slope does to the designs. Use its own --out folder",
    )
    sp.set_defaults(func=_run_space)


def _finish(report: dict, out: str, seconds: float) -> int:
    n = report.get("runs", 0)
    print(
        f"{n} finished run(s) in the report; this command took {seconds:.1f} s; report in "
        f"{os.path.join(out, 'report.md')}"
    )
    failures = report.get("failures") or {}
    for key, tb in failures.items():
        last = tb.strip().splitlines()[-1] if tb.strip() else "?"
        print(f"FAILED {key}: {last}")
    return 1 if failures else 0


def _dry_run(jobs, out: str) -> int:
    """List what a run into ``out`` would do with each job: the folder is read, not written
    (a damaged ``experiment.json`` or a job key in it that is a path is refused as the run
    would refuse it)."""
    from warp_spacebot.training.experiments import job_states, read_experiment

    read_experiment(out)
    states = job_states(jobs, out)
    what = {
        "done": "done (its result is reused)",
        "damaged": "to run again (its result file is damaged)",
        "resume": "to run (resumes in its run folder)",
        "run": "to run",
    }
    todo = sum(v != "done" for v in states.values())
    print(
        f"dry run: {len(jobs)} run(s) into {out}: {len(jobs) - todo} done, {todo} to run; "
        "nothing run or written"
    )
    for key, state in states.items():
        print(f"  {key}: {what[state]}")
    return 0


def _run_orchid(args: argparse.Namespace) -> int:
    from warp_spacebot.training.experiments import (
        orchid_experiment_config,
        orchid_settings,
        plan_orchid,
        run_orchid_experiment,
        select,
    )

    if args.list:
        print("\n".join(orchid_settings()))
        return 0
    extra = {} if args.starts is None else {"starts": args.starts}
    with user_errors():  # every argument before any run
        cfg = orchid_experiment_config(args.preset, seeds=args.seeds, tiny=args.tiny, **extra)
        select(orchid_settings(), args.only)
    check_out_folder(args.out)
    if args.dry_run:
        return _dry_run(plan_orchid(cfg, args.out, args.only)[0], args.out)
    t0 = time.perf_counter()
    with run_lock(args.out, "experiment"):  # one writer per experiment folder
        report = run_orchid_experiment(
            cfg,
            args.out,
            only=args.only,
            workers=args.workers,
            backend=args.backend,
            command=getattr(args, "command_line", None),
        )
    return _finish(report, args.out, time.perf_counter() - t0)


def _run_space(args: argparse.Namespace) -> int:
    from warp_spacebot.training.experiments import (
        plan_space,
        run_space_experiment,
        space_experiment_config,
        space_settings,
    )

    if args.list:
        print("\n".join(space_settings()))
        return 0
    with user_errors():  # every argument before any run
        cfg = space_experiment_config(
            args.preset,
            seeds=args.seeds,
            tiny=args.tiny,
            physics_gradient_only=args.physics_gradient_only,
        )
        jobs = plan_space(cfg, args.out, args.only)
    check_out_folder(args.out)
    if args.dry_run:
        return _dry_run(jobs, args.out)
    t0 = time.perf_counter()
    with run_lock(args.out, "experiment"):  # one writer per experiment folder
        report = run_space_experiment(
            cfg,
            args.out,
            only=args.only,
            workers=args.workers,
            backend=args.backend,
            command=getattr(args, "command_line", None),
            design_gradients=args.design_gradients,
        )
    return _finish(report, args.out, time.perf_counter() - t0)


def _run_harl(args: argparse.Namespace) -> int:
    from warp_spacebot.training.experiments import harl_experiment_config, run_harl_experiment

    if args.list:
        from warp_spacebot.training.experiments import (
            HARL_ALGOS,
            QUICK_HARL_SETTINGS,
            harl_setting_names,
        )

        names = harl_setting_names()
        if args.orchid_run:
            from warp_spacebot.training.experiments import orchid_runs_by_mission

            runs = orchid_runs_by_mission(args.orchid_run)
            names = [
                n
                for n in names
                if not n.startswith("space-") or any(n.startswith(f"space-{m}-") for m in runs)
            ]
        for n in names:
            default = args.preset == "thesis" or n in QUICK_HARL_SETTINGS
            print(f"{n}: {', '.join(HARL_ALGOS)}{'' if default else ' (only with --only)'}")
        return 0
    from warp_spacebot.training.experiments import HARL_ALGOS, harl_setting_names, select

    extra = {"orchid_runs": tuple(args.orchid_run)} if args.orchid_run else {}
    with user_errors():  # every argument (and --orchid-run folder) before any run
        cfg = harl_experiment_config(args.preset, seeds=args.seeds, tiny=args.tiny, **extra)
        select([f"{n}.{a}" for n in harl_setting_names() for a in HARL_ALGOS], args.only)
        if args.orchid_run:
            from warp_spacebot.training.experiments import orchid_runs_by_mission

            orchid_runs_by_mission(args.orchid_run)
    check_out_folder(args.out)
    if args.dry_run:
        from warp_spacebot.training.experiments import plan_harl

        experts, runs, _ = plan_harl(cfg, args.out, args.only)
        return _dry_run([*experts, *runs], args.out)
    t0 = time.perf_counter()
    with run_lock(args.out, "experiment"):  # one writer per experiment folder
        report = run_harl_experiment(
            cfg,
            args.out,
            only=args.only,
            workers=args.workers,
            backend=args.backend,
            command=getattr(args, "command_line", None),
        )
    return _finish(report, args.out, time.perf_counter() - t0)
