"""Helpers shared by tests in several folders (put on sys.path by pytest's rootdir conftest)."""

import pytest
import warp as wp

from warp_spacebot.envs.registry import names


def cuda_available() -> bool:
    """True when Warp sees a CUDA device."""
    wp.init()
    return wp.get_cuda_device_count() > 0


#: The ``-arm`` registry tasks (tests/envs/space_robot/test_space_robot_arm.py and the arm
#: oracle's tests/control/test_oracle.py).
ARM_TASKS = [n for n in names() if n.startswith("space-robot/") and n.endswith("-arm")]
#: The fast tier flies one arm task (the cheapest); the slow tier all of them.
ARM_TASKS_ONE_FAST = [
    t if t == "space-robot/pm/fine-manipulation-arm" else pytest.param(t, marks=pytest.mark.slow)
    for t in ARM_TASKS
]
