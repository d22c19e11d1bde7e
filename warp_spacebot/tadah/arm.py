"""Ta-DAH arm optimisation (thesis sec. 4.3.1, 4.4.1): batched evaluation, coarse grid,
Nelder-Mead refinement.

**Batched evaluation.** :func:`evaluate_arms` simulates M arm designs x S sub-missions as one
:class:`~warp_spacebot.sim.SpaceRobotSim` of M*S envs (env ``m * S + s`` is design m on
sub-mission s, holding that sub-mission's payload and following its table 3.3 trajectory): every
step is one launch set over all M*S envs (:mod:`warp_spacebot.tadah.pid`). The objectives are
summed over the sub-missions (sec. 4.4.3), then normalised (eq. 4.12) and weighted (eq. 4.13).

**Grid** (sec. 4.4.1). Link 2 is fixed at ``min(grid_max, max_reach / (Nm - 2))`` (the
"maximum reach divided by the number of links": the Nm - 2 links with a length, since l_1 = 0
and l_Nm = 0; this reproduces table 4.7's 0.3 m for 5 joints and 0.25 m for 6), links
3..Nm-1 run over ``grid_min..grid_max`` in ``grid_step``. Grid points violating PR_03 or DR_02
are not simulated (cost +inf). The grid's objective maxima are the normalisers of eq. 4.12 for
the whole run, so Nelder-Mead costs compare with grid costs.

**Nelder-Mead** (scipy) refines links 2..Nm-1 from the best grid point; infeasible points
(PR_03 reach >= max_reach, DR_02 arm mass >= max_arm_mass, a negative length, an unstable
simulation) get the penalty ``PENALTY + violation``. Scipy keeps the best vertex, and the start
is a vertex, so the result is never worse than the grid start.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import torch

from warp_spacebot.design import RobotDesign
from warp_spacebot.tadah import objectives as obj
from warp_spacebot.tadah.pid import pid_gains, track

__all__ = ["PENALTY", "SubMissionCase", "ArmEvaluation", "ArmResult", "mission_cases",
           "link_grid", "free_links", "full_links", "arm_constraints", "evaluate_arms",
           "optimise_arm"]

#: Cost given to infeasible Nelder-Mead points (plus the size of the violation).
PENALTY = 1.0e3


@dataclass(frozen=True)
class SubMissionCase:
    """One sub-mission as the simulator needs it.

    Attributes:
        name: Sub-mission label.
        task: Table 3.3 task name.
        payload_kind: Payload name (``"none"``, ``"bp_module"``, ...).
        payload_mass: [kg]; payload_size: (3,) box [m].
        q_des: (T+1, nq) reference; u_des: (T+1, nv) reference velocities.

    """

    name: str
    task: str
    payload_kind: str
    payload_mass: float
    payload_size: tuple[float, float, float]
    q_des: np.ndarray
    u_des: np.ndarray


def mission_cases(mission: str, nm: int, duration: float, dt: float) -> list[SubMissionCase]:
    """The sub-missions of ``mission`` for an ``nm``-joint arm (table 3.3 trajectories)."""
    from warp_spacebot.missions import get_mission, task_trajectory

    out = []
    for sub in get_mission(mission).sub_missions:
        spec = sub.payload_spec()
        tr = task_trajectory(sub.task, nm, duration=duration, dt=dt)
        out.append(SubMissionCase(sub.name, sub.task.value, spec.kind, float(spec.mass),
                                  tuple(float(x) for x in spec.box_size), tr.q, tr.u))
    return out


def link_grid(nm: int, cfg) -> np.ndarray:
    """Grid of full link vectors (M, Nm) [m] of sec. 4.4.1 (module docstring)."""
    l2 = min(cfg.grid_max, cfg.max_reach / (nm - 2))
    n = int(math.floor((cfg.grid_max - cfg.grid_min) / cfg.grid_step + 1e-9)) + 1
    values = cfg.grid_min + cfg.grid_step * np.arange(n)
    rows = [full_links([l2, *combo]) for combo in itertools.product(values, repeat=nm - 3)]
    return np.round(np.asarray(rows), 12)


def full_links(free) -> np.ndarray:
    """Free links (l_2..l_{Nm-1}) -> full vector (0, l_2, .., l_{Nm-1}, 0) (fig. 4.2, table 4.7)."""
    return np.concatenate([[0.0], np.asarray(free, dtype=np.float64), [0.0]])


def free_links(links) -> np.ndarray:
    """Full link vector -> free links l_2..l_{Nm-1}."""
    return np.asarray(links, dtype=np.float64)[1:-1]


def arm_constraints(links, cfg, base: RobotDesign | None = None) -> dict:
    """PR_03 and DR_02 of one full link vector: values, limits and the total violation."""
    links = np.asarray(links, dtype=np.float64)
    ref = base or RobotDesign.from_form_factor(cfg.arm_form_factor)
    mass = ref.replace(link_lengths=tuple(np.clip(links, 0.0, None))).arm_mass
    r = float(links.sum())
    violation = max(0.0, r - cfg.max_reach) + max(0.0, mass - cfg.max_arm_mass) \
        + float(np.clip(-links, 0.0, None).sum())
    return {"reach_m": r, "arm_mass_kg": mass, "feasible": bool(
        r < cfg.max_reach and mass < cfg.max_arm_mass and (links >= 0).all()),
        "violation": violation}


@dataclass
class ArmEvaluation:
    """Objectives of M arm designs over S sub-missions.

    Attributes:
        links: (M, Nm) link lengths [m].
        F: (M, 5) objectives summed over sub-missions (NaN: a failed simulation).
        F_sub: (M, S, 5) per sub-mission.
        launches: Kernel launches of the batched run; batch_size: envs per launch (M*S).

    """

    links: np.ndarray
    F: torch.Tensor
    F_sub: torch.Tensor
    launches: int
    batch_size: int


def _design(base: RobotDesign, links, case: SubMissionCase) -> RobotDesign:
    d = base.replace(link_lengths=tuple(float(x) for x in links))
    return d.with_payload(case.payload_mass, case.payload_size) if case.payload_mass > 0 else d


def evaluate_arms(links, cases: list[SubMissionCase], cfg, base: RobotDesign | None = None,
                  progress=None) -> ArmEvaluation:
    """Simulate every design on every sub-mission in one batched run; objectives F1-F5.

    Args:
        links: (M, Nm) link vectors [m].
        cases: The S sub-missions (:func:`mission_cases`).
        cfg: A :class:`~warp_spacebot.tadah.config.TadahConfig`.
        base: The base design (default: ``cfg.arm_form_factor`` at mid-range mass).
        progress: Optional ``progress(steps_done)`` callback.

    """
    from warp_spacebot.sim import SpaceRobotSim

    links = np.atleast_2d(np.asarray(links, dtype=np.float64))
    base = base or RobotDesign.from_form_factor(cfg.arm_form_factor)
    M, S = links.shape[0], len(cases)
    designs = [_design(base, links[m], c) for m in range(M) for c in cases]
    sim = SpaceRobotSim(designs, dt=cfg.dt, dtype="float64")
    q_des = torch.as_tensor(np.stack([c.q_des for c in cases], 1)).repeat(1, M, 1)
    u_des = torch.as_tensor(np.stack([c.u_des for c in cases], 1)).repeat(1, M, 1)
    gains = pid_gains(sim.num_envs, sim.nv, cfg.arm_mode, cfg.pid)
    res = track(sim, q_des, u_des, gains, mode=cfg.arm_mode,
                scale_by_inertia=cfg.pid.scale_by_inertia, progress=progress)
    F1 = obj.reach(torch.as_tensor(links)).repeat_interleave(S)
    F2 = obj.manipulability(obj.arm_jacobian(sim, res.q[-1]))
    F3 = obj.end_effector_error(res.ee_pos, res.ee_pos_des)
    F4, F5 = obj.coupling_objectives(res.tau)
    F_env = torch.stack([F1, F2, F3, F4, F5], dim=1)
    F_env[res.nonfinite] = math.nan
    F_sub = F_env.reshape(M, S, 5)
    return ArmEvaluation(links, F_sub.sum(1), F_sub, res.launches, res.batch_size)


@dataclass
class ArmResult:
    """Outcome of the arm stage for one joint count.

    Attributes:
        nm: Joint count.
        grid_links: (M, Nm) grid; grid_F: (M, 5); grid_cost: (M,) eq. 4.13 (+inf infeasible).
        f_max: (5,) eq. 4.12 normalisers (the grid's maxima).
        pre_links: (Nm,) best grid point; pre_cost: its cost.
        final_links: (Nm,) after Nelder-Mead; final_cost; final_F: (5,) raw objectives.
        nm_history: Costs of every Nelder-Mead evaluation, in order.
        nm_message: scipy's message.
        grid_launches, grid_batch_size: the batched grid run's launch count and env count.
        constraints: PR_03 / DR_02 check of the final arm.

    """

    nm: int
    grid_links: np.ndarray
    grid_F: np.ndarray
    grid_cost: np.ndarray
    f_max: np.ndarray
    pre_links: np.ndarray
    pre_cost: float
    final_links: np.ndarray
    final_cost: float
    final_F: np.ndarray
    nm_history: list = field(default_factory=list)
    nm_message: str = ""
    grid_launches: int = 0
    grid_batch_size: int = 0
    constraints: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready summary (table 4.7 row)."""
        return {
            "nm": self.nm, "pre_links_m": self.pre_links.tolist(), "pre_cost": self.pre_cost,
            "pre_reach_m": float(self.pre_links.sum()),
            "final_links_m": self.final_links.tolist(), "final_cost": self.final_cost,
            "final_reach_m": float(self.final_links.sum()),
            "final_objectives": dict(zip(obj.OBJECTIVE_NAMES, self.final_F.tolist(), strict=True)),
            "normalisers_f_max": dict(zip(obj.OBJECTIVE_NAMES, self.f_max.tolist(), strict=True)),
            "grid": {"links_m": self.grid_links.tolist(), "cost": self.grid_cost.tolist(),
                     "launches": self.grid_launches, "batch_size": self.grid_batch_size},
            "nelder_mead": {"evaluations": len(self.nm_history), "history": self.nm_history,
                            "message": self.nm_message},
            "constraints": self.constraints,
        }


def optimise_arm(nm: int, cases: list[SubMissionCase], cfg, progress=None) -> ArmResult:
    """Grid (one batched simulation) then Nelder-Mead from the best grid point.

    Args:
        nm: Joint count.
        cases: The mission's sub-missions (:func:`mission_cases`).
        cfg: The run config.
        progress: Optional ``progress(stage, steps_done)`` callback.

    Raises:
        RuntimeError: No grid point is feasible and stable (message says why).

    """
    from scipy.optimize import minimize

    base = RobotDesign.from_form_factor(cfg.arm_form_factor)
    grid = link_grid(nm, cfg)
    feasible = np.array([arm_constraints(g, cfg, base)["feasible"] for g in grid])
    cost = np.full(len(grid), math.inf)
    F = np.full((len(grid), 5), math.nan)
    launches = batch = 0
    if feasible.any():
        ev = evaluate_arms(grid[feasible], cases, cfg, base,
                           progress=(lambda k: progress("grid", k)) if progress else None)
        F[feasible] = ev.F.numpy()
        launches, batch = ev.launches, ev.batch_size
    Fb, f_max = obj.normalise(torch.as_tensor(F[feasible]))
    cost[feasible] = obj.cost(Fb, cfg.weights).numpy()
    if not np.isfinite(cost).any():
        raise RuntimeError(f"no grid point of the {nm}-joint arm is feasible (PR_03 reach < "
                           f"{cfg.max_reach} m, DR_02 arm mass < {cfg.max_arm_mass} kg) and "
                           "stable under the PID")
    best = int(np.argmin(cost))
    pre_links, pre_cost = grid[best], float(cost[best])
    history: list[float] = []
    cache: dict[tuple, tuple[float, np.ndarray]] = {}

    def f(x):
        links = full_links(x)
        key = tuple(np.round(links, 12))
        if key in cache:
            return cache[key][0]
        con = arm_constraints(links, cfg, base)
        if not con["feasible"]:
            val, Fx = PENALTY + con["violation"], np.full(5, math.nan)
        else:
            Fx = evaluate_arms(links[None], cases, cfg, base).F[0]
            c = float(obj.cost(obj.normalise(Fx[None], f_max)[0], cfg.weights)[0])
            val = c if math.isfinite(c) else PENALTY
            Fx = Fx.numpy()
        cache[key] = (val, Fx)
        history.append(val)
        if progress:
            progress("nelder_mead", len(history))
        return val

    message = "skipped (nm_maxfev = 0)"
    final_links, final_cost = pre_links, pre_cost
    if cfg.nm_maxfev > 0:
        x0 = free_links(pre_links)
        res = minimize(f, x0, method="Nelder-Mead",
                       bounds=[(0.0, cfg.max_reach)] * len(x0),
                       options={"maxfev": cfg.nm_maxfev, "xatol": cfg.nm_xatol,
                                "fatol": cfg.nm_fatol, "initial_simplex": _simplex(x0, cfg)})
        message = str(res.message)
        if float(res.fun) <= pre_cost:
            final_links, final_cost = full_links(res.x), float(res.fun)
    key = tuple(np.round(final_links, 12))
    final_F = cache[key][1] if key in cache else F[best]
    return ArmResult(nm, grid, F, cost, f_max.numpy(), pre_links, pre_cost, final_links,
                     final_cost, np.asarray(final_F), history, message, launches, batch,
                     arm_constraints(final_links, cfg, base))


def _simplex(x0: np.ndarray, cfg) -> np.ndarray:
    """Initial simplex: x0 plus one grid half-step along each free link."""
    h = 0.5 * cfg.grid_step
    pts = [x0] + [x0 + h * np.eye(len(x0))[i] for i in range(len(x0))]
    return np.asarray(pts)
