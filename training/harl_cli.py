"""``spacebot harl``: options only; training is imported when run."""

from __future__ import annotations

import argparse
import os

ALGO_CHOICES = ("harl-a", "harl", "hcp", "hcp-a", "ppo")

#: ``--vary`` for the cart-pole tasks (table 6.1): (design columns, low, high).
VARY = {
    "pole": ((1,), (0.5,), (10.0,)),
    "cart-pole": ((0, 1), (0.5, 0.5), (10.0, 10.0)),
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``spacebot harl`` options."""
    p.add_argument("--task", default="CartPoleSameMaterial-Thesis-v0", help="registered task")
    p.add_argument("--algo", default="harl-a", choices=ALGO_CHOICES,
                   help="harl-a / hcp-a: flow adversary on learning potential (sec. 6.1.2); "
                        "harl / hcp / ppo: morphology uniform per episode (sec. 6.2.3)")
    p.add_argument("--preset", default="quick", choices=("quick", "thesis"),
                   help="budget: quick (about a minute) or thesis (sec. 6.1.3, 1e6 steps)")
    p.add_argument("--vary", default="pole", choices=tuple(VARY),
                   help="cart-pole morphology (table 6.1): pole length, or cart mass and pole "
                        "length, in [0.5, 10]")
    p.add_argument("--failure-modes", action="store_true",
                   help="sec. 6.2.6: vary which sensors fail instead of the morphology")
    p.add_argument("--expert-checkpoint", default=None,
                   help="PPO checkpoint of the expert (default: train it at the nominal design)")
    p.add_argument("--seed", type=int, default=0, help="seed of torch, envs and samplers")
    p.add_argument("--out", default="harl_runs", help="parent folder of the run's outputs")
    p.add_argument("--tiny", action="store_true", help="a seconds-long smoke run")


def register(subparsers) -> None:
    """Add ``harl`` to the ``spacebot`` command line."""
    p = subparsers.add_parser(
        "harl", help="HARL / HARL-A: one policy for many morphologies (thesis ch. 6)"
    )
    add_arguments(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from warp_spacebot.training.harl import harl_config, run_harl

    columns, low, high = VARY[args.vary]
    cfg = harl_config(args.task, args.algo, args.preset, seed=args.seed,
                      columns=columns, low=low, high=high,
                      failure_modes=args.failure_modes,
                      expert_checkpoint=args.expert_checkpoint)  # fmt: skip
    what = "failure" if args.failure_modes else args.vary
    tag = f"{args.task}_{what}_{args.algo}_s{args.seed}"
    out = os.path.join(args.out, tag)
    rep = run_harl(cfg, out, tiny=args.tiny)
    expert = rep.get("expert_mean_return")
    extra = "" if expert is None else f" (frozen expert {expert:.1f})"
    print(f"{args.algo} on {args.task}: {rep['policy_iterations']} PPO iterations in "
          f"{rep['seconds']:.1f} s; mean return on {len(rep['returns'])} test morphologies "
          f"{rep['mean_return']:.1f}{extra}; report in {os.path.join(out, 'report.json')}")
    return 0
