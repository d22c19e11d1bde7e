"""The HARL experiment's report (sec. 6.2): tables 6.2-6.5 and figs. 6.4-6.6 from job results.

:func:`aggregate_harl` (the tables as a dict), :func:`harl_markdown` (``report.md``) and
:func:`plot_harl` (the PNG figures) work on :func:`~warp_spacebot.training.experiments.harl_job`
result dicts alone.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from warp_spacebot.training.experiments.common import (
    _fmt,
    _group,
    _pyplot,
    _save,
    budget_line,
    provenance_markdown,
    summarise,
)
from warp_spacebot.training.experiments.harl_config import (
    ALGO_LABELS,
    HARL_ALGOS,
    harl_setting_names,
)

__all__ = [
    "HARL_TABLES",
    "aggregate_harl",
    "harl_markdown",
    "plot_harl",
]

#: The thesis's HARL tables: (key, title, setting table, algos).
HARL_TABLES = (
    (
        "table_6_2",
        "Table 6.2: HARL against the baselines (uniform morphology)",
        "morphology",
        ("ppo", "hcp", "harl"),
    ),
    (
        "table_6_3",
        "Table 6.3: intelligent morphology sampling",
        "morphology",
        ("hcp", "hcp-a", "harl", "harl-a"),
    ),
    ("table_6_4", "Table 6.4: failure modes", "failure", HARL_ALGOS),
    (
        "table_6_5",
        "Table 6.5: space robot, every design entry within +-2 % of the centre design",
        "space",
        HARL_ALGOS,
    ),
)


def _setting_order(name: str) -> tuple[int, str]:
    """Row order of the HARL tables: table 6.1's, then the space-robot settings by mission and
    sub-mission (their order in a mission); other settings follow by name."""
    order = harl_setting_names()
    return (order.index(name) if name in order else len(order)), name


def aggregate_harl(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Tables 6.2-6.5 from :func:`harl_job` results.

    Returns:
        ``{"cells": {setting: {algo: summary of the test-set mean return over seeds}},
        "expert": {setting: summary of the frozen expert's test-set mean return},
        "success": {setting: {algo: summary of the test-set success rate}} and
        "expert_success": {setting: summary} (the space-robot settings only),
        "settings": {setting: {label, table}}, "tables": {table key: {title, algos, rows
        [setting]}}, "runs": n}``.
    """
    cells: dict[str, dict[str, Any]] = {}
    expert: dict[str, Any] = {}
    success: dict[str, dict[str, Any]] = {}
    expert_success: dict[str, Any] = {}
    meta: dict[str, dict[str, str]] = {}
    for (setting,), rs in sorted(
        _group(results, "setting").items(), key=lambda kv: _setting_order(kv[0][0])
    ):
        meta[setting] = {"label": rs[0]["label"], "table": rs[0]["table"]}
        cells[setting] = {}
        for (algo,), ars in sorted(
            _group(rs, "algo").items(),
            key=lambda kv: HARL_ALGOS.index(kv[0][0]) if kv[0][0] in HARL_ALGOS else 99,
        ):
            cells[setting][algo] = summarise(r["mean_return"] for r in ars)
            if any(r.get("success_rate") is not None for r in ars):
                success.setdefault(setting, {})[algo] = summarise(
                    r.get("success_rate") for r in ars
                )
        # one frozen expert per task: every expert run scores it on the same test set
        ex = [r for r in rs if r.get("expert_mean_return") is not None]
        by_seed = {r["seed"]: r["expert_mean_return"] for r in ex}
        expert[setting] = summarise(by_seed.values())
        ok = {
            r["seed"]: r["expert_success_rate"]
            for r in ex
            if r.get("expert_success_rate") is not None
        }
        if ok:
            expert_success[setting] = summarise(ok.values())
    tables = {}
    for key, title, kind, algos in HARL_TABLES:
        rows = [s for s, m in meta.items() if m["table"] == kind]
        if rows:
            tables[key] = {"title": title, "algos": list(algos), "rows": rows}
    return {
        "cells": cells,
        "expert": expert,
        "success": success,
        "expert_success": expert_success,
        "settings": meta,
        "tables": tables,
        "runs": len(results),
    }


def harl_markdown(report: Mapping[str, Any]) -> str:
    """``report.md``: tables in the form of 6.2-6.5 plus every algo per setting."""
    lines = ["# HARL experiment (thesis sec. 6.2)", ""]
    cfg = report.get("config")
    if cfg:
        lines += [
            f"{budget_line(report)} Each cell: mean +- sample std over seeds of the "
            "deterministic mean return on the fixed seeded test set of morphologies "
            "(sec. 6.2.2).",
            "",
        ]
    lines += provenance_markdown(report)
    cells, expert, meta = report["cells"], report["expert"], report["settings"]
    for key, t in report["tables"].items():
        algos = t["algos"]
        lines += [
            f"## {t['title']}",
            "",
            "| experiment | " + " | ".join(ALGO_LABELS[a] for a in algos) + " | frozen expert |",
            "| --- |" + " --- |" * (len(algos) + 1),
        ]
        for s in t["rows"]:
            lines.append(
                f"| {meta[s]['label']} | "
                + " | ".join(_fmt(cells[s].get(a)) for a in algos)
                + f" | {_fmt(expert.get(s))} |"
            )
        lines.append("")
        if key == "table_6_5":
            lines += [_space_centre_note((cfg or {}).get("orchid_runs")), ""]
            lines += _success_table(report, t)
    lines += [
        "## Every setting and algorithm",
        "",
        "| setting | experiment | algo | mean return | seeds |",
        "| --- | --- | --- | --- | --- |",
    ]
    for s, row in cells.items():
        for a, summ in row.items():
            lines.append(
                f"| {s} | {meta[s]['label']} | {ALGO_LABELS.get(a, a)} | "
                f"{_fmt(summ)} | {summ['n']} |"
            )
    if report.get("skipped"):
        lines += ["", "## Skipped", ""] + [f"- {k}: {v}" for k, v in report["skipped"].items()]
    if report.get("failures"):
        lines += ["", "## Failed jobs", ""] + [
            f"- `{k}`: {v.strip().splitlines()[-1] if v.strip() else '?'}"
            for k, v in report["failures"].items()
        ]
    return "\n".join(lines).rstrip() + "\n"


def _success_table(report: Mapping[str, Any], table: Mapping[str, Any]) -> list[str]:
    """Table 6.5's success rates on the test set (the thesis gives returns only), as lines."""
    success, expert = report.get("success") or {}, report.get("expert_success") or {}
    rows = [s for s in table["rows"] if s in success]
    if not rows:
        return []
    algos, meta = table["algos"], report["settings"]
    lines = [
        "Success rate on the same test morphologies (mean +- sample std over seeds):",
        "",
        "| experiment | " + " | ".join(ALGO_LABELS[a] for a in algos) + " | frozen expert |",
        "| --- |" + " --- |" * (len(algos) + 1),
    ]
    for s in rows:
        lines.append(
            f"| {meta[s]['label']} | "
            + " | ".join(_fmt(success[s].get(a), 2) for a in algos)
            + f" | {_fmt(expert.get(s), 2)} |"
        )
    return [*lines, ""]


def _space_centre_note(orchid_runs: Sequence[str] | None) -> str:
    """Table 6.5's centre design and expert, in words."""
    if orchid_runs:
        return (
            "Centre design and expert: each mission's hard-gated ORCHID run (its final "
            "design is the centre of the +-2 % range, its sub-mission policy the frozen "
            "expert, its env settings the env's; sec. 6.2.7): "
            + ", ".join(f"`{r}`" for r in orchid_runs)
            + "."
        )
    return (
        "Centre design and expert: the env's nominal (Ta-DAH) design, and a PPO expert "
        "trained there (no `--orchid-run` given; the thesis uses ORCHID's designs and "
        "policies, sec. 6.2.7)."
    )


def plot_harl(results: Sequence[Mapping[str, Any]], out_root: str) -> list[str]:
    """Figures of the HARL experiment as PNG files in ``out_root``; returns their paths.

    * ``fig_6_4_6_5_<setting>.png`` (1-D settings): return against morphology for every algo
      and the frozen expert, mean +- std over seeds, beyond the training range (dotted);
    * ``fig_6_6_<setting>.png`` (1-D settings with HARL-A runs): the adversary density after
      every update of the first seed's HARL-A run, lighter = older; panels: all updates, the
      first 10, the last 10.
    """
    plt = _pyplot()
    paths = []
    for (setting,), rs in _group(results, "setting").items():
        sweeps = [r for r in rs if r.get("sweep")]
        if sweeps:
            fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
            v = np.asarray(sweeps[0]["sweep"]["v"])
            curves: dict[str, list] = {}
            for r in sweeps:
                sw = r["sweep"]
                if len(sw["v"]) != len(v):
                    continue  # a run with another sweep grid (another budget) is not mixed in
                curves.setdefault(r["algo"], []).append(sw[r["algo"]])
                if "expert" in sw:
                    curves.setdefault("expert", []).append(sw["expert"])
            order = [a for a in HARL_ALGOS if a in curves] + (
                ["expert"] if "expert" in curves else []
            )
            for a in order:
                ys = np.asarray(curves[a], float)
                m, s = ys.mean(0), ys.std(0, ddof=1) if len(ys) > 1 else np.zeros(len(v))
                style = dict(ls="--", c="k") if a == "expert" else {}
                (line,) = ax.plot(
                    v, m, marker=".", label=ALGO_LABELS.get(a, "frozen expert"), **style
                )
                ax.fill_between(v, m - s, m + s, alpha=0.12, color=line.get_color(), lw=0)
            for x in sweeps[0]["sweep"]["range"]:
                ax.axvline(x, ls=":", c="k")
            ax.set(
                xlabel="morphology v",
                ylabel="return",
                title=f"{rs[0]['label']}: return against morphology (figs. 6.4-6.5)",
            )
            ax.legend()
            ax.grid(alpha=0.3)
            paths.append(_save(fig, os.path.join(out_root, f"fig_6_4_6_5_{setting}.png")))
        adv = [r for r in rs if r["algo"] == "harl-a" and any("density" in h for h in r["history"])]
        if adv:
            dens = [
                h["density"] for h in min(adv, key=lambda r: r["seed"])["history"] if "density" in h
            ]
            parts = [("all updates", dens), ("first 10", dens[:10]), ("last 10", dens[-10:])]
            fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
            for ax, (title, ds) in zip(axes, parts):
                for i, d in enumerate(ds):
                    ax.plot(d["v"], d["p"], c=plt.cm.Blues(0.25 + 0.75 * (i + 1) / len(ds)))
                ax.set(title=title, xlabel="morphology v", ylabel="adversary density")
                ax.grid(alpha=0.3)
            fig.suptitle(f"{rs[0]['label']}: HARL-A adversary over training (fig. 6.6)")
            paths.append(_save(fig, os.path.join(out_root, f"fig_6_6_{setting}.png")))
    return paths
