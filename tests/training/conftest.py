"""Training tests run torch on one thread.

PPO's small matrices gain nothing from threads, and on a busy 2-core machine torch's second
thread made the CartPole run 6x slower (43 s vs 7 s measured).
"""

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_torch_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
