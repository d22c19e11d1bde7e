"""Taped Warp launches as torch autograd functions (the one bridge of the package).

:func:`taped` runs a function of Warp arrays on a fresh ``wp.Tape`` and returns torch
tensors; gradients flow back into every torch input. A k-step gradient horizon is k chained
calls (fresh arrays per call, never in-place), see docs/CONVENTIONS.md. It sits below the
simulators and the envs (which import it); :mod:`warp_spacebot.autograd` re-exports it next
to the space-robot :func:`~warp_spacebot.autograd.step`.

Pitfalls handled here (warp 1.19): ``wp.from_torch`` of a tensor that requires
grad would allocate ``.grad`` on it, so inputs are detached first; the output gradient is
handed to ``tape.backward(grads=...)`` as a fresh array; the tape is zeroed after use; the
decision to tape is taken before entering the Function (inside ``forward`` grad mode is off).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
import warp as wp

__all__ = ["taped", "WarpFn"]

WarpFn = Callable[..., Sequence[wp.array]]


def _to_warp(t: torch.Tensor, requires_grad: bool) -> wp.array:
    return wp.from_torch(t.detach().contiguous(), requires_grad=requires_grad)


class _Taped(torch.autograd.Function):
    @staticmethod
    def forward(ctx, fn: WarpFn, *tensors: torch.Tensor):
        tape = wp.Tape()
        with tape:
            arrays = [_to_warp(t, True) for t in tensors]
            outputs = tuple(fn(*arrays))
        ctx.tape, ctx.arrays, ctx.outputs = tape, arrays, outputs
        return tuple(wp.to_torch(o, requires_grad=False).clone() for o in outputs)

    @staticmethod
    def backward(ctx, *grads: torch.Tensor):
        grad_map = {}
        for o, g in zip(ctx.outputs, grads):
            if g is None:
                g = torch.zeros(o.shape, dtype=wp.dtype_to_torch(o.dtype), device=str(o.device))
            grad_map[o] = wp.from_torch(g.detach().contiguous().clone(), requires_grad=False)
        ctx.tape.backward(grads=grad_map)
        out = []
        for a in ctx.arrays:
            out.append(wp.to_torch(a.grad).clone() if a.grad is not None else None)
        # zero, don't reset: torch may call backward again on a retained graph
        # (retain_graph=True, autograd.functional.jacobian, gradcheck)
        ctx.tape.zero()
        return (None, *out)


def taped(fn: WarpFn, *tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Run ``fn`` on Warp views of ``tensors`` and return its output arrays as torch tensors.

    Args:
        fn: Takes one Warp array per input tensor (same shape and dtype) and returns a
            sequence of *freshly allocated* output arrays; every launch inside it must write
            only to its outputs (never to an input) so the tape can replay it.
        *tensors: Torch tensors on the same device (float32 or float64).

    Returns:
        The outputs of ``fn`` as new torch tensors. When grad mode is on and any input
        requires grad, the launches are taped and the outputs back-propagate into every input.
    """
    if torch.is_grad_enabled() and any(t.requires_grad for t in tensors):
        return _Taped.apply(fn, *tensors)
    outputs = fn(*[_to_warp(t, False) for t in tensors])
    return tuple(wp.to_torch(o, requires_grad=False).clone() for o in outputs)
