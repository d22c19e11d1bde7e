"""The baselines of the dynamics benchmark (:mod:`warp_spacebot.benchmarks.bench_dynamics`)
and what it shares with them: the benchmark robots (:class:`Problem`), the timing helpers and
rows, and the engines it compares Warp against on the same robots (``torch``: the torch
reference; ``newton``: ``SolverFeatherstone``; ``mujoco``: MuJoCo RK4) with the physics
cross-check (:func:`agreement`). The module docstring of ``bench_dynamics`` says what each
measures.
"""

from __future__ import annotations

import contextlib
import gc
import math
import time
from typing import Any

import numpy as np
import warp as wp

from warp_spacebot.benchmarks.common import best_time

DT = 0.01
FORM_FACTOR = "24U"
# Baselines whose cost grows with robots x steps beyond what one run should hold: at most this
# many robot-steps per measurement (the steps are scaled down, the row records the steps run).
# newton forward+backward keeps one solver (per-robot mass matrices and Jacobians with gradients)
# and one State per step; torch autograd keeps every intermediate of every step.
ROBOT_STEP_BUDGET = {
    ("newton", "forward"): 1_000_000,
    ("newton", "forward+backward"): 40_000,  # ~30 kB per robot-step: ~1.2 GB
    ("torch", "forward"): 1_000_000,
    ("torch", "forward+backward"): 40_000,  # ~25 kB (float32) per robot-step
    ("mujoco", "forward"): 1_000_000,
}
AGREEMENT_ROBOTS = 8


# ---------------------------------------------------------------------------- timing
def rate(robots: int, steps: int, seconds: float) -> float:
    return robots * steps / seconds if seconds > 0 else float("inf")


def budget_steps(engine: str, mode: str, robots: int, steps: int) -> int:
    budget = ROBOT_STEP_BUDGET.get((engine, mode))
    if budget is None:
        return steps
    return max(1, min(steps, budget // robots))


def best_of(robots: int, steps: int, cheap: bool) -> int:
    """Best-of-k repeats: the machine is shared, so the fastest of k runs is the estimate of
    the uncontended speed. Cheap engines (Warp, MuJoCo) always get 3; the slow baselines get
    3 only for short runs. ``--quick`` (:func:`set_quick`): every measurement runs once."""
    if _QUICK:
        return 1
    if cheap:
        return 3
    work = robots * steps
    return 3 if work <= 2_000 else 2 if work <= 20_000 else 1


def measure_steps(step_fn, reset_fn, steps: int, repeats: int) -> tuple[float, float]:
    """Best total time of ``steps`` calls of ``step_fn`` over ``repeats`` runs (each after
    ``reset_fn``), and the median time of one call over all runs."""
    best, per_step = math.inf, []
    for _ in range(repeats):
        reset_fn()
        t0 = time.perf_counter()
        for _ in range(steps):
            ts = time.perf_counter()
            step_fn()
            per_step.append(time.perf_counter() - ts)
        best = min(best, time.perf_counter() - t0)
    return best, float(np.median(per_step))


def backward_repeats(reps: int) -> int:
    """One repeat fewer for the taped runs (they hold every step's arrays), at least one."""
    return max(1, reps - 1)


_QUICK = False


def set_quick(quick: bool) -> None:
    """``--quick``: every measurement runs once (:func:`best_of`)."""
    global _QUICK
    _QUICK = bool(quick)


@contextlib.contextmanager
def _torch_threads(n: int):
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


class Problem:
    """The benchmark robots: one design, random initial states and constant forces (float64)."""

    def __init__(self, robots: int, seed: int):
        from warp_spacebot.design import RobotDesign

        self.design = RobotDesign.from_form_factor(FORM_FACTOR)
        self.robots = robots
        nm = self.design.nm
        rng = np.random.default_rng(seed)
        q = np.zeros((robots, 7 + nm))
        q[:, 6] = 1.0
        q[:, 7:] = rng.uniform(-1.0, 1.0, (robots, nm))
        u = np.zeros((robots, 6 + nm))
        u[:, 0:3] = rng.normal(0.0, 0.01, (robots, 3))
        u[:, 3:6] = rng.normal(0.0, 0.02, (robots, 3))
        u[:, 6:] = rng.normal(0.0, 0.2, (robots, nm))
        # A constant generalized force per robot, sized by each coordinate's effective inertia
        # 1 / (D^-1)_kk at q0 so that every coordinate gets a modest acceleration demand (the
        # wrist roll moves only ~2e-5 kg m^2: a fixed torque scale spins it
        # far past what RK4 at 0.01 s resolves): 0.01 m/s^2 on the base, 0.05 rad/s^2 on its
        # attitude, 1 rad/s^2 per joint.
        sim = self.sim("float64")
        diag = 1.0 / np.diagonal(np.linalg.inv(sim.mass_matrix(q).numpy()), axis1=1, axis2=2)
        accel = np.concatenate([np.full(3, 0.01), np.full(3, 0.05), np.full(nm, 1.0)])
        tau = diag * rng.normal(0.0, 1.0, (robots, 6 + nm)) * accel
        self.q, self.u, self.tau = q, u, tau

    def sim(self, dtype: str, algorithm: str = "crba"):
        """A :class:`SpaceRobotSim` of this problem's robots in ``dtype`` with ``algorithm``."""
        from warp_spacebot.sim import SpaceRobotSim

        return SpaceRobotSim(
            self.design, num_envs=self.robots, dtype=dtype, dt=DT, algorithm=algorithm
        )


def row(engine: str, mode: str, path: str, dtype: str, robots: int, steps: int,
        seconds: float, algorithm: str | None = None, **extra: Any) -> dict[str, Any]:  # fmt: skip
    """A result row: what ran, how long, robot-steps/s, then ``extra``."""
    r: dict[str, Any] = {"engine": engine, "mode": mode, "path": path}
    if algorithm is not None:
        r["algorithm"] = algorithm
    r.update(dtype=dtype, robots=robots, steps=steps, seconds=seconds)
    r["robot_steps_per_s"] = rate(robots, steps, seconds)
    return {**r, **extra}


def backward_row(engine: str, path: str, dtype: str, robots: int, steps: int, forward: float,
                 backward: float, **extra: Any) -> dict[str, Any]:  # fmt: skip
    """A forward+backward row: ``forward`` and ``backward`` seconds and their ratio."""
    return row(engine, "forward+backward", path, dtype, robots, steps, forward + backward,
               forward_s=forward, backward_s=backward,
               backward_forward_ratio=backward / forward, **extra)  # fmt: skip


# ---------------------------------------------------------------------------- kernels
@wp.kernel
def sum_squares_1d(
    x: wp.array(dtype=Any),
    # outputs
    loss: wp.array(dtype=Any),
):
    """loss[0] += sum of x**2 over a flat array (newton's joint_q / joint_qd)."""
    i = wp.tid()
    wp.atomic_add(loss, 0, x[i] * x[i])


# ---------------------------------------------------------------------------- torch
def bench_torch(problem: Problem, dtype: str, steps: int, mode: str) -> dict:
    import torch

    from warp_spacebot.torch_reference import TorchReference

    sim = problem.sim("float64")
    tdt = {"float32": torch.float32, "float64": torch.float64}[dtype]
    props = {
        k: (v.to(tdt) if v.is_floating_point() else v) for k, v in sim.body_properties().items()
    }
    n = problem.robots
    q0 = torch.tensor(problem.q, dtype=tdt)
    u0 = torch.tensor(problem.u, dtype=tdt)
    tau = torch.tensor(problem.tau, dtype=tdt)
    run_steps = budget_steps("torch", mode, n, steps)
    reps = best_of(n, run_steps, cheap=False)
    with _torch_threads(1):
        if mode == "forward":
            ref = TorchReference(props, dt=DT)

            def run():
                with torch.no_grad():
                    q, u = q0, u0
                    for _ in range(run_steps):
                        q, u = ref.step(q, u, tau)

            ref.step(q0, u0, tau)
            t = best_time(run, reps)
            return row("torch", mode, "reference", dtype, n, run_steps, t)

        best = None
        for _ in range(backward_repeats(reps)):
            leaf = {
                k: (v.clone().requires_grad_(True) if v.is_floating_point() else v)
                for k, v in props.items()
            }
            ref = TorchReference(leaf, dt=DT)
            qg, ug, tg = (x.clone().requires_grad_(True) for x in (q0, u0, tau))
            t0 = time.perf_counter()
            q, u = qg, ug
            for _ in range(run_steps):
                q, u = ref.step(q, u, tg)
            loss = (q * q).sum() + (u * u).sum()
            t1 = time.perf_counter()
            loss.backward()
            t2 = time.perf_counter()
            if best is None or (t2 - t0) < sum(best):
                best = (t1 - t0, t2 - t1)
            del loss, q, u
            gc.collect()
        tf, tb = best
        return backward_row("torch", "autograd", dtype, n, run_steps, tf, tb)


# ---------------------------------------------------------------------------- newton
def _newton_setup(problem: Problem, requires_grad: bool):
    import torch

    from warp_spacebot.newton_bridge import newton_model, quat_to_matrix, to_newton_velocity

    sim = problem.sim("float32")
    model = newton_model(sim, requires_grad=requires_grad)
    q = torch.tensor(problem.q)
    u = torch.tensor(problem.u)
    qd = to_newton_velocity(q, u)
    f = torch.tensor(problem.tau).clone()
    # newton's free-joint generalized force is in world axes; ours holds the base torque in
    # the base frame: rotate it with the initial attitude (held constant, like ours).
    f[:, 3:6] = torch.einsum("nij,nj->ni", quat_to_matrix(q[:, 3:7]), f[:, 3:6])
    jq = wp.array(q.numpy().reshape(-1).astype(np.float32), dtype=wp.float32)
    jqd = wp.array(qd.numpy().reshape(-1).astype(np.float32), dtype=wp.float32)
    jf = wp.array(f.numpy().reshape(-1).astype(np.float32), dtype=wp.float32)
    return model, jq, jqd, jf


def _newton_state(model, jq, jqd, requires_grad: bool = False):
    import newton

    s = model.state(requires_grad=requires_grad)
    wp.copy(s.joint_q, jq)
    wp.copy(s.joint_qd, jqd)
    newton.eval_fk(model, s.joint_q, s.joint_qd, s)
    return s


def newton_first_step_time() -> float:
    """Time of newton's first Featherstone step on one robot (module load or compile)."""
    import newton

    problem = Problem(1, 0)
    model, jq, jqd, jf = _newton_setup(problem, False)
    t0 = time.perf_counter()
    s0 = _newton_state(model, jq, jqd)
    s1 = model.state()
    ctrl = model.control()
    ctrl.joint_f.assign(jf)
    newton.solvers.SolverFeatherstone(model, angular_damping=0.0).step(s0, s1, ctrl, None, DT)
    return time.perf_counter() - t0


def bench_newton(problem: Problem, steps: int, mode: str) -> dict:
    import newton

    n = problem.robots
    run_steps = budget_steps("newton", mode, n, steps)
    reps = best_of(n, run_steps, cheap=False)
    if mode == "forward":
        model, jq, jqd, jf = _newton_setup(problem, False)
        ctrl = model.control()
        ctrl.joint_f.assign(jf)
        solver = newton.solvers.SolverFeatherstone(model, angular_damping=0.0)
        s0 = _newton_state(model, jq, jqd)
        s1 = model.state()
        solver.step(s0, s1, ctrl, None, DT)

        def run():
            a, b = _newton_state(model, jq, jqd), s1
            for _ in range(run_steps):
                solver.step(a, b, ctrl, None, DT)
                a, b = b, a
            wp.synchronize_device("cpu")

        t = best_time(run, reps)
        return row("newton", mode, "featherstone", "float32", n, run_steps, t)

    model, jq, jqd, jf = _newton_setup(problem, True)
    ctrl = model.control()
    ctrl.joint_f.assign(jf)
    best = None
    for _ in range(backward_repeats(reps)):
        t0 = time.perf_counter()
        solvers = [
            newton.solvers.SolverFeatherstone(model, angular_damping=0.0) for _ in range(run_steps)
        ]
        states = [_newton_state(model, jq, jqd, requires_grad=True)]
        states += [model.state(requires_grad=True) for _ in range(run_steps)]
        loss = wp.zeros(1, dtype=wp.float32, requires_grad=True)
        t_setup = time.perf_counter() - t0
        tape = wp.Tape()
        t0 = time.perf_counter()
        with tape:
            for k in range(run_steps):
                solvers[k].step(states[k], states[k + 1], ctrl, None, DT)
            sT = states[-1]
            wp.launch(sum_squares_1d, dim=sT.joint_q.shape, inputs=[sT.joint_q], outputs=[loss])
            wp.launch(sum_squares_1d, dim=sT.joint_qd.shape, inputs=[sT.joint_qd], outputs=[loss])
        wp.synchronize_device("cpu")
        t1 = time.perf_counter()
        tape.backward(loss=loss)
        wp.synchronize_device("cpu")
        t2 = time.perf_counter()
        gnorm = float(np.linalg.norm(states[0].joint_qd.grad.numpy()))
        if best is None or (t2 - t0) < best[0] + best[1]:
            best = (t1 - t0, t2 - t1, t_setup, gnorm)
        tape.reset()
        del tape, states, solvers
        gc.collect()
    tf, tb, ts, gnorm = best
    return backward_row("newton", "featherstone", "float32", n, run_steps, tf, tb,
                        solver_setup_s=ts, grad_norm_qd0=gnorm)  # fmt: skip


# ---------------------------------------------------------------------------- MuJoCo
def mjcf_from_body_properties(props: dict, env: int = 0, dt: float = DT) -> str:
    """MJCF of env ``env`` of :meth:`SpaceRobotSim.body_properties`: a free-joint base and a
    hinge chain, no gravity, no geoms (so no contacts), RK4 at ``dt``.

    Body frames coincide with ours (base frame at the base COM, link j's frame at joint j), so
    MuJoCo's free-joint ``qvel`` (world linear velocity of the base origin = COM, base-frame
    angular velocity) and ``qfrc_applied`` are exactly our ``u`` and ``tau``.
    """
    axis_str = {0: "1 0 0", 1: "0 1 0", 2: "0 0 1"}

    def vec(x) -> str:
        return " ".join(f"{float(v):.17g}" for v in x)

    mass, com, inertia = props["mass"][env], props["com"][env], props["inertia"][env]
    offsets, axes = props["joint_offset"][env], props["joint_axis"]
    nm = len(axes)
    lines = [
        '<mujoco model="spacebot">',
        f'  <option timestep="{dt!r}" integrator="RK4" gravity="0 0 0">',
        '    <flag contact="disable" constraint="disable"/>',
        "  </option>",
        '  <compiler angle="radian" balanceinertia="false" boundmass="0" boundinertia="0"/>',
        "  <worldbody>",
        '    <body name="base" pos="0 0 0">',
        '      <freejoint name="base"/>',
        f'      <inertial pos="{vec(com[0])}" mass="{float(mass[0])!r}" '
        f'diaginertia="{vec(inertia[0])}"/>',
    ]
    indent = "      "
    for j in range(1, nm + 1):
        lines.append(f'{indent}<body name="link{j}" pos="{vec(offsets[j - 1])}">')
        indent += "  "
        lines.append(
            f'{indent}<joint name="j{j}" type="hinge" axis="{axis_str[int(axes[j - 1])]}" '
            'damping="0" armature="0" frictionloss="0"/>'
        )
        lines.append(
            f'{indent}<inertial pos="{vec(com[j])}" mass="{float(mass[j])!r}" '
            f'diaginertia="{vec(inertia[j])}"/>'
        )
    for _ in range(nm):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    lines += ["    </body>", "  </worldbody>", "</mujoco>"]
    return "\n".join(lines)


def _mujoco_setup(problem: Problem):
    import mujoco

    sim = problem.sim("float64")
    props = {k: v.numpy() for k, v in sim.body_properties().items()}
    model = mujoco.MjModel.from_xml_string(mjcf_from_body_properties(props, 0, DT))
    data = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(model, spec)
    init = np.zeros((problem.robots, nstate))
    for i in range(problem.robots):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = _to_mujoco_qpos(problem.q[i])
        data.qvel[:] = problem.u[i]
        mujoco.mj_getState(model, data, init[i], spec)
    ctrl = problem.tau[:, None, :].copy()  # (robots, 1, nv), tiled over the steps
    return model, data, init, ctrl


def _to_mujoco_qpos(q: np.ndarray) -> np.ndarray:
    out = q.copy()
    out[3:7] = q[[6, 3, 4, 5]]  # xyzw -> wxyz
    return out


def _from_mujoco_state(model, state_row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(q, u) in our layout from one mjSTATE_FULLPHYSICS row (time, qpos, qvel, ...)."""
    nq, nv = model.nq, model.nv
    qpos = state_row[1 : 1 + nq]
    qvel = state_row[1 + nq : 1 + nq + nv]
    q = qpos.copy()
    q[3:7] = qpos[[4, 5, 6, 3]]  # wxyz -> xyzw
    return q, qvel.copy()


def bench_mujoco(problem: Problem, steps: int) -> dict:
    import mujoco
    from mujoco import rollout

    n = problem.robots
    run_steps = budget_steps("mujoco", "forward", n, steps)
    model, data, init, ctrl = _mujoco_setup(problem)
    spec = mujoco.mjtState.mjSTATE_QFRC_APPLIED
    out = np.zeros((n, run_steps, init.shape[1]))

    def run():
        rollout.rollout(model, data, init, ctrl, control_spec=spec, nstep=run_steps, state=out)

    run()
    t = best_time(run, best_of(n, run_steps, cheap=True))
    return row("mujoco", "forward", "rollout", "float64", n, run_steps, t)


# ---------------------------------------------------------------------------- agreement
def agreement(steps: int, seed: int, engines: set[str]) -> dict:
    """Final states of the same robots after ``steps`` steps in every engine, vs Warp float64.

    Errors: max |dq| over positions, quaternion components (sign-aligned) and joint angles,
    and max |du| relative to max |u| of the Warp float64 result.
    """
    import torch

    problem = Problem(AGREEMENT_ROBOTS, seed + 1)
    sim = problem.sim("float64")
    S = wp.float64
    tau = wp.array(problem.tau, dtype=S)
    qT, uT = sim.simulate(
        wp.array(problem.q, dtype=S), wp.array(problem.u, dtype=S), [tau] * steps
    )[-1]
    q_ref, u_ref = qT.numpy(), uT.numpy()
    scale_u = float(np.abs(u_ref).max())

    def errors(q, u) -> dict:
        q = np.array(q, dtype=np.float64)
        sign = np.sign(np.sum(q[:, 3:7] * q_ref[:, 3:7], axis=1, keepdims=True))
        q[:, 3:7] *= np.where(sign == 0, 1.0, sign)
        return {
            "max_abs_dq": float(np.abs(q - q_ref).max()),
            "max_rel_du": float(np.abs(np.asarray(u) - u_ref).max() / scale_u),
        }

    out: dict[str, Any] = {
        "robots": AGREEMENT_ROBOTS,
        "steps": steps,
        "reference": "warp float64 simulate",
        "max_abs_u_reference": scale_u,
    }
    sim32 = problem.sim("float32")
    S32 = wp.float32
    q32, u32 = sim32.simulate(
        wp.array(problem.q, dtype=S32),
        wp.array(problem.u, dtype=S32),
        [wp.array(problem.tau, dtype=S32)] * steps,
    )[-1]
    out["warp float32"] = errors(q32.numpy(), u32.numpy())
    if "torch" in engines:
        from warp_spacebot.torch_reference import TorchReference

        ref = TorchReference.from_sim(sim)
        with torch.no_grad():
            q, u = torch.tensor(problem.q), torch.tensor(problem.u)
            tt = torch.tensor(problem.tau)
            for _ in range(steps):
                q, u = ref.step(q, u, tt)
        out["torch float64"] = errors(q.numpy(), u.numpy())
    if "mujoco" in engines:
        with contextlib.suppress(ImportError):
            import mujoco
            from mujoco import rollout

            model, data, init, ctrl = _mujoco_setup(problem)
            st, _ = rollout.rollout(
                model,
                data,
                init,
                ctrl,
                control_spec=mujoco.mjtState.mjSTATE_QFRC_APPLIED,
                nstep=steps,
            )
            qs, us = zip(*(_from_mujoco_state(model, st[i, -1]) for i in range(problem.robots)))
            out["mujoco RK4 float64"] = errors(np.stack(qs), np.stack(us))
    if "newton" in engines:
        import newton

        from warp_spacebot.newton_bridge import quat_to_matrix

        model, jq, jqd, jf = _newton_setup(problem, False)
        ctrl = model.control()
        ctrl.joint_f.assign(jf)
        solver = newton.solvers.SolverFeatherstone(model, angular_damping=0.0)
        a, b = _newton_state(model, jq, jqd), model.state()
        for _ in range(steps):
            solver.step(a, b, ctrl, None, DT)
            a, b = b, a
        nq, nv = sim.nq, sim.nv
        qn = a.joint_q.numpy().reshape(problem.robots, nq).astype(np.float64)
        un = a.joint_qd.numpy().reshape(problem.robots, nv).astype(np.float64)
        R = quat_to_matrix(torch.tensor(qn[:, 3:7])).numpy()
        un[:, 3:6] = np.einsum("nji,nj->ni", R, un[:, 3:6])  # world -> base-frame angular
        out["newton featherstone float32"] = errors(qn, un)
        out["newton_note"] = (
            "semi-implicit Euler with the base torque held in world axes "
            "(ours: RK4, base frame): differences of O(dt) are expected"
        )
    return out
