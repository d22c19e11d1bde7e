"""Dynamics benchmark: robot-steps per second of the Warp space-robot step (issue 2, "Benchmark").

The model: a 24U base with the Ta-DAH 5-joint inner-BP arm (``RobotDesign.from_form_factor
("24U")``), RK4 at dt = 0.01 s, random initial joint angles and rates and a random constant
generalized force per robot, sized by each coordinate's effective inertia so no joint spins
past what RK4 resolves (:class:`Problem`). Sizes: 1, 64, 1024 and 4096 robots x 200 steps
(``--quick``: 1 and 64 robots x 20 steps, one repeat).

Warp (``SpaceRobotSim``, CPU device, one core: a Warp CPU launch is a serial loop), float32 and
float64:

* forward ``simulate``: :meth:`SpaceRobotSim.simulate`, fresh output arrays every step (the
  tape-friendly path; this is THE forward number every ratio refers to);
* forward ``kernel``: raw ``rk4_step_kernel`` launches ping-ponging preallocated arrays (the
  kernel's own cost, without allocation);
* forward ``step``: :meth:`SpaceRobotSim.step` through the torch API (validation, copies,
  non-finite flags);
* forward+backward ``tape``: ``wp.Tape`` over the ``simulate`` rollout (gradients w.r.t. the
  initial state, the generalized forces and the packed design), a scalar loss on the final
  state, ``tape.backward``. Robot-steps/s count one forward plus one backward step; the
  backward/forward ratio is ``backward time / taped forward time``.

Timing on a shared machine: every number is the best of up to 3 repeats (wall clock); the
Warp forward paths are also timed step by step, and ``robot_steps_per_s_median_step`` (robots
/ median step time) is robust to other processes preempting a few steps. ``profile`` splits a
Warp step into per-step overhead (launch, allocation) and per-robot compute.

Kernel compile/load time is measured separately: codegen + load of the generated module in
this process (from Warp's kernel cache when warm) and, unless ``--no-cold-compile`` (the
default with ``--quick``), a cold compile in a subprocess with a temporary
``wp.config.kernel_cache_dir`` (the user's cache is never touched).

Baselines on the same robots, as ratios to Warp float32 forward ``simulate`` at the same robot
count (ratio > 1: faster than Warp):

* ``torch``: :class:`warp_spacebot.torch_reference.TorchReference`, vectorised over robots,
  ``torch.set_num_threads(1)``; forward under ``no_grad`` and forward+backward with autograd;
* ``newton``: ``SolverFeatherstone`` (semi-implicit Euler, float32) on the
  :func:`warp_spacebot.newton_bridge.newton_model` of the same robots; forward reuses one
  solver, forward+backward uses one solver object per taped step (a reused solver gives wrong
  gradients) and is scaled down in steps to bound memory;
* ``mujoco``: MuJoCo RK4 (timestep 0.01, no gravity, no contacts) on an MJCF built from the
  same body properties, ``mujoco.rollout`` with one thread; skipped with a note when mujoco
  (the optional ``bench`` extra) is missing.

A short physics cross-check (final states of the same 8 robots after the same steps in every
engine) is written under ``agreement``. The baselines, the robots (``Problem``) and the timing
helpers are :mod:`warp_spacebot.benchmarks.dynamics_baselines`. Run ``python -m
warp_spacebot.benchmarks.bench_dynamics --help``.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np
import warp as wp

from warp_spacebot.benchmarks.dynamics_baselines import (
    DT,
    FORM_FACTOR,
    ROBOT_STEP_BUDGET,
    Problem,
    agreement,
    backward_repeats,
    backward_row,
    bench_mujoco,
    bench_newton,
    bench_torch,
    best_of,
    measure_steps,
    newton_first_step_time,
    row,
    set_quick,
)
from warp_spacebot.io import json_out_path, write_json

SIZES = (1, 64, 1024, 4096)
STEPS = 200
QUICK_SIZES = (1, 64)
QUICK_STEPS = 20
DTYPES = ("float32", "float64")
DEFAULT_OUT = Path("bench_results") / "dynamics.json"
TARGET_FORWARD_F32_1024 = 200_000.0  # robot-steps/s, issue 2
TARGET_BACKWARD_RATIO = 3.0  # backward cost / forward cost, issue 2


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------- Warp
@wp.kernel
def sum_squares(
    x: wp.array2d(dtype=Any),
    # outputs
    loss: wp.array(dtype=Any),
):
    """loss[0] += sum of x**2 (the scalar loss on the final state)."""
    i, k = wp.tid()
    wp.atomic_add(loss, 0, x[i, k] * x[i, k])


def warp_load_times(dtype: str) -> dict:
    """Codegen + load time of the generated articulation module in this process."""
    from warp_spacebot.kernels.articulation import articulation_module

    nm = 5
    t0 = time.perf_counter()
    module = articulation_module(nm, dtype)
    t1 = time.perf_counter()
    cache = Path(wp.config.kernel_cache_dir)

    def entries() -> dict[str, float]:
        prefix = f"wp_{module.__name__}_"
        if not cache.is_dir():
            return {}
        return {p.name: p.stat().st_mtime for p in cache.iterdir() if p.name.startswith(prefix)}

    before = entries()
    wp.load_module(module, device="cpu")
    t2 = time.perf_counter()
    if wp.config.verify_autograd_array_access:
        status = "rebuilt (verify_autograd_array_access disables Warp's cache)"
    else:
        status = "compiled (cache miss)" if entries() != before else "from Warp's kernel cache"
    return {"codegen_s": t1 - t0, "load_s": t2 - t1, "load_status": status}


_COLD_SCRIPT = r"""
import json, sys, time
import warp as wp
wp.config.kernel_cache_dir = sys.argv[1]
wp.config.log_level = wp.LOG_WARNING
wp.config.quiet = True
wp.init()
from warp_spacebot.kernels.articulation import articulation_module
import warp_spacebot.kernels.design as design_kernels
out = {}
t = time.perf_counter()
wp.load_module(design_kernels, device="cpu")
out["design_module_s"] = time.perf_counter() - t
for dtype in sys.argv[2:]:
    t = time.perf_counter()
    m = articulation_module(5, dtype)
    wp.load_module(m, device="cpu")
    out[dtype] = time.perf_counter() - t
print("COLD_COMPILE_JSON " + json.dumps(out))
"""


def warp_cold_compile(dtypes, timeout: float = 1800.0) -> dict:
    """Cold compile of the design module and the generated modules, fresh cache, subprocess."""
    with tempfile.TemporaryDirectory(prefix="spacebot-warp-cache-") as cache:
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-c", _COLD_SCRIPT, cache, *dtypes],
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(
            f"cold-compile subprocess failed ({proc.returncode}):\n{proc.stderr[-2000:]}"
        )
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("COLD_COMPILE_JSON ")][-1]
    data = json.loads(line.split(" ", 1)[1])
    data["subprocess_wall_s"] = wall
    return data


def bench_warp(problem: Problem, dtype: str, steps: int, algorithm: str = "crba") -> list[dict]:
    """Forward (kernel / simulate / step) and taped forward+backward rows for one dtype.

    ``algorithm`` is the forward dynamics of the generated step (CRBA + Cholesky, the default,
    or ABA); non-default algorithms get their name in the row's ``path``, e.g. ``simulate-aba``.
    """
    sim = problem.sim(dtype, algorithm)
    tag = "" if algorithm == "crba" else f"-{algorithm}"
    n, S = problem.robots, {"float32": wp.float32, "float64": wp.float64}[dtype]
    reps = best_of(n, steps, cheap=True)
    rows = []

    q0 = wp.array(problem.q, dtype=S)
    u0 = wp.array(problem.u, dtype=S)
    tau = wp.array(problem.tau, dtype=S)
    props = sim.body_arrays()[:4]  # mass, com, inertia, joint_offset: the kernel's inputs

    # Warm-up (module already loaded; first-launch bookkeeping, allocator).
    sim.simulate(q0, u0, [tau, tau])

    # Every forward path is timed step by step: the best total over the repeats is the
    # wall-clock number, and the median single-step time (robust to the other processes of a
    # shared machine preempting a few steps) gives robot_steps_per_s_median_step.
    def forward(path: str, step_fn, reset_fn) -> dict:
        total, median = measure_steps(step_fn, reset_fn, steps, reps)
        return row("warp", "forward", path + tag, dtype, n, steps, total, algorithm,
                   median_step_s=median, robot_steps_per_s_median_step=n / median)  # fmt: skip

    # Raw kernel, preallocated ping-pong buffers.
    kernel = sim.kernels.rk4_step_kernel
    flags = wp.zeros(n, dtype=wp.int32)
    buf = {"a": (wp.clone(q0), wp.clone(u0)), "b": (wp.zeros_like(q0), wp.zeros_like(u0))}

    def kernel_step():
        (qa, ua), (qb, ub) = buf["a"], buf["b"]
        wp.launch(
            kernel,
            dim=n,
            inputs=[qa, ua, tau, *props, sim.dt],
            outputs=[qb, ub, flags],
            device="cpu",
        )
        buf["a"], buf["b"] = buf["b"], buf["a"]

    def kernel_reset():
        wp.copy(buf["a"][0], q0)
        wp.copy(buf["a"][1], u0)

    rows.append(forward("kernel", kernel_step, kernel_reset))

    # SpaceRobotSim.simulate: fresh output arrays every step (one call per step here, which is
    # what simulate does internally for a list of taus).
    state = {}

    def simulate_step():
        state["q"], state["u"] = sim.simulate(state["q"], state["u"], [tau])[-1]

    def simulate_reset():
        state["q"], state["u"] = q0, u0

    r = forward("simulate", simulate_step, simulate_reset)
    r["finite"] = bool(
        np.isfinite(state["q"].numpy()).all() and np.isfinite(state["u"].numpy()).all()
    )
    rows.append(r)

    # SpaceRobotSim.step through the torch API.
    tau_t = wp.to_torch(tau)
    rows.append(
        forward("step", lambda: sim.step(tau_t), lambda: sim.set_state(problem.q, problem.u))
    )

    # Taped forward + backward: d loss(final state) / d (q0, u0, tau, design).
    best = None
    for _ in range(backward_repeats(reps)):
        qg = wp.array(problem.q, dtype=S, requires_grad=True)
        ug = wp.array(problem.u, dtype=S, requires_grad=True)
        tg = wp.array(problem.tau, dtype=S, requires_grad=True)
        dg = wp.array(sim.design_vector().numpy(), dtype=S, requires_grad=True)
        loss = wp.zeros(1, dtype=S, requires_grad=True)
        tape = wp.Tape()
        t0 = time.perf_counter()
        with tape:
            states = sim.simulate(qg, ug, [tg] * steps, design=dg)
            qT, uT = states[-1]
            wp.launch(sum_squares, dim=qT.shape, inputs=[qT], outputs=[loss], device="cpu")
            wp.launch(sum_squares, dim=uT.shape, inputs=[uT], outputs=[loss], device="cpu")
        wp.synchronize_device("cpu")
        t1 = time.perf_counter()
        tape.backward(loss=loss)
        wp.synchronize_device("cpu")
        t2 = time.perf_counter()
        grads = {
            k: float(np.linalg.norm(a.grad.numpy()))
            for k, a in (("q0", qg), ("u0", ug), ("tau", tg), ("design", dg))
        }
        if best is None or (t2 - t0) < best[0] + best[1]:
            best = (t1 - t0, t2 - t1, grads)
        tape.reset()
        del tape, states
        gc.collect()
    tf, tb, grads = best
    finite = all(math.isfinite(g) for g in grads.values())
    rows.append(
        backward_row(
            "warp",
            "tape" + tag,
            dtype,
            n,
            steps,
            tf,
            tb,
            algorithm=algorithm,
            grad_norms=grads,
            grads_finite=finite,
        )  # fmt: skip
    )
    return rows


# ---------------------------------------------------------------------------- report
def _add_ratios(rows: list[dict]) -> None:
    base = {
        r["robots"]: r["robot_steps_per_s"]
        for r in rows
        if (r["engine"], r["mode"], r["path"], r["dtype"])
        == ("warp", "forward", "simulate", "float32")
    }
    for r in rows:
        b = base.get(r["robots"])
        r["ratio_to_warp_f32_forward"] = r["robot_steps_per_s"] / b if b else None


def _profile(rows: list[dict]) -> dict:
    """Where a Warp step's time goes: per-robot compute (slope of the step time between the two
    largest sizes) and per-step overhead (launch, allocation: the 1-robot step time minus one
    robot's compute), from median step times for the forward paths and from totals for the
    taped forward+backward."""
    out: dict[str, Any] = {}

    def per_step(r: dict) -> float:
        return r.get("median_step_s") or r["seconds"] / r["steps"]

    for r1 in rows:
        if r1["engine"] != "warp" or r1["robots"] != 1:
            continue
        key = f"{r1['path']} {r1['dtype']}"
        same = sorted(
            (
                r
                for r in rows
                if r["engine"] == "warp" and r["path"] == r1["path"] and r["dtype"] == r1["dtype"]
            ),
            key=lambda r: r["robots"],
        )
        entry = {"per_step_us_at_1_robot": 1e6 * per_step(r1)}
        if len(same) >= 2 and same[-1]["robots"] > same[-2]["robots"]:
            a, b = same[-2], same[-1]
            slope = (per_step(b) - per_step(a)) / (b["robots"] - a["robots"])
            entry["compute_us_per_robot_step"] = 1e6 * slope
            entry["overhead_us_per_step"] = 1e6 * (per_step(r1) - slope)
        out[key] = entry
    return out


def _targets(rows: list[dict]) -> dict:
    out = {}
    fwd = [
        r
        for r in rows
        if (r["engine"], r["mode"], r["path"], r["dtype"], r["robots"])
        == ("warp", "forward", "simulate", "float32", 1024)
    ]
    if fwd:
        v = fwd[0]["robot_steps_per_s"]
        out["forward_float32_1024_robot_steps_per_s"] = {
            "target": TARGET_FORWARD_F32_1024,
            "measured": v,
            "measured_median_step": fwd[0].get("robot_steps_per_s_median_step"),
            "met": v >= TARGET_FORWARD_F32_1024,
        }
    for dtype in DTYPES:
        bw = [
            r
            for r in rows
            if r["engine"] == "warp" and r["mode"] == "forward+backward" and r["dtype"] == dtype
        ]
        if bw:
            big = max(bw, key=lambda r: r["robots"])
            fw = [
                r
                for r in rows
                if (r["engine"], r["path"], r["dtype"], r["robots"])
                == ("warp", "simulate", dtype, big["robots"])
            ]
            entry = {
                "target": TARGET_BACKWARD_RATIO,
                "robots": big["robots"],
                "backward_over_taped_forward": big["backward_forward_ratio"],
            }
            if fw:
                entry["backward_over_forward_simulate"] = (
                    big["backward_s"] / fw[0]["seconds"] * fw[0]["steps"] / big["steps"]
                )
            entry["met"] = entry["backward_over_taped_forward"] <= TARGET_BACKWARD_RATIO
            out[f"backward_ratio_{dtype}"] = entry
    return out


def print_report(result: dict) -> None:
    """Rich tables of the results, the compile times and the targets."""
    from rich.console import Console
    from rich.table import Table

    console = Console(width=None if sys.stdout.isatty() else 150)
    table = Table(title=f"Dynamics: {result['config']['robot']}, RK4 dt={DT}, one core")
    for col in (
        "engine",
        "mode",
        "path",
        "dtype",
        "robots",
        "steps",
        "robot-steps/s",
        "(median step)",
        "bwd/fwd",
        "x warp f32 fwd",
    ):
        table.add_column(col, justify="right" if col not in ("engine", "mode", "path") else "left")
    order = {"warp": 0, "torch": 1, "newton": 2, "mujoco": 3}
    rows = sorted(
        result["results"],
        key=lambda r: (r["robots"], order.get(r["engine"], 9), r["mode"], r["dtype"], r["path"]),
    )
    last = None
    for r in rows:
        if last is not None and r["robots"] != last:
            table.add_section()
        last = r["robots"]
        ratio = r.get("ratio_to_warp_f32_forward")
        bf = r.get("backward_forward_ratio")
        table.add_row(
            r["engine"],
            r["mode"],
            r["path"],
            r["dtype"],
            str(r["robots"]),
            str(r["steps"]),
            f"{r['robot_steps_per_s']:,.0f}",
            f"{r['robot_steps_per_s_median_step']:,.0f}"
            if "robot_steps_per_s_median_step" in r
            else "",
            "" if bf is None else f"{bf:.2f}",
            "" if ratio is None else f"{ratio:.3g}",
        )
    console.print(table)

    comp = Table(title="Kernel compile / load")
    for col in ("what", "seconds", "note"):
        comp.add_column(col)
    for dtype, d in result["compile"]["warp"].items():
        comp.add_row(f"warp articulation nm=5 {dtype}: codegen", f"{d['codegen_s']:.3f}", "")
        comp.add_row(
            f"warp articulation nm=5 {dtype}: load", f"{d['load_s']:.3f}", d["load_status"]
        )
    cold = result["compile"].get("warp_cold")
    if isinstance(cold, dict) and "error" not in cold and "skipped" not in cold:
        for k, v in cold.items():
            if k != "subprocess_wall_s":
                comp.add_row(f"warp cold compile {k}", f"{v:.2f}", "fresh cache, subprocess")
    elif cold:
        comp.add_row("warp cold compile", "", str(cold.get("skipped") or cold.get("error")))
    nfs = result["compile"].get("newton_first_step_s")
    if nfs is not None:
        comp.add_row("newton first Featherstone step", f"{nfs:.2f}", "load or compile")
    console.print(comp)
    for name, t in result["targets"].items():
        console.print(f"target {name}: {json.dumps(t)}")
    for note in result["notes"]:
        console.print(f"note: {note}")


# ---------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    """Command-line options of the dynamics benchmark."""
    p = argparse.ArgumentParser(prog="bench_dynamics", description=__doc__.splitlines()[0])
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"smoke test: {QUICK_SIZES} robots x {QUICK_STEPS} steps, no cold compile",
    )
    p.add_argument(
        "--out",
        default=None,
        help=f"JSON file, or a directory for dynamics.json (default {DEFAULT_OUT})",
    )
    p.add_argument("--robots", type=int, nargs="+", default=None, help=f"sizes (default {SIZES})")
    p.add_argument("--steps", type=int, default=None, help=f"steps per rollout (default {STEPS})")
    p.add_argument("--dtypes", nargs="+", choices=DTYPES, default=list(DTYPES))
    p.add_argument(
        "--algorithms",
        nargs="+",
        choices=["crba", "aba"],
        default=None,
        help="forward-dynamics algorithms of the Warp step to time "
        "(default: crba and aba; --quick: crba)",
    )
    p.add_argument(
        "--baselines",
        nargs="*",
        default=["torch", "newton", "mujoco"],
        choices=["torch", "newton", "mujoco"],
        help="reference engines to run",
    )
    p.add_argument(
        "--cold-compile",
        dest="cold_compile",
        action="store_true",
        default=None,
        help="measure a cold compile in a subprocess (default: on unless --quick)",
    )
    p.add_argument("--no-cold-compile", dest="cold_compile", action="store_false")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-table", action="store_true", help="do not print the rich table")
    return p


def run(args: argparse.Namespace) -> dict:
    """Run the benchmark described by parsed ``args``; returns the JSON-ready result."""
    import torch

    set_quick(args.quick)
    wp.config.log_level = wp.LOG_WARNING
    wp.config.quiet = True
    wp.init()
    load_start = os.getloadavg() if hasattr(os, "getloadavg") else None
    sizes = tuple(args.robots or (QUICK_SIZES if args.quick else SIZES))
    steps = args.steps or (QUICK_STEPS if args.quick else STEPS)
    cold = (not args.quick) if args.cold_compile is None else args.cold_compile
    engines = set(args.baselines)
    args.algorithms = args.algorithms or (["crba"] if args.quick else ["crba", "aba"])
    notes: list[str] = [
        "Warp CPU launches run serially on one core; torch runs with torch.set_num_threads(1); "
        "mujoco.rollout with one MjData (one thread); all numbers are single-core.",
        "ratio_to_warp_f32_forward = robot_steps_per_s / (Warp float32 forward simulate at the "
        "same robot count); > 1 is faster than Warp.",
    ]
    errors: list[str] = []
    if wp.config.verify_autograd_array_access:
        notes.append(
            "wp.config.verify_autograd_array_access is on: Warp rebuilds every module "
            "and checks every taped launch, so these timings are NOT representative."
        )

    versions = {
        "python": platform.python_version(),
        "warp": wp.config.version,
        "torch": torch.__version__,
        "numpy": np.__version__,
    }
    with contextlib.suppress(Exception):
        import newton

        versions["newton"] = newton.__version__
    mujoco_skip = None
    if "mujoco" in engines:
        try:
            import mujoco

            versions["mujoco"] = mujoco.__version__
        except ImportError as exc:
            mujoco_skip = f"mujoco not installed (optional extra 'bench'): {exc}"
            notes.append(f"MuJoCo skipped: {mujoco_skip}")
            engines.discard("mujoco")

    result: dict[str, Any] = {
        "benchmark": "dynamics",
        "schema": 1,
        "config": {
            "robot": f"{FORM_FACTOR} base + Ta-DAH 5-joint arm",
            "form_factor": FORM_FACTOR,
            "nm": 5,
            "dt": DT,
            "robots": list(sizes),
            "steps": steps,
            "dtypes": list(args.dtypes),
            "algorithms": list(args.algorithms),
            "baselines": sorted(set(args.baselines)),
            "quick": bool(args.quick),
            "seed": args.seed,
            "robot_step_budget": {f"{e} {m}": v for (e, m), v in ROBOT_STEP_BUDGET.items()},
        },
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "versions": versions,
            "threads": 1,
        },
        "compile": {"warp": {}},
        "results": [],
        "notes": notes,
        "errors": errors,
    }
    if mujoco_skip:
        result["skipped"] = {"mujoco": mujoco_skip}

    for dtype in args.dtypes:
        result["compile"]["warp"][dtype] = warp_load_times(dtype)
    if cold:
        _log("warp: cold compile in a subprocess (fresh kernel cache) ...")
        try:
            result["compile"]["warp_cold"] = warp_cold_compile(args.dtypes)
        except Exception as exc:  # report, do not abort the timing runs
            result["compile"]["warp_cold"] = {"error": str(exc)}
            errors.append(f"warp cold compile: {exc}")
    else:
        result["compile"]["warp_cold"] = {"skipped": "--quick or --no-cold-compile"}
    if "newton" in engines:
        try:
            result["compile"]["newton_first_step_s"] = newton_first_step_time()
        except Exception as exc:
            errors.append(f"newton first step: {exc}")

    rows: list[dict] = result["results"]

    def attempt(label: str, fn):
        t0 = time.perf_counter()
        try:
            out = fn()
        except Exception as exc:
            errors.append(f"{label}: {type(exc).__name__}: {exc}")
            _log(f"  {label}: FAILED {exc}\n{traceback.format_exc()}")
            return
        out = out if isinstance(out, list) else [out]
        rows.extend(out)
        for r in out:
            _log(
                f"  {label}: {r['mode']} {r['path']} {r['dtype']} {r['robots']}x{r['steps']}: "
                f"{r['robot_steps_per_s']:,.0f} robot-steps/s"
            )
        _log(f"  ({label} took {time.perf_counter() - t0:.1f} s)")
        gc.collect()

    for n in sizes:
        problem = Problem(n, args.seed)
        for dtype in args.dtypes:
            for alg in args.algorithms:
                attempt(f"warp {alg} {dtype} n={n}", lambda: bench_warp(problem, dtype, steps, alg))  # noqa: B023
        if "torch" in engines:
            for dtype in args.dtypes:
                for mode in ("forward", "forward+backward"):
                    attempt(
                        f"torch {dtype} {mode} n={n}",
                        lambda: bench_torch(problem, dtype, steps, mode),  # noqa: B023
                    )
        if "newton" in engines:
            for mode in ("forward", "forward+backward"):
                attempt(f"newton {mode} n={n}", lambda: bench_newton(problem, steps, mode))  # noqa: B023
        if "mujoco" in engines:
            attempt(f"mujoco n={n}", lambda: bench_mujoco(problem, steps))  # noqa: B023

    try:
        result["agreement"] = agreement(steps, args.seed, engines)
    except Exception as exc:
        errors.append(f"agreement: {type(exc).__name__}: {exc}")
    scaled = sorted(
        {
            f"{r['engine']} {r['mode']} at {r['robots']} robots: {r['steps']} steps"
            for r in rows
            if r["steps"] != steps
        }
    )
    if scaled:
        notes.append("scaled down to bound memory/time (ROBOT_STEP_BUDGET): " + "; ".join(scaled))
    _add_ratios(rows)
    if load_start is not None:
        result["machine"]["loadavg_start_end"] = [list(load_start), list(os.getloadavg())]
        if load_start[0] > 1.5:
            notes.append(
                f"load average {load_start[0]:.1f} at the start on {os.cpu_count()} "
                "cores: other processes compete for the CPU; best-of-k repeats "
                "reduce, but do not remove, the noise"
            )
    result["profile"] = _profile(rows)
    result["targets"] = _targets(rows)
    return result


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, write the JSON; 0 on success, 1 if a part failed."""
    args = build_parser().parse_args(argv)
    out = json_out_path(args.out, DEFAULT_OUT, "dynamics.json")
    result = run(args)
    write_json(out, result, allow_nan=False)
    if not args.no_table:
        print_report(result)
    print(f"wrote {out}")
    return 1 if result["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
