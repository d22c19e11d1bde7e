"""Ta-DAH arm stage: the grid, one launch for it, Nelder-Mead, the issue 13 checks.

The interior-optimum and 5-vs-6-joint checks run on a small grid.
"""

import numpy as np
import pytest
import torch

from warp_spacebot.tadah import analysis
from warp_spacebot.tadah import objectives as obj
from warp_spacebot.tadah import rollout as rollout_mod
from warp_spacebot.tadah.arm import (
    arm_constraints,
    evaluate_arms,
    full_links,
    grid_search,
    link_grid,
    mission_cases,
    optimise_arm,
    refine_arm,
    refinement_bounds,
)
from warp_spacebot.tadah.config import TadahConfig


def _tiny(**kw):
    base = dict(duration=2.0, dt=0.02, grid_step=0.1, nm_maxfev=0, random_trajectories=2)
    base.update(kw)
    return TadahConfig(**base)


@pytest.fixture(scope="module")
def small():
    """5- and 6-joint grids of the inner-BP mission on the small grid (0.05, 0.15, 0.25 m),
    the ``"max"`` reading (F2 Yoshikawa's) with the table 4.7-sized 0.3-step box."""
    cfg = _tiny(nm_maxfev=12, objective="max", nm_radius=0.3)
    cases = {nm: mission_cases("inner_bp", nm) for nm in (5, 6)}
    grids = {nm: grid_search(nm, cases[nm], cfg) for nm in (5, 6)}
    arms = {nm: refine_arm(grids[nm], cases[nm], cfg) for nm in (5, 6)}
    return cfg, cases, grids, arms


def test_grid_layout_matches_sec_4_4_1():
    """Link 2 fixed at the grid maximum, the rest 0.05-0.3 m; table 4.7's 'Pre' arms on it."""
    cfg = TadahConfig()
    g5, g6 = link_grid(5, cfg), link_grid(6, cfg)
    assert g5.shape == (36, 5) and g6.shape == (216, 6)
    assert np.all(g5[:, 1] == 0.3) and np.all(g6[:, 1] == 0.25)  # table 4.7 'Pre' link 2
    assert np.all(g5[:, [0, -1]] == 0)
    assert set(np.round(g5[:, 2], 6)) == {0.05, 0.1, 0.15, 0.2, 0.25, 0.3}
    # table 4.7's 'Pre' arms are grid points
    for pre in ((0.3, 0.25, 0.05), (0.3, 0.15, 0.05)):
        assert np.any(np.all(np.isclose(g5[:, 1:4], pre), axis=1))
    assert np.any(np.all(np.isclose(g6[:, 1:5], (0.25, 0.15, 0.2, 0.15)), axis=1))


def test_constraints_pr03_dr02():
    """PR_03 (reach < 1 m) and DR_02 (arm < 10 kg) decide feasibility."""
    cfg = TadahConfig()
    assert arm_constraints([0, 0.3, 0.3, 0.3, 0], cfg)["feasible"]
    assert not arm_constraints([0, 0.4, 0.4, 0.3, 0], cfg)["feasible"]  # reach 1.1 m
    heavy = cfg.replace(max_arm_mass=2.0)
    assert not arm_constraints([0, 0.3, 0.3, 0.3, 0], heavy)["feasible"]


def test_grid_is_one_launch(monkeypatch):
    """The whole grid (designs x sub-missions) is one kernel launch."""
    cfg = _tiny()
    cases = mission_cases(cfg.mission, 5)
    calls = []
    real = rollout_mod.tracked_runs

    def counting(designs, *a, **k):
        calls.append(len(designs))
        return real(designs, *a, **k)

    monkeypatch.setattr(rollout_mod, "tracked_runs", counting)
    res = optimise_arm(5, cases, cfg)
    M = len(res.grid_links)
    assert M == 9 and len(cases) == 4
    assert calls == [M * len(cases)]  # one run holding every grid design
    assert res.grid_batch_size == M * len(cases) and res.grid_launches == 1


def test_batched_and_single_evaluations_agree():
    """A design's objectives do not depend on its batch."""
    cfg = _tiny()
    cases = mission_cases(cfg.mission, 5)
    links = link_grid(5, cfg)[[0, 4, 8]]
    batched = evaluate_arms(links, cases, cfg).F
    for i in range(3):
        single = evaluate_arms(links[i : i + 1], cases, cfg).F[0]
        np.testing.assert_allclose(single.numpy(), batched[i].numpy(), rtol=1e-12)


def test_nelder_mead_ends_no_higher_than_its_grid_start_inside_its_box(small):
    """Nelder-Mead starts at the grid optimum, never ends worse and stays in its box."""
    cfg, cases, grids, arms = small
    for res in arms.values():
        assert np.isfinite(res.pre_cost)
        assert res.nm_history[0] == pytest.approx(res.pre_cost, rel=1e-9)  # same normaliser
        assert res.final_cost <= res.pre_cost
        assert res.final_cost == pytest.approx(min(res.nm_history))
        assert 1 < len(res.nm_history) <= cfg.nm_maxfev + 1
        assert res.constraints["feasible"]
        lo, hi = res.nm_bounds.T
        x = res.final_links[1:-1]
        assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
        assert np.allclose(hi - res.pre_links[1:-1], cfg.nm_radius * cfg.grid_step)
    free = refinement_bounds(np.array([0.3, 0.2, 0.05]), cfg.replace(nm_radius=0.0))
    assert np.all(free == [[0.0, cfg.max_reach]] * 3)


def test_interior_optimum_at_default_weights(small):
    """The final arm is off the PR_03 bound, because the refinement is local.

    Not because of the cost: with weights 1 the normalised cost falls with reach over the grid
    (analysis module), so a refinement without the box would walk to PR_03.
    """
    cfg, cases, grids, arms = small
    for nm, res in arms.items():
        assert res.final_links.sum() < cfg.max_reach - 0.05, nm
        assert np.all(res.final_links[1:-1] >= 0)
        slopes = analysis.reach_slopes(grids[nm], cfg.weights)
        assert slopes["cost_slope"] < 0, slopes
        assert slopes["terms"][0] < 0 < slopes["terms"][4]  # -F1 rewards, F5 penalises reach


def test_five_versus_six_joints_under_common_normalisers(small):
    """Under the "max" reading and normalisers common to both grids the 6-joint arm is cheaper.

    Table 4.7's '5 joints cheaper than 6' came with a 6-d.o.f. PID that went erratic (table
    4.8: 309 650 W). Ours tracks both arms to a few mrad, so eq. 4.13 rewards the longer
    6-joint reach.
    """
    cfg, cases, grids, arms = small
    pooled = analysis.pooled_f_max(grids.values())
    assert np.all(pooled >= grids[5].f_max) and np.all(pooled >= grids[6].f_max)
    cost = {
        nm: float(analysis.pooled_cost(arms[nm].final_F, pooled, cfg.weights)[0]) for nm in (5, 6)
    }
    for nm in (5, 6):
        ev = evaluate_arms(arms[nm].final_links[None], cases[nm], cfg)
        assert np.nanmax(ev.joint_error) < 5e-3, nm  # rad: no instability to penalise
        assert np.isfinite(cost[nm])
    assert cost[6] < cost[5], cost
    assert arms[6].final_links.sum() > arms[5].final_links.sum()


def test_w1_band_finds_an_interior_optimum_when_there_is_one():
    """The analysis on a synthetic 1-D grid with a known interior optimum."""
    from warp_spacebot.tadah.arm import GridResult

    l3 = np.linspace(0.05, 0.3, 6)
    links = np.array([[0, 0.3, x, 0.15, 0] for x in l3])
    reach = links.sum(1)
    F = np.zeros((6, 5))
    F[:, 0] = reach
    F[:, 4] = (reach - 0.45) ** 2 + 0.01  # convex penalty: interior minimum for mid w1
    g = GridResult(5, links, F, F[:, None], np.ones(6, bool), np.abs(F).max(0), np.zeros(6))
    band = analysis.w1_interior_band(g, (1, 0, 0, 0, 1), grid_range=(0.05, 0.3))
    assert band["band"] is not None
    lo, hi = band["band"]
    assert 0.01 < lo < hi < 10
    assert analysis.reach_slopes(g, (1, 0, 0, 0, 0))["cost_slope"] < 0
    assert analysis.cost_bound() == (-2.0, 3.0)
    assert analysis.thesis_cost_ratio(424.0) == pytest.approx(424 / 3)


@pytest.fixture(scope="module")
def default_reading():
    """The default reading (F2 as eq. 4.5 prints it) and the unboxed Nelder-Mead."""
    cfg = _tiny(nm_maxfev=200)
    cases = {nm: mission_cases("inner_bp", nm) for nm in (5, 6)}
    grids = {nm: grid_search(nm, cases[nm], cfg) for nm in (5, 6)}
    arms = {nm: refine_arm(grids[nm], cases[nm], cfg) for nm in (5, 6)}
    return cfg, cases, grids, arms


def test_printed_f2_is_exactly_zero_and_drops_out(default_reading):
    cfg, cases, grids, arms = default_reading
    assert cfg.objective == "max_printed_f2" and cfg.nm_radius == 0
    for g in grids.values():
        ok = np.isfinite(g.F).all(1)
        assert np.all(g.F[ok, 1] == 0) and g.f_max[1] == 0
    yoshikawa = evaluate_arms(grids[5].links[:2], cases[5], cfg.replace(objective="max")).F
    assert torch.all(yoshikawa[:, 1] > 0)


def test_unboxed_nelder_mead_ends_at_a_true_minimum(default_reading):
    """No box: Nelder-Mead converges (not out of evaluations) and ends on the PR_03 bound,
    where no feasible step along a link lowers the cost (the minimum is constrained)."""
    cfg, cases, grids, arms = default_reading
    for nm, res in arms.items():
        assert res.nm_message == "Optimization terminated successfully.", nm
        assert res.final_cost < res.pre_cost
        assert res.on_refinement_bound() == [] or all(
            res.final_links[int(name[1:]) - 1] < 1e-6 for name in res.on_refinement_bound()
        )  # only the l >= 0 bound, never a box
        assert res.constraints["feasible"]
        assert res.final_links.sum() > cfg.max_reach - 0.02, nm  # PR_03 is active
        x = res.final_links[1:-1]
        f_max = torch.as_tensor(res.f_max)
        probes = []
        for i in range(len(x)):
            for step in (-0.02, 0.02):
                y = x.copy()
                y[i] = max(0.0, y[i] + step)
                if y.sum() < cfg.max_reach:
                    probes.append(full_links(y))
        ev = evaluate_arms(np.stack(probes), cases[nm], cfg)
        probe_cost = obj.cost(obj.normalise(ev.F, f_max)[0], cfg.weights).numpy()
        assert np.all(probe_cost >= res.final_cost - 1e-6), (nm, probe_cost, res.final_cost)


def test_default_reading_ranks_five_joints_below_six(default_reading):
    """Table 4.7's ranking: with F2 as printed, 5 joints are cheaper under common normalisers
    (with Yoshikawa's F2 the 6-joint arm is, test above)."""
    cfg, cases, grids, arms = default_reading
    pooled = analysis.pooled_f_max(grids.values(), cfg.objective)
    cost = {
        nm: float(analysis.pooled_cost(arms[nm].final_F, pooled, cfg.weights)[0]) for nm in (5, 6)
    }
    assert cost[5] < cost[6], cost
