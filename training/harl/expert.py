"""HARL's expert and modification network (sec. 6.1, 6.1.1).

* :func:`train_expert` / :func:`load_expert`: the expert ``pi_zeta``, a PPO actor trained on the
  nominal morphology only and frozen (sec. 6.1); :func:`expert_ppo_config` is its PPO config in
  a run, :func:`build_expert` builds it from a network spec (:func:`expert_spec`) and weights.
* :class:`ModificationActor`: the modification network ``pi_psi`` (sec. 6.1.1), an rsl_rl
  ``MLPModel`` whose input is ``s_bar = v (+) s (+) a_hat`` (eq. 6.1's conditioning). Selected
  by ``class_name`` (:data:`MODIFICATION_ACTOR`, which names the package
  ``warp_spacebot.training.harl``), its frozen expert built from the actor config
  (:func:`harl_rsl_rl_cfg`), so rsl_rl's PPO trains, saves and loads it unchanged.
* ``_resolve_expert``: a run's expert, given, loaded from a checkpoint, resumed or trained.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch
from rsl_rl.models import MLPModel
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict

from warp_spacebot.config_io import to_jsonable
from warp_spacebot.envs.registry import get_task
from warp_spacebot.training.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from warp_spacebot.training.class_names import check_class_names, resolve_class_name
from warp_spacebot.training.harl.config import HarlConfig
from warp_spacebot.training.harl.env import _nominal_overrides
from warp_spacebot.training.ppo import PPOConfig, to_rsl_rl

__all__ = [
    "ModificationActor",
    "MODIFICATION_ACTOR",
    "expert_spec",
    "build_expert",
    "harl_rsl_rl_cfg",
    "train_expert",
    "load_expert",
    "expert_ppo_config",
    "EXPERT_SNAPSHOT",
]


class ModificationActor(MLPModel):
    """The modification network ``pi_psi(a_bar | v, s, a_hat)`` (sec. 6.1.1) as an rsl_rl model.

    MLP input, in this order: ``normalise(cat(obs[g] for g in obs_groups["actor"]))`` followed
    by the frozen expert's deterministic action ``a_hat = expert(obs)`` (un-normalised, width
    ``output_dim``: the expert acts in the same action space). With the actor groups
    ``("design", "policy")`` that is ``v (+) s (+) a_hat`` exactly as in sec. 6.1.1; the
    failure-mode variant uses ``("failure_mask", "policy")``. Output: the action for the robot
    with morphology v.

    Selected by name, ``class_name = "warp_spacebot.training.harl:ModificationActor"``, so an
    rsl_rl config or checkpoint names it; :func:`harl_rsl_rl_cfg` writes the actor config. The
    expert is built from the config at construction: ``expert_cfg`` is the expert's own rsl_rl
    actor config (``class_name``, ``hidden_dims``, ``activation``, ``obs_normalization``,
    ``distribution_cfg``) plus ``obs_groups``, the groups it reads (``["policy"]``: the
    observation with failed sensors zeroed); its weights come from ``expert_checkpoint`` (an
    rsl_rl ``model_<it>.pt``, its ``"actor_state_dict"``) or ``expert_state_dict``. The
    expert is frozen (eval mode, no gradients) and held outside the module tree: it is not in
    this model's ``state_dict``, parameters or ``train()`` switches, so rsl_rl's PPO trains and
    checkpoints the modification network alone. ``to(device)`` moves it along. TorchScript /
    ONNX export is not offered (rsl_rl's exporters copy a plain MLP and would drop the expert).

    Args:
        obs: Observation groups (rsl_rl passes them at construction).
        obs_groups: rsl_rl's resolved observation sets.
        obs_set: ``"actor"``.
        output_dim: Action width A.
        expert_cfg: The expert's actor config and ``obs_groups`` (see above).
        expert_checkpoint: rsl_rl checkpoint with the expert's ``"actor_state_dict"``.
        expert_state_dict: The expert's weights directly (exactly one of the two).
        **kwargs: :class:`rsl_rl.models.MLPModel` options of the modification network.
    """

    def __init__(
        self, obs: TensorDict, obs_groups: dict, obs_set: str, output_dim: int, *,
        expert_cfg: Mapping[str, Any] | None = None, expert_checkpoint: str | None = None,
        expert_state_dict: Mapping[str, torch.Tensor] | None = None, **kwargs: Any,
    ) -> None:  # fmt: skip
        if expert_cfg is None:
            raise ValueError("ModificationActor: expert_cfg is required (the expert's rsl_rl "
                             "actor config plus its obs_groups)")  # fmt: skip
        if (expert_checkpoint is None) == (expert_state_dict is None):
            raise ValueError(
                "ModificationActor: give exactly one of expert_checkpoint (a path) and "
                f"expert_state_dict; got expert_checkpoint={expert_checkpoint!r} and "
                f"{'a' if expert_state_dict is not None else 'no'} expert_state_dict"
            )
        object.__setattr__(self, "_expert_dim", int(output_dim))  # read by _get_latent_dim
        super().__init__(obs, obs_groups, obs_set, output_dim, **kwargs)
        # the expert's throw-away initialisation must not move the torch RNG stream that
        # initialises the critic and samples the actions
        with torch.random.fork_rng(devices=[]):
            expert = build_expert(obs, output_dim, expert_cfg, checkpoint=expert_checkpoint,
                                  state_dict=expert_state_dict)  # fmt: skip
        object.__setattr__(self, "expert", expert)  # not a submodule: kept out of state_dict

    def _get_latent_dim(self) -> int:
        return self.obs_dim + self._expert_dim

    def _apply(self, fn, recurse: bool = True):
        super()._apply(fn, recurse)
        expert = self.__dict__.get("expert")
        if expert is not None:
            expert._apply(fn, recurse)
        return self

    def expert_action(self, obs: TensorDict) -> torch.Tensor:
        """``a_hat`` ``(B, A)``: the expert's deterministic action for the observation."""
        with torch.no_grad():
            return self.expert(obs)

    def get_latent(self, obs: TensorDict, masks: torch.Tensor | None = None, hidden_state=None):
        """``(B, obs_dim + A)``: normalised actor groups, then ``a_hat``."""
        latent = super().get_latent(obs, masks, hidden_state)
        return torch.cat([latent, self.expert_action(obs).to(latent.dtype)], dim=-1)

    def as_jit(self):
        """Not supported: rsl_rl's exporter copies a plain MLP and would drop the expert."""
        raise NotImplementedError(
            "ModificationActor cannot be exported with rsl_rl's JIT "
            "exporter (the frozen expert is not part of the copy)"
        )

    def as_onnx(self, verbose: bool = False):
        """Not supported (see :meth:`as_jit`)."""
        raise NotImplementedError(
            "ModificationActor cannot be exported with rsl_rl's ONNX "
            "exporter (the frozen expert is not part of the copy)"
        )


#: ``class_name`` of the modification network in rsl_rl configs. It names the package
#: ``warp_spacebot.training.harl`` (which re-exports the class), as the configs and
#: checkpoints of earlier runs do.
MODIFICATION_ACTOR = "warp_spacebot.training.harl:ModificationActor"


def _freeze(model: torch.nn.Module) -> torch.nn.Module:
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


def expert_spec(cfg: PPOConfig) -> dict[str, Any]:
    """The ``expert_cfg`` of :class:`ModificationActor` for an expert trained with ``cfg``:
    its rsl_rl actor config plus ``obs_groups`` (its actor groups). JSON-ready."""
    return {"obs_groups": list(cfg.actor_obs_groups), **to_jsonable(to_rsl_rl(cfg)["actor"])}


def build_expert(
    obs: TensorDict, output_dim: int, spec: Mapping[str, Any], *,
    checkpoint: str | None = None, state_dict: Mapping[str, torch.Tensor] | None = None,
) -> MLPModel:  # fmt: skip
    """The frozen expert actor described by ``spec`` (:func:`expert_spec`) with the weights of
    ``checkpoint`` (an rsl_rl ``model_<it>.pt``) or ``state_dict``."""
    spec = dict(spec)
    groups = list(spec.pop("obs_groups", ["policy"]))
    key_path = tuple(spec.pop("state_dict_key", ("actor_state_dict",)))
    spec.pop("source", None)  # provenance only (e.g. the ORCHID run, :func:`orchid_expert`)
    missing = [g for g in groups if g not in obs.keys()]
    if missing:
        raise ValueError(f"expert obs_groups {groups}: groups {missing} are not among the "
                         f"env's observation groups {sorted(obs.keys())}")  # fmt: skip
    spec.setdefault("class_name", "MLPModel")
    # the spec may come from a run folder's config.json: every class name is allow-listed
    check_class_names(spec, "expert spec")
    kw = copy.deepcopy({k: v for k, v in spec.items() if k != "class_name"})  # as rsl_rl's
    cls = resolve_class_name(spec["class_name"], "expert spec class_name")
    device = next(iter(obs.values())).device
    expert = cls(obs, {"expert": groups}, "expert", int(output_dim), **kw).to(device)
    if checkpoint is not None:
        if not os.path.isfile(checkpoint):
            raise CheckpointError(
                f"expert_checkpoint={checkpoint!r} is not a file; allowed: "
                "an rsl_rl checkpoint (model_<it>.pt) of the expert"
            )
        state_dict = load_checkpoint(checkpoint, map_location=device)  # weights only
        for k in key_path:
            if not isinstance(state_dict, Mapping) or k not in state_dict:
                raise ValueError(
                    f"expert_checkpoint={checkpoint!r} has no entry "
                    f"{list(key_path)} (state_dict_key of the expert spec)"
                )
            state_dict = state_dict[k]
    _check_state_dict_shapes(expert, state_dict, groups, obs, int(output_dim))
    expert.load_state_dict(state_dict)
    return _freeze(expert)


def _check_state_dict_shapes(
    model: torch.nn.Module,
    state_dict: Mapping[str, torch.Tensor],
    groups: Sequence[str],
    obs: TensorDict,
    output_dim: int,
) -> None:
    """``ValueError`` naming the tensors whose shapes differ between the expert built on this
    env (obs groups ``groups``, ``output_dim`` actions) and the weights to load: the expert
    was trained on an env with other observation widths or another action count."""
    own = model.state_dict()
    bad = {k: (tuple(v.shape), tuple(own[k].shape)) for k, v in state_dict.items()
           if k in own and tuple(v.shape) != tuple(own[k].shape)}  # fmt: skip
    if bad:
        widths = {g: int(obs[g].shape[-1]) for g in groups}
        raise ValueError(
            f"the expert's weights do not fit this env: tensor shapes {{name: (weights, this "
            f"env)}} = {bad}; this env gives the expert's obs groups widths {widths} (sum "
            f"{sum(widths.values())}) and {output_dim} actions"
        )


def harl_rsl_rl_cfg(
    ppo: PPOConfig, expert_cfg: Mapping[str, Any] | None = None, *,
    expert_checkpoint: str | None = None,
    expert_state_dict: Mapping[str, torch.Tensor] | None = None,
) -> dict[str, Any]:  # fmt: skip
    """rsl_rl ``train_cfg`` of ``ppo`` whose actor is the :class:`ModificationActor` on the
    expert ``expert_cfg`` (with ``expert_checkpoint`` or ``expert_state_dict``); without
    ``expert_cfg`` the plain :func:`~warp_spacebot.training.ppo.to_rsl_rl`."""
    cfg = to_rsl_rl(ppo)
    if expert_cfg is not None:
        cfg["actor"].update(class_name=MODIFICATION_ACTOR, expert_cfg=dict(expert_cfg))
        if expert_checkpoint is not None:
            cfg["actor"]["expert_checkpoint"] = str(expert_checkpoint)
        if expert_state_dict is not None:
            cfg["actor"]["expert_state_dict"] = expert_state_dict
    return cfg


def train_expert(
    task: str, cfg: PPOConfig, iterations: int, *, log_dir: str | None = None,
    env_overrides: Mapping[str, Any] | None = None, resume: bool = False,
    on_iteration: Callable[[int], None] | None = None,
) -> OnPolicyRunner:  # fmt: skip
    """Train the expert with PPO on ``task`` at its nominal design (no design sampling, no
    failures; ``env_overrides`` otherwise).

    Checkpoints go to ``log_dir`` every ``cfg.save_interval`` iterations (``model_<it>.pt``,
    the last one ``model_<iterations - 1>.pt``) when given; with ``resume`` an interrupted
    expert run there continues from its newest intact checkpoint (a complete one returns at
    once). ``on_iteration(it)`` is called after every PPO iteration.
    """
    from warp_spacebot.training.ppo import learn_to, make_runner

    runner = make_runner(task, cfg, log_dir=log_dir, resume=resume, on_iteration=on_iteration,
                         env_overrides=_nominal_overrides(env_overrides))  # fmt: skip
    learn_to(runner, iterations)
    return runner


def load_expert(
    task: str, cfg: PPOConfig, checkpoint: str, *,
    env_overrides: Mapping[str, Any] | None = None,
) -> MLPModel:  # fmt: skip
    """The expert actor of a PPO ``checkpoint`` (trained with ``cfg`` on ``task``), frozen."""
    spec = get_task(task)
    env = spec.make_env(num_envs=1, seed=cfg.seed, **_nominal_overrides(env_overrides))
    obs = TensorDict(env.get_observations(), batch_size=[1])
    return build_expert(obs, env.num_actions, expert_spec(cfg), checkpoint=checkpoint)


def expert_ppo_config(cfg: HarlConfig) -> PPOConfig:
    """The expert's PPO config: ``cfg.expert_ppo`` reading s (``"policy"`` and the extras),
    checkpointed at least every ``cfg.policy_iterations`` iterations (as often as the policy,
    whose run saves after every outer update), so an interrupted expert loses little."""
    extra = tuple(cfg.obs_groups_extra)
    every = min(cfg.expert_ppo.save_interval, cfg.policy_iterations)
    return dataclasses.replace(cfg.expert_ppo, actor_obs_groups=("policy", *extra),
                               critic_obs_groups=("critic", *extra),
                               save_interval=every)  # fmt: skip


def _expert_dir(log_dir: str) -> str:
    return os.path.join(log_dir, "expert")


#: The run's frozen copy of an expert given by ``expert_checkpoint`` (in its ``log_dir``).
EXPERT_SNAPSHOT = "expert_snapshot.pt"


def _resolve_expert(
    cfg: HarlConfig, log_dir: str | None, expert: torch.nn.Module | None, resume: bool,
    on_iteration: Callable[[int], None] | None = None,
) -> tuple[MLPModel | torch.nn.Module, dict[str, Any]]:  # fmt: skip
    """The frozen expert and the :class:`ModificationActor` keywords that rebuild it.

    Order: ``expert`` given (saved as ``expert/expert.pt`` under ``log_dir`` so the run's
    config names a file); ``cfg.expert_checkpoint`` (copied to ``log_dir``'s
    :data:`EXPERT_SNAPSHOT`, which the run's config names and a resumed run loads); with
    ``resume``, the expert given to an earlier call with this ``log_dir``
    (``expert/expert.pt``); else trained here into ``expert/`` (checkpointed every
    ``save_interval`` iterations of :func:`expert_ppo_config`; with ``resume`` an interrupted
    expert run continues from its newest intact checkpoint, a complete one is loaded).
    ``on_iteration`` is called with -1 when expert training starts, then with each of its
    PPO iteration indices.
    """
    spec = (
        dict(cfg.expert_spec)
        if cfg.expert_spec is not None
        else expert_spec(expert_ppo_config(cfg))
    )
    over = cfg.env_overrides
    if expert is not None:
        _freeze(expert)
        if log_dir is None:
            return expert, {"expert_cfg": spec, "expert_state_dict": expert.state_dict()}
        path = os.path.join(_expert_dir(log_dir), "expert.pt")
        save_checkpoint(path, {"actor_state_dict": expert.state_dict()})
        return expert, {"expert_cfg": spec, "expert_checkpoint": path}
    if cfg.expert_checkpoint is not None:
        path = cfg.expert_checkpoint
        snap = None if log_dir is None else os.path.join(log_dir, EXPERT_SNAPSHOT)
        if resume and snap is not None and os.path.isfile(snap):
            try:
                load_checkpoint(snap)
                path, spec = snap, {**spec, "state_dict_key": ["actor_state_dict"]}
            except CheckpointError as exc:  # the run's copy is damaged: copy the original again
                again = f"using --expert-checkpoint {cfg.expert_checkpoint!r} again"
                warnings.warn(f"HARL resume: {exc}; {again}", UserWarning, stacklevel=2)
        if cfg.expert_spec is not None or path == snap:
            probe = get_task(cfg.task).make_env(num_envs=1, seed=cfg.seed,
                                                **_nominal_overrides(over))  # fmt: skip
            obs = TensorDict(probe.get_observations(), batch_size=[1])
            actor = build_expert(obs, probe.num_actions, spec, checkpoint=path)
        else:
            actor = load_expert(cfg.task, expert_ppo_config(cfg), path, env_overrides=over)
        if snap is not None:
            # the run's own copy, named by its config: a checkpoint that moves on later (an
            # ORCHID run continued, a PPO run retrained) cannot change this run's expert
            if path != snap:
                save_checkpoint(snap, {"actor_state_dict": actor.state_dict()})
            path, spec = snap, {**spec, "state_dict_key": ["actor_state_dict"]}
        return actor, {"expert_cfg": spec, "expert_checkpoint": path}
    sub = None if log_dir is None else _expert_dir(log_dir)
    last = None if sub is None else os.path.join(sub, f"model_{cfg.expert_iterations - 1}.pt")
    given = None if sub is None else os.path.join(sub, "expert.pt")
    if resume and sub is not None:
        for path in (given, last):  # an expert given before, or a complete one trained here
            if not os.path.isfile(path):
                continue
            if path == last:
                try:
                    load_checkpoint(path)
                except CheckpointError as exc:  # train_expert resumes from the newest intact
                    then = "the expert's training resumes from its newest intact checkpoint"
                    warnings.warn(f"HARL resume: {exc}; {then}", UserWarning, stacklevel=2)
                    continue
            return (load_expert(cfg.task, expert_ppo_config(cfg), path, env_overrides=over),
                    {"expert_cfg": spec, "expert_checkpoint": path})  # fmt: skip
    # trained here, checkpointed like every run: a resumed run goes on from the newest intact
    # checkpoint of an interrupted expert run in expert/
    if on_iteration is not None:
        on_iteration(-1)  # the expert phase starts (a bar can open)
    runner = train_expert(
        cfg.task,
        expert_ppo_config(cfg),
        cfg.expert_iterations,
        log_dir=sub,
        env_overrides=over,
        resume=resume,
        on_iteration=on_iteration,
    )
    actor = _freeze(runner.alg.actor)
    if last is not None:
        return actor, {"expert_cfg": spec, "expert_checkpoint": last}
    return actor, {"expert_cfg": spec, "expert_state_dict": actor.state_dict()}
