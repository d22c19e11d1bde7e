"""Helpers shared by tests in several folders (put on sys.path by pytest's rootdir conftest)."""

import warp as wp


def cuda_available() -> bool:
    """True when Warp sees a CUDA device."""
    wp.init()
    return wp.get_cuda_device_count() > 0
