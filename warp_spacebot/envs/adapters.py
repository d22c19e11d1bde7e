"""Thin adapters from a :class:`~warp_spacebot.envs.base.BatchedEnv` to gymnasium and rsl_rl.

The native env returns ``terminated`` and ``truncated`` and never resets on its own; each
adapter applies its library's autoreset policy on top:

* :class:`GymVectorEnv`: a ``gymnasium.vector.VectorEnv`` of NumPy arrays with gymnasium's
  ``NEXT_STEP`` autoreset (as ``CartPoleVectorEnv``) or ``SAME_STEP`` (terminal observation in
  ``info["final_obs"]``).
* :class:`RslRlVecEnv`: an ``rsl_rl.env.VecEnv`` of torch tensors that resets finished envs
  inside ``step`` and reports ``dones = terminated | truncated`` plus
  ``extras["time_outs"] = truncated & ~terminated`` (rsl_rl bootstraps the value there).
  ORCHID's and HARL's adapters are this one with a :class:`ResetSampler` (each episode's
  design drawn at reset) and small hooks, not copies of its ``step``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from warp_spacebot.envs.base import FAULT_KEY, BatchedEnv

__all__ = ["GymVectorEnv", "RslRlVecEnv", "ResetSampler", "continuous_to_discrete"]


def continuous_to_discrete(actions: torch.Tensor, n: int) -> torch.Tensor:
    """Map a continuous policy output to a ``Discrete(n)`` index, as a float tensor.

    Bins of width 1 centred on 0: ``index = clip(floor(a + n / 2), 0, n - 1)``. For n = 2
    (CartPole) ``a >= 0`` pushes right; for n = 3 (MountainCar) ``|a| < 0.5`` idles. A NaN or
    inf stays NaN, so the env flags it as a fault (:mod:`warp_spacebot.envs.base`) instead of
    reading it as a push.

    Args:
        actions: ``(N, 1)`` or ``(N,)`` continuous actions (rsl_rl's Gaussian samples).
        n: Number of discrete actions.

    Returns:
        ``(N, 1)`` float indices in ``{0, ..., n - 1}`` (NaN where ``actions`` is not finite).
    """
    a = actions.reshape(-1, 1)
    index = torch.clamp(torch.floor(a + 0.5 * n), 0, n - 1)
    return torch.where(torch.isfinite(a), index, torch.full_like(index, float("nan")))


class GymVectorEnv(gym.vector.VectorEnv):
    """A gymnasium ``VectorEnv`` over a batched Warp env (NumPy in, NumPy out).

    Observations are the env's ``"policy"`` group (failed sensors zeroed), float32
    ``(N, O)``; rewards float32 ``(N,)``; actions ``(N,)`` ints for ``Discrete`` spaces, else
    ``(N, A)``. ``info["nonfinite"]`` ``(N,)`` bool marks the envs flagged by the env's fault
    rule in this call (terminated; reset on the next call with ``NEXT_STEP``).

    Args:
        env: The native env.
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default; an env that finished is reset on
            the following call, which returns its first observation with reward 0 and both
            flags False) or ``AutoresetMode.SAME_STEP`` (reset at once; the terminal observation
            is in ``info["final_obs"]`` where ``info["_final_obs"]`` is True).
    """

    def __init__(self, env: BatchedEnv, autoreset_mode: AutoresetMode = AutoresetMode.NEXT_STEP):
        if autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(
                f"autoreset_mode={autoreset_mode!r} is invalid; allowed: NEXT_STEP, SAME_STEP"
            )
        self.env = env
        self.num_envs = env.num_envs
        self.metadata = {"autoreset_mode": autoreset_mode}
        self.single_observation_space = env.single_observation_space
        self.single_action_space = env.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._prev_done = torch.zeros(self.num_envs, dtype=torch.bool, device=env.device)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env; ``seed`` re-seeds both ``np_random`` and the env's RNG streams."""
        super().reset(seed=seed)
        if seed is not None:
            self.env.seed(seed)
        obs, _ = self.env.reset()
        self._prev_done.zero_()
        return obs["policy"].cpu().numpy(), {}

    def step(self, actions: Any):
        """Step all envs; returns ``(obs, reward, terminated, truncated, info)`` as NumPy."""
        obs, rew, term, trunc, extras = self.env.step(actions)  # checks type and shape
        flagged = extras[FAULT_KEY]
        info: dict[str, Any] = {}
        if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
            prev = self._prev_done
            flagged = flagged & ~prev  # these envs' step is the autoreset's, its action unused
            if bool(prev.any()):
                obs, _ = self.env.reset(mask=prev)
                rew[prev], term[prev], trunc[prev] = 0.0, False, False
            self._prev_done = term | trunc
        else:
            done = term | trunc
            if bool(done.any()):
                info["final_obs"] = obs["policy"].cpu().numpy()
                info["_final_obs"] = done.cpu().numpy()
                obs, _ = self.env.reset(mask=done)
        info[FAULT_KEY] = flagged.cpu().numpy()
        return (
            obs["policy"].cpu().numpy(),
            rew.cpu().numpy(),
            term.cpu().numpy(),
            trunc.cpu().numpy(),
            info,
        )

    def close_extras(self, **kwargs: Any) -> None:
        """Close the wrapped env."""
        self.env.close()


class ResetSampler(Protocol):
    """Draws what the envs that reset start their next episode with.

    Called by :class:`RslRlVecEnv` with the ``(M,)`` int64 indices of the envs that reset
    (ascending), it returns keyword arguments of the native env's ``reset`` for those rows:
    ``{"design": (M, D)}`` and/or ``{"failure_mask": (M, O)}`` (ORCHID's design distribution,
    HARL-A's adversary). Any bookkeeping of its own (the sample behind a design) it does here.
    """

    def __call__(self, env_ids: torch.Tensor) -> Mapping[str, torch.Tensor]:
        """Reset keyword arguments for ``env_ids``."""
        ...


class RslRlVecEnv(VecEnv):
    """An ``rsl_rl.env.VecEnv`` over a batched Warp env.

    ``step`` takes rsl_rl's ``(N, A)`` float32 actions (mapped with
    :func:`continuous_to_discrete` for ``Discrete`` spaces), resets the envs that finished and
    returns the observation groups of the next episode there, as rsl_rl expects. Envs flagged
    by the fault rule (``extras["nonfinite"]``, counted in ``extras["log"]``) are terminated
    and so reset here: rsl_rl never sees their NaNs and the run goes on.

    The one step skeleton of every rsl_rl adapter (ORCHID's and HARL's plug in here rather
    than re-writing ``step``):

    1. ``env.step`` (actions through :meth:`env_actions`);
    2. :meth:`on_step` ``(rewards, dones)``, before any reset (episode-return trackers);
    3. the finished envs reset: with :attr:`reset_sampler` through
       ``env.reset(ids, **reset_sampler(ids))``, else with the env's own reset sampling
       (``env.reset(mask=dones)``);
    4. :meth:`after_reset` ``(observations, dones)`` (per-episode state kept by the adapter);
    5. :meth:`observations` of the env's groups (extra groups of a subclass).

    Args:
        env: The native env.
        reset_sampler: Draws each new episode's design / failure mask
            (:class:`ResetSampler`); ``None``: the env's own reset sampling.
    """

    def __init__(self, env: BatchedEnv, reset_sampler: ResetSampler | None = None):
        self.env = env
        self.num_envs = env.num_envs
        self.num_actions = env.num_actions
        self.max_episode_length = env.max_episode_length
        self.device = env.device
        self.cfg = env.cfg
        self.reset_sampler = reset_sampler

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """``(N,)`` int64 steps into the current episode (the env's own buffer)."""
        return self.env.episode_length_buf

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        # rsl_rl assigns a new tensor (init_at_random_ep_len); the env keeps its buffer
        self.env.episode_length_buf.copy_(value)

    def observations(self, groups: dict[str, torch.Tensor]) -> TensorDict:
        """The env's observation ``groups`` as rsl_rl's ``TensorDict`` (batch size ``[N]``);
        a subclass adds its own groups here."""
        return TensorDict(groups, batch_size=[self.num_envs])

    def get_observations(self) -> TensorDict:
        """The current observation groups as a ``TensorDict`` with batch size ``[N]``."""
        return self.observations(self.env.get_observations())

    def env_actions(self, actions: torch.Tensor) -> torch.Tensor:
        """rsl_rl's continuous actions ``(B, A)`` -> the env's (index for ``Discrete``)."""
        if self.env.is_discrete:
            return continuous_to_discrete(actions, int(self.env.single_action_space.n))
        return actions

    def on_step(self, rewards: torch.Tensor, dones: torch.Tensor) -> None:
        """Hook after every env step, before the finished envs reset (no-op here).

        Args:
            rewards: ``(N,)`` float32 rewards of the step.
            dones: ``(N,)`` bool, True where the episode ended with this step.
        """

    def after_reset(self, groups: dict[str, torch.Tensor], dones: torch.Tensor) -> None:
        """Hook after the finished envs reset (no-op here).

        Args:
            groups: The env's observation groups now (new episodes where ``dones``).
            dones: ``(N,)`` bool, True for the envs that were just reset.
        """

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Step and autoreset; returns ``(obs, rewards (N,), dones (N,) long, extras)``."""
        obs, rew, term, trunc, extras = self.env.step(self.env_actions(actions))
        done = term | trunc
        self.on_step(rew, done)
        if bool(done.any()):
            if self.reset_sampler is None:
                obs, _ = self.env.reset(mask=done)
            else:
                ids = done.nonzero().squeeze(-1)
                obs, _ = self.env.reset(ids, **self.reset_sampler(ids))
        self.after_reset(obs, done)
        extras["time_outs"] = trunc & ~term
        return self.observations(obs), rew, done.to(torch.long), extras
