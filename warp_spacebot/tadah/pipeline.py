"""The Ta-DAH Design pipeline (thesis fig. 4.1): arm stage, then base stage, per joint count.

:func:`run_tadah` is the Python API; ``spacebot tadah`` calls it. It returns a
:class:`TadahResult` and, when ``cfg.out`` is set, writes the run folder
(:mod:`warp_spacebot.tadah.report`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from warp_spacebot.tadah.arm import ArmResult, mission_cases, optimise_arm
from warp_spacebot.tadah.base import BaseResult, coupling_sweep, size_base
from warp_spacebot.tadah.config import TadahConfig

__all__ = ["DesignOutcome", "TadahResult", "run_tadah"]


@dataclass
class DesignOutcome:
    """Arm and base of one joint count.

    Attributes:
        nm: Joint count; arm: :class:`ArmResult`; base: :class:`BaseResult`;
        sweep: figs. 4.6 / 4.7 data (:func:`coupling_sweep`); sub_missions: per sub-mission
        names, tasks and payloads; wall_time_s: seconds per stage.

    """

    nm: int
    arm: ArmResult
    base: BaseResult
    sweep: dict
    sub_missions: list
    wall_time_s: dict = field(default_factory=dict)

    def design(self):
        """The optimal :class:`~warp_spacebot.design.RobotDesign` (largest tried base when no
        form factor passed).
        """
        from warp_spacebot.design import RobotDesign

        ff = self.base.chosen.form_factor if self.base.chosen else self.base.checks[-1].form_factor
        return RobotDesign.from_form_factor(ff, link_lengths=tuple(self.arm.final_links))

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {"nm": self.nm, "arm": self.arm.to_dict(), "base": self.base.to_dict(),
                "sweep": self.sweep, "sub_missions": self.sub_missions,
                "wall_time_s": self.wall_time_s}


@dataclass
class TadahResult:
    """Result of a run: the resolved config and one :class:`DesignOutcome` per joint count.

    Attributes:
        config: The resolved :class:`TadahConfig`; outcomes: joint count -> outcome;
        files: name -> path of the files written (empty without ``cfg.out``).

    """

    config: TadahConfig
    outcomes: dict
    files: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready (what ``result.json`` holds)."""
        return {"config": self.config.to_dict(),
                "outcomes": {str(k): v.to_dict() for k, v in self.outcomes.items()},
                "files": self.files}


class _Progress:
    """A tqdm bar over all simulated steps of the run (stderr)."""

    def __init__(self, enabled: bool, total: int):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, desc="Ta-DAH", unit="step", disable=not enabled,
                        leave=False)
        self._last = 0

    def stage(self, name: str):
        self.bar.set_description(f"Ta-DAH {name}")
        self._last = 0

        def cb(k):
            self.bar.update(k - self._last)
            self._last = k
        return cb

    def close(self):
        self.bar.close()


def run_tadah(cfg: TadahConfig | None = None, *, show_progress: bool = True,
              console=None, **overrides) -> TadahResult:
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
    steps = round(cfg.duration / cfg.dt)
    total = len(cfg.joints) * steps * (1 + 1 + 2 + cfg.nm_maxfev)
    prog = _Progress(show_progress, total)
    outcomes = {}
    try:
        for nm in cfg.joints:
            cases = mission_cases(cfg.mission, nm, cfg.duration, cfg.dt)
            times = {}
            t0 = time.perf_counter()
            grid_cb = prog.stage(f"{nm} joints: grid")

            def arm_cb(stage, k, _grid=grid_cb, _nm=nm):
                if stage == "grid":
                    _grid(k)
                else:
                    prog.bar.set_description(f"Ta-DAH {_nm} joints: Nelder-Mead {k}")
                    prog.bar.update(steps)

            arm = optimise_arm(nm, cases, cfg, progress=arm_cb)
            times["arm"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            base = size_base(arm.final_links, cases, cfg,
                             progress=prog.stage(f"{nm} joints: base sizing"))
            times["base"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            sweep = coupling_sweep(arm.final_links, nm, cfg,
                                   progress=prog.stage(f"{nm} joints: coupling sweep"))
            times["sweep"] = time.perf_counter() - t0
            subs = [{"name": c.name, "task": c.task, "payload": c.payload_kind,
                     "payload_mass_kg": c.payload_mass} for c in cases]
            outcomes[nm] = DesignOutcome(nm, arm, base, sweep, subs, times)
    finally:
        prog.close()
    result = TadahResult(cfg, outcomes)
    if cfg.out:
        from warp_spacebot.tadah.report import write_run_folder

        result.files = write_run_folder(result, cfg.out)
    if console is not False:
        from warp_spacebot.tadah.report import print_summary

        print_summary(result, console)
    return result
