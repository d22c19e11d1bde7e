"""Why the arm optimum lies where it does (thesis table 4.7 against ours), from the grid.

Three facts decide where eq. 4.13 puts the arm, and the report prints each for the run:

* **Any normalisation by constants is a reweighting.** Eq. 4.12 divides each objective by
  one number (its maximum over the testing range), so ``sum_j s_j w_j F_j / c_j`` ranks the
  designs as weights ``w_j / c_j`` do: whichever constants the thesis used, it can only have
  moved the optimum as a change of weights does. :func:`w1_interior_band` scans w1 (the other
  weights 1) on the grid and reports the w1 for which the grid optimum has every searched
  link strictly inside the grid; with our objectives the weighted sum is nearly linear in the
  link lengths, so for most weights its optimum sits on a bound.
* **The slopes.** :func:`reach_slopes` regresses every normalised objective on the reach over
  the grid. With all weights 1 the cost falls with reach (``-F1`` outweighs the penalties,
  whose relative variation across the grid is small because the payload and the base
  relocation dominate F4 and F5): an unbounded refinement walks to the PR_03 bound, and the
  link that costs most per metre (the distal l_{Nm-1}) goes to 0.
* **The printed costs.** Eqs. 4.12 and 4.13 bound the cost of every design of the testing
  range to ``[-w1 - w2, w3 + w4 + w5] = [-2, 3]`` with weights 1. Table 4.7 prints 424 to 6685,
  so the thesis did not normalise by the maxima of the designs it searched (:func:`cost_bound`).

* **The payload's scale divides out.** A heavier payload raises F4 and F5 of every design of
  the grid alike, and eq. 4.12 divides that out: only how much F4-bar and F5-bar *vary* across
  the grid can shorten the arm. For the PM sub-assembly that variation is smaller than for
  the BP module (its own inertia, 42-46 kg m^2 about the grasp, dominates the joint torques
  whatever the links), so eq. 4.13 gives the PM arm no reason to be shorter (the report's
  ``ranges``).

Costs of different joint counts compare only under common normalisers: :func:`pooled_f_max`
takes the maxima over every joint count's grid of the run (the thesis compares 5 and 6 d.o.f.
costs directly, sec. 4.4.3).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from warp_spacebot.tadah import objectives as obj

__all__ = [
    "reach_slopes",
    "w1_interior_band",
    "pooled_f_max",
    "cost_bound",
    "pooled_cost",
    "thesis_cost_ratio",
]


def _normalised(grid):
    ok = np.isfinite(grid.F).all(1) & grid.feasible
    Fb = np.where(grid.f_max > 0, grid.F / np.where(grid.f_max > 0, grid.f_max, 1.0), 0.0)
    return ok, Fb


def reach_slopes(grid, weights=obj.DEFAULT_WEIGHTS) -> dict:
    """Least-squares slope of each normalised objective against the reach over the grid.

    Args:
        grid: A :class:`~warp_spacebot.tadah.arm.GridResult`.
        weights: Eq. 4.13 weights.

    Returns:
        ``slopes`` (5,) ``d F_bar_j / d reach`` [1/m]; ``cost_slope``
        ``sum_j s_j w_j slope_j`` [1/m] (< 0: the cost falls with reach); ``terms`` (5,) the
        signed, weighted contributions; ``ranges`` (5,) ``max - min`` of ``F_bar_j`` over the
        grid [-].

    """
    ok, Fb = _normalised(grid)
    if ok.sum() < 2:  # no stable grid design (an infeasible joint count): nothing to fit
        nan = [math.nan] * Fb.shape[1]
        return {"slopes": nan, "terms": nan, "cost_slope": math.nan, "ranges": nan}
    reach = grid.links.sum(1)[ok]
    X = Fb[ok]
    A = np.stack([np.ones_like(reach), reach], 1)
    slopes = np.linalg.lstsq(A, X, rcond=None)[0][1]
    w = np.asarray(obj.check_weights(weights)) * np.asarray(obj.COST_SIGNS)
    terms = slopes * w
    return {
        "slopes": slopes.tolist(),
        "terms": terms.tolist(),
        "cost_slope": float(terms.sum()),
        "ranges": (X.max(0) - X.min(0)).tolist(),
    }


def _interior(links: np.ndarray, lo: float, hi: float) -> bool:
    """Tell whether every searched grid link (l3..l_{Nm-1}; l2 is fixed) is inside (lo, hi)."""
    x = np.asarray(links)[2:-1]
    return bool(np.all((x > lo + 1e-9) & (x < hi - 1e-9)))


def w1_interior_band(grid, weights=obj.DEFAULT_WEIGHTS, w1_values=None, grid_range=None) -> dict:
    """Find the w1 (other weights as given) for which the grid optimum is interior.

    Args:
        grid: A :class:`~warp_spacebot.tadah.arm.GridResult`.
        weights: Eq. 4.13 weights (w1 is replaced by the scanned values).
        w1_values: The scanned w1 (default 61 values, log-spaced 0.01..10).
        grid_range: ``(grid_min, grid_max)`` of the searched links [m] (default: the grid's).

    Returns:
        ``w1``, ``reach`` and ``links`` of the grid optimum for each w1, ``interior`` (bool
        per w1: every searched link strictly inside the grid range), ``band`` (smallest and
        largest interior w1, or None), ``interior_at_weights`` (at ``weights`` themselves).

    """
    w1_values = np.logspace(-2, 1, 61) if w1_values is None else np.asarray(w1_values)
    ok, Fb = _normalised(grid)
    searched = grid.links[:, 2:-1]
    lo, hi = grid_range or (float(searched.min()), float(searched.max()))
    s = np.asarray(obj.COST_SIGNS)
    reach, links, inter = [], [], []
    w0 = np.asarray(obj.check_weights(weights))
    for w1 in [*w1_values, w0[0]]:
        w = np.array([w1, *w0[1:]])
        c = np.where(ok, (Fb * s * w).sum(1), np.inf)
        best = grid.links[int(np.argmin(c))]
        reach.append(float(best.sum()))
        links.append(best.tolist())
        inter.append(_interior(best, lo, hi))
    at_weights = inter.pop()
    reach.pop()
    links.pop()
    band = [float(x) for x, i in zip(w1_values, inter, strict=True) if i]
    return {
        "w1": w1_values.tolist(),
        "reach": reach,
        "links": links,
        "interior": inter,
        "band": (min(band), max(band)) if band else None,
        "interior_at_weights": at_weights,
    }


def pooled_f_max(grids, objective: str | None = None) -> np.ndarray:
    """Eq. 4.12 normalisers common to several joint counts.

    Default (``objective`` None or a ``"max"`` reading): the max of their grids' maxima;
    otherwise :func:`~warp_spacebot.tadah.objectives.normalisers` over all their feasible,
    stable grid points together.
    """
    grids = list(grids)
    if objective is None or obj.OBJECTIVES[obj.check_objective(objective)][0] == "max":
        return np.max(np.stack([np.asarray(g.f_max) for g in grids]), axis=0)
    F = np.concatenate([np.asarray(g.F)[np.asarray(g.feasible)] for g in grids])
    return obj.normalisers(F, objective).numpy()


def pooled_cost(F, f_max, weights=obj.DEFAULT_WEIGHTS) -> np.ndarray:
    """Eq. 4.13 of raw objectives F (M, 5) under the normalisers ``f_max`` (5,)."""
    Fb, _ = obj.normalise(torch.as_tensor(np.atleast_2d(F)), torch.as_tensor(f_max))
    return obj.cost(Fb, weights).numpy()


def cost_bound(weights=obj.DEFAULT_WEIGHTS, sub_missions: int = 1) -> tuple[float, float]:
    """Return the range eqs. 4.12-4.13 allow a design of the testing range.

    That is ``(-w1 - w2, w3 + w4 + w5)`` per normalised cost (objectives in [0, 1]);
    ``sub_missions`` sums that many costs.
    """
    w = obj.check_weights(weights)
    return (-(w[0] + w[1]) * sub_missions, (w[2] + w[3] + w[4]) * sub_missions)


def thesis_cost_ratio(printed_cost: float, weights=obj.DEFAULT_WEIGHTS) -> float:
    """How many times a printed table 4.7 cost exceeds the eq. 4.12-4.13 upper bound."""
    hi = cost_bound(weights)[1]
    return math.inf if hi <= 0 else printed_cost / hi
