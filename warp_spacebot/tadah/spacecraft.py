"""Ta-DAH spacecraft base sizing (sec. 4.3.2, eqs. 4.14-4.17); coupling sweeps (figs. 4.6, 4.7).

The trajectory duration is a design output of the base stage.

The chosen arm is mounted on every candidate form factor (table 3.4, smallest first, base mass
mid-range) and flown through every sub-mission in free-flying mode. The loads fall with the
trajectory duration, so the base stage answers two questions (:mod:`.duration`): how fast can
each form factor fly the mission (the minimum duration of each condition, by simulation), and
which is the smallest form factor that can fly it within the mission time budget
``max_duration``. That one is chosen; the chosen duration is its minimum duration ``T_pass``
(simulated, holds; ``T_pass / T_fail - 1 <= duration_rtol``). The checks below are then made
for every form factor at the chosen duration (at ``max_duration`` when none is feasible).

* **Condition 1** (zero deviation, eqs. 4.14-4.16): with one wheel per axis (``A = I``) the
  wheel torque needed is the base torque itself, ``h^R = (tau_alpha, tau_beta, tau_gamma)``;
  its worst magnitude over time, axes and sub-missions must not exceed the max torque of a
  table 4.4 wheel that fits the form factor (``required_u <= U``). The weakest sufficient
  wheel is chosen. A sub-mission whose simulation went unstable fails the condition.
* **Condition 2** (power, table 4.5): required power of a sub-task = mean over time of the
  joints' mechanical power ``sum_j |tau_j theta_dot_j|`` plus the wheels' ``|tau_b . w_b|``,
  plus the chosen thruster's max power (table 4.6) when it fires (ours: the thesis does not
  give its power model). Every sub-task must stay within the form factor's orbit-average
  power. Reported always; enforced only with ``check_power`` (the thesis had to drop it).
* **Condition 3** (fuel, eq. 4.17): ``m_f = dt sum_t sum_c |F_c| / I_sp`` per sub-task (the
  integral form of ``t sum_c tau_c / I_sp``), summed over the mission. Table 4.6 gives no tank
  size, so the budget comes from DR_01 (ours): base mass + thruster wet mass + fuel must stay
  <= ``max_base_mass`` (100 kg). The thruster is the lightest (wet mass + fuel) among those
  meeting the enabled conditions 2 and 3 (the lightest of all when none does).

When no form factor is feasible within the budget the result says, per form factor, which
condition fails and how long it would need (no exception), and names the fastest base.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from warp_spacebot.design import FORM_FACTORS, RobotDesign
from warp_spacebot.tadah.components import (
    FORM_FACTOR_POWER,
    REACTION_WHEELS,
    THRUSTERS,
    form_factor_units,
)

__all__ = [
    "FormFactorCheck",
    "BaseResult",
    "base_requirements",
    "check_form_factor",
    "size_base",
    "select_form_factor",
    "random_cases",
    "coupling_sweep",
    "mount_offset",
]


@dataclass
class FormFactorCheck:
    """Conditions 1-3 for one form factor at one duration.

    Attributes:
        form_factor: Table 3.4 name.
        stable: Every sub-mission simulated without blowing up.
        torque_required: Worst wheel torque needed [N m] (inf when unstable).
        wheel: Chosen wheel name, or None.
        power_required: Per sub-task required power [W]; power_available: table 4.5 [W].
        fuel_per_subtask: Per sub-task fuel with the chosen thruster [kg].
        fuel_total: Mission fuel [kg]; thruster: chosen thruster name, or None.
        conditions: ``{"1_torque": bool, "2_power": bool, "3_fuel": bool}``.
        enabled: Which conditions count.
        failed: Human-readable reasons of the failed enabled conditions.
        margins: ``{condition: (available - required) / available}`` with the chosen wheel
            (the strongest that fits when none suffices) and thruster [-].
        duration: Trajectory duration of the check [s] (None: not recorded).

    """

    form_factor: str
    stable: bool
    torque_required: float
    wheel: str | None
    power_required: list
    power_available: float
    fuel_per_subtask: list
    fuel_total: float
    thruster: str | None
    conditions: dict
    enabled: dict
    failed: list = field(default_factory=list)
    margins: dict = field(default_factory=dict)
    duration: float | None = None
    power_electrical: list | None = None
    power_model: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """All enabled conditions hold."""
        return all(self.conditions[k] for k, on in self.enabled.items() if on)


@dataclass
class BaseResult:
    """Outcome of the base stage.

    Attributes:
        checks: One :class:`FormFactorCheck` per form factor, smallest first, at
            ``check_duration``.
        chosen: The winning check, or None when no form factor satisfies the enabled
            conditions within the budget (then ``message`` says so).
        sub_missions: Sub-mission names (columns of table 4.8).
        message: Why none was chosen, or "".
        launches, batch_size: kernel launches of the base stage; envs of the checks' run.
        duration: The chosen duration [s] (None when none was chosen).
        check_duration: Duration of ``checks`` [s].
        budget: ``max_duration`` [s].
        durations: ``{form_factor: FormFactorDurations}`` (:mod:`.duration`).
        fastest: ``(form_factor, minimum duration [s])`` of the fastest feasible base, or
            None.
        robot_steps: Robot-steps simulated by the duration search.

    """

    checks: list
    chosen: FormFactorCheck | None
    sub_missions: list
    message: str = ""
    launches: int = 0
    batch_size: int = 0
    duration: float | None = None
    check_duration: float | None = None
    budget: float | None = None
    durations: dict = field(default_factory=dict)
    fastest: tuple | None = None
    robot_steps: int = 0

    def to_dict(self) -> dict:
        """JSON-ready summary."""
        import dataclasses

        return {
            "chosen": None
            if self.chosen is None
            else {
                "form_factor": self.chosen.form_factor,
                "wheel": self.chosen.wheel,
                "thruster": self.chosen.thruster,
                "duration_s": self.duration,
                "margins": self.chosen.margins,
            },
            "message": self.message,
            "sub_missions": self.sub_missions,
            "launches": self.launches,
            "batch_size": self.batch_size,
            "budget_s": self.budget,
            "check_duration_s": self.check_duration,
            "fastest": None
            if self.fastest is None
            else {"form_factor": self.fastest[0], "duration_s": self.fastest[1]},
            "robot_steps": self.robot_steps,
            "durations": {k: v.to_dict() for k, v in self.durations.items()},
            "checks": [{**dataclasses.asdict(c), "passed": c.passed} for c in self.checks],
        }


def base_requirements(tau, u, dt: float) -> dict:
    """Per-env base requirements of a free-flying run.

    Args:
        tau: (T, N, nv) applied generalized forces [N, N m].
        u: (T+1, N, nv) velocities [m/s, rad/s].
        dt: Step [s].

    Returns:
        ``torque`` (N,) worst wheel torque [N m] (eq. 4.16, A = I); ``impulse`` (N,)
        ``dt sum_t sum_c |F_c|`` [N s]; ``arm_power`` (N,) mean joint + wheel mechanical
        power [W]; ``fires`` (N,) bool, the thruster fires at all.

    """
    tau = torch.as_tensor(tau, dtype=torch.float64)
    u = torch.as_tensor(u, dtype=torch.float64)[:-1]
    torque = tau[:, :, 3:6].abs().amax(dim=(0, 2))
    impulse = dt * tau[:, :, :3].abs().sum(dim=(0, 2))
    power = (
        (tau[:, :, 6:] * u[:, :, 6:]).abs().sum(-1) + (tau[:, :, 3:6] * u[:, :, 3:6]).sum(-1).abs()
    ).mean(0)
    return {
        "torque": torque,
        "impulse": impulse,
        "arm_power": power,
        "fires": tau[:, :, :3].abs().amax(dim=(0, 2)) > 0,
        "joint_power_peak": (tau[:, :, 6:] * u[:, :, 6:]).abs().sum(-1).amax(0),
        "wheel_torque_l1": tau[:, :, 3:6].abs().sum(-1).amax(0),
    }


def electrical_power(req: dict, wheel, thruster, fires) -> tuple[np.ndarray | None, dict]:
    """Electrical power per sub-task [W] (table 4.8 form) and the model's assumptions.

    ``P = max_t sum_j |tau_j theta_dot_j| + omega_max * max_t sum_axes |tau_axis| + P_thr``:
    the joint motors' peak mechanical power, each reaction wheel delivering its axis's torque
    at the wheel's max speed from table 4.4 (a wheel motor's electrical power is torque x
    speed; at max speed, the worst case), and the thruster's max power (table 4.6) when it
    fires. Motor efficiencies 1 (the thesis gives no motor efficiencies, nor joint motor
    data): a lower bound on the motors' draw at those loads, an upper bound on the peak of the
    sum (peaks of the terms added). None where the loads lack the peak columns.
    """
    jp, wl1 = req.get("joint_power_peak"), req.get("wheel_torque_l1")
    missing = [v is None or np.asarray(v).dtype == object for v in (jp, wl1)]
    if any(missing) or wheel is None or wheel.max_speed_rpm is None:
        return None, {}
    omega = wheel.max_speed_rpm * 2.0 * math.pi / 60.0
    jp, wl1 = np.asarray(jp, dtype=float), np.asarray(wl1, dtype=float)
    p_thr = np.where(np.asarray(fires), thruster.max_power, 0.0)
    model = {
        "wheel": wheel.name,
        "wheel_speed_rad_s": omega,
        "thruster": thruster.name,
        "joint_power_peak_W": jp.tolist(),
        "wheel_power_W": (omega * wl1).tolist(),
        "thruster_power_W": p_thr.tolist(),
        "efficiency": 1.0,
    }
    return jp + omega * wl1 + p_thr, model


def _frac(available: float, required: float) -> float:
    return (available - required) / available if available > 0 else -math.inf


def check_form_factor(
    form_factor: str,
    base_mass: float,
    req: dict,
    stable: bool,
    cfg,
    sub_names: list,
    duration: float | None = None,
) -> FormFactorCheck:
    """Check conditions 1-3 of one form factor from its per-sub-mission requirements.

    ``req`` holds (S,) arrays ``torque``, ``impulse``, ``arm_power``, ``fires`` (module
    docstring); ``duration`` [s] is recorded on the check.
    """
    units = form_factor_units(form_factor)
    as_np = {k: np.asarray(v.numpy() if hasattr(v, "numpy") else v) for k, v in req.items()}
    torque = float(as_np["torque"].max()) if stable else math.inf
    wheels = [
        w
        for w in REACTION_WHEELS
        if w.max_torque is not None and w.required_u is not None and w.required_u <= units
    ]
    ok_wheels = sorted((w for w in wheels if w.max_torque >= torque), key=lambda w: w.max_torque)
    wheel = ok_wheels[0].name if ok_wheels else None
    best_wheel = (
        ok_wheels[0].max_torque if ok_wheels else max((w.max_torque for w in wheels), default=0.0)
    )
    impulse = as_np["impulse"] if stable else np.full(len(sub_names), math.inf)
    fires = as_np["fires"]
    available = FORM_FACTOR_POWER[form_factor]
    options = []
    for th in THRUSTERS:
        fuel = impulse / th.isp
        mass = th.wet_mass + float(fuel.sum())
        power = (
            (as_np["arm_power"] + np.where(fires, th.max_power, 0.0))
            if stable
            else np.full(len(sub_names), math.inf)
        )
        ok_fuel = stable and base_mass + mass <= cfg.max_base_mass
        ok_power = stable and float(power.max()) <= available
        meets = (ok_fuel or not cfg.check_fuel) and (ok_power or not cfg.check_power)
        options.append((not meets, mass, th, fuel, power, ok_fuel, ok_power))
    options.sort(key=lambda o: (o[0], o[1]))
    _, total, th, fuel, power, fuel_ok, power_ok = options[0]
    conditions = {
        "1_torque": bool(stable and wheel is not None),
        "2_power": bool(power_ok),
        "3_fuel": bool(fuel_ok),
    }
    enabled = {"1_torque": cfg.check_torque, "2_power": cfg.check_power, "3_fuel": cfg.check_fuel}
    margins = {
        "1_torque": _frac(best_wheel, torque) if stable else -math.inf,
        "2_power": _frac(available, float(power.max())) if stable else -math.inf,
        "3_fuel": _frac(cfg.max_base_mass - base_mass, total) if stable else -math.inf,
    }
    failed = []
    if not stable:
        failed.append("unstable: the PID could not hold the base on its trajectory")
    if enabled["1_torque"] and not conditions["1_torque"] and stable:
        best = max((w.max_torque for w in wheels), default=0.0)
        failed.append(
            f"condition 1: needs {torque * 1e3:.1f} mN m, the strongest wheel that "
            f"fits {form_factor} gives {best * 1e3:.1f} mN m (table 4.4)"
        )
    if enabled["2_power"] and not conditions["2_power"] and stable:
        failed.append(
            f"condition 2: needs {float(power.max()):.1f} W, {form_factor} gives "
            f"{available} W (table 4.5)"
        )
    if enabled["3_fuel"] and not conditions["3_fuel"] and stable:
        failed.append(
            f"condition 3: base {base_mass:.1f} kg + {th.name} {total:.2f} kg "
            f"(wet mass + fuel) > DR_01 {cfg.max_base_mass} kg"
        )
    by_name = {w.name: w for w in wheels}
    power_wheel = by_name.get(wheel) or max(wheels, key=lambda w: w.max_torque, default=None)
    p_el, p_model = electrical_power(as_np, power_wheel, th, fires) if stable else (None, {})
    return FormFactorCheck(
        form_factor,
        bool(stable),
        torque,
        wheel,
        power.tolist(),
        available,
        fuel.tolist(),
        float(fuel.sum()),
        th.name,
        conditions,
        enabled,
        failed,
        margins,
        duration,
        None if p_el is None else p_el.tolist(),
        p_model,
    )


def size_base(links, cases, cfg, progress=None) -> BaseResult:
    """Minimum durations of every form factor, then the smallest base within the budget.

    Args:
        links: (Nm,) arm link lengths [m].
        cases: The mission's sub-missions.
        cfg: The run config (``form_factors``, ``max_duration``, the duration search).
        progress: Optional ``progress(simulated_robot_steps)`` callback (cumulative).

    """
    from warp_spacebot.tadah.duration import DurationSearch

    search = DurationSearch(links, cases, cfg, progress)
    durations = search.run()
    names = [c.name for c in cases]
    feasible = {f: d.minima["all"] for f, d in durations.items() if d.minima["all"].feasible}
    within = [
        f
        for f in cfg.form_factors
        if f in feasible and feasible[f].duration <= cfg.max_duration + 1e-9
    ]
    fastest = min(feasible.items(), key=lambda kv: kv[1].duration) if feasible else None
    fastest = None if fastest is None else (fastest[0], fastest[1].duration)
    chosen_ff = within[0] if within else None
    T = feasible[chosen_ff].duration if chosen_ff else cfg.max_duration
    search.simulate([(f, T) for f in cfg.form_factors])
    checks = []
    for f in cfg.form_factors:
        ev = search.evaluation(f, T)
        checks.append(
            check_form_factor(
                f, FORM_FACTORS[f].default_mass, ev.loads(), ev.stable, cfg, names, ev.duration
            )
        )
    chosen = next((c for c in checks if c.form_factor == chosen_ff), None)
    if chosen is not None and not chosen.passed:  # pragma: no cover - the search verified it
        raise RuntimeError(f"{chosen_ff} failed at its own minimum duration {T} s")
    msg = "" if chosen else _no_base_message(durations, cfg, fastest)
    return BaseResult(
        checks,
        chosen,
        names,
        msg,
        search.launches,
        len(cfg.form_factors) * len(cases),
        T if chosen else None,
        checks[0].duration,
        cfg.max_duration,
        durations,
        fastest,
        search.robot_steps,
    )


def _no_base_message(durations: dict, cfg, fastest) -> str:
    parts = []
    for f, d in durations.items():
        m = d.minima["all"]
        if m.status == "infeasible":
            parts.append(f"{f}: infeasible at any duration ({m.reason})")
        elif m.status == "beyond_search":
            parts.append(f"{f}: {m.reason}")
        else:
            binding = [
                c
                for c in ("1_torque", "2_power", "3_fuel")
                if d.minima[c].feasible and d.minima[c].duration >= m.duration - 1e-9
            ]
            parts.append(
                f"{f}: needs {m.duration:.1f} s ("
                + (", ".join(f"condition {c[0]}" for c in binding) or "all conditions")
                + ")"
            )
    tail = (
        f"; fastest feasible base: {fastest[0]} at {fastest[1]:.1f} s"
        if fastest
        else "; no form factor is feasible at any searched duration"
    )
    return (
        f"no form factor satisfies the enabled conditions within max_duration = "
        f"{cfg.max_duration:g} s: " + "; ".join(parts) + tail
    )


def select_form_factor(checks: list) -> tuple:
    """Return the first (smallest) passing check and "", or None and the reasons.

    The message names the failed conditions of every form factor.
    """
    chosen = next((c for c in checks if c.passed), None)
    msg = (
        ""
        if chosen
        else (
            "no form factor satisfies the enabled conditions: "
            + "; ".join(f"{c.form_factor}: {', '.join(c.failed) or 'failed'}" for c in checks)
        )
    )
    return chosen, msg


def random_cases(nm: int, cfg) -> list:
    """Return ``cfg.random_trajectories`` random arm motions (figs. 4.6, 4.7).

    Quintics from the zero pose to uniform random joint angles in
    +-``random_joint_range_deg``, base reference still, no payload; seeded by ``cfg.seed``.
    """
    from warp_spacebot.tadah.arm import SubMissionCase

    rng = np.random.default_rng(cfg.seed)
    out = []
    for k in range(cfg.random_trajectories):
        final = np.zeros(6 + nm)
        final[6:] = np.radians(
            rng.uniform(-cfg.random_joint_range_deg, cfg.random_joint_range_deg, nm)
        )
        out.append(
            SubMissionCase(
                f"random_{k}", "random", "none", 0.0, (0.0, 0.0, 0.0), np.zeros(6 + nm), final
            )
        )
    return out


def mount_offset(form_factor: str, mount: str) -> tuple[float, float, float]:
    """:attr:`RobotDesign.mount_offset` of a fig. 4.6 mount (``config.MOUNTS``) [m]."""
    from warp_spacebot.tadah.config import MOUNTS

    if mount not in MOUNTS:
        raise ValueError(f"mount={mount!r} is not allowed: choose from {list(MOUNTS)}")
    dx = FORM_FACTORS[form_factor].dims[0]
    return (0.0, 0.0, 0.0) if mount == "face_centre" else (-0.5 * dx, 0.0, 0.0)


def coupling_sweep(links, cfg, mount: str = "face_centre", progress=None) -> dict:
    """Figs. 4.6 and 4.7: form factors x random trajectories, one launch per base mode.

    Args:
        links: (Nm,) arm [m] (the pipeline passes ``cfg.sweep_links``, sec. 4.4.2's arm).
        cfg: The run config (``form_factors``, ``random_trajectories``, ``duration``).
        mount: ``"face_centre"`` or ``"base_com"`` (:func:`mount_offset`).
        progress: Optional ``progress(modes_done)`` callback (1, then 2).

    Returns:
        ``form_factors``, ``mount``, ``links_m``; free-floating ``max_attitude_deviation_deg`` and
        ``max_translation_deviation_m`` (F, R); free-flying ``max_control_torque_Nm`` and
        ``max_control_force_N`` (F, R); ``stable`` per mode (F, R) bool.

    """
    from warp_spacebot.tadah.arm import case_design
    from warp_spacebot.tadah.rollout import tracked_runs

    links = np.asarray(links, dtype=np.float64)
    nm = len(links)
    cases = random_cases(nm, cfg)
    ffs = list(cfg.form_factors)
    F, R = len(ffs), len(cases)
    designs = [
        case_design(RobotDesign.from_form_factor(f, mount_offset=mount_offset(f, mount)), links, c)
        for f in ffs
        for c in cases
    ]
    start = np.tile(np.stack([c.start for c in cases]), (F, 1))
    final = np.tile(np.stack([c.final for c in cases]), (F, 1))
    out = {"form_factors": ffs, "mount": mount, "links_m": links.tolist()}
    for k, mode in enumerate(("free_floating", "free_flying")):
        run = tracked_runs(designs, start, final, cfg.duration, cfg.dt, cfg.pid, mode=mode)
        if mode == "free_floating":
            att = np.degrees(run["base_attitude_error"].numpy())
            out["max_attitude_deviation_deg"] = att.reshape(F, R).tolist()
            out["max_translation_deviation_m"] = (
                run["base_position_error"].numpy().reshape(F, R).tolist()
            )
        else:
            out["max_control_torque_Nm"] = run["max_torque_norm"].numpy().reshape(F, R).tolist()
            out["max_control_force_N"] = run["max_force"].numpy().reshape(F, R).tolist()
        out[f"stable_{mode}"] = (~run.nonfinite).numpy().reshape(F, R).tolist()
        if progress:
            progress(k + 1)
    return out
