"""Trajectory duration as a design output of the base stage (thesis sec. 4.3.2, table 4.3).

The thesis flies every sub-mission in "200 timesteps" of a variable-step Simulink run and does
not give the duration in seconds. The loads that size the base fall with the duration T: for a
quintic path the inverse dynamics scale exactly as 1/T^2 (torques and forces), the mechanical
power as 1/T^3 and the thruster impulse (fuel, eq. 4.17) as 1/T. The PID (one tuning for all,
:mod:`~warp_spacebot.tadah.tracking`) is *not* rescaled with T, so its tracking transients
break the law at short durations; how well the law holds is measured, never assumed.

For one form factor (base of table 3.4 with the chosen arm, every sub-mission of the mission,
free-flying) and one condition, the **minimum duration** is the shortest T at which the
condition holds, found by simulation:

1. every form factor is simulated at the ``duration_sweep`` durations (one launch);
2. a bracket ``[T_fail, T_pass]`` is taken from the simulated points, or grown from them (the
   next try is predicted from the last failing point with the scaling law: a *guess* only);
3. Brent's method (:func:`scipy.optimize.brentq`, bisection-safeguarded) on the log-margin
   ``g(log T) = log(available / required)`` closes the bracket to ``duration_rtol``.

Every try is a whole-trajectory simulation (:func:`~warp_spacebot.tadah.rollout.tracked_runs`)
of all the sub-missions at that duration (rounded up to whole steps of dt); its loads serve
every condition, so the conditions share simulations. The result ``T_pass`` was simulated and
holds, ``T_fail`` was simulated and fails, and ``T_pass / T_fail - 1 <= duration_rtol``
(the conditions fall monotonically with T; a test checks this against a brute-force sweep).

Conditions (margins are ``(available - required) / available``, > 0 holds):

* ``1_torque`` (eqs. 4.14-4.16, A = I): worst base torque over t, axes and sub-missions
  against the strongest table 4.4 wheel that fits the form factor (none fits 3U / 6U:
  infeasible at any duration);
* ``2_power`` (table 4.5): worst sub-task's mean mechanical power plus the thruster's
  max power (table 4.6), with the thruster that needs least;
* ``3_fuel`` (eq. 4.17, DR_01): thruster wet mass + mission fuel within
  ``max_base_mass - base_mass``, with the thruster that needs least;
* ``all``: every *enabled* condition at once, with one wheel and one thruster that satisfy
  them together (what picks the base).

A condition that the limit T -> infinity cannot satisfy (no wheel; thruster power alone above
the panels'; base + thruster wet mass above DR_01) is ``infeasible`` without simulation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from warp_spacebot.design import RobotDesign
from warp_spacebot.tadah.components import (
    FORM_FACTOR_POWER,
    REACTION_WHEELS,
    THRUSTERS,
    form_factor_units,
)

__all__ = [
    "CONDITIONS",
    "SCALING_EXPONENTS",
    "LAW_TOLERANCE",
    "Limits",
    "Evaluation",
    "MinimumDuration",
    "FormFactorDurations",
    "form_factor_limits",
    "margins",
    "DurationSearch",
    "power_law_fit",
]

#: Base conditions of table 4.3 (keys as in
#: :class:`~warp_spacebot.tadah.spacecraft.FormFactorCheck`) and ``"all"``, every enabled one
#: together.
CONDITIONS = ("1_torque", "2_power", "3_fuel", "all")

#: Exponent p of ``required ~ T^-p`` for an exactly time-scaled quintic (used only to guess
#: the next try while growing a bracket): torque 2, mechanical power 3, fuel 1.
SCALING_EXPONENTS = {"1_torque": 2.0, "2_power": 3.0, "3_fuel": 1.0, "all": 2.0}

_G_UNSTABLE = -50.0  # log-margin given to an unstable run (brentq needs finite values)


@dataclass(frozen=True)
class Limits:
    """What a form factor offers (tables 3.4, 4.4-4.6, DR_01).

    Attributes:
        form_factor: Table 3.4 name; base_mass: [kg] (mid-range).
        wheel_torque: Max torque of the strongest table 4.4 wheel that fits [N m] (0: none).
        wheel: Its name, or None.
        power_available: Table 4.5 orbit-average power [W].
        mass_budget: ``max_base_mass - base_mass``, for thruster wet mass + fuel [kg].

    """

    form_factor: str
    base_mass: float
    wheel_torque: float
    wheel: str | None
    power_available: float
    mass_budget: float


def form_factor_limits(form_factor: str, cfg) -> Limits:
    """:class:`Limits` of ``form_factor`` at its mid-range mass."""
    base = RobotDesign.from_form_factor(form_factor)
    units = form_factor_units(form_factor)
    wheels = [
        w
        for w in REACTION_WHEELS
        if w.max_torque is not None and w.required_u is not None and w.required_u <= units
    ]
    best = max(wheels, key=lambda w: w.max_torque, default=None)
    return Limits(
        form_factor,
        base.base_mass,
        best.max_torque if best else 0.0,
        best.name if best else None,
        FORM_FACTOR_POWER[form_factor],
        cfg.max_base_mass - base.base_mass,
    )


def _frac(available: float, required: float) -> float:
    if available <= 0:
        return -math.inf
    return (available - required) / available


def margins(lim: Limits, ev_loads: dict, stable: bool, cfg) -> dict:
    """Fractional margins of every condition from one form factor's loads at one duration.

    Args:
        lim: The form factor's :class:`Limits`.
        ev_loads: ``torque``, ``impulse``, ``power`` (S,) arrays [N m, N s, W] and ``fires``
            (S,) bool, one entry per sub-mission.
        stable: Every sub-mission simulated without blowing up.
        cfg: The run config (enabled conditions).

    Returns:
        ``{condition: margin}`` for :data:`CONDITIONS` (``-inf`` when unstable), plus
        ``"thruster"``: the thruster of ``"all"`` (or the lightest).

    """
    if not stable:
        out = {c: -math.inf for c in CONDITIONS}
        out["thruster"] = None
        return out
    torque = float(np.max(ev_loads["torque"]))
    m_torque = _frac(lim.wheel_torque, torque)
    per_th = []
    for th in THRUSTERS:
        p_req = float(np.max(ev_loads["power"] + np.where(ev_loads["fires"], th.max_power, 0.0)))
        f_req = th.wet_mass + float(np.sum(ev_loads["impulse"])) / th.isp
        per_th.append((th, _frac(lim.power_available, p_req), _frac(lim.mass_budget, f_req), f_req))
    m_power = max(p for _, p, _, _ in per_th)
    m_fuel = max(f for _, _, f, _ in per_th)
    on = {"1_torque": cfg.check_torque, "2_power": cfg.check_power, "3_fuel": cfg.check_fuel}

    def joint(p, f):
        vals = [v for v, k in ((p, "2_power"), (f, "3_fuel")) if on[k]]
        return min(vals) if vals else math.inf

    best = max(per_th, key=lambda t: (joint(t[1], t[2]), -t[3]))
    m_all = min([m_torque] if on["1_torque"] else [math.inf])
    m_all = min(m_all, joint(best[1], best[2]))
    return {
        "1_torque": m_torque,
        "2_power": m_power,
        "3_fuel": m_fuel,
        "all": m_all,
        "thruster": best[0].name,
    }


def _log_margin(frac: float) -> float:
    """``log(available / required)`` from a fractional margin (monotone; -50 if unstable)."""
    if frac == math.inf:
        return 50.0
    if not math.isfinite(frac):
        return _G_UNSTABLE
    return max(_G_UNSTABLE, -math.log(max(1.0 - frac, 1e-300)))


@dataclass
class Evaluation:
    """One simulated duration of one form factor (all its sub-missions).

    Attributes:
        duration: Simulated duration [s] (whole steps); steps: step count.
        stable: Every sub-mission stayed finite.
        torque, impulse, power: (S,) worst wheel torque [N m], impulse [N s], mean
            mechanical power [W] per sub-mission; fires: (S,) bool.
        margins: :func:`margins` of this evaluation.
        joint_power_peak: (S,) max_t sum_j |tau_j theta_dot_j| [W];
        wheel_torque_l1: (S,) max_t of |tau_x| + |tau_y| + |tau_z| [N m] (electrical power,
            :func:`~warp_spacebot.tadah.spacecraft.electrical_power`).

    """

    duration: float
    steps: int
    stable: bool
    torque: np.ndarray
    impulse: np.ndarray
    power: np.ndarray
    fires: np.ndarray
    margins: dict
    joint_power_peak: np.ndarray | None = None
    wheel_torque_l1: np.ndarray | None = None

    def loads(self) -> dict:
        """Return the load arrays as :func:`margins` and the base checks take them."""
        return {
            "torque": self.torque,
            "impulse": self.impulse,
            "arm_power": self.power,
            "power": self.power,
            "fires": self.fires,
            "joint_power_peak": self.joint_power_peak,
            "wheel_torque_l1": self.wheel_torque_l1,
        }


@dataclass
class MinimumDuration:
    """The minimum duration of one condition on one form factor.

    Attributes:
        status: ``"found"``; ``"holds_at_min"`` (holds at ``duration_search_min``, the
            minimum is at most that); ``"beyond_search"`` (fails at
            ``duration_search_max``); ``"infeasible"`` (no duration can satisfy it).
        duration: ``T_pass`` [s]: simulated, holds (inf unless found / holds_at_min).
        bracket: ``(T_fail, T_pass)`` [s] (``T_fail`` None when holds_at_min).
        reason: Why not found, or "".
        predicted: What the scaling law (p of :data:`SCALING_EXPONENTS`) predicts from the
            run at the arm stage's duration ``cfg.duration`` (the thesis's 200 steps) [s], or
            None when that run was unstable.

    """

    status: str
    duration: float = math.inf
    bracket: tuple = (None, None)
    reason: str = ""
    predicted: float | None = None

    @property
    def feasible(self) -> bool:
        """A finite minimum duration was found (or it holds at the search minimum)."""
        return self.status in ("found", "holds_at_min")

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {
            "status": self.status,
            "duration_s": self.duration,
            "bracket_s": list(self.bracket),
            "reason": self.reason,
            "predicted_by_scaling_law_s": self.predicted,
        }


@dataclass
class FormFactorDurations:
    """Minimum durations of one form factor.

    Attributes:
        limits: :class:`Limits`; minima: condition -> :class:`MinimumDuration`;
        evaluations: every simulated duration, sorted; fit: :func:`power_law_fit` of the
        worst wheel torque against duration.

    """

    limits: Limits
    minima: dict
    evaluations: list
    fit: dict = field(default_factory=dict)

    @property
    def form_factor(self) -> str:
        """Table 3.4 name."""
        return self.limits.form_factor

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {
            "form_factor": self.form_factor,
            "limits": self.limits.__dict__,
            "minima": {k: v.to_dict() for k, v in self.minima.items()},
            "evaluations": [
                {
                    "duration_s": e.duration,
                    "stable": e.stable,
                    "torque_Nm": float(np.max(e.torque)) if e.stable else None,
                    "max_power_W": float(np.max(e.power)) if e.stable else None,
                    "impulse_Ns": float(np.sum(e.impulse)) if e.stable else None,
                    "margins": {k: v for k, v in e.margins.items()},
                }
                for e in self.evaluations
            ],
            "torque_fit": self.fit,
        }


#: Tolerance of "the 1/T^2 law holds": relative deviation from the law [-].
LAW_TOLERANCE = 0.02


def power_law_fit(durations, values, tol: float = LAW_TOLERANCE) -> dict:
    """How well ``v ~ 1/T^2`` holds for simulated (T, v) points (finite, positive ones).

    Returns:
        ``deviation``: per point (sorted by T) ``v T^2 / (v_ref T_ref^2) - 1`` with the
        longest duration as reference; ``holds_from_s``: the shortest simulated T from which
        on every point is within ``tol`` of the law; ``exponent`` and ``r2`` of the
        least-squares fit ``log v = a + p log T`` over those points (None when fewer than
        two); ``exponent_all`` over every point; ``max_rel_dev``: the largest |deviation|;
        ``durations_s``.

    """
    T = np.asarray(durations, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(T) & np.isfinite(v) & (T > 0) & (v > 0)
    order = np.argsort(T[ok])
    T, v = T[ok][order], v[ok][order]
    out = {
        "durations_s": T.tolist(),
        "deviation": [],
        "holds_from_s": None,
        "exponent": None,
        "r2": None,
        "exponent_all": None,
        "max_rel_dev": None,
        "tolerance": tol,
    }
    if len(T) < 2:
        return out
    dev = v * T**2 / (v[-1] * T[-1] ** 2) - 1.0
    out["deviation"] = dev.tolist()
    out["max_rel_dev"] = float(np.abs(dev).max())
    bad = np.nonzero(np.abs(dev) > tol)[0]
    first = 0 if len(bad) == 0 else int(bad[-1]) + 1
    out["holds_from_s"] = float(T[first]) if first < len(T) else None

    def fit(x, y):
        A = np.stack([np.ones_like(x), x], 1)
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        resid = y - A @ coef
        ss = float(((y - y.mean()) ** 2).sum())
        return float(coef[1]), (1.0 - float((resid**2).sum()) / ss if ss > 0 else 1.0)

    out["exponent_all"] = fit(np.log(T), np.log(v))[0]
    if len(T) - first >= 2:
        out["exponent"], out["r2"] = fit(np.log(T[first:]), np.log(v[first:]))
    return out


class DurationSearch:
    """Simulated minimum durations of every form factor for one arm and mission.

    Args:
        links: (Nm,) arm link lengths [m].
        cases: The mission's sub-missions (:func:`~warp_spacebot.tadah.arm.mission_cases`).
        cfg: The run config.
        progress: Optional ``progress(simulated_robot_steps)`` callback (cumulative).

    """

    def __init__(self, links, cases, cfg, progress=None):
        self.links = np.asarray(links, dtype=np.float64)
        self.cases = list(cases)
        self.cfg = cfg
        self.progress = progress
        self.limits = {f: form_factor_limits(f, cfg) for f in cfg.form_factors}
        self.cache: dict[str, dict[int, Evaluation]] = {f: {} for f in cfg.form_factors}
        self.launches = 0
        self.robot_steps = 0

    # ------------------------------------------------------------------ simulation
    def _designs(self, form_factor: str) -> list:
        from warp_spacebot.tadah.arm import case_design

        base = RobotDesign.from_form_factor(form_factor)
        return [case_design(base, self.links, c) for c in self.cases]

    def simulate(self, pairs) -> None:
        """Simulate ``(form_factor, duration)`` pairs not cached yet, all in one launch."""
        from warp_spacebot.tadah.rollout import steps_for, tracked_runs

        todo, seen = [], set()
        for f, T in pairs:
            n = steps_for(T, self.cfg.dt)
            if n not in self.cache[f] and (f, n) not in seen:
                todo.append((f, n))
                seen.add((f, n))
        if not todo:
            return
        S = len(self.cases)
        designs, start, final, durations = [], [], [], []
        for f, n in todo:
            designs += self._designs(f)
            start += [c.start for c in self.cases]
            final += [c.final for c in self.cases]
            durations += [n * self.cfg.dt] * S
        run = tracked_runs(
            designs, np.stack(start), np.stack(final), durations, self.cfg.dt, self.cfg.pid
        )
        self.launches += run.launches
        self.robot_steps += int(run.steps.sum())
        torque, impulse = run["torque"].numpy(), run["impulse"].numpy()
        power, fmax = run["power"].numpy(), run["max_force"].numpy()
        jpp, wl1 = run["joint_power_peak"].numpy(), run["wheel_torque_l1_peak"].numpy()
        bad = run.nonfinite.numpy()
        for i, (f, n) in enumerate(todo):
            sl = slice(i * S, (i + 1) * S)
            stable = not bool(bad[sl].any())
            loads = {
                "torque": torque[sl],
                "impulse": impulse[sl],
                "power": power[sl],
                "fires": fmax[sl] > 0,
            }
            self.cache[f][n] = Evaluation(
                n * self.cfg.dt,
                n,
                stable,
                torque[sl],
                impulse[sl],
                power[sl],
                fmax[sl] > 0,
                margins(self.limits[f], loads, stable, self.cfg),
                jpp[sl],
                wl1[sl],
            )
        if self.progress:
            self.progress(self.robot_steps)

    def evaluation(self, form_factor: str, duration: float) -> Evaluation:
        """Return the (cached) evaluation of ``form_factor`` at ``duration`` [s]."""
        from warp_spacebot.tadah.rollout import steps_for

        self.simulate([(form_factor, duration)])
        return self.cache[form_factor][steps_for(duration, self.cfg.dt)]

    # ------------------------------------------------------------------ search
    def infeasible_reason(self, form_factor: str, condition: str) -> str:
        """Why no duration can satisfy ``condition`` on ``form_factor``, or ""."""
        lim, cfg = self.limits[form_factor], self.cfg
        p_min = min(t.max_power for t in THRUSTERS)
        w_min = min(t.wet_mass for t in THRUSTERS)
        # condition -> (checked, fails at every duration, why)
        why = {
            "1_torque": (
                cfg.check_torque,
                lim.wheel_torque <= 0,
                f"no table 4.4 wheel fits {form_factor}",
            ),
            "2_power": (
                cfg.check_power,
                p_min >= lim.power_available,
                f"the least thruster power ({p_min} W) alone reaches the "
                f"{lim.power_available} W of {form_factor} (table 4.5)",
            ),
            "3_fuel": (
                cfg.check_fuel,
                w_min >= lim.mass_budget,
                f"base {lim.base_mass} kg + lightest thruster {w_min} kg already reach DR_01 "
                f"{cfg.max_base_mass} kg",
            ),
        }
        if condition in why:
            _, fails, reason = why[condition]
            return reason if fails else ""
        reasons = [reason for on, fails, reason in why.values() if on and fails]
        if (
            not reasons
            and cfg.check_power
            and cfg.check_fuel
            and not any(
                t.max_power < lim.power_available and t.wet_mass < lim.mass_budget
                for t in THRUSTERS
            )
        ):
            reasons.append("no thruster meets conditions 2 and 3 together")
        return "; ".join(reasons)

    def _points(self, form_factor: str, condition: str):
        pts = sorted((e.duration, e.margins[condition]) for e in self.cache[form_factor].values())
        passing = [T for T, m in pts if m >= 0]
        t_pass = min(passing) if passing else None
        failing = [T for T, m in pts if m < 0 and (t_pass is None or T < t_pass)]
        return pts, (max(failing) if failing else None), t_pass

    def _predict(self, form_factor: str, condition: str, duration: float) -> float:
        """Next try above a failing ``duration``: the scaling law's guess, at least x1.25."""
        e = self.evaluation(form_factor, duration)
        m = e.margins[condition]
        if not math.isfinite(m):
            return 2.0 * duration
        guess = duration * math.exp(-_log_margin(m) / SCALING_EXPONENTS[condition]) * 1.02
        return min(max(guess, 1.25 * duration), 50.0 * duration)

    def minimum(self, form_factor: str, condition: str) -> MinimumDuration:
        """Find the minimum duration of ``condition`` on ``form_factor`` (module docstring)."""
        from scipy.optimize import brentq

        cfg = self.cfg
        reason = self.infeasible_reason(form_factor, condition)
        if reason:
            return MinimumDuration("infeasible", reason=reason)
        lo, hi = cfg.duration_search_min, cfg.search_max
        _, t_fail, t_pass = self._points(form_factor, condition)
        while t_pass is None:  # grow upwards from the longest failing try
            last = (
                max(e.duration for e in self.cache[form_factor].values())
                if self.cache[form_factor]
                else lo
            )
            if last >= hi - 1e-9:
                return MinimumDuration(
                    "beyond_search",
                    bracket=(last, None),
                    reason=(f"fails at the longest searched duration {hi:g} s"),
                )
            self.simulate([(form_factor, min(hi, self._predict(form_factor, condition, last)))])
            _, t_fail, t_pass = self._points(form_factor, condition)
        while t_fail is None:  # grow downwards from the shortest passing try
            if t_pass <= lo + 1e-9:
                return MinimumDuration(
                    "holds_at_min",
                    t_pass,
                    (None, t_pass),
                    (f"holds at the shortest searched duration {lo:g} s"),
                )
            self.simulate([(form_factor, max(lo, t_pass / 2.0))])
            _, t_fail, t_pass = self._points(form_factor, condition)
        if t_pass / t_fail - 1.0 > cfg.duration_rtol:

            def g(x):
                return _log_margin(self.evaluation(form_factor, math.exp(x)).margins[condition])

            try:
                brentq(
                    g,
                    math.log(t_fail),
                    math.log(t_pass),
                    xtol=0.25 * math.log1p(cfg.duration_rtol),
                    rtol=1e-12,
                    maxiter=60,
                )
            except ValueError:  # pragma: no cover - the bracket holds a sign change by build
                pass
            _, t_fail, t_pass = self._points(form_factor, condition)
            for _ in range(20):  # close what Brent's last steps left open (bisection)
                if t_pass / t_fail - 1.0 <= cfg.duration_rtol or t_pass - t_fail <= 1.5 * cfg.dt:
                    break
                self.simulate([(form_factor, math.sqrt(t_fail * t_pass))])
                _, t_fail, t_pass = self._points(form_factor, condition)
        return MinimumDuration("found", t_pass, (t_fail, t_pass))

    def run(self) -> dict:
        """Sweep, then every condition's minimum on every form factor.

        Returns:
            ``{form_factor: FormFactorDurations}`` in table 3.4 order.

        """
        cfg = self.cfg
        sweep = sorted({*cfg.duration_sweep, cfg.duration})
        self.simulate([(f, T) for T in sweep for f in cfg.form_factors])
        out = {}
        for f in cfg.form_factors:
            minima = {}
            for c in ("all", "1_torque", "2_power", "3_fuel"):
                minima[c] = self.minimum(f, c)
            ref = self.evaluation(f, cfg.duration)  # the arm stage's (the thesis's) duration
            for c, mn in minima.items():
                if ref.stable and math.isfinite(ref.margins[c]) and mn.status != "infeasible":
                    mn.predicted = ref.duration * math.exp(
                        -_log_margin(ref.margins[c]) / SCALING_EXPONENTS[c]
                    )
            evs = sorted(self.cache[f].values(), key=lambda e: e.duration)
            fit = power_law_fit(
                [e.duration for e in evs if e.stable],
                [float(np.max(e.torque)) for e in evs if e.stable],
            )
            fit["reference_s"] = ref.duration
            fit["deviation_at_reference"] = None
            for T, dev in zip(fit["durations_s"], fit["deviation"], strict=True):
                if abs(T - ref.duration) < 1e-9:
                    fit["deviation_at_reference"] = dev
            out[f] = FormFactorDurations(
                self.limits[f], {c: minima[c] for c in CONDITIONS}, evs, fit
            )
        return out
