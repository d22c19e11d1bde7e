"""``spacebot train``: options only; the work is imported when run
(:mod:`warp_spacebot.training.ppo.space`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from warp_spacebot.arguments import check_out_folder, positive_int
from warp_spacebot.cli import check_task
from warp_spacebot.cli.common import add_command, add_design, add_out, add_preset, add_seed
from warp_spacebot.errors import UsageError

__all__ = ["register"]


def register(subparsers) -> None:
    """Add ``train`` to the ``spacebot`` command line."""
    t = add_command(
        subparsers,
        "train",
        "Train PPO on a registered task into a run folder (resumable: a rerun "
        "with the same folder continues), then evaluate the deterministic policy "
        "and, for space-robot tasks, the oracle on the same starts; writes "
        "report.json.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    t.add_argument("--task", default="space-robot/inner-bp/relocate", help="registered task")
    add_preset(
        t,
        "budget: tiny (seconds), quick (about 15 min of one core), full (4x)",
        ("tiny", "quick", "full"),
        "quick",
    )
    add_out(t, "run folder (default runs/train/<task>); an existing run resumes")
    t.add_argument(
        "--iterations", type=positive_int, default=None, help="override the preset's PPO iterations"
    )
    add_seed(t)
    t.add_argument(
        "--no-curriculum",
        action="store_true",
        help="space robot: train on the full start shell from the first "
        "iteration (by default the start radius grows with the success rate)",
    )
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_design(
        t,
        "space robot: fly this robot (a design file of spacebot tadah, e.g. "
        "runs/tadah/design.json) instead of the mission's default",
    )
    t.set_defaults(func=_train)


def _train(args) -> int:
    task = check_task(args.task)
    out = check_out_folder(args.out or Path("runs") / "train" / task.replace("/", "_"))
    from warp_spacebot.training.ppo.space import report_line, train_space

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
