"""Ta-DAH base sizing (thesis sec. 4.3.2, table 4.3, eqs. 4.14-4.17) and the coupling sweeps
of figs. 4.6 / 4.7.

The chosen arm is mounted on every candidate form factor (table 3.4, smallest first, base mass
mid-range) and run through every sub-mission in free-flying mode, all form factors x
sub-missions in one batched simulation. Per form factor:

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
  <= ``max_base_mass`` (100 kg). The thruster with the least wet mass + fuel is chosen.

The smallest form factor meeting the enabled conditions wins; when none does, the result says
which condition failed for each form factor (no exception).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from warp_spacebot.design import RobotDesign
from warp_spacebot.tadah.components import (
    FORM_FACTOR_POWER,
    REACTION_WHEELS,
    THRUSTERS,
    form_factor_units,
)
from warp_spacebot.tadah.pid import pid_gains, track

__all__ = ["FormFactorCheck", "BaseResult", "base_requirements", "check_form_factor",
           "size_base", "select_form_factor", "random_cases", "coupling_sweep"]


@dataclass
class FormFactorCheck:
    """Conditions 1-3 for one form factor.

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

    @property
    def passed(self) -> bool:
        """All enabled conditions hold."""
        return all(self.conditions[k] for k, on in self.enabled.items() if on)


@dataclass
class BaseResult:
    """Outcome of the base stage.

    Attributes:
        checks: One :class:`FormFactorCheck` per form factor, smallest first.
        chosen: The winning check, or None when no form factor satisfies the enabled
            conditions (then ``message`` says so).
        sub_missions: Sub-mission names (columns of table 4.8).
        launches, batch_size: the batched run's launch count and env count.

    """

    checks: list
    chosen: FormFactorCheck | None
    sub_missions: list
    message: str = ""
    launches: int = 0
    batch_size: int = 0

    def to_dict(self) -> dict:
        """JSON-ready summary."""
        import dataclasses

        return {"chosen": None if self.chosen is None else {
                    "form_factor": self.chosen.form_factor, "wheel": self.chosen.wheel,
                    "thruster": self.chosen.thruster},
                "message": self.message, "sub_missions": self.sub_missions,
                "launches": self.launches, "batch_size": self.batch_size,
                "checks": [{**dataclasses.asdict(c), "passed": c.passed} for c in self.checks]}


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
    power = ((tau[:, :, 6:] * u[:, :, 6:]).abs().sum(-1)
             + (tau[:, :, 3:6] * u[:, :, 3:6]).sum(-1).abs()).mean(0)
    return {"torque": torque, "impulse": impulse, "arm_power": power,
            "fires": tau[:, :, :3].abs().amax(dim=(0, 2)) > 0}


def check_form_factor(form_factor: str, base_mass: float, req: dict, stable: bool, cfg,
                      sub_names: list) -> FormFactorCheck:
    """Conditions 1-3 of one form factor from its per-sub-mission requirements (S,) arrays."""
    units = form_factor_units(form_factor)
    torque = float(req["torque"].max()) if stable else math.inf
    wheels = [w for w in REACTION_WHEELS if w.max_torque is not None
              and w.required_u is not None and w.required_u <= units]
    ok_wheels = sorted((w for w in wheels if w.max_torque >= torque), key=lambda w: w.max_torque)
    wheel = ok_wheels[0].name if ok_wheels else None
    impulse = req["impulse"].numpy() if stable else np.full(len(sub_names), math.inf)
    options = []
    for th in THRUSTERS:
        fuel = impulse / th.isp
        options.append((th.wet_mass + float(fuel.sum()), th, fuel))
    options.sort(key=lambda o: o[0])
    total, th, fuel = options[0]
    fuel_ok = stable and base_mass + total <= cfg.max_base_mass
    fires = req["fires"].numpy()
    power = (req["arm_power"].numpy() + np.where(fires, th.max_power, 0.0)).tolist() if stable \
        else [math.inf] * len(sub_names)
    available = FORM_FACTOR_POWER[form_factor]
    conditions = {"1_torque": bool(stable and wheel is not None),
                  "2_power": bool(stable and max(power) <= available),
                  "3_fuel": bool(fuel_ok)}
    enabled = {"1_torque": cfg.check_torque, "2_power": cfg.check_power, "3_fuel": cfg.check_fuel}
    failed = []
    if not stable:
        failed.append("unstable: the PID could not hold the base on its trajectory")
    if enabled["1_torque"] and not conditions["1_torque"] and stable:
        best = max((w.max_torque for w in wheels), default=0.0)
        failed.append(f"condition 1: needs {torque * 1e3:.1f} mN m, the strongest wheel that "
                      f"fits {form_factor} gives {best * 1e3:.1f} mN m (table 4.4)")
    if enabled["2_power"] and not conditions["2_power"] and stable:
        failed.append(f"condition 2: needs {max(power):.1f} W, {form_factor} gives "
                      f"{available} W (table 4.5)")
    if enabled["3_fuel"] and not conditions["3_fuel"] and stable:
        failed.append(f"condition 3: base {base_mass:.1f} kg + {th.name} {total:.2f} kg "
                      f"(wet mass + fuel) > DR_01 {cfg.max_base_mass} kg")
    return FormFactorCheck(form_factor, bool(stable), torque, wheel, power, available,
                           fuel.tolist(), float(fuel.sum()), th.name, conditions, enabled,
                           failed)


def size_base(links, cases, cfg, progress=None) -> BaseResult:
    """Smallest form factor meeting the enabled conditions for the arm ``links`` (Nm,) [m].

    All ``cfg.form_factors`` x sub-missions run as one batched free-flying simulation.
    """
    from warp_spacebot.sim import SpaceRobotSim
    from warp_spacebot.tadah.arm import _design

    ffs = list(cfg.form_factors)
    S = len(cases)
    bases = [RobotDesign.from_form_factor(f) for f in ffs]
    designs = [_design(b, links, c) for b in bases for c in cases]
    sim = SpaceRobotSim(designs, dt=cfg.dt, dtype="float64")
    q_des = torch.as_tensor(np.stack([c.q_des for c in cases], 1)).repeat(1, len(ffs), 1)
    u_des = torch.as_tensor(np.stack([c.u_des for c in cases], 1)).repeat(1, len(ffs), 1)
    res = track(sim, q_des, u_des, pid_gains(sim.num_envs, sim.nv, "free_flying", cfg.pid),
                mode="free_flying", scale_by_inertia=cfg.pid.scale_by_inertia,
                progress=progress)
    req = base_requirements(res.tau, res.u, cfg.dt)
    names = [c.name for c in cases]
    checks = []
    for i, (f, b) in enumerate(zip(ffs, bases, strict=True)):
        sl = slice(i * S, (i + 1) * S)
        stable = not bool(res.nonfinite[sl].any())
        checks.append(check_form_factor(f, b.base_mass, {k: v[sl] for k, v in req.items()},
                                        stable, cfg, names))
    chosen, msg = select_form_factor(checks)
    return BaseResult(checks, chosen, names, msg, res.launches, res.batch_size)


def select_form_factor(checks: list) -> tuple:
    """The first (smallest) passing check and an empty message, or None and a message naming
    the failed conditions of every form factor.
    """
    chosen = next((c for c in checks if c.passed), None)
    msg = "" if chosen else ("no form factor satisfies the enabled conditions: "
                             + "; ".join(f"{c.form_factor}: {', '.join(c.failed) or 'failed'}"
                                         for c in checks))
    return chosen, msg


def random_cases(nm: int, cfg) -> list:
    """``cfg.random_trajectories`` random arm motions (figs. 4.6, 4.7): quintic from the zero
    pose to uniform random joint angles in +-``random_joint_range_deg``, base reference still,
    no payload; seeded by ``cfg.seed``.
    """
    from warp_spacebot.missions import quintic_trajectory
    from warp_spacebot.tadah.arm import SubMissionCase

    rng = np.random.default_rng(cfg.seed)
    out = []
    for k in range(cfg.random_trajectories):
        final = np.zeros(6 + nm)
        final[6:] = np.radians(rng.uniform(-cfg.random_joint_range_deg,
                                           cfg.random_joint_range_deg, nm))
        tr = quintic_trajectory(np.zeros(6 + nm), final, duration=cfg.duration, dt=cfg.dt)
        out.append(SubMissionCase(f"random_{k}", "random", "none", 0.0, (0.0, 0.0, 0.0),
                                  tr.q, tr.u))
    return out


def coupling_sweep(links, nm: int, cfg, progress=None) -> dict:
    """Figs. 4.6 and 4.7: form factors x random trajectories, one batched run per mode.

    Returns:
        ``form_factors``; free-floating ``max_attitude_deviation_deg`` and
        ``max_translation_deviation_m`` (F, R); free-flying ``max_control_torque_Nm`` and
        ``max_control_force_N`` (F, R); ``stable`` per mode (F, R) bool.

    """
    from warp_spacebot.sim import SpaceRobotSim
    from warp_spacebot.tadah.arm import _design

    cases = random_cases(nm, cfg)
    ffs = list(cfg.form_factors)
    F, R = len(ffs), len(cases)
    designs = [_design(RobotDesign.from_form_factor(f), links, c) for f in ffs for c in cases]
    q_des = torch.as_tensor(np.stack([c.q_des for c in cases], 1)).repeat(1, F, 1)
    u_des = torch.as_tensor(np.stack([c.u_des for c in cases], 1)).repeat(1, F, 1)
    out = {"form_factors": ffs}
    for mode in ("free_floating", "free_flying"):
        sim = SpaceRobotSim(designs, dt=cfg.dt, dtype="float64")
        res = track(sim, q_des, u_des, pid_gains(sim.num_envs, sim.nv, mode, cfg.pid),
                    mode=mode, scale_by_inertia=cfg.pid.scale_by_inertia, progress=progress)
        q, tau = res.q, res.tau
        if mode == "free_floating":
            att = 2 * torch.acos(q[:, :, 6].abs().clamp(max=1.0))
            out["max_attitude_deviation_deg"] = torch.rad2deg(att.amax(0)).reshape(F, R).tolist()
            dev = (q[:, :, :3] - q[0:1, :, :3]).norm(dim=-1).amax(0)
            out["max_translation_deviation_m"] = dev.reshape(F, R).tolist()
        else:
            torque = tau[:, :, 3:6].norm(dim=-1).amax(0)
            force = tau[:, :, :3].norm(dim=-1).amax(0)
            out["max_control_torque_Nm"] = torque.reshape(F, R).tolist()
            out["max_control_force_N"] = force.reshape(F, R).tolist()
        out[f"stable_{mode}"] = (~res.nonfinite).reshape(F, R).tolist()
    return out
