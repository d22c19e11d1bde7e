"""Helpers of the benchmark modules: timing, the ratio tables, the machine record and the end
of every module's ``main`` (write the JSON, print the table); :class:`RatioBench` puts them
together for an env-steps/s benchmark of contenders per env count (its options, run, result
and table)."""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "RatioBench",
    "add_ratios",
    "best_time",
    "finish",
    "load_average",
    "load_note",
    "machine_info",
    "ratio_table",
    "ratio_result",
    "run_parts",
]


@dataclass(frozen=True)
class RatioBench:
    """The frame of an env-steps/s benchmark of contenders per env count (``bench_<name>``):
    its env counts and steps per rollout, full and ``--quick``, its contenders (``ours``
    against ``baselines``, rows of :func:`ratio_table` ``width`` wide), and whether
    ``--repeats`` is an option (default 3 repeats, 1 with ``--quick``)."""

    name: str
    sizes: tuple[int, ...]
    steps: int
    quick_sizes: tuple[int, ...]
    quick_steps: int
    ours: tuple[str, ...]
    baselines: tuple[str, ...]
    width: int = 14
    repeats_option: bool = False

    @property
    def default_out(self) -> Path:
        """``bench_results/<name>.json``."""
        return Path("bench_results") / f"{self.name}.json"

    def parser(self, doc: str) -> argparse.ArgumentParser:
        """The command-line options (``--quick``, ``--out``, sizes, steps); ``doc``'s first
        line is the description."""
        p = argparse.ArgumentParser(prog=f"bench_{self.name}", description=doc.splitlines()[0])
        quick = f"tiny run: {self.quick_sizes} envs x {self.quick_steps} steps"
        p.add_argument("--quick", action="store_true", help=quick)
        out = f"JSON file, or a directory for {self.default_out.name} ({self.default_out})"
        p.add_argument("--out", default=None, help=out)
        envs = f"env counts ({self.sizes})"
        p.add_argument("--envs", type=int, nargs="+", default=None, help=envs)
        steps = f"steps per rollout (default {self.steps})"
        p.add_argument("--steps", type=int, default=None, help=steps)
        if self.repeats_option:
            repeats = "best of this many (default 3)"
            p.add_argument("--repeats", type=int, default=None, help=repeats)
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--no-table", action="store_true", help="do not print the table")
        return p

    def resolve(self, args: argparse.Namespace) -> tuple[tuple[int, ...], int, int]:
        """``(sizes, steps, repeats)`` of a run: the options where given, else the defaults."""
        sizes = tuple(args.envs or (self.quick_sizes if args.quick else self.sizes))
        steps = args.steps or (self.quick_steps if args.quick else self.steps)
        repeats = getattr(args, "repeats", None) or (1 if args.quick else 3)
        return sizes, steps, repeats

    def measure(
        self, parts: Iterable[tuple[str, Callable[[], dict | list[dict]]]]
    ) -> tuple[list[dict[str, Any]], list[str]]:
        """:func:`run_parts` (progress as ``bench_<name>: label``), then the ratios of ``ours``
        to the baselines (:func:`add_ratios`): the rows and the error lines."""
        rows, errors = run_parts(f"bench_{self.name}", parts)
        add_ratios(rows, self.ours, self.baselines)
        return rows, errors

    def result(
        self,
        task: str,
        args: argparse.Namespace,
        rows: list[dict[str, Any]],
        errors: list[str],
        notes: list[str],
        load_start: tuple[float, ...] | None,
        **versions: str,
    ) -> dict[str, Any]:
        """:func:`ratio_result` of benchmark ``name``, its config the ``envs``, ``steps`` and
        ``repeats`` of :meth:`resolve`."""
        sizes, steps, repeats = self.resolve(args)
        config = {"envs": list(sizes), "steps": steps, "repeats": repeats}
        return ratio_result(self.name, task, args, config, rows, errors, notes, load_start,
                            **versions)  # fmt: skip

    def table(self, result: dict[str, Any]) -> str:
        """:func:`ratio_table` of ``result``: env-steps/s per contender and size, then the
        ratios of ``ours`` to every baseline."""
        return ratio_table(result, self.ours, self.baselines, width=self.width)

    def main(
        self,
        doc: str,
        run: Callable[[argparse.Namespace], dict[str, Any]],
        argv: list[str] | None = None,
    ) -> int:
        """Parse ``argv`` (:meth:`parser`), ``run`` the benchmark, print the table and write
        the JSON (:func:`finish`); 0 on success, 1 if a part failed."""
        args = self.parser(doc).parse_args(argv)
        return finish(args, run(args), self.default_out, self.default_out.name, self.table)


def best_time(fn: Callable[[], Any], repeats: int) -> float:
    """The shortest of ``repeats`` wall times of ``fn()`` [s] (the least disturbed run)."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def load_average() -> tuple[float, ...] | None:
    """The 1-, 5- and 15-minute load averages, None where the OS has none."""
    return os.getloadavg() if hasattr(os, "getloadavg") else None


def run_parts(
    prefix: str, parts: Iterable[tuple[str, Callable[[], dict | list[dict]]]]
) -> tuple[list[dict[str, Any]], list[str]]:
    """Run every ``(label, measure)`` of ``parts`` with torch on one thread (the baselines are
    single-threaded: one core to one core): the rows they return, and one error line per part
    that failed (the others are still measured). Progress goes to stderr as ``prefix: label``.
    """
    import torch

    rows: list[dict[str, Any]] = []
    errors: list[str] = []
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for label, measure in parts:
            print(f"{prefix}: {label}", file=sys.stderr, flush=True)
            try:
                out = measure()
            except Exception as exc:  # keep measuring the others
                errors.append(f"{label}: {type(exc).__name__}: {exc}")
                print(traceback.format_exc(), file=sys.stderr, flush=True)
                continue
            rows.extend(out if isinstance(out, list) else [out])
    finally:
        torch.set_num_threads(threads)
    return rows, errors


def add_ratios(rows: list[dict[str, Any]], ours: Sequence[str], baselines: Sequence[str]) -> None:
    """Add ``ratio_to_<baseline>`` (env-steps/s of ours over the baseline's at the same
    ``envs``) to every row of ``ours``, in place."""
    base = {(r["backend"], r["envs"]): r["env_steps_per_s"] for r in rows
            if r["backend"] in baselines}  # fmt: skip
    for r in rows:
        if r["backend"] in ours:
            for b in baselines:
                ref = base.get((b, r["envs"]))
                if ref is not None:
                    r[f"ratio_to_{b}"] = r["env_steps_per_s"] / ref


def ratio_table(
    result: dict[str, Any], ours: Sequence[str], baselines: Sequence[str], width: int = 14
) -> str:
    """Plain-text table of ``result["results"]`` rows (``backend``, ``envs``,
    ``env_steps_per_s``, ``ratio_to_<baseline>``): env-steps/s per contender and size, then
    the ratios of ``ours`` to every baseline."""
    sizes = result["config"]["envs"]
    by = {(r["backend"], r["envs"]): r for r in result["results"]}
    lines = [f"{'env-steps/s':<18}" + "".join(f"{f'{n} envs':>{width}}" for n in sizes)]
    for name in [*ours, *baselines]:
        cells = [by.get((name, n)) for n in sizes]
        row = (f"{c['env_steps_per_s']:>{width},.0f}" if c else f"{'-':>{width}}" for c in cells)
        lines.append(f"{name:<18}" + "".join(row))
    for b in baselines:
        lines.append(f"ratio to {b}:")
        for name in ours:
            cells = [by.get((name, n), {}).get(f"ratio_to_{b}") for n in sizes]
            row = (f"{c:>{width}.2f}" if c else f"{'-':>{width}}" for c in cells)
            lines.append(f"  {name:<16}" + "".join(row))
    return "\n".join(lines)


def machine_info(load_start: tuple[float, ...] | None, **versions: str) -> dict[str, Any]:
    """The ``"machine"`` record of a result: platform, Python, cores, the given package
    ``versions`` and the load average at the start and now (None where unknown)."""
    end = load_average()
    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        **versions,
        "loadavg_start_end": [list(load_start), list(end)] if load_start and end else None,
    }


def load_note(load_start: tuple[float, ...] | None) -> str | None:
    """A note for the result when the machine was busy at the start (load average > 1.5)."""
    if load_start is None or load_start[0] <= 1.5:
        return None
    return (
        f"load average {load_start[0]:.1f} at the start on {os.cpu_count()} cores: other "
        "processes compete for the CPU; best-of-k repeats reduce, but do not remove, the "
        "noise"
    )


def ratio_result(
    benchmark: str,
    task: str,
    args: argparse.Namespace,
    config: dict[str, Any],
    rows: list[dict[str, Any]],
    errors: list[str],
    notes: list[str],
    load_start: tuple[float, ...] | None,
    **versions: str,
) -> dict[str, Any]:
    """The result of an env-steps/s benchmark of contenders per env count (the rows of
    :func:`ratio_table`): ``config`` after ``quick``, then ``seed`` and ``torch_threads``
    (one), the machine (:func:`machine_info` with ``versions``), and ``notes`` with
    :func:`load_note`'s."""
    note = load_note(load_start)
    return {
        "benchmark": benchmark,
        "task": task,
        "config": {
            "quick": bool(args.quick),
            **config,
            "seed": args.seed,
            "torch_threads": 1,
        },
        "machine": machine_info(load_start, **versions),
        "results": rows,
        "errors": errors,
        "notes": [*notes, note] if note else notes,
    }


def finish(
    args: argparse.Namespace,
    result: dict[str, Any],
    default_out: Path,
    filename: str,
    format_table: Callable[[dict[str, Any]], str],
) -> int:
    """The end of every module's ``main``: write the JSON (atomic) to ``args.out`` (a file, a
    folder, or ``default_out``), print the table unless ``args.no_table``; 0 on success, 1 if
    ``result["errors"]`` lists a failed part."""
    from warp_spacebot.io import json_out_path, write_json

    out = json_out_path(args.out, default_out, filename)
    write_json(out, result, allow_nan=False)
    if not getattr(args, "no_table", False):
        print(format_table(result))
    print(f"wrote {out}")
    return 1 if result["errors"] else 0
