"""The options every batched env shares: :class:`EnvConfig` (task configs subclass it) and
its :class:`FailureConfig`, with the supported dtypes :data:`DTYPES`.

The env base class that reads them is :class:`~warp_spacebot.envs.base.BatchedEnv`; the fault
rule that ``state_limit`` feeds is described there (:mod:`warp_spacebot.envs.base`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
import warp as wp

from warp_spacebot.validation import BOUNDS, check_field, is_finite_number, is_int

__all__ = ["DTYPES", "MAX_NUM_ENVS", "EnvConfig", "FailureConfig"]

#: Supported env dtypes: name -> (Warp dtype, torch dtype).
DTYPES: dict[str, tuple[Any, torch.dtype]] = {
    "float32": (wp.float32, torch.float32),
    "float64": (wp.float64, torch.float64),
}

#: Most parallel envs of one env object: their state, design and observation buffers are
#: allocated at once (GPU simulators run 4096-65536; a million space robots is already
#: gigabytes), so more is a typo that would end in a MemoryError.
MAX_NUM_ENVS = 1_000_000


@dataclass(frozen=True, kw_only=True)
class FailureConfig:
    """Sensor failures (thesis sec. 6.2.6): observation entries zeroed for a whole episode."""

    probability: float = 0.0
    """Probability [-] that each eligible entry fails, drawn independently at every reset."""

    entries: tuple[int, ...] | None = None
    """Observation indices that may fail; ``None`` means all of them."""

    def __post_init__(self) -> None:
        check_field(
            self,
            "probability",
            is_finite_number(self.probability) and 0.0 <= self.probability <= 1.0,
            "a number in [0, 1]",
        )
        check_field(
            self,
            "entries",
            self.entries is None
            or (
                isinstance(self.entries, tuple)
                and all(is_int(j) and j >= 0 for j in self.entries)
                and len(set(self.entries)) == len(self.entries)
            ),
            "None or a tuple of distinct non-negative observation indices",
        )


@dataclass(frozen=True, kw_only=True)
class EnvConfig:
    """Options shared by every batched env; task configs subclass it (variants by ``replace``)."""

    num_envs: int = 1
    """Number of parallel environments N."""

    max_episode_steps: int | None = 500
    """Episode length [steps] after which ``truncated`` is raised (gymnasium's TimeLimit);
    ``None`` only where the task derives it (the space robot), which it does before the env
    is built."""

    dtype: str = "float64"
    """Scalar type of states, actions, designs and the physics: ``"float32"`` or
    ``"float64"``. Observations and rewards are always float32."""

    device: str = "cpu"
    """Warp/torch device, e.g. ``"cpu"`` or ``"cuda:0"``."""

    seed: int = 0
    """Seed of the per-env RNG streams (``wp.rand_init(seed, env_id)``)."""

    design_low: tuple[float, ...] | None = None
    """Lower bounds of the design columns; with ``design_high`` every reset draws each env's
    design uniformly in ``[design_low, design_high)``. ``None``: keep the current design."""

    design_high: tuple[float, ...] | None = None
    """Upper bounds of the design columns (see ``design_low``)."""

    failure: FailureConfig = field(default_factory=FailureConfig)
    """Sensor-failure sampling at reset."""

    state_limit: float = 1e6
    """Largest magnitude of any state entry [the entry's SI unit: m, m/s, rad, rad/s, ...]
    before the env counts as diverged and is flagged like a non-finite one (fault rule,
    :mod:`warp_spacebot.envs.base`); envs with tighter physical bounds override
    :meth:`BatchedEnv.state_bounds`."""

    def __post_init__(self) -> None:
        n_max = int(BOUNDS["count"].high)  # every env's buffers live in memory at once
        check_field(
            self,
            "num_envs",
            is_int(self.num_envs) and 1 <= self.num_envs <= MAX_NUM_ENVS,
            f"int >= 1 and <= {MAX_NUM_ENVS}",
        )
        check_field(
            self,
            "max_episode_steps",
            self.max_episode_steps is None
            or (is_int(self.max_episode_steps) and 1 <= self.max_episode_steps <= n_max),
            f"int >= 1 and <= {n_max} (or None where the task derives it)",
        )
        check_field(self, "dtype", self.dtype in DTYPES, f"one of {tuple(DTYPES)}")
        check_field(
            self, "device", isinstance(self.device, str) and bool(self.device), "a device name"
        )
        check_field(self, "seed", is_int(self.seed), "an int")
        for name in ("num_envs", "max_episode_steps", "seed"):  # np.int64(4) -> 4 (JSON-ready)
            if getattr(self, name) is not None:
                object.__setattr__(self, name, int(getattr(self, name)))
        check_field(
            self,
            "state_limit",
            is_finite_number(self.state_limit) and self.state_limit > 0,
            "a finite number > 0",
        )
        for name in ("design_low", "design_high"):
            value = getattr(self, name)
            check_field(
                self,
                name,
                value is None
                or (isinstance(value, tuple) and all(is_finite_number(v) for v in value)),
                "None or a tuple of finite numbers",
            )
        check_field(
            self,
            "design_high",
            (self.design_low is None) == (self.design_high is None),
            "set together with design_low (both or neither)",
        )
        if self.design_low is not None:
            check_field(
                self,
                "design_high",
                len(self.design_low) == len(self.design_high)
                and all(lo <= hi for lo, hi in zip(self.design_low, self.design_high)),
                f"as many entries as design_low={self.design_low!r}, each >= its lower bound",
            )
        check_field(self, "failure", isinstance(self.failure, FailureConfig), "a FailureConfig")
