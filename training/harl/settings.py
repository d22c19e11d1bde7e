"""The HARL morphology settings of table 6.1 and sec. 6.2.7, as plain data.

A light module (no torch, no Warp): the command line (:mod:`warp_spacebot.cli.harl`)
builds its ``--vary`` choices from it, and :mod:`warp_spacebot.training.experiments` its
settings, without either importing the other.
"""

from __future__ import annotations

__all__ = ["VARY", "SPACE_ROBOT_VARY", "BIPEDAL_MODULE", "BIPEDAL_VARY", "DEFAULT_TASK"]

#: ``--vary`` for the cart-pole tasks (table 6.1): (design columns, low, high).
VARY = {
    "pole": ((1,), (0.5,), (10.0,)),
    "cart-pole": ((0, 1), (0.5, 0.5), (10.0, 10.0)),
}

#: ``--vary`` for the space robot (sec. 6.2.7): eq. 5.21's 7 entries within +-2 % of the design.
SPACE_ROBOT_VARY = "design-2pct"

#: The BipedalWalker module that defines ``morphology(dim, range_name)`` (table 6.1).
BIPEDAL_MODULE = "warp_spacebot.envs.bipedal_walker"

#: ``--vary leg-<dim>d-<range>``: whole legs (1-D) or each leg segment (8-D), ranges A, B, C.
BIPEDAL_VARY = {f"leg-{d}d-{r}": (d, r) for d in (1, 8) for r in "ABC"}

#: The task each ``--vary`` runs on when ``--task`` is not given.
DEFAULT_TASK = {
    **{k: "CartPoleSameMaterial-Thesis-v0" for k in VARY},
    SPACE_ROBOT_VARY: "space-robot/inner-bp/relocate",
    **{k: "BipedalWalker-Thesis-v0" for k in BIPEDAL_VARY},  # sec. 6.2.1: 250 steps
}
