"""HARL and HARL-A (thesis ch. 6): one policy for many morphologies, on rsl_rl's PPO.

* :func:`train_expert` / :func:`load_expert`: the expert ``pi_zeta``, a PPO actor trained on the
  nominal morphology only and frozen (sec. 6.1).
* :class:`ModificationActor`: the modification network ``pi_psi`` (sec. 6.1.1), an rsl_rl
  ``MLPModel`` whose input is ``s_bar = v (+) s (+) a_hat`` (eq. 6.1's conditioning); the critic
  is a plain ``MLPModel`` on ``s (+) v``. Selected by ``class_name``
  (:data:`MODIFICATION_ACTOR`), its frozen expert built from the actor config
  (:func:`harl_rsl_rl_cfg`), so rsl_rl's PPO trains, saves and loads it unchanged.
* :class:`MorphologyVecEnv`: the rsl_rl adapter whose resets draw each episode's morphology
  ``v_T`` (and failure mask) from a sampler (the adversary), and which records episode returns
  for the learning potential.
* :func:`train_harl`: HARL (``v`` uniform per episode, through the env's own
  ``design_low``/``design_high`` reset sampling), HARL-A (algorithm 3: the flow adversary of
  :mod:`warp_spacebot.training.flows` trained on learning potential), and the baselines PPO
  (random morphologies, no ``v`` input), HCP (``v`` in the observation) and HCP-A; optionally
  the failure-mode variant (sec. 6.2.6). Interrupted runs resume from their log dir.
* :func:`space_robot_setting`: the space robot's eq. 5.21 morphology within +-2 % of a design
  (sec. 6.2.7), as config overrides; with ``orchid_run`` centred on a hard-gated ORCHID
  mission run's final design, its sub-mission policy the expert (:func:`orchid_expert`).
* :func:`evaluate_designs`: deterministic return per morphology (tables 6.2-6.5, figs. 6.4-6.5).

Morphology ``v`` is the env's design columns ``columns`` (CartPole: ``[cart_mass [kg],
pole_length [m]]``; the pole-only experiment varies column 1 in [0.5, 10] m, table 6.1); the
other columns stay at the nominal design. In the failure-mode variant ``v`` is a vector in
[0, 1]^O, one entry per observation, and an entry <= 0.5 disables that sensor for the episode.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from rsl_rl.models import MLPModel
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict

from warp_spacebot.config_io import from_jsonable, to_jsonable
from warp_spacebot.envs.adapters import RslRlVecEnv
from warp_spacebot.envs.base import BatchedEnv, FailureConfig
from warp_spacebot.envs.registry import get_task
from warp_spacebot.envs.rollout import rollout, rsl_rl_policy
from warp_spacebot.io import atomic_path, write_json, write_text
from warp_spacebot.missions.names import mission_name
from warp_spacebot.training.checkpoint import (
    CheckpointError,
    CheckpointRunner,
    check_run_config,
    load_checkpoint,
    save_checkpoint,
)
from warp_spacebot.training.flows import (
    MorphologyFlow,
    fit_flow,
    learning_potential,
    make_adversary_flow,
    multinomial_resample,
    positive_weights,
)
from warp_spacebot.training.ppo import PPOConfig, to_rsl_rl
from warp_spacebot.training.rsl_compat import step_past_last_iteration
from warp_spacebot.validation import check_field

__all__ = [
    "ALGOS",
    "HarlConfig",
    "HarlResult",
    "ModificationActor",
    "MODIFICATION_ACTOR",
    "MorphologyVecEnv",
    "expert_spec",
    "build_expert",
    "harl_rsl_rl_cfg",
    "train_expert",
    "load_expert",
    "rollout_returns",
    "evaluate_designs",
    "test_designs",
    "estimate_learning_potential",
    "train_harl",
    "harl_config",
    "TINY_HARL",
    "run_harl",
    "space_robot_setting",
    "expert_ppo_config",
    "SPACE_ROBOT_MORPHOLOGY",
    "OrchidExpert",
    "orchid_expert",
]

#: ``--algo`` values: (uses the expert + modification network, uses the adversary, v input).
ALGOS: dict[str, tuple[bool, bool, bool]] = {
    "ppo": (False, False, False),
    "hcp": (False, False, True),
    "hcp-a": (False, True, True),
    "harl": (True, False, True),
    "harl-a": (True, True, True),
}

Sampler = Callable[[int], torch.Tensor]


# ---------------------------------------------------------------------------------------------
# Expert and modification network
# ---------------------------------------------------------------------------------------------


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


#: ``class_name`` of the modification network in rsl_rl configs.
MODIFICATION_ACTOR = f"{__name__}:ModificationActor"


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
    from rsl_rl.utils import resolve_class

    spec = dict(spec)
    groups = list(spec.pop("obs_groups", ["policy"]))
    key_path = tuple(spec.pop("state_dict_key", ("actor_state_dict",)))
    spec.pop("source", None)  # provenance only (e.g. the ORCHID run, :func:`orchid_expert`)
    missing = [g for g in groups if g not in obs.keys()]
    if missing:
        raise ValueError(f"expert obs_groups {groups}: groups {missing} are not among the "
                         f"env's observation groups {sorted(obs.keys())}")  # fmt: skip
    spec.setdefault("class_name", "MLPModel")
    cls, kw = resolve_class(spec)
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


def _nominal_overrides(env_overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Env overrides of the nominal morphology: ``env_overrides`` (the task setting, e.g. the
    space robot's quick-budget env) without design sampling or sensor failures."""
    return {**dict(env_overrides or {}), "design_low": None, "design_high": None,
            "failure": FailureConfig()}  # fmt: skip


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


# ---------------------------------------------------------------------------------------------
# Env adapter: per-episode morphology sampling and episode returns
# ---------------------------------------------------------------------------------------------


class MorphologyVecEnv(RslRlVecEnv):
    """:class:`~warp_spacebot.envs.RslRlVecEnv` that draws each episode's ``v_T`` at reset.

    With ``sampler`` (the adversary) a finished env restarts through ``env.reset(ids,
    design=...)`` with the columns ``columns`` drawn by ``sampler(k) -> (k, len(columns))``
    and the other columns kept; with ``failure_sampler(k) -> (k, O)`` in [0, 1] the episode's
    failure mask is ``sample <= 0.5`` (sec. 6.2.6). Without samplers the env's own reset
    sampling applies (``design_low``/``design_high``, ``FailureConfig``): that is HARL's uniform
    draw. Observations are the env's groups.

    The step is the base adapter's: :meth:`draw` is its
    :attr:`~warp_spacebot.envs.adapters.RslRlVecEnv.reset_sampler` (``{}`` without samplers,
    the env's own reset sampling) and :meth:`on_step` tracks the returns. With
    ``record=True`` every finished episode appends ``(v (len(columns),) or the failure
    sample (O,), return)`` to :attr:`episodes`, in completion order; the return is
    ``sum_t gamma^t r_t`` (eq. 6.2).
    """

    def __init__(
        self,
        env: BatchedEnv,
        columns: Sequence[int],
        *,
        sampler: Sampler | None = None,
        failure_sampler: Sampler | None = None,
        record: bool = False,
        gamma: float = 1.0,
    ) -> None:
        super().__init__(env, reset_sampler=self.draw)
        self.columns = torch.as_tensor(tuple(columns), dtype=torch.long)
        self.sampler, self.failure_sampler = sampler, failure_sampler
        self.record, self.gamma = record, float(gamma)
        n = env.num_envs
        self._ret = torch.zeros(n, dtype=torch.float64)
        self._disc = torch.ones(n, dtype=torch.float64)
        self._fail_v = torch.ones(n, env.obs_dim, dtype=torch.float64)
        self.episodes: list[tuple[torch.Tensor, float]] = []
        if sampler is not None or failure_sampler is not None:
            self.restart(torch.arange(n))

    def morphology(self) -> torch.Tensor:
        """The current episode's ``v`` per env: ``(N, len(columns))`` design columns, or the
        ``(N, O)`` failure sample with a ``failure_sampler``."""
        if self.failure_sampler is not None:
            return self._fail_v.clone()
        return self.env.design[:, self.columns].to(torch.float64)

    def restart(self, ids: torch.Tensor, design: torch.Tensor | None = None,
                failure_sample: torch.Tensor | None = None) -> None:  # fmt: skip
        """Start new episodes in ``ids`` with the given or freshly sampled ``v``."""
        self.env.reset(ids, **self.draw(ids, design, failure_sample))
        self._ret[ids], self._disc[ids] = 0.0, 1.0

    def draw(self, ids: torch.Tensor, design: torch.Tensor | None = None,
             failure_sample: torch.Tensor | None = None) -> dict[str, torch.Tensor]:  # fmt: skip
        """The :class:`~warp_spacebot.envs.adapters.ResetSampler` of this adapter: the next
        episode's ``env.reset`` arguments for ``ids`` ``(M,)``, from ``design`` ``(M,
        len(columns))`` / ``failure_sample`` ``(M, O)`` if given, else from :attr:`sampler` /
        :attr:`failure_sampler` (neither: ``{}``, the env's own reset sampling).

        Returns:
            ``{"design": (M, D_env)}`` (the other columns kept) and/or ``{"failure_mask":
            (M, O)}`` (``sample <= 0.5``).
        """
        k = len(ids)
        kw: dict[str, Any] = {}
        if design is not None or self.sampler is not None:
            v = design if design is not None else self.sampler(k)
            full = self.env.design[ids].clone()
            full[:, self.columns] = torch.as_tensor(v, dtype=full.dtype).reshape(k, -1)
            kw["design"] = full
        if failure_sample is not None or self.failure_sampler is not None:
            u = failure_sample if failure_sample is not None else self.failure_sampler(k)
            u = torch.as_tensor(u, dtype=torch.float64).reshape(k, -1)
            self._fail_v[ids] = u
            kw["failure_mask"] = (u <= 0.5).to(torch.float32)
        return kw

    def on_step(self, rewards: torch.Tensor, dones: torch.Tensor) -> None:
        """Add the step's discounted reward; record (with ``record``) and restart the returns
        of the episodes that ended (before their envs reset)."""
        self._ret += self._disc * rewards.to(torch.float64)
        self._disc *= self.gamma
        if bool(dones.any()):
            ids = dones.nonzero().squeeze(-1)
            if self.record:
                v = self.morphology()[ids]
                self.episodes.extend(zip(v, self._ret[ids].tolist()))
            self._ret[ids], self._disc[ids] = 0.0, 1.0


# ---------------------------------------------------------------------------------------------
# Evaluation
# ---------------------------------------------------------------------------------------------


@torch.inference_mode()
def rollout_returns(
    policy: Callable[[TensorDict], torch.Tensor], env: BatchedEnv, max_steps: int | None = None
) -> torch.Tensor:
    """Return of one deterministic episode per env from the env's current designs, ``(N,)``
    float64 (the per-episode records of :func:`warp_spacebot.envs.rollout.rollout`).

    (As :func:`warp_spacebot.training.ppo.evaluate`, but per env rather than averaged.)
    """
    records = rollout(env, rsl_rl_policy(policy, env), max_steps=max_steps or None)
    return torch.tensor([r.episode_return for r in records], dtype=torch.float64, device=env.device)


def evaluate_designs(
    policy: Callable[[TensorDict], torch.Tensor],
    task: str,
    designs: torch.Tensor,
    columns: Sequence[int],
    *,
    failure_samples: torch.Tensor | None = None,
    seed: int = 12345,
    max_steps: int | None = None,
    env_overrides: Mapping[str, Any] | None = None,
) -> torch.Tensor:
    """Deterministic return of ``policy`` on each morphology, ``(M,)``.

    Args:
        policy: rsl_rl inference policy (TensorDict -> actions).
        task: Registered task; its nominal design fills the other columns.
        designs: ``(M, len(columns))`` morphologies.
        columns: Design columns that ``designs`` set.
        failure_samples: ``(M, O)`` in [0, 1]; entries <= 0.5 disable sensors.
        seed: Env seed (initial states).
        max_steps: Episode cap [steps] (default the task's).
        env_overrides: Env config fields of the setting (:attr:`HarlConfig.env_overrides`).
    """
    designs = torch.as_tensor(designs, dtype=torch.float64)
    m = designs.shape[0]
    env = get_task(task).make_env(num_envs=m, seed=seed, **_nominal_overrides(env_overrides))
    full = env.design
    full[:, list(columns)] = designs.to(full.dtype)
    env.set_design(full)
    if failure_samples is not None:
        env.set_failure_mask((torch.as_tensor(failure_samples) <= 0.5).to(torch.float32))
    return rollout_returns(policy, env, max_steps)


def test_designs(low: Sequence[float], high: Sequence[float], n: int = 500, seed: int = 0):
    """The fixed seeded test set (sec. 6.2.2): ``n`` morphologies uniform in the range, (n, D)."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = torch.tensor(low, dtype=torch.float64), torch.tensor(high, dtype=torch.float64)
    return lo + (hi - lo) * torch.rand(n, len(lo), generator=g, dtype=torch.float64)


test_designs.__test__ = False  # not a pytest test


# ---------------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class HarlConfig:
    """A HARL / HARL-A / HCP / HCP-A / PPO run (sec. 6.1.3, 6.2.2); variants by ``replace``."""

    task: str = "CartPoleSameMaterial-Thesis-v0"
    """Registered task (its nominal design is the expert's morphology)."""

    algo: str = "harl"
    """One of :data:`ALGOS`."""

    columns: tuple[int, ...] = (1,)
    """Design columns varied (CartPole: 1 = pole length)."""

    low: tuple[float, ...] = (0.5,)
    """Lower bounds of the varied columns (table 6.1) [design units]."""

    high: tuple[float, ...] = (10.0,)
    """Upper bounds of the varied columns."""

    failure_modes: bool = False
    """Sec. 6.2.6: v is a sensor on/off vector instead of a morphology (the design stays
    nominal); HARL draws each sensor off with probability 0.5, HARL-A thresholds the
    adversary's [0, 1] samples at 0.5."""

    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO options of the policy being trained (its learning rate: thesis 7e-4)."""

    expert_ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO options of the expert."""

    expert_iterations: int = 60
    """PPO iterations of the expert at the nominal design."""

    expert_checkpoint: str | None = None
    """Load the expert from this PPO checkpoint (rsl_rl ``model_<it>.pt`` of a run with
    ``expert_ppo``'s network, or the file ``expert_spec`` describes) instead of training it."""

    expert_spec: Mapping[str, Any] | None = None
    """The expert's network (:class:`ModificationActor`'s ``expert_cfg``: rsl_rl actor config,
    ``obs_groups`` and optionally ``state_dict_key``, the key path of its weights in
    ``expert_checkpoint``) when it is not ``expert_ppo``'s, e.g. an ORCHID sub-mission actor
    (:func:`orchid_expert`). Needs ``expert_checkpoint``. ``None``: ``expert_ppo``'s."""

    system_updates: int = 10
    """Outer updates o of algorithm 3."""

    policy_iterations: int = 5
    """PPO iterations m per outer update."""

    adversary_pairs: int = 15
    """F: (v, l_p) pairs per adversary update (sec. 6.1.3)."""

    adversary_epochs: int = 64
    """n: adversary epochs per update (sec. 6.1.3)."""

    adversary_lr: float = 7e-4
    """Adam learning rate of the flow (sec. 6.1.3)."""

    adversary_batch: int = 256
    """Morphologies resampled from the F pairs per adversary update."""

    lp_iterations: int = 2
    """PPO iterations of the modification-network copy per l_p estimate."""

    lp_num_envs: int = 4
    """Envs of the copy's training (all on one morphology)."""

    lp_steps_per_env: int = 250
    """Roll-out length of the copy's PPO iterations [steps]."""

    lp_episode_steps: int | None = 250
    """Episode cap of the copy's envs [steps] (None: the task's). The fit needs finished
    episodes: with the task's 1000-step episodes a good policy finishes none in a short
    window and l_p would read 0 everywhere."""

    sample_pool: int = 1024
    """The adversary is sampled in pools of this many iid morphologies (redrawn after each
    adversary update): resets then cost no flow inversion."""

    eval_designs: int = 500
    """Size of the fixed seeded test set (sec. 6.2.2: 500)."""

    seed: int = 0
    """Seeds torch, the envs and the samplers."""

    env_overrides: Mapping[str, Any] = field(default_factory=dict)
    """Env config fields of the setting, applied to every env of the run (policy, expert,
    learning-potential copies, evaluation), e.g. the space robot's quick-budget env of
    :func:`space_robot_setting`. Design sampling and failures stay HARL's."""

    obs_groups_extra: tuple[str, ...] = ()
    """Observation groups read after ``"policy"`` by the policy, the critic and the expert
    (e.g. the space robot's ``"target"``; the env must offer them)."""

    def __post_init__(self) -> None:
        check_field(self, "algo", self.algo in ALGOS, f"one of {tuple(ALGOS)}")
        check_field(self, "env_overrides", isinstance(self.env_overrides, Mapping),
                    "a mapping of env config fields")  # fmt: skip
        check_field(self, "obs_groups_extra", isinstance(self.obs_groups_extra, tuple)
                    and all(isinstance(g, str) for g in self.obs_groups_extra),
                    "a tuple of observation-group names")  # fmt: skip
        ok = len(self.columns) == len(self.low) == len(self.high) and all(
            lo < hi for lo, hi in zip(self.low, self.high)
        )
        check_field(self, "high", ok, "one bound per column, low < high")
        for name in ("expert_iterations", "system_updates", "policy_iterations",
                     "adversary_pairs", "adversary_epochs", "adversary_batch", "lp_iterations",
                     "lp_num_envs", "lp_steps_per_env", "eval_designs", "sample_pool"):  # fmt: skip
            v = getattr(self, name)
            check_field(self, name, isinstance(v, int) and v >= 1, "an int >= 1")
        v = self.lp_episode_steps
        check_field(self, "lp_episode_steps", v is None or (isinstance(v, int) and v >= 1),
                    "None or an int >= 1")  # fmt: skip
        check_field(self, "expert_spec", self.expert_spec is None
                    or (isinstance(self.expert_spec, Mapping)
                        and self.expert_checkpoint is not None),
                    "None, or a mapping (an expert network spec) together with "
                    "expert_checkpoint")  # fmt: skip


def harl_config(task: str = "CartPoleSameMaterial-Thesis-v0", algo: str = "harl",
                preset: str = "quick", **overrides: Any) -> HarlConfig:  # fmt: skip
    """Preset configs (CartPole pole length in [0.5, 10] unless overridden).

    ``quick``: 100 PPO iterations of 2048 steps for the policy, the test set of sec. 6.2.2
    (500 morphologies; a batched 500-env cart-pole episode costs about 0.3 s). Measured on
    one core of a busy 2-core machine (cart mass and pole length, seed 0): HARL 29 s, HARL-A
    190 s (the F = 15 learning-potential copies per update dominate). ``thesis``: sec.
    6.1.3's values (lr 7e-4, F = 15, n = 64) and about 1e6 policy steps (the copies' steps
    come on top). Other fields: ``overrides`` (``dataclasses.replace``).
    """
    base = get_task(task).make_train_cfg()
    expert = dataclasses.replace(base, seed=overrides.get("seed", 0))
    if preset == "quick":
        cfg = HarlConfig(
            task=task, algo=algo, ppo=dataclasses.replace(base, learning_rate=7e-4),
            expert_ppo=expert, expert_iterations=40, system_updates=20, policy_iterations=5,
            adversary_pairs=15, lp_iterations=2,
        )  # fmt: skip
    elif preset == "thesis":
        ppo = dataclasses.replace(base, learning_rate=7e-4, schedule="fixed")
        per_iter = ppo.num_envs * ppo.num_steps_per_env
        updates = max(1, round(1e6 / (per_iter * 10)))
        cfg = HarlConfig(task=task, algo=algo, ppo=ppo, expert_ppo=expert,
                         system_updates=updates, policy_iterations=10)  # fmt: skip
    else:
        raise ValueError(f"preset={preset!r} is invalid; allowed: 'quick', 'thesis'")
    return dataclasses.replace(cfg, **overrides)


#: The space robot's morphology v (eq. 5.21), by env design-column name.
SPACE_ROBOT_MORPHOLOGY: tuple[str, ...] = ("l2", "l3", "l4", "dx", "dy", "dz", "m_sc")


def _space_robot_env(quick: bool) -> dict[str, Any]:
    """Env overrides of the space-robot setting: none with ``quick`` (the registry defaults
    are the feasible, learnable sub-missions), else the thesis's settings
    (:data:`~warp_spacebot.envs.space_robot.THESIS_SETTINGS`: 200 steps of 0.01 s)."""
    from warp_spacebot.envs.space_robot import THESIS_SETTINGS

    return {} if quick else dict(THESIS_SETTINGS)


# ---------------------------------------------------------------------------------------------
# ORCHID's design and sub-mission policy as the expert (sec. 6.2.7, table 6.5)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OrchidExpert:
    """A hard-gated ORCHID mission run's final robot and one sub-mission policy, as HARL's
    centre design and frozen expert (:func:`orchid_expert`).

    Attributes:
        mission_dir: The mission run folder (absolute).
        mission: Its mission (``"inner-bp"``, ...).
        sub_mission: The sub-mission key (``"relocate"``, ...).
        task: The sub-mission's registered task, ``space-robot/<mission>/<sub-mission>``.
        iteration: ORCHID iterations in the checkpoint.
        design: The final design ``{name: value}``: the shared distribution's mean (bounded)
            after the last iteration, eq. 5.21's entries [m, kg].
        actor: The sub-mission's actor, frozen (an rsl_rl model: TensorDict of the env's
            groups -> deterministic actions ``(B, A)`` float32 in [-1, 1] units of the env).
        spec: Its network spec, :class:`ModificationActor`'s ``expert_cfg`` /
            :attr:`HarlConfig.expert_spec` (the mission's rsl_rl actor config, ``obs_groups``,
            ``state_dict_key`` into ``checkpoint``, ``source``).
        checkpoint: The run's ``checkpoint.pt`` (the actor's weights).
        obs_groups: The observation groups the actor reads, in order.
        env_overrides: Env config fields of the run's sub-mission env (its ``config.json``,
            plus any ``env_overrides`` given), with the ORCHID robot as the env's ``design``:
            :attr:`HarlConfig.env_overrides`.
        ppo: The mission's PPO options as written in ``config.json`` (JSON).
    """

    mission_dir: str
    mission: str
    sub_mission: str
    task: str
    iteration: int
    design: dict[str, float]
    actor: torch.nn.Module
    spec: dict[str, Any]
    checkpoint: str
    obs_groups: tuple[str, ...]
    env_overrides: dict[str, Any]
    ppo: dict[str, Any]


def _normalised(x: Any) -> Any:
    return json.loads(json.dumps(to_jsonable(x)))


def _diff(a: Mapping[str, Any], b: Mapping[str, Any], skip: Sequence[str] = ()) -> dict:
    """``{field: (a's, b's)}`` of the top-level fields that differ."""
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b))
            if k not in skip and a.get(k) != b.get(k)}  # fmt: skip


#: Env config fields a mission run's env sets that HARL sets itself (batch, seeds, device,
#: design sampling, failures) or that the task name fixes.
_HARL_OWN_ENV_FIELDS = (
    "num_envs",
    "seed",
    "device",
    "design_low",
    "design_high",
    "failure",
    "mission",
    "sub_mission",
)


def _mission_env_overrides(task: str, stored: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Env overrides that rebuild the sub-mission env config ``stored`` (its JSON in a mission
    run's ``config.json``) on ``task``, less :data:`_HARL_OWN_ENV_FIELDS`. ``ValueError`` when
    the rebuilt config differs from ``stored`` (a field this package no longer has, or whose
    default changed since the run), naming the fields."""
    spec = get_task(task)
    cls = type(spec.make_env_cfg())
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(stored) - set(hints))
    if unknown:
        raise ValueError(f"{where}: env fields {unknown} are not fields of {cls.__name__}; the "
                         "run was made with another version of the env config")  # fmt: skip
    full = {k: from_jsonable(hints[k], v) for k, v in stored.items()}
    rebuilt = _normalised(spec.make_env_cfg(**full))
    diff = _diff(_normalised(stored), rebuilt)
    if diff:
        raise ValueError(f"{where}: the env settings cannot be rebuilt on {task!r}; fields "
                         f"{{name: (config.json, rebuilt)}} differ: {diff}")  # fmt: skip
    return {k: v for k, v in full.items() if k not in _HARL_OWN_ENV_FIELDS}


def _robot_at(probe: BatchedEnv, design: Mapping[str, float]):
    """``probe``'s robot with the entries of ``design`` (``{env design-column name: value}``:
    ``dx, dy, dz [m], m_sc [kg], l1..l<Nm> [m]``) replaced."""
    design = {str(k): float(v) for k, v in dict(design).items()}
    robot = probe.robot_design
    nm = robot.nm
    settable = ["dx", "dy", "dz", "m_sc", *(f"l{i + 1}" for i in range(nm))]
    unknown = sorted(set(design) - set(settable))
    if unknown:
        raise ValueError(f"design has unknown entries {unknown}; allowed: {settable}")
    nominal = dict(zip(probe.design_names, probe.design[0].tolist()))
    nominal.update(design)
    return robot.replace(
        base_dims=(nominal["dx"], nominal["dy"], nominal["dz"]),
        base_mass=nominal["m_sc"],
        link_lengths=tuple(nominal[f"l{i + 1}"] for i in range(nm)),
    )


def orchid_expert(
    mission_dir: str | os.PathLike, sub_mission: str, *,
    env_overrides: Mapping[str, Any] | None = None,
) -> OrchidExpert:  # fmt: skip
    """The final robot and the frozen ``sub_mission`` actor of a hard-gated ORCHID mission run
    (:func:`~warp_spacebot.training.orchid_mission.train_mission_orchid`), for HARL-A on the
    space robot with ORCHID as the expert (sec. 6.2.7: "the space-robot experiments use
    ORCHID's designs and policies as experts").

    Reads ``mission_dir/config.json`` (the sub-mission's env settings, the rsl_rl actor config
    and its obs groups) and ``mission_dir/checkpoint.pt`` (finished or interrupted: its last
    iteration's design and actor). The actor is built on the sub-mission env with the run's
    settings, ``env_overrides`` on top and the ORCHID robot, and must fit it: every obs group
    it reads must be offered and have the width it was trained on, and the action count must
    agree; otherwise ``ValueError`` naming the groups, the shapes and the env settings that
    differ from the run's.

    Args:
        mission_dir: The mission run folder (``train_mission_orchid(cfg, out_dir=...)``).
        sub_mission: One of the run's sub-missions (``"relocate"``, ``"grasp"``, ...).
        env_overrides: Env config fields to change from the run's (checked as above).

    Returns:
        :class:`OrchidExpert`.
    """
    from warp_spacebot.envs.space_robot import task_name
    from warp_spacebot.training.orchid_mission import CHECKPOINT

    root = os.path.abspath(os.fspath(mission_dir))
    cfg_path, ckpt = os.path.join(root, "config.json"), os.path.join(root, CHECKPOINT)
    for path in (cfg_path, ckpt):
        if not os.path.isfile(path):
            raise ValueError(
                f"mission_dir={os.fspath(mission_dir)!r} has no "
                f"{os.path.basename(path)}; allowed: the out_dir of a "
                "train_mission_orchid run (config.json and checkpoint.pt)"
            )
    try:
        with open(cfg_path) as f:
            conf = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(
            f"{cfg_path} cannot be read ({type(exc).__name__}: {exc}); "
            "allowed: the config.json a train_mission_orchid run wrote"
        ) from None
    if not isinstance(conf, dict) or not all(
        k in conf for k in ("mission", "mission_orchid", "env", "rsl_rl")
    ):
        keys = sorted(conf) if isinstance(conf, dict) else type(conf).__name__
        raise CheckpointError(f"{cfg_path} is not a hard-gated ORCHID mission config (keys "
                              f"{keys}; allowed: one with mission, mission_orchid, env, "
                              "rsl_rl)")  # fmt: skip
    envs = conf["env"]
    if sub_mission not in envs:
        raise ValueError(f"sub_mission={sub_mission!r} is not in the run {root}; allowed: "
                         f"{sorted(envs)}")  # fmt: skip
    state = load_checkpoint(ckpt)  # weights only; CheckpointError names a bad file
    if sub_mission not in state.get("runners", {}):
        raise ValueError(f"{ckpt} holds no runner of sub-mission {sub_mission!r} (it has "
                         f"{sorted(state.get('runners', {}))})")  # fmt: skip
    if not state.get("history"):
        raise ValueError(f"{ckpt} holds no finished ORCHID iteration: no trained design yet")
    design = dict(zip(state["design_names"], (float(v) for v in state["history"][-1]["mean"])))
    mission = mission_name(conf["mission"])
    task = task_name(mission, sub_mission)
    stored = envs[sub_mission]
    env_over = _mission_env_overrides(task, stored, f"{cfg_path} (sub-mission {sub_mission!r})")
    env_over.update(dict(env_overrides or {}))
    spec_task = get_task(task)
    probe = spec_task.make_env(num_envs=1, **_nominal_overrides(env_over))
    env_over["design"] = _robot_at(probe, design)
    rsl = conf["rsl_rl"]
    groups = tuple(rsl["obs_groups"]["actor"])
    spec = {**rsl["actor"], "obs_groups": list(groups),
            "state_dict_key": ["runners", sub_mission, "actor_state_dict"],
            "source": {"orchid_run": root, "sub_mission": sub_mission,
                       "iteration": int(state["iteration"])}}  # fmt: skip
    env = spec_task.make_env(num_envs=1, **_nominal_overrides(env_over))
    obs = TensorDict(env.get_observations(), batch_size=[1])
    try:
        actor = build_expert(
            obs, env.num_actions, spec, state_dict=state["runners"][sub_mission]["actor_state_dict"]
        )
    except ValueError as exc:
        differs = _diff(_normalised(stored), _normalised(env.cfg),
                        skip=(*_HARL_OWN_ENV_FIELDS, "design"))  # fmt: skip
        raise ValueError(
            f"the ORCHID actor of sub-mission {sub_mission!r} in {root} does not fit the HARL "
            f"env of {task!r}: {exc}; env settings that differ from the mission run's "
            f"{{field: (mission run, HARL env)}}: {differs or 'none'}"
        ) from None
    return OrchidExpert(
        mission_dir=root, mission=mission, sub_mission=sub_mission, task=task,
        iteration=int(state["iteration"]), design=design, actor=actor, spec=spec,
        checkpoint=ckpt, obs_groups=groups, env_overrides=env_over,
        ppo=dict(conf["mission_orchid"].get("ppo", {})),
    )  # fmt: skip


def space_robot_setting(
    task: str = "space-robot/inner-bp/relocate", design: Mapping[str, float] | None = None,
    fraction: float = 0.02, *, quick: bool = True, orchid_run: str | os.PathLike | None = None,
) -> dict[str, Any]:  # fmt: skip
    """HARL-A on the space robot (sec. 6.2.7): every entry of v = [l2, l3, l4, dx, dy, dz,
    m_sc] (eq. 5.21) within ``+-fraction`` of a design; :class:`HarlConfig` overrides.

    Use as ``harl_config(algo="harl-a", **space_robot_setting())`` (or
    ``dataclasses.replace(cfg, **...)``).

    Args:
        task: A registered space-robot task (``space-robot/<mission>/<sub-mission>``).
        design: The centre design as ``{env design-column name: value}`` (names as
            ``SpaceRobotEnv.design_names``: ``dx, dy, dz [m], m_sc [kg], l1..l<Nm> [m]``;
            e.g. an ORCHID result); columns not named keep the env's. ``None``: the env's
            nominal design. A given design also becomes the env's (and the expert's)
            nominal design, through ``env_overrides["design"]``.
        fraction: Half-width of the range relative to the design [-], in (0, 1); thesis 0.02.
        quick: The registry's default env (:func:`_space_robot_env`), small PPO configs for
            the policy and the expert and a short schedule; ``False``: the thesis env
            (200-step episodes, the task's PPO config). With
            ``orchid_run`` it picks the PPO budget only (the env is the run's).
        orchid_run: A hard-gated ORCHID mission run folder of the task's mission
            (:func:`orchid_expert`): the centre is its final design, the expert its frozen
            policy of the task's sub-mission (``expert_checkpoint`` + ``expert_spec``: no
            expert is trained), the env settings the run's (its ``config.json``), and the
            policy reads the same groups as the expert (``obs_groups_extra``). Not together
            with ``design``.

    Returns:
        ``task``, ``columns`` (the env columns of eq. 5.21's entries, in that order), ``low``
        and ``high`` (``design * (1 -+ fraction)``), ``env_overrides``, ``lp_episode_steps``
        (None: the env's episodes) and, with ``quick``, ``obs_groups_extra``, ``ppo``,
        ``expert_ppo``, ``expert_iterations``, ``system_updates``, ``policy_iterations``,
        ``lp_steps_per_env``, ``lp_iterations``. With ``orchid_run``: ``expert_checkpoint``,
        ``expert_spec`` and ``obs_groups_extra`` instead of ``expert_ppo`` and
        ``expert_iterations``.

    Measured with ``quick`` on inner-BP relocate (seed 0, one core of a busy machine, 500 test
    designs): HARL 33 s, mean return -80.3; HARL-A 78 s, -80.9; their frozen expert (30 PPO
    iterations) -81.5. With ``orchid_run`` = a quick relocate-only inner-BP mission run (40
    iterations, 21 s): HARL-A 37 s (no expert training), -77.6; the frozen ORCHID policy -78.4
    (another centre, so another test set than the nominal rows). A smoke-scale setting, not
    table 6.5: +-2 % designs barely change relocate, and this budget does not solve it (the
    arm is passive, the base flies).
    """
    ok = isinstance(fraction, (int, float)) and 0.0 < fraction < 1.0
    if not ok:
        raise ValueError(f"fraction={fraction!r} is invalid; allowed: a number in (0, 1)")
    spec = get_task(task)
    if not (isinstance(task, str) and task.startswith("space-robot/") and task.count("/") == 2):
        raise ValueError(
            f"task={task!r} is invalid; allowed: a space-robot task "
            "(space-robot/<mission>/<sub-mission>)"
        )
    orchid = None
    if orchid_run is not None:
        if design is not None:
            raise ValueError("design and orchid_run are both given; allowed: one of them (the "
                             "centre is the ORCHID run's final design)")  # fmt: skip
        _, mission, sub_mission = task.split("/")
        orchid = orchid_expert(orchid_run, sub_mission)
        if orchid.task != task:
            raise ValueError(
                f"orchid_run={os.fspath(orchid_run)!r} is a {orchid.mission!r} "
                f"mission run; task={task!r} is of mission {mission!r}; allowed: "
                f"a task space-robot/{orchid.mission}/<sub-mission>"
            )
        env_over = dict(orchid.env_overrides)
        design = orchid.design
    else:
        env_over = _space_robot_env(quick)
    try:
        probe = spec.make_env(num_envs=1, **_nominal_overrides(env_over))
    except ValueError as exc:
        raise ValueError(f"task={task!r} is not a space-robot task ({exc})") from None
    names = tuple(getattr(probe, "design_names", ()))
    if not hasattr(probe, "robot_design") or not set(SPACE_ROBOT_MORPHOLOGY) <= set(names):
        raise ValueError(f"task={task!r} is invalid; allowed: a space-robot task whose design "
                         f"has the columns {SPACE_ROBOT_MORPHOLOGY}")  # fmt: skip
    nominal = dict(zip(names, probe.design[0].tolist()))
    if design is not None:
        env_over["design"] = _robot_at(probe, design)
        nominal.update({str(k): float(v) for k, v in dict(design).items()})
    centre = [nominal[n] for n in SPACE_ROBOT_MORPHOLOGY]
    out: dict[str, Any] = {
        "task": task,
        "columns": tuple(names.index(n) for n in SPACE_ROBOT_MORPHOLOGY),
        "low": tuple(c * (1.0 - fraction) for c in centre),
        "high": tuple(c * (1.0 + fraction) for c in centre),
        "env_overrides": env_over,
        "lp_episode_steps": None,  # the cart-pole's 250-step cap would lengthen 50/200 steps
    }
    if quick:
        small = PPOConfig(num_envs=64, num_steps_per_env=50, save_interval=1000,
                          actor_hidden_dims=(32, 32), critic_hidden_dims=(32, 32),
                          init_noise_std=0.5, entropy_coef=0.0, learning_rate=3e-3,
                          num_learning_epochs=4, num_mini_batches=4)  # fmt: skip
        out.update(ppo=small, expert_ppo=small,
                   expert_iterations=30, system_updates=8, policy_iterations=4,
                   lp_steps_per_env=50, lp_iterations=2)  # fmt: skip
    if orchid is not None:
        for k in ("expert_ppo", "expert_iterations"):
            out.pop(k, None)
        # the policy observes s as the expert does: its groups after "policy"
        out.update(
            expert_checkpoint=orchid.checkpoint,
            expert_spec=dict(orchid.spec),
            obs_groups_extra=tuple(g for g in orchid.obs_groups if g != "policy"),
        )
    return out


# ---------------------------------------------------------------------------------------------
# Training
# ---------------------------------------------------------------------------------------------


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


def expert_ppo_config(cfg: HarlConfig) -> PPOConfig:
    """The expert's PPO config: ``cfg.expert_ppo`` reading s (``"policy"`` and the extras),
    checkpointed at least every ``cfg.policy_iterations`` iterations (as often as the policy,
    whose run saves after every outer update), so an interrupted expert loses little."""
    extra = tuple(cfg.obs_groups_extra)
    every = min(cfg.expert_ppo.save_interval, cfg.policy_iterations)
    return dataclasses.replace(cfg.expert_ppo, actor_obs_groups=("policy", *extra),
                               critic_obs_groups=("critic", *extra),
                               save_interval=every)  # fmt: skip


def _env_overrides(cfg: HarlConfig, num_envs: int, seed: int, uniform: bool) -> dict[str, Any]:
    spec = get_task(cfg.task)
    over: dict[str, Any] = {"num_envs": num_envs, "seed": seed,
                            **_nominal_overrides(cfg.env_overrides)}  # fmt: skip
    if uniform and not cfg.failure_modes:
        probe = spec.make_env(num_envs=1, **_nominal_overrides(cfg.env_overrides))
        nominal = list(probe.design[0].tolist())
        lo, hi = list(nominal), list(nominal)
        for c, a, b in zip(cfg.columns, cfg.low, cfg.high):
            lo[c], hi[c] = a, b
        over.update(design_low=tuple(lo), design_high=tuple(hi))
    if uniform and cfg.failure_modes:
        over["failure"] = FailureConfig(probability=0.5)
    return over


def _uniform_sampler(low, high, generator: torch.Generator) -> Sampler:
    lo, hi = torch.tensor(low, dtype=torch.float64), torch.tensor(high, dtype=torch.float64)
    return lambda k: lo + (hi - lo) * torch.rand(k, len(lo), generator=generator,
                                                 dtype=torch.float64)  # fmt: skip


class _Pool:
    """iid samples of ``flow`` handed out in order, ``size`` drawn at a time."""

    def __init__(self, flow: MorphologyFlow, size: int, generator: torch.Generator) -> None:
        self.flow, self.size, self.generator = flow, size, generator
        self.clear()

    def clear(self) -> None:
        self._buf, self._next = None, 0

    def draw(self, k: int) -> torch.Tensor:
        out = []
        while k > 0:
            if self._buf is None or self._next >= len(self._buf):
                self._buf, self._next = self.flow.sample(self.size, self.generator), 0
            take = min(k, len(self._buf) - self._next)
            out.append(self._buf[self._next : self._next + take])
            self._next, k = self._next + take, k - take
        return torch.cat(out)


def estimate_learning_potential(
    runner: OnPolicyRunner, lp_runner: OnPolicyRunner, v: torch.Tensor, iterations: int,
    *, failure: bool = False,
) -> tuple[float, int]:  # fmt: skip
    """l_p of one morphology (eq. 6.2; algorithm 3 lines 24-26).

    Copies the policy (actor, critic, optimizer, learning rate) of ``runner`` into
    ``lp_runner``, restarts every env of ``lp_runner`` on ``v``, trains the copy for
    ``iterations`` PPO iterations and fits the slope of the finished episodes' returns against
    their order. Fewer than 2 finished episodes (a policy that never fails in the window) give
    l_p = 0: nothing left to learn there.

    Returns:
        ``(l_p [return per episode], episodes)``.
    """
    src, dst = runner.alg, lp_runner.alg
    dst.actor.load_state_dict(src.actor.state_dict())
    dst.critic.load_state_dict(src.critic.state_dict())
    dst.optimizer.load_state_dict(src.optimizer.state_dict())
    dst.learning_rate = src.learning_rate
    env: MorphologyVecEnv = lp_runner.env
    ids = torch.arange(env.num_envs)
    vv = v.reshape(1, -1).expand(env.num_envs, -1)
    if failure:
        env.restart(ids, failure_sample=vv)
        env.failure_sampler = lambda k: v.reshape(1, -1).expand(k, -1)
    else:
        env.restart(ids, design=vv)
        env.sampler = lambda k: v.reshape(1, -1).expand(k, -1)
    env.episodes.clear()
    lp_runner.learn(num_learning_iterations=iterations)
    rets = [r for _, r in env.episodes]
    if len(rets) < 2:
        return 0.0, len(rets)
    return float(learning_potential(rets)), len(rets)


#: Files of a run's log dir that :func:`train_harl` resumes from (besides rsl_rl's
#: ``model_<it>.pt`` and ``adversary_<o>.pt``): written last in every outer update.
PROGRESS_FILE = "progress.pt"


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
            path, spec = snap, {**spec, "state_dict_key": ["actor_state_dict"]}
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
            if os.path.isfile(path):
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


#: Fields of the run's config a resumed run may change (its number of outer updates).
_RESUMABLE_CHANGES = ("harl.system_updates",)


def _load_progress(cfg: HarlConfig, log_dir: str) -> dict[str, Any] | None:
    """The saved progress of an interrupted run in ``log_dir`` (None: nothing to resume).

    Raises:
        ConfigMismatchError: That run was configured differently (``system_updates`` may
            differ).
        CheckpointError: ``progress.pt`` or ``config.json`` is unreadable.
    """
    path = os.path.join(log_dir, PROGRESS_FILE)
    if not os.path.isfile(path):
        return None
    check_run_config(log_dir, {"harl": to_jsonable(cfg)}, ignore=_RESUMABLE_CHANGES)
    return load_checkpoint(path)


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
    ``progress.pt`` (history, RNG states, config). With ``resume`` and a log dir holding an
    interrupted run of the same config (``system_updates`` may differ), training continues
    after its last complete outer update: policy, critic and PPO optimizer from its
    ``model_<it>.pt``, the flow and its optimizer, the history and the RNG states, and the
    expert from its checkpoint (the run's expert run under ``expert/`` instead of retraining).
    The envs start fresh episodes, so a resumed run is not bit-identical to an uninterrupted
    one. A run that was complete returns at once.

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
    state = _load_progress(cfg, log_dir) if (resume and log_dir is not None) else None
    expert_kw: dict[str, Any] | None = None
    if use_expert:
        expert, expert_kw = _resolve_expert(cfg, log_dir, expert, resume, expert_progress)
    actor_groups, critic_groups = _groups(cfg)
    ppo = dataclasses.replace(
        cfg.ppo, seed=cfg.seed, actor_obs_groups=actor_groups, critic_obs_groups=critic_groups
    )
    if use_expert:
        ppo = dataclasses.replace(ppo, actor_class=MODIFICATION_ACTOR)
    probe = spec.make_env(num_envs=1, **_nominal_overrides(cfg.env_overrides))
    gen = torch.Generator().manual_seed(cfg.seed + 7)
    flow: MorphologyFlow | None = None
    if cfg.failure_modes:
        low, high = (0.0,) * probe.obs_dim, (1.0,) * probe.obs_dim
    else:
        low, high = cfg.low, cfg.high
    sampler = failure_sampler = None
    if adversarial:
        torch.manual_seed(cfg.seed)
        flow = make_adversary_flow(low, high).double()
        flow_opt = torch.optim.Adam(flow.parameters(), lr=cfg.adversary_lr)
        pool = _Pool(flow, cfg.sample_pool, gen)
        sampler, failure_sampler = (None, pool.draw) if cfg.failure_modes else (pool.draw, None)
    history: list[dict[str, Any]] = []
    if state is not None:
        history = list(state["history"])
        t0 -= history[-1]["seconds"]  # wall times count on from the interrupted run's
        if adversarial and history:
            saved = load_checkpoint(os.path.join(log_dir, f"adversary_{len(history) - 1}.pt"))
            flow.load_state_dict(saved["flow_state_dict"])
            flow_opt.load_state_dict(saved["optimizer_state_dict"])
    env = spec.make_env(**_env_overrides(cfg, ppo.num_envs, cfg.seed, uniform=not adversarial))
    venv = MorphologyVecEnv(env, cfg.columns, sampler=sampler, failure_sampler=failure_sampler)
    train_cfg = harl_rsl_rl_cfg(ppo, **(expert_kw or {}))
    if log_dir is not None:
        os.makedirs(log_dir, exist_ok=True)
        shown = {k: v for k, v in train_cfg["actor"].items() if k != "expert_state_dict"}
        write_json(os.path.join(log_dir, "config.json"),
                   {"harl": to_jsonable(cfg), "policy_ppo": to_jsonable(ppo),
                    "policy_actor": to_jsonable(shown)})  # fmt: skip
    runner = CheckpointRunner(venv, train_cfg, log_dir=log_dir, device=ppo.device)
    if state is not None and history:
        print(f"HARL: resuming {log_dir} after outer update {len(history)} of "
              f"{cfg.system_updates} ({history[-1]['iteration']} PPO iterations)")  # fmt: skip
        runner.load(os.path.join(log_dir, f"model_{history[-1]['iteration'] - 1}.pt"))
        step_past_last_iteration(runner)
        torch.set_rng_state(state["torch_rng_state"])
        gen.set_state(state["generator_state"])
    lp_runner = None
    if adversarial and len(history) < cfg.system_updates:
        lp_ppo = dataclasses.replace(ppo, num_envs=cfg.lp_num_envs, check_for_nan=False,
                                     num_steps_per_env=cfg.lp_steps_per_env)  # fmt: skip
        lp_over = _env_overrides(cfg, cfg.lp_num_envs, cfg.seed + 1, False)
        if cfg.lp_episode_steps is not None:
            lp_over["max_episode_steps"] = cfg.lp_episode_steps
        lp_env = spec.make_env(**lp_over)
        lp_venv = MorphologyVecEnv(lp_env, cfg.columns, record=True, gamma=ppo.gamma)
        lp_cfg = harl_rsl_rl_cfg(lp_ppo, **(expert_kw or {}))
        lp_runner = CheckpointRunner(lp_venv, lp_cfg, log_dir=None, device=ppo.device)
        proposal = _uniform_sampler(low, high, gen)
    if progress is not None:
        progress({"phase": "updates", "done": len(history)})  # the outer updates start
    for o in range(len(history), cfg.system_updates):
        runner.learn(num_learning_iterations=cfg.policy_iterations)
        # rsl_rl ends a learn() on the index of its last iteration and starts the next learn()
        # there again; step past it so indices (and checkpoint names) never repeat
        entry: dict[str, Any] = {"update": o, "iteration": step_past_last_iteration(runner)}
        if adversarial:
            vs = proposal(cfg.adversary_pairs)
            pairs = [
                estimate_learning_potential(
                    runner, lp_runner, v, cfg.lp_iterations, failure=cfg.failure_modes
                )
                for v in vs
            ]
            lp = torch.tensor([p[0] for p in pairs], dtype=torch.float64)
            batch = multinomial_resample(vs, positive_weights(lp), cfg.adversary_batch, gen)
            losses = fit_flow(flow, batch, epochs=cfg.adversary_epochs, optimizer=flow_opt,
                              generator=gen)  # fmt: skip
            pool.clear()
            entry.update(designs=vs.tolist(), learning_potential=lp.tolist(),
                         episodes=[p[1] for p in pairs], adversary_loss=losses[-1])  # fmt: skip
            if flow.dim == 1:  # fig. 6.6: the adversary's density over training
                grid = torch.linspace(low[0], high[0], 101, dtype=torch.float64)[1:-1, None]
                with torch.no_grad():
                    entry["density"] = {"v": grid[:, 0].tolist(),
                                        "p": flow.log_prob(grid).exp().tolist()}  # fmt: skip
            if log_dir is not None:
                save_checkpoint(os.path.join(log_dir, f"adversary_{o}.pt"),
                                {"flow_state_dict": flow.state_dict(),
                                 "optimizer_state_dict": flow_opt.state_dict()})  # fmt: skip
        entry["seconds"] = time.perf_counter() - t0
        history.append(entry)
        if log_dir is not None:
            _save_progress(cfg, log_dir, history, gen)
        if progress is not None:
            progress(entry)
    return HarlResult(runner, expert, flow, history, time.perf_counter() - t0)


def _save_progress(cfg: HarlConfig, log_dir: str, history: list[dict[str, Any]],
                   gen: torch.Generator) -> None:  # fmt: skip
    """``history.json`` (to read) and ``progress.pt`` (to resume; the commit point)."""
    write_json(os.path.join(log_dir, "history.json"), history)
    state = {
        "history": history,
        "torch_rng_state": torch.get_rng_state(),
        "generator_state": gen.get_state(),
    }
    save_checkpoint(os.path.join(log_dir, PROGRESS_FILE), state)


#: Overrides of the tiny-budget mode (a seconds-long smoke run of every stage).
TINY_HARL: dict[str, Any] = {
    "expert_iterations": 2,
    "system_updates": 1,
    "policy_iterations": 1,
    "adversary_pairs": 2,
    "adversary_epochs": 2,
    "adversary_batch": 16,
    "lp_iterations": 1,
    "lp_num_envs": 2,
    "lp_steps_per_env": 8,
    "eval_designs": 4,
    "sample_pool": 16,
}


class _Bars:
    """The progress bars of :func:`run_harl`: one over the expert's PPO iterations (while it
    trains here), then one over the outer updates, each opened when its phase starts, so its
    rate and ETA measure that phase only (a resumed run's bar starts at its updates done)."""

    def __init__(self, cfg: HarlConfig, show: bool) -> None:
        self.cfg, self.show, self.bar = cfg, show, None

    def __enter__(self) -> _Bars:
        return self

    def __exit__(self, *exc: Any) -> None:
        self._close()

    def _close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def _open(self, total: int, initial: int, desc: str, unit: str) -> None:
        from tqdm.auto import tqdm

        self._close()
        self.bar = tqdm(total=total, initial=initial, desc=desc, unit=unit,
                        disable=not self.show)  # fmt: skip

    def expert(self, it: int) -> None:
        """-1: the expert's training starts; else its iteration ``it`` is done."""
        if it < 0:
            self._open(self.cfg.expert_iterations, 0, "expert PPO iterations", "it")
        elif self.bar is not None:
            self.bar.n = it + 1
            self.bar.refresh()

    def update(self, entry: dict[str, Any]) -> None:
        """The outer updates start (``{"phase", "done"}``), or ``entry["update"]`` is done."""
        if "phase" in entry:
            self._open(
                self.cfg.system_updates,
                int(entry["done"]),
                f"{self.cfg.algo} outer updates",
                "update",
            )
        elif self.bar is not None:
            self.bar.update(entry["update"] + 1 - self.bar.n)


def run_harl(cfg: HarlConfig, out_dir: str, *, tiny: bool = False,
             max_eval_steps: int | None = None, resume: bool = True,
             show_progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """Train ``cfg`` into ``out_dir`` and write ``report.json``; returns the report.

    ``out_dir`` receives ``config.json`` (resolved configs), rsl_rl's tensorboard logs and
    ``model_<it>.pt`` checkpoints, ``expert/`` (the expert's run, when trained here),
    ``adversary_<o>.pt`` (adversarial algos), ``return_vs_morphology.png`` (1-D morphology:
    policy and expert from half the lower bound to 1.5x the span above the range, figs.
    6.4-6.5), ``adversary_density.png`` (1-D adversary, fig. 6.6), ``report.md`` and
    ``report.json``: the mean deterministic
    return on the fixed seeded test set of ``cfg.eval_designs`` morphologies from the range
    (sec. 6.2.2) for the policy and, where there is one, the frozen expert, with the
    per-morphology returns and the training history. An ``out_dir`` holding an interrupted run
    of ``cfg`` is resumed (``resume``, see :func:`train_harl`); a tqdm bar counts the outer
    updates (``show_progress``).
    """
    if tiny:
        cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **_TINY_PPO),
                                  expert_ppo=dataclasses.replace(cfg.expert_ppo, **_TINY_PPO),
                                  **TINY_HARL)  # fmt: skip
    over = cfg.env_overrides
    with _Bars(cfg, show_progress) as bars:
        res = train_harl(
            cfg, log_dir=out_dir, progress=bars.update, resume=resume, expert_progress=bars.expert
        )
    spec = get_task(cfg.task)
    probe = spec.make_env(num_envs=1, **_nominal_overrides(over))
    steps = max_eval_steps or (50 if tiny else None)
    fail = None
    if cfg.failure_modes:
        fail = test_designs((0.0,) * probe.obs_dim, (1.0,) * probe.obs_dim, cfg.eval_designs)
        designs = probe.design[:, list(cfg.columns)].to(torch.float64).expand(cfg.eval_designs, -1)
    else:
        designs = test_designs(cfg.low, cfg.high, cfg.eval_designs)
    policy_ret = evaluate_designs(res.runner.get_inference_policy(), cfg.task, designs, cfg.columns,
                                  failure_samples=fail, max_steps=steps,
                                  env_overrides=over)  # fmt: skip
    report: dict[str, Any] = {
        "task": cfg.task,
        "algo": cfg.algo,
        "failure_modes": cfg.failure_modes,
        "seed": cfg.seed,
        "seconds": res.seconds,
        "policy_iterations": cfg.system_updates * cfg.policy_iterations,
        "env_steps": cfg.system_updates
        * cfg.policy_iterations
        * cfg.ppo.num_envs
        * cfg.ppo.num_steps_per_env,
        "test_set": {
            "designs": designs.tolist(),
            "failure_samples": None if fail is None else fail.tolist(),
        },
        "mean_return": float(policy_ret.mean()),
        "returns": policy_ret.tolist(),
        "history": res.history,
    }
    if res.expert is not None:
        source = (cfg.expert_spec or {}).get("source")
        report["expert_source"] = (
            {"kind": "orchid", **dict(source)} if source and "orchid_run" in source
            else {"kind": "checkpoint" if cfg.expert_checkpoint else "trained",
                  "checkpoint": cfg.expert_checkpoint})  # fmt: skip
        expert = res.expert
        expert_ret = evaluate_designs(lambda obs: expert(obs), cfg.task, designs, cfg.columns,
                                      failure_samples=fail, max_steps=steps,
                                      env_overrides=over)  # fmt: skip
        report.update(expert_mean_return=float(expert_ret.mean()),
                      expert_returns=expert_ret.tolist())  # fmt: skip
    if len(cfg.columns) == 1 and not cfg.failure_modes:  # figs. 6.4-6.5, beyond the range too
        lo, hi = cfg.low[0], cfg.high[0]
        grid = torch.linspace(0.5 * lo, hi + 0.5 * (hi - lo), 3 if tiny else 25,
                              dtype=torch.float64)[:, None]  # fmt: skip
        sweep = {"v": grid[:, 0].tolist(), "range": [lo, hi]}
        sweep[cfg.algo] = evaluate_designs(res.runner.get_inference_policy(), cfg.task, grid,
                                           cfg.columns, max_steps=steps,
                                           env_overrides=over).tolist()  # fmt: skip
        if res.expert is not None:
            sweep["expert"] = evaluate_designs(lambda obs: res.expert(obs), cfg.task, grid,
                                               cfg.columns, max_steps=steps,
                                               env_overrides=over).tolist()  # fmt: skip
        report["sweep"] = sweep
        name = probe.design_names[cfg.columns[0]]
        _plot_sweep(os.path.join(out_dir, "return_vs_morphology.png"), sweep, name)
    dens = [h["density"] for h in res.history if "density" in h]
    if dens:
        _plot_density(os.path.join(out_dir, "adversary_density.png"), dens)
    write_json(os.path.join(out_dir, "report.json"), report)
    write_text(os.path.join(out_dir, "report.md"), _markdown(report))
    return report


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")


def _plot_sweep(path: str, sweep: Mapping[str, Any], name: str) -> None:
    """Return against morphology (figs. 6.4-6.5), the training range dotted."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    for key, ys in sweep.items():
        if key not in ("v", "range"):
            ax.plot(sweep["v"], ys, marker="o", label=key)
    for x in sweep["range"]:
        ax.axvline(x, ls=":", c="k")
    ax.set(xlabel=name, ylabel="return", title="deterministic return per morphology")
    ax.legend()
    ax.grid(alpha=0.3)
    _save(fig, path)
    plt.close(fig)


def _plot_density(path: str, densities: Sequence[Mapping[str, Any]]) -> None:
    """The adversary's density after each update (fig. 6.6): lighter is older."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    k = len(densities)
    for i, d in enumerate(densities):
        ax.plot(d["v"], d["p"], c=plt.cm.Blues(0.25 + 0.75 * (i + 1) / k))
    ax.set(xlabel="morphology v", ylabel="adversary density", title="pi_delta over training")
    ax.grid(alpha=0.3)
    _save(fig, path)
    plt.close(fig)


def _markdown(rep: Mapping[str, Any]) -> str:
    """``report.md``: the run's headline numbers (the form of tables 6.2-6.4, one cell)."""
    what = "sensor failures" if rep["failure_modes"] else "morphology"
    lines = [
        f"# {rep['algo']} on {rep['task']} ({what}, seed {rep['seed']})",
        "",
        f"{rep['policy_iterations']} PPO iterations, {rep['env_steps']} env steps, "
        f"{rep['seconds']:.1f} s.",
        "",
        "| policy | mean return on the test set |",
        "| --- | --- |",
        f"| {rep['algo']} | {rep['mean_return']:.1f} |",
    ]
    if "expert_mean_return" in rep:
        src = rep.get("expert_source") or {}
        what = (
            f" (ORCHID's {src['sub_mission']} policy, iteration {src['iteration']})"
            if src.get("kind") == "orchid"
            else ""
        )
        lines.append(f"| frozen expert{what} | {rep['expert_mean_return']:.1f} |")
    lines += ["", f"Test set: {len(rep['returns'])} morphologies, seeded, uniform in the range."]
    return "\n".join(lines) + "\n"


_TINY_PPO = {"num_envs": 4, "num_steps_per_env": 8, "save_interval": 1,
             "actor_hidden_dims": (16,), "critic_hidden_dims": (16,)}  # fmt: skip
