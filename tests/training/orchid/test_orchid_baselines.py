"""Baselines of sec. 5.2.2 (grid, random, CMA-ES with a PPO or PID inner loop): tiny budgets."""

import dataclasses
import json

import pytest
import torch

from warp_spacebot import cli
from warp_spacebot.envs.registry import get_task
from warp_spacebot.training.orchid import baselines, make_orchid_runner
from warp_spacebot.training.orchid.baselines import (
    FIXED_DESIGN_STD,
    BaselineConfig,
    pid_trial_config,
    run_baseline,
    search_box,
    trial_designs,
)
from warp_spacebot.training.orchid.design_space import design_space_for
from warp_spacebot.training.orchid.pid_policy import evaluate_controller
from warp_spacebot.training.ppo import TINY, PPOConfig

PID_TASK = "CartPoleContinuous-Thesis-v0"


def _cfg(method, **kw):
    kw = {"inner_iterations": 1, **kw}
    return BaselineConfig(
        task="CartPole-Thesis-v0", method=method, ppo=PPOConfig(**TINY), eval_envs=2, **kw
    )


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
    argv = "baselines --task MountainCar-v0 --method random --trials 1 --inner-iterations 1"
    rc = cli.main([*argv.split(), "--out", str(tmp_path / "run"), "--workers", "1",
                   "--backend", "serial"])  # fmt: skip
    assert rc == 0
    run = tmp_path / "run"  # --out is the run folder
    for name in ("report.json", "config.json", "trials.png", "trials/0000.json"):
        assert (run / name).is_file(), name
    out = capsys.readouterr().out
    assert "best design car_mass" in out and "wall (serial, 1 worker(s))" in out


def _without_seconds(trials):
    return [{k: v for k, v in t.items() if k != "seconds"} for t in trials]


@pytest.mark.slow
def test_grid_in_two_processes_matches_serial_and_resumes_after_an_interruption(
    tmp_path, monkeypatch
):
    """A seeded 2 x 2 grid: run serially in one go; run again, interrupted after two trials,
    then resumed in two spawn processes: the same designs, returns and env steps."""
    cfg = _cfg("grid", points=2)
    whole = run_baseline(cfg)
    assert len({t["mean_return"] for t in whole["trials"]}) > 1  # the designs do differ

    real = baselines.run_trial

    def interrupted(cfg, design, index):
        if index == 2:
            raise KeyboardInterrupt  # as Ctrl-C in the middle of the sweep
        return real(cfg, design, index)

    monkeypatch.setattr(baselines, "run_trial", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_baseline(cfg, out_dir=str(tmp_path))
    assert sorted(p.name for p in (tmp_path / "trials").iterdir()) == ["0000.json", "0001.json"]
    monkeypatch.setattr(baselines, "run_trial", real)  # the workers import the real one anyway
    resumed = run_baseline(
        dataclasses.replace(cfg, workers=2, backend="process"), out_dir=str(tmp_path)
    )
    assert resumed["backend"] == "process" and resumed["resumed"] == 2
    assert _without_seconds(resumed["trials"]) == _without_seconds(whole["trials"])
    assert (
        resumed["env_steps"]
        == whole["env_steps"]
        == 4 * 1 * TINY["num_envs"] * TINY["num_steps_per_env"]
    )
    assert resumed["best"]["design"] == whole["best"]["design"]
    assert resumed["wall_seconds"] > 0 and resumed["seconds"] > 0


def test_cmaes_resume_asks_the_same_designs(tmp_path, monkeypatch):
    cfg = _cfg("cmaes", trials=4, popsize=2)
    first = run_baseline(cfg, out_dir=str(tmp_path))
    (tmp_path / "trials" / "0003.json").unlink()  # the last trial of generation 2 "lost"
    calls = []
    real = baselines.run_trial
    monkeypatch.setattr(
        baselines,
        "run_trial",
        lambda cfg, design, index: calls.append(index) or real(cfg, design, index),
    )
    again = run_baseline(cfg, out_dir=str(tmp_path))
    assert calls == [3]
    assert [t["design"] for t in again["trials"]] == [t["design"] for t in first["trials"]]
    designs = {tuple(t["design"].values()) for t in first["trials"]}
    assert len(designs) == 4  # CMA-ES moved between and within generations


def test_cmaes_on_a_one_dimensional_design():
    """MountainCar's one entry: flat returns (every tiny run fails at -200) grow CMA-ES's std
    past cma's default cap, whose rescaling raises in one dimension (regression)."""
    cfg = BaselineConfig(
        task="MountainCar-v0",
        method="cmaes",
        trials=4,
        popsize=4,
        ppo=PPOConfig(**TINY),
        inner_iterations=1,
        eval_envs=2,
    )
    report = run_baseline(cfg, progress=False)
    masses = [t["design"]["car_mass"] for t in report["trials"]]
    assert len(set(masses)) == 4 and all(0.1 <= m <= 10.0 for m in masses)


def test_resume_refuses_the_folder_of_another_search(tmp_path):
    """The folder's config.json (its hash) refuses another search before any trial; the
    stored trials refuse it too where that file is gone (a folder of an older version)."""
    run_baseline(_cfg("random", trials=1), out_dir=str(tmp_path))
    with pytest.raises(ValueError, match=r"another config \(fields baseline\.seed differ\)"):
        run_baseline(_cfg("random", trials=1, seed=1), out_dir=str(tmp_path))
    with pytest.raises(ValueError, match=r"fields baseline\.inner_iterations"):
        run_baseline(_cfg("random", trials=1, inner_iterations=2), out_dir=str(tmp_path))
    run_baseline(_cfg("random", trials=1, workers=1, backend="serial"), out_dir=str(tmp_path))
    (tmp_path / "config.json").unlink()
    with pytest.raises(ValueError, match="belongs to another search"):
        run_baseline(_cfg("random", trials=1, seed=1), out_dir=str(tmp_path))
    (tmp_path / "config.json").unlink()
    with pytest.raises(ValueError, match="with 32 env steps but .* with 64"):
        run_baseline(_cfg("random", trials=1, inner_iterations=2), out_dir=str(tmp_path))


@pytest.mark.parametrize(
    "field, value",
    [("workers", 0), ("backend", "gpu"), ("trials", 0), ("method", "bayes"), ("controller", "lqr")],
)
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ValueError, match=f"BaselineConfig.{field}={value!r}"):
        BaselineConfig(**{field: value})


def test_pid_needs_a_task_with_a_pid_error():
    with pytest.raises(ValueError, match="controller='pid' on task 'MountainCar-v0'.*no PID"):
        BaselineConfig(task="MountainCar-v0", controller="pid")


def _pid_cfg(method="grid", **kw):
    kw = {"inner_iterations": 2, "eval_envs": 4, **kw}
    return BaselineConfig(
        task=PID_TASK, method=method, controller="pid", ppo=PPOConfig(**TINY), **kw
    )


def test_pid_grid_search_holds_each_design_and_scores_it_with_the_integral(tmp_path, monkeypatch):
    """A 2 x 2 PID grid: each trial trains the gains on its grid design, the design never
    moves, and the score is evaluate_controller's on that design with the trained gains."""
    cfg = _pid_cfg(points=2)
    report = run_baseline(cfg, out_dir=str(tmp_path), progress=False)
    assert report["controller"] == "pid"
    grid = trial_designs(cfg)
    names = cfg.resolved_design_space().names
    assert [[t["design"][n] for n in names] for t in report["trials"]] == grid.tolist()
    spec = get_task(PID_TASK)
    returns = set()
    for t in report["trials"]:
        assert t["controller"] == "pid" and t["design_drift"] == 0.0
        assert t["env_steps"] == 2 * TINY["num_envs"] * TINY["num_steps_per_env"]
        # the score: the PID evaluation (error integral) of the trained gains on the design
        runner = make_orchid_runner(pid_trial_config(cfg, list(t["design"].values()), t["index"]))
        actor = runner.get_inference_policy()
        with torch.no_grad():
            actor.gain_mean.copy_(torch.tensor([t["gains"][k] for k in ("k_P", "k_I", "k_D")]))
        env = spec.make_env(num_envs=cfg.eval_envs, seed=cfg.seed + t["index"] + 1, **t["design"])
        assert evaluate_controller(actor, env)["mean_return"] == t["mean_return"]
        returns.add(t["mean_return"])
    assert len(returns) > 1  # the designs do differ
    # a rerun resumes every PID trial
    monkeypatch.setattr(baselines, "run_trial", lambda **k: pytest.fail("trial run again"))
    assert run_baseline(cfg, out_dir=str(tmp_path), progress=False)["resumed"] == 4


def test_pid_trial_trains_the_gains_and_never_moves_the_design():
    cfg = _pid_cfg(points=1)
    (design,) = trial_designs(cfg).tolist()
    ocfg = pid_trial_config(cfg, design, 0)
    assert ocfg.controller == "pid" and ocfg.value_design_coef == ocfg.direct_design_coef == 0
    assert [e.init for e in ocfg.design_space.entries] == design
    runner = make_orchid_runner(ocfg)
    alg = runner.alg
    mean0, log_std0 = (
        alg.design_dist.mean.detach().clone(),
        alg.design_dist.log_std.detach().clone(),
    )
    gains0 = alg.actor.gain_mean.detach().clone()
    runner.learn(num_learning_iterations=3)
    assert torch.equal(alg.design_dist.mean, mean0)
    assert torch.equal(alg.design_dist.log_std, log_std0)
    assert alg.design_dist.design().tolist() == design
    assert len(alg.design_history) == 3
    assert all(
        h["mean"] == design and h["std"] == pytest.approx([FIXED_DESIGN_STD] * 2)
        for h in alg.design_history
    )
    # every env trained on the trial design (to the negligible std)
    rows = alg.env.env.design[:, alg.env.columns].double()
    assert torch.allclose(
        rows, torch.tensor(design, dtype=torch.float64).expand_as(rows), rtol=0, atol=1e-6
    )
    assert not torch.equal(alg.actor.gain_mean.detach(), gains0)  # the gains did learn


@pytest.mark.parametrize("first, second", [("ppo", "pid"), ("pid", "ppo")])
def test_ppo_and_pid_searches_in_one_folder_do_not_mix(tmp_path, first, second):
    cfg = _pid_cfg(points=1, inner_iterations=1, eval_envs=2)
    run_baseline(dataclasses.replace(cfg, controller=first), out_dir=str(tmp_path), progress=False)
    with pytest.raises(ValueError, match=r"fields baseline\.controller.* differ"):
        run_baseline(
            dataclasses.replace(cfg, controller=second), out_dir=str(tmp_path), progress=False
        )
    (tmp_path / "config.json").unlink()  # the stored trials refuse the mix too
    with pytest.raises(
        ValueError,
        match=f"holds a {first} trial .* asks for a {second} trial.*belongs to another search",
    ):
        run_baseline(
            dataclasses.replace(cfg, controller=second), out_dir=str(tmp_path), progress=False
        )


def test_cli_pid_baselines(tmp_path, capsys):
    argv = "baselines --task Pendulum-v1 --controller pid --method random --trials 1"
    rc = cli.main([*argv.split(), "--inner-iterations", "1", "--out", str(tmp_path / "pid"),
                   "--backend", "serial"])  # fmt: skip
    assert rc == 0
    run = tmp_path / "pid"
    trial = json.loads((run / "trials" / "0000.json").read_text())
    assert trial["controller"] == "pid" and set(trial["gains"]) == {"k_P", "k_I", "k_D"}
    assert json.loads((run / "config.json").read_text())["baseline"]["controller"] == "pid"
    assert "random (PID) on Pendulum-v1: 1 trials" in capsys.readouterr().out


def test_bench_orchid_times_the_baselines_at_an_equal_budget(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[3] / "benchmarks" / "bench_orchid.py"
    spec = importlib.util.spec_from_file_location("bench_orchid", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (
        mod.main(
            [
                "--quick",
                "--iterations",
                "2",
                "--trials",
                "2",
                "--workers",
                "1",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    data = json.loads((tmp_path / "orchid.json").read_text())
    assert data["errors"] == [] and data["baselines"]["skipped"] is None
    rows = {r["name"]: r for r in data["baseline_rows"]}
    assert sorted(rows) == ["cmaes_serial", "grid_serial", "random_serial"]  # 1 worker: serial
    budget = data["env_steps"]
    assert budget == 2 * data["num_envs"] * data["num_steps_per_env"]
    # grid: round(sqrt(2)) = 1 point per entry, one trial with the whole budget
    assert (rows["grid_serial"]["trials"], rows["grid_serial"]["inner_iterations"]) == (1, 2)
    assert (rows["random_serial"]["trials"], rows["random_serial"]["inner_iterations"]) == (2, 1)
    for r in rows.values():
        assert r["env_steps"] == budget
        assert r["seconds"] >= r["inner_seconds"] > 0 and r["ratio_to_orchid"] > 0
    # below one iteration per trial the baselines are skipped, not mis-budgeted
    assert (
        mod.main(
            ["--quick", "--iterations", "1", "--trials", "2", "--out", str(tmp_path / "b.json")]
        )
        == 0
    )
    small = json.loads((tmp_path / "b.json").read_text())
    assert (
        small["baseline_rows"] == [] and "below one PPO iteration" in small["baselines"]["skipped"]
    )
