"""``spacebot train`` and ``spacebot oracle``: options only; the work is imported when run."""

from __future__ import annotations

import argparse
import sys

__all__ = ["register"]


def register(subparsers) -> None:
    """Add ``train`` and ``oracle`` to the ``spacebot`` command line."""
    t = subparsers.add_parser(
        "train", help="PPO (rsl_rl) on a task, the oracle beside it (space-robot sub-missions)",
        description="Train PPO on a registered task into a run folder (resumable), then "
                    "evaluate the policy and, for space-robot tasks, the oracle; writes "
                    "report.json.", formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    t.add_argument("--task", default="space-robot/inner-bp/relocate", help="registered task")
    t.add_argument("--preset", default="quick", choices=("tiny", "quick", "full"),
                   help="budget: tiny (seconds), quick (~15 min of one core), full (4x quick)")
    t.add_argument("--out", default=None,
                   help="run folder (default runs/train/<task>); an existing run resumes")
    t.add_argument("--iterations", type=int, default=None, help="override the preset's budget")
    t.add_argument("--seed", type=int, default=0, help="seed of torch and the envs")
    t.add_argument("--curriculum", action="store_true",
                   help="space robot: grow the start radius with the success rate")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=_train)
    o = subparsers.add_parser(
        "oracle", help="the reference controller on a space-robot sub-mission",
        description="Run the oracle (warp_spacebot.control.Oracle) on a space-robot task and "
                    "print (and write) its success rate, mean return and final distance.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    o.add_argument("--task", default="space-robot/inner-bp/relocate",
                   help="space-robot/<mission>/<sub-mission>")
    o.add_argument("--episodes", type=int, default=64, help="episodes (64 envs at a time)")
    o.add_argument("--seed", type=int, default=1, help="seed of the start states")
    o.add_argument("--json", default=None, help="also write the result to this JSON file")
    o.set_defaults(func=_oracle)


def _fail(cmd: str, msg: str) -> int:
    print(f"spacebot {cmd}: error: {msg}", file=sys.stderr)
    return 2


def _train(args) -> int:
    from pathlib import Path

    from warp_spacebot.envs.registry import task_names

    if args.task not in task_names():
        return _fail("train", f"--task {args.task!r} is not registered; see `spacebot tasks`")
    if args.iterations is not None and args.iterations < 1:
        return _fail("train", f"--iterations {args.iterations}; allowed: an int >= 1")
    out = Path(args.out or Path("runs") / "train" / args.task.replace("/", "_"))
    if out.exists() and not out.is_dir():
        return _fail("train", f"--out {str(out)!r} is a file; allowed: a run folder")
    from warp_spacebot.training.space_train import report_line, train_space

    env = {"curriculum": True} if args.curriculum else {}
    try:
        report = train_space(args.task, out, args.preset, seed=args.seed,
                             iterations=args.iterations, env_overrides=env,
                             progress=not args.no_progress)
    except ValueError as exc:
        return _fail("train", str(exc))
    print(report_line(report))
    print(f"wrote {out / 'report.json'}")
    return 0


def _oracle(args) -> int:
    import json

    from warp_spacebot.envs.registry import task_names

    if not args.task.startswith("space-robot/") or args.task not in task_names():
        return _fail("oracle", f"--task {args.task!r}; allowed: a space-robot/<mission>/"
                               "<sub-mission> task (see `spacebot tasks`)")
    if args.episodes < 1:
        return _fail("oracle", f"--episodes {args.episodes}; allowed: an int >= 1")
    from warp_spacebot.io import write_json
    from warp_spacebot.training.space_train import evaluate_oracle

    s = evaluate_oracle(args.task, args.episodes, args.seed)
    result = {"task": args.task, "episodes": s["episodes"], "success_rate": s["success_rate"],
              "mean_return": s["mean_return"], "mean_final_distance": s["mean_final_distance"],
              "end_causes": s["end_causes"], "mean_length": s["mean_length"]}
    print(json.dumps(result))
    if args.json:
        write_json(args.json, result)
    return 0
