"""``spacebot orchid`` and ``spacebot baselines``: the options, and the runs from parsed options.

Parsing imports no library module; a command's run imports the training it needs
(:mod:`warp_spacebot.training.orchid`: :func:`~warp_spacebot.training.orchid.train_orchid`,
the hard-gated mission's :func:`~warp_spacebot.training.orchid.mission.train_mission_orchid`
and :func:`~warp_spacebot.training.orchid.mission.compare_mission`, and the baselines'
:func:`~warp_spacebot.training.orchid.baselines.run_baseline`), which take plain arguments.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from warp_spacebot.arguments import check_out_folder, positive_int, user_errors
from warp_spacebot.cli import check_task
from warp_spacebot.cli.common import (
    add_command,
    add_design,
    add_out,
    add_parallel,
    add_preset,
    add_seed,
)
from warp_spacebot.errors import UsageError

#: Gradient horizon meaning "back to the episode's first stored step" (as
#: ``warp_spacebot.training.orchid.EPISODE``; a copy, so that parsing imports no library module).
EPISODE = "episode"

#: The inner controllers (as ``warp_spacebot.training.orchid.CONTROLLERS``).
CONTROLLERS = ("ppo", "pid")


def _horizon(text: str) -> int | str:
    if text == EPISODE:
        return EPISODE
    try:
        k = int(text)
    except ValueError:
        k = 0
    if k < 1:
        raise argparse.ArgumentTypeError(f"{text!r}; allowed: an int >= 1 or {EPISODE!r}")
    return k


def _controller(p: argparse.ArgumentParser, help: str) -> None:
    p.add_argument("--controller", default="ppo", choices=CONTROLLERS, help=help)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``spacebot orchid`` options."""
    p.add_argument(
        "--task",
        default="CartPole-Thesis-v0",
        help="registered task name, or space-robot/<mission> (e.g. "
        "space-robot/inner-bp) for the hard-gated mission run",
    )
    _controller(p, "ppo: MLP policy (algorithm 1); pid: PID gains (algorithm 2)")
    p.add_argument(
        "--horizon",
        type=_horizon,
        default=1,
        help=f"gradient horizon k [steps]: an int >= 1 or {EPISODE!r}",
    )
    add_preset(p, "budget: quick (minutes) or thesis (sec. 5.1.6)")
    p.add_argument(
        "--iterations",
        type=positive_int,
        default=None,
        help="learning iterations, overriding the preset's budget",
    )
    p.add_argument(
        "--save-interval",
        type=positive_int,
        default=None,
        help="checkpoint every this many iterations (default: the preset's, quick 10, thesis 100)",
    )
    add_seed(p)
    add_out(
        p,
        "run folder (a rerun with the same folder resumes; default "
        "runs/orchid/<task>_<controller>_k<horizon>_s<seed>)",
    )
    p.add_argument(
        "--physics-gradient-only",
        action="store_true",
        help="J_v's design gradient through the re-simulated dynamics only, not "
        "through the observation's kinematics or the critic's design input "
        "(critic_design_gradient=False)",
    )
    p.add_argument(
        "--critic-design-input",
        action="store_true",
        help="the critic also reads the design (the design-input critic, an option; the "
        "thesis's ORCHID critic reads the state only and the design gradient comes through "
        "the differentiable simulation)",
    )
    add_design(
        p,
        "space-robot tasks: start from this robot (a design file of spacebot tadah): "
        "the envs fly it and the design distribution starts at it",
    )
    p.add_argument(
        "--compare",
        action="store_true",
        help="space-robot/<mission> only: also train the Ta-DAH robot with plain "
        "PPO at the same budget and compare per sub-mission (table 5.4)",
    )


def add_baseline_arguments(b: argparse.ArgumentParser) -> None:
    """The ``spacebot baselines`` options."""
    b.add_argument("--task", default="CartPole-Thesis-v0", help="registered task name")
    b.add_argument(
        "--method",
        default="random",
        choices=("grid", "cmaes", "random"),
        help="outer loop over the design space",
    )
    _controller(
        b,
        "inner loop: ppo (MLP policy) or pid (PID gains of algorithm 2, design "
        "held fixed; needs a task with a PID error, e.g. "
        "CartPoleContinuous-Thesis-v0, Pendulum-v1)",
    )
    b.add_argument("--trials", type=positive_int, default=20, help="designs for cmaes and random")
    b.add_argument("--points", type=positive_int, default=4, help="grid points per design entry")
    b.add_argument(
        "--inner-iterations",
        type=positive_int,
        default=40,
        help="PPO iterations per trial (either controller)",
    )
    add_seed(b, 0, "seed of the outer loop and the trials")
    add_out(
        b,
        "run folder (a rerun with the same folder resumes; default "
        "runs/baselines/<task>_<method>[_pid]_s<seed>)",
    )
    add_parallel(b, "inner runs at the same time (processes or Ray CPUs)")


def register(subparsers) -> None:
    """Add ``orchid`` and ``baselines`` to the ``spacebot`` command line."""
    p = add_command(
        subparsers,
        "orchid",
        "ORCHID (thesis ch. 5): train a task's policy with PPO while a design "
        "distribution follows the gradient of the learned value through the "
        "differentiable simulation. --task space-robot/<mission> runs the hard-gated "
        "mission variant (one policy per sub-mission, one shared design).",
    )
    add_arguments(p)
    p.set_defaults(func=_run)
    b = add_command(
        subparsers,
        "baselines",
        "ORCHID's baselines (thesis sec. 5.2.2): every trial fixes a design, trains "
        "a controller on it from scratch and scores it. A rerun with the same "
        "--out skips the finished trials.",
    )
    add_baseline_arguments(b)
    b.set_defaults(func=_run_baselines)


# ---------------------------------------------------------------------------------------------
# Runs
# ---------------------------------------------------------------------------------------------


def is_mission_task(task: str) -> bool:
    """``space-robot/<mission>`` (no sub-mission): the hard-gated mission run."""
    parts = str(task).split("/")
    return len(parts) == 2 and parts[0] == "space-robot"


def run_tag(
    task: str,
    controller: str,
    horizon: int | str,
    seed: int,
    physics_only: bool = False,
    critic_design: bool = False,
) -> str:
    """The default run-folder name of ``spacebot orchid`` (under ``runs/orchid/``)."""
    tag = ("_physics" if physics_only else "") + ("_critic-design" if critic_design else "")
    return f"{task.replace('/', '-')}_{controller}_k{horizon}{tag}_s{seed}"


def _with_options(cfg: Any, args: argparse.Namespace, **ppo: Any) -> Any:
    """``cfg`` with ``ppo`` fields (and ``--save-interval``) and the ``--design`` robot."""
    import dataclasses

    from warp_spacebot.tadah.design_file import design_option
    from warp_spacebot.training.orchid.design_space import apply_design

    if getattr(args, "save_interval", None) is not None:
        ppo["save_interval"] = args.save_interval
    if ppo:
        cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **ppo))
    return apply_design(cfg, design_option(getattr(args, "design", None)))


def _design_text(design: Mapping[str, float], std: Mapping[str, float] | None = None) -> str:
    """The summary line's design: ``name value`` (``(std s)`` each with ``std``), comma-separated
    (3 decimals)."""
    return ", ".join(
        f"{k} {v:.3f}" + ("" if std is None else f" (std {std[k]:.3f})") for k, v in design.items()
    )


def _in_run_folder(out: str, command: str, train: Callable[[], Any]) -> Any:
    """``train()`` holding the lock of run folder ``out`` (checked first; one writer)."""
    check_out_folder(out)
    from warp_spacebot.training.run_lock import run_lock

    with run_lock(out, command):
        return train()


def _run(args: argparse.Namespace) -> int:
    check_task(args.task, missions=True)
    parts = str(args.task).split("/")
    if getattr(args, "design", None) is not None and parts[0] != "space-robot":
        raise UsageError(f"--design needs a space-robot task; got --task {args.task!r}")
    if is_mission_task(args.task):  # a mission: hard gating (sec. 5.2.1)
        return run_mission(args)
    if args.compare:
        raise UsageError(f"--compare needs --task space-robot/<mission>; got --task {args.task!r}")
    return run_orchid(args)


def run_orchid(args: argparse.Namespace) -> int:
    """``spacebot orchid`` on a registered task from parsed arguments (``args.out``: the run
    folder)."""
    from warp_spacebot.training.orchid import orchid_config, train_orchid

    physics = getattr(args, "physics_gradient_only", False)
    critic_design = getattr(args, "critic_design_input", False)
    with user_errors():  # every argument is checked before the training starts
        cfg = orchid_config(
            args.task,
            args.preset,
            critic_design_input=critic_design,
            horizon=args.horizon,
            controller=args.controller,
            critic_design_gradient=not physics,
        )
        cfg = _with_options(cfg, args, seed=args.seed)
        if args.controller == "pid":
            from warp_spacebot.envs.registry import get_task
            from warp_spacebot.training.orchid.pid_policy import pid_spec_for

            pid_spec_for(get_task(args.task).env_class)
    out = args.out or os.path.join(
        "runs",
        "orchid",
        run_tag(args.task, args.controller, args.horizon, args.seed, physics, critic_design),
    )
    res = _in_run_folder(
        out,
        "orchid",
        lambda: train_orchid(cfg, iterations=args.iterations, out_dir=out, preset=args.preset),
    )
    print(
        f"ORCHID {args.task} k={args.horizon}: {res.env_steps} env steps in {res.seconds:.1f} s; "
        f"final design {_design_text(res.design, res.design_std)}; eval mean return "
        f"{res.metrics['mean_return']:.1f}; report in {out}"
    )
    return 0


def run_mission(args: argparse.Namespace) -> int:
    """``spacebot orchid --task space-robot/<mission>`` from parsed arguments (``args.out``:
    the run folder, default ``runs/orchid/<task>_k<horizon>_s<seed>``)."""
    from warp_spacebot.training.orchid import mission as om
    from warp_spacebot.training.orchid.mission_report import compare_md, scores_md

    mission = args.task.split("/")[1]
    if getattr(args, "controller", "ppo") != "ppo":
        raise UsageError(
            f"--controller {args.controller!r}: the hard-gated mission trains "
            "PPO actors only; allowed: ppo"
        )
    over = {
        "seed": args.seed,
        "horizon": args.horizon,
        "critic_design_gradient": not getattr(args, "physics_gradient_only", False),
        "critic_design_input": getattr(args, "critic_design_input", False),
    }
    with user_errors():  # the mission, preset and options, before any training
        cfg = _with_options(om.mission_orchid_config(mission, args.preset, **over), args)
    tag = args.task.replace("/", "-")
    if getattr(args, "compare", False) and getattr(args, "design", None) is not None:
        raise UsageError(
            "--design and --compare are not allowed together: --compare "
            "trains the mission's default Ta-DAH robot beside ORCHID"
        )
    if getattr(args, "compare", False):
        out = args.out or os.path.join("runs", "orchid", f"{tag}_compare_s{args.seed}")
        res = _in_run_folder(
            out,
            "orchid",
            lambda: om.compare_mission(
                mission, args.preset, args.seed, out_dir=out, iterations=args.iterations
            ),
        )
        print(compare_md(res))
        print(f"comparison in {out}")
        return 0
    out = args.out or os.path.join("runs", "orchid", f"{tag}_k{args.horizon}_s{args.seed}")
    res = _in_run_folder(
        out, "orchid", lambda: om.train_mission_orchid(cfg, out_dir=out, iterations=args.iterations)
    )
    print(
        f"hard-gated ORCHID {args.task}: {res.report['iterations']} iterations in "
        f"{res.seconds:.1f} s; final design {_design_text(res.design)}\n"
        f"{scores_md(res.report['scores'])}report in {out}"
    )
    return 0


def _run_baselines(args: argparse.Namespace) -> int:
    check_task(args.task)
    return run_baselines(args)


def run_baselines(args: argparse.Namespace) -> int:
    """``spacebot baselines`` from parsed arguments (``args.out`` is the run folder)."""
    import torch

    from warp_spacebot.envs.registry import get_task
    from warp_spacebot.training.orchid.baselines import (
        BaselineConfig,
        check_trial_count,
        run_baseline,
    )
    from warp_spacebot.training.orchid.pid_policy import pid_spec_for
    from warp_spacebot.training.parallel import resolve_backend

    torch.set_num_threads(1)
    controller = getattr(args, "controller", "ppo")
    with user_errors():  # every argument is checked before the first trial
        cfg = BaselineConfig(
            task=args.task,
            method=args.method,
            controller=controller,
            trials=args.trials,
            inner_iterations=args.inner_iterations,
            points=args.points,
            seed=args.seed,
            workers=getattr(args, "workers", 1),
            backend=getattr(args, "backend", "auto"),
        )
        cfg.resolved_design_space()
        check_trial_count(cfg)
        cfg.resolved_ppo()
        resolve_backend(cfg.backend, cfg.workers)
        if controller == "pid":
            pid_spec_for(get_task(cfg.task).env_class)
    # PPO searches keep their folder name of before the PID inner loop (they resume there)
    tag = "" if controller == "ppo" else f"_{controller}"
    out = args.out or os.path.join(
        "runs", "baselines", f"{args.task}_{args.method}{tag}_s{args.seed}"
    )
    report = _in_run_folder(out, "baselines", lambda: run_baseline(cfg, out_dir=out))
    best = report["best"]
    print(
        f"{args.method} ({controller.upper()}) on {args.task}: {len(report['trials'])} trials, "
        f"{report['env_steps']} env steps, {report['seconds']:.1f} s of inner runs in "
        f"{report['wall_seconds']:.1f} s wall ({report['backend']}, {cfg.workers} "
        f"worker(s)); best design {_design_text(best['design'])} (mean return "
        f"{best['mean_return']:.1f}); report in {out}"
    )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m warp_spacebot.cli.orchid --task CartPole-Thesis-v0 --preset quick``."""
    p = argparse.ArgumentParser(description="ORCHID: co-optimise design and policy.")
    add_arguments(p)
    return _run(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
