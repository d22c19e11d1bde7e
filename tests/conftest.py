"""Shared test setup: quiet Warp and the ``one_torch_thread`` fixture; helpers live in
tests_support.py (importable by tests).

``wp.config.verify_autograd_array_access`` is not switched on here: with it Warp recompiles
every module on every run (no kernel cache), which would cost minutes per test session. One
test (tests/dynamics/test_autograd.py) runs taped steps with it on, in a subprocess.
"""

import pytest
import torch
import warp as wp

wp.config.quiet = True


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
