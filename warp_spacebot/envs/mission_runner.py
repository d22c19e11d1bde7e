"""Whole missions (hard gating, thesis sec. 5.2.1): one policy per sub-mission, run in
sequence with the state of every robot carried from one sub-mission into the next."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from warp_spacebot.envs.space_robot import SUB_MISSION_KEYS, SpaceRobotConfig, SpaceRobotEnv

__all__ = ["MissionReport", "MissionRunner"]


@dataclass(frozen=True)
class MissionReport:
    """Per-sub-mission scores of a mission run, like table 5.4.

    Attributes:
        mission: Mission name.
        sub_missions: Registry keys in order.
        returns: Key -> (episodes,) episode returns.
        success: Key -> (episodes,) bool, requirement completed.
    """

    mission: str
    sub_missions: tuple[str, ...]
    returns: Mapping[str, np.ndarray]
    success: Mapping[str, np.ndarray]

    def scores(self) -> dict[str, dict[str, float]]:
        """Key -> ``{"avg", "max", "success_rate"}`` over the episodes (table 5.4's Avg./Max.)."""
        return {k: {"avg": float(np.mean(self.returns[k])), "max": float(np.max(self.returns[k])),
                    "success_rate": float(np.mean(self.success[k]))} for k in self.sub_missions}

    def table(self) -> str:
        """A plain-text table: one row per sub-mission, Avg. / Max. / success rate."""
        lines = [f"{self.mission}: {'sub-mission':<20} {'Avg.':>9} {'Max.':>9} {'success':>8}"]
        for k, s in self.scores().items():
            lines.append(f"{'':<{len(self.mission) + 2}}{k:<20} {s['avg']:9.1f} {s['max']:9.1f} "
                         f"{s['success_rate']:8.2f}")
        return "\n".join(lines)


class MissionRunner:
    """Hard gating (sec. 5.2.1): one policy per sub-mission, run in sequence, the state of
    each robot carried from one sub-mission into the next.

    Every env of the batch is one robot running the whole mission once: sub-mission k
    starts from the final state of sub-mission k-1 of the same env (``carry_state``; the
    first starts from its own start condition) and runs until that env's episode ends.

    Args:
        mission: Mission name.
        policies: Registry key -> policy, or a sequence in :data:`SUB_MISSION_KEYS` order. A
            policy maps the observation dict (groups as :meth:`SpaceRobotEnv.get_observations`)
            to ``(N, nv)`` actions (e.g. rsl_rl's ``runner.get_inference_policy()``).
        num_envs: Episodes per sub-mission (robots run in parallel).
        carry_state: Carry ``(q, u)`` across sub-missions (True) or start each from its own
            start condition (False).
        design: ``(num_envs, 8 + Nm)`` or ``(8 + Nm,)`` design rows, the same robot in every
            sub-mission (``None``: the config's).
        configs: Key -> the :class:`SpaceRobotConfig` of that sub-mission (its own settings,
            e.g. a start distance only one sub-mission allows), instead of building them from
            ``num_envs`` and ``overrides``; each must be of this mission and sub-mission and
            all must have the same ``num_envs``.
        **overrides: :class:`SpaceRobotConfig` fields shared by all sub-missions.
    """

    def __init__(self, mission: str, policies: Mapping[str, Callable] | Sequence[Callable],
                 num_envs: int = 16, *, carry_state: bool = True, design: Any = None,
                 configs: Mapping[str, SpaceRobotConfig] | None = None, **overrides: Any):
        keys = tuple(SUB_MISSION_KEYS)
        if not isinstance(policies, Mapping):
            policies = dict(zip(keys, policies))
        missing = [k for k in keys if k not in policies]
        if missing:
            raise ValueError(f"policies is missing sub-missions {missing}; give one per {keys}")
        self.mission = str(mission).replace("-", "_")
        self.policies = dict(policies)
        if configs is None:
            configs = {k: SpaceRobotConfig(mission=self.mission, sub_mission=k,
                                           num_envs=num_envs, **overrides) for k in keys}
        elif overrides:
            raise ValueError(f"give configs or config overrides, not both (got configs and "
                             f"{sorted(overrides)})")
        bad = [k for k in keys if k not in configs or configs[k].mission != self.mission
               or configs[k].sub_mission != k]
        if bad:
            raise ValueError(f"configs must hold this mission's config for every sub-mission "
                             f"{keys}; wrong or missing: {bad}")
        if len({configs[k].num_envs for k in keys}) != 1:
            raise ValueError(f"configs num_envs differ: {[configs[k].num_envs for k in keys]}; "
                             "allowed: one robot per env through the whole mission")
        self.envs = {k: SpaceRobotEnv(configs[k]) for k in keys}
        self.carry_state = carry_state
        self.design = design

    @torch.inference_mode()
    def run(self) -> MissionReport:
        """Run every robot through the mission once; returns the per-sub-mission scores."""
        carried = None
        returns, success = {}, {}
        for key, env in self.envs.items():
            obs, _ = env.reset(design=self.design)
            if carried is not None and self.carry_state:
                env.set_state(carried)
                obs = env.get_observations()
            n = env.num_envs
            done = torch.zeros(n, dtype=torch.bool)
            ret = torch.zeros(n, dtype=torch.float64)
            ok = torch.zeros(n, dtype=torch.bool)
            final = env.state
            for _ in range(env.max_episode_length):
                act = self.policies[key](obs)
                obs, rew, term, trunc, extras = env.step(act)
                live = ~done
                ret[live] += rew[live].double()
                ok[live] |= extras["events"][live, 0]
                end = live & (term | trunc)
                final[end] = env.state[end]
                done |= term | trunc
                if bool(done.all()):
                    break
            final[~done] = env.state[~done]
            carried = final
            returns[key], success[key] = ret.numpy(), ok.numpy()
        return MissionReport(self.mission, tuple(self.envs), returns, success)
