"""``spacebot experiment orchid|harl|space``: options only; the experiments are imported when
run."""

from __future__ import annotations

import argparse
import os
import time

from warp_spacebot.arguments import bounded_int, check_out_folder, user_errors
from warp_spacebot.cli.common import add_command, add_parallel, add_preset
from warp_spacebot.training.run_lock import run_lock

#: Most ``--seeds`` per setting: the thesis runs 10; every seed is a run of every setting
#: (and a job file), so more than 1000 is a typo, not a plan.
MAX_SEEDS = 1000


def _tokens(text: str) -> list[str]:
    out = [t.strip() for t in text.split(",") if t.strip()]
    if not out:
        raise argparse.ArgumentTypeError(f"{text!r}; allowed: comma-separated setting names")
    return out


def add_arguments(p: argparse.ArgumentParser, name: str) -> None:
    """The options shared by ``experiment orchid``, ``harl`` and ``space``."""
    seeds = {"orchid": "thesis 10, quick 2", "harl": "thesis 3, quick 2", "space": "3"}[name]
    if name == "space":
        add_preset(
            p,
            "budget: medium (about 2.5 h of 2 cores for the three missions) or thesis "
            "(sec. 5.1.6, a cluster's)",
            ("medium", "thesis"),
        )
    else:
        add_preset(p, "budget: quick (minutes on 2 cores) or thesis (the thesis's budgets)")
    p.add_argument(
        "--seeds",
        type=bounded_int(MAX_SEEDS, "each seed is a whole run of every setting"),
        default=None,
        help=f"seeds per setting, at most {MAX_SEEDS} (default: {seeds})",
    )
    add_parallel(p, "parallel runs (processes or Ray CPUs)")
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
    p = add_command(
        subparsers,
        "experiment",
        "The thesis's experiments as resumable batches of runs: 'orchid' (sec. "
        "5.2 on the classic tasks), 'harl' (sec. 6.2) and 'space' (table 5.4, the space "
        "robot), each writing report.json, report.md and the figures into --out.",
    )
    sub = p.add_subparsers(dest="experiment", required=True, metavar="<experiment>")
    text = (
        "sec. 5.2: ORCHID per horizon, ORCHID-PID, PPO alone, grid / random / CMA-ES on "
        "CartPole, Pendulum, MountainCar (tables 5.1-5.3, figs. 5.4-5.5; table 5.4 is "
        "'experiment space')"
    )
    o = _add_experiment(sub, "orchid", text)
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
    h = _add_experiment(sub, "harl", text)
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
    sp = _add_experiment(sub, "space", text)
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


def _add_experiment(sub, name: str, text: str) -> argparse.ArgumentParser:
    """The parser of ``experiment <name>`` (help ``text``, the description its sentence) with
    the shared options."""
    p = sub.add_parser(name, help=text, description=text[0].upper() + text[1:] + ".")
    add_arguments(p, name)
    return p


def _execute(args: argparse.Namespace, run, cfg, **extra) -> int:
    """``run(cfg, args.out, ...)`` under the experiment folder's lock; the summary lines."""
    from warp_spacebot.training.experiments import RunOptions

    t0 = time.perf_counter()
    with run_lock(args.out, "experiment"):  # one writer per experiment folder
        options = RunOptions(
            only=args.only,
            workers=args.workers,
            backend=args.backend,
            command=getattr(args, "command_line", None),
        )
        report = run(cfg, args.out, options, **extra)
    return _finish(report, args.out, time.perf_counter() - t0)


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


def _command(args: argparse.Namespace, listing, configure, plan, run, **extra) -> int:
    """One ``experiment`` command: ``--list`` prints ``listing()``; otherwise every argument is
    checked (``configure()``: the experiment config) before any run, then the runs
    ``plan(cfg)`` lists (``--dry-run``) or ``run`` (:func:`_execute`)."""
    if args.list:
        print("\n".join(listing()))
        return 0
    with user_errors():  # every argument before any run
        cfg = configure()
    check_out_folder(args.out)
    if args.dry_run:
        return _dry_run(plan(cfg), args.out)
    return _execute(args, run, cfg, **extra)


def _run_orchid(args: argparse.Namespace) -> int:
    from warp_spacebot.training import experiments as ex

    def configure():
        extra = {} if args.starts is None else {"starts": args.starts}
        cfg = ex.orchid_experiment_config(args.preset, seeds=args.seeds, tiny=args.tiny, **extra)
        ex.select(ex.orchid_settings(), args.only)
        return cfg

    return _command(
        args,
        ex.orchid_settings,
        configure,
        lambda cfg: ex.plan_orchid(cfg, args.out, args.only)[0],
        ex.run_orchid_experiment,
    )


def _run_space(args: argparse.Namespace) -> int:
    from warp_spacebot.training import experiments as ex

    def configure():
        cfg = ex.space_experiment_config(
            args.preset,
            seeds=args.seeds,
            tiny=args.tiny,
            physics_gradient_only=args.physics_gradient_only,
        )
        ex.select(ex.space_settings(cfg.missions), args.only)  # as plan_space
        return cfg

    return _command(
        args,
        ex.space_settings,
        configure,
        lambda cfg: ex.plan_space(cfg, args.out, args.only),
        ex.run_space_experiment,
        design_gradients=args.design_gradients,
    )


def _run_harl(args: argparse.Namespace) -> int:
    from warp_spacebot.training import experiments as ex

    def listing():
        names = ex.harl_setting_names()
        if args.orchid_run:
            runs = ex.orchid_runs_by_mission(args.orchid_run)
            names = [
                n
                for n in names
                if not n.startswith("space-") or any(n.startswith(f"space-{m}-") for m in runs)
            ]
        algos = ", ".join(ex.HARL_ALGOS)
        default = {n for n in names if args.preset == "thesis" or n in ex.QUICK_HARL_SETTINGS}
        return [f"{n}: {algos}{'' if n in default else ' (only with --only)'}" for n in names]

    def configure():  # every argument and --orchid-run folder
        extra = {"orchid_runs": tuple(args.orchid_run)} if args.orchid_run else {}
        cfg = ex.harl_experiment_config(args.preset, seeds=args.seeds, tiny=args.tiny, **extra)
        ex.select([f"{n}.{a}" for n in ex.harl_setting_names() for a in ex.HARL_ALGOS], args.only)
        if args.orchid_run:
            ex.orchid_runs_by_mission(args.orchid_run)
        return cfg

    def plan(cfg):
        experts, runs, _ = ex.plan_harl(cfg, args.out, args.only)
        return [*experts, *runs]

    return _command(args, listing, configure, plan, ex.run_harl_experiment)
