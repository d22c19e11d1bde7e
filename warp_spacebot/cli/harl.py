"""``spacebot harl``: options only; training is imported when run."""

from __future__ import annotations

import argparse
import importlib.util
import os

from warp_spacebot.arguments import check_in_file, check_out_folder, user_errors
from warp_spacebot.cli import check_task
from warp_spacebot.cli.common import add_command, add_out, add_preset, add_seed
from warp_spacebot.errors import UsageError
from warp_spacebot.training.harl.settings import (
    BIPEDAL_MODULE,
    BIPEDAL_VARY,
    DEFAULT_TASK,
    SPACE_ROBOT_VARY,
    VARY,
)

ALGO_CHOICES = ("harl-a", "harl", "hcp", "hcp-a", "ppo")


def _bipedal_available() -> bool:
    # look for the file: find_spec on the submodule would import warp_spacebot.envs (and Warp)
    # just to build the option list
    spec = importlib.util.find_spec("warp_spacebot")
    roots = list(spec.submodule_search_locations or []) if spec is not None else []
    return any(os.path.isfile(os.path.join(r, "envs", "bipedal_walker.py")) for r in roots)


def vary_choices() -> tuple[str, ...]:
    """The ``--vary`` values: cart-pole, space robot and (once its module exists) BipedalWalker."""
    legs = tuple(BIPEDAL_VARY) if _bipedal_available() else ()
    return (*VARY, SPACE_ROBOT_VARY, *legs)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``spacebot harl`` options."""
    p.add_argument("--task", default=None,
                   help="registered task (default: the --vary setting's, "
                        "CartPoleSameMaterial-Thesis-v0 for pole / cart-pole)")  # fmt: skip
    p.add_argument(
        "--algo",
        default="harl-a",
        choices=ALGO_CHOICES,
        help="harl-a / hcp-a: flow adversary on learning potential (sec. 6.1.2); "
        "harl / hcp / ppo: morphology uniform per episode (sec. 6.2.3)",
    )
    add_preset(p, "budget: quick (minutes) or thesis (sec. 6.1.3, 1e6 steps)")
    p.add_argument(
        "--vary",
        default="pole",
        choices=vary_choices(),
        help="morphology: cart-pole pole length, or cart mass and pole length, in "
        "[0.5, 10] (table 6.1); design-2pct: the space robot's [l2, l3, l4, dx, "
        "dy, dz, m_sc] within +-2 %% (sec. 6.2.7); leg-<1|8>d-<A|B|C>: "
        "BipedalWalker leg scale, whole or per segment (table 6.1)",
    )
    p.add_argument(
        "--failure-modes",
        action="store_true",
        help="sec. 6.2.6: vary which sensors fail instead of the morphology",
    )
    p.add_argument(
        "--expert-checkpoint",
        default=None,
        metavar="FILE",
        help="PPO checkpoint (model_<it>.pt) of the expert, read weights-only "
        "(default: train it at the nominal design)",
    )
    p.add_argument(
        "--orchid-run",
        default=None,
        metavar="DIR",
        help="with --vary design-2pct: a hard-gated ORCHID mission run folder "
        "(spacebot orchid --task space-robot/<mission>); the range is centred "
        "on its final design, the expert is its frozen sub-mission policy (no "
        "expert training) and the env settings are the run's (sec. 6.2.7); "
        "--task defaults to space-robot/<its mission>/relocate",
    )
    add_seed(p, 0, "seed of torch, envs and samplers")
    add_out(
        p,
        "run folder (a rerun with the same folder resumes; default "
        "runs/harl/<task>_<vary>_<algo>_s<seed>)",
    )
    p.add_argument(
        "--no-resume",
        action="store_true",
        help="start afresh even if the run folder holds an interrupted run",
    )
    p.add_argument("--tiny", action="store_true", help="a seconds-long smoke run")


def register(subparsers) -> None:
    """Add ``harl`` to the ``spacebot`` command line."""
    p = add_command(
        subparsers,
        "harl",
        "HARL (thesis ch. 6): a modification network on top of a frozen expert "
        "learns one policy for a range of morphologies; HARL-A draws them from a "
        "flow adversary that seeks high learning potential. The expert is trained "
        "at the nominal design first (or read from --expert-checkpoint / "
        "--orchid-run).",
    )
    add_arguments(p)
    p.set_defaults(func=_run)


def setting(vary: str, task: str, preset: str, orchid_run: str | None = None) -> dict:
    """The :func:`~warp_spacebot.training.harl.harl_config` overrides of ``--vary``
    (``orchid_run``: the space robot centred on an ORCHID mission run, its policy the expert)."""
    if orchid_run is not None and vary != SPACE_ROBOT_VARY:
        raise ValueError(f"--orchid-run needs --vary {SPACE_ROBOT_VARY}; got --vary {vary}")
    if vary in VARY:
        columns, low, high = VARY[vary]
        return {"task": task, "columns": columns, "low": low, "high": high}
    if vary == SPACE_ROBOT_VARY:
        from warp_spacebot.training.harl import space_robot_setting

        return space_robot_setting(
            task, fraction=0.02, quick=preset == "quick", orchid_run=orchid_run
        )
    if vary in BIPEDAL_VARY:
        if not _bipedal_available():
            raise ValueError(f"--vary {vary} needs {BIPEDAL_MODULE}, which is not installed")
        import importlib

        dim, name = BIPEDAL_VARY[vary]
        columns, low, high = importlib.import_module(BIPEDAL_MODULE).morphology(dim, name)
        return {
            "task": task,
            "columns": tuple(int(c) for c in columns),
            "low": tuple(float(x) for x in low),
            "high": tuple(float(x) for x in high),
        }
    raise ValueError(f"--vary {vary!r} is invalid; allowed: {vary_choices()}")


def _run(args: argparse.Namespace) -> int:
    from warp_spacebot.training.harl import harl_config, run_harl

    orchid_run = getattr(args, "orchid_run", None)
    if orchid_run is not None and args.expert_checkpoint is not None:
        raise UsageError(
            "--orchid-run and --expert-checkpoint are both given; allowed: one "
            "(--orchid-run's expert is the ORCHID sub-mission policy)"
        )
    if orchid_run is not None and not os.path.isdir(orchid_run):
        raise UsageError(
            f"--orchid-run {orchid_run!r} is not a folder; allowed: the run folder "
            "of spacebot orchid --task space-robot/<mission>"
        )
    if args.expert_checkpoint is not None:
        from warp_spacebot.training.checkpoint import load_checkpoint

        check_in_file(
            args.expert_checkpoint,
            "--expert-checkpoint",
            "an rsl_rl checkpoint (model_<it>.pt) of the expert",
        )
        load_checkpoint(args.expert_checkpoint)  # weights only: a crafted pickle stops here
    with user_errors():  # every argument and input file is checked before the training
        task = args.task or (_orchid_default_task(orchid_run) if orchid_run is not None
                             else DEFAULT_TASK[args.vary])  # fmt: skip
        check_task(task, "--task" if args.task else "the task of --vary / --orchid-run")
        over = setting(args.vary, task, args.preset, orchid_run)
        if args.expert_checkpoint is not None:
            over["expert_checkpoint"] = args.expert_checkpoint
        cfg = harl_config(algo=args.algo, preset=args.preset, seed=args.seed,
                          failure_modes=args.failure_modes, **over)  # fmt: skip
    if not args.failure_modes:  # before the expert trains: the columns must fit the task
        _check_vary_fits(args.vary, task, over)
    what = "failure" if args.failure_modes else args.vary
    if orchid_run is not None:
        what += "-orchid"
    tag = f"{task.replace('/', '-')}_{what}_{args.algo}_s{args.seed}"
    out = args.out or os.path.join("runs", "harl", tag)
    check_out_folder(out)
    from warp_spacebot.training.run_lock import run_lock

    with run_lock(out, "harl"):  # one writer per run folder
        rep = run_harl(cfg, out, tiny=args.tiny, resume=not args.no_resume)
    expert = rep.get("expert_mean_return")
    extra = "" if expert is None else f" (frozen expert {expert:.1f})"
    print(
        f"{args.algo} on {task}: {rep['policy_iterations']} PPO iterations in "
        f"{rep['seconds']:.1f} s; mean return on {len(rep['returns'])} test morphologies "
        f"{rep['mean_return']:.1f}{extra}; report in {os.path.join(out, 'report.json')}"
    )
    return 0


def _check_vary_fits(vary: str, task: str, over: dict) -> None:
    """``UsageError`` unless ``--vary``'s design columns are columns of ``task``'s design
    (``BatchedEnv.design_names``; read from the class or the config, no env is built)."""
    from warp_spacebot.envs.registry import get_task

    spec = get_task(task)
    names = tuple(spec.env_class.design_names)
    if not names:  # the space robot names its columns per joint count (sim.DesignLayout)
        cfg = spec.make_env_cfg(num_envs=1)
        if not hasattr(cfg, "resolved_design"):
            return  # columns known only to a built env: its own check reports them
        from warp_spacebot.sim import DesignLayout

        names = tuple(DesignLayout(cfg.resolved_design().nm).names())
    columns = tuple(over.get("columns", ()))
    bad = [c for c in columns if not 0 <= int(c) < len(names)]
    if bad:
        raise UsageError(
            f"--vary {vary} varies design columns {list(columns)}, but --task {task!r} has "
            f"{len(names)} design column(s) {list(names)}; allowed: a --vary of this task's "
            f"design (the default task of --vary {vary} is {DEFAULT_TASK[vary]!r})"
        )


def _orchid_default_task(orchid_run: str) -> str:
    """``space-robot/<mission of the run>/relocate``."""
    from warp_spacebot.config_io import load_json

    path = os.path.join(orchid_run, "config.json")
    if not os.path.isfile(path):
        raise UsageError(
            f"--orchid-run {orchid_run!r} has no config.json; allowed: the folder "
            "of a hard-gated ORCHID mission run"
        )
    conf = load_json(
        path,
        lambda why: UsageError(
            f"--orchid-run: {path!r} cannot be read ({why}); allowed: the config.json of a "
            "hard-gated ORCHID mission run"
        ),
    )
    if not isinstance(conf, dict) or "mission" not in conf:
        raise UsageError(
            f"--orchid-run: {path!r} has no 'mission'; allowed: the config.json "
            "of a hard-gated ORCHID mission run"
        )
    from warp_spacebot.missions.names import mission_name

    try:
        mission = mission_name(conf["mission"])
    except ValueError as exc:
        raise UsageError(f"--orchid-run: {path!r}: {exc}") from None
    return f"space-robot/{mission}/relocate"
