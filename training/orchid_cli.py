"""``spacebot orchid`` and ``spacebot baselines``: options only; training is imported when run."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from warp_spacebot.cli import positive_int, seed_int

#: Gradient horizon meaning "back to the episode's first stored step" (as in the orchid module).
EPISODE = "episode"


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


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``spacebot orchid`` options."""
    p.add_argument(
        "--task",
        default="CartPole-Thesis-v0",
        help="registered task name, or space-robot/<mission> (e.g. "
        "space-robot/inner-bp) for the hard-gated mission run",
    )
    p.add_argument(
        "--controller",
        default="ppo",
        choices=("ppo", "pid"),
        help="ppo: MLP policy (algorithm 1); pid: PID gains (algorithm 2)",
    )
    p.add_argument(
        "--horizon",
        type=_horizon,
        default=1,
        help=f"gradient horizon k [steps]: an int >= 1 or {EPISODE!r}",
    )
    p.add_argument(
        "--preset",
        default="quick",
        choices=("quick", "thesis"),
        help="budget: quick (minutes) or thesis (sec. 5.1.6)",
    )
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
    p.add_argument("--seed", type=seed_int, default=0, help="seed of torch and the envs")
    p.add_argument(
        "--out",
        default=None,
        help="run folder (a rerun with the same folder resumes; default "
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
    p.add_argument(
        "--design",
        default=None,
        metavar="FILE",
        help="space-robot tasks: start from this robot (a design file of spacebot tadah): "
        "the envs fly it and the design distribution starts at it",
    )
    p.add_argument(
        "--compare",
        action="store_true",
        help="space-robot/<mission> only: also train the Ta-DAH robot with plain "
        "PPO at the same budget and compare per sub-mission (table 5.4)",
    )


def register(subparsers) -> None:
    """Add ``orchid`` and ``baselines`` to the ``spacebot`` command line."""
    p = subparsers.add_parser(
        "orchid",
        help="ORCHID: co-optimise a task's design and its policy (thesis ch. 5)",
        description="ORCHID (thesis ch. 5): train a task's policy with PPO while a design "
        "distribution follows the gradient of the learned value through the "
        "differentiable simulation. --task space-robot/<mission> runs the hard-gated "
        "mission variant (one policy per sub-mission, one shared design).",
    )
    add_arguments(p)
    p.set_defaults(func=_run)
    b = subparsers.add_parser(
        "baselines",
        help="design search with a PPO or PID inner loop: grid, CMA-ES, random (thesis sec. 5.2.2)",
        description="ORCHID's baselines (thesis sec. 5.2.2): every trial fixes a design, trains "
        "a controller on it from scratch and scores it. A rerun with the same "
        "--out skips the finished trials.",
    )
    b.add_argument("--task", default="CartPole-Thesis-v0", help="registered task name")
    b.add_argument(
        "--method",
        default="random",
        choices=("grid", "cmaes", "random"),
        help="outer loop over the design space",
    )
    b.add_argument(
        "--controller",
        default="ppo",
        choices=("ppo", "pid"),
        help="inner loop: ppo (MLP policy) or pid (PID gains of algorithm 2, design "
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
    b.add_argument("--seed", type=seed_int, default=0, help="seed of the outer loop and the trials")
    b.add_argument(
        "--out",
        default=None,
        help="run folder (a rerun with the same folder resumes; default "
        "runs/baselines/<task>_<method>[_pid]_s<seed>)",
    )
    b.add_argument(
        "--workers",
        type=positive_int,
        default=1,
        help="inner runs at the same time (processes or Ray CPUs)",
    )
    b.add_argument(
        "--backend",
        default="auto",
        choices=("auto", "ray", "process", "serial"),
        help="auto: Ray if installed and workers > 1, else processes, else serial",
    )
    b.set_defaults(func=_run_baselines)


def _run(args: argparse.Namespace) -> int:
    from warp_spacebot.cli import check_task

    check_task(args.task, missions=True)
    parts = str(args.task).split("/")
    if getattr(args, "design", None) is not None and parts[0] != "space-robot":
        from warp_spacebot.errors import UsageError

        raise UsageError(f"--design needs a space-robot task; got --task {args.task!r}")
    if len(parts) == 2 and parts[0] == "space-robot":  # a mission: hard gating (sec. 5.2.1)
        from warp_spacebot.training.orchid_mission import run as run_mission

        return run_mission(args)
    if args.compare:
        from warp_spacebot.errors import UsageError

        raise UsageError(f"--compare needs --task space-robot/<mission>; got --task {args.task!r}")
    from warp_spacebot.training.orchid import run

    return run(args)


def _run_baselines(args: argparse.Namespace) -> int:
    from warp_spacebot.cli import check_task

    check_task(args.task)
    from warp_spacebot.training.baselines import run_cli

    return run_cli(args)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m warp_spacebot.training.orchid_cli --task CartPole-Thesis-v0 --preset quick``."""
    p = argparse.ArgumentParser(description="ORCHID: co-optimise design and policy.")
    add_arguments(p)
    return _run(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
