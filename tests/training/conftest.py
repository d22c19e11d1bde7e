"""Training tests run torch on one thread (the ``one_torch_thread`` fixture of
tests/conftest.py, for every test here)."""

import pytest


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    yield
