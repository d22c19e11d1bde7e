"""One roll-out loop: a policy on a batched env for a number of episodes, per-episode records.

A policy is any callable ``observations dict -> (N, A) actions`` (rsl_rl's inference
policy, :class:`warp_spacebot.control.Oracle`, a lambda). :func:`rollout` runs rounds of one
episode per env (every env reset at the start of a round, finished envs ignored until the
round ends) and returns one :class:`EpisodeRecord` per episode; :func:`summarize` turns them
into the numbers every report uses. :func:`rsl_rl_policy` adapts a policy of rsl_rl's
(``TensorDict -> continuous actions``) to any env, ``Discrete`` ones included.

Every evaluation loop of the package is this one: ``training.ppo.evaluate`` (means),
``training.harl.rollout_returns`` (per-env returns), ``training.orchid_mission.evaluate_mission``
and ``training.space_train`` (summaries).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from warp_spacebot.envs.adapters import continuous_to_discrete

__all__ = ["EpisodeRecord", "rollout", "rsl_rl_policy", "summarize", "end_causes", "END_CAUSES"]

#: Episode end causes, in the space robot's event order, then its deviation bound (the arm
#: tasks' base, a relocation's arm: ``extras["deviated"]``; other envs: ``terminated`` ->
#: ``"success"`` where the env's ``termination_is_success`` says termination is its goal,
#: e.g. MountainCar, else ``"failure"``).
END_CAUSES = (
    "success",
    "collision",
    "actuator_limit",
    "time_limit",
    "nonfinite",
    "deviation",
    "failure",
)


@dataclass(frozen=True)
class EpisodeRecord:
    """One finished episode.

    Attributes:
        episode_return: Undiscounted return.
        length: Steps [-].
        success: The requirement was met (space robot), the goal reached (an env whose
            termination is its goal, MountainCar), never elsewhere.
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


def end_causes(env, term: torch.Tensor, trunc: torch.Tensor, extras: dict) -> list[str]:
    """Each env's episode-end cause (one of :data:`END_CAUSES`) after a step that returned
    ``term``, ``trunc`` (N,) bool and ``extras`` (the space robot's ``"events"`` name the
    cause; other envs end by time limit, or by termination: ``"success"`` where the env's
    ``termination_is_success``, else ``"failure"``); meaningful where an episode ended.
    A collision outranks success: a step that met the requirement while colliding ends as
    ``"collision"`` (the env's kernel already clears its success flag then). A step past a
    deviation bound ends as ``"deviation"`` (the env clears its success flag then too) unless
    it also collided or went non-finite, the order of the env's own episode log."""
    events = extras.get("events")
    deviated = extras.get("deviated")
    out = []
    for k in range(env.num_envs):
        if events is not None:
            row = events[k].tolist()
            if row[0] and not row[1]:
                out.append("success")
                continue
            if bool(trunc[k]) and not bool(term[k]):
                out.append("time_limit")
                continue
            if deviated is not None and bool(deviated[k]) and not (row[1] or row[4]):
                out.append("deviation")  # as the env's own episode log names it
                continue
            named = [n for n, f in zip(END_CAUSES[1:5], row[1:5], strict=True) if f]
            if named:
                out.append(named[0])
                continue
        if bool(trunc[k]) and not bool(term[k]):
            out.append("time_limit")
        else:
            out.append("success" if getattr(env, "termination_is_success", False) else "failure")
    return out


def rsl_rl_policy(
    policy: Callable[[TensorDict], torch.Tensor], env
) -> Callable[[dict], torch.Tensor]:
    """``policy`` (rsl_rl's: a ``TensorDict`` of observation groups -> ``(N, A)`` continuous
    actions) as an ``obs dict -> env actions`` policy for :func:`rollout` on ``env``: the
    groups wrapped in a ``TensorDict`` of batch size ``[N]``, the actions of a ``Discrete``
    env mapped by :func:`~warp_spacebot.envs.adapters.continuous_to_discrete` (as
    :class:`~warp_spacebot.envs.adapters.RslRlVecEnv` does in training)."""
    n = env.num_envs
    discrete = int(env.single_action_space.n) if env.is_discrete else None

    def act(obs: dict) -> torch.Tensor:
        a = policy(TensorDict(obs, batch_size=[n]))
        return a if discrete is None else continuous_to_discrete(a, discrete)

    return act


def rollout(
    env,
    policy: Callable[[dict], torch.Tensor],
    episodes: int | None = None,
    *,
    on_step: Callable[[], None] | None = None,
    max_steps: int | None = None,
    reset_kwargs: dict[str, Any] | None = None,
    return_dtype: torch.dtype = torch.float64,
) -> list[EpisodeRecord]:
    """Run ``policy`` on ``env`` (a :class:`~warp_spacebot.envs.base.BatchedEnv`) for
    ``episodes`` episodes (default: one per env), under ``torch.inference_mode``.

    Args:
        env: The native env (not an adapter); it is reset at the start of every round.
        policy: ``obs -> (N, A)`` actions (an rsl_rl policy through :func:`rsl_rl_policy`).
        episodes: Number of episodes (rounds of ``num_envs``; the last round's extra
            episodes are dropped).
        on_step: Called after every env step (progress bars, recorders).
        max_steps: Steps per round [steps], default the env's episode length; an episode
            still running then is recorded with its return and length so far, as a
            ``"time_limit"`` end.
        reset_kwargs: Keyword arguments of every round's ``env.reset`` (``design=row``).
        return_dtype: Dtype of the running return sums (float64; ``ppo.evaluate`` keeps its
            float32 sums, so that its numbers stay what they were).

    Returns:
        The records in env order, round after round.
    """
    n = env.num_envs
    episodes = n if episodes is None else int(episodes)
    if episodes < 1:
        raise ValueError(f"episodes={episodes!r} is not allowed: give an int >= 1")
    steps = env.max_episode_length if max_steps is None else int(max_steps)
    if steps < 1:
        raise ValueError(f"max_steps={max_steps!r} is not allowed: give an int >= 1 or None")
    records: list[EpisodeRecord] = []
    target = getattr(env, "target_observation", None)
    with torch.inference_mode():
        for _ in range(math.ceil(episodes / n)):
            obs, _ = env.reset(**(reset_kwargs or {}))
            done = torch.zeros(n, dtype=torch.bool)
            ret = torch.zeros(n, dtype=return_dtype)
            length = torch.zeros(n, dtype=torch.long)
            ends: list[str | None] = [None] * n
            dist = np.full(n, np.nan)
            for _ in range(steps):
                obs, rew, term, trunc, extras = env.step(policy(obs))
                live = ~done
                ret[live] += rew[live].to(return_dtype).cpu()
                length[live] += 1
                end = live & (term | trunc).cpu()
                if bool(end.any()):
                    causes = end_causes(env, term, trunc, extras)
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
                records.append(
                    EpisodeRecord(
                        float(ret[k]),
                        int(length[k]),
                        ends[k] == "success",
                        ends[k] or "time_limit",
                        float(dist[k]),
                    )
                )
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
