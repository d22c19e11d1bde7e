"""Shared test setup: reproducible MKL, quiet Warp and the ``one_torch_thread`` fixture;
helpers live in tests_support.py (importable by tests).

``MKL_CBWR=COMPATIBLE`` (MKL's conditional numerical reproducibility) is set before torch is
imported: MKL picks its matrix kernels by the host's instruction set, and a PPO training is
chaotic, so one rounding difference gives another policy. Measured with the quick HARL expert
of tests/training/harl/test_harl.py (seed 0, one thread): on this AVX-512 host its returns at pole
lengths 0.5/2/4/7/10 m were 1000/1000/1000/42/35, with ``MKL_ENABLE_INSTRUCTIONS=AVX2`` (an
AVX2-only host) 170/166/20/28/35; with ``MKL_CBWR=COMPATIBLE`` 1000/1000/1000/90/54 on both.
Machine load and torch's thread count (1 or 2) did not change them. MKL_CBWR does not pin
torch's own vectorised kernels, which it also picks by instruction set, so
``ATEN_CPU_CAPABILITY=avx2`` is set too (where the CPU has AVX2; the measurements are in
``warp_spacebot/reproducibility.py``).

``wp.config.verify_autograd_array_access`` is not switched on here: with it Warp recompiles
every module on every run (no kernel cache), which would cost minutes per test session. One
test (tests/dynamics/test_autograd.py) runs taped steps with it on, in a subprocess.
"""

from warp_spacebot.reproducibility import pin_reproducible_math

pin_reproducible_math()  # before torch is imported, see above

import pytest  # noqa: E402
import torch  # noqa: E402
import warp as wp  # noqa: E402

wp.config.log_level = wp.LOG_WARNING  # no banner and module-cache lines in the test output


@pytest.fixture
def one_torch_thread():
    """Torch on one thread for the test (restored after it).

    PPO's small matrices gain nothing from threads, and on a busy 2-core machine torch's second
    thread made the CartPole run 6x slower (43 s vs 7 s measured).
    """
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
