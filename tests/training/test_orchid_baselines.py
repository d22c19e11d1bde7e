"""Baselines of sec. 5.2.2 (grid, random, CMA-ES with a PPO inner loop): tiny budgets."""

import json

import pytest
import torch

from warp_spacebot import cli
from warp_spacebot.training import baselines
from warp_spacebot.training.baselines import BaselineConfig, run_baseline, search_box
from warp_spacebot.training.design_space import design_space_for
from warp_spacebot.training.ppo import TINY, PPOConfig



def _cfg(method, **kw):
    return BaselineConfig(task="CartPole-Thesis-v0", method=method, ppo=PPOConfig(**TINY),
                          inner_iterations=1, eval_envs=2, **kw)


def test_search_box_caps_unbounded_entries():
    low, high = search_box(design_space_for("Pendulum-v1"), 40.0)
    assert low.tolist() == [0.05, 0.1] and high.tolist() == [20.0, 40.0]


def test_random_search_trains_each_design_and_resumes(tmp_path, monkeypatch):
    report = run_baseline(_cfg("random", trials=2), out_dir=str(tmp_path))
    designs = [t["design"] for t in report["trials"]]
    assert len(designs) == 2 and designs[0] != designs[1]
    for d in designs:
        assert 0.1 < d["cart_mass"] < 20.0 and 0.1 < d["pole_length"] < 20.0
    assert report["best"]["mean_return"] == max(t["mean_return"] for t in report["trials"])
    assert json.loads((tmp_path / "report.json").read_text())["method"] == "random"

    def fail(*a, **k):
        raise AssertionError("a finished trial was run again")

    monkeypatch.setattr(baselines, "run_trial", fail)
    again = run_baseline(_cfg("random", trials=2), out_dir=str(tmp_path))
    assert [t["design"] for t in again["trials"]] == designs


def test_grid_and_cmaes_visit_the_expected_designs():
    grid = run_baseline(_cfg("grid", points=1))
    (only,) = grid["trials"]
    assert only["design"] == pytest.approx({"cart_mass": 10.05, "pole_length": 10.05})
    es = run_baseline(_cfg("cmaes", trials=3, popsize=2))
    assert len(es["trials"]) == 3
    assert all(0.1 <= t["design"]["pole_length"] <= 20.0 for t in es["trials"])


def test_cli_baselines(tmp_path, capsys):
    rc = cli.main(["baselines", "--task", "MountainCar-v0", "--method", "random", "--trials",
                   "1", "--inner-iterations", "1", "--out", str(tmp_path)])
    assert rc == 0
    assert (tmp_path / "MountainCar-v0_random_s0" / "report.json").is_file()
    assert "best design car_mass" in capsys.readouterr().out
