"""Env-agnostic reset sampling in Warp, one RNG stream per env.

Every env of the package draws its reset states, designs and actuator failures from these
kernels: env ``i`` owns the stream ``rng[i] = rand_init(seed, i)`` (a ``uint32`` state, shape
``(N,)``), advanced in place by each draw. Masks are ``(N,)`` int32 (1 = draw for this env).
"""

# No `from __future__ import annotations`: Warp reads the kernel annotations, and string
# annotations cannot see the factory's closure variable `dtype`.
import functools

import warp as wp

__all__ = ["sampling_kernels", "seed_rng", "sample_failures"]


@wp.kernel
def seed_rng(
    seed: int,
    # outputs
    rng: wp.array(dtype=wp.uint32),
):
    """``rng[i] = rand_init(seed, i)``: independent, reproducible streams per env id."""
    i = wp.tid()
    rng[i] = wp.rand_init(seed, i)


@wp.kernel
def sample_failures(
    mask: wp.array(dtype=wp.int32),
    probability: wp.array(dtype=wp.float32),
    # outputs
    rng: wp.array(dtype=wp.uint32),  # advanced in place
    failed: wp.array2d(dtype=wp.float32),
):
    """For masked envs, ``failed[i, j] = 1`` with probability ``probability[j]``, else 0."""
    i = wp.tid()
    if mask[i] == 0:
        return
    state = rng[i]
    for j in range(failed.shape[1]):
        failed[i, j] = 0.0
        if probability[j] > 0.0:
            if wp.randf(state) < probability[j]:
                failed[i, j] = 1.0
    rng[i] = state


@functools.cache
def sampling_kernels(dtype):
    """``uniform_rows`` for ``dtype``: masked rows drawn uniformly in ``[low, high)``."""

    @wp.kernel(module="unique")
    def uniform_rows(
        mask: wp.array(dtype=wp.int32),
        low: wp.array(dtype=dtype),
        high: wp.array(dtype=dtype),
        # outputs
        rng: wp.array(dtype=wp.uint32),  # advanced in place
        out: wp.array2d(dtype=dtype),
    ):
        i = wp.tid()
        if mask[i] == 0:
            return
        state = rng[i]
        for j in range(out.shape[1]):
            out[i, j] = low[j] + (high[j] - low[j]) * dtype(wp.randf(state))
        rng[i] = state

    return uniform_rows
