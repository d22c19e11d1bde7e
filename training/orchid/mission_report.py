"""The hard-gated mission's scores and reports: evaluation per sub-mission (table 5.4) and
chained over the whole mission, ``report.md`` and ``compare.md``."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import torch
from tensordict import TensorDict

from warp_spacebot.envs.rollout import rollout, rsl_rl_policy
from warp_spacebot.envs.space_robot import SUB_MISSION_KEYS, SpaceRobotEnv
from warp_spacebot.training.orchid.mission_config import MissionOrchidConfig

__all__ = ["compare_md", "env_note", "evaluate_mission", "report_md", "scores_md"]


@torch.inference_mode()
def evaluate_mission(
    cfg: MissionOrchidConfig,
    design: Mapping[str, float] | None,
    policies: Mapping[str, Callable[[TensorDict], torch.Tensor]],
    episodes: int | None = None,
    seed: int = 1000,
    carry_state: bool = False,
) -> dict[str, dict[str, float]]:
    """Per sub-mission scores of one robot with its policies (table 5.4: avg. and max.).

    Without ``carry_state`` every env runs one episode of each sub-mission from that
    sub-mission's own start (a fresh reset). With ``carry_state`` every env is one robot
    flying the whole mission: each sub-mission starts where the same env's previous one
    ended (:class:`~warp_spacebot.envs.space_robot.MissionRunner`, hard gating selecting the
    sub-mission's policy); this needs all four sub-missions.

    Args:
        cfg: The run's config (env settings, sub-missions).
        design: ``{name: value}`` design entries, or ``None`` for the env's Ta-DAH robot.
        policies: Sub-mission key -> policy (TensorDict of the env's groups -> actions).
        episodes: Episodes per sub-mission (default ``cfg.eval_episodes``).
        seed: Offset of the evaluation envs' seeds.
        carry_state: Chain the sub-missions (see above).

    Returns:
        Key -> ``{"mean_return", "max_return", "success_rate", "episodes"}``.
    """
    n = cfg.eval_episodes if episodes is None else episodes
    if carry_state:
        return _evaluate_chained(cfg, design, policies, n, seed)
    out = {}
    for k, key in enumerate(cfg.sub_missions):
        env = SpaceRobotEnv(cfg.env_cfg(key, num_envs=n, seed=seed + k, curriculum=False))
        row = env.design_row(design or {})
        policy = rsl_rl_policy(policies[key], env)
        records = rollout(env, policy, reset_kwargs={"design": row})
        ret = torch.tensor([r.episode_return for r in records], dtype=torch.float64)
        ok = torch.tensor([r.success for r in records], dtype=torch.bool)
        out[key] = {
            "mean_return": float(ret.mean()),
            "max_return": float(ret.max()),
            "success_rate": float(ok.double().mean()),
            "episodes": n,
        }
    return out


def scores_md(scores: Mapping[str, Mapping[str, float]]) -> str:
    """The Markdown table of per-sub-mission scores (:func:`evaluate_mission`'s)."""
    rows = "\n".join(
        f"| {k} | {s['mean_return']:.2f} | {s['max_return']:.2f} | {s['success_rate']:.2f} |"
        for k, s in scores.items()
    )
    return f"| sub-mission | mean return | max return | success |\n|---|---|---|---|\n{rows}\n"


def report_md(r: Mapping[str, Any]) -> str:
    """``report.md`` of a :func:`~warp_spacebot.training.orchid.mission.train_mission_orchid`
    report."""
    rows = "\n".join(
        f"| {n} | {r['initial_design'][n]:.4g} | {r['design'][n]:.4g} | {r['design_std'][n]:.4g} |"
        for n in r["design"]
    )
    return (
        f"# Hard-gated ORCHID on the {r['mission']} mission\n\n"
        f"Preset `{r['preset']}`, seed {r['seed']}, horizon k = {r['horizon']}: "
        f"{r['iterations']} iterations, {r['env_steps']} env steps over "
        f"{len(r['sub_missions'])} sub-missions, {r['seconds']:.1f} s. Critic: {r['critic']}; "
        f"design step: {r['design_step']}; J_vd: {r['direct_samples']}.\n\n"
        f"| entry | initial (Ta-DAH) | final mean | final std |\n|---|---|---|---|\n{rows}\n\n"
        f"Evaluation of the final design with the sub-mission policies "
        f"({r['eval_episodes']} episodes each):\n\n{scores_md(r['scores'])}\n"
        + (
            ""
            if not r.get("scores_chained")
            else "The whole mission per robot (each sub-mission starts where the previous one "
            f"ended; hard gating picks the policy):\n\n{scores_md(r['scores_chained'])}\n"
        )
        + f"Env settings: {r['env_note']}\n"
    )


def env_note(cfg: MissionOrchidConfig) -> str:
    """The report's line on the env settings ``cfg`` ran: the registry's defaults or the
    thesis's settings (``THESIS_SETTINGS``, the ``thesis`` preset), and every field changed
    on top of them."""
    from warp_spacebot.envs.space_robot import THESIS_SETTINGS

    over = dict(cfg.env_overrides)
    thesis = all(k in over and over[k] == v for k, v in THESIS_SETTINGS.items())
    if thesis:
        over = {k: v for k, v in over.items() if k not in THESIS_SETTINGS}
    base = (
        "the thesis's settings (sec. 3.2.4, `SpaceRobotConfig.thesis()`)"
        if thesis
        else "the registry's default sub-missions (`spacebot tasks`; not the thesis's 2 s settings)"
    )
    changes = [", ".join(f"{k}={v!r}" for k, v in over.items())] if over else []
    changes += [
        f"{k}: " + ", ".join(f"{n}={v!r}" for n, v in o.items())
        for k, o in cfg.sub_mission_overrides.items()
        if o
    ]
    return base + (" with " + "; ".join(changes) if changes else "") + "."


def _evaluate_chained(
    cfg: MissionOrchidConfig,
    design: Mapping[str, float] | None,
    policies: Mapping[str, Callable[[TensorDict], torch.Tensor]],
    n: int,
    seed: int,
) -> dict[str, dict[str, float]]:
    """:func:`evaluate_mission` with ``carry_state``: the whole mission per env."""
    from warp_spacebot.control.mission_runner import MissionRunner

    keys = tuple(SUB_MISSION_KEYS)
    missing = [k for k in keys if k not in cfg.sub_missions]
    if missing:
        raise ValueError(f"carry_state needs every sub-mission; cfg.sub_missions lacks {missing}")
    configs = {
        k: cfg.env_cfg(k, num_envs=n, seed=seed + i, curriculum=False) for i, k in enumerate(keys)
    }
    row = None
    if design is not None:
        row = SpaceRobotEnv(dataclasses.replace(configs[keys[0]], num_envs=1)).design_row(design)
    wrapped = {k: (lambda obs, p=policies[k]: p(TensorDict(obs, batch_size=[n]))) for k in keys}
    report = MissionRunner(
        cfg.mission, wrapped, carry_state=True, design=row, configs=configs
    ).run()
    return {
        k: {
            "mean_return": s["avg"],
            "max_return": s["max"],
            "success_rate": s["success_rate"],
            "episodes": n,
        }
        for k, s in report.scores().items()
    }


def compare_md(r: Mapping[str, Any]) -> str:
    """``compare.md`` of a :func:`~warp_spacebot.training.orchid.mission.compare_mission`
    result (table 5.4 style)."""
    lines = [
        f"# {r['mission']}: ORCHID vs Ta-DAH Design + PPO (table 5.4 style)\n",
        f"Preset `{r['preset']}`, seed {r['seed']}, {r['iterations']} iterations per run "
        f"({r['env_steps_per_run']} env steps over the sub-missions in each run). "
        f"Env: {r['env_note']}\n",
        "| sub-mission | Ta-DAH mean | Ta-DAH max | Ta-DAH success | ORCHID mean | "
        "ORCHID max | ORCHID success |",
        "|---|---|---|---|---|---|---|",
    ]
    for k, t in r["tadah"]["scores"].items():
        o = r["orchid"]["scores"][k]
        lines.append(
            f"| {k} | {t['mean_return']:.2f} | {t['max_return']:.2f} | "
            f"{t['success_rate']:.2f} | {o['mean_return']:.2f} | "
            f"{o['max_return']:.2f} | {o['success_rate']:.2f} |"
        )
    design = ", ".join(f"{n} {v:.3f}" for n, v in r["orchid"]["design"].items())
    lines.append(
        f"\nORCHID design: {design}. ORCHID has the higher mean return in "
        f"{r['wins']}/{len(r['tadah']['scores'])} sub-missions.\n"
    )
    return "\n".join(lines)
