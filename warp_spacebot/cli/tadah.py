"""``spacebot tadah``: Ta-DAH Design of arm and base for an assembly mission (thesis ch. 4).

Example: ``spacebot tadah --mission inner-bp --joints 5 6 --out runs/tadah``;
``--mission all`` runs the three missions into ``OUT/<mission>/`` and writes ``OUT/README.md``
(ours beside tables 4.7 / 4.8 and fig. 4.8, :mod:`warp_spacebot.tadah.summary`).
"""

from __future__ import annotations

import sys

from warp_spacebot.arguments import seed_int
from warp_spacebot.cli.common import add_command, add_form_factors, options
from warp_spacebot.design import FORM_FACTORS

__all__ = ["register"]


def register(subparsers) -> None:
    """Add ``spacebot tadah``."""
    from warp_spacebot.tadah.config import TadahConfig
    from warp_spacebot.tadah.objectives import OBJECTIVES

    d = TadahConfig()
    p = add_command(subparsers, "tadah", __doc__.split("\n\n")[0])

    def numbers(flag: str, kind: type, text: str) -> None:  # default: the config's tuple
        p.add_argument(flag, type=kind, nargs="+", default=list(getattr(d, flag[2:])), help=text)

    p.add_argument(
        "--mission",
        default="inner-bp",
        help="inner-bp, outer-bp, pm, or all (the three into OUT/<mission>/ and a summary "
        "OUT/README.md) (default inner-bp)",
    )
    p.add_argument(
        "--compare-objectives",
        action="store_true",
        help="also run the arm stage under every --objective reading, with and without "
        "table 4.7's refinement box, into the summary (OUT/README.md)",
    )
    numbers("--joints", int, "arm joint counts to design (5, 6, 7)")
    p.add_argument("--out", default="runs/tadah", help="run folder")
    numbers("--weights", float, "eq. 4.13 weights w1..w5 (default all 1)")
    p.add_argument(
        "--objective",
        default=d.objective,
        choices=list(OBJECTIVES),
        help="reading of eqs. 4.5 / 4.12: how the objectives are normalised and what F2 is "
        f"(default {d.objective}; see warp_spacebot.tadah.objectives.OBJECTIVES)",
    )
    # the numeric options: (flag, type, default, help)
    for flag, kind, default, text in (
        ("--duration", float, d.duration, "arm-stage and fig. 4.6 trajectory duration [s] "
         f"(default {d.duration:g}: the thesis's 200 steps)"),
        ("--max-duration", float, d.max_duration, "mission time budget: the longest a "
         f"sub-mission trajectory may take [s] (default {d.max_duration:g}: 504 trajectories "
         "= 8.4 h of motion for the whole telescope; see TadahConfig.max_duration)"),
        ("--duration-search-max", float, None,
         "longest duration the minimum-duration search tries [s] (default: 5 x --max-duration)"),
        ("--nm-radius", float, d.nm_radius,
         "Nelder-Mead box around the grid optimum, in grid steps (0: none)"),
        ("--dt", float, d.dt, "integration step [s]"),
        ("--grid-step", float, d.grid_step, "grid step [m]"),
        ("--maxfev", int, d.nm_maxfev, "Nelder-Mead evaluations (0: grid only)"),
    ):  # fmt: skip
        p.add_argument(flag, type=kind, default=default, help=text)
    add_form_factors(
        p, d.form_factors, "base form factors the base stage tries, smallest first (table 3.4)"
    )
    p.add_argument(
        "--arm-form-factor",
        default=d.arm_form_factor,
        choices=list(FORM_FACTORS),
        help="base the arm stage mounts the arm on",
    )
    p.add_argument(
        "--random-trajectories",
        type=int,
        default=d.random_trajectories,
        help="random trajectories of the fig. 4.6 / 4.7 form-factor sweep",
    )
    p.add_argument("--seed", type=seed_int, default=d.seed, help="seed of the random trajectories")
    p.add_argument(
        "--check-power",
        action="store_true",
        help="enforce condition 2 (power); reported either way",
    )
    p.add_argument("--no-torque-check", action="store_true", help="disable condition 1")
    p.add_argument("--no-fuel-check", action="store_true", help="disable condition 3")
    p.add_argument("--no-usd", action="store_true", help="no design.usda of the chosen robot")
    p.add_argument("--no-plots", action="store_true", help="no figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from pathlib import Path

    from warp_spacebot.tadah.config import TadahConfig
    from warp_spacebot.tadah.pipeline import run_tadah

    everything = str(args.mission).lower() == "all"
    missions = ["inner-bp", "outer-bp", "pm"] if everything else [args.mission]
    same = options(
        args,
        *("objective", "duration", "max_duration", "duration_search_max", "nm_radius", "dt"),
        *("grid_step", "arm_form_factor", "random_trajectories", "seed", "check_power"),
    )
    try:
        cfgs = {
            m: TadahConfig(
                mission=m,
                **same,
                joints=tuple(args.joints),
                weights=tuple(args.weights),
                nm_maxfev=args.maxfev,
                form_factors=tuple(args.form_factors),
                check_torque=not args.no_torque_check,
                check_fuel=not args.no_fuel_check,
                out=str(Path(args.out) / m) if everything else args.out,
                usd=not args.no_usd,
                plots=not args.no_plots,
            )
            for m in missions
        }
        results = {m: run_tadah(c, show_progress=not args.no_progress) for m, c in cfgs.items()}
        if everything or args.compare_objectives:
            from warp_spacebot.tadah.report import command_line
            from warp_spacebot.tadah.summary import compare_objectives, write_summary

            first = next(iter(cfgs.values())).replace(out=args.out)
            command = command_line(first)
            if everything:
                command = command.replace(f"--mission {missions[0]}", "--mission all", 1)
            if args.compare_objectives:
                command += " --compare-objectives"
            comparison = (
                {m: compare_objectives(c) for m, c in cfgs.items()}
                if args.compare_objectives
                else None
            )
            write_summary(results, args.out, command, comparison)
            print(f"summary: {Path(args.out) / 'README.md'}")
    except (ValueError, RuntimeError) as exc:
        print(f"spacebot tadah: error: {exc}", file=sys.stderr)
        return 2
    return 0
