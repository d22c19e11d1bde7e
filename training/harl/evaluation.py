"""Evaluation of HARL policies: deterministic returns (and, on the space robot, successes) per
morphology (tables 6.2-6.5, figs. 6.4-6.5) and the fixed seeded test set (sec. 6.2.2)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDict

from warp_spacebot.envs.base import BatchedEnv
from warp_spacebot.envs.registry import get_task
from warp_spacebot.envs.rollout import rollout, rsl_rl_policy
from warp_spacebot.training.harl.env import _nominal_overrides

__all__ = [
    "rollout_returns",
    "rollout_outcomes",
    "evaluate_designs",
    "design_outcomes",
    "test_designs",
]


@torch.inference_mode()
def rollout_outcomes(
    policy: Callable[[TensorDict], torch.Tensor], env: BatchedEnv, max_steps: int | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Return and success of one deterministic episode per env from the env's current designs:
    ``(returns (N,) float64, success (N,) bool)``, from the per-episode records of
    :func:`warp_spacebot.envs.rollout.rollout` (success: the space robot's requirement was
    met; never on the other envs)."""
    records = rollout(env, rsl_rl_policy(policy, env), max_steps=max_steps or None)
    ret = torch.tensor([r.episode_return for r in records], dtype=torch.float64)
    ok = torch.tensor([r.success for r in records], dtype=torch.bool)
    return ret.to(env.device), ok.to(env.device)


def rollout_returns(
    policy: Callable[[TensorDict], torch.Tensor], env: BatchedEnv, max_steps: int | None = None
) -> torch.Tensor:
    """Return of one deterministic episode per env from the env's current designs, ``(N,)``
    float64 (:func:`rollout_outcomes`' returns).

    (As :func:`warp_spacebot.training.ppo.evaluate`, but per env rather than averaged.)
    """
    return rollout_outcomes(policy, env, max_steps)[0]


def design_outcomes(
    policy: Callable[[TensorDict], torch.Tensor],
    task: str,
    designs: torch.Tensor,
    columns: Sequence[int],
    *,
    failure_samples: torch.Tensor | None = None,
    seed: int = 12345,
    max_steps: int | None = None,
    env_overrides: Mapping[str, Any] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Deterministic return and success of ``policy`` on each morphology: ``(returns (M,)
    float64, success (M,) bool)`` (:func:`rollout_outcomes`).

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
    over = _nominal_overrides(env_overrides)
    if over.get("curriculum"):  # a training aid (an ORCHID run's start curriculum): tests
        over["curriculum"] = False  # score the task's own start distribution
    env = get_task(task).make_env(num_envs=m, seed=seed, **over)
    full = env.design
    full[:, list(columns)] = designs.to(full.dtype)
    env.set_design(full)
    if failure_samples is not None:
        env.set_failure_mask((torch.as_tensor(failure_samples) <= 0.5).to(torch.float32))
    return rollout_outcomes(policy, env, max_steps)


def evaluate_designs(
    policy: Callable[[TensorDict], torch.Tensor],
    task: str,
    designs: torch.Tensor,
    columns: Sequence[int],
    **kwargs: Any,
) -> torch.Tensor:
    """Deterministic return of ``policy`` on each morphology, ``(M,)`` float64: the returns of
    :func:`design_outcomes` (same arguments)."""
    return design_outcomes(policy, task, designs, columns, **kwargs)[0]


def test_designs(low: Sequence[float], high: Sequence[float], n: int = 500, seed: int = 0):
    """The fixed seeded test set (sec. 6.2.2): ``n`` morphologies uniform in the range, (n, D)."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = torch.tensor(low, dtype=torch.float64), torch.tensor(high, dtype=torch.float64)
    return lo + (hi - lo) * torch.rand(n, len(lo), generator=g, dtype=torch.float64)


test_designs.__test__ = False  # not a pytest test
