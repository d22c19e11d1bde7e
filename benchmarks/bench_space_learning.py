"""Learning benchmark of the 12 space-robot sub-missions: PPO (``spacebot train``) beside the
oracle.

For every registry task ``space-robot/<mission>/<sub-mission>`` this trains PPO with the
``spacebot train`` runner (:func:`warp_spacebot.training.ppo.space.train_space`: the task's
defaults, the start-radius curriculum during training, the deterministic policy evaluated on
the task's own start distribution) and evaluates the oracle on the same starts. Output
(``--out DIR``, default ``bench_results/space_learning``):

* ``space_learning.json`` / ``space_learning.md``: one row per task: oracle and PPO success
  rate, mean return and final distance, PPO's episode-end causes, env steps and wall time;
* ``space_learning.png``: PPO's success rate against env steps, one line per task (the
  oracle's rate as the dashed level);
* ``<task>/``: each task's run folder (resumable: a rerun continues unfinished runs and
  reuses finished ones; ``--oracle-again`` evaluates the oracle anew beside them).

``--preset quick`` is the issue's budget (about 15 minutes of one core per task); ``tiny`` is
the suite's smoke run. ``--workers 2`` trains two tasks at a time (local processes or Ray,
:mod:`warp_spacebot.training.parallel`; each on one core). Not a timing benchmark: the wall
times depend on what else the machine runs.
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path
from typing import Any

DEFAULT_OUT = Path("bench_results") / "space_learning"


def _tasks(only: list[str] | None) -> list[str]:
    from warp_spacebot.envs.registry import names
    from warp_spacebot.envs.space_robot.task import SUB_MISSION_KEYS

    # the 12 sub-missions (not their variants, e.g. the -arm tasks)
    tasks = [
        n for n in names() if n.startswith("space-robot/") and n.split("/")[-1] in SUB_MISSION_KEYS
    ]
    if only:
        bad = [t for t in only if t not in tasks]
        if bad:
            raise SystemExit(
                f"bench_space_learning: error: --tasks {bad} are not space-robot "
                f"tasks; allowed: {tasks}"
            )
        tasks = [t for t in tasks if t in only]
    return tasks


def _row(report: dict[str, Any]) -> dict[str, Any]:
    o = report.get("oracle", {})
    return {
        "task": report["task"],
        "oracle_success_rate": o.get("success_rate"),
        "ppo_success_rate": report["success_rate"],
        "oracle_mean_return": o.get("mean_return"),
        "ppo_mean_return": report["mean_return"],
        "oracle_final_distance": o.get("mean_final_distance"),
        "ppo_final_distance": report["mean_final_distance"],
        "ppo_end_causes": report["end_causes"],
        "env_steps": report["env_steps"],
        "seconds": report["seconds"],
        **{
            f"{k}_at_{int(100 * level)}": v
            for level in (0.5, 0.8)
            for k, v in _first_reaching(report.get("curve", []), level).items()
        },
    }


def _first_reaching(curve: list[dict[str, Any]], level: float) -> dict[str, Any]:
    """The env steps and training seconds of the first evaluation with success >= ``level``
    (None when none reached it): the issue's "within N minutes" measure (the curve's clock
    counts the PPO iterations, not the evaluations between them)."""
    for c in curve:
        if c["success_rate"] >= level:
            return {"env_steps": c["env_steps"], "seconds": c["seconds"]}
    return {"env_steps": None, "seconds": None}


def _fmt(x: Any, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def _reached(row: dict[str, Any], pct: int) -> str:
    steps, sec = row.get(f"env_steps_at_{pct}"), row.get(f"seconds_at_{pct}")
    return "not reached" if steps is None else f"{steps / 1e6:.2f} M / {sec:.0f}"


def markdown(rows: list[dict[str, Any]], preset: str) -> str:
    """The table as Markdown."""
    lines = [
        f"Space-robot sub-missions, preset `{preset}`: oracle vs PPO (deterministic policy, "
        "evaluated on the task's start distribution).",
        "",
        "| task | oracle success | PPO success | oracle return | PPO return | oracle final "
        "distance [m] | PPO final distance [m] | PPO episode ends | env steps | wall [s] | "
        "PPO >= 50 % at [steps / s] | PPO >= 80 % at [steps / s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        ends = ", ".join(f"{k} {v:.2f}" for k, v in r["ppo_end_causes"].items())
        lines.append(
            f"| {r['task']} | {_fmt(r['oracle_success_rate'], '.2f')} | "
            f"{r['ppo_success_rate']:.2f} | {_fmt(r['oracle_mean_return'], '.1f')} | "
            f"{r['ppo_mean_return']:.1f} | {_fmt(r['oracle_final_distance'], '.3f')} | "
            f"{_fmt(r['ppo_final_distance'], '.3f')} | {ends} | {r['env_steps']} | "
            f"{r['seconds']:.0f} | {_reached(r, 50)} | {_reached(r, 80)} |"
        )
    return "\n".join(lines) + "\n"


def figure(reports: list[dict[str, Any]], path: Path) -> None:
    """Success rate against env steps per task (oracle dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from warp_spacebot.io import atomic_path

    fig, ax = plt.subplots(figsize=(9, 5.5))
    for k, rep in enumerate(reports):
        color = plt.cm.tab20(k % 20)
        steps = [c["env_steps"] for c in rep["curve"]]
        ax.plot(
            steps,
            [c["success_rate"] for c in rep["curve"]],
            color=color,
            label=rep["task"].removeprefix("space-robot/"),
        )
        if "oracle" in rep:
            ax.axhline(rep["oracle"]["success_rate"], color=color, ls="--", lw=0.6)
    ax.set_xlabel("env steps")
    ax.set_ylabel("success rate (deterministic policy)")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("PPO on the space-robot sub-missions (dashed: the oracle)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark (module docstring)."""
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    p.add_argument("--preset", default="quick", choices=("tiny", "quick", "full"))
    p.add_argument("--tasks", nargs="+", default=None, help="a subset of the 12 tasks")
    p.add_argument("--out", default=str(DEFAULT_OUT), help="output folder")
    p.add_argument("--workers", type=int, default=1, help="tasks trained at a time")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="the tiny preset on two tasks (CI)")
    p.add_argument(
        "--oracle-again",
        action="store_true",
        help="evaluate the oracle anew on every task (after a change to the "
        "controller); the trained runs are reused",
    )
    args = p.parse_args(argv)
    preset = "tiny" if args.quick else args.preset
    tasks = _tasks(
        args.tasks
        or (["space-robot/inner-bp/grasp", "space-robot/pm/relocate"] if args.quick else None)
    )
    if args.workers < 1:
        raise SystemExit(f"bench_space_learning: error: --workers {args.workers}; allowed: >= 1")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise SystemExit(f"bench_space_learning: error: --out {str(out)!r} is a file")
    from warp_spacebot.io import write_json, write_text
    from warp_spacebot.training.parallel import Job, run_jobs

    jobs = [
        Job(
            t.replace("/", "_"),
            "warp_spacebot.training.ppo.space:train_space",
            {
                "task": t,
                "out": str(out / t.replace("/", "_")),
                "preset": preset,
                "seed": args.seed,
                "env_overrides": {"curriculum": preset != "tiny"},
                "progress": False,
            },
        )
        for t in tasks
    ]
    results = run_jobs(jobs, out_dir=str(out / "jobs"), workers=args.workers, desc="sub-missions")
    reports = [results[j.key] for j in jobs]
    if args.oracle_again:
        from tqdm import tqdm

        from warp_spacebot.training.ppo.space import evaluate_oracle

        for job, rep in zip(tqdm(jobs, desc="oracle", unit="task"), reports):
            rep["oracle"] = evaluate_oracle(rep["task"], rep["episodes"], rep["seed"] + 1)
            write_json(out / "jobs" / f"{job.key}.json", rep)  # later runs reuse it
    rows = [_row(r) for r in reports]
    write_json(
        out / "space_learning.json",
        {
            "preset": preset,
            "seed": args.seed,
            "rows": rows,
            "machine": {
                "python": sys.version.split()[0],
                "platform": platform.platform(),
                "cpus": __import__("os").cpu_count(),
            },
        },
    )
    text = markdown(rows, preset)
    write_text(out / "space_learning.md", text)
    figure(reports, out / "space_learning.png")
    print(text)
    print(f"wrote {out / 'space_learning.md'}, .json and .png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
