"""The space-robot experiment's report: table 5.4, the designs, whole missions, figures, USD.

:func:`aggregate_space` turns :func:`~warp_spacebot.training.experiments.space_job` results
into the report dict; :func:`space_markdown` writes it as ``report.md``; :func:`plot_space`
draws one design-trajectory figure per mission; :func:`write_design_stages` writes the final
ORCHID designs as USD robots and copies the best ORCHID inner-BP whole-mission flight (USD
rollout and picture strip) next to the report. :func:`parse_markdown_tables` reads the tables
of a ``report.md`` back (the committed reference results are checked with it).

Numbers are the mean and the sample standard deviation (``ddof=1``; 0 for one run) over
seeds; ORCHID "wins" a sub-mission when its seed-mean is higher than the Ta-DAH robot's.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from warp_spacebot.training.experiments.common import (
    _group,
    _panels,
    _save,
    provenance_markdown,
    summarise,
)
from warp_spacebot.training.experiments.space_config import SPACE_METHODS, THESIS_DESIGNS

__all__ = [
    "aggregate_space",
    "space_markdown",
    "plot_space",
    "write_design_stages",
    "parse_markdown_tables",
]

#: Per sub-mission metrics of table 5.4 (``summarize``'s names).
METRICS = ("success_rate", "mean_return", "max_return", "mean_final_distance")

#: Table labels of the robots.
ROBOT_LABELS = {"orchid": "ORCHID", "tadah": "Ta-DAH + PPO"}


def _metric(runs: Sequence[Mapping[str, Any]], key: str, who: str, metric: str):
    return summarise(r["sub_missions"][key][who][metric] for r in runs)


def _end_causes(runs: Sequence[Mapping[str, Any]], key: str, who: str) -> dict[str, float]:
    causes: dict[str, list[float]] = {}
    for r in runs:
        for c, f in r["sub_missions"][key][who]["end_causes"].items():
            causes.setdefault(c, []).append(f)
    return {c: float(np.sum(v) / len(runs)) for c, v in causes.items()}


def aggregate_space(results: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """The report of the finished ``space_job`` results.

    Returns:
        ``{"runs", "missions": {mission: {"seeds": {method: [...]}, "sub_missions": {key:
        {method: {"ppo" | "oracle": {metric: summary, "end_causes"}}}}, "whole_mission":
        {method: {"ppo" | "oracle": {"success_rate", "mission_time": summary}}}, "designs":
        {"names", "initial", "orchid": {name: summary}, "thesis"}, "wins": {"mean_return",
        "success_rate", "of"}, "seconds": {method: summary}, "trajectories": [...]}}, "claims"}``.
    """
    results = list(results)
    out: dict[str, Any] = {"runs": len(results), "missions": {}}
    by = _group(results, "mission", "method")
    missions = sorted({r["mission"] for r in results}, key=list(THESIS_DESIGNS).index)
    wins_mean = wins_success = compared = 0
    for m in missions:
        runs = {meth: by.get((m, meth), []) for meth in SPACE_METHODS}
        any_runs = next(rs for rs in runs.values() if rs)
        keys = list(any_runs[0]["sub_missions"])
        names = list(any_runs[0]["design_names"])
        subs: dict[str, Any] = {}
        for key in keys:
            subs[key] = {}
            for meth, rs in runs.items():
                if not rs:
                    continue
                subs[key][meth] = {
                    who: {
                        **{x: _metric(rs, key, who, x) for x in METRICS},
                        "end_causes": _end_causes(rs, key, who),
                    }
                    for who in ("ppo", "oracle")
                }
            if all(runs.values()):
                o, t = subs[key]["orchid"]["ppo"], subs[key]["tadah"]["ppo"]
                compared += 1
                wins_mean += o["mean_return"]["mean"] > t["mean_return"]["mean"]
                wins_success += o["success_rate"]["mean"] > t["success_rate"]["mean"]
        whole = {
            meth: {
                who: {
                    "success_rate": summarise(
                        r["whole_mission"][who]["mission_success_rate"] for r in rs
                    ),
                    "mission_time": summarise(
                        r["whole_mission"][who]["mean_mission_time"] for r in rs
                    ),
                }
                for who in ("ppo", "oracle")
            }
            for meth, rs in runs.items()
            if rs
        }
        orchid = runs["orchid"]
        designs = {
            "names": names,
            "initial": dict(any_runs[0]["initial_design"]),
            "orchid": {n: summarise(r["design"][n] for r in orchid) for n in names}
            if orchid
            else {},
            "thesis": dict(THESIS_DESIGNS[m]),
        }
        out["missions"][m] = {
            "seeds": {meth: [r["seed"] for r in rs] for meth, rs in runs.items()},
            "iterations": any_runs[0]["iterations"],
            "env_steps_per_sub_mission": any_runs[0]["env_steps_per_sub_mission"],
            "sub_missions": subs,
            "whole_mission": whole,
            "designs": designs,
            "orchid_designs": [{"seed": r["seed"], "design": dict(r["design"])} for r in orchid],
            "trajectories": [{"seed": r["seed"], "means": r["trajectory"]} for r in orchid],
            "seconds": {
                meth: summarise(r["seconds"] for r in rs) for meth, rs in runs.items() if rs
            },
            "nm": any_runs[0]["nm"],
            "orchid_flights": [
                {
                    "seed": r["seed"],
                    "controller": who,
                    "mission_success_rate": r["whole_mission"][who]["mission_success_rate"],
                    "mean_mission_time": r["whole_mission"][who]["mean_mission_time"],
                    "rollout": r["whole_mission"][who].get("rollout"),
                }
                for r in orchid
                for who in ("ppo", "oracle")
            ],
        }
    out["claims"] = {
        "orchid_wins_mean_return": wins_mean,
        "orchid_wins_success_rate": wins_success,
        "sub_missions_compared": compared,
        "thesis_wins": "9 of 12 (table 5.4, mean return)",
    }
    return out


def _f(s: Mapping[str, Any] | None, digits: int = 2) -> str:
    if not s or s.get("mean") is None:
        return "n/a"
    return f"{s['mean']:.{digits}f} +- {s['std']:.{digits}f}"


def space_markdown(report: Mapping[str, Any]) -> str:
    """``report.md``: table 5.4 per mission, whole missions, designs, the thesis's claims."""
    cfg = report.get("config", {})
    lines = [
        "# Space robot: ORCHID vs Ta-DAH Design + PPO (table 5.4, sec. 5.2.7)",
        "",
        f"Preset `{cfg.get('preset', '?')}`{' (tiny)' if cfg.get('tiny') else ''}; "
        f"{report['runs']} runs. Mean +- sample std over seeds. PPO: the learned policies "
        "(deterministic); oracle: the reference controller on the same robot and starts. "
        "Returns are this package's progress reward, not comparable with the thesis's "
        "numbers.",
        "",
    ]
    if cfg.get("physics_gradient_only"):
        lines += [
            "ORCHID here takes J_v's design gradient through the re-simulated physics alone "
            "(`--physics-gradient-only`: the critic's design input detached); everything else "
            "is as in the experiment without the flag.",
            "",
        ]
    lines += provenance_markdown(report)
    for m, r in report["missions"].items():
        lines += [
            f"## {m}",
            "",
            f"{r['iterations']} iterations, {r['env_steps_per_sub_mission']} env steps per "
            f"sub-mission and robot; seeds {r['seeds']}. Training time per run: "
            + ", ".join(
                f"{ROBOT_LABELS[meth]} {_f(sec, 0)} s" for meth, sec in r["seconds"].items()
            )
            + ".",
            "",
            "| sub-mission | robot | PPO success | PPO mean return | PPO max return | "
            "PPO final distance [m] | PPO episode ends | oracle success |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for key, per in r["sub_missions"].items():
            for meth, s in per.items():
                p, o = s["ppo"], s["oracle"]
                ends = ", ".join(f"{c} {f:.2f}" for c, f in p["end_causes"].items()) or "-"
                lines.append(
                    f"| {key} | {ROBOT_LABELS[meth]} | {_f(p['success_rate'])} | "
                    f"{_f(p['mean_return'], 1)} | {_f(p['max_return'], 1)} | "
                    f"{_f(p['mean_final_distance'])} | {ends} | {_f(o['success_rate'])} |"
                )
        lines += [
            "",
            "Whole mission (state carried through the four sub-missions):",
            "",
            "| robot | controller | mission success | mission time [s] |",
            "|---|---|---|---|",
        ]
        for meth, w in r["whole_mission"].items():
            for who, s in w.items():
                lines.append(
                    f"| {ROBOT_LABELS[meth]} | {who} | {_f(s['success_rate'])} | "
                    f"{_f(s['mission_time'], 1)} |"
                )
        d = r["designs"]
        lines += [
            "",
            "Designs (eq. 5.21 entries [m, kg]):",
            "",
            "| entry | Ta-DAH (ORCHID's start) | ORCHID final | thesis ORCHID |",
            "|---|---|---|---|",
        ]
        for n in d["names"]:
            lines.append(
                f"| {n} | {d['initial'][n]:.3f} | {_f(d['orchid'].get(n), 3)} | "
                f"{d['thesis'].get(n, float('nan')):.3f} |"
            )
        lines.append("")
    lines += _gradient_lines(
        report.get("design_gradients") or {}, bool(cfg.get("physics_gradient_only"))
    )
    c = report["claims"]
    lines += [
        "## The thesis's claims at this budget",
        "",
        f"- ORCHID outperforms Ta-DAH Design on {c['thesis_wins']} in the thesis. Here ORCHID's "
        f"seed-mean is higher on {c['orchid_wins_mean_return']} of "
        f"{c['sub_missions_compared']} sub-missions by mean return and on "
        f"{c['orchid_wins_success_rate']} by success rate.",
        "",
    ]
    if report.get("usd_designs"):
        lines += ["USD robots of the final ORCHID designs:", ""]
        lines += [f"- `{p}`" for p in report["usd_designs"].get("designs", [])]
        best = report["usd_designs"].get("best_rollout")
        if best:
            who = (
                "the learned policies"
                if best["controller"] == "ppo"
                else "the oracle: no learned policy completed one"
            )
            lines += [
                "",
                f"Best ORCHID inner-BP whole mission (seed {best['seed']}, flown by {who}, "
                f"robot {best['robot']}): `{best['stage']}`",
                "",
                f"![ORCHID inner-BP mission]({best['strip']})",
            ]
        lines.append("")
    for fig in report.get("figures", []):
        lines += [f"![{fig}]({fig})", ""]
    return "\n".join(lines)


def _gradient_lines(grads: Mapping[str, Any], physics_only: bool = False) -> list[str]:
    if not grads:
        return []
    trained = (
        "with the critic's design input (these runs trained on the physics part alone)"
        if physics_only
        else "as trained"
    )
    lines = [
        "## Where the final ORCHID designs' gradients come from",
        "",
        "One probing rollout per sub-mission at the final state (`--design-gradients`): the "
        f"norm of J_v's gradient in the design mean {trained}, the share of it that the "
        "re-simulated physics alone gives (the critic's design input detached, as "
        "`--physics-gradient-only` trains), the cosine of the two, and J_vd's norm.",
        "",
        "| run | sub-mission | norm J_v | physics share | cosine | norm J_vd | J_vd episodes |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, run in grads.items():
        for sub, g in run["sub_missions"].items():
            share = "n/a" if g["physics_share"] is None else f"{g['physics_share']:.3f}"
            cos = "n/a" if g["cosine"] is None else f"{g['cosine']:.2f}"
            lines.append(
                f"| {key} | {sub} | {np.linalg.norm(g['j_v']):.3g} | {share} | {cos} | "
                f"{np.linalg.norm(g['j_vd']):.3g} | {g['episodes']} |"
            )
    return [*lines, ""]


def plot_space(report: Mapping[str, Any], out_root: str) -> list[str]:
    """One figure per mission, ``design_<mission>.png``: every design entry's mean against the
    iteration, one line per ORCHID seed, with the Ta-DAH start and the thesis's value; returns
    the file names (relative to ``out_root``)."""
    files = []
    for m, r in report["missions"].items():
        if not r["trajectories"]:
            continue
        d = r["designs"]
        fig, axes = _panels(len(d["names"]), 4, 3.2, 2.4)
        for i, (ax, n) in enumerate(zip(axes, d["names"])):
            for t in r["trajectories"]:
                ys = [row[i] for row in t["means"]]
                ax.plot(np.arange(1, len(ys) + 1), ys, label=f"seed {t['seed']}")
            ax.axhline(d["initial"][n], color="k", ls=":", lw=1, label="Ta-DAH")
            if n in d["thesis"]:
                ax.axhline(d["thesis"][n], color="r", ls="--", lw=1, label="thesis ORCHID")
            ax.set_title(n)
            ax.set_xlabel("iteration")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"Hard-gated ORCHID design, {m} mission")
        name = f"design_{m}.png"
        _save(fig, os.path.join(out_root, name))
        files.append(name)
    return files


def write_design_stages(report: Mapping[str, Any], out_root: str) -> dict[str, Any]:
    """The final ORCHID design of every run as a USD robot, ``designs/<mission>_s<seed>.usda``,
    and the best ORCHID inner-BP whole-mission flight (the learned policies' where any
    completed a mission, else the oracle's on the ORCHID robot; the run with the highest
    mission success rate, then the shortest mean mission time; its fastest robot) copied
    next to the report as ``inner-bp_orchid_mission.usda`` (still referencing the telescope)
    and its picture strip ``inner-bp_orchid_mission.png``.

    Returns:
        ``{"designs": [paths relative to out_root], "best_rollout": {"seed", "controller",
        "robot", "stage", "strip"} or None}``.
    """
    from warp_spacebot.training.orchid.mission import mission_robot
    from warp_spacebot.usd import copy_stage, write_robot_stage

    paths = []
    for m, r in report["missions"].items():
        for entry in r["orchid_designs"]:
            rel = f"designs/{m}_s{entry['seed']}.usda"
            robot = mission_robot(m, entry["design"], r["nm"])
            write_robot_stage(os.path.join(out_root, rel), robot, name="OrchidRobot")
            paths.append(rel)
    best = None
    flights = [
        f for f in report["missions"].get("inner-bp", {}).get("orchid_flights", []) if f["rollout"]
    ]
    if any(f["controller"] == "ppo" for f in flights):  # the learned policies' where they flew
        flights = [f for f in flights if f["controller"] == "ppo"]
    if flights:
        f = min(flights, key=lambda f: (-f["mission_success_rate"], f["mean_mission_time"]))
        roll = f["rollout"]
        stage = os.path.join(out_root, "inner-bp_orchid_mission.usda")
        copy_stage(os.path.join(out_root, roll["stage"]), stage)
        strip = os.path.join(out_root, "inner-bp_orchid_mission.png")
        shutil.copyfile(os.path.join(out_root, roll["strip"]), strip)
        best = {
            "seed": f["seed"],
            "controller": f["controller"],
            "robot": roll["robot"],
            "stage": os.path.basename(stage),
            "strip": os.path.basename(strip),
        }
    return {"designs": paths, "best_rollout": best}


def parse_markdown_tables(text: str) -> list[list[dict[str, str]]]:
    """The pipe tables of a Markdown text, each as a list of ``{header: cell}`` rows.

    Raises:
        ValueError: A table row whose cell count differs from its header's.
    """
    tables: list[list[dict[str, str]]] = []
    header: list[str] | None = None
    rows: list[dict[str, str]] = []
    for n, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not (s.startswith("|") and s.endswith("|")):
            if header is not None:
                tables.append(rows)
            header, rows = None, []
            continue
        cells = [c.strip() for c in s[1:-1].split("|")]
        if header is None:
            header = cells
        elif all(set(c) <= set("-: ") and c for c in cells):
            continue  # the separator row
        elif len(cells) != len(header):
            raise ValueError(
                f"line {n}: a table row of {len(cells)} cells under a header of {len(header)}"
            )
        else:
            rows.append(dict(zip(header, cells)))
    if header is not None:
        tables.append(rows)
    return tables
