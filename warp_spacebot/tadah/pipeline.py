"""The Ta-DAH Design pipeline (thesis fig. 4.1): arm stage, then base stage, per joint count.

:func:`run_tadah` is the Python API; ``spacebot tadah`` calls it. Stages:

1. the sec. 4.4.1 grid of every joint count (one batched launch each);
2. Nelder-Mead around each grid optimum (:mod:`~warp_spacebot.tadah.arm`);
3. the table 4.7 arms of the thesis evaluated like ours, and every arm's cost under
   normalisers common to the joint counts (:mod:`~warp_spacebot.tadah.analysis`);
4. the base stage with the trajectory duration as a design output (:mod:`.spacecraft`,
   :mod:`.duration`);
5. the figs. 4.6 / 4.7 sweep with sec. 4.4.2's arm, once per arm mount.

It returns a :class:`TadahResult` and, when ``cfg.out`` is set, writes the run folder
(:mod:`warp_spacebot.tadah.report`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from warp_spacebot.tadah import analysis
from warp_spacebot.tadah.arm import (
    ArmResult,
    evaluate_arms,
    full_links,
    grid_search,
    mission_cases,
    refine_arm,
)
from warp_spacebot.tadah.config import TadahConfig
from warp_spacebot.tadah.spacecraft import BaseResult, coupling_sweep, size_base

__all__ = ["DesignOutcome", "TadahResult", "Progress", "run_tadah"]


@dataclass
class DesignOutcome:
    """Arm and base of one joint count.

    Attributes:
        nm: Joint count; arm: :class:`ArmResult`; base: :class:`BaseResult`;
        comparison: table 4.7 against ours (:func:`_compare_with_thesis`); analysis: the
        grid's slopes and w1 band (:mod:`~warp_spacebot.tadah.analysis`); sub_missions: per
        sub-mission names, tasks and payloads; wall_time_s: seconds per stage.

    """

    nm: int
    arm: ArmResult
    base: BaseResult
    comparison: dict
    analysis: dict
    sub_missions: list
    wall_time_s: dict = field(default_factory=dict)

    def design(self):
        """Return the optimal :class:`~warp_spacebot.design.RobotDesign`.

        The largest tried base when no form factor passed.
        """
        from warp_spacebot.design import FORM_FACTORS, RobotDesign

        if self.base.chosen:
            ff = self.base.chosen.form_factor
        else:
            ff = self.base.checks[-1].form_factor if self.base.checks else list(FORM_FACTORS)[-1]
        return RobotDesign.from_form_factor(ff, link_lengths=tuple(self.arm.final_links))

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {
            "nm": self.nm,
            "arm": self.arm.to_dict(),
            "base": self.base.to_dict(),
            "comparison": self.comparison,
            "analysis": self.analysis,
            "sub_missions": self.sub_missions,
            "wall_time_s": self.wall_time_s,
        }


@dataclass
class TadahResult:
    """Result of a run.

    Attributes:
        config: The resolved :class:`TadahConfig`; outcomes: joint count -> outcome;
        sweeps: mount -> :func:`~warp_spacebot.tadah.spacecraft.coupling_sweep`
            (figs. 4.6 / 4.7);
        pooled_f_max: (5,) normalisers common to the joint counts; wall_time_s: total;
        files: name -> path of the files written (empty without ``cfg.out``).

    """

    config: TadahConfig
    outcomes: dict
    sweeps: dict = field(default_factory=dict)
    pooled_f_max: np.ndarray | None = None
    wall_time_s: float = 0.0
    files: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready (what ``result.json`` holds)."""
        return {
            "config": self.config.to_dict(),
            "outcomes": {str(k): v.to_dict() for k, v in self.outcomes.items()},
            "sweeps": self.sweeps,
            "pooled_f_max": None if self.pooled_f_max is None else self.pooled_f_max.tolist(),
            "wall_time_s": self.wall_time_s,
            "files": self.files,
        }


class Progress:
    """A tqdm bar (stderr) over the run's stages that never goes backwards.

    Each stage gets a share of the bar in proportion to its expected work; a stage's callback
    maps its own progress (any number, e.g. robot-steps done) to its share, clipped to it and
    never below what is shown. ``positions`` records every shown position (for tests).
    """

    TOTAL = 1000

    def __init__(self, enabled: bool, weights: dict):
        from tqdm.auto import tqdm

        self.bar = tqdm(
            total=self.TOTAL,
            desc="Ta-DAH",
            disable=not enabled,
            leave=False,
            bar_format="{l_bar}{bar}| {elapsed}<{remaining}",
        )
        total = float(sum(weights.values())) or 1.0
        self._start, acc = {}, 0.0
        for name, w in weights.items():
            self._start[name] = (acc, acc + self.TOTAL * w / total)
            acc += self.TOTAL * w / total
        self._pos = 0.0
        self.positions: list[int] = []

    def _show(self, pos: float) -> None:
        pos = min(float(self.TOTAL), max(self._pos, pos))
        step = int(pos) - int(self._pos)
        self._pos = pos
        if step > 0:
            self.bar.update(step)
        self.positions.append(int(self._pos))

    def stage(self, name: str, expected: float):
        """Enter stage ``name``; returns ``cb(done)`` with ``done`` out of ``expected``."""
        a, b = self._start[name]
        self.bar.set_description(f"Ta-DAH {name}")
        self._show(a)
        expected = max(float(expected), 1e-12)

        def cb(done):
            self._show(a + (b - a) * min(1.0, max(0.0, float(done) / expected)))

        return cb

    def end(self, name: str) -> None:
        """Mark stage ``name`` done (jump to the end of its share)."""
        self._show(self._start[name][1])

    def close(self) -> None:
        """Fill the bar and close it."""
        self._show(self.TOTAL)
        self.bar.close()


def _weights(cfg: TadahConfig, cases: dict) -> dict:
    """Estimate the work (robot-steps) per stage, for the progress bar's shares."""
    from warp_spacebot.tadah.arm import link_grid

    steps = round(cfg.duration / cfg.dt)
    out = {}
    for nm in cfg.joints:
        S = len(cases[nm])
        out[f"{nm} joints: grid"] = 2.0 * len(link_grid(nm, cfg)) * S * steps
        out[f"{nm} joints: Nelder-Mead"] = 2.0 * cfg.nm_maxfev * S * steps + 1
        out[f"{nm} joints: table 4.7 arms"] = 2.0 * 2 * S * steps
        sweep = sum(round(T / cfg.dt) for T in cfg.duration_sweep)
        out[f"{nm} joints: duration search"] = 2.5 * len(cfg.form_factors) * S * sweep
    for m in cfg.mounts:
        out[f"fig. 4.6 sweep, {m}"] = (
            2.0 * 2 * len(cfg.form_factors) * cfg.random_trajectories * steps
        )
    return out


def _compare_with_thesis(nm: int, arm: ArmResult, cases, cfg, pooled) -> dict:
    """Table 4.7's arms (if any for this mission and joint count) evaluated like ours."""
    from warp_spacebot.tadah.components import THESIS_TABLE_4_7

    rows = {
        "ours_pre": (arm.pre_links, arm.grid_F[int(np.argmin(arm.grid_cost))]),
        "ours_final": (arm.final_links, arm.final_F),
    }
    thesis = THESIS_TABLE_4_7.get(cfg.mission, {}).get(nm)
    if thesis:
        links = np.stack([full_links(thesis["pre"]), full_links(thesis["final"])])
        ev = evaluate_arms(links, cases, cfg)
        rows["thesis_pre"] = (links[0], ev.F[0].numpy())
        rows["thesis_final"] = (links[1], ev.F[1].numpy())
    out = {}
    for key, (links, F) in rows.items():
        F = np.asarray(F, dtype=np.float64)
        out[key] = {
            "links_m": np.asarray(links).tolist(),
            "reach_m": float(np.sum(links)),
            "F": F.tolist(),
            "F_normalised": (F / np.where(arm.f_max > 0, arm.f_max, 1.0)).tolist(),
            "cost": float(analysis.pooled_cost(F, arm.f_max, cfg.weights)[0]),
            "pooled_cost": float(analysis.pooled_cost(F, pooled, cfg.weights)[0]),
        }
    if thesis:
        out["thesis_printed"] = {
            "pre_cost": thesis["pre_cost"],
            "final_cost": thesis["final_cost"],
            "reach_m": thesis["reach"],
            "times_eq_4_13_bound": analysis.thesis_cost_ratio(thesis["final_cost"], cfg.weights),
        }
    return out


def run_tadah(
    cfg: TadahConfig | None = None, *, show_progress: bool = True, console=None, **overrides
) -> TadahResult:
    """Run Ta-DAH Design (fig. 4.1) for every joint count of ``cfg``.

    Args:
        cfg: The run config (default ``TadahConfig()``).
        **overrides: Fields to replace in ``cfg``, e.g. ``run_tadah(mission="pm",
            joints=(5, 6))``.
        show_progress: Show a progress bar while simulating.
        console: A rich console for the summary table (default: a new one; ``False``: none).

    Returns:
        A :class:`TadahResult`. Impossible base constraints do not raise: the outcome's
        ``base.chosen`` is None and ``base.message`` names the failed conditions.

    Raises:
        ValueError: Unknown mission, bad weights or other invalid config values.
        RuntimeError: No feasible, stable grid point for an arm.

    """
    cfg = (cfg or TadahConfig()).replace(**overrides) if overrides else (cfg or TadahConfig())
    t_run = time.perf_counter()
    cases = {nm: mission_cases(cfg.mission, nm) for nm in cfg.joints}
    prog = Progress(show_progress, _weights(cfg, cases))
    S = {nm: len(c) for nm, c in cases.items()}
    times = {nm: {} for nm in cfg.joints}
    outcomes, sweeps = {}, {}
    try:
        grids = {}
        for nm in cfg.joints:
            t0 = time.perf_counter()
            prog.stage(f"{nm} joints: grid", 1)
            grids[nm] = grid_search(nm, cases[nm], cfg)
            prog.end(f"{nm} joints: grid")
            times[nm]["grid"] = time.perf_counter() - t0
        pooled = analysis.pooled_f_max(grids.values(), cfg.objective)
        arms = {}
        for nm in cfg.joints:
            t0 = time.perf_counter()
            cb = prog.stage(f"{nm} joints: Nelder-Mead", max(cfg.nm_maxfev, 1))
            arms[nm] = refine_arm(grids[nm], cases[nm], cfg, progress=cb)
            prog.end(f"{nm} joints: Nelder-Mead")
            times[nm]["nelder_mead"] = time.perf_counter() - t0
        for nm in cfg.joints:
            t0 = time.perf_counter()
            prog.stage(f"{nm} joints: table 4.7 arms", 1)
            comparison = _compare_with_thesis(nm, arms[nm], cases[nm], cfg, pooled)
            prog.end(f"{nm} joints: table 4.7 arms")
            times[nm]["table_4_7"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            expected = (
                2.5
                * len(cfg.form_factors)
                * S[nm]
                * sum(round(T / cfg.dt) for T in cfg.duration_sweep)
            )
            if arms[nm].feasible:
                base = size_base(
                    arms[nm].final_links,
                    cases[nm],
                    cfg,
                    progress=prog.stage(f"{nm} joints: duration search", expected),
                )
            else:  # a scored, reported infeasible joint count: no base to size
                base = BaseResult(
                    [],
                    None,
                    [c.name for c in cases[nm]],
                    arms[nm].nm_message,
                    budget=cfg.max_duration,
                )
            prog.end(f"{nm} joints: duration search")
            times[nm]["base"] = time.perf_counter() - t0
            info = {
                "reach_slopes": analysis.reach_slopes(grids[nm], cfg.weights),
                "w1_interior_band": analysis.w1_interior_band(
                    grids[nm], cfg.weights, grid_range=(cfg.grid_min, cfg.grid_max)
                ),
                "eq_4_13_bound_per_design": analysis.cost_bound(cfg.weights),
            }
            subs = [
                {
                    "name": c.name,
                    "task": c.task,
                    "payload": c.payload_kind,
                    "payload_mass_kg": c.payload_mass,
                }
                for c in cases[nm]
            ]
            outcomes[nm] = DesignOutcome(nm, arms[nm], base, comparison, info, subs, times[nm])
        for m in cfg.mounts:
            name = f"fig. 4.6 sweep, {m}"
            sweeps[m] = coupling_sweep(cfg.sweep_links, cfg, m, progress=prog.stage(name, 2))
            prog.end(name)
    finally:
        prog.close()
    result = TadahResult(cfg, outcomes, sweeps, pooled, time.perf_counter() - t_run)
    if cfg.out:
        from warp_spacebot.tadah.report import write_run_folder

        result.files = write_run_folder(result, cfg.out)
    if console is not False:
        from warp_spacebot.tadah.report import print_summary

        print_summary(result, console)
    return result
