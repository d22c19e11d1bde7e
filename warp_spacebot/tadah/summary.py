"""All three missions in one folder: ours beside tables 4.7 / 4.8 and fig. 4.8 (issue 29).

``spacebot tadah --mission all --out DIR`` runs every mission into ``DIR/<mission>/`` (the
run folders of :mod:`~warp_spacebot.tadah.report`) and writes ``DIR/README.md`` and
``DIR/summary.json`` with :func:`write_summary`; ``--compare-objectives`` adds
:func:`compare_objectives`: the arm stage under every reading of
:data:`~warp_spacebot.tadah.objectives.OBJECTIVES`, with and without table 4.7's refinement
box, against table 4.7.
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np

__all__ = ["THESIS_FIG_4_8", "compare_objectives", "summary_data", "write_summary"]

#: Fig. 4.8 and sec. 4.4.3: the thesis's base per mission and joint count, and its components.
THESIS_FIG_4_8 = {
    "inner_bp": {5: "24U", 6: "27U"},
    "outer_bp": {5: "24U", 6: "27U"},
    "pm": {5: "27U", 6: "27U"},
}
THESIS_WHEEL = "HoneyBee Robotics"
THESIS_THRUSTER = "AFRL Propulsion Unit"


def _steps(links, thesis, step: float) -> float:
    """Largest |ours - thesis| over the free links, in grid steps."""
    a, b = np.asarray(links, dtype=float), np.asarray(thesis, dtype=float)
    return float(np.max(np.abs(a - b)) / step) if len(a) == len(b) else math.nan


def compare_objectives(cfg, radii=(0.0, 0.3)) -> list[dict]:
    """The arm stage (grid, then Nelder-Mead) of ``cfg``'s mission and joint counts under every
    objective reading and refinement box; one row per (reading, box, joint count).

    Rows: ``objective``, ``nm_radius``, ``nm``, ``pre`` / ``final`` free links [m],
    ``reach_m``, ``common_cost`` (normalisers common to the joint counts), ``on_bound``,
    ``message``, ``evaluations``, ``pre_steps`` / ``final_steps`` (largest |ours - table 4.7|
    in grid steps), ``cheapest`` (this joint count is the cheapest of the reading and box).
    """
    from warp_spacebot.tadah import analysis
    from warp_spacebot.tadah.arm import grid_search, mission_cases, refine_arm
    from warp_spacebot.tadah.components import THESIS_TABLE_4_7
    from warp_spacebot.tadah.objectives import OBJECTIVES

    thesis = THESIS_TABLE_4_7.get(cfg.mission, {})
    cases = {nm: mission_cases(cfg.mission, nm) for nm in cfg.joints}
    rows = []
    for name in OBJECTIVES:
        c0 = cfg.replace(objective=name, out=None)
        grids = {nm: grid_search(nm, cases[nm], c0) for nm in cfg.joints}
        pooled = analysis.pooled_f_max(grids.values(), name)
        for radius in radii:
            c = c0.replace(nm_radius=radius)
            block = []
            for nm in cfg.joints:
                a = refine_arm(grids[nm], cases[nm], c)
                t = thesis.get(nm)
                block.append(
                    {
                        "objective": name,
                        "nm_radius": radius,
                        "nm": nm,
                        "pre": a.pre_links[1:-1].tolist(),
                        "final": a.final_links[1:-1].tolist(),
                        "reach_m": float(a.final_links.sum()),
                        "common_cost": float(analysis.pooled_cost(a.final_F, pooled, c.weights)[0]),
                        "on_bound": a.on_refinement_bound(),
                        "message": a.nm_message,
                        "evaluations": len(a.nm_history),
                        "pre_steps": _steps(a.pre_links[1:-1], t["pre"], c.grid_step)
                        if t
                        else None,
                        "final_steps": _steps(a.final_links[1:-1], t["final"], c.grid_step)
                        if t
                        else None,
                    }
                )
            best = min(block, key=lambda r: r["common_cost"])["nm"]
            for r in block:
                r["cheapest"] = r["nm"] == best
            rows += block
    return rows


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain"], capture_output=True, text=True)
        return out + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def summary_data(results: dict, command: str, comparison: dict | None = None) -> dict:
    """JSON of the summary: per mission and joint count ours beside the thesis."""
    from warp_spacebot.tadah.components import THESIS_TABLE_4_7, THESIS_TABLE_4_8
    from warp_spacebot.tadah.report import _sweep_summary, select_design

    out = {"command": command, "commit": _commit(), "missions": {}}
    for m, r in results.items():
        cfg = r.config
        block = {"wall_time_s": r.wall_time_s, "selected_nm": select_design(r)[0], "arms": {}}
        for nm, oc in r.outcomes.items():
            t = THESIS_TABLE_4_7.get(cfg.mission, {}).get(nm)
            ch = oc.base.chosen
            c = ch or (oc.base.checks[-1] if oc.base.checks else None)
            block["arms"][str(nm)] = {
                "pre": oc.arm.pre_links[1:-1].tolist(),
                "final": oc.arm.final_links[1:-1].tolist(),
                "reach_m": float(oc.arm.final_links.sum()),
                "arm_cost": oc.arm.final_cost,
                "common_cost": oc.comparison["ours_final"]["pooled_cost"],
                "on_bound": oc.arm.on_refinement_bound(),
                "thesis": t,
                "final_steps": _steps(oc.arm.final_links[1:-1], t["final"], cfg.grid_step)
                if t
                else None,
                "base": ch.form_factor if ch else None,
                "base_message": oc.base.message,
                "wheel": ch.wheel if ch else None,
                "thruster": ch.thruster if ch else None,
                "duration_s": oc.base.duration,
                "thesis_base": THESIS_FIG_4_8.get(cfg.mission, {}).get(nm),
                "checked_at": c.form_factor if c else None,
                "power_mean_mechanical_W": c.power_required if c else [],
                "power_electrical_W": c.power_electrical if c else None,
                "fuel_kg": c.fuel_per_subtask if c else [],
                "thesis_table_4_8": THESIS_TABLE_4_8.get(cfg.mission, {}).get(nm),
                "unstable_grid_designs": oc.arm.grid_unstable,
            }
        for mount, sw in r.sweeps.items():
            block.setdefault("sweeps", {})[mount] = {
                key: _sweep_summary(sw, key)[2]
                for key in (
                    "max_attitude_deviation_deg",
                    "max_translation_deviation_m",
                    "max_control_torque_Nm",
                    "max_control_force_N",
                )
                if key in sw
            }
        out["missions"][m] = block
    from warp_spacebot.tadah.reasons import reasons

    out["reasons"] = reasons(results, THESIS_FIG_4_8)
    out["thesis_table_4_8"] = {
        m: {str(nm): v for nm, v in THESIS_TABLE_4_8.get(r.config.mission, {}).items()}
        for m, r in results.items()
    }
    if comparison:
        out["objective_comparison"] = comparison
    return out


def _f(x, nd=3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{nd}f}"


def _links(x) -> str:
    return ", ".join(f"{v:.3f}" for v in x) if x is not None else "-"


def write_summary(results: dict, out, command: str, comparison: dict | None = None) -> dict:
    """Write ``out/summary.json`` and ``out/README.md``; returns the summary data."""
    from warp_spacebot.io import write_json, write_text

    out = Path(out)
    data = summary_data(results, command, comparison)
    write_json(out / "summary.json", data)
    write_text(out / "README.md", _markdown(data))
    return data


def _findings(d: dict) -> list:
    """What reproduces and what does not, computed from the data above (module docstring)."""
    from warp_spacebot.tadah.components import THRUSTERS

    L = ["", "## What reproduces, measured", ""]
    arms = [(m, int(nm), a) for m, b in d["missions"].items() for nm, a in b["arms"].items()]
    near = [
        f"{m} {nm}" for m, nm, a in arms if a["final_steps"] is not None and a["final_steps"] <= 1
    ]
    L.append(
        f"- Links within one grid step of table 4.7's Final: {', '.join(near) or 'none'} of "
        f"{len(arms)} arms. Largest differences: "
        + ", ".join(f"{m} {nm}: {_f(a['final_steps'], 1)}" for m, nm, a in arms)
        + " steps."
    )
    at_pr03 = [f"{m} {nm}" for m, nm, a in arms if a["reach_m"] > 0.99]
    if at_pr03:
        L.append(
            f"- Nelder-Mead's minimum lies on the PR_03 reach bound (reach > 0.99 m) for "
            f"{', '.join(at_pr03)}: the cost keeps falling with reach, so no interior minimum "
            "exists for it to find (table 4.7's arms, 0.60-0.77 m, are not minima of it)."
        )
    five = [m for m, b in d["missions"].items() if b["selected_nm"] == 5]
    L.append(f"- 5 joints cheaper than 6 (the thesis's ranking): {', '.join(five) or 'none'}.")
    bases = [(m, nm, a) for m, nm, a in arms if a["thesis_base"]]
    ok = [f"{m} {nm}" for m, nm, a in bases if a["base"] == a["thesis_base"]]
    L.append(
        f"- Base as fig. 4.8: {len(ok)} of {len(bases)} ({', '.join(ok) or 'none'}); wheel "
        f"HoneyBee: {sum(a['wheel'] == THESIS_WHEEL for _, _, a in arms)} of {len(arms)}."
    )
    by = {t.name: t for t in THRUSTERS}
    afrl, cusp = by.get(THESIS_THRUSTER), by.get("CuSP")
    if afrl and cusp and cusp.isp >= afrl.isp and cusp.wet_mass <= afrl.wet_mass:
        L.append(
            f"- Thruster: the thesis picks {THESIS_THRUSTER}, but table 4.6's CuSP has the same "
            f"or better Isp ({cusp.isp:g} vs {afrl.isp:g} N s/kg), less wet mass "
            f"({cusp.wet_mass * 1e3:.0f} vs {afrl.wet_mass * 1e3:.0f} g) and less power "
            f"({cusp.max_power:g} vs {afrl.max_power:g} W): no rule on fuel, mass or power "
            "selects AFRL, so ours is CuSP wherever CuSP suffices."
        )
    return L


def _table(title: str, columns: list[str], *intro: str) -> list[str]:
    """Markdown lines of a section ``## title``: its ``intro`` paragraphs, then the header
    of a table of ``columns``."""
    return [
        "",
        f"## {title}",
        "",
        *(line for paragraph in intro for line in (paragraph, "")),
        _row(*columns),
        "|" + "---|" * len(columns),
    ]


def _row(*cells) -> str:
    """A markdown table row."""
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _per_arm(d: dict, rows) -> list[str]:
    """``rows(mission, d.o.f., arm)``'s table rows for every mission and joint count."""
    return [
        line
        for m, b in d["missions"].items()
        for nm, a in b["arms"].items()
        for line in rows(m, nm, a)
    ]


def _arm_row(m, nm, a: dict) -> list[str]:
    """Table 4.7's row of an arm: links, reach and costs, ours beside the thesis's."""
    t = a["thesis"]
    return [
        _row(
            m,
            nm,
            _links(a["final"]),
            _links(t["final"]) if t else "-",
            _f(a["final_steps"], 1),
            f"{a['reach_m']:.3f} / {t['reach'] if t else '-'}",
            ", ".join(a["on_bound"]) or "-",
            _f(a["arm_cost"]),
            _f(a["common_cost"]),
            t["final_cost"] if t else "-",
        )
    ]


def _base_row(m, nm, a: dict) -> list[str]:
    """Fig. 4.8's row of an arm: its base and components, ours beside the thesis's."""
    why = (a["base_message"] or "-").replace("|", "/")
    return [
        _row(
            m,
            nm,
            a["base"] or "none",
            a["thesis_base"] or "-",
            a["wheel"] or "-",
            a["thruster"] or "-",
            _f(a["duration_s"], 1),
            why if not a["base"] else "-",
        )
    ]


def _power_rows(m, nm, a: dict) -> list[str]:
    """Table 4.8's rows of an arm: power and fuel per sub-task, ours beside the thesis's."""
    pe = a["power_electrical_W"] or [None] * len(a["power_mean_mechanical_W"])
    th = a["thesis_table_4_8"] or [("-", "-")] * len(pe)
    return [
        _row(m, nm, i + 1, _f(p, 1), _f(e, 1), _f(f, 3), th[i][0], th[i][1])
        for i, (p, e, f) in enumerate(zip(a["power_mean_mechanical_W"], pe, a["fuel_kg"]))
    ]


def _markdown(d: dict) -> str:
    L = [
        "# Ta-DAH Design: all three missions against thesis tables 4.7 / 4.8 and fig. 4.8",
        "",
        f"Command (from the repository root): `{d['command']}`; commit `{d['commit']}`.",
        "Each mission's run folder (`<mission>/report.md`, figures, `design.json`) is beside; "
        "their runs took "
        + ", ".join(f"{m} {b['wall_time_s']:.0f} s" for m, b in d["missions"].items())
        + " (the objective comparison, if any, runs after them).",
    ]
    L += _table(
        "Table 4.7: arm links (m), ours (Final) beside the thesis's",
        ["mission", "d.o.f.", "ours l2..", "thesis Final l2..", "max diff (grid steps)",
         "reach ours / thesis (m)", "on a bound", "arm cost", "common cost", "thesis cost"],
    )  # fmt: skip
    L += _per_arm(d, _arm_row)
    L += ["", "Cheapest joint count under common normalisers (thesis: 5 on every mission): "]
    L[-1] += "; ".join(f"{m}: {b['selected_nm']}" for m, b in d["missions"].items()) + "."
    L += _table(
        "Fig. 4.8 / sec. 4.4.3: base, wheel, thruster",
        ["mission", "d.o.f.", "ours base", "thesis base", "wheel (thesis HoneyBee)",
         "thruster (thesis AFRL)", "duration (s)", "why no base"],
    )  # fmt: skip
    L += _per_arm(d, _base_row)
    L += _table(
        "Table 4.8: power (W) and fuel (kg) per sub-task",
        ["mission", "d.o.f.", "sub-task", "ours mean (W)", "ours electrical (W)",
         "ours fuel (kg)", "thesis power (W)", "thesis fuel (kg)"],
        "Ours on the chosen base (else the largest tried) at its duration: mean mechanical "
        "power + thruster (what condition 2 checks) / electrical peak (joint motors' peak "
        "mechanical power + each wheel's torque at its table 4.4 max speed + thruster, "
        "efficiencies 1) / fuel; thesis: power / fuel as printed.",
    )  # fmt: skip
    L += _per_arm(d, _power_rows)
    L += [
        "",
        "## Figs. 4.6 / 4.7: trends against form factor (thesis: deviation falls, "
        "control force rises, control torque rises slightly)",
        "",
    ]
    for m, b in d["missions"].items():
        for mount, tr in b.get("sweeps", {}).items():
            L.append(f"- {m}, mount {mount}: " + "; ".join(f"{k} {v}" for k, v in tr.items()))
        break  # the sweep's arm and trajectories do not depend on the mission
    L += _findings(d)
    if d.get("reasons"):
        from warp_spacebot.tadah.reasons import reasons_markdown

        tp = {m: {int(k): v for k, v in t.items()} for m, t in d["thesis_table_4_8"].items()}
        L += reasons_markdown(d["reasons"], tp)
    comp = d.get("objective_comparison")
    if comp:
        L += _table(
            "Objective readings (eqs. 4.5 / 4.12) and the refinement box, against table 4.7",
            ["mission", "reading", "box", "d.o.f.", "Pre", "Final", "reach", "Pre steps",
             "Final steps", "on a bound", "common cost", "cheapest"],
            "nm_radius 0: Nelder-Mead unboxed (l >= 0, PR_03, DR_02); 0.3: table 4.7's "
            "+-0.3-grid-step box. Steps: largest |ours - table 4.7| over the free links.",
        )  # fmt: skip
        for m, rows in comp.items():
            for r in rows:
                L.append(
                    _row(
                        m,
                        r["objective"],
                        f"{r['nm_radius']:g}",
                        r["nm"],
                        _links(r["pre"]),
                        _links(r["final"]),
                        f"{r['reach_m']:.3f}",
                        _f(r["pre_steps"], 1),
                        _f(r["final_steps"], 1),
                        ", ".join(r["on_bound"]) or "-",
                        f"{r['common_cost']:.4g}",
                        "yes" if r["cheapest"] else "",
                    )
                )
    return "\n".join(L) + "\n"
