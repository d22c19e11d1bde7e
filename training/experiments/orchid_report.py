"""The ORCHID experiment's report (sec. 5.2): tables 5.1-5.3 and figs. 5.4-5.5 from job results.

Table 5.4 (the space robot) is ``spacebot experiment space``'s
(:mod:`~warp_spacebot.training.experiments.space_report`).

:func:`aggregate_orchid` (the tables as a dict), :func:`orchid_markdown` (``report.md``) and
:func:`plot_orchid` (the PNG figures) work on job result dicts alone.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from warp_spacebot.training.experiments.common import (
    _boxes,
    _fmt,
    _group,
    _panels,
    _pyplot,
    _save,
    budget_line,
    provenance_markdown,
    summarise,
)
from warp_spacebot.training.experiments.orchid_config import (
    BASELINE_STEP_RATIO,
    BASELINE_TRIALS,
    METHOD_LABELS,
    ORCHID_METHODS,
    ORCHID_SYSTEMS,
    RETURN_THRESHOLDS,
)

__all__ = [
    "aggregate_orchid",
    "steps_to_threshold",
    "curve_mean",
    "spread_ratio",
    "orchid_markdown",
    "plot_orchid",
]


def _method_order(m: str) -> int:
    order = ORCHID_METHODS["ppo"]
    return order.index(m) if m in order else len(order)


def _system_order(s: str) -> int:
    keys = list(ORCHID_SYSTEMS)
    return keys.index(s) if s in keys else len(keys)


def steps_to_threshold(curve: Sequence[float | None], env_steps: float, threshold: float):
    """Env steps until ``curve`` (equal steps per point, ``env_steps`` in all) first reaches
    ``threshold``: ``(i + 1) x env_steps / len(curve)`` for the first such point ``i``, None
    when it never does (or there is no curve)."""
    for i, v in enumerate(curve or []):
        if v is not None and v >= threshold:
            return (i + 1) * env_steps / len(curve)
    return None


def curve_mean(curve: Sequence[float | None] | None) -> float | None:
    """The area under a learning curve over its env steps (equal steps per point): the mean
    of its values (points without a value left out), None without any."""
    vals = [v for v in curve or [] if v is not None]
    return float(np.mean(vals)) if vals else None


def spread_ratio(rs: Sequence[Mapping[str, Any]], name: str) -> dict[str, Any]:
    """Table 5.3's agreement measure for entry ``name`` over a cell's runs: ``{"start_std",
    "final_std" (sample std over seeds), "ratio" = final_std / start_std}`` (None where fewer
    than two runs record a start, or the starts do not differ). A ratio well below 1 means
    the seeds converge from different starts; about 1 means the design hardly moved and the
    finals merely inherit the starts' spread."""
    pairs = [(r["initial_design"][name], r["design"][name]) for r in rs if r.get("initial_design")]
    if len(pairs) < 2:
        return {"start_std": None, "final_std": None, "ratio": None}
    start = float(np.std([a for a, _ in pairs], ddof=1))
    final = float(np.std([b for _, b in pairs], ddof=1))
    return {"start_std": start, "final_std": final, "ratio": final / start if start > 0 else None}


def aggregate_orchid(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Tables 5.1-5.3 from job results (:func:`orchid_job` / :func:`ppo_job` /
    :func:`baseline_job` dicts).

    Returns:
        ``{"cells": [{system, control, method, task, return, seconds, env_steps, design {name:
        summary over seeds of the final design}, design_std_mean {name: mean of the runs' own
        design std}, spread {name: :func:`spread_ratio`}, threshold (:data:`RETURN_THRESHOLDS`
        [return]), steps_to_threshold (summary over the runs that reach it), reached (how many
        runs with a curve reach it), curves (runs with a curve), curve_mean (summary of
        :func:`curve_mean`)}], "table_5_1": {system: {method: seconds summary}}, "runs": n}``;
        summaries are :func:`summarise` dicts.
    """
    cells = []
    groups = _group(results, "system", "control", "method")
    for (system, control, method), rs in sorted(
        groups.items(), key=lambda kv: (_system_order(kv[0][0]), kv[0][1], _method_order(kv[0][2]))
    ):
        names = list(rs[0]["design"])
        design = {n: summarise(r["design"][n] for r in rs) for n in names}
        own = {n: summarise((r.get("design_std") or {}).get(n) for r in rs) for n in names}
        thr = RETURN_THRESHOLDS.get(system)
        speed = [
            None if thr is None else steps_to_threshold(r.get("curve"), r["env_steps"], thr)
            for r in rs
        ]
        cells.append(
            {
                "system": system,
                "control": control,
                "method": method,
                "task": rs[0]["task"],
                "seeds": [r["seed"] for r in rs],
                "return": summarise(r["final_return"] for r in rs),
                "seconds": summarise(r["seconds"] for r in rs),
                "env_steps": summarise(r["env_steps"] for r in rs),
                "design": design,
                "design_std_mean": {n: s["mean"] for n, s in own.items()},
                "spread": {n: spread_ratio(rs, n) for n in names},
                "threshold": thr,
                "steps_to_threshold": summarise(s for s in speed if s is not None),
                "reached": sum(s is not None for s, r in zip(speed, rs) if r.get("curve")),
                "curves": sum(bool(r.get("curve")) for r in rs),
                "curve_mean": summarise(curve_mean(r.get("curve")) for r in rs),
            }
        )
    t51: dict[str, dict[str, Any]] = {}
    for c in cells:
        if c["control"] == "ppo" and c["method"].startswith("orchid-"):
            t51.setdefault(c["system"], {})[c["method"]] = c["seconds"]
    return {
        "cells": cells,
        "table_5_1": t51,
        "runs": len(results),
    }


def _hms(seconds: float | None) -> str:
    if seconds is None:
        return "n/a"
    if seconds < 3600:
        return f"{seconds:.1f} s"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _label(system: str) -> str:
    return ORCHID_SYSTEMS.get(system, (system,))[0]


def _mark_smallest(values: Sequence[float | None]) -> list[str]:
    """Table 5.3's marks: the smallest in bold, the next smallest in italics."""
    finite = sorted({v for v in values if v is not None})
    out = []
    for v in values:
        if v is None:
            out.append("n/a")
        elif v == finite[0]:
            out.append(f"**{v:.3g}**")
        elif len(finite) > 1 and v == finite[1]:
            out.append(f"*{v:.3g}*")
        else:
            out.append(f"{v:.3g}")
    return out


def orchid_markdown(report: Mapping[str, Any]) -> str:
    """``report.md``: tables in the form of 5.1-5.3 (one row per system, method or entry)."""
    cells = report["cells"]
    lines = ["# ORCHID experiment (thesis sec. 5.2)", ""]
    cfg = report.get("config")
    if cfg:
        lines += [f"{budget_line(report)} Mean +- sample std over seeds.", ""]
    lines += provenance_markdown(report)
    lines += [
        "## Final return (figs. 5.4-5.5)",
        "",
        "| system | control | method | return | run time | env steps | seeds |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c in cells:
        lines.append(
            f"| {_label(c['system'])} | {c['control'].upper()} | "
            f"{METHOD_LABELS.get(c['method'], c['method'])} | {_fmt(c['return'])} | "
            f"{_hms(c['seconds']['mean'])} | {c['env_steps']['mean']:.0f} | "
            f"{c['return']['n']} |"
        )
    t51 = report["table_5_1"]
    if t51:
        horizons = [
            m
            for m in ORCHID_METHODS["ppo"]
            if m.startswith("orchid-") and any(m in row for row in t51.values())
        ]
        lines += [
            "",
            "## Table 5.1: ORCHID run time per gradient horizon k (mean over seeds)",
            "",
            "| system | "
            + " | ".join(m.replace("orchid-k", "k=").replace("orchid-", "k=") for m in horizons)
            + " |",
            "| --- |" + " --- |" * len(horizons),
        ]
        for system, row in t51.items():
            lines.append(
                f"| {_label(system)} | "
                + " | ".join(_hms(row[m]["mean"]) if m in row else "n/a" for m in horizons)
                + " |"
            )
    base = ("grid", "cmaes", "random", "orchid-k1", "ppo")
    t52 = [c for c in cells if c["method"] in base]
    if t52:

        def by_system(cell: Callable[[dict[str, Any], str], str]) -> list[str]:
            """The header and one row per (system, control): ``cell(by_method, method)``."""
            out = [
                "| system | control | " + " | ".join(METHOD_LABELS[m] for m in base) + " |",
                "| --- | --- |" + " --- |" * len(base),
            ]
            for (system, control), rs in _group(t52, "system", "control").items():
                by = {c["method"]: c for c in rs}
                out.append(
                    f"| {_label(system)} | {control.upper()} | "
                    + " | ".join(cell(by, m) for m in base)
                    + " |"
                )
            return out

        def step_ratio(by: dict[str, Any], m: str) -> str:
            ref = by.get("orchid-k1", {}).get("env_steps", {}).get("mean")
            return f"{by[m]['env_steps']['mean'] / ref:.2f}" if m in by and ref else "n/a"

        lines += [
            "",
            "## Table 5.2: run time of ORCHID and the baselines (mean over seeds; a "
            "grid search is the whole grid)",
            "",
            *by_system(lambda by, m: _hms(by[m]["seconds"]["mean"]) if m in by else "n/a"),
            "",
            f"Budget rule (thesis sec. 5.2.2 scaled): a random / CMA-ES search runs "
            f"{BASELINE_TRIALS} trials with {BASELINE_STEP_RATIO} x one ORCHID run's env steps "
            "in all (thesis: 20 x 1e6 against 4000 x 2500 = 1e7); the grid's trials get the "
            "same steps each. Env steps of each method over ORCHID's:",
            "",
            *by_system(step_ratio),
        ]
    speed = [c for c in cells if c.get("curves")]
    if speed:
        lines += [
            "",
            "## Learning speed (does not saturate where the final return does)",
            "",
            "Env steps until the return first reaches the system's threshold (mean over the "
            "runs that reach it; ORCHID / PPO: the training episodes' return per iteration, "
            "a search: its best trial's evaluation return after each trial), and the area "
            "under the learning curve over the run's env steps (its mean return).",
            "",
            "| system | control | method | threshold | env steps to threshold | reached | "
            "curve mean | final return |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for c in speed:
            lines.append(
                f"| {_label(c['system'])} | {c['control'].upper()} | "
                f"{METHOD_LABELS.get(c['method'], c['method'])} | {c['threshold']:g} | "
                f"{_fmt(c['steps_to_threshold'], 0)} | {c['reached']}/{c['curves']} | "
                f"{_fmt(c['curve_mean'])} | {_fmt(c['return'])} |"
            )
    lines += [
        "",
        "## Table 5.3: final designs (mean +- std across seeds; the std marked: "
        "smallest **bold**, next *italic*)",
        "",
    ]
    t53 = [c for c in cells if c["method"] in ("cmaes", "random", "orchid-k1")]
    for (system, control), rs in _group(t53, "system", "control").items():
        rs = sorted(rs, key=lambda c: _method_order(c["method"]))
        lines += [
            f"### {_label(system)}, {control.upper()}",
            "",
            "| entry | "
            + " | ".join(METHOD_LABELS[c["method"]] for c in rs)
            + " | std: "
            + " | std: ".join(METHOD_LABELS[c["method"]] for c in rs)
            + " |",
            "| --- |" + " --- |" * (2 * len(rs)),
        ]
        for name in rs[0]["design"]:
            means = [f"{c['design'][name]['mean']:.3g}" for c in rs]
            stds = _mark_smallest([c["design"][name]["std"] for c in rs])
            lines.append(f"| {name} | " + " | ".join(means) + " | " + " | ".join(stds) + " |")
        lines.append("")
    t53s = [
        c
        for c in cells
        if c["method"].startswith("orchid-")
        and any(v["ratio"] is not None for v in c.get("spread", {}).values())
    ]
    if t53s:
        lines += [
            "### Agreement across seeds from different starts",
            "",
            "Std of the final designs over std of the starts, per entry (below 1: the seeds "
            "converge; about 1: the finals keep the starts' spread, the design hardly moved).",
            "",
            "| system | control | method | entry | start std | final std | final / start |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for c in t53s:
            for name, v in c["spread"].items():
                if v["ratio"] is None:
                    continue
                lines.append(
                    f"| {_label(c['system'])} | {c['control'].upper()} | "
                    f"{METHOD_LABELS.get(c['method'], c['method'])} | {name} | "
                    f"{v['start_std']:.3g} | {v['final_std']:.3g} | {v['ratio']:.3g} |"
                )
        lines.append("")
    if report.get("failures"):
        lines += (
            ["## Failed jobs", ""]
            + [
                f"- `{k}`: {v.strip().splitlines()[-1] if v.strip() else '?'}"
                for k, v in report["failures"].items()
            ]
            + [""]
        )
    return "\n".join(lines).rstrip() + "\n"


def plot_orchid(report: Mapping[str, Any], out_root: str) -> list[str]:
    """Figures of the ORCHID experiment as PNG files in ``out_root``; returns their paths.

    * ``fig_5_4_horizons.png``: returns over seeds per gradient horizon, one panel per system;
    * ``fig_5_5_methods.png``: returns per method (ORCHID k=1, PPO alone, baselines, PID), one
      panel per (system, controller);
    * ``final_designs.png``: each run's final design per method, one panel per (system, design
      entry): the spread of table 5.3.
    """
    plt = _pyplot()
    cells = report["cells"]
    paths = []
    horizon_cells = [
        c for c in cells if c["control"] == "ppo" and c["method"].startswith("orchid-")
    ]
    if horizon_cells:
        systems = sorted({c["system"] for c in horizon_cells}, key=_system_order)
        fig, axes = plt.subplots(
            1,
            len(systems),
            figsize=(4.2 * len(systems), 3.6),
            squeeze=False,
            constrained_layout=True,
        )
        for ax, system in zip(axes[0], systems):
            cs = [c for c in horizon_cells if c["system"] == system]
            _boxes(
                ax,
                [c["return"]["values"] for c in cs],
                [c["method"].replace("orchid-k", "k=").replace("orchid-", "") for c in cs],
            )
            ax.set(title=_label(system), ylabel="return")
        fig.suptitle("ORCHID per gradient horizon (fig. 5.4)")
        paths.append(_save(fig, os.path.join(out_root, "fig_5_4_horizons.png")))
    main = [
        c
        for c in cells
        if not (
            c["control"] == "ppo"
            and c["method"].startswith("orchid-")
            and c["method"] != "orchid-k1"
        )
    ]
    if main:
        panels = sorted(
            {(c["system"], c["control"]) for c in main}, key=lambda p: (_system_order(p[0]), p[1])
        )
        fig, axes = _panels(len(panels), 3, 4.6, 3.8)
        for ax, (system, control) in zip(axes, panels):
            cs = [c for c in main if (c["system"], c["control"]) == (system, control)]
            _boxes(
                ax,
                [c["return"]["values"] for c in cs],
                [METHOD_LABELS.get(c["method"], c["method"]) for c in cs],
            )
            ax.set(title=f"{_label(system)}, {control.upper()}", ylabel="return")
        fig.suptitle("ORCHID and baselines (fig. 5.5)")
        paths.append(_save(fig, os.path.join(out_root, "fig_5_5_methods.png")))
    if cells:
        panels = []
        for (system, control), cs in _group(main or cells, "system", "control").items():
            for name in cs[0]["design"]:
                panels.append((system, control, name, cs))
        fig, axes = _panels(len(panels), 4, 4.2, 3.6)
        for ax, (system, control, name, cs) in zip(axes, panels):
            cs = sorted(cs, key=lambda c: _method_order(c["method"]))
            for i, c in enumerate(cs):
                ys = c["design"][name]["values"]
                ax.plot(
                    np.full(len(ys), i) + 0.06 * np.linspace(-1, 1, len(ys)), ys, "o", alpha=0.7
                )
                ax.errorbar(
                    i + 0.25,
                    c["design"][name]["mean"],
                    c["design"][name]["std"],
                    fmt="k_",
                    capsize=4,
                )
            ax.set_xticks(
                range(len(cs)),
                [METHOD_LABELS.get(c["method"], c["method"]) for c in cs],
                rotation=30,
                ha="right",
            )
            ax.set(
                title=f"{_label(system)}, {control.upper()}",
                ylabel=name,
                xlim=(-0.5, len(cs) - 0.5),
            )
            ax.grid(alpha=0.3, axis="y")
        fig.suptitle("Final designs across seeds (table 5.3: mean +- std)")
        paths.append(_save(fig, os.path.join(out_root, "final_designs.png")))
    return paths
