"""Ta-DAH run folder: resolved config, JSON result, Markdown report, figures, USD.

Files (``N`` = joint count):

* ``config.json``: the resolved :class:`~warp_spacebot.tadah.config.TadahConfig`;
* ``result.json``: :meth:`TadahResult.to_dict`;
* ``report.md``: the arm in table 4.7 form and against table 4.7's arms (F1-F5, costs, why
  the optimum lies where it does), the minimum durations per form factor and condition, the
  chosen base, duration and margins, the base checks at the chosen duration, table 4.8 at the
  chosen duration next to the thesis's, and the figs. 4.6 / 4.7 sweep per mount;
* ``cost_landscape_nmN.png`` (fig. 4.3): grid cost over the first two grid links (the others
  at their best grid values);
* ``duration_torque_nmN.png``: required wheel torque against trajectory duration per form
  factor (every simulated duration), table 4.4's wheels as horizontal lines, the budget;
* ``base_deviation.png`` (fig. 4.6): free-floating max base attitude / translation deviation
  against form factor, median and range over the random trajectories, one line per mount;
* ``control_forces.png`` (fig. 4.7): free-flying max control torque / force, the same way;
* ``robot_nmN.usda``: the optimal robot (:func:`warp_spacebot.usd.write_robot_stage`);
* ``design_nmN.json``: the optimal robot of N joints as a design file
  (:mod:`~warp_spacebot.tadah.design_file`), and ``design.json``: the selected joint count's
  (:func:`select_design`), what ``spacebot train / orchid / mission --design`` take.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from warp_spacebot.io import atomic_path, write_json, write_text

__all__ = [
    "write_run_folder",
    "markdown_report",
    "print_summary",
    "expected_files",
    "command_line",
    "select_design",
]

_COND = {"1_torque": "1 torque", "2_power": "2 power", "3_fuel": "3 fuel", "all": "all enabled"}


def expected_files(joints, mounts=True) -> list[str]:
    """Names of the files a run with these joint counts writes (plots and USD on)."""
    names = ["config.json", "result.json", "report.md", "design.json"]
    names += [f"design_nm{nm}.json" for nm in joints]
    if mounts:
        names += ["base_deviation.png", "control_forces.png"]
    for nm in joints:
        names += [f"cost_landscape_nm{nm}.png", f"duration_torque_nm{nm}.png", f"robot_nm{nm}.usda"]
    return names


def write_run_folder(result, out) -> dict:
    """Write every file of the run folder; returns ``{name: path}``."""
    out = Path(out)
    cfg = result.config
    files = {}
    for nm, oc in result.outcomes.items():
        if cfg.plots:
            files[f"cost_landscape_nm{nm}"] = str(
                _plot_landscape(out / f"cost_landscape_nm{nm}.png", oc)
            )
            files[f"duration_torque_nm{nm}"] = str(
                _plot_duration(out / f"duration_torque_nm{nm}.png", oc, cfg)
            )
        if cfg.usd:
            from warp_spacebot.usd import write_robot_stage

            files[f"robot_nm{nm}"] = str(
                write_robot_stage(out / f"robot_nm{nm}.usda", oc.design(), name=f"TadahRobot{nm}")
            )
    if cfg.plots and result.sweeps:
        files["base_deviation"] = str(
            _plot_sweep(out / "base_deviation.png", result.sweeps, "free_floating")
        )
        files["control_forces"] = str(
            _plot_sweep(out / "control_forces.png", result.sweeps, "free_flying")
        )
    files.update(_write_designs(result, out))
    files["config"] = str(write_json(out / "config.json", cfg.to_dict()))
    files["report"] = str(write_text(out / "report.md", markdown_report(result)))
    result.files = files
    files["result"] = str(out / "result.json")
    write_json(out / "result.json", result.to_dict())
    return files


#: ``spacebot tadah`` options of TadahConfig fields: (flag, kind); kind "list", "value",
#: "flag" (store_true: the field is True) or "noflag" (the field is False).
_CLI = {
    "mission": ("--mission", "value"),
    "joints": ("--joints", "list"),
    "weights": ("--weights", "list"),
    "objective": ("--objective", "value"),
    "duration": ("--duration", "value"),
    "max_duration": ("--max-duration", "value"),
    "duration_search_max": ("--duration-search-max", "value"),
    "nm_radius": ("--nm-radius", "value"),
    "dt": ("--dt", "value"),
    "grid_step": ("--grid-step", "value"),
    "nm_maxfev": ("--maxfev", "value"),
    "form_factors": ("--form-factors", "list"),
    "arm_form_factor": ("--arm-form-factor", "value"),
    "random_trajectories": ("--random-trajectories", "value"),
    "seed": ("--seed", "value"),
    "check_power": ("--check-power", "flag"),
    "check_torque": ("--no-torque-check", "noflag"),
    "check_fuel": ("--no-fuel-check", "noflag"),
    "out": ("--out", "value"),
    "usd": ("--no-usd", "noflag"),
    "plots": ("--no-plots", "noflag"),
}


def command_line(cfg) -> str:
    """The ``spacebot tadah`` command that reproduces ``cfg`` (options differing from the
    defaults; fields without an option are appended as ``[API: name=value]``)."""
    from warp_spacebot.tadah.config import TadahConfig

    d = TadahConfig()
    parts = ["spacebot tadah"]
    api = []
    for f in dataclasses.fields(cfg):
        v, dv = getattr(cfg, f.name), getattr(d, f.name)
        if f.name == "mission":
            parts += ["--mission", str(v).replace("_", "-")]
            continue
        if v == dv:
            continue
        flag, kind = _CLI.get(f.name, (None, None))
        if flag is None:
            api.append(f"{f.name}={v!r}")
        elif kind == "list":
            parts += [flag, *(f"{x:g}" if isinstance(x, float) else str(x) for x in v)]
        elif kind == "value":
            parts += [flag, f"{v:g}" if isinstance(v, float) else str(v)]
        elif (kind == "flag") == bool(v):
            parts.append(flag)
    return " ".join(parts) + (f" [API: {', '.join(api)}]" if api else "")


def select_design(result):
    """``(joint count, reason)`` of the robot ``design.json`` holds.

    The cheapest joint count under the normalisers common to the joint counts among those
    whose base stage chose a form factor; when no base passed, the cheapest of all.
    """
    oc = result.outcomes
    costs = {nm: o.comparison["ours_final"]["pooled_cost"] for nm, o in oc.items()}
    based = [nm for nm in oc if oc[nm].base.chosen is not None]
    pool = based or [nm for nm in oc if oc[nm].arm.feasible] or list(oc)
    nm = min(pool, key=lambda k: costs[k])
    if len(oc) == 1:
        why = "the only joint count of the run"
    else:
        why = "cheapest joint count under common normalisers (" + ", ".join(
            f"{k}: {c:.4g}" for k, c in costs.items()
        )
        why += ")" + ("" if based else "; no joint count has a feasible base")
    if oc[nm].base.chosen is None:
        why += f"; no form factor passed ({oc[nm].base.message}), the largest tried is used"
    return nm, why


def _finite(x):
    """x, or None where it is not finite (a design file is strict JSON)."""
    return float(x) if x is not None and math.isfinite(x) else None


def _write_designs(result, out: Path) -> dict:
    from warp_spacebot.tadah.design_file import write_design_file

    cfg = result.config
    files = {}
    sel, why = select_design(result)
    for nm, oc in result.outcomes.items():
        ch = oc.base.chosen
        prov = {
            "tool": "spacebot tadah",
            "command": command_line(cfg),
            "mission": cfg.mission,
            "nm": nm,
            "objective": getattr(cfg, "objective", None),
            "weights": list(cfg.weights),
            "arm_feasible": oc.arm.feasible,
            "arm_cost": _finite(oc.arm.final_cost),
            "common_cost": _finite(oc.comparison["ours_final"]["pooled_cost"]),
            "form_factor": oc.design().form_factor,
            "base_chosen": ch is not None,
            "base_message": oc.base.message,
            "wheel": ch.wheel if ch else None,
            "thruster": ch.thruster if ch else None,
            "duration_s": oc.base.duration,
            "selected": nm == sel,
            "selected_because": why if nm == sel else None,
        }
        p = write_design_file(out / f"design_nm{nm}.json", oc.design(), prov)
        files[f"design_nm{nm}"] = str(p)
        if nm == sel:
            files["design"] = str(write_design_file(out / "design.json", oc.design(), prov))
    return files


def _fmt(x, nd=3) -> str:
    if x is None or x != x:  # None or NaN
        return "-"
    return "inf" if not math.isfinite(x) else f"{x:.{nd}f}"


def _g(x, nd=3) -> str:
    if x is None:
        return "-"
    return "inf" if not math.isfinite(x) else f"{x:.{nd}g}"


def _pct(x) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:+.2f} %"


def _minimum(m) -> str:
    if m.status == "found":
        return f"{m.duration:.2f}"
    if m.status == "holds_at_min":
        return f"<= {m.duration:.2f}"
    if m.status == "beyond_search":
        return f"> {m.bracket[0]:.0f}"
    return "never"


def markdown_report(result) -> str:
    """Return the Markdown report (module docstring)."""
    from warp_spacebot.tadah.objectives import OBJECTIVES

    cfg = result.config
    L = [
        f"# Ta-DAH Design: mission `{cfg.mission}`",
        "",
        f"Joint counts: {', '.join(map(str, cfg.joints))}; weights w1..w5 = "
        f"{list(cfg.weights)}; objective reading `{cfg.objective}` "
        f"({OBJECTIVES[cfg.objective][2]}); arm stage: {round(cfg.duration / cfg.dt)} "
        f"steps of {cfg.dt} s "
        f"per sub-mission on a {cfg.arm_form_factor} base, {cfg.arm_mode}; base stage: "
        f"mission time budget `max_duration` = {cfg.max_duration:g} s per sub-mission "
        f"trajectory; wall time {result.wall_time_s:.1f} s.",
        "",
        f"Command: `{command_line(cfg)}`",
        "",
    ]
    L += _arm_section(result)
    L += _objective_section(result)
    L += _duration_section(result)
    L += _checks_section(result)
    L += _table_4_8_section(result)
    L += _sweep_section(result)
    L += ["## Figures", ""]
    for nm in result.outcomes:
        L.append(
            f"- {nm} joints: fig. 4.3 form `cost_landscape_nm{nm}.png`; torque against "
            f"duration `duration_torque_nm{nm}.png`; robot `robot_nm{nm}.usda`"
        )
    if result.sweeps:
        L.append(
            f"- fig. 4.6 form `base_deviation.png`, fig. 4.7 form `control_forces.png` "
            f"({cfg.random_trajectories} random trajectories, mounts "
            f"{', '.join(result.sweeps)})"
        )
    return "\n".join(L) + "\n"


def _arm_section(result) -> list:
    cfg = result.config
    L = ["## Arm (table 4.7 form)", ""]
    nmax = max(cfg.joints)
    link_cols = [f"l{i}" for i in range(2, nmax)]
    L.append(
        "| d.o.f. | stage | "
        + " | ".join(link_cols)
        + " | reach (m) | cost | cost, common normalisers |"
    )
    L.append("|---|---|" + "---|" * len(link_cols) + "---|---|---|")
    for nm, oc in result.outcomes.items():
        a, cmp_ = oc.arm, oc.comparison
        for stage, links, c, key in (
            ("Pre", a.pre_links, a.pre_cost, "ours_pre"),
            ("Final", a.final_links, a.final_cost, "ours_final"),
        ):
            free = [f"{x:.3f}" for x in links[1:-1]] + ["-"] * (len(link_cols) - (nm - 2))
            L.append(
                f"| {nm} | {stage} | "
                + " | ".join(free)
                + f" | {links.sum():.3f} | {_fmt(c)} | {_fmt(cmp_[key]['pooled_cost'])} |"
            )
    L += [
        "",
        "Cost: eq. 4.13 of the objectives normalised by the joint count's grid maxima "
        "(eq. 4.12), what the optimiser minimises; comparable within one joint count. "
        "Common normalisers: the maxima over every joint count's grid of this run, so 5 and "
        "6 d.o.f. compare (sec. 4.4.3 compares them).",
        "",
    ]
    for nm, oc in result.outcomes.items():
        a = oc.arm
        bound = a.on_refinement_bound()
        L.append(
            f"- {nm} joints: grid of {len(a.grid_links)} designs in one batched run "
            f"({a.grid_batch_size} envs, {a.grid_launches} launch); Nelder-Mead "
            f"{len(a.nm_history)} evaluations ({a.nm_message}) in the box "
            f"{_box(a.nm_bounds)} around the grid optimum"
            + (f", ending on its bound in {', '.join(bound)}" if bound else "")
            + (
                f"; unstable (non-finite) runs scored infeasible: {a.grid_unstable} grid "
                f"designs, {a.nm_unstable} Nelder-Mead evaluations"
                if a.grid_unstable or a.nm_unstable
                else ""
            )
            + f"; arm mass {a.constraints['arm_mass_kg']:.2f} kg (DR_02 < "
            f"{cfg.max_arm_mass}), reach {a.constraints['reach_m']:.3f} m (PR_03 < "
            f"{cfg.max_reach})."
        )
    if len(result.outcomes) > 1:
        costs = {
            nm: oc.comparison["ours_final"]["pooled_cost"] for nm, oc in result.outcomes.items()
        }
        best = min(costs, key=costs.get)
        L.append(
            f"- Cheapest joint count under common normalisers: **{best}** ("
            + ", ".join(f"{nm}: {c:.3f}" for nm, c in costs.items())
            + ")."
        )
    L.append("")
    return L


def _box(bounds) -> str:
    if bounds is None:
        return "-"
    return "[" + ", ".join(f"{lo:.3f}..{hi:.3f}" for lo, hi in bounds) + "] m"


def _objective_section(result) -> list:
    from warp_spacebot.tadah.objectives import OBJECTIVE_NAMES

    cfg = result.config
    L = [
        "## Arm objective: our arms against table 4.7's",
        "",
        "F1 reach [m], F2 manipulability (product of the 5 nonzero singular values of J), "
        "F3 worst end-effector error with the base at its reference [m], F4 / F5 sums of the "
        "base wrench / joint torque norms over the samples; each summed over the "
        "sub-missions and simulated the same way (arm-stage duration, "
        f"{cfg.arm_form_factor} base). F-bar: normalised by the joint count's grid maxima.",
        "",
    ]
    head = (
        "| d.o.f. | arm | links (m) | reach | "
        + " | ".join(n.split("_")[0] for n in OBJECTIVE_NAMES)
        + " | "
        + " | ".join(n.split("_")[0] + "-bar" for n in OBJECTIVE_NAMES)
        + " | cost | common cost |"
    )
    L += [head, "|" + "---|" * (4 + 2 * len(OBJECTIVE_NAMES) + 2)]
    labels = {
        "ours_pre": "ours, Pre",
        "ours_final": "ours, Final",
        "thesis_pre": "table 4.7, Pre",
        "thesis_final": "table 4.7, Final",
    }
    for nm, oc in result.outcomes.items():
        for key, label in labels.items():
            r = oc.comparison.get(key)
            if r is None:
                continue
            L.append(
                f"| {nm} | {label} | "
                + ", ".join(f"{x:.3f}" for x in r["links_m"][1:-1])
                + f" | {r['reach_m']:.3f} | "
                + " | ".join(_g(x) for x in r["F"])
                + " | "
                + " | ".join(_fmt(x) for x in r["F_normalised"])
                + f" | {_fmt(r['cost'])} | {_fmt(r['pooled_cost'])} |"
            )
    L.append("")
    for nm, oc in result.outcomes.items():
        info, cmp_ = oc.analysis, oc.comparison
        sl = info["reach_slopes"]
        band = info["w1_interior_band"]
        lo, hi = info["eq_4_13_bound_per_design"]
        L.append(
            f"**{nm} joints.** Over the grid, d F-bar / d reach = "
            + ", ".join(
                f"{n.split('_')[0]} {s:+.2f}"
                for n, s in zip(OBJECTIVE_NAMES, sl["slopes"], strict=True)
            )
            + f" per m; signed and weighted the cost changes by {sl['cost_slope']:+.2f} "
            f"per m of reach (ranges of F-bar over the grid: "
            + ", ".join(f"{r:.2f}" for r in sl["ranges"])
            + ")."
        )
        if sl["cost_slope"] < 0:
            L.append(
                "The cost falls with reach at these weights: without the refinement box "
                "Nelder-Mead walks to the PR_03 bound."
            )
        b = band["band"]
        L.append(
            "The grid optimum has every searched link strictly inside the grid for w1 in "
            + (f"[{b[0]:.3g}, {b[1]:.3g}]" if b else "no tested value")
            + f" (others as given; w1 scanned over {band['w1'][0]:.2g}..{band['w1'][-1]:.2g})"
            f"; at the given weights its searched links are "
            + ("inside" if band["interior_at_weights"] else "on the grid's bounds")
            + ". Any eq. 4.12 normalisation by constants acts as such a reweighting."
        )
        t = cmp_.get("thesis_printed")
        if t:
            L.append(
                f"Table 4.7 prints costs {t['pre_cost']:g} (Pre) and {t['final_cost']:g} "
                f"(Final); eqs. 4.12-4.13 bound a normalised cost to [{lo:g}, {hi:g}] "
                f"({t['times_eq_4_13_bound']:.0f}x over), so the thesis did not normalise "
                "by the maxima of the designs it searched."
            )
        L.append("")
    return L


def _duration_section(result) -> list:
    cfg = result.config
    L = [
        "## Base: trajectory duration as a design output",
        "",
        "Minimum duration [s] at which each condition holds, found by simulation (sweep + "
        f"Brent bracketing to {100 * cfg.duration_rtol:g} %; 'never': impossible at any "
        f"duration; '> x': fails at the longest searched {cfg.search_max:g} s). "
        f"Enabled: torque {cfg.check_torque}, power {cfg.check_power}, fuel {cfg.check_fuel}.",
        "",
    ]
    for nm, oc in result.outcomes.items():
        b = oc.base
        L.append(f"### {nm} joints")
        L.append("")
        T0 = f"{cfg.duration:g} s"
        L += [
            "| form factor | strongest wheel (mN m) | cond. 1 torque | cond. 2 power | "
            "cond. 3 fuel | all enabled | torque within 2 % of 1/T^2 from (s) | p fitted "
            f"there | torque at {T0} vs 1/T^2 | T_min(1) by 1/T^2 from the {T0} run (error) |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for f, d in b.durations.items():
            m = d.minima
            fit = d.fit
            pred = m["1_torque"].predicted
            L.append(
                f"| {f} | {d.limits.wheel_torque * 1e3:.1f} | {_minimum(m['1_torque'])} | "
                f"{_minimum(m['2_power'])} | {_minimum(m['3_fuel'])} | "
                f"{_minimum(m['all'])} | {_fmt(fit['holds_from_s'], 2)} | "
                f"{_fmt(fit['exponent'])} | {_pct(fit.get('deviation_at_reference'))} | "
                f"{_fmt(pred, 2)}"
                + (
                    f" ({_pct(pred / m['1_torque'].duration - 1)})"
                    if pred and m["1_torque"].status == "found"
                    else ""
                )
                + " |"
            )
        L += [
            "",
            "The deviation is ``tau(T) T^2 / (tau_ref T_ref^2) - 1`` against the longest "
            "simulated duration; the PID's gains are fixed (not rescaled with T), which is "
            "what can break the law at short durations.",
            "",
        ]
        L.append("")
        if b.chosen:
            c = b.chosen
            L.append(
                f"**Chosen: {c.form_factor}** with the {c.wheel} reaction wheels and the "
                f"{c.thruster} thruster at **{b.duration:.2f} s** per sub-mission "
                f"trajectory (its minimum; budget {b.budget:g} s). Margins at that "
                "duration: "
                + ", ".join(
                    f"condition {k[0]} {_pct(v)}" + ("" if c.enabled[k] else " (off)")
                    for k, v in c.margins.items()
                )
                + "."
            )
        else:
            L.append(f"**No form factor is feasible within {b.budget:g} s.** {b.message}")
        if b.fastest:
            L.append(f"Fastest feasible base: {b.fastest[0]} at {b.fastest[1]:.2f} s.")
        L.append(f"Duration search: {b.robot_steps:,} robot-steps in {b.launches} launches.")
        L.append("")
    return L


def _checks_section(result) -> list:
    L = ["## Base checks at the chosen duration", ""]
    for nm, oc in result.outcomes.items():
        b = oc.base
        L.append(
            f"{nm} joints, every form factor at {_fmt(b.check_duration, 2)} s"
            + ("" if b.chosen else " (the budget; none passed)")
            + ":"
        )
        L += [
            "",
            "| form factor | stable | torque needed (mN m) | wheel | cond. 1 | "
            "max power (W) / available | cond. 2 | fuel (kg) | cond. 3 | passed | why not |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for c in b.checks:

            def flag(k, c=c):
                s = "yes" if c.conditions[k] else "no"
                return s if c.enabled[k] else f"({s}, off)"

            L.append(
                f"| {c.form_factor} | {'yes' if c.stable else 'no'} | "
                f"{_fmt(c.torque_required * 1e3, 2)} | {c.wheel or '-'} | "
                f"{flag('1_torque')} | {_fmt(max(c.power_required), 2)} / "
                f"{c.power_available} | {flag('2_power')} | {_fmt(c.fuel_total, 3)} | "
                f"{flag('3_fuel')} | {'yes' if c.passed else 'no'} | "
                f"{'; '.join(c.failed) or '-'} |"
            )
        L.append("")
    return L


def _table_4_8_section(result) -> list:
    from warp_spacebot.tadah.components import THESIS_TABLE_4_8

    cfg = result.config
    L = ["## Power and fuel per sub-task at the chosen duration (table 4.8 form)", ""]
    for nm, oc in result.outcomes.items():
        b = oc.base
        if not b.checks:
            L += [f"{nm} joints: no base sized ({b.message}).", ""]
            continue
        c = b.chosen or b.checks[-1]
        label = c.form_factor + ("" if b.chosen else " (largest tried; none passed)")
        L.append(
            f"{nm} joints on {label} at {_fmt(c.duration, 2)} s, thruster {c.thruster}; "
            "thesis: table 4.8 as printed (its durations are not given):"
        )
        L += [
            "",
            "| sub-task | payload | mean mechanical power (W) | electrical power, peak (W) | "
            "fuel (kg) | thesis power (W) | thesis fuel (kg) |",
            "|---|---|---|---|---|---|---|",
        ]
        pe = c.power_electrical or [math.nan] * len(c.power_required)
        thesis = THESIS_TABLE_4_8.get(cfg.mission, {}).get(nm)
        for i, (s, p, e, f) in enumerate(
            zip(oc.sub_missions, c.power_required, pe, c.fuel_per_subtask, strict=True)
        ):
            tp, tf = thesis[i] if thesis else ("-", "-")
            L.append(
                f"| {s['name']} ({s['task']}) | {s['payload']} | {_fmt(p, 2)} | {_fmt(e, 1)} | "
                f"{_fmt(f, 4)} | {tp} | {tf} |"
            )
        m = c.power_model
        if m:
            L.append(
                f"\nElectrical power: joint motors' peak mechanical power + each wheel's torque "
                f"at the {m['wheel']}'s max speed ({m['wheel_speed_rad_s']:.0f} rad/s, table "
                f"4.4) + the {m['thruster']}'s max power when it fires (table 4.6); motor "
                "efficiencies 1 (the thesis gives none), peaks of the terms added. Mean "
                "mechanical power (+ thruster) is what condition 2 checks."
            )
        L.append("")
    return L


def _sweep_summary(sweep: dict, key: str) -> tuple[list, list, str]:
    """Median over the trajectories per form factor, all values, and the trend's name."""
    Y = np.asarray(sweep[key], dtype=float)
    mode = "free_floating" if "deviation" in key else "free_flying"
    Y[~np.asarray(sweep[f"stable_{mode}"])] = np.nan
    med = np.nanmedian(Y, axis=1)
    d = np.diff(med) / np.nanmax(np.abs(med))
    if np.all(np.abs(d) < 0.01):
        trend = "flat (within 1 %)"
    elif np.all(d < 0):
        trend = "falls"
    elif np.all(d > 0):
        trend = "rises"
    else:
        lo, hi = int(np.nanargmin(med)), int(np.nanargmax(med))
        trend = f"mixed: min at {sweep['form_factors'][lo]}, max at {sweep['form_factors'][hi]}"
    return med.tolist(), Y.tolist(), trend


def _sweep_section(result) -> list:
    if not result.sweeps:
        return []
    cfg = result.config
    first = next(iter(result.sweeps.values()))
    ffs = first["form_factors"]
    L = [
        "## Figs. 4.6 / 4.7: base deviation and control effort against form factor",
        "",
        f"Sec. 4.4.2's arm (links {first['links_m']} m), {cfg.random_trajectories} random "
        f"joint trajectories (+-{cfg.random_joint_range_deg:g} deg, {cfg.duration:g} s), no "
        "payload; median over the trajectories. Mounts: `face_centre` = joint 1 at the "
        "centre of the +X face, dx / 2 from the base centre (the text's mount, sec. 4.3.2); "
        "`base_com` = joint 1 at the base centre of mass.",
        "",
        "| quantity | mount | " + " | ".join(ffs) + " | trend 3U..27U |",
        "|---|---|" + "---|" * len(ffs) + "---|",
    ]
    for key, label, scale in (
        ("max_attitude_deviation_deg", "attitude dev. (deg)", 1.0),
        ("max_translation_deviation_m", "translation dev. (mm)", 1e3),
        ("max_control_torque_Nm", "control torque (N m)", 1.0),
        ("max_control_force_N", "control force (N)", 1.0),
    ):
        for m, sw in result.sweeps.items():
            med, _, trend = _sweep_summary(sw, key)
            L.append(
                f"| {label} | {m} | " + " | ".join(_g(v * scale) for v in med) + f" | {trend} |"
            )
    L.append("")
    return L


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plot_landscape(path: Path, oc) -> Path:
    plt = _pyplot()
    a = oc.arm
    G, C = a.grid_links, a.grid_cost
    fig, ax = plt.subplots(figsize=(5.5, 4.5), constrained_layout=True)
    if G.shape[1] - 3 >= 2:
        i, j = 2, 3  # l3, l4 (link 2 is fixed on the grid)
        best = G[int(np.argmin(C))]
        others = [k for k in range(2, G.shape[1] - 1) if k not in (i, j)]
        mask = (
            np.all([np.isclose(G[:, k], best[k]) for k in others], axis=0)
            if others
            else np.ones(len(G), bool)
        )
        xs, ys = np.unique(G[mask, i]), np.unique(G[mask, j])
        Z = np.full((len(ys), len(xs)), np.nan)
        for g, c in zip(G[mask], C[mask], strict=True):
            Z[np.searchsorted(ys, g[j]), np.searchsorted(xs, g[i])] = (
                c if math.isfinite(c) else np.nan
            )
        m = ax.pcolormesh(xs, ys, Z, shading="nearest", cmap="viridis")
        if len(xs) > 1 and len(ys) > 1 and np.isfinite(Z).sum() > 3:
            ax.contour(xs, ys, Z, colors="w", linewidths=0.6)
        fig.colorbar(m, ax=ax, label="cost (eq. 4.13)")
        ax.plot(a.final_links[i], a.final_links[j], "r*", ms=12, label="Nelder-Mead final")
        ax.set(
            xlabel="l3 [m]",
            ylabel="l4 [m]",
            title=f"cost landscape, {oc.nm} joints (l2 = {G[0, 1]:.3f} m)",
        )
        ax.legend(loc="upper right", fontsize=8)
    else:
        ax.plot(G[:, 2], C, "o-")
        ax.set(xlabel="l3 [m]", ylabel="cost (eq. 4.13)", title="cost over the grid")
    return _save(fig, path)


def _plot_duration(path: Path, oc, cfg) -> Path:
    from warp_spacebot.tadah.components import REACTION_WHEELS

    plt = _pyplot()
    b = oc.base
    fig, ax = plt.subplots(figsize=(7.5, 5), constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (f, d) in enumerate(b.durations.items()):
        pts = [(e.duration, float(np.max(e.torque))) for e in d.evaluations if e.stable]
        if not pts:
            continue
        T, tau = np.asarray(pts).T
        col = colors[k % len(colors)]
        ax.plot(T, tau, "o-", ms=3, lw=1, color=col, label=f"{f}")
        m = d.minima["1_torque"]
        if m.status == "found":
            ax.plot([m.duration], [d.limits.wheel_torque], "*", ms=11, color=col)
    x_text = max(
        (e.duration for d in b.durations.values() for e in d.evaluations), default=cfg.max_duration
    )
    for w in REACTION_WHEELS:
        if w.max_torque:
            ax.axhline(w.max_torque, color="0.4", lw=0.8, ls="--")
            ax.text(
                x_text,
                w.max_torque * 1.04,
                f"{w.name} ({w.max_torque * 1e3:g} mN m, >= {w.required_u}U)",
                fontsize=6.5,
                color="0.3",
                ha="right",
                va="bottom",
            )
    ax.axvline(cfg.max_duration, color="r", lw=1, ls=":", label=f"budget {cfg.max_duration:g} s")
    if b.chosen:
        ax.plot(
            [b.duration],
            [b.chosen.torque_required],
            "kX",
            ms=9,
            label=f"chosen: {b.chosen.form_factor}, {b.duration:.1f} s",
        )
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="trajectory duration per sub-mission [s]",
        ylabel="required wheel torque, worst axis and sub-mission [N m]",
        title=f"condition 1 against duration, {oc.nm} joints (stars: minimum durations)",
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, path)


def _plot_sweep(path: Path, sweeps: dict, mode: str) -> Path:
    plt = _pyplot()
    if mode == "free_floating":
        keys = [
            ("max_attitude_deviation_deg", "max attitude deviation [deg]", "(a) attitude", 1.0),
            (
                "max_translation_deviation_m",
                "max translation deviation [mm]",
                "(b) translation",
                1e3,
            ),
        ]
        title = "free-floating base deviation (fig. 4.6)"
    else:
        keys = [
            ("max_control_torque_Nm", "max control torque [N m]", "(a) attitude", 1.0),
            ("max_control_force_N", "max control force [N]", "(b) translation", 1.0),
        ]
        title = "free-flying control effort (fig. 4.7)"
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, (k, ylabel, sub, scale) in zip(axes, keys, strict=True):
        for mount, sw in sweeps.items():
            ffs = sw["form_factors"]
            med, Y, _ = _sweep_summary(sw, k)
            Y = np.asarray(Y) * scale
            x = np.arange(len(ffs))
            (line,) = ax.plot(x, np.asarray(med) * scale, "o-", label=f"{mount} (median)")
            ax.fill_between(x, np.nanmin(Y, 1), np.nanmax(Y, 1), color=line.get_color(), alpha=0.15)
            ax.set_xticks(x, ffs)
        ax.set(xlabel="form factor", ylabel=ylabel, title=sub)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title + ": median and range over the random trajectories")
    return _save(fig, path)


def print_summary(result, console=None) -> None:
    """Print a rich table of the outcome per joint count."""
    from rich.console import Console
    from rich.table import Table

    console = console or Console()
    t = Table(title=f"Ta-DAH Design, mission {result.config.mission}")
    for c in (
        "d.o.f.",
        "final links (m)",
        "reach (m)",
        "cost",
        "common cost",
        "base",
        "duration (s)",
        "wheel",
        "thruster",
        "fastest base",
    ):
        t.add_column(c, justify="right")
    for nm, oc in result.outcomes.items():
        a, b = oc.arm, oc.base
        ch = b.chosen
        t.add_row(
            str(nm),
            " ".join(f"{x:.3f}" for x in a.final_links[1:-1]),
            f"{a.final_links.sum():.3f}",
            _fmt(a.final_cost),
            _fmt(oc.comparison["ours_final"]["pooled_cost"]),
            ch.form_factor if ch else "none feasible",
            _fmt(b.duration, 1) if ch else "-",
            ch.wheel if ch else "-",
            ch.thruster if ch else "-",
            f"{b.fastest[0]} {b.fastest[1]:.1f} s" if b.fastest else "-",
        )
    console.print(t)
    for nm, oc in result.outcomes.items():
        if oc.base.chosen is None:
            console.print(f"[yellow]{nm} joints: {oc.base.message}[/yellow]")
    if result.files:
        console.print("files: " + ", ".join(sorted(result.files.values())))
