"""One roll-out loop: a policy on a batched env for a number of episodes, per-episode records.

A policy is any callable ``observations dict -> (N, A) actions`` (rsl_rl's inference
policy, :class:`warp_spacebot.control.Oracle`, a lambda). :func:`rollout` runs rounds of one
episode per env (every env reset at the start of a round, finished envs ignored until the
round ends) and returns one :class:`EpisodeRecord` per episode; :func:`summarize` turns them
into the numbers every report uses.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

__all__ = ["EpisodeRecord", "rollout", "summarize", "END_CAUSES"]

#: Episode end causes, in the space robot's event order (other envs: success never,
#: ``terminated`` -> ``"failure"``).
END_CAUSES = ("success", "collision", "actuator_limit", "time_limit", "nonfinite", "failure")


@dataclass(frozen=True)
class EpisodeRecord:
    """One finished episode.

    Attributes:
        episode_return: Undiscounted return.
        length: Steps [-].
        success: The requirement was met (space robot) or never (other envs).
        end: The cause, one of :data:`END_CAUSES`.
        final_distance: Moving element to target at the end [m] (space robot; NaN elsewhere).
    """

    episode_return: float
    length: int
    success: bool
    end: str
    final_distance: float

    def as_dict(self) -> dict[str, Any]:
        """The record as a JSON-ready dict."""
        return asdict(self)


def _causes(env, term: torch.Tensor, trunc: torch.Tensor, extras: dict) -> list[str]:
    events = extras.get("events")
    out = []
    for k in range(env.num_envs):
        if events is not None:
            row = events[k].tolist()
            if row[0]:
                out.append("success")
                continue
            if bool(trunc[k]) and not bool(term[k]):
                out.append("time_limit")
                continue
            named = [n for n, f in zip(END_CAUSES[1:5], row[1:5], strict=True) if f]
            if named:
                out.append(named[0])
                continue
        out.append("time_limit" if bool(trunc[k]) and not bool(term[k]) else "failure")
    return out


def rollout(env, policy: Callable[[dict], torch.Tensor], episodes: int | None = None, *,
            on_step: Callable[[], None] | None = None) -> list[EpisodeRecord]:
    """Run ``policy`` on ``env`` (a :class:`~warp_spacebot.envs.base.BatchedEnv`) for
    ``episodes`` episodes (default: one per env), under ``torch.inference_mode``.

    Args:
        env: The native env (not an adapter); it is reset at the start of every round.
        policy: ``obs -> (N, A)`` actions.
        episodes: Number of episodes (rounds of ``num_envs``; the last round's extra
            episodes are dropped).
        on_step: Called after every env step (progress bars, recorders).

    Returns:
        The records in env order, round after round.
    """
    n = env.num_envs
    episodes = n if episodes is None else int(episodes)
    if episodes < 1:
        raise ValueError(f"episodes={episodes!r} is not allowed: give an int >= 1")
    records: list[EpisodeRecord] = []
    target = getattr(env, "target_observation", None)
    with torch.inference_mode():
        for _ in range(math.ceil(episodes / n)):
            obs, _ = env.reset()
            done = torch.zeros(n, dtype=torch.bool)
            ret = torch.zeros(n, dtype=torch.float64)
            length = torch.zeros(n, dtype=torch.long)
            ends: list[str | None] = [None] * n
            dist = np.full(n, np.nan)
            for _ in range(env.max_episode_length):
                obs, rew, term, trunc, extras = env.step(policy(obs))
                live = ~done
                ret[live] += rew[live].double().cpu()
                length[live] += 1
                end = live & (term | trunc).cpu()
                if bool(end.any()):
                    causes = _causes(env, term, trunc, extras)
                    d = target()[:, :3].norm(dim=1).cpu().numpy() if target else None
                    for k in end.nonzero().squeeze(-1).tolist():
                        ends[k] = causes[k]
                        if d is not None:
                            dist[k] = float(d[k])
                done |= (term | trunc).cpu()
                if on_step is not None:
                    on_step()
                if bool(done.all()):
                    break
            for k in range(n):
                records.append(EpisodeRecord(float(ret[k]), int(length[k]),
                                             ends[k] == "success", ends[k] or "time_limit",
                                             float(dist[k])))
    return records[:episodes]


def summarize(records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """``{"episodes", "success_rate", "mean_return", "max_return", "mean_final_distance",
    "mean_length", "end_causes": {cause: fraction}}`` of the records."""
    if not records:
        raise ValueError("records=[] is not allowed: summarize at least one episode")
    rets = np.array([r.episode_return for r in records])
    dist = np.array([r.final_distance for r in records])
    counts = Counter(r.end for r in records)
    return {
        "episodes": len(records),
        "success_rate": float(np.mean([r.success for r in records])),
        "mean_return": float(rets.mean()),
        "max_return": float(rets.max()),
        "mean_final_distance": float(np.nanmean(dist)) if np.isfinite(dist).any() else None,
        "mean_length": float(np.mean([r.length for r in records])),
        "end_causes": {c: counts[c] / len(records) for c in END_CAUSES if counts[c]},
    }
