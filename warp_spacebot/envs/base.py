"""The one batched-environment base class (its configuration: :mod:`warp_spacebot.envs.config`).

Every task of the package (classic control here, the space robot later) is a subclass of
:class:`BatchedEnv`: ``N`` environments stepped by one Warp launch, each with its own design
(morphology) row, RNG stream, failure mask and episode counter. The env owns preallocated
Warp buffers and reads and writes them through zero-copy torch views bound once at
construction.

Conventions (shapes for ``N = num_envs``):

* ``state``: ``(N, S)`` in the env dtype, in the task's own physical layout (gymnasium's for
  the classic tasks), readable with :attr:`BatchedEnv.state` and writable with
  :meth:`BatchedEnv.set_state`, so any state can be replayed.
* ``design``: ``(N, D)`` in the env dtype, columns named by :attr:`BatchedEnv.design_names`,
  set at reset (or with :meth:`BatchedEnv.set_design`).
* actions: ``(N, A)`` float. For a ``Discrete`` action space ``A = 1`` and the value is the
  action index (gymnasium's layout).
* observations: a dict of 2-D float32 tensors (rsl_rl TensorDict groups), see
  :meth:`BatchedEnv.get_observations`.
* :meth:`BatchedEnv.step` returns ``terminated`` and ``truncated`` separately and never
  resets: resetting is the adapters' policy (:mod:`warp_spacebot.envs.adapters`).
* :meth:`BatchedEnv.transition` is the differentiable map ``P(s, a, v) -> s'``.

Faults (one rule for every env, applied in :meth:`BatchedEnv.step`): an env whose action has
a non-finite entry, whose state before or after the step has a non-finite entry or one past
its physical bound (:meth:`BatchedEnv.state_bounds`, ``EnvConfig.state_limit`` by default),
or whose observation is non-finite, is *flagged*: ``extras["nonfinite"]`` (:data:`FAULT_KEY`)
is True there, ``extras["log"]["/env/nonfinite"]`` counts the flagged envs of the step and
:attr:`BatchedEnv.nonfinite_count` all of them so far; it is terminated (so every adapter
resets it), its reward and reward terms are 0 and the non-finite entries of its observation
read 0 (its state stays as the step left it until the reset). The other envs are untouched
(bit-identical to a run without the fault), so one bad env never stops a training run. A
non-finite action is replaced by a neutral one (0, clipped into a ``Box``) before the
physics runs. Actions of the wrong type or shape, and finite ``Discrete`` actions that are
not an index of the space, raise ``ValueError``. Envs that override ``step`` (the space
robot) call the same protected methods: :meth:`~BatchedEnv._sanitize_actions`,
:meth:`~BatchedEnv._state_faults` and :meth:`~BatchedEnv._flag_faults`.

Subclasses declare the class attributes ``state_names``, ``design_names``,
``observation_names`` and ``reward_terms`` and implement :meth:`~BatchedEnv._make_spaces`,
:meth:`~BatchedEnv.default_design`, :meth:`~BatchedEnv.initial_state_bounds`,
:meth:`~BatchedEnv._build_launches` (which also sets ``_transition_kernel``) and
:meth:`~BatchedEnv._physics_args`. An env whose step or transition takes several launches
overrides :meth:`~BatchedEnv._advance`, :meth:`~BatchedEnv._observe` or
:meth:`~BatchedEnv._transition_arrays`; a non-uniform reset distribution overrides
:meth:`~BatchedEnv._sample_initial_state`.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
import warp as wp

from warp_spacebot.envs.config import DTYPES, EnvConfig
from warp_spacebot.kernels import rng as _rng
from warp_spacebot.tape import taped
from warp_spacebot.validation import check_field, env_indices

__all__ = [
    "FAULT_KEY",
    "FAULT_LOG_KEY",
    "OBSERVATION_GROUPS",
    "BatchedEnv",
]

#: Observation groups every env returns (rsl_rl ``obs_groups`` pick from these).
OBSERVATION_GROUPS = ("policy", "critic", "design", "failure_mask")

#: ``extras`` (``info`` in gymnasium) key of the ``(N,)`` bool mask of the envs flagged by the
#: fault rule in this step (module docstring); the space robot uses the same key.
FAULT_KEY = "nonfinite"

#: ``extras["log"]`` key: the number of envs flagged in this step (rsl_rl averages it over an
#: iteration's steps and logs it).
FAULT_LOG_KEY = "/env/nonfinite"


def _either(a: torch.Tensor | None, b: torch.Tensor | None) -> torch.Tensor | None:
    """``a | b`` of two optional ``(N,)`` bool masks (None: no env)."""
    if a is None:
        return b
    return a if b is None else a | b


def _short(x: Any, limit: int = 60) -> str:
    """``repr(x)`` cut to ``limit`` characters (for error messages)."""
    text = repr(x)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class BatchedEnv(abc.ABC):
    """N environments of one task, stepped together on the Warp device.

    Attributes:
        cfg: The resolved, frozen config.
        num_envs: N.
        device: Warp/torch device name.
        dtype: Warp scalar type of the physics (``wp.float32`` or ``wp.float64``).
        torch_dtype: The matching torch dtype.
        single_observation_space: Per-env observation space (gymnasium ``Box``, float32).
        single_action_space: Per-env action space (``Box`` or ``Discrete``).
        num_actions: A, the action width (1 for ``Discrete``).
        max_episode_length: Truncation length [steps].
        episode_length_buf: ``(N,)`` int64 steps taken in the current episode.
        nonfinite_count: Env-steps flagged by the fault rule so far (module docstring).
    """

    cfg_class: ClassVar[type[EnvConfig]] = EnvConfig
    state_names: ClassVar[tuple[str, ...]] = ()
    design_names: ClassVar[tuple[str, ...]] = ()
    observation_names: ClassVar[tuple[str, ...]] = ()
    reward_terms: ClassVar[tuple[str, ...]] = ()
    observation_groups: ClassVar[tuple[str, ...]] = OBSERVATION_GROUPS
    #: Whether a terminated (not truncated) episode reached the task's goal (MountainCar's
    #: termination is its goal; CartPole's is the pole falling). Envs with per-step events
    #: (the space robot) say so through ``extras["events"]`` instead.
    termination_is_success: ClassVar[bool] = False

    def __init__(self, cfg: EnvConfig) -> None:
        if not isinstance(cfg, self.cfg_class):
            raise TypeError(
                f"{type(self).__name__} needs a {self.cfg_class.__name__}, got {type(cfg).__name__}"
            )
        wp.init()  # wp.from_torch / to_torch need an initialised runtime
        self.cfg = cfg
        self.num_envs = cfg.num_envs
        self.device = cfg.device
        self.dtype, self.torch_dtype = DTYPES[cfg.dtype]
        if cfg.max_episode_steps is None:
            raise ValueError(
                f"{type(cfg).__name__}.max_episode_steps=None is invalid for "
                f"{type(self).__name__}; allowed: int >= 1"
            )
        self.max_episode_length = cfg.max_episode_steps
        self.single_observation_space, self.single_action_space = self._make_spaces()
        self.is_discrete = isinstance(self.single_action_space, gym.spaces.Discrete)
        self.num_actions = 1 if self.is_discrete else int(self.single_action_space.shape[0])
        self.state_dim = len(self.state_names)
        self.design_dim = len(self.design_names)
        self.obs_dim = len(self.observation_names)
        self._check_config()

        n, f32 = self.num_envs, wp.float32
        alloc = self._alloc
        self._state_wp, self._state = alloc((n, self.state_dim), self.dtype)
        self._action_wp, self._action = alloc((n, self.num_actions), self.dtype)
        self._design_wp, self._design = alloc((n, self.design_dim), self.dtype)
        self._obs_wp, self._obs = alloc((n, self.obs_dim), f32)
        self._reward_wp, self._reward = alloc((n,), f32)
        self._terminated_wp, self._terminated = alloc((n,), wp.bool)
        self._terms_wp, self._terms = alloc((n, max(len(self.reward_terms), 1)), f32)
        self._failed_wp, self._failed = alloc((n, self.obs_dim), f32)
        self._mask_wp, self._mask = alloc((n,), wp.int32)
        self._rng_wp = wp.zeros(n, dtype=wp.uint32, device=self.device)
        self._keep = torch.ones((n, self.obs_dim), dtype=torch.float32, device=self.device)
        self._truncated = torch.zeros(n, dtype=torch.bool, device=self.device)
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=self.device)
        # the fault rule: bounds, the neutral action, counters
        self.nonfinite_count = 0
        self._last_faults = 0
        self._state_unchecked = False
        bounds = [float(b) for b in self.state_bounds()]
        if len(bounds) != self.state_dim or not all(b > 0 for b in bounds):
            raise ValueError(
                f"{type(self).__name__}.state_bounds() gave {bounds}; allowed: "
                f"{self.state_dim} values > 0, one per state column"
            )
        self._state_bound = torch.tensor(bounds, dtype=self.torch_dtype, device=self.device)
        self._min_bound = min(bounds)
        self._torch_device = self._state.device
        cpu = self._torch_device.type == "cpu"
        scratch = np.zeros(tuple(self._state.shape), self._state.numpy().dtype) if cpu else None
        self._host = (self._state.numpy(), self._obs.numpy(), scratch) if cpu else None
        self._neutral_action = self._make_neutral_action()

        low, high = self.initial_state_bounds()
        self._state_low_wp = self._const(low)
        self._state_high_wp = self._const(high)
        self._design[:] = torch.as_tensor(self.default_design(), dtype=self.torch_dtype)
        if cfg.design_low is not None:
            self._design_low_wp = self._const(cfg.design_low)
            self._design_high_wp = self._const(cfg.design_high)
        fail_p = np.zeros(self.obs_dim, np.float32)
        entries = range(self.obs_dim) if cfg.failure.entries is None else cfg.failure.entries
        fail_p[list(entries)] = cfg.failure.probability
        self._fail_prob_wp = wp.array(fail_p, dtype=f32, device=self.device)

        uniform_rows = _rng.sampling_kernels(self.dtype)
        self._sample_state_cmd = self._record(
            uniform_rows,
            [self._mask_wp, self._state_low_wp, self._state_high_wp],
            [self._rng_wp, self._state_wp],
        )
        if cfg.design_low is not None:
            self._sample_design_cmd = self._record(
                uniform_rows,
                [self._mask_wp, self._design_low_wp, self._design_high_wp],
                [self._rng_wp, self._design_wp],
            )
        self._build_launches()
        self.seed(cfg.seed)
        self.reset()

    # ------------------------------------------------------------------ subclass interface

    @abc.abstractmethod
    def _make_spaces(self) -> tuple[gym.spaces.Box, gym.spaces.Space]:
        """Per-env ``(observation_space, action_space)``."""

    @abc.abstractmethod
    def default_design(self) -> Sequence[float]:
        """The design row every env starts with, one value per :attr:`design_names` entry."""

    @abc.abstractmethod
    def initial_state_bounds(self) -> tuple[Sequence[float], Sequence[float]]:
        """``(low, high)`` per state column of the uniform reset distribution."""

    def state_bounds(self) -> Sequence[float]:
        """Give the largest physical ``|s_j|`` per state column [the column's unit].

        A state past it is a fault (module docstring). Default: ``cfg.state_limit`` for every
        column.
        """
        return (self.cfg.state_limit,) * self.state_dim

    @abc.abstractmethod
    def _build_launches(self) -> None:
        """Record ``self._step_cmd`` and ``self._observe_cmd`` (``wp.launch(record_cmd=True)``).

        ``_step_cmd`` advances ``_state_wp`` in place from ``_action_wp`` and ``_design_wp``
        and writes ``_obs_wp``, ``_reward_wp``, ``_terminated_wp`` and ``_terms_wp``;
        ``_observe_cmd`` writes ``_obs_wp`` from ``_state_wp``. Recording once avoids packing
        the arguments on every step (about 15 us per launch on the CPU). An env whose step is
        several launches overrides :meth:`_advance` / :meth:`_observe` instead.
        """

    def _advance(self) -> None:
        """One physics step of every env (the contract of ``_step_cmd`` above)."""
        self._step_cmd.launch()

    def _observe(self) -> None:
        """Recompute ``_obs_wp`` from ``_state_wp`` (after resets and ``set_state``)."""
        self._observe_cmd.launch()

    def _physics_args(self) -> list:
        """Scalar kernel arguments after ``(state, action, design)`` of the transition kernel."""
        return []

    def _transition_arrays(
        self, state: wp.array, action: wp.array, design: wp.array
    ) -> tuple[wp.array, ...]:
        """Launch the transition on ``(B, S)``, ``(B, A)``, ``(B, D)`` arrays.

        Returns a freshly allocated ``(B, S)`` next-state array and writes nothing else, so
        the tape can replay it. The default launches ``self._transition_kernel(state, action,
        design, *self._physics_args())``, set by :meth:`_build_launches`; an env whose
        transition is several launches overrides this.
        """
        out = wp.zeros(
            state.shape, dtype=self.dtype, device=self.device, requires_grad=state.requires_grad
        )
        wp.launch(
            self._transition_kernel,
            dim=state.shape[0],
            inputs=[state, action, design, *self._physics_args()],
            outputs=[out],
            device=self.device,
        )
        return (out,)

    def _check_config(self) -> None:
        """Config checks that need the env's dimensions (ValueError naming the field)."""
        cfg = self.cfg
        if cfg.design_low is not None:
            check_field(
                cfg,
                "design_low",
                len(cfg.design_low) == self.design_dim,
                f"{self.design_dim} values, one per design column {self.design_names}",
            )
            try:
                self._validate_design(torch.tensor([cfg.design_low], dtype=torch.float64))
            except ValueError as exc:
                check_field(cfg, "design_low", False, f"valid designs ({exc})")
        if cfg.failure.entries is not None:
            check_field(
                cfg.failure,
                "entries",
                all(j < self.obs_dim for j in cfg.failure.entries),
                f"indices below the observation width {self.obs_dim} {self.observation_names}",
            )

    def _validate_design(self, design: torch.Tensor) -> None:
        """Raise ``ValueError`` unless every design entry is finite and positive."""
        bad = ~(torch.isfinite(design) & (design > 0))
        if bool(bad.any()):
            row, col = (int(i) for i in bad.nonzero()[0])
            raise ValueError(
                f"{type(self).__name__} design column {self.design_names[col]!r} got "
                f"{float(design[row, col])!r} in row {row}; allowed: finite values > 0"
            )

    # ------------------------------------------------------------------ buffers

    def _alloc(self, shape: tuple[int, ...], dtype: Any) -> tuple[wp.array, torch.Tensor]:
        arr = wp.zeros(shape, dtype=dtype, device=self.device)
        return arr, wp.to_torch(arr)

    def _const(self, values: Sequence[float]) -> wp.array:
        return wp.array(np.asarray(values, np.float64), dtype=self.dtype, device=self.device)

    def _record(self, kernel, inputs: list, outputs: list):
        return wp.launch(
            kernel,
            dim=self.num_envs,
            inputs=inputs,
            outputs=outputs,
            device=self.device,
            record_cmd=True,
        )

    def _rows(
        self, env_ids: Sequence[int] | torch.Tensor | None, mask: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(ids (M,) int64, mask (N,) bool)`` for ``env_ids`` or a boolean ``mask``."""
        n = self.num_envs
        if env_ids is not None and mask is not None:
            raise ValueError("pass env_ids or mask, not both")
        if mask is not None:
            m = torch.as_tensor(mask, device=self.device)
            if m.shape != (n,) or m.dtype != torch.bool:
                raise ValueError(
                    f"mask must be a bool tensor of shape ({n},), got {tuple(m.shape)} {m.dtype}"
                )
            return m.nonzero().squeeze(-1), m
        if env_ids is None:
            every = torch.ones(n, dtype=torch.bool, device=self.device)
            return torch.arange(n, device=self.device), every
        ids = env_indices(env_ids, n, self.device)
        m = torch.zeros(n, dtype=torch.bool, device=self.device)
        m[ids] = True
        return ids, m

    def _rows_tensor(self, values: Any, count: int, width: int, what: str, dtype) -> torch.Tensor:
        if isinstance(values, torch.Tensor):
            # detached: a value that requires grad must not pull the env's buffers into a graph
            t = values.detach().to(dtype=dtype, device=self.device)
        else:  # straight to dtype: a Python list through float32 would lose digits
            t = torch.as_tensor(np.asarray(values, np.float64), dtype=dtype, device=self.device)
        if t.ndim == 1 and t.shape[0] == width:
            t = t.expand(count, width)
        if t.shape != (count, width):
            raise ValueError(
                f"{what} must have shape ({count}, {width}) or ({width},), got {tuple(t.shape)}"
            )
        return t

    # ------------------------------------------------------------------ public API

    def seed(self, seed: int) -> None:
        """Re-seed the per-env RNG streams: env ``i`` draws from ``rand_init(seed, i)``."""
        wp.launch(
            _rng.seed_rng, dim=self.num_envs, inputs=[int(seed)], outputs=[self._rng_wp],
            device=self.device,
        )  # fmt: skip

    def reset(
        self,
        env_ids: Sequence[int] | torch.Tensor | None = None,
        *,
        mask: torch.Tensor | None = None,
        design: Any = None,
        failure_mask: Any = None,
    ) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """Start new episodes in the selected envs (all by default).

        Order: the design (given, else drawn in ``[design_low, design_high)`` if configured,
        else kept), then the initial state from the env's RNG stream, then the failure mask
        (given, else drawn if ``cfg.failure.probability > 0``, else kept); the episode
        counter restarts.

        Args:
            env_ids: Env indices to reset; or
            mask: ``(N,)`` bool, True for the envs to reset.
            design: ``(M, D)`` or ``(D,)`` design rows for the reset envs (M of them, in
                ``env_ids`` order or ascending for a mask).
            failure_mask: ``(M, O)`` or ``(O,)`` with 1 where an observation entry fails.

        Returns:
            ``(observations, extras)`` for all envs, as :meth:`get_observations`.
        """
        ids, m = self._rows(env_ids, mask)
        self._mask.copy_(m)
        if design is not None:
            self.set_design(design, ids)
        elif self.cfg.design_low is not None:
            self._sample_design_cmd.launch()
        self._sample_initial_state()
        if failure_mask is not None:
            self.set_failure_mask(failure_mask, ids)
        elif self.cfg.failure.probability > 0.0:
            wp.launch(
                _rng.sample_failures, dim=self.num_envs,
                inputs=[self._mask_wp, self._fail_prob_wp],
                outputs=[self._rng_wp, self._failed_wp], device=self.device,
            )  # fmt: skip
            torch.sub(1.0, self._failed, out=self._keep)
        self.episode_length_buf.masked_fill_(m, 0)
        self._observe()
        return self.get_observations(), {}

    def _sample_initial_state(self) -> None:
        """Draw the masked envs' states uniformly in :meth:`initial_state_bounds`."""
        self._sample_state_cmd.launch()

    def step(
        self, actions: torch.Tensor
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]:
        """Advance every env by one step (no reset; see the adapters for autoreset).

        Args:
            actions: ``(N, A)`` or ``(N,)`` (A = 1) actions (tensor, array or nested list of
                numbers); for a ``Discrete`` space the action index.

        Returns:
            ``(observations, reward (N,) float32, terminated (N,) bool, truncated (N,) bool,
            extras)``; ``extras["log"]`` maps ``"/reward/<term>"`` to the batch mean of each
            scaled reward term and ``"/env/nonfinite"`` to the number of flagged envs;
            ``extras["nonfinite"]`` is the ``(N,)`` bool mask of the envs flagged by the fault
            rule (module docstring). All returned tensors are fresh (safe to keep).

        Raises:
            ValueError: ``actions`` is not numeric, has the wrong shape, or holds a finite
                ``Discrete`` action that is not an index of the space.
        """
        a, bad = self._check_actions(actions)
        if self._state_unchecked:  # set_state since the last step: a clip could hide a NaN
            bad = _either(bad, self._find_state_faults())
        self._action.copy_(a)
        self._advance()
        bad = _either(bad, self._find_state_faults())
        if bad is None:  # the common case: nothing to flag, nothing allocated but the mask
            self._last_faults = 0
            flagged = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        else:
            flagged = self._flag_faults(bad)
        self.episode_length_buf += 1
        torch.ge(self.episode_length_buf, self.max_episode_length, out=self._truncated)
        means = self._terms.mean(dim=0)
        log = {f"/reward/{name}": means[k] for k, name in enumerate(self.reward_terms)}
        log[FAULT_LOG_KEY] = float(self._last_faults)
        extras = {"log": log, FAULT_KEY: flagged}
        return (
            self.get_observations(),
            self._reward.clone(),
            self._terminated.clone(),
            self._truncated.clone(),
            extras,
        )

    # ------------------------------------------------------------------ the fault rule

    def _make_neutral_action(self) -> torch.Tensor:
        """Build the ``(A,)`` action (env dtype) that replaces a non-finite one.

        0 clipped into a ``Box``; index 0 of a ``Discrete`` space.
        """
        space = self.single_action_space
        if isinstance(space, gym.spaces.Box):
            zero = np.clip(np.zeros(space.shape, np.float64), space.low, space.high)
            return torch.as_tensor(zero.reshape(-1), dtype=self.torch_dtype, device=self.device)
        return torch.zeros(self.num_actions, dtype=self.torch_dtype, device=self.device)

    def _sanitize_actions(self, actions: Any) -> tuple[torch.Tensor, torch.Tensor]:
        """Check :meth:`step`'s actions and set the non-finite rows aside (the fault rule).

        Args:
            actions: ``(N, A)`` or ``(N,)`` (A = 1): a tensor, array or nested list of numbers.

        Returns:
            ``(a, bad)``: ``a`` ``(N, A)`` in the env dtype on the env device, rows with a NaN
            or inf entry replaced by the neutral action (0, clipped into a ``Box``); ``bad``
            ``(N,)`` bool, True for those rows. Pass ``bad`` on to :meth:`_flag_faults`.

        Raises:
            ValueError: Not numeric (strings, objects, bool), the wrong shape, or a finite
                ``Discrete`` action that is not an integer in ``[0, n)``; the message names
                ``actions``, the value and what is allowed.
        """
        a, bad = self._check_actions(actions)
        if bad is None:
            bad = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        return a.to(self.torch_dtype), bad

    def _check_actions(self, actions: Any) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Run :meth:`_sanitize_actions` without allocations in the common case.

        ``bad`` is None when no row is bad, and ``a`` keeps the caller's dtype (copy it into
        ``_action``).
        """
        n, width = self.num_envs, self.num_actions
        allowed = f"a ({n}, {width}) tensor or array of numbers"
        if isinstance(actions, torch.Tensor):
            a = actions.detach()
        else:
            try:
                arr = np.asarray(actions)
            except (TypeError, ValueError):
                arr = np.asarray(None, dtype=object)
            if arr.dtype.kind not in "iuf":
                raise ValueError(f"actions={_short(actions)} is invalid; allowed: {allowed}")
            a = torch.from_numpy(arr)
        if a.dtype == torch.bool or a.is_complex():
            raise ValueError(f"actions of dtype {a.dtype} are invalid; allowed: {allowed}")
        if a.device != self._torch_device:
            a = a.to(self._torch_device)
        if a.shape == (n,) and width == 1:
            a = a.unsqueeze(-1)
        if a.shape != (n, width):
            raise ValueError(f"actions of shape {tuple(a.shape)} are invalid; allowed: {allowed}")
        if not (a.is_floating_point() or self.is_discrete):
            return a, None  # integers into a Box: finite by construction
        # fast paths (NaN and inf fail them; the exact checks below run then), with NumPy on
        # the CPU: a small array's reduction costs about a third of torch's there
        if self.is_discrete:
            k = int(self.single_action_space.n)
            lo, hi = torch.aminmax(a)
            if float(lo) >= 0 and float(hi) < k and torch.equal(torch.floor(a), a):
                return a, None
            finite = torch.isfinite(a)
            wrong = finite & ((a != torch.floor(a)) | (a < 0) | (a >= k))
            if bool(wrong.any()):
                row = int(wrong.nonzero()[0, 0])
                raise ValueError(
                    f"actions[{row}]={float(a[row, 0])!r} is outside Discrete({k}); allowed: "
                    f"integers in [0, {k}) (NaN or inf flag the env as a fault instead)"
                )
        else:
            total = np.add.reduce(a.numpy(), axis=None) if self._host is not None else a.sum()
            if math.isfinite(float(total)):
                return a, None
            finite = torch.isfinite(a)
        bad = ~finite.all(dim=1)
        if not bool(bad.any()):
            return a, None
        return torch.where(bad[:, None], self._neutral_action.to(a.dtype), a), bad

    def _state_faults(self) -> torch.Tensor:
        """Find the envs whose state or observation breaks the fault rule, ``(N,)`` bool.

        True where the state (``_state``) has a non-finite entry or one past
        :meth:`state_bounds`, or the observation (``_obs``) a non-finite entry.
        """
        bad = self._find_state_faults()
        if bad is None:
            return torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        return bad

    def _find_state_faults(self) -> torch.Tensor | None:
        """Run :meth:`_state_faults`; None when no env is bad (one reduction each then)."""
        self._state_unchecked = False
        if self._host is not None:  # NumPy views of the CPU buffers (see _check_actions)
            state, obs, scratch = self._host
            biggest = float(np.abs(state, out=scratch).max()) if self.state_dim else 0.0
            total = np.add.reduce(obs, axis=None)
        else:
            biggest = float(self._state.abs().amax()) if self.state_dim else 0.0
            total = self._obs.sum()
        if biggest <= self._min_bound and math.isfinite(float(total)):  # NaN fails both
            return None
        out_of_range = ~(self._state.abs() <= self._state_bound).all(dim=1)  # NaN compares False
        bad = out_of_range | ~torch.isfinite(self._obs).all(dim=1)
        return bad if bool(bad.any()) else None

    def _flag_faults(self, bad: torch.Tensor) -> torch.Tensor:
        """Apply the fault rule to the envs in ``bad`` after their physics step.

        They are terminated (``_terminated``), their reward and reward terms set to 0, the
        non-finite entries of their observation set to 0 (their state is left as the step
        made it, until the reset), and counted in :attr:`nonfinite_count`. Other envs are not
        touched.

        Args:
            bad: ``(N,)`` bool, e.g. ``_sanitize_actions(...)[1] | _state_faults()``.

        Returns:
            ``bad`` itself (fresh from the two methods above), for ``extras["nonfinite"]``.
        """
        self._last_faults = 0
        if not bool(bad.any()):
            return bad
        rows = bad.nonzero().squeeze(-1)
        self._terminated[rows] = True
        self._reward[rows] = 0.0
        self._terms[rows] = 0.0
        obs = self._obs[rows]
        self._obs[rows] = torch.where(torch.isfinite(obs), obs, torch.zeros_like(obs))
        self._last_faults = int(rows.numel())
        self.nonfinite_count += self._last_faults
        return bad

    def get_observations(self) -> dict[str, torch.Tensor]:
        """The current observation groups, fresh float32 tensors of shape ``(N, width)``.

        * ``"policy"``: the observation with failed entries zeroed, ``(N, O)``.
        * ``"critic"``: the full observation (privileged, no failures), ``(N, O)``.
        * ``"design"``: the design rows, ``(N, D)``, in the units of :attr:`design_names`.
        * ``"failure_mask"``: 1 where an entry of ``"policy"`` has failed, ``(N, O)``.
        """
        critic = self._obs.clone()
        return {
            "policy": critic * self._keep,
            "critic": critic,
            "design": self._design.to(torch.float32, copy=True),
            "failure_mask": self._failed.clone(),
        }

    @property
    def state(self) -> torch.Tensor:
        """A copy of the physical state, ``(N, S)`` in the env dtype (:attr:`state_names`)."""
        return self._state.clone()

    def set_state(self, states: Any, env_ids: Sequence[int] | torch.Tensor | None = None) -> None:
        """Overwrite the state of the selected envs (all by default); episode counters are kept.

        Args:
            states: ``(M, S)`` or ``(S,)`` in :attr:`state_names` layout.
            env_ids: The M env indices (default: all N).
        """
        ids, _ = self._rows(env_ids)
        rows = self._rows_tensor(states, len(ids), self.state_dim, "states", self.torch_dtype)
        self._state[ids] = rows
        self._state_unchecked = True  # checked by the next step (fault rule)
        self._observe()

    @property
    def design(self) -> torch.Tensor:
        """A copy of the design rows, ``(N, D)`` in the env dtype, columns :attr:`design_names`."""
        return self._design.clone()

    @design.setter
    def design(self, value: Any) -> None:
        self.set_design(value)

    def set_design(self, design: Any, env_ids: Sequence[int] | torch.Tensor | None = None) -> None:
        """Copy design rows into the selected envs (all by default), checked finite and > 0.

        The values are copied: changing ``design`` afterwards does not change the env.

        Args:
            design: ``(M, D)`` or ``(D,)``, columns :attr:`design_names`.
            env_ids: The M env indices (default: all N).
        """
        ids, _ = self._rows(env_ids)
        d = self._rows_tensor(design, len(ids), self.design_dim, "design", self.torch_dtype)
        self._validate_design(d)
        self._design[ids] = d

    @property
    def failure_mask(self) -> torch.Tensor:
        """A copy of the failure mask, ``(N, O)`` float32, 1 where an entry has failed."""
        return self._failed.clone()

    def set_failure_mask(
        self, failure_mask: Any, env_ids: Sequence[int] | torch.Tensor | None = None
    ) -> None:
        """Set which observation entries are zeroed in the ``"policy"`` group.

        Args:
            failure_mask: ``(M, O)`` or ``(O,)`` of 0 (working) and 1 (failed).
            env_ids: The M env indices (default: all N).
        """
        ids, _ = self._rows(env_ids)
        f = self._rows_tensor(failure_mask, len(ids), self.obs_dim, "failure_mask", torch.float32)
        if not bool(((f == 0) | (f == 1)).all()):
            raise ValueError(f"failure_mask entries must be 0 or 1, got {f.unique().tolist()}")
        self._failed[ids] = f
        torch.sub(1.0, self._failed, out=self._keep)

    def transition(
        self, state: torch.Tensor, action: torch.Tensor, design: torch.Tensor
    ) -> torch.Tensor:
        """The differentiable transition ``s' = P(s, a, v)`` of one step, batched.

        The same dynamics as :meth:`step` (without gymnasium's float32 roundings, see
        :mod:`warp_spacebot.kernels.classic`), on any batch, independent of the env's buffers.
        Inputs are cast to the env dtype; gradients reach every input that requires grad.

        Args:
            state: ``(B, S)``.
            action: ``(B, A)`` or ``(B,)``; for ``Discrete`` spaces the index (CartPole's force
                is piecewise constant in it, MountainCar's linear).
            design: ``(B, D)`` or ``(D,)`` (broadcast to every row).

        Returns:
            ``(B, S)`` next state in the env dtype.
        """
        s = state.to(self.torch_dtype)
        if s.ndim != 2 or s.shape[1] != self.state_dim:
            raise ValueError(f"state must have shape (B, {self.state_dim}), got {tuple(s.shape)}")
        b = s.shape[0]
        a = action.to(self.torch_dtype)
        if a.shape == (b,):
            a = a.unsqueeze(-1)
        if a.shape != (b, self.num_actions):
            raise ValueError(
                f"action must have shape ({b}, {self.num_actions}), got {tuple(a.shape)}"
            )
        d = design.to(self.torch_dtype)
        if d.shape == (self.design_dim,):
            d = d.expand(b, self.design_dim)
        if d.shape != (b, self.design_dim):
            raise ValueError(
                f"design must have shape ({b}, {self.design_dim}), got {tuple(d.shape)}"
            )
        return taped(self._transition_arrays, s, a, d)[0]

    def differentiable_observation(
        self,
        state: torch.Tensor,
        design: torch.Tensor | None = None,
        context: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """The observation groups of arbitrary states, differentiable in ``state``.

        Runs the env's own observe kernel (``self._observe_kernel``, set by envs whose
        observation is a function of the state alone, the classic envs) on a tape
        (:func:`warp_spacebot.tape.taped`), so a re-simulated state is observed exactly as
        a rolled-out one. Envs whose observation also depends on the design and on per-step
        flags (the space robot) override this and use ``design`` and ``context``.

        Args:
            state: ``(B, S)``.
            design: ``(B, D)`` design rows (unused here).
            context: ``(B, C)`` per-step flags (unused here).

        Returns:
            ``{"critic": (B, O) float32}`` (``"policy"`` is it with the failure mask).

        Raises:
            NotImplementedError: The env has no differentiable observation (e.g. Box2D).
        """
        kernel = getattr(self, "_observe_kernel", None)
        if kernel is None:
            raise NotImplementedError(f"{type(self).__name__} has no differentiable observation")

        def fn(s: wp.array):
            out = wp.zeros(
                (s.shape[0], self.obs_dim),
                dtype=wp.float32,
                device=self.device,
                requires_grad=s.requires_grad,
            )
            wp.launch(kernel, dim=s.shape[0], inputs=[s], outputs=[out], device=self.device)
            return (out,)

        return {"critic": taped(fn, state.to(self.torch_dtype).contiguous())[0]}

    def close(self) -> None:  # noqa: B027 - an optional hook: most envs have nothing to release
        """Nothing to release (buffers are freed with the env)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(num_envs={self.num_envs}, dtype={self.cfg.dtype})"
