"""Whole missions (hard gating, thesis sec. 5.2.1): one policy per sub-mission, run in
sequence with the state of every robot carried from one sub-mission into the next."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from warp_spacebot.envs.rollout import END_CAUSES, end_causes
from warp_spacebot.envs.space_robot import (
    SUB_MISSION_KEYS,
    SpaceRobotConfig,
    SpaceRobotEnv,
    sub_mission_config,
)
from warp_spacebot.missions.names import mission_key

__all__ = ["MissionReport", "MissionRunner", "mission_configs"]


@dataclass(frozen=True)
class MissionReport:
    """Per-sub-mission scores of a mission run, like table 5.4, and the whole mission's.

    Attributes:
        mission: Mission name.
        sub_missions: Registry keys in order.
        returns: Key -> (episodes,) episode returns.
        success: Key -> (episodes,) bool, requirement completed.
        lengths: Key -> (episodes,) steps each robot spent in the sub-mission.
        control_periods: Key -> seconds per step of that sub-mission.
        end_causes: Key -> (episodes,) how each robot's episode of that sub-mission ended
            (:data:`~warp_spacebot.envs.rollout.END_CAUSES`).
    """

    mission: str
    sub_missions: tuple[str, ...]
    returns: Mapping[str, np.ndarray]
    success: Mapping[str, np.ndarray]
    lengths: Mapping[str, np.ndarray] = field(default_factory=dict)
    control_periods: Mapping[str, float] = field(default_factory=dict)
    end_causes: Mapping[str, Sequence[str]] = field(default_factory=dict)

    @property
    def mission_success(self) -> np.ndarray:
        """(episodes,) bool: every sub-mission completed, in sequence."""
        return np.logical_and.reduce([np.asarray(self.success[k]) for k in self.sub_missions])

    @property
    def mission_time(self) -> np.ndarray:
        """(episodes,) seconds each robot took for the whole mission (NaN where unknown)."""
        if not self.lengths:
            return np.full(len(self.mission_success), np.nan)
        return sum(np.asarray(self.lengths[k]) * self.control_periods[k] for k in self.sub_missions)

    def scores(self) -> dict[str, dict[str, Any]]:
        """Key -> ``{"avg", "max", "success_rate"}`` over the episodes (table 5.4's Avg./Max.),
        and ``"end_causes"`` ({cause: fraction}) where known."""
        out: dict[str, dict[str, Any]] = {}
        for k in self.sub_missions:
            out[k] = {
                "avg": float(np.mean(self.returns[k])),
                "max": float(np.max(self.returns[k])),
                "success_rate": float(np.mean(self.success[k])),
            }
            if k in self.end_causes:
                causes = list(self.end_causes[k])
                out[k]["end_causes"] = {
                    c: causes.count(c) / len(causes) for c in END_CAUSES if c in causes
                }
        return out

    def summary(self) -> dict[str, Any]:
        """``{"mission", "episodes", "mission_success_rate", "mean_mission_time" (s, over the
        successful robots, None if none), "sub_missions": scores()}``."""
        ok = self.mission_success
        times = self.mission_time[ok]
        return {
            "mission": self.mission,
            "episodes": int(len(ok)),
            "mission_success_rate": float(np.mean(ok)),
            "mean_mission_time": float(np.mean(times)) if times.size else None,
            "sub_missions": self.scores(),
        }

    def table(self) -> str:
        """A plain-text table: one row per sub-mission, Avg. / Max. / success rate, and the
        whole mission's success rate."""
        lines = [f"{self.mission}: {'sub-mission':<20} {'Avg.':>9} {'Max.':>9} {'success':>8}"]
        for k, s in self.scores().items():
            lines.append(
                f"{'':<{len(self.mission) + 2}}{k:<20} {s['avg']:9.1f} {s['max']:9.1f} "
                f"{s['success_rate']:8.2f}"
            )
        lines.append(
            f"{'':<{len(self.mission) + 2}}{'whole mission':<20} {'':>9} {'':>9} "
            f"{float(np.mean(self.mission_success)):8.2f}"
        )
        return "\n".join(lines)


#: A sub-mission policy: ``obs -> actions``, or ``"oracle"`` (an
#: :class:`~warp_spacebot.control.Oracle` on that sub-mission's env).
Policy = Callable[[dict], torch.Tensor] | str


class MissionRunner:
    """Hard gating (sec. 5.2.1): one policy per sub-mission, run in sequence, the state of
    each robot carried from one sub-mission into the next.

    Every env of the batch is one robot running the whole mission once: sub-mission k
    starts from the final state of sub-mission k-1 of the same env (``carry_state``; the
    first starts from its own start distribution) and runs until that env's episode ends.
    The first relocation starts on its shell, not at the hub's robot dock: from the dock
    the straight way to the payload passes through the transport satellite, and no
    controller here plans a route around it.

    Args:
        mission: Mission name.
        policies: Registry key -> policy (:data:`Policy`), or a sequence in
            :data:`SUB_MISSION_KEYS` order. A policy maps the observation dict (groups as
            :meth:`SpaceRobotEnv.get_observations`) to ``(N, nv)`` actions (e.g. rsl_rl's
            ``runner.get_inference_policy()``).
        num_envs: Robots (episodes) run in parallel.
        carry_state: Carry ``(q, u)`` across sub-missions (True; a sub-mission that holds
            the payload also takes the payload's pose in the end effector from the one
            before, :attr:`SpaceRobotEnv.payload_pose`, where the grasp latched it) or start
            each from its own start condition (False).
        design: ``(num_envs, 8 + Nm)`` or ``(8 + Nm,)`` design rows, the same robot in every
            sub-mission (``None``: the config's).
        configs: Key -> the :class:`SpaceRobotConfig` of that sub-mission (its own settings),
            instead of :func:`mission_configs`; each must be of this mission and sub-mission
            and all must have the same ``num_envs``.
        **overrides: :class:`SpaceRobotConfig` fields shared by all sub-missions.
    """

    def __init__(
        self,
        mission: str,
        policies: Mapping[str, Policy] | Sequence[Policy],
        num_envs: int = 16,
        *,
        carry_state: bool = True,
        design: Any = None,
        configs: Mapping[str, SpaceRobotConfig] | None = None,
        **overrides: Any,
    ):
        keys = tuple(SUB_MISSION_KEYS)
        if not isinstance(policies, Mapping):
            if len(policies) != len(keys):
                raise ValueError(f"policies has {len(policies)} entries; give one per {keys}")
            policies = dict(zip(keys, policies, strict=True))
        missing = [k for k in keys if k not in policies]
        if missing:
            raise ValueError(f"policies is missing sub-missions {missing}; give one per {keys}")
        self.mission = mission_key(mission)
        if configs is None:
            configs = mission_configs(self.mission, num_envs, **overrides)
        elif overrides:
            raise ValueError(
                f"give configs or config overrides, not both (got configs and {sorted(overrides)})"
            )
        bad = [
            k
            for k in keys
            if k not in configs or configs[k].mission != self.mission or configs[k].sub_mission != k
        ]
        if bad:
            raise ValueError(
                f"configs must hold this mission's config for every sub-mission "
                f"{keys}; wrong or missing: {bad}"
            )
        if len({configs[k].num_envs for k in keys}) != 1:
            raise ValueError(
                f"configs num_envs differ: {[configs[k].num_envs for k in keys]}; "
                "allowed: one robot per env through the whole mission"
            )
        self.envs = {k: SpaceRobotEnv(configs[k]) for k in keys}
        self.policies: dict[str, Callable] = {}
        for k in keys:
            p = policies[k]
            if isinstance(p, str):
                if p != "oracle":
                    raise ValueError(
                        f"policies[{k!r}]={p!r} is not allowed: a callable or 'oracle'"
                    )
                from warp_spacebot.control.oracle import Oracle

                p = Oracle(self.envs[k])
            self.policies[k] = p
        self.carry_state = carry_state
        self.design = design

    @torch.inference_mode()
    def run(self, record: bool = False) -> MissionReport:
        """Run every robot through the mission once; returns the scores.

        Args:
            record: Keep every step's state: :attr:`trajectory` becomes ``(T_total + 1, N,
                nq)`` float64 positions over the whole mission (a finished robot holds its
                last state until the sub-mission's batch ends) and :attr:`phases` the
                sub-mission key of each frame.
        """
        carried = carried_payload = None
        returns, success, lengths, periods, causes = {}, {}, {}, {}, {}
        frames, phases = [], []
        for key, env in self.envs.items():
            obs, _ = env.reset(design=self.design)
            if carried is not None and self.carry_state:
                # the payload stays where the grasp's latch holds it
                env.set_state(carried, payload_pose=carried_payload if env.task.attached else None)
                obs = env.get_observations()
            n = env.num_envs
            done = torch.zeros(n, dtype=torch.bool)
            ret = torch.zeros(n, dtype=torch.float64)
            ok = torch.zeros(n, dtype=torch.bool)
            length = torch.zeros(n, dtype=torch.long)
            cause = ["time_limit"] * n  # what an episode still running at the cap is
            final, final_payload = env.state, env.payload_pose
            if record:
                frames.append(final[:, : env.nq].clone())
                phases.append(key)
            for _ in range(env.max_episode_length):
                act = self.policies[key](obs)
                obs, rew, term, trunc, extras = env.step(act)
                live = ~done
                ret[live] += rew[live].double()
                length[live] += 1
                ok[live] |= extras["events"][live, 0]
                end = live & (term | trunc)
                final[end] = env.state[end]
                final_payload[end] = env.payload_pose[end]  # the pose of that state
                if bool(end.any()):
                    step_causes = end_causes(env, term, trunc, extras)
                    for i in end.nonzero().flatten().tolist():
                        cause[i] = step_causes[i]
                done |= term | trunc
                if record:
                    frames.append(
                        torch.where(
                            done.unsqueeze(1), final[:, : env.nq], env.state[:, : env.nq]
                        ).clone()
                    )
                    phases.append(key)
                if bool(done.all()):
                    break
            final[~done] = env.state[~done]
            final_payload[~done] = env.payload_pose[~done]
            carried, carried_payload = final, final_payload
            returns[key], success[key] = ret.numpy(), ok.numpy()
            lengths[key], periods[key] = length.numpy(), env.cfg.control_period
            causes[key] = tuple(cause)
        if record:
            self.trajectory = torch.stack(frames).to(torch.float64)
            self.phases = tuple(phases)
        return MissionReport(
            self.mission, tuple(self.envs), returns, success, lengths, periods, causes
        )


def mission_configs(
    mission: str, num_envs: int = 16, **overrides: Any
) -> dict[str, SpaceRobotConfig]:
    """The sub-mission configs of a whole-mission flight, from the one builder
    (:func:`~warp_spacebot.envs.space_robot.config.sub_mission_config` with ``flight=True``):
    the registry defaults (each sub-mission after the first starts where the previous one
    ended, which its default start shell covers), except the relocation with payload, which
    flies the mission's own way from the transport satellite to the destination (the flight
    fields of :data:`~warp_spacebot.envs.space_robot.defaults.SUB_MISSION_DEFAULTS`, 300 s:
    :data:`~warp_spacebot.envs.space_robot.defaults.MISSION_RELOCATE_PAYLOAD_STEPS`).
    ``overrides`` go to every sub-mission."""
    return {
        k: sub_mission_config(mission, k, flight=True, num_envs=num_envs, **overrides)
        for k in SUB_MISSION_KEYS
    }
