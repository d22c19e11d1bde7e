"""Ta-DAH arm stage: grid layout, one batched simulation for the whole grid, Nelder-Mead."""

import numpy as np
import pytest

from warp_spacebot.tadah import arm as arm_mod
from warp_spacebot.tadah.arm import (
    arm_constraints,
    evaluate_arms,
    link_grid,
    mission_cases,
    optimise_arm,
)
from warp_spacebot.tadah.config import TadahConfig


def _tiny(**kw):
    base = dict(duration=2.0, dt=0.02, grid_step=0.1, nm_maxfev=0, random_trajectories=2)
    base.update(kw)
    return TadahConfig(**base)


def test_grid_layout_matches_sec_4_4_1():
    cfg = TadahConfig()
    g5, g6 = link_grid(5, cfg), link_grid(6, cfg)
    assert g5.shape == (25, 5) and g6.shape == (125, 6)
    assert np.all(g5[:, 1] == 0.3) and np.all(g6[:, 1] == 0.25)  # table 4.7 'Pre' link 2
    assert np.all(g5[:, [0, -1]] == 0)
    assert set(np.round(g5[:, 2], 6)) == {0.1, 0.15, 0.2, 0.25, 0.3}


def test_constraints_pr03_dr02():
    cfg = TadahConfig()
    assert arm_constraints([0, 0.3, 0.3, 0.3, 0], cfg)["feasible"]
    assert not arm_constraints([0, 0.4, 0.4, 0.3, 0], cfg)["feasible"]  # reach 1.1 m
    heavy = cfg.replace(max_arm_mass=2.0)
    assert not arm_constraints([0, 0.3, 0.3, 0.3, 0], heavy)["feasible"]


def test_grid_is_one_batched_simulation(monkeypatch):
    cfg = _tiny()
    cases = mission_cases(cfg.mission, 5, cfg.duration, cfg.dt)
    calls = []
    real = arm_mod.track

    def counting(sim, *a, **k):
        calls.append(sim.num_envs)
        return real(sim, *a, **k)

    monkeypatch.setattr(arm_mod, "track", counting)
    res = optimise_arm(5, cases, cfg)
    M = len(res.grid_links)
    assert M == 9 and len(cases) == 4
    assert calls == [M * len(cases)]  # one tracked run holding every grid design
    assert res.grid_batch_size == M * len(cases)
    T = round(cfg.duration / cfg.dt)
    assert res.grid_launches == 5 * T + 2  # launches per step do not grow with the grid


def test_batched_and_single_evaluations_agree():
    cfg = _tiny()
    cases = mission_cases(cfg.mission, 5, cfg.duration, cfg.dt)
    links = link_grid(5, cfg)[[0, 4, 8]]
    batched = evaluate_arms(links, cases, cfg).F
    for i in range(3):
        single = evaluate_arms(links[i:i + 1], cases, cfg).F[0]
        np.testing.assert_allclose(single.numpy(), batched[i].numpy(), rtol=1e-12)


def test_nelder_mead_ends_no_higher_than_its_grid_start():
    cfg = _tiny(nm_maxfev=8)
    cases = mission_cases(cfg.mission, 5, cfg.duration, cfg.dt)
    res = optimise_arm(5, cases, cfg)
    assert np.isfinite(res.pre_cost)
    assert res.nm_history[0] == pytest.approx(res.pre_cost, rel=1e-9)  # same normaliser
    assert res.final_cost <= res.pre_cost
    assert res.final_cost == pytest.approx(min(res.nm_history))
    assert 1 < len(res.nm_history) <= cfg.nm_maxfev + 1
    assert res.constraints["feasible"]
