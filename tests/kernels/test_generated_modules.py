"""The generated kernel modules: one loader, and the joint axes the kinematics bake in."""

import sys

import pytest

from warp_spacebot.kernels import articulation


@pytest.mark.parametrize("nm", range(2, 9))
def test_joint_axes_follow_the_arm_convention(nm):
    """Joints 1 and Nm roll about their link's x axis (0), the others pitch/yaw about z (2)
    (docs/CONVENTIONS.md, "Robot model")."""
    assert articulation.joint_axes(nm) == (0, *([2] * (nm - 2)), 0)


def test_joint_axes_refuse_a_one_joint_arm():
    with pytest.raises(ValueError, match="nm >= 2"):
        articulation.joint_axes(1)


def test_the_loader_registers_an_importable_module():
    source = '"""Made up."""\nimport warp as wp\nX = 3\n'
    name = "warp_spacebot.kernels._test_generated"
    mod = articulation.load_generated_module(name, "<warp_spacebot-test>", source)
    try:
        assert sys.modules[name] is mod and mod.X == 3
        assert mod.__file__ == "<warp_spacebot-test>"
    finally:
        sys.modules.pop(name, None)
