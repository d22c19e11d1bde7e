"""``spacebot demo``: options only; the demo (:mod:`warp_spacebot.demo`) is imported when run."""

from __future__ import annotations

from warp_spacebot.arguments import positive_float
from warp_spacebot.cli.common import add_command, add_form_factors, options
from warp_spacebot.design import FORM_FACTORS
from warp_spacebot.errors import UsageError

__all__ = ["register"]

#: The table 3.3 arm motions of ``--task`` (the defaults are
#: :class:`~warp_spacebot.demo.DemoConfig`'s: that module imports NumPy, not torch or Warp).
TASKS = ("grasp", "fine_manipulation", "relocate")


def register(subparsers) -> None:
    """Add ``spacebot demo``."""
    from warp_spacebot.demo import DemoConfig

    p = add_command(
        subparsers,
        "demo",
        "spacebot demo: dynamic coupling across base form factors (thesis figs. 4.5, 4.6).",
    )
    d = DemoConfig()
    p.add_argument("--task", default=d.task, choices=list(TASKS), help="table 3.3 arm motion")
    add_form_factors(
        p, d.form_factors, f"base form factors, one robot each ({', '.join(FORM_FACTORS)})",
        metavar="FF",
    )  # fmt: skip
    p.add_argument(
        "--duration", type=positive_float, default=d.duration, help="motion duration [s]"
    )
    p.add_argument("--dt", type=positive_float, default=d.dt, help="integration step [s]")
    p.add_argument(
        "--dtype", default=d.dtype, choices=["float32", "float64"], help="simulation scalar type"
    )
    p.add_argument("--out", default=d.out, help="run folder")
    p.add_argument("--no-usd", action="store_true", help="skip the USD rollout stage")
    p.add_argument("--no-plot", action="store_true", help="skip the figure")
    p.set_defaults(func=_main)


def _main(args) -> int:
    if args.dt > args.duration:
        raise UsageError(
            f"--dt {args.dt} is longer than --duration {args.duration}; allowed: dt <= duration"
        )
    from warp_spacebot.missions.trajectories import trajectory_steps

    try:  # the sample count is bounded before any work
        trajectory_steps(args.duration, args.dt)
    except ValueError as exc:
        raise UsageError(f"--duration / --dt: {exc}") from None
    from warp_spacebot import demo  # looked up when run (tests replace demo.run_demo)

    cfg = demo.DemoConfig(
        **options(args, "task", "duration", "dt", "dtype", "out"),
        form_factors=tuple(args.form_factors),
        usd=not args.no_usd,
        plot=not args.no_plot,
    )
    demo.run_demo(cfg)
    return 0
