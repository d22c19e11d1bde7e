"""ORCHID's baselines (thesis sec. 5.2.2): design search with a PPO or PID inner loop.

"The same baselines are used for the PPO and PID control options": every trial fixes one
design, trains a controller on it from scratch and scores it by the deterministic controller's
mean evaluation return on that design
(:func:`~warp_spacebot.training.orchid.pid_policy.evaluate_controller`: a PID actor keeps its error
integral, any other policy is evaluated as :func:`~warp_spacebot.training.ppo.evaluate`
does). ``controller`` of :class:`BaselineConfig`:

* ``"ppo"``: rsl_rl PPO with the MLP actor (the package's
  :func:`~warp_spacebot.training.ppo.make_runner`);
* ``"pid"``: algorithm 2's PID gains trained by PPO, i.e. an ORCHID-PID run
  (:func:`~warp_spacebot.training.orchid.make_orchid_runner`) whose design cannot move
  (:func:`pid_trial_config`): its design space is the trial design alone (no bounds, a
  negligible std of :data:`FIXED_DESIGN_STD`) and both design-objective weights are 0, so the
  design distribution's Adam step sees zero gradients and leaves mean and std exactly as they
  are. The trial reports the largest drift of the design mean over training
  (``design_drift``, 0 up to rounding) and the trained gains.

Both inner loops take the same budget: ``inner_iterations`` iterations of the same
:class:`~warp_spacebot.training.ppo.PPOConfig` (``num_envs x num_steps_per_env`` env steps
each). Three outer loops over the :class:`DesignSpace`:

* ``grid``: every point of a per-entry grid (``points`` per entry, inside the bounds);
* ``random``: ``trials`` designs drawn uniformly inside the bounds;
* ``cmaes``: CMA-ES (the ``cma`` package) over the design, ``trials`` evaluations in
  generations of ``popsize``, in coordinates normalised to the search box.

Entries without a finite upper bound are searched up to ``unbounded_high`` (the thesis capped
its baselines at 40, sec. 5.2.4).

The inner runs are independent, so they run through :func:`~warp_spacebot.training.parallel.
run_jobs` (``workers`` and ``backend`` of :class:`BaselineConfig`: Ray when installed, local
spawn processes otherwise, or serially): grid and random submit all trials at once, CMA-ES one
generation at a time (ask, run the population in parallel, tell). The job function is
:func:`run_trial`, trial ``i``'s job key is ``"0000"``-style, so each finished trial is
``out_dir/trials/<index>.json`` (written atomically by ``run_jobs``); a rerun with the same
``out_dir`` skips those trials (resumable; the CMA-ES state is rebuilt from the stored scores,
so it asks the same designs again). A stored trial whose design, budget or controller differs
from the one asked for means ``out_dir`` belongs to another search: that raises (a PPO and a
PID search never share results).

Design entry names must be fields of the task's env config (``cart_mass``, ``pole_length``,
``mass``, ``length``, ``car_mass`` for the classic tasks): a trial's design is an env config
override, so it is every env's design from the first reset.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import itertools
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from warp_spacebot.config_io import to_jsonable
from warp_spacebot.envs.registry import get_task
from warp_spacebot.io import atomic_path, write_json
from warp_spacebot.training.checkpoint import check_run_config, write_run_config
from warp_spacebot.training.orchid.algorithm import OrchidPPO
from warp_spacebot.training.orchid.config import CONTROLLERS, OrchidConfig
from warp_spacebot.training.orchid.design_space import DesignEntry, DesignSpace, design_space_for
from warp_spacebot.training.orchid.pid_policy import evaluate_controller, pid_spec_for
from warp_spacebot.training.orchid.runner import make_orchid_runner
from warp_spacebot.training.parallel import (
    BACKENDS,
    Job,
    read_result,
    resolve_backend,
    run_jobs,
    session,
)
from warp_spacebot.training.ppo import PPOConfig, make_runner

__all__ = [
    "METHODS",
    "FIXED_DESIGN_STD",
    "BaselineConfig",
    "search_box",
    "trial_designs",
    "fixed_design_space",
    "pid_trial_config",
    "run_trial",
    "run_baseline",
    "plot_trials",
]

METHODS = ("grid", "random", "cmaes")

#: Std of a PID trial's design distribution [units of each entry's ``scale``]: the design
#: space needs a positive std; this one keeps every env's design within ~1e-9 of the trial's.
FIXED_DESIGN_STD = 1e-9

#: The job function of every trial (importable by name in a worker process).
TRIAL_FN = "warp_spacebot.training.orchid.baselines:run_trial"


@dataclass(frozen=True, kw_only=True)
class BaselineConfig:
    """One baseline search; variants by ``dataclasses.replace``."""

    task: str = "CartPole-Thesis-v0"
    """Registered task name."""

    method: str = "random"
    """``"grid"``, ``"random"`` or ``"cmaes"``."""

    controller: str = "ppo"
    """Inner loop: ``"ppo"`` (MLP policy) or ``"pid"`` (algorithm 2's PID gains, trained by
    PPO with the design held at the trial's; the task needs a PID error spec, e.g.
    ``CartPoleContinuous-Thesis-v0`` or ``Pendulum-v1``)."""

    ppo: PPOConfig | None = None
    """Inner-loop PPO (``None``: the task's training config); with ``"pid"`` its actor
    fields are replaced by the PID actor."""

    inner_iterations: int = 40
    """PPO iterations per trial, either controller (thesis: 1e6 env steps per trial)."""

    trials: int = 20
    """Designs evaluated by ``random`` and ``cmaes`` (thesis: 20)."""

    points: int = 4
    """Grid points per design entry (``grid``: ``points ** D`` trials)."""

    popsize: int = 4
    """CMA-ES population per generation (the trials run in parallel per generation)."""

    sigma0: float = 0.25
    """CMA-ES initial step size in normalised coordinates (box = [0, 1]^D)."""

    unbounded_high: float = 40.0
    """Upper end of the search box for entries without a finite upper bound [entry units]."""

    eval_envs: int = 16
    """Evaluation episodes per trial."""

    seed: int = 0
    """Seeds the outer loop; trial ``i`` trains with PPO seed ``seed + i``."""

    design_space: DesignSpace | None = None
    """Searched entries (``None``: the task's ORCHID design space)."""

    workers: int = 1
    """Inner runs at the same time (processes or Ray CPUs); 1 runs them in this process."""

    backend: str = "auto"
    """:func:`~warp_spacebot.training.parallel.run_jobs` backend: ``"auto"`` (Ray if
    installed and ``workers > 1``, else processes if ``workers > 1``, else serial), ``"ray"``,
    ``"process"`` or ``"serial"``."""

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"BaselineConfig.method={self.method!r}; allowed: {METHODS}")
        if self.controller not in CONTROLLERS:
            raise ValueError(
                f"BaselineConfig.controller={self.controller!r}; allowed: {CONTROLLERS}"
            )
        if self.controller == "pid":
            env_class = get_task(self.task).env_class
            try:
                pid_spec_for(env_class)
            except ValueError as exc:
                raise ValueError(
                    f"BaselineConfig.controller='pid' on task {self.task!r}: {exc}"
                ) from None
        for name in ("inner_iterations", "trials", "points", "popsize", "eval_envs", "workers"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ValueError(f"BaselineConfig.{name}={v!r}; allowed: an int >= 1")
        if self.backend not in BACKENDS:
            raise ValueError(f"BaselineConfig.backend={self.backend!r}; allowed: {BACKENDS}")
        if not (isinstance(self.sigma0, (int, float)) and 0 < self.sigma0 < math.inf):
            raise ValueError(f"BaselineConfig.sigma0={self.sigma0!r}; allowed: a finite number > 0")

    def resolved_ppo(self) -> PPOConfig:
        """``ppo`` or the task's training config."""
        return self.ppo if self.ppo is not None else get_task(self.task).make_train_cfg()

    def resolved_design_space(self) -> DesignSpace:
        """``design_space`` or the task's ORCHID design space."""
        return self.design_space if self.design_space is not None else design_space_for(self.task)

    @property
    def steps_per_trial(self) -> int:
        """Env steps of one trial's training (either controller): iterations x envs x steps
        per env."""
        p = self.resolved_ppo()
        return self.inner_iterations * p.num_envs * p.num_steps_per_env


def search_box(space: DesignSpace, unbounded_high: float) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` ``(D,)`` of the searched box [entry units]."""
    low = np.array([e.low for e in space.entries], float)
    high = np.array(
        [e.high if math.isfinite(e.high) else unbounded_high for e in space.entries], float
    )
    if not np.isfinite(low).all() or not (high > low).all():
        raise ValueError(f"need finite low < high for every searched entry, got {low}, {high}")
    return low, high


#: Most trials of one search: every trial is a whole inner training run, and a grid has
#: ``points ** D`` of them (10 points on a 6-entry design would be a million runs; the
#: thesis's grids have at most a few hundred).
MAX_TRIALS = 10_000


def check_trial_count(cfg: BaselineConfig) -> int:
    """The number of trials ``cfg`` plans (a grid: ``points ** D``), checked before any.

    Raises:
        ValueError: More than :data:`MAX_TRIALS` (the message names the option).
    """
    if cfg.method == "grid":
        dims = len(cfg.resolved_design_space().entries)
        n = cfg.points**dims
        if n > MAX_TRIALS:
            raise ValueError(
                f"BaselineConfig.points={cfg.points} gives a grid of {cfg.points}^{dims} = {n} "
                f"trials on the {dims}-entry design of {cfg.task!r}; allowed: at most "
                f"{MAX_TRIALS} trials (points <= {int(MAX_TRIALS ** (1 / dims) + 1e-9)})"
            )
        return n
    if cfg.trials > MAX_TRIALS:
        raise ValueError(
            f"BaselineConfig.trials={cfg.trials}; allowed: at most {MAX_TRIALS} trials"
        )
    return cfg.trials


def trial_designs(cfg: BaselineConfig) -> np.ndarray:
    """``(trials, D)`` designs of a ``grid`` or ``random`` search [entry units].

    CMA-ES designs depend on the scores and come from :func:`run_baseline`.
    """
    check_trial_count(cfg)  # before a points ** D product is built
    low, high = search_box(cfg.resolved_design_space(), cfg.unbounded_high)
    if cfg.method == "grid":
        # interior points: the bounds themselves are excluded (open design box)
        axes = [
            lo + (hi - lo) * (np.arange(cfg.points) + 0.5) / cfg.points
            for lo, hi in zip(low, high, strict=True)
        ]
        return np.array(list(itertools.product(*axes)), float)
    if cfg.method == "random":
        rng = np.random.default_rng(cfg.seed)
        return np.stack([rng.uniform(low, high) for _ in range(cfg.trials)])
    raise ValueError(
        f"trial_designs: method {cfg.method!r} has no fixed designs; allowed: 'grid', 'random'"
    )


def fixed_design_space(space: DesignSpace, design: Sequence[float]) -> DesignSpace:
    """The design space of a PID trial: ``design`` alone.

    Every entry keeps its name and ``scale``, starts at the trial's value, has no bounds (the
    CELU bounding is then the identity, so the design is the value itself, also at a search
    box's edge) and a std of :data:`FIXED_DESIGN_STD` scales.

    Args:
        space: The searched space (names, scales).
        design: ``(D,)`` the trial's design [entry units, in the order of ``space``].
    """
    if len(design) != space.dim:
        raise ValueError(
            f"fixed_design_space: design has {len(design)} entries; the space "
            f"{space.names} needs {space.dim}"
        )
    return DesignSpace(
        tuple(
            DesignEntry(
                e.name, -math.inf, math.inf, float(v), FIXED_DESIGN_STD * e.scale, scale=e.scale
            )
            for e, v in zip(space.entries, design, strict=True)
        )
    )


def pid_trial_config(cfg: BaselineConfig, design: Sequence[float], index: int) -> OrchidConfig:
    """The ORCHID-PID config of trial ``index`` (algorithm 2 with the design held fixed).

    The PPO part is the search's (seed ``cfg.seed + index``), the design space is
    :func:`fixed_design_space` and both design-objective weights (``value_design_coef``,
    ``direct_design_coef``) are 0: the design update then steps with zero gradients and
    leaves the design distribution unchanged. The design is also an env config override, as
    in a PPO trial.
    """
    space = cfg.resolved_design_space()
    ppo = dataclasses.replace(cfg.resolved_ppo(), seed=cfg.seed + index)
    fixed = fixed_design_space(space, design)
    return OrchidConfig(
        task=cfg.task,
        controller="pid",
        ppo=ppo,
        design_space=fixed,
        env_overrides={e.name: e.init for e in fixed.entries},
        value_design_coef=0.0,
        direct_design_coef=0.0,
        design_min_std=FIXED_DESIGN_STD,
    )


def run_trial(cfg: BaselineConfig, design: Sequence[float], index: int) -> dict[str, Any]:
    """Train the search's controller on one design and evaluate it (the job of every trial).

    Args:
        cfg: The search.
        design: ``(D,)`` the design [entry units, in the order of the design space].
        index: Trial number (PPO seed ``cfg.seed + index``).

    Returns:
        ``{"index", "controller", "design" {name: value}, "mean_return", "mean_length",
        "seconds" (runner construction and learning [s]), "env_steps"}``; with ``"pid"`` also
        ``"gains"`` ``{k_P, k_I, k_D}`` (the trained mean gains, used by the evaluation),
        ``"gains_std"`` and ``"design_drift"`` (the largest ``|design mean - design|`` over
        the training's design updates [entry units]).
    """
    space = cfg.resolved_design_space()
    spec = get_task(cfg.task)
    ppo = dataclasses.replace(cfg.resolved_ppo(), seed=cfg.seed + index)
    if len(design) != space.dim:
        raise ValueError(
            f"run_trial: design has {len(design)} entries; the space "
            f"{space.names} needs {space.dim}"
        )
    overrides = {e.name: float(v) for e, v in zip(space.entries, design, strict=True)}
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints every iteration
        if cfg.controller == "pid":
            runner = make_orchid_runner(pid_trial_config(cfg, design, index))
        else:
            runner = make_runner(cfg.task, ppo, env_overrides=overrides)
        runner.learn(num_learning_iterations=cfg.inner_iterations)
    seconds = time.perf_counter() - t0
    eval_env = spec.make_env(
        num_envs=cfg.eval_envs, seed=ppo.seed + 1, device=ppo.device, **overrides
    )
    policy = runner.get_inference_policy()
    metrics = evaluate_controller(policy, eval_env)  # PID: with the error integral
    out = {
        "index": index,
        "controller": cfg.controller,
        "design": overrides,
        "mean_return": metrics["mean_return"],
        "mean_length": metrics["mean_length"],
        "seconds": seconds,
        "env_steps": cfg.inner_iterations * ppo.num_envs * ppo.num_steps_per_env,
    }
    if cfg.controller == "pid":
        alg: OrchidPPO = runner.alg
        target = np.array(list(overrides.values()))
        means = [np.asarray(h["mean"], float) for h in alg.design_history]
        with torch.no_grad():
            means.append(alg.design_dist.design().numpy())
            gains, gains_std = policy.gain_mean.tolist(), policy.gain_std.tolist()
        out.update(
            gains=dict(zip(("k_P", "k_I", "k_D"), gains, strict=True)),
            gains_std=dict(zip(("k_P", "k_I", "k_D"), gains_std, strict=True)),
            design_drift=float(max(np.abs(m - target).max() for m in means)),
        )
    return out


#: Fields of a search's config that a resumed search may change.
_RESUMABLE_CHANGES = ("baseline.workers", "baseline.backend")


def _key(index: int) -> str:
    return f"{index:04d}"


def _run_trials(
    cfg: BaselineConfig,
    designs: np.ndarray,
    first: int,
    trials_dir: str | None,
    desc: str,
    progress: bool,
) -> list[dict[str, Any]]:
    """Trials ``first, first + 1, ...`` on ``designs`` ``(M, D)`` through ``run_jobs``."""
    jobs = [
        Job(
            _key(first + j),
            TRIAL_FN,
            {"cfg": cfg, "design": [float(x) for x in d], "index": first + j},
        )
        for j, d in enumerate(designs)
    ]
    done = run_jobs(
        jobs,
        out_dir=trials_dir,
        workers=cfg.workers,
        backend=cfg.backend,
        desc=desc,
        progress=progress,
    )
    results = [done[j.key] for j in jobs]
    names = cfg.resolved_design_space().names
    steps = cfg.steps_per_trial
    for r, d in zip(results, designs, strict=True):
        got = np.array([r["design"].get(n, math.nan) for n in names], float)
        controller = r.get("controller", "ppo")  # trials stored before PID existed were PPO
        if (
            not np.allclose(got, d, rtol=1e-9, atol=0.0)
            or r["env_steps"] != steps
            or controller != cfg.controller
        ):
            asked = dict(zip(names, d.tolist(), strict=True))
            raise ValueError(
                f"{trials_dir}/{_key(r['index'])}.json holds a {controller} trial of design "
                f"{r['design']} with {r['env_steps']} env steps but this search asks for a "
                f"{cfg.controller} trial of {asked} with {steps}: the folder belongs to another "
                "search (other controller, seed, method, bounds or budget); use a fresh out_dir"
            )
    return results


def run_baseline(
    cfg: BaselineConfig, out_dir: str | None = None, progress: bool = True
) -> dict[str, Any]:
    """Run the search, trials through :func:`~warp_spacebot.training.parallel.run_jobs`.

    With ``out_dir``: per-trial JSON (resumable), ``config.json``, ``report.json`` and
    ``trials.png``; ``progress`` shows a tqdm bar per batch of trials.

    Returns:
        ``{"task", "method", "controller", "workers", "backend" (the one used), "trials"
        [per-trial dicts
        in trial order], "best" (the highest mean return), "seconds" (sum of the inner runs'
        ``seconds`` [s]), "wall_seconds" (this call, resumed trials cost nothing) [s],
        "env_steps" (sum), "resumed" (trials read from ``out_dir``)}``.
    """
    t0 = time.perf_counter()
    space = cfg.resolved_design_space()
    low, high = search_box(space, cfg.unbounded_high)
    kind = resolve_backend(cfg.backend, cfg.workers)
    trials_dir = None if out_dir is None else os.path.join(out_dir, "trials")
    resumed = (
        0
        if trials_dir is None or not os.path.isdir(trials_dir)
        else sum(  # a damaged trial file is not a finished trial: run_jobs reruns it
            n.endswith(".json") and read_result(os.path.join(trials_dir, n))[0] is not None
            for n in os.listdir(trials_dir)
        )
    )
    if out_dir is not None:
        # the run's config; a resumed run may change workers and backend (the report says
        # which ran), anything else is another search (refused; so are stored trials that
        # differ from the ones asked for, below)
        resolved = dataclasses.replace(cfg, ppo=cfg.resolved_ppo(), design_space=space)
        config = {"baseline": to_jsonable(resolved)}
        check_run_config(out_dir, config, ignore=_RESUMABLE_CHANGES)
        write_run_config(out_dir, config)
    results: list[dict[str, Any]] = []
    # the workers (Ray or a process pool) stay up for all CMA-ES generations
    with session(kind, cfg.workers):
        if cfg.method in ("grid", "random"):
            results = _run_trials(cfg, trial_designs(cfg), 0, trials_dir, cfg.method, progress)
        else:
            import cma

            opts = {
                "bounds": [0.0, 1.0],
                "popsize": cfg.popsize,
                "seed": cfg.seed + 1,
                "verbose": -9,
            }
            if len(low) == 1:
                # cma 4.x cannot cap the std of a one-dimensional search (its maxstd rescaling
                # raises "not yet initialized"), e.g. MountainCar's flat -200 returns grow the
                # std past the default cap; the bounds still keep the designs in the box
                opts["maxstd"] = math.inf
            es = cma.CMAEvolutionStrategy([0.5] * len(low), cfg.sigma0, opts)
            gen = 0
            while len(results) < cfg.trials:
                xs = es.ask()[: cfg.trials - len(results)]
                designs = low + (high - low) * np.asarray(xs)
                rs = _run_trials(
                    cfg, designs, len(results), trials_dir, f"cmaes gen {gen}", progress
                )
                results.extend(rs)
                if len(xs) == cfg.popsize:
                    es.tell(xs, [-r["mean_return"] for r in rs])  # cma minimises
                gen += 1
    best = max(results, key=lambda r: r["mean_return"])
    report = {
        "task": cfg.task,
        "method": cfg.method,
        "controller": cfg.controller,
        "workers": cfg.workers,
        "backend": kind,
        "trials": results,
        "best": best,
        "seconds": sum(r["seconds"] for r in results),
        "wall_seconds": time.perf_counter() - t0,
        "env_steps": sum(r["env_steps"] for r in results),
        "resumed": min(resumed, len(results)),
    }
    if out_dir is not None:
        write_json(os.path.join(out_dir, "report.json"), report)
        plot_trials(report, os.path.join(out_dir, "trials.png"))
    return report


def plot_trials(report: dict[str, Any], path: str | os.PathLike) -> None:
    """Plot a search's trials to ``path`` (PNG, atomic).

    Left: each trial's mean return in trial order; right: the designs of the first two
    entries coloured by their return (the best one circled).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trials = report["trials"]
    names = list(trials[0]["design"])
    ret = np.array([t["mean_return"] for t in trials])
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(9, 3.5))
    ax0.plot(np.arange(len(ret)), ret, "o-", color="C0")
    ax0.set_xlabel("trial")
    ax0.set_ylabel("mean evaluation return")
    x = np.array([t["design"][names[0]] for t in trials])
    y = np.array([t["design"][names[1]] for t in trials]) if len(names) > 1 else ret
    sc = ax1.scatter(x, y, c=ret, cmap="viridis")
    b = int(np.argmax(ret))
    ax1.scatter([x[b]], [y[b]], s=160, facecolors="none", edgecolors="C3")
    ax1.set_xlabel(names[0])
    ax1.set_ylabel(names[1] if len(names) > 1 else "mean evaluation return")
    fig.colorbar(sc, ax=ax1, label="mean return")
    controller = report.get("controller", "ppo").upper()
    fig.suptitle(f"{report['method']} ({controller}) on {report['task']}: {len(trials)} trials")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
