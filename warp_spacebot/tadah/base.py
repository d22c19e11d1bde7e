"""Moved to :mod:`warp_spacebot.tadah.spacecraft`; this old path re-exports it."""

from warp_spacebot.tadah.spacecraft import (
    BaseResult,
    FormFactorCheck,
    base_requirements,
    check_form_factor,
    coupling_sweep,
    mount_offset,
    random_cases,
    select_form_factor,
    size_base,
)

__all__ = [
    "FormFactorCheck",
    "BaseResult",
    "base_requirements",
    "check_form_factor",
    "size_base",
    "select_form_factor",
    "random_cases",
    "coupling_sweep",
    "mount_offset",
]
