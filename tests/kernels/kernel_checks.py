"""Gradient checks of single kernels: Warp's ``gradcheck`` and a tape-versus-FD fallback.

Tolerances are for float64 kernels with central differences of step ``EPS``: the truncation
error is ~EPS^2 and the rounding error ~1e-16 / EPS relative, both far below ``ATOL`` and
``RTOL``, while a wrong adjoint is off by O(1) relative.
"""

import numpy as np
import warp as wp
import warp.autograd  # noqa: F401 - registers wp.autograd

EPS = 1.0e-6
ATOL = 1.0e-6
RTOL = 1.0e-5

# Warp's gradcheck flattens arrays only of its named dtypes (wp.vec3d, wp.transformd, ...);
# the generated articulation module declares its own ``wp.types.vector(3, S)``, which launches
# accept (same layout) but gradcheck rejects, so tests pass named-dtype arrays.
_NAMED = {
    1: wp.float64,
    3: wp.vec3d,
    6: wp.spatial_vectord,
    7: wp.transformd,
}


def rng(seed: int) -> np.random.Generator:
    """The tests' seeded generator."""
    return np.random.default_rng(seed)


def random_state(sim, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded ``(q, u)`` (N, nq), (N, nv) away from singular poses: base near the origin, a
    random unit quaternion, joint angles within +-0.9 rad, velocities of ~0.2."""
    g = rng(seed)
    n = sim.num_envs
    q = np.zeros((n, sim.nq))
    q[:, :3] = 0.5 * g.standard_normal((n, 3))
    quat = g.standard_normal((n, 4))
    q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    q[:, 7:] = g.uniform(-0.9, 0.9, (n, sim.nm))
    return q, 0.2 * g.standard_normal((n, sim.nv))


def named(values, length: int = 1, requires_grad: bool = True) -> wp.array:
    """A float64 array on the CPU of Warp's named dtype with ``length`` components."""
    return wp.array(
        np.asarray(values, dtype=np.float64),
        dtype=_NAMED[length],
        device="cpu",
        requires_grad=requires_grad,
    )


def like(a: wp.array, requires_grad: bool = True) -> wp.array:
    """A named-dtype float64 copy of ``a`` (a generated-module array included)."""
    return named(a.numpy(), getattr(a.dtype, "_length_", 1), requires_grad)


def zeros(shape, length: int = 1, dtype=None) -> wp.array:
    """A fresh output array (requires grad) of a named float64 dtype, or of ``dtype``."""
    return wp.zeros(shape, dtype=dtype or _NAMED[length], device="cpu", requires_grad=True)


def assert_gradcheck(
    kernel, dim, inputs, outputs=None, *, eps=EPS, atol=ATOL, rtol=RTOL, **kwargs
) -> None:
    """``wp.autograd.gradcheck`` of one launch, or of a function of ``inputs`` that launches
    kernels and returns its outputs; its summary table is printed on failure."""
    ok = wp.autograd.gradcheck(
        kernel,
        dim=dim,
        inputs=inputs,
        outputs=outputs,
        eps=eps,
        atol=atol,
        rtol=rtol,
        raise_exception=False,
        show_summary=True,
        device="cpu",
        **kwargs,
    )
    name = getattr(kernel, "key", getattr(kernel, "__name__", kernel))
    assert ok, f"gradcheck of {name} failed (table above)"


def assert_tape_matches_fd(launch, inputs, seed: int, *, eps=1e-3, atol=1e-5, rtol=1e-4):
    """Adjoint of ``launch(*inputs) -> outputs`` on a ``wp.Tape`` versus central differences.

    For kernels ``gradcheck`` cannot check (float32 outputs of float64 inputs: its FD would
    divide float32 round-off by ``eps``). The scalar ``L = sum_k <w_k, out_k>`` with seeded
    random weights ``w_k`` is differentiated both ways for every entry of every input that
    requires grad; the differences are taken of float64 sums of the float32 outputs, with a
    step ``eps`` large enough for float32 round-off (~1e-7 relative) to stay below ``atol``.
    """
    g = rng(seed)
    tape = wp.Tape()
    with tape:
        outputs = launch(*inputs)
    weights = [g.standard_normal(o.numpy().shape) for o in outputs]

    def loss(outs) -> float:
        return sum(float(np.sum(w * o.numpy().astype(np.float64))) for w, o in zip(weights, outs))

    tape.backward(
        grads={o: wp.array(w, dtype=o.dtype, device="cpu") for o, w in zip(outputs, weights)}
    )
    checked = 0
    for x in inputs:
        if not isinstance(x, wp.array) or not x.requires_grad:
            continue
        adjoint = x.grad.numpy().reshape(-1).copy()
        shape = x.numpy().shape
        flat = x.numpy().reshape(-1).copy()
        fd = np.empty_like(flat)
        for k in range(flat.size):
            step = np.zeros_like(flat)
            step[k] = eps
            x.assign((flat + step).reshape(shape))
            plus = loss(launch(*inputs))
            x.assign((flat - step).reshape(shape))
            fd[k] = (plus - loss(launch(*inputs))) / (2.0 * eps)
        x.assign(flat.reshape(shape))
        np.testing.assert_allclose(adjoint, fd, atol=atol, rtol=rtol)
        checked += 1
    assert checked, "no input requires grad"
