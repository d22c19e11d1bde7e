"""``spacebot usd ...``: write and look at the package's USD stages.

* ``spacebot usd build-assets [--out DIR]``: regenerate ``usd_assets/`` (modules, telescope,
  thesis robots).
* ``spacebot usd robot (--thesis NAME | --form-factor FF | --base-dims DX DY DZ
  --base-mass M) [--links L1 .. LNm] [--payload KIND] -o OUT.usda``: one robot design.
* ``spacebot usd rollout [--robot NAME ...] [--task TASK] [--duration S] [--dt S]
  [--env-ids I ...] [--telescope PATH | --no-telescope] -o OUT.usda``: simulate the table 3.3
  trajectory of TASK with computed-torque feed-forward
  (:func:`warp_spacebot.usd.reference.simulate_reference`), one env per robot, and write the
  rollout over the telescope.
* ``spacebot usd render STAGE -o PNG [--frames N]``: a matplotlib picture.
* ``spacebot usd validate STAGE ...``: run every ``UsdValidation`` validator and report each
  stage (a missing or unreadable one is reported as an error; exit code 2 then, 1 for a stage
  with validation errors, 0 when all are clean).

All writers are atomic; a failed export leaves no file behind. Inputs and outputs are checked
before any work (``spacebot usd <cmd>: error: ...``, exit code 2).
"""

from __future__ import annotations

import sys
from pathlib import Path

from warp_spacebot.arguments import (
    bounded_int,
    check_in_file,
    check_out_file,
    check_out_folder,
    positive_float,
    user_errors,
)
from warp_spacebot.cli.common import add_command
from warp_spacebot.errors import UsageError

#: Most ``--frames`` of a rollout strip: each is a 3-inch panel at 110 dpi, and matplotlib
#: refuses pictures wider than 65536 px (about 190 panels), after the stage was read.
MAX_FRAMES = 100

#: File suffixes of the stages the commands read and write.
STAGE_SUFFIXES = (".usda", ".usd", ".usdc")

__all__ = ["register", "default_assets_dir"]


def default_assets_dir() -> Path:
    """``usd_assets/`` of this checkout (next to the package), else ``./usd_assets``."""
    here = Path(__file__).resolve().parents[2] / "usd_assets"
    return here if here.exists() else Path("usd_assets")


def _design_from_args(args):
    from warp_spacebot.design import RobotDesign
    from warp_spacebot.missions.designs import thesis_designs
    from warp_spacebot.missions.payloads import payload_spec

    kw = {}
    if args.links is not None:
        kw["link_lengths"] = tuple(args.links)
    if args.thesis is not None:
        designs = thesis_designs()
        if args.thesis not in designs:
            raise ValueError(
                f"--thesis {args.thesis!r} is not allowed: choose one of {sorted(designs)}"
            )
        design = designs[args.thesis].replace(**kw) if kw else designs[args.thesis]
    elif args.form_factor is not None:
        design = RobotDesign.from_form_factor(args.form_factor, base_mass=args.base_mass, **kw)
    elif args.base_dims is not None and args.base_mass is not None:
        design = RobotDesign(base_dims=tuple(args.base_dims), base_mass=args.base_mass, **kw)
    else:
        raise ValueError("give --thesis NAME, --form-factor FF, or --base-dims and --base-mass")
    if args.payload is not None:
        design = design.replace(payload=payload_spec(args.payload).as_design_payload())
    return design


def _cmd_build_assets(args) -> int:
    """Regenerate the committed usd_assets/ tree (module stages, the telescope, the thesis
    robots)."""
    from warp_spacebot.usd import build_assets

    out = Path(args.out) if args.out else default_assets_dir()
    check_out_folder(out)
    for p in build_assets(out):
        print(p)
    return 0


def _cmd_robot(args) -> int:
    """Write one robot design (a thesis design, a form factor or explicit base dims and mass)
    as a UsdPhysics articulation."""
    from warp_spacebot.usd import write_robot_stage

    check_out_file(args.output, "--output", STAGE_SUFFIXES)
    with user_errors():
        design = _design_from_args(args)
    name = args.name or (
        "".join(w.capitalize() for w in args.thesis.split("_")) if args.thesis else "Robot"
    )
    from pxr import Sdf

    if not Sdf.Path.IsValidIdentifier(name):  # the stage's default prim
        raise UsageError(
            f"--name {name!r} is not allowed: a USD identifier (letters, digits, underscores, "
            "not starting with a digit)"
        )
    print(write_robot_stage(args.output, design, name=name))
    return 0


def _cmd_rollout(args) -> int:
    """Simulate a table 3.3 trajectory with computed-torque feed-forward (one env per robot)
    and write the rollout over the telescope."""
    from warp_spacebot.missions.designs import thesis_designs
    from warp_spacebot.usd import write_rollout_stage

    check_out_file(args.output, "--output", STAGE_SUFFIXES)
    if args.telescope is not None:
        check_in_file(args.telescope, "--telescope", "a telescope stage (.usda)")
        # the rollout references the stage's default prim: a stage USD cannot open or one
        # without a default prim is refused now, not after the simulation
        tel = _open_stage(args.telescope, "--telescope")
        if not tel.GetDefaultPrim():
            raise UsageError(
                f"--telescope {args.telescope!r} has no default prim; allowed: a stage with "
                "one (as usd_assets/telescope.usda)"
            )
    if args.task not in ROLLOUT_TASKS:
        raise UsageError(
            f"--task {args.task!r} is not allowed; allowed: {', '.join(ROLLOUT_TASKS)}"
        )
    known = thesis_designs()
    names = args.robot or ["tadah_inner_bp"]
    for n in names:
        if n not in known:
            raise UsageError(f"--robot {n!r} is not allowed: choose one of {sorted(known)}")
    designs = [known[n] for n in names]
    from warp_spacebot.missions.trajectories import trajectory_steps

    try:  # the sample count is bounded before the simulation
        trajectory_steps(args.duration, args.dt)
    except ValueError as exc:
        raise UsageError(f"--duration / --dt: {exc}") from None
    for i in args.env_ids or ():
        if not 0 <= i < len(designs):
            raise UsageError(
                f"--env-ids {i} is not allowed: choose from 0..{len(designs) - 1} "
                "(one env per --robot)"
            )
    from warp_spacebot.usd.reference import simulate_reference

    q_traj, _ = simulate_reference(designs, args.task, args.duration, args.dt)
    telescope = None if args.no_telescope else (args.telescope or "default")
    print(
        write_rollout_stage(
            args.output, designs, q_traj, args.dt, env_ids=args.env_ids, telescope=telescope
        )
    )
    return 0


def _cmd_render(args) -> int:
    """Render a stage to a PNG with matplotlib (a strip of frames for a rollout)."""
    check_in_file(args.stage, "STAGE", "a .usda stage written by spacebot")
    check_out_file(args.output, "--output", (".png",))
    from warp_spacebot.usd import render_stage

    with user_errors():  # a file that is no stage
        _open_stage(args.stage)
    print(render_stage(args.stage, args.output, frames=args.frames))
    return 0


def _open_stage(path: str, arg: str = "STAGE"):
    """Open a stage; ``UsageError`` naming ``arg`` and the file when USD cannot read it."""
    from pxr import Tf, Usd

    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as exc:
        last = str(exc).strip().splitlines()[-1] if str(exc).strip() else ""
        why = last.rsplit(" : ", 1)[-1].strip().strip("'")  # USD's own words, without its file
        raise UsageError(f"{arg} {str(path)!r} cannot be opened by USD ({why[:160]})") from None
    if stage is None:
        raise UsageError(f"{arg} {str(path)!r} cannot be opened by USD")
    return stage


def _cmd_validate(args) -> int:
    """Run every UsdValidation validator on each stage and report it (exit code 0: all clean,
    1: validation errors, 2: a stage could not be opened)."""
    from warp_spacebot.usd import validate_stage

    bad = unreadable = 0
    for path in args.stages:
        try:
            check_in_file(path, "STAGE", "an existing stage file")
            stage = _open_stage(path)
        except UsageError as exc:
            print(f"spacebot usd validate: error: {exc}", file=sys.stderr)
            unreadable += 1
            continue
        errors = validate_stage(stage)
        print(f"{path}: {'ok' if not errors else f'{len(errors)} errors'}")
        for e in errors:
            print(f"  {e}")
        bad += bool(errors)
    return 2 if unreadable else 1 if bad else 0


#: Table 3.3 tasks of ``spacebot usd rollout``.
ROLLOUT_TASKS = ("fine_manipulation", "grasp", "relocate")


def _subcommand(sub, name: str, func, help: str):
    """The parser of ``spacebot usd <name>``, run by ``func`` (its docstring: the description)."""
    p = sub.add_parser(name, help=help, description=" ".join(func.__doc__.split()))
    p.set_defaults(func=func)
    return p


def register(subparsers) -> None:
    """Add the ``usd`` command and its subcommands to the ``spacebot`` parser."""
    usd = add_command(
        subparsers,
        "usd",
        "Write, render and validate the package's USD "
        "stages: the telescope and module assets, robot "
        "designs, simulated rollouts.",
    )
    sub = usd.add_subparsers(dest="usd_command", required=True, metavar="<usd command>")

    p = _subcommand(sub, "build-assets", _cmd_build_assets, "regenerate usd_assets/")
    p.add_argument("--out", help="output folder (default: usd_assets/ of this checkout)")

    p = _subcommand(sub, "robot", _cmd_robot, "write one robot design as a UsdPhysics articulation")
    p.add_argument(
        "--thesis",
        help="a thesis design: tadah_inner_bp, tadah_outer_bp, tadah_pm, "
        "orchid_inner_bp, orchid_outer_bp, orchid_pm",
    )
    p.add_argument("--form-factor", help="table 3.4 form factor, e.g. 24U")
    p.add_argument(
        "--base-dims", type=positive_float, nargs=3, metavar=("DX", "DY", "DZ"), help="base box [m]"
    )
    p.add_argument("--base-mass", type=positive_float, help="base mass [kg]")
    p.add_argument("--links", type=float, nargs="+", help="link lengths l1..lNm [m] (l1 = 0)")
    p.add_argument("--payload", help="none, bp_module, pm_subassembly_3, pm_subassembly_4")
    p.add_argument("--name", help="default prim name")
    p.add_argument("-o", "--output", required=True, help="output .usda")

    p = _subcommand(
        sub, "rollout", _cmd_rollout, "simulate a table 3.3 trajectory and write it as USD"
    )
    p.add_argument(
        "--robot",
        action="append",
        help="thesis design name (repeat: one env each; default tadah_inner_bp)",
    )
    p.add_argument(
        "--task", default="fine_manipulation", choices=ROLLOUT_TASKS, help="table 3.3 trajectory"
    )
    p.add_argument("--duration", type=positive_float, default=2.0, help="duration [s]")
    p.add_argument("--dt", type=positive_float, default=0.01, help="step [s]")
    p.add_argument("--env-ids", type=int, nargs="+", help="envs to write (default all)")
    p.add_argument(
        "--telescope",
        help="telescope stage to reference (default: usd_assets/telescope.usda of this checkout)",
    )
    p.add_argument("--no-telescope", action="store_true", help="robots only")
    p.add_argument("-o", "--output", required=True, help="output .usda")

    p = _subcommand(sub, "render", _cmd_render, "a matplotlib picture of a stage")
    p.add_argument("stage", help="a .usda written by spacebot")
    p.add_argument("-o", "--output", required=True, help="output .png")
    p.add_argument(
        "--frames",
        type=bounded_int(MAX_FRAMES, "a strip panel is 330 px wide"),
        default=6,
        help=f"frames in a rollout strip, at most {MAX_FRAMES}",
    )

    p = _subcommand(sub, "validate", _cmd_validate, "run every UsdValidation validator")
    p.add_argument("stages", nargs="+", metavar="STAGE", help="stage files")


if __name__ == "__main__":  # pragma: no cover
    from warp_spacebot.cli import main

    sys.exit(main(["usd", *sys.argv[1:]]))
