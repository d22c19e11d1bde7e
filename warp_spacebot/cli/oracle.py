"""``spacebot oracle``: options only; the evaluation is imported when run
(:func:`warp_spacebot.training.ppo.space.evaluate_oracle`)."""

from __future__ import annotations

import argparse

from warp_spacebot.arguments import check_out_file
from warp_spacebot.cli import check_task
from warp_spacebot.cli.common import MAX_EPISODES, add_command, add_episodes
from warp_spacebot.errors import UsageError

__all__ = ["register"]


def register(subparsers) -> None:
    """Add ``oracle`` to the ``spacebot`` command line."""
    o = add_command(
        subparsers,
        "oracle",
        "Run the oracle (warp_spacebot.control.Oracle) on a space-robot task and "
        "print (and write) its success rate, mean return and final distance.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    o.add_argument(
        "--task",
        default="space-robot/inner-bp/relocate",
        help="space-robot/<mission>/<sub-mission>",
    )
    add_episodes(o, 64, f"episodes (64 envs at a time), at most {MAX_EPISODES}")
    o.add_argument("--json", default=None, help="also write the result to this JSON file")
    o.set_defaults(func=_oracle)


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
    from warp_spacebot.training.ppo.space import evaluate_oracle

    s = evaluate_oracle(task, args.episodes, args.seed)
    keys = (
        "episodes",
        "success_rate",
        "mean_return",
        "mean_final_distance",
        "end_causes",
        "mean_length",
    )
    result = {"task": task, **{k: s[k] for k in keys}}
    print(json.dumps(result))
    if args.json:
        write_json(args.json, result)
    return 0
