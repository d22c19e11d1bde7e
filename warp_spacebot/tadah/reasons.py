"""Measured reasons where ``results/tadah`` differs from the thesis (issue 29).

:func:`reasons` is called by :func:`~warp_spacebot.tadah.summary.write_summary`; each part is
computed from the run's own data, plus a few short extra simulations of the chosen robots
(one launch each, :func:`~warp_spacebot.tadah.rollout.tracked_runs`):

* :func:`base_reasons` (fig. 4.8 base and wheel): which condition binds on the chosen base,
  every form factor's minimum duration, the interval of mission time budgets
  (``max_duration``) under which the base rule returns the thesis's base
  (:func:`budget_window`), and the duration at which the thesis's HoneyBee wheel would
  suffice on the chosen base (predicted by the measured torque law, then simulated);
* :func:`power_readings` (table 4.8's 6 d.o.f. power): our tracking of the chosen 6-joint
  robot under candidate readings of the thesis's power (mean, peak, summed over the steps;
  the thesis's 200-step trajectory; a lightly damped and an unscaled PID);
* :func:`sweep_reasons` (figs. 4.6 / 4.7): what the sweep holds fixed across form factors
  (the arm and its mass), the arm's mass fraction against the base's translation, and the
  control force's independence of the base.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "HONEYBEE",
    "THESIS_STEPS",
    "budget_window",
    "base_reasons",
    "power_readings",
    "sweep_reasons",
    "reasons",
]

#: The thesis's wheel (sec. 4.4.3).
HONEYBEE = "HoneyBee Robotics"
#: The thesis flies every sub-mission in 200 time steps (:mod:`.duration`).
THESIS_STEPS = 200


def budget_window(t_min: dict, target: str, form_factors) -> tuple[float, float]:
    """Budgets ``B`` for which "smallest form factor with ``T_min <= B``" returns ``target``.

    Args:
        t_min: form factor -> minimum duration of every enabled condition [s] (inf: never).
        target: The wanted form factor; form_factors: the candidates, smallest first.

    Returns:
        ``(lo, hi)``: ``target`` is chosen for ``lo <= B < hi``; empty when ``lo >= hi``.

    """
    order = list(form_factors)
    if target not in order:
        return math.inf, -math.inf
    lo = float(t_min.get(target, math.inf))
    smaller = order[: order.index(target)]
    hi = min((float(t_min.get(f, math.inf)) for f in smaller), default=math.inf)
    return lo, hi


def _runs(mission: str, links, form_factor: str, duration: float, dt: float, pid):
    from warp_spacebot.design import RobotDesign
    from warp_spacebot.tadah.arm import case_design, mission_cases
    from warp_spacebot.tadah.rollout import tracked_runs

    links = np.asarray(links, dtype=float)
    cases = mission_cases(mission, len(links))
    base = RobotDesign.from_form_factor(form_factor)
    designs = [case_design(base, links, c) for c in cases]
    start = np.stack([c.start for c in cases])
    final = np.stack([c.final for c in cases])
    return tracked_runs(designs, start, final, duration, dt, pid)


def _wheel(name: str):
    from warp_spacebot.tadah.components import REACTION_WHEELS

    return next(w for w in REACTION_WHEELS if w.name == name)


def base_reasons(results: dict, thesis_bases: dict) -> dict:
    """Per mission and joint count: what decides the base and the wheel (module docstring)."""
    out, lo_all, hi_all = {}, -math.inf, math.inf
    hb = _wheel(HONEYBEE)
    for m, r in results.items():
        cfg = r.config
        for nm, oc in r.outcomes.items():
            b, ch = oc.base, oc.base.chosen
            t_min = {f: d.minima["all"].duration for f, d in b.durations.items()}
            target = thesis_bases.get(cfg.mission, {}).get(nm)
            lo, hi = budget_window(t_min, target, cfg.form_factors) if target else (None, None)
            if target:
                lo_all, hi_all = max(lo_all, lo), min(hi_all, hi)
            row = {
                "t_min_s": t_min,
                "budget_s": cfg.max_duration,
                "thesis_base": target,
                "thesis_budget_window_s": [lo, hi],
            }
            if ch is not None:
                row.update(
                    base=ch.form_factor,
                    duration_s=b.duration,
                    margins=ch.margins,
                    binding=[k for k, v in ch.margins.items() if v < 0.01],
                    torque_Nm=ch.torque_required,
                    wheel=ch.wheel,
                    wheel_torque_Nm=_wheel(ch.wheel).max_torque,
                    power_W=max(ch.power_required),
                    power_available_W=ch.power_available,
                )
                if ch.wheel != HONEYBEE and ch.torque_required > hb.max_torque:
                    # the measured torque law T^p of the chosen base predicts where HoneyBee
                    # suffices; that duration is then simulated
                    p = b.durations[ch.form_factor].fit.get("exponent") or -2.0
                    t_hb = b.duration * (ch.torque_required / hb.max_torque) ** (1.0 / -p)
                    t_hb = math.ceil(t_hb / cfg.dt) * cfg.dt
                    links = oc.arm.final_links
                    run = _runs(cfg.mission, links, ch.form_factor, t_hb, cfg.dt, cfg.pid)
                    row["honeybee"] = {
                        "duration_s": t_hb,
                        "torque_Nm": float(run["torque"].numpy().max()),
                        "within_budget": t_hb <= cfg.max_duration,
                    }
            out.setdefault(m, {})[str(nm)] = row
    return {"arms": out, "common_budget_window_s": [lo_all, hi_all]}


def power_readings(result, nm: int = 6) -> dict | None:
    """Candidate readings of table 4.8's power for the chosen ``nm``-joint robot [W].

    The robot (arm and base of the run, else the largest base tried) flies the mission's
    sub-tasks at the run's duration and in the thesis's 200 steps; per sub-task: the mean of
    the joints' mechanical power (condition 2's term), its peak, and its sum over the steps
    (a mean not divided by the step count), also under a lightly damped PID (zeta 0.1) and an
    unscaled one (``scale_by_inertia=False``). ``None`` marks a run that went non-finite.
    """
    from dataclasses import replace

    cfg = result.config
    oc = result.outcomes.get(nm)
    if oc is None:
        return None
    b = oc.base
    ff = b.chosen.form_factor if b.chosen else cfg.form_factors[-1]
    T = b.duration if b.duration else cfg.max_duration
    short = THESIS_STEPS * cfg.dt
    rows = []
    for label, dur, pid in (
        ("run's duration", T, cfg.pid),
        (f"{THESIS_STEPS} steps", short, cfg.pid),
        (f"{THESIS_STEPS} steps, zeta 0.1", short, replace(cfg.pid, zeta=0.1)),
        (f"{THESIS_STEPS} steps, unscaled gains", short, replace(cfg.pid, scale_by_inertia=False)),
    ):
        run = _runs(cfg.mission, oc.arm.final_links, ff, dur, cfg.dt, pid)
        bad = run.nonfinite.numpy()

        def col(name, run=run, bad=bad):
            v = run[name].numpy()
            return [None if x else float(y) for x, y in zip(bad, v)]

        rows.append(
            {
                "reading": label,
                "duration_s": float(run.durations[0]),
                "steps": int(run.steps[0]),
                "mean_W": col("power"),
                "peak_W": col("joint_power_peak"),
                "sum_W": col("power_sum"),
            }
        )
    return {"nm": nm, "form_factor": ff, "rows": rows}


def sweep_reasons(result) -> dict | None:
    """Figs. 4.6 / 4.7: masses, the arm's excursion behind the translation, the force's spread."""
    from warp_spacebot.design import FORM_FACTORS, RobotDesign

    if not result.sweeps:
        return None
    out = {}
    for mount, sw in result.sweeps.items():
        ffs, links = sw["form_factors"], tuple(sw["links_m"])
        d = [RobotDesign.from_form_factor(f).replace(link_lengths=links) for f in ffs]
        arm, total = d[0].arm_mass, np.array([x.total_mass for x in d])

        def med(key, mode, sw=sw):
            Y = np.asarray(sw[key], dtype=float)
            Y[~np.asarray(sw[f"stable_{mode}"])] = np.nan
            return np.nanmedian(Y, axis=1)

        trans = med("max_translation_deviation_m", "free_floating")
        force = med("max_control_force_N", "free_flying")
        torque = med("max_control_torque_Nm", "free_flying")
        dx = np.array([FORM_FACTORS[f].dims[0] for f in ffs])
        out[mount] = {
            "form_factors": ffs,
            "arm_mass_kg": arm,
            "total_mass_kg": total.tolist(),
            "arm_fraction": (arm / total).tolist(),
            "translation_m": trans.tolist(),
            "arm_excursion_m": (trans * total / arm).tolist(),
            "attitude_deg": med("max_attitude_deviation_deg", "free_floating").tolist(),
            "force_N": force.tolist(),
            "force_spread": float((np.nanmax(force) - np.nanmin(force)) / np.nanmax(force)),
            "torque_Nm": torque.tolist(),
            "torque_slope_per_half_dx": float(np.polyfit(dx / 2, torque, 1)[0])
            if np.ptp(dx) > 0 and np.all(np.isfinite(torque))
            else None,
        }
    return out


def reasons(results: dict, thesis_bases: dict) -> dict:
    """Every part of the module docstring for ``results`` (mission -> TadahResult)."""
    first = next(iter(results.values()))
    return {
        "base": base_reasons(results, thesis_bases),
        "power": {m: power_readings(r) for m, r in results.items()},
        "sweep": sweep_reasons(first),
    }


def _s(x, nd=2) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def _w(x) -> str:
    if x is None:
        return "non-finite"
    if abs(x) < 1e-9:
        return "0"
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:,.0f}"


def reasons_markdown(rs: dict, thesis_power: dict) -> list:
    """The report's section on :func:`reasons` (``thesis_power``: table 4.8 by mission key)."""
    from warp_spacebot.tadah.components import FORM_FACTOR_POWER

    L = ["", "## Why ours differs from the thesis, measured", ""]
    base = rs["base"]
    L += ["### Fig. 4.8 base: which condition decides it", ""]
    for m, arms in base["arms"].items():
        for nm, a in arms.items():
            if a.get("base") is None or a["thesis_base"] in (None, a["base"]):
                continue
            mg = a["margins"]
            t = a["t_min_s"]
            lo, hi = a["thesis_budget_window_s"]
            L.append(
                f"- {m} {nm} d.o.f.: ours {a['base']}, thesis {a['thesis_base']}. Binding: "
                f"{', '.join(a['binding']) or 'none'}: at {a['base']}'s minimum duration "
                f"{_s(a['duration_s'])} s the worst base torque is {a['torque_Nm'] * 1e3:.1f} mN m "
                f"against {a['wheel']}'s {a['wheel_torque_Nm'] * 1e3:.0f} mN m (margin "
                f"{mg['1_torque'] * 100:.2f} %); fuel margin {mg['3_fuel'] * 100:.1f} %, power "
                f"{a['power_W']:.1f} W of {a['power_available_W']} W (margin "
                f"{mg['2_power'] * 100:.0f} %, condition 2 off as in the thesis). Minimum "
                "durations: "
                + ", ".join(f"{f} {_s(v)} s" for f, v in t.items() if math.isfinite(v))
                + f". Our budget max_duration = {a['budget_s']:g} s admits {a['base']}; "
                f"{a['thesis_base']} is chosen for a budget in [{_s(lo)}, {_s(hi)}) s."
            )
    lo, hi = base["common_budget_window_s"]
    L.append(
        f"- One budget for every design reproduces fig. 4.8's base on all arms when it lies in "
        f"[{_s(lo)}, {_s(hi)}) s"
        + ("" if lo < hi else " (empty: no single budget does)")
        + ": the thesis flies every design with one trajectory length, ours gives each design "
        "its own minimum duration within the budget, so a slower 6-joint arm still fits 24U."
    )
    p6 = [(m, tp[6][0][0]) for m, tp in thesis_power.items() if 6 in tp and tp[6] and tp[6][0]]
    if p6:
        pmax = max(FORM_FACTOR_POWER.values())
        best = max(FORM_FACTOR_POWER, key=FORM_FACTOR_POWER.get)
        p27, p24 = FORM_FACTOR_POWER.get("27U"), FORM_FACTOR_POWER.get("24U")
        L.append(
            f"- Power cannot make 27U win: table 4.8's 6 d.o.f. relocation power "
            f"({min(p for _, p in p6):g} W) exceeds every form factor's table 4.5 power (at most "
            f"{pmax} W, {best}) {min(p for _, p in p6) / pmax:.0f}-fold, so with condition 2 "
            f"enforced no base passes at all, and 27U gives less power ({p27} W) than 24U "
            f"({p24} W). The thesis dropped condition 2 (sec. 4.4.3); so do we."
        )
    L += ["", "### Wheel: which requirement picks it (table 4.4)", ""]
    for m, arms in base["arms"].items():
        for nm, a in arms.items():
            hb = a.get("honeybee")
            if not hb:
                continue
            L.append(
                f"- {m} {nm} d.o.f.: ours {a['wheel']} on {a['base']} because condition 1 "
                f"needs {a['torque_Nm'] * 1e3:.1f} mN m at {_s(a['duration_s'])} s; "
                f"{HONEYBEE} gives {_wheel(HONEYBEE).max_torque * 1e3:.0f} mN m. It would "
                f"suffice on {a['base']} from {_s(hb['duration_s'])} s (simulated there: "
                f"{hb['torque_Nm'] * 1e3:.1f} mN m), "
                + ("within" if hb["within_budget"] else "beyond")
                + f" the {a['budget_s']:g} s budget"
                + (
                    f" (24U, whose strongest wheel is HoneyBee, needs {_s(a['t_min_s']['24U'])} s)."
                    if "24U" in a["t_min_s"]
                    else "."
                )
            )
    L.append(
        "- Table 4.4 gives max torque, max speed and the required form factor only: no "
        "momentum storage and no mass, so torque (with the form factor that houses the wheel) "
        "is the only requirement that can pick one. At a base's minimum duration the torque "
        "equals the strongest wheel that fits it, so ours is the strongest fitting wheel: "
        "HoneyBee (112 mN m) on 24U, Bradford RW (265 mN m) on 27U. The thesis's HoneyBee on "
        "27U needs the torque at or below 112 mN m, i.e. a trajectory at least as slow as "
        "the duration above."
    )
    L += [
        "",
        "### Table 4.8's 6 d.o.f. power: readings of our tracking",
        "",
        "The chosen 6-joint robot flies its sub-tasks; joints' mechanical power "
        "sum_j |tau_j theta_dot_j| per sub-task [W]: mean over the steps (condition 2's term), "
        "peak, and summed over the steps (a mean not divided by the step count); at the "
        f"run's duration and in the thesis's {THESIS_STEPS} steps, also with a lightly damped "
        "(zeta 0.1) and an unscaled (gains not multiplied by the inertia) PID.",
        "",
        "| mission | base | reading | steps | mean 2 / 4 | peak 2 / 4 | sum 2 / 4 | peak 1 / 3 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    ratios, still = [], []
    for m, pr in rs["power"].items():
        if not pr:
            continue
        for r in pr["rows"]:
            mean, peak, tot = r["mean_W"], r["peak_W"], r["sum_W"]
            L.append(
                f"| {m} | {pr['form_factor']} | {r['reading']} | {r['steps']} | "
                f"{_w(mean[1])} / {_w(mean[3])} | {_w(peak[1])} / {_w(peak[3])} | "
                f"{_w(tot[1])} / {_w(tot[3])} | {_w(peak[0])} / {_w(peak[2])} |"
            )
            if peak[1] and peak[3] is not None:
                ratios.append(peak[3] / peak[1])
            if "zeta" not in r["reading"] and "unscaled" not in r["reading"]:
                still += [p for p in (peak[0], peak[2]) if p is not None]
    L.append("")
    th = {m: tp[6] for m, tp in thesis_power.items() if 6 in tp}
    th_r = [t[3][0] / t[1][0] for t in th.values()]
    if ratios and th_r:
        L.append(
            "- Thesis sub-task 2 / 4: "
            + "; ".join(f"{m} {t[1][0]:,} / {t[3][0]:,} W" for m, t in th.items())
            + f" (4 is {min(th_r):.1f}-{max(th_r):.1f}x 2). Ours: sub-task 4 is "
            f"{min(ratios):.2f}-{max(ratios):.2f}x sub-task 2 in every finite reading (the "
            "fine manipulation needs less joint power than the grasp), so no finite reading "
            "(mean, peak, summed, 200 steps, light damping) gives table 4.8's values or their "
            "order."
            + (
                f" The relocations (1, 3) move the base, not the joints (peak with our PID "
                f"{max(still):.1g} W): the thesis's 297 / 441 W there is not joint power."
                if still and max(still) < 1e-6
                else ""
            )
        )
    unscaled = [
        r
        for pr in rs["power"].values()
        if pr
        for r in pr["rows"]
        if r["reading"].endswith("unscaled gains")
    ]
    if unscaled and all(v is None for r in unscaled for v in r["peak_W"]):
        L.append(
            "- The unscaled PID goes non-finite on every sub-task: an unstable tracking has "
            "no finite peak, so its 'instantaneous peak' is whatever the simulation had reached "
            "when it stopped. Table 4.8's 26,418-755,890 W and the thesis's own reason (the "
            "controller 'trying to counteract instabilities', sec. 4.4.3) fit such a run; the "
            "numbers are not reproducible from a tracking that is stable."
        )
    sw = rs.get("sweep")
    if sw:
        L += ["", "### Figs. 4.6 / 4.7 trends", ""]
        for mount, s in sw.items():
            ffs = s["form_factors"]
            fr, ex, tr = s["arm_fraction"], s["arm_excursion_m"], s["translation_m"]
            att = s["attitude_deg"]
            L.append(
                f"- {mount}: held fixed across form factors: the arm ({s['arm_mass_kg']:.2f} kg) "
                "and its trajectories; the base mass is table 3.4's mid-range "
                f"({min(s['total_mass_kg']) - s['arm_mass_kg']:.1f}-"
                f"{max(s['total_mass_kg']) - s['arm_mass_kg']:.1f} kg). The arm's share of the "
                f"mass falls {fr[0]:.3f} -> {fr[-1]:.3f} ({ffs[0]} -> {ffs[-1]}, "
                f"{fr[0] / fr[-1]:.1f}x), the base translation (median) {tr[0]:.4f} -> "
                f"{tr[-1]:.4f} m ({tr[0] / tr[-1]:.1f}x): the arm's excursion (translation x "
                f"M / m_arm, the system's centre of mass fixed) "
                + ("grows" if ex[-1] > ex[0] else "falls")
                + f" {ex[0]:.3f} -> {ex[-1]:.3f} m ({ex[-1] / ex[0]:.1f}x) while the base's "
                f"attitude deviation goes {att[0]:.0f} -> {att[-1]:.0f} deg"
                + (
                    ": on the small bases the arm's motion goes into turning the base instead "
                    "of moving the arm's mass, which offsets the mass ratio's fall."
                    if ex[-1] > ex[0] and att[0] > att[-1]
                    else "."
                )
                + " Control force "
                f"{min(s['force_N']):.4f}-{max(s['force_N']):.4f} N on every form factor "
                f"(spread {s['force_spread'] * 100:.3f} %); control torque "
                f"{min(s['torque_Nm']):.3f}-{max(s['torque_Nm']):.3f} N m"
                + (
                    f", slope {s['torque_slope_per_half_dx']:.2f} N m per m of the lever dx/2"
                    if s["torque_slope_per_half_dx"] is not None
                    and abs(s["torque_slope_per_half_dx"]) > 1e-3
                    else ""
                )
                + "."
            )
        L.append(
            "- The free-flying base is held on its reference by a PID whose gains scale with "
            "the base's inertia, so the thrusters supply the arm's reaction, which depends on "
            "the arm and its trajectory only: the force is the same for every base and mount "
            "(the thesis's rising force is not what a held base feels). The torque adds that "
            "force times the lever from the base's centre to the mount (face_centre: dx/2, "
            "which grows with the form factor's x size; base_com: none)."
        )
    return L
