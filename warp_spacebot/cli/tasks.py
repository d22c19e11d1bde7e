"""``spacebot tasks``: the task registry, one task per line."""

from __future__ import annotations

import argparse

from warp_spacebot.cli.common import add_command

__all__ = ["register"]


def register(subparsers) -> None:
    """Add ``spacebot tasks``."""
    p = add_command(
        subparsers,
        "tasks",
        "The task registry, one task per line: name, observation and action sizes, description.",
    )
    p.set_defaults(func=_tasks)


def _tasks(args: argparse.Namespace) -> int:
    import gymnasium as gym

    from warp_spacebot.envs import get_task, names

    rows = []
    for name in names():
        spec = get_task(name)
        env = spec.make_env(num_envs=1)
        space = env.single_action_space
        act = (
            f"Discrete({space.n})"
            if isinstance(space, gym.spaces.Discrete)
            else f"Box({env.num_actions})"
        )
        rows.append((name, f"obs {env.obs_dim}", f"act {act}", spec.description))
        env.close()
    width = [max(len(r[k]) for r in rows) for k in range(3)]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r[:3], width, strict=True)) + "  " + r[3])
    return 0
