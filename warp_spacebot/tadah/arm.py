"""Ta-DAH arm optimisation (thesis sec. 4.3.1, 4.4.1): batched evaluation, grid, Nelder-Mead.

The coarse grid is refined by Nelder-Mead around the best grid point.

**Batched evaluation.** :func:`evaluate_arms` simulates M arm designs x S sub-missions as one
batch of M*S envs (env ``m * S + s`` is design m on sub-mission s, holding that sub-mission's
payload and following its table 3.3 trajectory), free-flying (FR_02, or ``arm_mode``) in
**one** kernel launch (:func:`warp_spacebot.tadah.rollout.tracked_runs`). The objectives are
summed over the sub-missions (sec. 4.4.3), then normalised (eq. 4.12) and weighted
(eq. 4.13).

**Grid** (sec. 4.4.1). Link 2 is fixed at ``min(grid_max, max_reach / (Nm - 2))`` (the
"maximum reach divided by the number of links": the Nm - 2 links with a length, since l_1 = 0
and l_Nm = 0; this reproduces table 4.7's 0.3 m for 5 joints and 0.25 m for 6), links
3..Nm-1 run over ``grid_min..grid_max`` in ``grid_step``. The default ``grid_min`` is 0.05 m,
not the 0.1 m that sec. 4.4.1 quotes for its exploratory grid (fig. 4.4): table 4.7's 'Pre'
rows (the grid optima) hold l4 = 0.05 m, which a 0.1-0.3 m grid cannot produce. Grid points
violating PR_03 or DR_02 are not simulated (cost +inf). The grid's objective maxima are the
normalisers of eq. 4.12 for the joint count, so Nelder-Mead costs compare with grid costs.

**Nelder-Mead** (scipy) refines links 2..Nm-1 from the best grid point to a true minimum
of eq. 4.13: by default (``nm_radius = 0``) bounded only by ``l >= 0`` (scipy's bounds) and
by PR_03 and DR_02 (penalties), so it stops where the cost stops falling, not on a box. With
every reading of :data:`~warp_spacebot.tadah.objectives.OBJECTIVES` that minimum lies on a
constraint: the normalised readings walk to the PR_03 reach bound (their cost falls with
reach, :mod:`~warp_spacebot.tadah.analysis`), the raw one to zero-length links. Table 4.7's
'Final' links all lie within 0.015 m (0.3 grid steps) of their 'Pre' values, which only a
local refinement gives: ``nm_radius > 0`` keeps each free link within that many grid steps
of its grid value (0.3 reproduces the thesis's step sizes; the report says which links end on
the box). Infeasible points (PR_03 reach >=
max_reach, DR_02 arm mass >= max_arm_mass, an unstable simulation) get the penalty
``PENALTY + 10 |grid cost| + violation`` (above every feasible cost, raw objectives too). Scipy
keeps the best vertex, and the start is a vertex, so the result is never worse than the grid
start.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import torch

from warp_spacebot.design import RobotDesign
from warp_spacebot.tadah import objectives as obj

__all__ = [
    "PENALTY",
    "SubMissionCase",
    "ArmEvaluation",
    "GridResult",
    "ArmResult",
    "mission_cases",
    "case_design",
    "link_grid",
    "free_links",
    "full_links",
    "arm_constraints",
    "evaluate_arms",
    "grid_search",
    "refine_arm",
    "optimise_arm",
    "refinement_bounds",
]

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
        start: (6 + Nm,) start pose, thesis coordinates (eq. 3.3) [m, rad].
        final: (6 + Nm,) final pose, same layout.

    """

    name: str
    task: str
    payload_kind: str
    payload_mass: float
    payload_size: tuple[float, float, float]
    start: np.ndarray
    final: np.ndarray

    def trajectory(self, duration: float, dt: float):
        """Return the quintic reference (:func:`warp_spacebot.missions.quintic_trajectory`)."""
        from warp_spacebot.missions import quintic_trajectory

        return quintic_trajectory(self.start, self.final, duration=duration, dt=dt)


def mission_cases(mission: str, nm: int) -> list[SubMissionCase]:
    """Return the sub-missions of ``mission`` for an ``nm``-joint arm (table 3.3 poses)."""
    from warp_spacebot.missions import get_mission, table_3_3_poses

    out = []
    for sub in get_mission(mission).sub_missions:
        spec = sub.payload_spec()
        start, final = table_3_3_poses(sub.task, nm)
        out.append(
            SubMissionCase(
                sub.name,
                sub.task.value,
                spec.kind,
                float(spec.mass),
                tuple(float(x) for x in spec.box_size),
                start,
                final,
            )
        )
    return out


def case_design(base: RobotDesign, links, case: SubMissionCase) -> RobotDesign:
    """Return ``base`` with the arm ``links`` (Nm,) [m] holding ``case``'s payload."""
    d = base.replace(link_lengths=tuple(float(x) for x in links))
    return d.with_payload(case.payload_mass, case.payload_size) if case.payload_mass > 0 else d


def link_grid(nm: int, cfg) -> np.ndarray:
    """Grid of full link vectors (M, Nm) [m] of sec. 4.4.1 (module docstring)."""
    l2 = min(cfg.grid_max, cfg.max_reach / (nm - 2))
    n = int(math.floor((cfg.grid_max - cfg.grid_min) / cfg.grid_step + 1e-9)) + 1
    values = cfg.grid_min + cfg.grid_step * np.arange(n)
    rows = [full_links([l2, *combo]) for combo in itertools.product(values, repeat=nm - 3)]
    return np.round(np.asarray(rows), 12)


def full_links(free) -> np.ndarray:
    """Map free links (l_2..l_{Nm-1}) to (0, l_2, .., l_{Nm-1}, 0) (fig. 4.2, table 4.7)."""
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
    violation = (
        max(0.0, r - cfg.max_reach)
        + max(0.0, mass - cfg.max_arm_mass)
        + float(np.clip(-links, 0.0, None).sum())
    )
    return {
        "reach_m": r,
        "arm_mass_kg": mass,
        "feasible": bool(r < cfg.max_reach and mass < cfg.max_arm_mass and (links >= 0).all()),
        "violation": violation,
    }


@dataclass
class ArmEvaluation:
    """Objectives of M arm designs over S sub-missions.

    Attributes:
        links: (M, Nm) link lengths [m].
        F: (M, 5) objectives summed over sub-missions (NaN: a failed simulation).
        F_sub: (M, S, 5) per sub-mission.
        launches: Kernel launches of the batched run; batch_size: envs per launch (M*S).
        joint_error: (M, S) worst joint tracking error [rad] (NaN: unstable).
        peaks_sub: (M, S, 2) the largest sample of F4's and F5's sums (NaN: unstable).

    """

    links: np.ndarray
    F: torch.Tensor
    F_sub: torch.Tensor
    launches: int
    batch_size: int
    joint_error: np.ndarray | None = None
    peaks_sub: np.ndarray | None = None


def evaluate_arms(
    links,
    cases: list[SubMissionCase],
    cfg,
    base: RobotDesign | None = None,
    duration: float | None = None,
) -> ArmEvaluation:
    """Simulate every design on every sub-mission in one batched run; objectives F1-F5.

    Args:
        links: (M, Nm) link vectors [m].
        cases: The S sub-missions (:func:`mission_cases`).
        cfg: A :class:`~warp_spacebot.tadah.config.TadahConfig`.
        base: The base design (default: ``cfg.arm_form_factor`` at mid-range mass).
        duration: Trajectory duration [s] (default ``cfg.duration``).

    """
    links = np.atleast_2d(np.asarray(links, dtype=np.float64))
    base = base or RobotDesign.from_form_factor(cfg.arm_form_factor)
    duration = cfg.duration if duration is None else float(duration)
    M, S = links.shape[0], len(cases)
    nm = links.shape[1]
    designs = [case_design(base, links[m], c) for m in range(M) for c in cases]
    start = np.tile(np.stack([c.start for c in cases]), (M, 1))
    final = np.tile(np.stack([c.final for c in cases]), (M, 1))
    from warp_spacebot.tadah.rollout import tracked_runs

    run = tracked_runs(
        designs, start, final, duration, cfg.dt, cfg.pid, mode=cfg.arm_mode, objectives=True
    )
    sim, q_final = run.sim, run.q_final.clone()
    qnorm = q_final[:, 3:7].norm(dim=1)
    bad = run.nonfinite | ~torch.isfinite(q_final).all(1) | ~((qnorm > 1e-6) & (qnorm < 1e6))
    if bad.any():
        # an unstable run's last state may hold a degenerate base quaternion: its F2 is NaN
        # anyway (below), so evaluate the Jacobian at the start pose instead of raising
        q_final[bad] = _start_state(start[bad.numpy()], sim.nq).to(q_final.dtype)
    F1 = obj.reach(torch.as_tensor(links)).repeat_interleave(S)
    if obj.OBJECTIVES[getattr(cfg, "objective", "max")][1] == "printed" and obj.arm_rank(nm) < 6:
        # eq. 4.5 as printed: sqrt(det(J J^T)) of a rank-deficient 6-row J is exactly 0
        F2 = torch.zeros(M * S, dtype=torch.float64)
    else:
        F2 = obj.manipulability(obj.arm_jacobian(sim, q_final), rank=obj.arm_rank(nm))
    F_env = torch.stack([F1, F2, run["F3_arm"], run["F4"], run["F5"]], dim=1)
    F_env[bad] = math.nan
    F_sub = F_env.reshape(M, S, 5)
    peaks = torch.stack([run["F4_peak"], run["F5_peak"]], dim=1)
    peaks[bad] = math.nan
    return ArmEvaluation(
        links,
        F_sub.sum(1),
        F_sub,
        run.launches,
        M * S,
        run["joint_error"].reshape(M, S).numpy(),
        peaks.reshape(M, S, 2).numpy(),
    )


def _start_state(poses: np.ndarray, nq: int) -> torch.Tensor:
    """Thesis poses (K, 6 + Nm) -> sim states (K, nq) (position, unit quaternion, joints)."""
    from warp_spacebot.missions.trajectories import pose_to_q

    return torch.as_tensor(np.stack([pose_to_q(p) for p in poses])[:, :nq], dtype=torch.float64)


@dataclass
class GridResult:
    """The coarse grid of one joint count (sec. 4.4.1).

    Attributes:
        nm: Joint count; links: (M, Nm) [m]; F: (M, 5) objectives (NaN: infeasible or
        unstable); F_sub: (M, S, 5); feasible: (M,) bool (PR_03, DR_02); f_max: (5,) the
        eq. 4.12 normalisers (max |F| over the feasible, stable points); cost: (M,) eq. 4.13
        (+inf: infeasible or unstable); launches, batch_size: of the batched run.

    """

    nm: int
    links: np.ndarray
    F: np.ndarray
    F_sub: np.ndarray
    feasible: np.ndarray
    f_max: np.ndarray
    cost: np.ndarray
    launches: int = 0
    batch_size: int = 0

    @property
    def best(self) -> int:
        """Index of the cheapest grid point."""
        return int(np.argmin(self.cost))


def grid_search(nm: int, cases: list[SubMissionCase], cfg) -> GridResult:
    """Evaluate the sec. 4.4.1 grid in one batched run; normalisers and costs.

    No feasible, stable grid point is not an error: every cost is +inf and the arm stage
    reports the joint count infeasible (:attr:`ArmResult.feasible`).
    """
    base = RobotDesign.from_form_factor(cfg.arm_form_factor)
    grid = link_grid(nm, cfg)
    feasible = np.array([arm_constraints(g, cfg, base)["feasible"] for g in grid])
    F = np.full((len(grid), 5), math.nan)
    F_sub = np.full((len(grid), len(cases), 5), math.nan)
    launches = batch = 0
    if feasible.any():
        ev = evaluate_arms(grid[feasible], cases, cfg, base)
        F[feasible], F_sub[feasible] = ev.F.numpy(), ev.F_sub.numpy()
        launches, batch = ev.launches, ev.batch_size
    f_max = obj.normalisers(F[feasible], cfg.objective)
    Fb, _ = obj.normalise(torch.as_tensor(F[feasible]), f_max)
    cost = np.full(len(grid), math.inf)
    cost[feasible] = obj.cost(Fb, cfg.weights).numpy()
    return GridResult(nm, grid, F, F_sub, feasible, f_max.numpy(), cost, launches, batch)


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
        nm_bounds: (Nm - 2, 2) bounds of the free links during the refinement [m].
        grid_launches, grid_batch_size: the batched grid run's launch count and env count.
        constraints: PR_03 / DR_02 check of the final arm.
        grid_F_sub: (M, S, 5) per sub-mission grid objectives.
        grid_unstable: Grid points (within PR_03 / DR_02) whose run went non-finite on some
            sub-mission: scored infeasible (cost +inf), reported.
        nm_unstable: Nelder-Mead evaluations that went non-finite (cost ``PENALTY``).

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
    nm_bounds: np.ndarray | None = None
    grid_launches: int = 0
    grid_batch_size: int = 0
    constraints: dict = field(default_factory=dict)
    grid_F_sub: np.ndarray | None = None
    grid_unstable: int = 0
    nm_unstable: int = 0

    @property
    def feasible(self) -> bool:
        """Some grid design was feasible (PR_03, DR_02) and stable: the arm has a cost."""
        return math.isfinite(self.final_cost)

    def on_refinement_bound(self) -> list[str]:
        """Names of the free links that ended on a bound of the refinement box."""
        if self.nm_bounds is None:
            return []
        x = free_links(self.final_links)
        return [
            f"l{i + 2}"
            for i, (v, (lo, hi)) in enumerate(zip(x, self.nm_bounds, strict=True))
            if min(abs(v - lo), abs(v - hi)) < 1e-6
        ]

    def to_dict(self) -> dict:
        """JSON-ready summary (table 4.7 row)."""
        return {
            "nm": self.nm,
            "pre_links_m": self.pre_links.tolist(),
            "pre_cost": self.pre_cost,
            "pre_reach_m": float(self.pre_links.sum()),
            "final_links_m": self.final_links.tolist(),
            "final_cost": self.final_cost,
            "final_reach_m": float(self.final_links.sum()),
            "final_objectives": dict(zip(obj.OBJECTIVE_NAMES, self.final_F.tolist(), strict=True)),
            "normalisers_f_max": dict(zip(obj.OBJECTIVE_NAMES, self.f_max.tolist(), strict=True)),
            "grid": {
                "links_m": self.grid_links.tolist(),
                "cost": self.grid_cost.tolist(),
                "launches": self.grid_launches,
                "batch_size": self.grid_batch_size,
                "unstable": self.grid_unstable,
            },
            "nelder_mead": {
                "evaluations": len(self.nm_history),
                "history": self.nm_history,
                "message": self.nm_message,
                "bounds_m": None if self.nm_bounds is None else self.nm_bounds.tolist(),
                "on_bound": self.on_refinement_bound(),
                "unstable": self.nm_unstable,
            },
            "constraints": self.constraints,
        }


def refinement_bounds(x0: np.ndarray, cfg) -> np.ndarray:
    """(K, 2) bounds of the K free links around the grid point ``x0`` (module docstring)."""
    x0 = np.asarray(x0, dtype=np.float64)
    if cfg.nm_radius <= 0:
        return np.array([[0.0, cfg.max_reach]] * len(x0))
    r = cfg.nm_radius * cfg.grid_step
    return np.stack([np.clip(x0 - r, 0.0, None), x0 + r], axis=1)


def refine_arm(grid: GridResult, cases: list[SubMissionCase], cfg, progress=None) -> ArmResult:
    """Nelder-Mead from the best grid point, normalised by the grid's maxima.

    Args:
        grid: The joint count's :class:`GridResult`.
        cases: The mission's sub-missions.
        cfg: The run config.
        progress: Optional ``progress(evaluations_done)`` callback.

    """
    from scipy.optimize import minimize

    nm = grid.nm
    base = RobotDesign.from_form_factor(cfg.arm_form_factor)
    best = grid.best
    pre_links, pre_cost = grid.links[best], float(grid.cost[best])
    f_max = torch.as_tensor(grid.f_max)
    history: list[float] = []
    unstable = [0]
    # above every feasible cost of the run (raw objectives reach 1e5): PENALTY + 10 |start|
    penalty = PENALTY + 10.0 * abs(pre_cost) if math.isfinite(pre_cost) else PENALTY
    cache: dict[tuple, tuple[float, np.ndarray]] = {}

    def f(x):
        links = full_links(x)
        key = tuple(np.round(links, 12))
        if key in cache:
            return cache[key][0]
        con = arm_constraints(links, cfg, base)
        if not con["feasible"]:
            val, Fx = penalty + con["violation"], np.full(5, math.nan)
        else:
            Fx = evaluate_arms(links[None], cases, cfg, base).F[0]
            c = float(obj.cost(obj.normalise(Fx[None], f_max)[0], cfg.weights)[0])
            val = c if math.isfinite(c) else penalty
            unstable[0] += not math.isfinite(c)
            Fx = Fx.numpy()
        cache[key] = (val, Fx)
        history.append(val)
        if progress:
            progress(len(history))
        return val

    message = "skipped (nm_maxfev = 0)"
    final_links, final_cost = pre_links, pre_cost
    x0 = free_links(pre_links)
    bounds = refinement_bounds(x0, cfg)
    if not math.isfinite(pre_cost):
        message = (
            f"skipped: no grid design of the {nm}-joint arm is feasible (PR_03 reach < "
            f"{cfg.max_reach} m, DR_02 arm mass < {cfg.max_arm_mass} kg) and stable under "
            "the PID: the joint count is infeasible"
        )
    elif cfg.nm_maxfev > 0:
        res = minimize(
            f,
            x0,
            method="Nelder-Mead",
            bounds=[tuple(b) for b in bounds],
            options={
                "maxfev": cfg.nm_maxfev,
                "xatol": cfg.nm_xatol,
                "fatol": cfg.nm_fatol,
                "initial_simplex": _simplex(x0, cfg),
            },
        )
        message = str(res.message)
        if float(res.fun) <= pre_cost:
            final_links, final_cost = full_links(res.x), float(res.fun)
    key = tuple(np.round(final_links, 12))
    final_F = cache[key][1] if key in cache else grid.F[best]
    return ArmResult(
        nm,
        grid.links,
        grid.F,
        grid.cost,
        grid.f_max,
        pre_links,
        pre_cost,
        final_links,
        final_cost,
        np.asarray(final_F),
        history,
        message,
        bounds,
        grid.launches,
        grid.batch_size,
        arm_constraints(final_links, cfg, base),
        grid.F_sub,
        int((grid.feasible & ~np.isfinite(grid.F).all(1)).sum()),
        unstable[0],
    )


def optimise_arm(nm: int, cases: list[SubMissionCase], cfg, progress=None) -> ArmResult:
    """Grid (one batched simulation) then Nelder-Mead around the best grid point.

    Args:
        nm: Joint count.
        cases: The mission's sub-missions (:func:`mission_cases`).
        cfg: The run config.
        progress: Optional ``progress(evaluations_done)`` callback (Nelder-Mead).

    Raises:
        RuntimeError: No grid point is feasible and stable (message says why).

    """
    return refine_arm(grid_search(nm, cases, cfg), cases, cfg, progress)


def _simplex(x0: np.ndarray, cfg) -> np.ndarray:
    """Return the initial simplex: x0 plus a step along each free link.

    The step is half a grid step, at most the refinement radius.
    """
    h = 0.5 * cfg.grid_step if cfg.nm_radius <= 0 else min(0.5, cfg.nm_radius) * cfg.grid_step
    pts = [x0] + [x0 + h * np.eye(len(x0))[i] for i in range(len(x0))]
    return np.asarray(pts)
