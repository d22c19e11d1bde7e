"""Modules that moved keep their old import paths: thin shims that re-export the new module."""

import importlib

import pytest

#: old module -> new module
MOVED = {
    "warp_spacebot.tadah.base": "warp_spacebot.tadah.spacecraft",
    "warp_spacebot.tadah.pid": "warp_spacebot.tadah.tracking",
    "warp_spacebot.kernels.pid": "warp_spacebot.kernels.pid_tracking",
    "warp_spacebot.training.pid": "warp_spacebot.training.pid_policy",
}


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_path_re_exports_the_new_module(old):
    shim, new = importlib.import_module(old), importlib.import_module(MOVED[old])
    assert set(new.__all__) <= set(shim.__all__)
    for name in shim.__all__:
        assert getattr(shim, name) is getattr(new, name), name
    assert MOVED[old] in shim.__doc__  # the docstring says where it moved


def test_stored_class_paths_still_resolve():
    """Run configs name classes as ``"module:Class"`` (rsl_rl resolves them)."""
    from rsl_rl.utils import resolve_callable

    from warp_spacebot.training.pid_policy import PIDController

    assert resolve_callable("warp_spacebot.training.pid:PIDController") is PIDController
