"""Reproducible CPU math: the same numbers from one run on any x86 host of our kind.

A PPO or ORCHID run is chaotic, so one rounding difference in a matrix product gives another
policy. Two libraries pick their CPU kernels by the host's instruction set:

* MKL (torch's BLAS): ``MKL_CBWR=COMPATIBLE`` (conditional numerical reproducibility) pins it.
  Measured (cart-pole ORCHID, k = 1, seed 0, 30 iterations, one AVX2 host): evaluation return
  173.06 with it, also with MKL limited to SSE4.2; 97.56 without it.
* torch's own vectorised kernels (ATen): ``ATEN_CPU_CAPABILITY`` pins them; MKL_CBWR does
  not. With CBWR and ATen's ``default`` kernels (standing in for a host whose torch picks other
  kernels, e.g. AVX-512) the same run returned 85.81.

:func:`pin_reproducible_math` sets both (ATen to ``avx2``, which every supported x86 host has;
only where this CPU has AVX2, since torch does not clamp the variable to what the CPU can
run) and keeps any value the user set. It must run before torch is imported: the tests'
conftest and ``spacebot experiment`` call it first.
"""

from __future__ import annotations

import os
import platform

__all__ = ["cpu_flags", "vector_isa", "pin_reproducible_math"]


def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags (Linux ``/proc/cpuinfo``), empty where they cannot be read."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return frozenset()


def vector_isa() -> str:
    """The widest x86 vector instruction set of this CPU (``avx512f``, ``avx2``, ...), or the
    machine name elsewhere."""
    flags = cpu_flags()
    for isa in ("avx512f", "avx2", "avx", "sse4_2"):
        if isa in flags:
            return isa
    return platform.machine()


def pin_reproducible_math() -> dict[str, str | None]:
    """Pin MKL's and ATen's kernels (module docstring); returns the two variables' values.

    A user's own ``MKL_CBWR`` or ``ATEN_CPU_CAPABILITY`` is kept. Call it before torch is
    imported (afterwards it changes nothing for the running process).
    """
    os.environ.setdefault("MKL_CBWR", "COMPATIBLE")
    if "avx2" in cpu_flags():
        os.environ.setdefault("ATEN_CPU_CAPABILITY", "avx2")
    return {k: os.environ.get(k) for k in ("MKL_CBWR", "ATEN_CPU_CAPABILITY")}
