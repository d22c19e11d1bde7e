"""Ta-DAH run folder: resolved config, JSON result, Markdown report, figures, USD.

Files (``N`` = joint count):

* ``config.json``: the resolved :class:`~warp_spacebot.tadah.config.TadahConfig`;
* ``result.json``: :meth:`TadahResult.to_dict`;
* ``report.md``: tables in the form of table 4.7 (pre / final link lengths, reach, cost) and
  table 4.8 (power and fuel per sub-task), the base checks per form factor;
* ``cost_landscape_nmN.png`` (fig. 4.3): grid cost over the first two grid links (the others
  at their best grid values);
* ``base_deviation_nmN.png`` (fig. 4.6): free-floating max base attitude / translation
  deviation against form factor, one line per random trajectory;
* ``control_forces_nmN.png`` (fig. 4.7): free-flying max control torque / force against form
  factor, one line per random trajectory;
* ``robot_nmN.usda``: the optimal robot (:func:`warp_spacebot.usd.write_robot_stage`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from warp_spacebot.io import atomic_path, write_json, write_text

__all__ = ["write_run_folder", "markdown_report", "print_summary", "expected_files"]


def expected_files(joints) -> list[str]:
    """Names of the files a run with these joint counts writes (plots and USD on)."""
    names = ["config.json", "result.json", "report.md"]
    for nm in joints:
        names += [f"cost_landscape_nm{nm}.png", f"base_deviation_nm{nm}.png",
                  f"control_forces_nm{nm}.png", f"robot_nm{nm}.usda"]
    return names


def write_run_folder(result, out) -> dict:
    """Write every file of the run folder; returns ``{name: path}``."""
    out = Path(out)
    cfg = result.config
    files = {}
    for nm, oc in result.outcomes.items():
        if cfg.plots:
            files[f"cost_landscape_nm{nm}"] = str(_plot_landscape(
                out / f"cost_landscape_nm{nm}.png", oc))
            files[f"base_deviation_nm{nm}"] = str(_plot_sweep(
                out / f"base_deviation_nm{nm}.png", oc.sweep, "free_floating"))
            files[f"control_forces_nm{nm}"] = str(_plot_sweep(
                out / f"control_forces_nm{nm}.png", oc.sweep, "free_flying"))
        if cfg.usd:
            from warp_spacebot.usd import write_robot_stage

            files[f"robot_nm{nm}"] = str(write_robot_stage(out / f"robot_nm{nm}.usda",
                                                           oc.design(), name=f"TadahRobot{nm}"))
    files["config"] = str(write_json(out / "config.json", cfg.to_dict()))
    files["report"] = str(write_text(out / "report.md", markdown_report(result)))
    result.files = files
    files["result"] = str(out / "result.json")
    write_json(out / "result.json", result.to_dict())
    return files


def _fmt(x, nd=3) -> str:
    return "inf" if not math.isfinite(x) else f"{x:.{nd}f}"


def markdown_report(result) -> str:
    """The Markdown report (tables 4.7 and 4.8 in form, plus the base checks)."""
    cfg = result.config
    L = [f"# Ta-DAH Design: mission `{cfg.mission}`", "",
         f"Joint counts: {', '.join(map(str, cfg.joints))}; weights w1..w5 = "
         f"{list(cfg.weights)}; {round(cfg.duration / cfg.dt)} steps of {cfg.dt} s per "
         f"sub-mission; arm stage on a {cfg.arm_form_factor} base, {cfg.arm_mode}.", "",
         "## Arm (table 4.7 form)", ""]
    nmax = max(cfg.joints)
    link_cols = [f"l{i}" for i in range(2, nmax)]
    L.append("| d.o.f. | stage | " + " | ".join(link_cols) + " | reach (m) | cost |")
    L.append("|---|---|" + "---|" * len(link_cols) + "---|---|")
    for nm, oc in result.outcomes.items():
        a = oc.arm
        for stage, links, c in (("Pre", a.pre_links, a.pre_cost),
                                ("Final", a.final_links, a.final_cost)):
            free = [f"{x:.3f}" for x in links[1:-1]] + ["-"] * (len(link_cols) - (nm - 2))
            L.append(f"| {nm} | {stage} | " + " | ".join(free)
                     + f" | {links.sum():.3f} | {_fmt(c)} |")
    L += ["", "Costs are eq. 4.13 of objectives normalised by the grid maxima (eq. 4.12), so "
          "they are comparable within one joint count only.", ""]
    for nm, oc in result.outcomes.items():
        a = oc.arm
        L.append(f"- {nm} joints: grid of {len(a.grid_links)} designs in one batched run "
                 f"({a.grid_batch_size} envs, {a.grid_launches} launches); Nelder-Mead "
                 f"{len(a.nm_history)} evaluations ({a.nm_message}); arm mass "
                 f"{a.constraints['arm_mass_kg']:.2f} kg (DR_02 < {cfg.max_arm_mass}), reach "
                 f"{a.constraints['reach_m']:.3f} m (PR_03 < {cfg.max_reach}).")
    L += ["", "## Base", ""]
    for nm, oc in result.outcomes.items():
        b = oc.base
        if b.chosen:
            L.append(f"**{nm} joints: {b.chosen.form_factor}** with the {b.chosen.wheel} "
                     f"reaction wheels and the {b.chosen.thruster} thruster.")
        else:
            L.append(f"**{nm} joints: no form factor satisfies the enabled conditions.**")
        L += ["", "| form factor | stable | torque needed (mN m) | wheel | cond. 1 | "
              "max power (W) / available | cond. 2 | fuel (kg) | cond. 3 | passed | why not |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for c in b.checks:
            def flag(k, c=c):
                s = "yes" if c.conditions[k] else "no"
                return s if c.enabled[k] else f"({s}, off)"
            L.append(f"| {c.form_factor} | {'yes' if c.stable else 'no'} | "
                     f"{_fmt(c.torque_required * 1e3, 1)} | {c.wheel or '-'} | "
                     f"{flag('1_torque')} | {_fmt(max(c.power_required), 1)} / "
                     f"{c.power_available} | {flag('2_power')} | {_fmt(c.fuel_total, 3)} | "
                     f"{flag('3_fuel')} | {'yes' if c.passed else 'no'} | "
                     f"{'; '.join(c.failed) or '-'} |")
        L.append("")
    L += ["## Power and fuel per sub-task (table 4.8 form)", ""]
    for nm, oc in result.outcomes.items():
        b = oc.base
        c = b.chosen or b.checks[-1]
        label = c.form_factor + ("" if b.chosen else " (largest tried; none passed)")
        L.append(f"{nm} joints on {label}, thruster {c.thruster}:")
        L.append("")
        L.append("| sub-task | payload | power (W) | fuel (kg) |")
        L.append("|---|---|---|---|")
        for s, p, f in zip(oc.sub_missions, c.power_required, c.fuel_per_subtask, strict=True):
            L.append(f"| {s['name']} ({s['task']}) | {s['payload']} | {_fmt(p, 1)} | "
                     f"{_fmt(f, 3)} |")
        L.append("")
    L += ["## Figures", ""]
    for nm in result.outcomes:
        L += [f"- fig. 4.3 form: `cost_landscape_nm{nm}.png`; fig. 4.6 form: "
              f"`base_deviation_nm{nm}.png`; fig. 4.7 form: `control_forces_nm{nm}.png` "
              f"({cfg.random_trajectories} random trajectories); robot: `robot_nm{nm}.usda`"]
    return "\n".join(L) + "\n"


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def _plot_landscape(path: Path, oc) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = oc.arm
    G, C = a.grid_links, a.grid_cost
    fig, ax = plt.subplots(figsize=(5.5, 4.5), constrained_layout=True)
    if G.shape[1] - 3 >= 2:
        i, j = 2, 3  # l3, l4 (link 2 is fixed on the grid)
        best = G[int(np.argmin(C))]
        others = [k for k in range(2, G.shape[1] - 1) if k not in (i, j)]
        mask = np.all([np.isclose(G[:, k], best[k]) for k in others], axis=0) if others \
            else np.ones(len(G), bool)
        xs, ys = np.unique(G[mask, i]), np.unique(G[mask, j])
        Z = np.full((len(ys), len(xs)), np.nan)
        for g, c in zip(G[mask], C[mask], strict=True):
            Z[np.searchsorted(ys, g[j]), np.searchsorted(xs, g[i])] = c if math.isfinite(c) \
                else np.nan
        m = ax.pcolormesh(xs, ys, Z, shading="nearest", cmap="viridis")
        if len(xs) > 1 and len(ys) > 1 and np.isfinite(Z).sum() > 3:
            ax.contour(xs, ys, Z, colors="w", linewidths=0.6)
        fig.colorbar(m, ax=ax, label="cost (eq. 4.13)")
        ax.plot(a.final_links[i], a.final_links[j], "r*", ms=12, label="Nelder-Mead final")
        ax.set(xlabel="l3 [m]", ylabel="l4 [m]",
               title=f"cost landscape, {oc.nm} joints (l2 = {G[0, 1]:.3f} m)")
        ax.legend(loc="upper right", fontsize=8)
    else:
        ax.plot(G[:, 2], C, "o-")
        ax.set(xlabel="l3 [m]", ylabel="cost (eq. 4.13)", title="cost over the grid")
    return _save(fig, path)


def _plot_sweep(path: Path, sweep: dict, mode: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ffs = sweep["form_factors"]
    if mode == "free_floating":
        keys = [("max_attitude_deviation_deg", "max attitude deviation [deg]", "(a) attitude"),
                ("max_translation_deviation_m", "max translation deviation [m]",
                 "(b) translation")]
        title = "free-floating base deviation (fig. 4.6)"
    else:
        keys = [("max_control_torque_Nm", "max control torque [N m]", "(a) attitude"),
                ("max_control_force_N", "max control force [N]", "(b) translation")]
        title = "free-flying control effort (fig. 4.7)"
    stable = np.asarray(sweep[f"stable_{mode}"])
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, (k, ylabel, sub) in zip(axes, keys, strict=True):
        Y = np.asarray(sweep[k], dtype=float)
        Y[~stable] = np.nan
        for r in range(Y.shape[1]):
            ax.plot(range(len(ffs)), Y[:, r], "o-", label=f"trajectory {r + 1}")
        ax.set_xticks(range(len(ffs)), ffs)
        ax.set(xlabel="form factor", ylabel=ylabel, title=sub)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    return _save(fig, path)


def print_summary(result, console=None) -> None:
    """A rich table of the outcome per joint count."""
    from rich.console import Console
    from rich.table import Table

    console = console or Console()
    t = Table(title=f"Ta-DAH Design, mission {result.config.mission}")
    for c in ("d.o.f.", "pre links (m)", "pre cost", "final links (m)", "final cost",
              "reach (m)", "base", "wheel", "thruster"):
        t.add_column(c, justify="right")
    for nm, oc in result.outcomes.items():
        a, b = oc.arm, oc.base
        ch = b.chosen
        t.add_row(str(nm), " ".join(f"{x:.3f}" for x in a.pre_links[1:-1]), _fmt(a.pre_cost),
                  " ".join(f"{x:.3f}" for x in a.final_links[1:-1]), _fmt(a.final_cost),
                  f"{a.final_links.sum():.3f}", ch.form_factor if ch else "none feasible",
                  ch.wheel if ch else "-", ch.thruster if ch else "-")
    console.print(t)
    for nm, oc in result.outcomes.items():
        if oc.base.chosen is None:
            console.print(f"[yellow]{nm} joints: {oc.base.message}[/yellow]")
    if result.files:
        console.print("files: " + ", ".join(sorted(result.files.values())))
