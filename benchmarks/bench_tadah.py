"""Ta-DAH Design benchmark (issues 6, 13): a full design run and the batched grid.

The wall time of a full design run, and the grid stage batched against the same grid
evaluated one design at a time with the same kernel.

* ``full_run``: :func:`warp_spacebot.tadah.run_tadah` for the 5 + 6-joint inner-BP mission
  with the default config (grids, Nelder-Mead, table 4.7 arms, the duration search and base
  sizing, the figs. 4.6 / 4.7 sweeps per mount) writing its run folder (figures, USD) to a
  temporary folder; per stage seconds, the chosen bases and durations, and the robot-steps
  of the duration search. Issue 13 asks for under 60 s on one core after compilation.
* ``grid_batched``: :func:`warp_spacebot.tadah.arm.evaluate_arms` on the whole sec. 4.4.1
  5-joint grid (36 designs x 4 sub-missions = 144 envs in one launch).
* ``grid_sequential``: the same grid, one design (4 envs) per call, same kernel and steps.
* ``speedup``: ``grid_sequential / grid_batched`` (> 1: batching pays).

``--quick`` uses 100 steps of 0.02 s, a 0.1 m grid step (9 designs), 3 Nelder-Mead
evaluations, 2 random trajectories, the 24U and 27U bases and 5 joints only. Timings are the
best of ``--repeats`` (1 with ``--quick``; the full run is timed once); the machine may be
shared. The first (compiling) call is not timed: a warm-up run compiles every kernel first.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np

from warp_spacebot.benchmarks.common import best_time, finish

DEFAULT_OUT = Path("bench_results") / "tadah.json"

#: The ``--quick`` design run's :class:`~warp_spacebot.tadah.TadahConfig` fields (the tests'
#: tiny Ta-DAH run too).
QUICK = dict(
    mission="inner_bp",
    joints=(5,),
    duration=2.0,
    dt=0.02,
    grid_step=0.1,
    nm_maxfev=3,
    random_trajectories=2,
    form_factors=("24U", "27U"),
)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line options."""
    p = argparse.ArgumentParser(prog="bench_tadah", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="tiny configuration, a smoke test")
    p.add_argument(
        "--out", default=None, help=f"JSON file, or a directory for tadah.json ({DEFAULT_OUT})"
    )
    p.add_argument("--repeats", type=int, default=None, help="best of N (default 2, quick 1)")
    p.add_argument("--no-table", action="store_true", help="do not print the table")
    return p


def run(args) -> dict:
    """Run the benchmark; returns the JSON-ready report."""
    import torch
    import warp as wp

    from warp_spacebot.tadah import TadahConfig, run_tadah
    from warp_spacebot.tadah.arm import evaluate_arms, link_grid, mission_cases

    wp.config.log_level = wp.LOG_WARNING
    cfg = TadahConfig(**QUICK) if args.quick else TadahConfig(mission="inner_bp", joints=(5, 6))
    repeats = args.repeats or (1 if args.quick else 2)
    report = {
        "benchmark": "tadah",
        "quick": bool(args.quick),
        "repeats": repeats,
        "machine": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "warp": wp.__version__,
        },
        "config": cfg.to_dict(),
        "results": {},
        "errors": [],
    }
    res = report["results"]
    try:
        cases = mission_cases(cfg.mission, 5)
        grid = link_grid(5, cfg)
        for nm in cfg.joints:  # compile / warm up every kernel of the run
            evaluate_arms(link_grid(nm, cfg)[:1], mission_cases(cfg.mission, nm), cfg)
        batched = best_time(lambda: evaluate_arms(grid, cases, cfg), repeats)
        sequential = best_time(
            lambda: [evaluate_arms(grid[i : i + 1], cases, cfg) for i in range(len(grid))], repeats
        )
        steps = round(cfg.duration / cfg.dt)
        res["grid"] = {
            "designs": int(len(grid)),
            "sub_missions": len(cases),
            "envs_batched": int(len(grid) * len(cases)),
            "steps": steps,
            "grid_batched_s": batched,
            "grid_sequential_s": sequential,
            "speedup": sequential / batched,
            "robot_steps_per_s_batched": len(grid) * len(cases) * steps / batched,
            "robot_steps_per_s_sequential": len(grid) * len(cases) * steps / sequential,
        }
    except Exception:  # noqa: BLE001 - report and continue
        report["errors"].append({"part": "grid", "traceback": traceback.format_exc()})
    try:
        holder = {}
        with tempfile.TemporaryDirectory() as tmp:

            def full():
                holder["r"] = run_tadah(cfg.replace(out=tmp), show_progress=False, console=False)

            res["full_run"] = {
                "wall_s": best_time(full, 1),
                "joints": list(cfg.joints),
                "torch_threads": torch.get_num_threads(),
            }
        r = holder["r"]
        res["full_run"]["run_tadah_s"] = r.wall_time_s
        for nm, oc in r.outcomes.items():
            b = oc.base
            res["full_run"][f"nm{nm}"] = {
                **{k: float(v) for k, v in oc.wall_time_s.items()},
                "final_links_m": [float(x) for x in oc.arm.final_links],
                "nelder_mead_evaluations": len(oc.arm.nm_history),
                "form_factor": b.chosen.form_factor if b.chosen else None,
                "duration_s": b.duration,
                "fastest": list(b.fastest) if b.fastest else None,
                "duration_search_robot_steps": b.robot_steps,
                "duration_search_launches": b.launches,
            }
    except Exception:  # noqa: BLE001
        report["errors"].append({"part": "full_run", "traceback": traceback.format_exc()})
    return report


def format_table(report: dict) -> str:
    """Return a plain-text table of the results."""
    r = report["results"]
    lines = [
        f"Ta-DAH benchmark ({'quick' if report['quick'] else 'full'}), best of {report['repeats']}"
    ]
    if "grid" in r:
        g = r["grid"]
        lines += [
            f"  grid: {g['designs']} designs x {g['sub_missions']} sub-missions, "
            f"{g['steps']} steps",
            f"    batched    {g['grid_batched_s']:8.3f} s  "
            f"({g['robot_steps_per_s_batched']:,.0f} robot-steps/s)",
            f"    sequential {g['grid_sequential_s']:8.3f} s  "
            f"({g['robot_steps_per_s_sequential']:,.0f} robot-steps/s)",
            f"    speedup    {g['speedup']:8.2f} x",
        ]
    if "full_run" in r:
        f = r["full_run"]
        lines.append(
            f"  full {'+'.join(map(str, f['joints']))}-joint inner-BP run "
            f"{f['wall_s']:8.3f} s (run_tadah {f.get('run_tadah_s', np.nan):.2f} s, "
            "the rest writes figures and USD)"
        )
        for nm in f["joints"]:
            d = f.get(f"nm{nm}", {})
            lines.append(
                f"    {nm} joints: grid {d.get('grid', np.nan):.2f} s, Nelder-Mead "
                f"{d.get('nelder_mead', np.nan):.2f} s, base {d.get('base', np.nan):.2f}"
                f" s ({d.get('duration_search_robot_steps', 0):,} robot-steps); "
                f"{d.get('form_factor')} at {d.get('duration_s')} s"
            )
    for e in report["errors"]:
        lines.append(f"  ERROR in {e['part']}:\n{e['traceback']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run, print the table, write the JSON; 0 on success, 1 if a part failed."""
    args = build_parser().parse_args(argv)
    return finish(args, run(args), DEFAULT_OUT, "tadah.json", format_table)


if __name__ == "__main__":
    sys.exit(main())
