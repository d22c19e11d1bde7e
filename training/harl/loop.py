"""The HARL training loop: :func:`train_harl` (HARL, HARL-A and the baselines).

HARL (``v`` uniform per episode, through the env's own ``design_low``/``design_high`` reset
sampling), HARL-A (algorithm 3: the flow adversary of :mod:`warp_spacebot.training.harl.flows`
trained on learning potential, :mod:`~warp_spacebot.training.harl.adversary`), and the
baselines PPO (random morphologies, no ``v`` input), HCP (``v`` in the observation) and HCP-A;
optionally the failure-mode variant (sec. 6.2.6). Interrupted runs resume from their log dir
(``progress_<o>.pt``, :data:`PROGRESS_PATTERN`: the newest outer update whose files are all
intact).
"""

from __future__ import annotations

import dataclasses
import glob
import os
import re
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
from rsl_rl.models import MLPModel
from rsl_rl.runners import OnPolicyRunner

from warp_spacebot.config_io import to_jsonable
from warp_spacebot.envs.registry import get_task
from warp_spacebot.io import write_json
from warp_spacebot.training import checkpoint as ckpt
from warp_spacebot.training.checkpoint import CheckpointError, CheckpointRunner
from warp_spacebot.training.harl.adversary import (
    _load_adversary,
    _lp_runner,
    _make_adversary,
    _uniform_sampler,
    _update_adversary,
)
from warp_spacebot.training.harl.config import ALGOS, HarlConfig
from warp_spacebot.training.harl.env import MorphologyVecEnv, _env_overrides, _nominal_overrides
from warp_spacebot.training.harl.expert import (
    MODIFICATION_ACTOR,
    _resolve_expert,
    harl_rsl_rl_cfg,
)
from warp_spacebot.training.harl.flows import MorphologyFlow
from warp_spacebot.training.ppo import PPOConfig
from warp_spacebot.training.rsl_compat import step_past_last_iteration

__all__ = ["HarlResult", "train_harl", "PROGRESS_FILE", "PROGRESS_PATTERN"]


@dataclass
class HarlResult:
    """What :func:`train_harl` returns.

    Attributes:
        runner: The trained policy's ``OnPolicyRunner``.
        expert: The frozen expert actor (None for PPO/HCP/HCP-A without one).
        flow: The adversary (adversarial algos only).
        history: Per outer update: iteration, wall time since the start [s] (a resumed run
            counts on from the interrupted one's), l_p pairs.
        seconds: Wall time of the whole training [s] (all calls of a resumed run).
    """

    runner: OnPolicyRunner
    expert: MLPModel | None
    flow: MorphologyFlow | None
    history: list[dict[str, Any]]
    seconds: float


def _groups(cfg: HarlConfig) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Actor and critic obs groups: v (+) s (thesis order) or s alone (PPO); the setting's
    :attr:`HarlConfig.obs_groups_extra` belong to s."""
    v = "failure_mask" if cfg.failure_modes else "design"
    extra = tuple(cfg.obs_groups_extra)
    if not ALGOS[cfg.algo][2]:
        return ("policy", *extra), ("critic", *extra)
    return (v, "policy", *extra), ("critic", *extra, v)


#: The progress file of outer update ``o`` (``o`` updates done): history, RNG states; written
#: last in every outer update (after rsl_rl's ``model_<it>.pt`` and ``adversary_<o - 1>.pt``),
#: so it is the update's commit point. Every update keeps its own file: a damaged newest one
#: falls back to the one before (a few kB each).
PROGRESS_PATTERN = "progress_*.pt"

#: The single progress file of runs written before :data:`PROGRESS_PATTERN` (still resumed).
PROGRESS_FILE = "progress.pt"


#: Fields of the run's config a resumed run may change (its number of outer updates).
_RESUMABLE_CHANGES = ("harl.system_updates",)


def _progress_files(log_dir: str) -> list[str]:
    """The progress files of ``log_dir``, newest first (``progress_<o>.pt`` by ``o``, then a
    legacy ``progress.pt``: a run that resumed from one writes numbered files after it)."""
    found = []
    for path in glob.glob(os.path.join(glob.escape(log_dir), PROGRESS_PATTERN)):
        m = re.fullmatch(r"progress_(\d+)\.pt", os.path.basename(path))
        if m and os.path.isfile(path):
            found.append((int(m.group(1)), path))
    found.sort(reverse=True)
    legacy = os.path.join(log_dir, PROGRESS_FILE)
    return [p for _, p in found] + ([legacy] if os.path.isfile(legacy) else [])


def _intact_state(cfg: HarlConfig, log_dir: str, path: str) -> dict[str, Any]:
    """The progress of ``path`` if it and every file it resumes from load.

    Raises:
        CheckpointError: ``path``, its ``model_<it>.pt`` or (adversarial algos) its
            ``adversary_<o - 1>.pt`` is missing, truncated or damaged, or its history is empty.
    """
    state = ckpt.load_checkpoint(path)
    history = state.get("history")
    if not isinstance(history, list) or not history:
        raise CheckpointError(f"progress file {path!r} holds no outer update; allowed: the "
                              "file train_harl wrote")  # fmt: skip
    ckpt.load_checkpoint(os.path.join(log_dir, f"model_{history[-1]['iteration'] - 1}.pt"))
    if ALGOS[cfg.algo][1]:
        ckpt.load_checkpoint(os.path.join(log_dir, f"adversary_{len(history) - 1}.pt"))
    return state


def _load_progress(cfg: HarlConfig, log_dir: str) -> tuple[dict[str, Any] | None, str | None]:
    """The saved progress of an interrupted run in ``log_dir`` and its file (None, None:
    nothing to resume).

    The newest outer update whose progress file, ``model_<it>.pt`` and ``adversary_<o>.pt`` all
    load (verified, :func:`~warp_spacebot.training.checkpoint.load_checkpoint`); a newer one
    with a missing, truncated or damaged file is skipped with a ``UserWarning`` naming it
    (the intact-newest rule of every checkpoint of the package). None intact: a fresh run.

    Raises:
        ConfigMismatchError: That run was configured differently (``system_updates`` may
            differ).
        CheckpointError: ``config.json`` is unreadable.
    """
    files = _progress_files(log_dir)
    if not files:
        return None, None
    ckpt.check_run_config(log_dir, {"harl": to_jsonable(cfg)}, ignore=_RESUMABLE_CHANGES)
    for path in files:
        try:
            return _intact_state(cfg, log_dir, path), path
        except CheckpointError as exc:
            warnings.warn(f"HARL resume: skipping outer update of {path!r}: {exc}",
                          UserWarning, stacklevel=3)  # fmt: skip
    warnings.warn(f"HARL resume: no intact outer update in {log_dir!r}; starting afresh",
                  UserWarning, stacklevel=3)  # fmt: skip
    return None, None


def _forget_later_progress(log_dir: str, done: int, used: str | None) -> None:
    """Remove the progress files of updates past ``done`` (and a legacy ``progress.pt`` the
    run did not resume from): they describe outer updates that this run redoes (skipped as
    damaged, or left by a run started afresh with ``resume=False``), and a later resume must
    not take one of them for this run's."""
    for path in _progress_files(log_dir):
        m = re.fullmatch(r"progress_(\d+)\.pt", os.path.basename(path))
        if (int(m.group(1)) > done) if m else (path != used):
            os.remove(path)


def train_harl(
    cfg: HarlConfig, *, log_dir: str | None = None, expert: MLPModel | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None, resume: bool = True,
    expert_progress: Callable[[int], None] | None = None,
) -> HarlResult:  # fmt: skip
    """Train ``cfg.algo`` (algorithm 3 for the adversarial ones).

    Outer loop o = 1..``system_updates``: ``policy_iterations`` PPO iterations of the policy,
    every episode's ``v`` drawn uniformly (HARL, HCP, PPO: the env's own reset sampling) or from
    the adversary (HARL-A, HCP-A: :class:`MorphologyVecEnv`); then, for the adversarial algos,
    ``adversary_pairs`` learning potentials on uniformly drawn morphologies (algorithm 3's
    comment: "when training the adversary sample v from a random distribution"), positive
    weights, multinomial resampling and ``adversary_epochs`` epochs of eq. 6.11.

    Checkpoints and resuming: after outer update o the log dir holds rsl_rl's
    ``model_<it>.pt`` (it = PPO iterations so far - 1; PPO iteration indices run 0, 1, ...
    without repeats), the flow and its Adam state as ``adversary_<o>.pt``
    (``{"flow_state_dict", "optimizer_state_dict"}``), ``history.json`` and, written last,
    ``progress_<o + 1>.pt`` (history, RNG states). With ``resume`` and a log dir holding an
    interrupted run of the same config (``system_updates`` may differ), training continues
    after its newest outer update whose files are all intact (a damaged newer one is skipped
    with a warning): policy, critic and PPO optimizer from its ``model_<it>.pt`` (with the
    env's buffers saved there), the flow and its optimizer, the history and the RNG states,
    and the expert from its checkpoint (the run's expert run under ``expert/`` instead of
    retraining). The learning-potential runner of the adversarial algos starts fresh
    episodes, so those are not bit-identical to an uninterrupted run. A run that was complete
    returns at once.

    Args:
        cfg: The run.
        log_dir: rsl_rl logs and checkpoints, ``config.json`` (the resolved configs and the
            policy's rsl_rl cfg), the expert's run under ``expert/``, the flow, the progress.
        expert: A frozen expert actor to use (else loaded or trained as ``cfg`` says); it must
            match ``cfg.expert_ppo``'s network.
        progress: Called with each outer update's history entry, and with
            ``{"phase": "updates", "done": k}`` when the outer updates start (after the
            expert; k were done by an interrupted earlier call).
        resume: Continue an interrupted run found in ``log_dir`` (False: start afresh there).
        expert_progress: Called while the expert trains here: -1 at the start, then each PPO
            iteration index.
    """
    t0 = time.perf_counter()
    torch.manual_seed(cfg.seed)
    use_expert, adversarial, _ = ALGOS[cfg.algo]
    spec = get_task(cfg.task)
    state, used = _load_progress(cfg, log_dir) if (resume and log_dir is not None) else (None, None)
    expert_kw: dict[str, Any] | None = None
    if use_expert:
        expert, expert_kw = _resolve_expert(cfg, log_dir, expert, resume, expert_progress)
    ppo = _policy_ppo(cfg, use_expert)
    probe = spec.make_env(num_envs=1, **_nominal_overrides(cfg.env_overrides))
    gen = torch.Generator().manual_seed(cfg.seed + 7)
    flow: MorphologyFlow | None = None
    if cfg.failure_modes:
        low, high = (0.0,) * probe.obs_dim, (1.0,) * probe.obs_dim
    else:
        low, high = cfg.low, cfg.high
    sampler = failure_sampler = None
    if adversarial:
        flow, flow_opt, pool = _make_adversary(cfg, low, high, gen)
        sampler, failure_sampler = (None, pool.draw) if cfg.failure_modes else (pool.draw, None)
    history: list[dict[str, Any]] = []
    if state is not None:
        history = list(state["history"])
        t0 -= history[-1]["seconds"]  # wall times count on from the interrupted run's
        if adversarial and history:
            _load_adversary(log_dir, len(history) - 1, flow, flow_opt)
    env = spec.make_env(**_env_overrides(cfg, ppo.num_envs, cfg.seed, uniform=not adversarial))
    venv = MorphologyVecEnv(env, cfg.columns, sampler=sampler, failure_sampler=failure_sampler)
    train_cfg = harl_rsl_rl_cfg(ppo, **(expert_kw or {}))
    if log_dir is not None:
        _write_run_config(log_dir, cfg, ppo, train_cfg)
        _forget_later_progress(log_dir, len(history), used)
    runner = CheckpointRunner(venv, train_cfg, log_dir=log_dir, device=ppo.device)
    if state is not None and history:
        _restore_policy(runner, cfg, log_dir, state, history, gen)
    lp_runner = None
    if adversarial and len(history) < cfg.system_updates:
        lp_runner = _lp_runner(cfg, spec, ppo, expert_kw)
        proposal = _uniform_sampler(low, high, gen)
    if progress is not None:
        progress({"phase": "updates", "done": len(history)})  # the outer updates start
    for o in range(len(history), cfg.system_updates):
        runner.learn(num_learning_iterations=cfg.policy_iterations)
        # rsl_rl ends a learn() on the index of its last iteration and starts the next learn()
        # there again; step past it so indices (and checkpoint names) never repeat
        entry: dict[str, Any] = {"update": o, "iteration": step_past_last_iteration(runner)}
        if adversarial:
            entry.update(_update_adversary(cfg, o, runner, lp_runner, proposal, flow, flow_opt,
                                           pool, gen, low, high, log_dir))  # fmt: skip
        entry["seconds"] = time.perf_counter() - t0
        history.append(entry)
        if log_dir is not None:
            _save_progress(cfg, log_dir, history, gen)
        if progress is not None:
            progress(entry)
    return HarlResult(runner, expert, flow, history, time.perf_counter() - t0)


def _policy_ppo(cfg: HarlConfig, use_expert: bool) -> PPOConfig:
    """The policy's PPO config: ``cfg.ppo`` with the run's seed and obs groups
    (:func:`_groups`); its actor the :class:`ModificationActor` when the algo uses the expert."""
    actor_groups, critic_groups = _groups(cfg)
    ppo = dataclasses.replace(
        cfg.ppo, seed=cfg.seed, actor_obs_groups=actor_groups, critic_obs_groups=critic_groups
    )
    if use_expert:
        ppo = dataclasses.replace(ppo, actor_class=MODIFICATION_ACTOR)
    return ppo


def _write_run_config(
    log_dir: str, cfg: HarlConfig, ppo: PPOConfig, train_cfg: dict[str, Any]
) -> None:
    """``config.json`` in ``log_dir``: the run's config, the policy's PPO config and its rsl_rl
    actor config (without expert weights given as a state dict)."""
    os.makedirs(log_dir, exist_ok=True)
    shown = {k: v for k, v in train_cfg["actor"].items() if k != "expert_state_dict"}
    write_json(os.path.join(log_dir, "config.json"),
               {"harl": to_jsonable(cfg), "policy_ppo": to_jsonable(ppo),
                "policy_actor": to_jsonable(shown)})  # fmt: skip


def _restore_policy(
    runner: OnPolicyRunner, cfg: HarlConfig, log_dir: str, state: dict[str, Any],
    history: list[dict[str, Any]], gen: torch.Generator,
) -> None:  # fmt: skip
    """Continue an interrupted run after its last complete outer update: policy, critic and PPO
    optimizer from its ``model_<it>.pt``, the PPO iteration index past it, and the RNG states
    of ``state`` (its ``progress.pt``)."""
    print(f"HARL: resuming {log_dir} after outer update {len(history)} of "
          f"{cfg.system_updates} ({history[-1]['iteration']} PPO iterations)")  # fmt: skip
    runner.load(os.path.join(log_dir, f"model_{history[-1]['iteration'] - 1}.pt"))
    step_past_last_iteration(runner)
    runner.restore_run_state()  # the env's buffers as the update's learn() left them
    if "run_state" in state:  # every RNG stream after the update (the adversary drew too)
        ckpt.restore_run_state(state["run_state"])
    torch.set_rng_state(state["torch_rng_state"])
    gen.set_state(state["generator_state"])


def _save_progress(cfg: HarlConfig, log_dir: str, history: list[dict[str, Any]],
                   gen: torch.Generator) -> None:  # fmt: skip
    """``history.json`` (to read) and ``progress_<o>.pt`` (to resume; the commit point)."""
    write_json(os.path.join(log_dir, "history.json"), history)
    state = {
        "history": history,
        "torch_rng_state": torch.get_rng_state(),
        "generator_state": gen.get_state(),
        "run_state": ckpt.capture_run_state(),  # numpy's and Python's streams too
    }
    ckpt.save_checkpoint(os.path.join(log_dir, f"progress_{len(history)}.pt"), state)
