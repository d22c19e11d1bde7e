"""Hard-gated ORCHID on a space-robot mission (thesis sec. 5.1, 5.2.1 "Space Robot", 5.2.7).

One robot for a whole mission: the design distribution of eq. 5.21 ``[l2, l3, l4, dx, dy,
dz, m_sc]`` is shared by every sub-mission (relocate, grasp, relocate-payload,
fine-manipulation), while every sub-mission has its own actor and critic (hard gating,
inspired by Progressive NNs): one rsl_rl runner with :class:`MissionOrchidPPO` (its
``class_name``) on its own :class:`~warp_spacebot.training.orchid.DesignVecEnv` per
sub-mission.

One iteration (:meth:`MissionOrchid.iterate`), all under one design distribution (each env
draws its design per episode):

1. every sub-mission's runner runs one iteration of rsl_rl's own ``learn``
   (``learn(num_learning_iterations=1)``): its rollout, then ``alg.update()``, where
   :class:`MissionOrchidPPO` first evaluates the sub-mission's design objective
   ``J_v,k + J_vd,k`` (eqs. 5.11, 5.12) on the rollout with the critic that collected it and
   records its gradient in the shared distribution's parameters, then runs rsl_rl's PPO
   update of the actor and critic;
2. the shared Adam optimiser takes one gradient-ascent step on the sum of the recorded
   gradients, i.e. on ``sum_k (J_v,k + J_vd,k)`` (:func:`mission_design_objective`).

Why this shape: the design distribution is one object shared by all sub-missions and gets
one step per iteration from all of them, so the step cannot live inside any one runner's
``update`` (as single-task ORCHID's does, :class:`~warp_spacebot.training.orchid.OrchidPPO`)
and needs an outer loop; everything else (rollout, PPO update, logging, timings) is rsl_rl's
``learn`` through ``class_name``. The runner is
:class:`~warp_spacebot.training.rsl_compat.OuterLoopRunner`, the one ``OnPolicyRunner``
subclass for such a loop: it keeps one log writer across the per-iteration ``learn`` calls
and writes no ``model_<it>.pt`` (``checkpoint.pt`` below is the run's commit point).
Compared with a single rollout-then-update loop over all sub-missions, sub-mission k's PPO
update now runs before sub-mission k+1's rollout; the sub-missions share nothing but the
distribution, which stays fixed until the design step, so every rollout, objective and
update is the same computation (only the order in which they draw random numbers differs).
Each objective still sees its own critic before that critic's update. The ``design_<name>``
scalars a sub-mission logs at iteration ``it`` are the distribution its rollout was drawn
from (the design before that iteration's step; ``history[it]["mean"]`` is the one after).

Outputs of :func:`train_mission_orchid` with an ``out_dir``: ``config.json`` (resolved),
rsl_rl tensorboard logs per sub-mission (``<sub-mission>/``), the resumable ``checkpoint.pt``
(all runners, the shared distribution and its optimiser, the history, the RNG streams and the
envs' buffers; a rerun with the same ``out_dir`` resumes from it exactly; the one before
stays as ``checkpoint_prev.pt``, where a resume falls back, with a warning, when the newer
one is truncated or damaged), ``design_trajectory.png``, ``report.json``, ``report.md`` and
the final robot as a UsdPhysics stage ``design.usda``
(:func:`warp_spacebot.usd.write_robot_stage`).

:func:`compare_mission` gives table-5.4-style scores (per sub-mission mean return and success
rate) of the ORCHID robot and policies against the mission's Ta-DAH robot
(:func:`warp_spacebot.envs.space_robot.default_design`, table 4.7) trained with plain PPO at
the same budget.

Env settings: the ``quick`` and ``tiny`` presets use the registry's default sub-missions
(feasible and learnable: sized actuators, a 10 Hz policy, shell starts, the relative
observation and the progress reward, :mod:`warp_spacebot.envs.space_robot`); ``tiny`` cuts
the episodes to 8 steps for smoke runs. The ``thesis`` preset keeps the thesis env
(:data:`~warp_spacebot.envs.space_robot.THESIS_SETTINGS`) and sec. 5.1.6's budget.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from rsl_rl.algorithms import PPO
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict
from tqdm.auto import tqdm

from warp_spacebot.config_io import to_jsonable
from warp_spacebot.envs.adapters import RslRlVecEnv
from warp_spacebot.envs.space_robot import SUB_MISSION_KEYS, SpaceRobotEnv, default_design
from warp_spacebot.io import write_json, write_text
from warp_spacebot.missions.names import mission_key
from warp_spacebot.training.checkpoint import (
    CheckpointError,
    CheckpointRunner,
    capture_run_state,
    check_run_config,
    load_checkpoint,
    restore_run_state,
    save_checkpoint,
    write_run_config,
)
from warp_spacebot.training.orchid.algorithm import (
    OrchidPPO,
    design_step_update,
    gradient_norms,
    make_design_optimizer,
)
from warp_spacebot.training.orchid.config import VALUE_PATHS
from warp_spacebot.training.orchid.design_space import DesignDistribution
from warp_spacebot.training.orchid.env import DesignVecEnv
from warp_spacebot.training.orchid.mission_config import (
    MissionOrchidConfig,
    mission_orchid_config,
    mission_robot,
)
from warp_spacebot.training.orchid.mission_report import (
    compare_md,
    env_note,
    evaluate_mission,
    report_md,
)
from warp_spacebot.training.orchid.report import (
    critic_label,
    design_step_label,
    plot_design_trajectory,
)
from warp_spacebot.training.ppo import to_rsl_rl
from warp_spacebot.training.rsl_compat import OuterLoopRunner

__all__ = [
    "CHECKPOINT",
    "PREVIOUS_CHECKPOINT",
    "DesignRecord",
    "MissionOrchidPPO",
    "MissionOrchid",
    "MissionOrchidResult",
    "mission_design_objective",
    "design_gradient_split",
    "train_mission_orchid",
    "train_mission_ppo",
    "compare_mission",
]

#: Checkpoint file of a mission run (in its ``out_dir``).
CHECKPOINT = "checkpoint.pt"

#: The checkpoint before :data:`CHECKPOINT` (a resume's fallback when that one is damaged).
PREVIOUS_CHECKPOINT = "checkpoint_prev.pt"


def _save_keeping_previous(trainer: MissionOrchid, ckpt: str) -> None:
    """Save ``trainer`` to ``ckpt``, the checkpoint there before kept as
    :data:`PREVIOUS_CHECKPOINT` (both moves atomic: a crash leaves one or both)."""
    if os.path.isfile(ckpt):
        os.replace(ckpt, os.path.join(os.path.dirname(ckpt), PREVIOUS_CHECKPOINT))
    trainer.save(ckpt)


def _resume_newest_intact(trainer: MissionOrchid, ckpt: str) -> None:
    """Load :data:`CHECKPOINT`, or :data:`PREVIOUS_CHECKPOINT` when that one is missing,
    truncated or damaged (skipped with a ``UserWarning``); neither intact: a fresh start."""
    for path in (ckpt, os.path.join(os.path.dirname(ckpt), PREVIOUS_CHECKPOINT)):
        if not os.path.isfile(path):
            continue
        try:
            trainer.load(path, resume=True)
            return
        except CheckpointError as exc:
            warnings.warn(f"skipping {exc}", UserWarning, stacklevel=3)
    warnings.warn(f"no intact checkpoint in {os.path.dirname(ckpt)!r}; starting afresh",
                  UserWarning, stacklevel=3)  # fmt: skip


# ---------------------------------------------------------------------------------------------
# The per-sub-mission algorithm and the shared design objective
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DesignRecord:
    """What one sub-mission's :meth:`MissionOrchidPPO.update` keeps for the mission's design
    step.

    Attributes:
        objective: ``value_design_coef * J_v + direct_design_coef * J_vd`` of the rollout.
        grads: Its gradient in each of the shared distribution's parameters (``None``: it
            does not depend on that parameter), in ``parameters()`` order.
        info: The log entries of
            :meth:`~warp_spacebot.training.orchid.OrchidPPO.design_gradients` (J_v, J_vd,
            episodes and the gradient of each part in the design mean).
    """

    objective: float
    grads: tuple[torch.Tensor | None, ...]
    info: dict[str, Any]


class MissionOrchidPPO(OrchidPPO):
    """:class:`OrchidPPO` of one sub-mission, with a design distribution shared by all.

    rsl_rl calls :meth:`update` at the end of each ``learn`` iteration, after the rollout:
    it evaluates :meth:`design_objective` on that rollout (actor and critic as they collected
    it), keeps the objective and its gradient in the shared parameters in
    :attr:`design_record`, then runs rsl_rl's PPO update only. The design step belongs to the
    mission (:meth:`MissionOrchid.design_step`), which sums the records of all sub-missions.
    :meth:`share_design` swaps the algorithm's own distribution for the shared one (and lets
    its env draw from it).
    """

    design_record: DesignRecord | None = None
    """The last :meth:`update`'s record; the mission's design step takes it (and clears it)."""

    def share_design(self, dist: DesignDistribution, optimizer: torch.optim.Optimizer) -> None:
        """Use the mission's distribution and optimiser; every env starts a new episode."""
        self.design_dist = dist
        self.design_optimizer = optimizer
        self.env.set_sampler(dist.sample)

    def design_objective(self) -> tuple[torch.Tensor, dict[str, float]]:
        """``value_design_coef * J_v + direct_design_coef * J_vd`` of the stored rollout,
        differentiable in the shared distribution's parameters, and its log entries.

        Pops the episodes finished since the last call (J_vd's data), as :meth:`design_step`.
        """
        st = self.storage
        obs = st.observations.clone()  # rollout tensors: clone before autograd
        actions = st.actions.clone()
        dones = st.dones.clone().bool().squeeze(-1)
        mean, std = (p.clone() for p in st.distribution_params[:2])
        u = self.design_dist.reparameterise(obs["design_sample"])
        j_v = self.value_objective(u, obs, actions, dones, mean, std)
        j_vd, episodes = self.direct_objective()
        total = self.value_design_coef * j_v + self.direct_design_coef * j_vd
        return total, {
            "J_v": float(j_v.detach()),
            "J_vd": float(j_vd.detach()),
            "episodes": episodes,
        }

    def record_design_objective(self) -> DesignRecord:
        """The stored rollout's design objective and its gradient (the sum of its parts,
        :meth:`~warp_spacebot.training.orchid.OrchidPPO.design_gradients`, logged in
        ``info``), as :attr:`design_record`."""
        total, grads, info = self.design_gradients()
        self.design_record = DesignRecord(float(total), tuple(grads), info)
        return self.design_record

    def update(self) -> dict[str, float]:
        """:meth:`record_design_objective`, then rsl_rl's PPO epochs (the design step is the
        mission's); the losses rsl_rl logs gain the sub-mission's J_v and J_vd and the
        design distribution the rollout was drawn from."""
        info = self.record_design_objective().info
        dist = self.design_dist
        with torch.no_grad():
            design, std = dist.design().tolist(), dist.design_std().tolist()
        losses = PPO.update(self)
        losses["design_objective"] = info["J_v"]
        losses["design_J_vd"] = info["J_vd"]
        losses.update(gradient_norms(info))
        for n, m, s in zip(dist.space.names, design, std):
            losses[f"design_{n}"] = m
            losses[f"design_{n}_std"] = s
        return losses


def mission_design_objective(
    algs: Mapping[str, MissionOrchidPPO],
) -> tuple[torch.Tensor, dict[str, tuple[torch.Tensor, dict[str, float]]]]:
    """The mission's design objective: the sum over sub-missions of their objectives.

    :meth:`MissionOrchid.design_step` ascends its gradient as the sum of the gradients the
    sub-missions recorded (:class:`DesignRecord`), one term per ``learn`` iteration; this
    function is the same objective on the algorithms' stored rollouts in one graph.

    Args:
        algs: Sub-mission key -> its algorithm (all sharing one distribution), each with a
            stored rollout.

    Returns:
        ``(total, parts)``: the scalar sum (differentiable in the shared distribution's
        parameters) and ``key -> (objective, log entries)``.
    """
    parts = {k: a.design_objective() for k, a in algs.items()}
    total = sum(p[0] for p in parts.values())
    return total, parts


# ---------------------------------------------------------------------------------------------
# The trainer
# ---------------------------------------------------------------------------------------------


def _algorithm_cfg(cfg: MissionOrchidConfig) -> dict[str, Any]:
    """rsl_rl train cfg of one sub-mission runner (a fresh dict: rsl_rl mutates it)."""
    ppo = dataclasses.replace(
        cfg.ppo,
        algorithm_class=MissionOrchidPPO,
        algorithm_kwargs={**dict(cfg.ppo.algorithm_kwargs), **cfg.design_kwargs()},
    )
    return to_rsl_rl(ppo)


class MissionOrchid:
    """The hard-gated mission trainer: one runner per sub-mission, one shared design.

    Attributes:
        cfg: The run's config.
        space: The design space.
        design_dist: The shared :class:`DesignDistribution`.
        design_optimizer: Its optimiser (``cfg.design_optimizer``; one step per
            :meth:`iterate`).
        runners: Sub-mission key -> its rsl_rl runner (an
            :class:`~warp_spacebot.training.rsl_compat.OuterLoopRunner`; ``runner.alg`` a
            :class:`MissionOrchidPPO`, ``runner.env`` a :class:`DesignVecEnv`).
        history: Per iteration ``{"mean", "std", "objective", "grad", "sub_missions":
            {key: {"J_v", "J_vd", "episodes", "grad_J_v", "grad_dynamics",
            "grad_observation", "grad_critic_design", "grad_J_vd",
            "mean_episode_return"}}}`` (the gradients in the design mean, per part, of
            :meth:`~warp_spacebot.training.orchid.OrchidPPO.design_gradients`).
        iteration: Iterations done.
        seconds: Wall time of the iterations done (resumed runs included) [s].

    Args:
        cfg: The config.
        log_dir: Parent folder of the per-sub-mission tensorboard logs, or ``None``.
    """

    def __init__(self, cfg: MissionOrchidConfig, log_dir: str | None = None) -> None:
        self.cfg = cfg
        self.space = cfg.resolved_design_space()
        torch.manual_seed(cfg.ppo.seed)
        self.design_dist = DesignDistribution(self.space, min_std=cfg.design_min_std)
        self.design_optimizer = make_design_optimizer(
            self.design_dist.parameters(), cfg.design_optimizer, cfg.design_lr
        )
        self.runners: dict[str, OuterLoopRunner] = {}
        self.env_cfgs = {}
        for k, key in enumerate(cfg.sub_missions):
            env_cfg = cfg.env_cfg(key)
            self.env_cfgs[key] = env_cfg
            torch.manual_seed(cfg.ppo.seed + k)
            env = DesignVecEnv(SpaceRobotEnv(env_cfg), self.space, seed=cfg.ppo.seed + k)
            sub_dir = None if log_dir is None else os.path.join(log_dir, key)
            with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints the models
                runner = OuterLoopRunner(
                    env, _algorithm_cfg(cfg), log_dir=sub_dir, device=cfg.ppo.device
                )
            runner.alg.share_design(self.design_dist, self.design_optimizer)
            self.runners[key] = runner
        self.history: list[dict[str, Any]] = []
        self.iteration = 0
        self.seconds = 0.0

    @property
    def algs(self) -> dict[str, MissionOrchidPPO]:
        """Sub-mission key -> algorithm."""
        return {k: r.alg for k, r in self.runners.items()}

    def learn_sub_missions(self) -> dict[str, float]:
        """Step 1 of an iteration (module docstring): every runner's rsl_rl ``learn``
        iteration (rollout, recorded design objective, PPO update), logged under index
        :attr:`iteration`; returns key -> mean return of the episodes that ended in it."""
        returns = {}
        for key, runner in self.runners.items():
            with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints a page per call
                runner.learn_iteration(self.iteration)
            done = runner.env.env.pop_completed_returns()
            returns[key] = float(np.mean(done)) if done else float("nan")
        return returns

    def design_step(self) -> dict[str, Any]:
        """Step 2: one step (:func:`~warp_spacebot.training.orchid.design_step_update`, the
        config's ``design_optimizer``) ascending the summed objective (the sum of the
        gradients the sub-missions recorded in this iteration's updates); returns the history
        entry (its ``sub_missions`` carry each sub-mission's gradient decomposition)."""
        records = {k: a.design_record for k, a in self.algs.items()}
        missing = [k for k, r in records.items() if r is None]
        if missing:
            raise RuntimeError(
                f"design_step: no design objective recorded for {missing}; every sub-mission "
                "needs an update (learn_sub_missions) before the step"
            )
        dist = self.design_dist
        params = list(dist.parameters())
        grads = []  # d/dparam of sum_k objective_k = sum_k d objective_k/dparam
        for i in range(len(params)):
            parts = [r.grads[i] for r in records.values() if r.grads[i] is not None]
            grads.append(sum(parts[1:], parts[0]) if parts else None)
        design_step_update(self.design_optimizer, params, grads, self.cfg.design_max_step)
        for alg in self.algs.values():
            alg.design_record = None
        with torch.no_grad():
            design, std = dist.design(), dist.design_std()
        grad_mean = grads[0] if grads[0] is not None else torch.zeros_like(dist.mean)
        return {
            "mean": design.tolist(),
            "std": std.tolist(),
            "objective": sum(r.objective for r in records.values()),
            "grad": grad_mean.tolist(),
            "sub_missions": {k: dict(r.info) for k, r in records.items()},
        }

    def iterate(self) -> dict[str, Any]:
        """One mission iteration (module docstring): :meth:`learn_sub_missions`, then
        :meth:`design_step`."""
        t0 = time.perf_counter()
        returns = self.learn_sub_missions()
        entry = self.design_step()
        for key, ret in returns.items():
            entry["sub_missions"][key]["mean_episode_return"] = ret
        self.history.append(entry)
        self.iteration += 1
        self.seconds += time.perf_counter() - t0
        return entry

    def close_logs(self) -> None:
        """Flush and stop every runner's log writer (the end of a run)."""
        for runner in self.runners.values():
            runner.close_logs()

    # ------------------------------------------------------------------ checkpoints

    def state_dict(self) -> dict[str, Any]:
        """Everything to resume: every runner's algorithm (actor, critic, optimiser), the
        shared distribution and its optimiser, the history, the iteration count, and under
        ``"run_state"`` every RNG stream with each runner's env and algorithm buffers
        (:func:`~warp_spacebot.training.checkpoint.capture_run_state`)."""
        return {
            "iteration": self.iteration,
            "seconds": self.seconds,
            "design_state_dict": self.design_dist.state_dict(),
            "design_optimizer_state_dict": self.design_optimizer.state_dict(),
            "history": list(self.history),
            "design_names": list(self.space.names),
            "runners": {
                k: {**r.alg.save(), "iter": self.iteration} for k, r in self.runners.items()
            },
            "run_state": {k: capture_run_state(r.env, r.alg) for k, r in self.runners.items()},
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write :meth:`state_dict` to ``path`` (atomic and fsync'ed, weights only)."""
        save_checkpoint(path, self.state_dict())

    def load(self, path: str | os.PathLike, *, resume: bool = False) -> None:
        """Restore a :meth:`save` checkpoint (read weights only; a bad file raises
        :class:`~warp_spacebot.training.checkpoint.CheckpointError` naming it); every env then
        starts a new episode with a design from the restored distribution. With ``resume``
        (a training run going on) the RNG streams and the envs' and algorithms' buffers of
        the checkpoint come back instead, so the run continues exactly where it was saved
        (checkpoints of older versions hold none: new episodes then)."""
        d = load_checkpoint(path, map_location=self.cfg.ppo.device)
        if list(d["design_names"]) != list(self.space.names) or set(d["runners"]) != set(
            self.runners
        ):
            raise ValueError(
                f"checkpoint {path} is for design {d['design_names']} and "
                f"sub-missions {sorted(d['runners'])}; this run has "
                f"{list(self.space.names)} and {sorted(self.runners)}"
            )
        for key, runner in self.runners.items():
            runner.alg.load(d["runners"][key], None, True)
        self.design_dist.load_state_dict(d["design_state_dict"])
        self.design_optimizer.load_state_dict(d["design_optimizer_state_dict"])
        self.history = list(d["history"])
        self.iteration = int(d["iteration"])
        self.seconds = float(d.get("seconds", 0.0))
        for runner in self.runners.values():
            runner.env.set_sampler(self.design_dist.sample)
        if resume and "run_state" in d:  # last: building and set_sampler drew from the RNGs
            for key, runner in self.runners.items():
                restore_run_state(d["run_state"][key], runner.env, runner.alg)

    def design(self) -> dict[str, float]:
        """The final design ``{name: value}`` (the distribution mean, bounded)."""
        with torch.no_grad():
            return dict(zip(self.space.names, self.design_dist.design().tolist()))

    def design_std(self) -> dict[str, float]:
        """The design std ``{name: value}`` [entry units]."""
        with torch.no_grad():
            return dict(zip(self.space.names, self.design_dist.design_std().tolist()))

    def policies(self) -> dict[str, Callable[[TensorDict], torch.Tensor]]:
        """Sub-mission key -> deterministic inference policy."""
        return {k: r.get_inference_policy() for k, r in self.runners.items()}


# ---------------------------------------------------------------------------------------------


def design_gradient_split(trainer: MissionOrchid) -> dict[str, dict[str, Any]]:
    """Where each sub-mission's design gradient comes from, at the trainer's current state.

    Every sub-mission collects one rollout with its rsl_rl runner (no PPO update, no design
    step), then the gradients in the design distribution's mean of: J_v (eq. 5.11) as trained
    (through the re-simulated physics and the critic's design input), J_v through the
    physics alone (the critic sees the design detached, ``--physics-gradient-only``), and
    J_vd (eq. 5.12) over the episodes that ended in the rollout.

    Returns:
        Key -> ``{"j_v", "j_v_physics", "j_vd"}`` (gradients, one entry per design entry, in
        ``trainer.space.names`` order), ``"j_v_paths"`` (J_v's gradient split along
        :data:`~warp_spacebot.training.orchid.VALUE_PATHS`: dynamics, observation
        kinematics, the critic's design input; they sum to ``"j_v"``), ``"physics_share"``
        (``|g_physics| / |g_v|``), ``"cosine"`` (of ``g_v`` and ``g_physics``) and
        ``"episodes"`` (J_vd's).
    """
    out: dict[str, dict[str, Any]] = {}
    mean = trainer.design_dist.mean
    for key, runner in trainer.runners.items():
        alg = runner.alg
        got: dict[str, Any] = {}

        def probe(alg=alg, got=got) -> dict[str, float]:
            st = alg.storage
            obs, actions = st.observations.clone(), st.actions.clone()
            dones = st.dones.clone().bool().squeeze(-1)
            a_mean, a_std = (p.clone() for p in st.distribution_params[:2])
            own = alg.critic_design_gradient
            try:
                for name, through_critic in (("j_v", True), ("j_v_physics", False)):
                    alg.critic_design_gradient = through_critic
                    u = alg.design_dist.reparameterise(obs["design_sample"])
                    taps: dict[str, torch.Tensor] = {}
                    j = alg.value_objective(u, obs, actions, dones, a_mean, a_std, paths=taps)
                    (g,) = torch.autograd.grad(j, mean, retain_graph=True, allow_unused=True)
                    got[name] = torch.zeros_like(mean) if g is None else g
                    if through_critic:  # the three paths apart (they sum to g)
                        got["paths"] = {}
                        for path in VALUE_PATHS:
                            gp = at = None
                            if path in taps:
                                (at,) = torch.autograd.grad(
                                    j, taps[path], retain_graph=True, allow_unused=True
                                )
                            if at is not None:
                                (gp,) = torch.autograd.grad(
                                    taps[path], mean, at, retain_graph=True, allow_unused=True
                                )
                            got["paths"][path] = torch.zeros_like(mean) if gp is None else gp
            finally:
                alg.critic_design_gradient = own
            j_vd, got["episodes"] = alg.direct_objective()
            g = (
                torch.autograd.grad(j_vd, mean, allow_unused=True)[0]
                if j_vd.requires_grad
                else None
            )
            got["j_vd"] = torch.zeros_like(mean) if g is None else g
            return {}

        alg.update = probe  # the rollout only: this iteration trains nothing
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                runner.learn_iteration(trainer.iteration)
        finally:
            del alg.update
        g_v, g_p = got["j_v"].double(), got["j_v_physics"].double()
        norm_v = float(g_v.norm())
        out[key] = {
            "j_v": g_v.tolist(),
            "j_v_physics": g_p.tolist(),
            "j_vd": got["j_vd"].double().tolist(),
            "j_v_paths": {k: v.double().tolist() for k, v in got["paths"].items()},
            "physics_share": float(g_p.norm()) / norm_v if norm_v > 0 else None,
            "cosine": float(torch.nn.functional.cosine_similarity(g_v, g_p, dim=0))
            if norm_v > 0 and float(g_p.norm()) > 0
            else None,
            "episodes": int(got["episodes"]),
        }
    return out


@dataclass(frozen=True)
class MissionOrchidResult:
    """What :func:`train_mission_orchid` returns.

    Attributes:
        design: Final design ``{name: value}`` (shared distribution mean, bounded).
        design_std: Final std ``{name: value}`` [entry units].
        report: The report dict (also ``report.json``).
        seconds: Wall time of the training iterations, resumed runs included [s].
        trainer: The :class:`MissionOrchid` (runners, distribution, history).
    """

    design: dict[str, float]
    design_std: dict[str, float]
    report: dict[str, Any]
    seconds: float
    trainer: MissionOrchid


#: Config fields a resumed mission run may change (a longer budget).
_GROWABLE = ("mission_orchid.ppo.max_iterations", "rsl_rl.save_interval")


def train_mission_orchid(
    cfg: MissionOrchidConfig,
    *,
    out_dir: str | os.PathLike | None = None,
    iterations: int | None = None,
    evaluate: bool = True,
) -> MissionOrchidResult:
    """Train hard-gated ORCHID on ``cfg.mission`` and evaluate the final robot.

    With ``out_dir`` (module docstring for the files) an existing ``checkpoint.pt`` there is
    resumed: the run continues until ``iterations`` are done in total.

    Args:
        cfg: The config.
        out_dir: Output folder, or ``None`` for nothing on disk.
        iterations: Total iterations (default ``cfg.ppo.max_iterations``).
        evaluate: Score the final robot (:func:`evaluate_mission`, per sub-mission and
            chained); ``False`` leaves the report's ``scores`` empty (``spacebot experiment
            space`` scores it its own way, beside the oracle).
    """
    total = cfg.ppo.max_iterations if iterations is None else int(iterations)
    if total < 0:
        raise ValueError(f"iterations={iterations!r}; allowed: an int >= 0")
    out = None if out_dir is None else os.fspath(out_dir)
    trainer = MissionOrchid(cfg, log_dir=out)
    initial = dict(zip(trainer.space.names, trainer.space.tensor("init").tolist()))
    ckpt = None if out is None else os.path.join(out, CHECKPOINT)
    if out is not None:
        config = {
            "mission": cfg.mission,
            "mission_orchid": to_jsonable(cfg),
            "design_space": to_jsonable(trainer.space),
            "env": {k: to_jsonable(c) for k, c in trainer.env_cfgs.items()},
            "rsl_rl": to_jsonable(_algorithm_cfg(cfg)),
        }
        found = any(os.path.exists(os.path.join(out, n)) for n in (CHECKPOINT, PREVIOUS_CHECKPOINT))
        resumable = found and check_run_config(out, config, ignore=_GROWABLE)
        write_run_config(out, config, ignore=_GROWABLE)
        if resumable:
            _resume_newest_intact(trainer, ckpt)
    save_every = max(1, cfg.ppo.save_interval)
    for _ in tqdm(
        range(trainer.iteration, total), desc=f"ORCHID {cfg.mission}", disable=None, leave=False
    ):
        trainer.iterate()
        if ckpt is not None and trainer.iteration % save_every == 0:
            _save_keeping_previous(trainer, ckpt)
    if ckpt is not None:
        _save_keeping_previous(trainer, ckpt)
    trainer.close_logs()
    design, design_std = trainer.design(), trainer.design_std()
    scores = evaluate_mission(cfg, design, trainer.policies()) if evaluate else {}
    chained = None  # the whole mission per robot, state carried (needs every sub-mission)
    if evaluate and set(SUB_MISSION_KEYS) <= set(cfg.sub_missions):
        chained = evaluate_mission(cfg, design, trainer.policies(), carry_state=True)
    p = cfg.ppo
    steps = trainer.iteration * p.num_envs * p.num_steps_per_env * len(cfg.sub_missions)
    report = {
        "mission": cfg.mission,
        "preset": cfg.preset,
        "seed": p.seed,
        "horizon": cfg.horizon,
        "critic": critic_label(cfg),
        "design_step": design_step_label(cfg),
        "direct_samples": cfg.direct_samples,
        "sub_missions": list(cfg.sub_missions),
        "iterations": trainer.iteration,
        "env_steps": steps,
        "seconds": trainer.seconds,
        "initial_design": initial,
        "design": design,
        "design_std": design_std,
        "scores": scores,
        "scores_chained": chained,
        "eval_episodes": cfg.eval_episodes,
        "env_note": env_note(cfg),
        "history": trainer.history,
    }
    if out is not None:
        from warp_spacebot.usd import write_robot_stage

        names = list(trainer.space.names)
        if trainer.history:
            plot_design_trajectory(
                trainer.history,
                names,
                os.path.join(out, "design_trajectory.png"),
                title=f"Hard-gated ORCHID, {cfg.mission} mission",
            )
        robot = mission_robot(cfg.mission, design, cfg.nm)
        write_robot_stage(os.path.join(out, "design.usda"), robot, name="OrchidRobot")
        report["usd"] = "design.usda"
        write_json(os.path.join(out, "report.json"), report)
        write_text(os.path.join(out, "report.md"), report_md(report))
    return MissionOrchidResult(design, design_std, report, trainer.seconds, trainer)


# ---------------------------------------------------------------------------------------------
# The Ta-DAH baseline and the comparison (table 5.4)
# ---------------------------------------------------------------------------------------------


def train_mission_ppo(
    cfg: MissionOrchidConfig,
    *,
    out_dir: str | os.PathLike | None = None,
    iterations: int | None = None,
) -> tuple[dict[str, OnPolicyRunner], float]:
    """Plain rsl_rl PPO per sub-mission on the mission's Ta-DAH robot (the env default),
    with the same PPO config, env settings and budget as the ORCHID run.

    Returns:
        ``(runners, seconds)``: sub-mission key -> trained runner, and the wall time [s].
    """
    total = cfg.ppo.max_iterations if iterations is None else int(iterations)
    runners = {}
    t0 = time.perf_counter()
    for k, key in enumerate(cfg.sub_missions):
        torch.manual_seed(cfg.ppo.seed + k)
        env = RslRlVecEnv(SpaceRobotEnv(cfg.env_cfg(key)))
        log = None if out_dir is None else os.path.join(os.fspath(out_dir), key)
        train_cfg = to_rsl_rl(dataclasses.replace(cfg.ppo, save_interval=max(total, 1)))
        with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints a page per iteration
            runner = CheckpointRunner(env, train_cfg, log_dir=log, device=cfg.ppo.device)
            runner.learn(num_learning_iterations=total)
        runners[key] = runner
    return runners, time.perf_counter() - t0


def compare_mission(
    mission: str = "inner-bp",
    preset: str = "quick",
    seed: int = 0,
    out_dir: str | os.PathLike | None = None,
    tiny: bool = False,
    *,
    iterations: int | None = None,
) -> dict[str, Any]:
    """Table 5.4 for one mission: the ORCHID robot and policies vs the Ta-DAH robot + PPO.

    Both train for the same iterations of the same PPO config on the same env settings;
    both are scored by :func:`evaluate_mission` on the same evaluation seeds.

    Args:
        mission: Mission name.
        preset: :data:`MISSION_PRESETS` name (ignored with ``tiny``).
        seed: Seed of both runs.
        out_dir: Folder for ``orchid/``, ``tadah/``, ``compare.json`` and ``compare.md``.
        tiny: A seconds-long smoke budget (the ``tiny`` preset, 4 evaluation episodes).
        iterations: Iterations of both runs (default the preset's).

    Returns:
        ``{"mission", "preset", "seed", "iterations", "env_steps_per_run", "orchid":
        {"design", "scores", "seconds"}, "tadah": {"design", "scores", "seconds"},
        "wins"}``; ``scores`` per sub-mission ``{"mean_return", "max_return",
        "success_rate", "episodes"}``; ``wins`` counts the sub-missions where ORCHID's mean
        return is higher.
    """
    name = "tiny" if tiny else preset
    extra = {"eval_episodes": 4} if tiny else {}
    if iterations is not None:
        extra["iterations"] = iterations
    cfg = mission_orchid_config(mission, name, seed=seed, **extra)
    out = None if out_dir is None else os.fspath(out_dir)
    orchid = train_mission_orchid(cfg, out_dir=None if out is None else os.path.join(out, "orchid"))
    runners, ppo_seconds = train_mission_ppo(
        cfg, out_dir=None if out is None else os.path.join(out, "tadah")
    )
    tadah = default_design(mission_key(mission), cfg.nm)
    tadah_design = dict(zip(["dx", "dy", "dz", "m_sc"], [*tadah.base_dims, tadah.base_mass]))
    tadah_design.update({f"l{i + 1}": v for i, v in enumerate(tadah.link_lengths)})
    tadah_scores = evaluate_mission(
        cfg, None, {k: r.get_inference_policy() for k, r in runners.items()}
    )
    o_scores = orchid.report["scores"]
    result = {
        "mission": cfg.mission,
        "preset": name,
        "seed": seed,
        "iterations": cfg.ppo.max_iterations,
        "env_steps_per_run": orchid.report["env_steps"],
        "env_note": env_note(cfg),
        "orchid": {"design": orchid.design, "scores": o_scores, "seconds": orchid.seconds},
        "tadah": {
            "design": {n: tadah_design[n] for n in orchid.design},
            "scores": tadah_scores,
            "seconds": ppo_seconds,
        },
        "wins": sum(
            o_scores[k]["mean_return"] > tadah_scores[k]["mean_return"] for k in cfg.sub_missions
        ),
    }
    if out is not None:
        write_json(os.path.join(out, "compare.json"), result)
        write_text(os.path.join(out, "compare.md"), compare_md(result))
    return result
