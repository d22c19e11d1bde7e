"""Thesis experiments (sec. 5.2, 6.2): aggregation on synthetic runs, tiny runs through the CLI."""

import json
import os
import shlex

import numpy as np
import pytest

from warp_spacebot import cli
from warp_spacebot.training import experiments as ex

PNG = b"\x89PNG\r\n\x1a\n"


def _is_png(path) -> bool:
    with open(path, "rb") as f:
        return f.read(8) == PNG


def _orchid_result(method, seed, ret, design, seconds, control="ppo", system="cartpole"):
    return {
        "experiment": "orchid",
        "system": system,
        "control": control,
        "method": method,
        "task": "CartPole-Thesis-v0",
        "seed": seed,
        "final_return": ret,
        "design": design,
        "design_std": None if method in ("grid", "random") else {k: 0.1 for k in design},
        "seconds": seconds,
        "env_steps": 1000,
    }


def test_orchid_tables_are_mean_and_std_over_seeds(tmp_path):
    rng = np.random.default_rng(0)
    results, truth = [], {}
    for method in ("orchid-k1", "orchid-k3", "ppo", "grid", "random"):
        rets, masses, secs = rng.normal(500, 50, 3), rng.uniform(0.5, 5, 3), rng.uniform(1, 9, 3)
        truth[method] = (rets, masses, secs)
        for s in range(3):
            results.append(
                _orchid_result(
                    method,
                    s,
                    float(rets[s]),
                    {"cart_mass": float(masses[s]), "pole_length": 1.0},
                    float(secs[s]),
                )
            )
    rep = ex.aggregate_orchid(results)
    cells = {c["method"]: c for c in rep["cells"]}
    assert list(cells) == ["orchid-k1", "orchid-k3", "ppo", "grid", "random"]  # thesis order
    for method, (rets, masses, secs) in truth.items():
        c = cells[method]
        assert c["return"]["mean"] == pytest.approx(rets.mean())
        assert c["return"]["std"] == pytest.approx(rets.std(ddof=1))
        assert c["design"]["cart_mass"]["mean"] == pytest.approx(masses.mean())
        assert c["design"]["cart_mass"]["std"] == pytest.approx(masses.std(ddof=1))
        assert c["design"]["pole_length"]["std"] == 0.0
        assert c["seconds"]["mean"] == pytest.approx(secs.mean())
    assert set(rep["table_5_1"]["cartpole"]) == {"orchid-k1", "orchid-k3"}
    md = ex.orchid_markdown(rep)
    for label in ("ORCHID", "ORCHID k=3", "PPO (initial design)", "Grid Search", "RS"):
        assert (
            sum(line.startswith(f"| Cart Pole | PPO | {label} |") for line in md.splitlines()) == 1
        )
    row = next(line for line in md.splitlines() if line.startswith("| Cart Pole | PPO | RS |"))
    assert f"{truth['random'][0].mean():.1f} +- {truth['random'][0].std(ddof=1):.1f}" in row
    # table 5.3 marks the smallest design spread in bold
    stds = {m: truth[m][1].std(ddof=1) for m in ("orchid-k1", "random")}
    best = min(stds, key=stds.get)
    t53 = next(line for line in md.splitlines() if line.startswith("| cart_mass |"))
    assert f"**{stds[best]:.3g}**" in t53
    paths = ex.plot_orchid(rep, str(tmp_path))
    assert sorted(os.path.basename(p) for p in paths) == [
        "fig_5_4_horizons.png",
        "fig_5_5_methods.png",
        "final_designs.png",
    ]
    assert all(_is_png(p) for p in paths)


def test_orchid_plan_runs_the_baselines_with_the_pid_controller_too(tmp_path):
    """Sec. 5.2.2: "the same baselines are used for the PPO and PID control options", at the
    same budget, where ORCHID-PID runs (not on Mountain Car)."""
    cfg = ex.orchid_experiment_config("quick")
    jobs, _ = ex.plan_orchid(cfg, str(tmp_path))
    base = {j.key: j.kwargs for j in jobs if j.fn.endswith(":baseline_job")}
    for system in ("cartpole", "pendulum"):
        for method in ("grid", "random", "cmaes"):
            for seed in range(cfg.seeds):
                pid = base[f"{system}.pid.{method}.s{seed}"]
                ppo = base[f"{system}.ppo.{method}.s{seed}"]
                assert pid["control"] == "pid" and pid["method"] == method
                assert pid["task"] == ex.ORCHID_SYSTEMS[system][1]["pid"]
                for k in ("inner_iterations", "trials", "points", "eval_envs", "seed"):
                    assert pid[k] == ppo[k], k
    assert not any(k.startswith("mountaincar.pid.") for k in base)
    assert base["cartpole.pid.grid.s0"]["task"] == "CartPoleContinuous-Thesis-v0"


def test_orchid_aggregation_puts_the_pid_baselines_in_the_pid_rows(tmp_path):
    results = []
    for control, offset in (("ppo", 0.0), ("pid", 1000.0)):
        for i, method in enumerate(("orchid-k1", "grid", "random", "cmaes")):
            for s in range(2):
                design = {"cart_mass": 1.0 + i + s * (i + 1), "pole_length": 2.0}
                results.append(
                    _orchid_result(
                        method,
                        s,
                        offset + 10 * i + s,
                        design,
                        100 * (i + 1) + offset + s,
                        control=control,
                    )
                )
    rep = ex.aggregate_orchid(results)
    pid = {c["method"]: c for c in rep["cells"] if c["control"] == "pid"}
    assert list(pid) == ["orchid-k1", "grid", "random", "cmaes"]
    for i, method in enumerate(("orchid-k1", "grid", "random", "cmaes")):
        assert pid[method]["return"]["values"] == [1000.0 + 10 * i, 1001.0 + 10 * i]
    md = ex.orchid_markdown(rep).splitlines()
    assert "| Cart Pole | PID | Grid Search | 1010.5 +- 0.7 |" in "\n".join(md)
    assert "| Cart Pole | PPO | Grid Search | 10.5 +- 0.7 |" in "\n".join(md)
    # table 5.2: the PID row has every baseline's time (the seeds' mean), no PPO-alone
    t52 = next(
        ln for ln in md if ln.startswith("| Cart Pole | PID |") and "s |" in ln and "+-" not in ln
    )
    assert t52 == "| Cart Pole | PID | 1200.5 s | 1400.5 s | 1300.5 s | 1100.5 s | n/a |"
    # table 5.3: a PID block with ORCHID, RS and CMA-ES columns, the smallest spread in bold
    at = md.index("### Cart Pole, PID")
    assert md[at + 2] == ("| entry | ORCHID | RS | CMA-ES | std: ORCHID | std: RS | std: CMA-ES |")
    assert md[at + 4] == "| cart_mass | 1.5 | 4.5 | 6 | **0.707** | *2.12* | 2.83 |"
    paths = ex.plot_orchid(rep, str(tmp_path))
    assert all(_is_png(p) for p in paths)


def _harl_result(setting, table, algo, seed, ret, expert=None, one_d=True):
    r = {
        "experiment": "harl",
        "setting": setting,
        "label": setting,
        "table": table,
        "algo": algo,
        "seed": seed,
        "task": "CartPoleSameMaterial-Thesis-v0",
        "mean_return": ret,
        "returns": [ret],
        "expert_mean_return": expert,
        "sweep": None,
        "history": [],
        "seconds": 1.0,
        "env_steps": 10,
    }
    if one_d:
        v = [0.25, 5.0, 15.0]
        r["sweep"] = {"v": v, "range": [0.5, 10.0], algo: [ret - 1, ret, ret + 1]}
        if expert is not None:
            r["sweep"]["expert"] = [expert] * 3
        if algo == "harl-a":
            r["history"] = [
                {"update": o, "density": {"v": v, "p": [0.1 * o, 0.2, 0.1]}} for o in range(3)
            ]
    return r


def test_harl_tables_are_mean_and_std_over_seeds(tmp_path):
    rets = {
        "ppo": [100.0, 140.0, 120.0],
        "harl": [600.0, 650.0, 700.0],
        "harl-a": [640.0, 660.0, 650.0],
    }
    results = [
        _harl_result(
            "cartpole-pole",
            "morphology",
            a,
            s,
            v[s],
            expert=400.0 if a.startswith("harl") else None,
        )
        for a, v in rets.items()
        for s in range(3)
    ]
    results += [
        _harl_result(
            "cartpole-failure", "failure", "harl", s, 300.0 + 10 * s, expert=250.0, one_d=False
        )
        for s in range(2)
    ]
    rep = ex.aggregate_harl(results)
    for a, v in rets.items():
        cell = rep["cells"]["cartpole-pole"][a]
        assert cell["mean"] == pytest.approx(np.mean(v))
        assert cell["std"] == pytest.approx(np.std(v, ddof=1))
    assert rep["expert"]["cartpole-pole"]["mean"] == 400.0
    assert rep["cells"]["cartpole-failure"]["harl"]["std"] == pytest.approx(
        np.std([300, 310], ddof=1)
    )
    assert set(rep["tables"]) == {"table_6_2", "table_6_3", "table_6_4"}
    md = ex.harl_markdown(rep)
    lines = md.splitlines()
    t62 = lines.index("## Table 6.2: HARL against the baselines (uniform morphology)")
    row = lines[t62 + 4]
    assert row == "| cartpole-pole | 120.0 +- 20.0 | n/a | 650.0 +- 50.0 | 400.0 +- 0.0 |"
    every = [ln for ln in lines if ln.startswith("| cartpole-pole | ")]
    assert len(every) == 2 + 3  # tables 6.2 and 6.3, then one row per algo
    paths = ex.plot_harl(results, str(tmp_path))
    assert sorted(os.path.basename(p) for p in paths) == [
        "fig_6_4_6_5_cartpole-pole.png",
        "fig_6_6_cartpole-pole.png",
    ]
    assert all(_is_png(p) for p in paths)


def test_table_6_5_reports_success_rates_beside_returns():
    """The space-robot settings carry test-set success rates (the expert's once per seed); the
    report gives them as a second table 6.5; settings without them get none."""
    ok = {"ppo": [0.0, 0.1, 0.2], "harl-a": [0.5, 0.7, 0.6]}
    results = []
    for a, v in ok.items():
        for s in range(3):
            r = _harl_result("space-inner-bp-relocate", "space", a, s, -10.0 + s, one_d=False)
            r.update(success_rate=v[s], expert_success_rate=0.25 + 0.25 * s if a != "ppo" else None)
            r["expert_mean_return"] = -5.0 if a != "ppo" else None
            results.append(r)
    results.append(_harl_result("cartpole-pole", "morphology", "ppo", 0, 100.0, one_d=False))
    rep = ex.aggregate_harl(results)
    assert set(rep["success"]) == {"space-inner-bp-relocate"}
    cell = rep["success"]["space-inner-bp-relocate"]["harl-a"]
    assert cell["mean"] == pytest.approx(0.6) and cell["std"] == pytest.approx(0.1)
    assert rep["expert_success"]["space-inner-bp-relocate"]["values"] == [0.25, 0.5, 0.75]
    lines = ex.harl_markdown(rep).splitlines()
    i = lines.index("Success rate on the same test morphologies (mean +- sample std over seeds):")
    assert lines[i + 4] == (
        "| space-inner-bp-relocate | 0.10 +- 0.10 | n/a | n/a | n/a | 0.60 +- 0.10 | 0.50 +- 0.25 |"
    )


def test_table_6_5_rows_follow_the_mission_order():
    """Table 6.5's rows go mission by mission in sub-mission order (relocate, grasp,
    relocate-payload, fine manipulation), not alphabetically."""
    subs = ("fine-manipulation", "relocate", "relocate-payload", "grasp")
    results = [
        _harl_result(f"space-{m}-{sub}", "space", "ppo", 0, -1.0, one_d=False)
        for m in ("outer-bp", "inner-bp")
        for sub in subs
    ]
    rows = ex.aggregate_harl(results)["tables"]["table_6_5"]["rows"]
    order = ("relocate", "grasp", "relocate-payload", "fine-manipulation")
    assert rows == [f"space-{m}-{sub}" for m in ("inner-bp", "outer-bp") for sub in order]


def test_only_selects_by_id_part_or_pattern():
    ids = ex.orchid_settings()
    assert ex.select(ids, None) == ids
    assert ex.select(ids, ["pendulum.pid.orchid-k1"]) == ["pendulum.pid.orchid-k1"]
    assert ex.select(ids, ["pid"]) == [
        f"{s}.pid.{m}"
        for s in ("cartpole", "pendulum")
        for m in ("orchid-k1", "grid", "random", "cmaes")
    ]
    assert ex.select(ids, ["mountaincar.*.orchid-k*"]) == [
        f"mountaincar.ppo.orchid-k{k}" for k in (1, 3, 5, 10)
    ]
    with pytest.raises(ValueError, match="selects nothing"):
        ex.select(ids, ["acrobot"])
    harl_ids = [
        "cartpole-pole.harl",
        "cartpole-pole.harl-a",
        "cartpole-2d.harl",
        "bipedal-whole-A.ppo",
    ]
    assert ex.select(harl_ids, ["harl"]) == ["cartpole-pole.harl", "cartpole-2d.harl"]
    assert ex.select(harl_ids, ["cartpole"]) == harl_ids[:3]  # a setting-name prefix
    assert ex.select(harl_ids, ["cartpole-pole.harl-a", "bipedal"]) == harl_ids[1::2]
    assert ex.select(harl_ids, ["cartpole-pole.harl"]) == ["cartpole-pole.harl"]


def test_orchid_starts_are_the_grid_designs():
    # grid_designs 4 in 2-D: 2 interior points per entry of [0.1, 20]: 5.075 and 15.025
    starts = [ex._start_design("CartPole-Thesis-v0", "grid", s, 4) for s in range(5)]
    assert starts[0] == pytest.approx({"cart_mass": 5.075, "pole_length": 5.075})
    assert starts[1] == pytest.approx({"cart_mass": 5.075, "pole_length": 15.025})
    assert starts[4] == starts[0]  # seed 4 wraps around the 4 grid designs
    assert ex._start_design("MountainCarContinuous-v0", "init", 3, 4) == {"car_mass": 1.0}


def test_jobs_name_the_package_that_re_exports_them(tmp_path):
    """``Job.fn`` names ``warp_spacebot.training.experiments`` (not the module that defines the
    job): experiment folders keep naming the same functions, and a job runs the package's."""
    orchid, _ = ex.plan_orchid(ex.orchid_experiment_config("quick", tiny=True), str(tmp_path))
    experts, runs, _ = ex.plan_harl(ex.harl_experiment_config("quick", tiny=True), str(tmp_path))
    assert orchid and experts and runs
    for job in [*orchid, *experts, *runs]:
        module, name = job.fn.split(":")
        assert module == ex.__name__ and callable(getattr(ex, name)), job.fn


def _mtimes(folder):
    return {p: os.stat(os.path.join(folder, p)).st_mtime_ns for p in sorted(os.listdir(folder))}


def _forbid(monkeypatch, *names):
    def fail(**kwargs):
        raise AssertionError("a finished job was run again")

    for n in names:
        monkeypatch.setattr(ex, n, fail)


def test_cli_tiny_orchid_experiment_writes_report_and_resumes(tmp_path, monkeypatch, capsys):
    out = tmp_path / "orchid"
    argv = [
        "experiment",
        "orchid",
        "--tiny",
        "--seeds",
        "2",
        "--backend",
        "serial",
        "--only",
        "pendulum.ppo.orchid-k1,pendulum.ppo.ppo",
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 0
    jobs = out / "jobs"
    assert sorted(os.listdir(jobs)) == [
        f"pendulum.ppo.{m}.s{s}.json" for m in ("orchid-k1", "ppo") for s in (0, 1)
    ]
    runs = [json.loads((jobs / f).read_text()) for f in sorted(os.listdir(jobs))]
    for r in runs:  # each run has its own folder with its config and checkpoints
        assert (out / "runs" / r["run"] / "config.json").is_file()
    assert (out / "runs" / "pendulum.ppo.orchid-k1.s0" / "model_1.pt").is_file()
    # tiny grid = 1 design per entry: the centre of [0.05, 20] x [0.1, 40]
    assert runs[0]["initial_design"] == pytest.approx({"mass": 10.025, "length": 20.05})
    report = json.loads((out / "report.json").read_text())
    assert report["runs"] == 4 and not report["failures"]
    assert report["provenance"]["command"] == shlex.join(["spacebot", *argv])
    assert "Command: `spacebot experiment orchid" in (out / "report.md").read_text()
    cell = next(c for c in report["cells"] if c["method"] == "orchid-k1")
    assert cell["return"]["mean"] == pytest.approx(
        np.mean([r["final_return"] for r in runs if r["method"] == "orchid-k1"])
    )
    assert "| Pendulum | PPO | ORCHID |" in (out / "report.md").read_text()
    assert all(_is_png(out / f) for f in ("fig_5_5_methods.png", "final_designs.png"))
    before = _mtimes(jobs)
    _forbid(monkeypatch, "orchid_job", "ppo_job")
    assert cli.main(argv) == 0  # resumes: every job file is reused
    assert _mtimes(jobs) == before
    capsys.readouterr()
    assert cli.main(argv[:2] + argv[3:]) == 2  # another budget, same folder
    assert "use another --out" in capsys.readouterr().err
    assert _mtimes(jobs) == before


def test_cli_tiny_orchid_experiment_runs_a_pid_baseline(tmp_path):
    out = tmp_path / "orchid"
    argv = [
        "experiment",
        "orchid",
        "--tiny",
        "--seeds",
        "1",
        "--backend",
        "serial",
        "--only",
        "pendulum.pid.grid,pendulum.pid.orchid-k1",
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 0
    job = json.loads((out / "jobs" / "pendulum.pid.grid.s0.json").read_text())
    assert (job["control"], job["method"], job["task"]) == ("pid", "grid", "Pendulum-v1")
    (trial,) = job["trials"]  # tiny: one grid design, the centre of the search box
    assert trial["design"] == pytest.approx({"mass": 10.025, "length": 20.05})
    assert set(trial["gains"]) == {"k_P", "k_I", "k_D"}
    stored = json.loads(
        (out / "runs" / "pendulum.pid.grid.s0" / "trials" / "0000.json").read_text()
    )
    assert stored["controller"] == "pid" and stored["design_drift"] == 0.0
    assert job["final_return"] == stored["mean_return"]
    report = json.loads((out / "report.json").read_text())
    assert not report["failures"]
    assert {(c["control"], c["method"]) for c in report["cells"]} == {
        ("pid", "grid"),
        ("pid", "orchid-k1"),
    }
    md = (out / "report.md").read_text()
    assert "| Pendulum | PID | Grid Search |" in md and "| Pendulum | PID | ORCHID |" in md


def test_cli_tiny_harl_experiment_writes_report_and_resumes(tmp_path, monkeypatch):
    out = tmp_path / "harl"
    argv = [
        "experiment",
        "harl",
        "--tiny",
        "--seeds",
        "2",
        "--backend",
        "serial",
        "--only",
        "cartpole-pole.harl,cartpole-pole.ppo",
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 0
    jobs = out / "jobs"
    names = sorted(os.listdir(jobs))
    experts = [n for n in names if n.startswith("expert.")]
    assert len(experts) == 1  # one frozen expert shared by both harl seeds
    assert [n for n in names if not n.startswith("expert.")] == [
        f"cartpole-pole.{a}.s{s}.json" for a in ("harl", "ppo") for s in (0, 1)
    ]
    runs = {n: json.loads((jobs / n).read_text()) for n in names if n not in experts}
    # both harl runs load that expert: its score on the (seeded) test set is the same
    ex_scores = {r["expert_mean_return"] for r in runs.values() if r["algo"] == "harl"}
    assert len(ex_scores) == 1
    report = json.loads((out / "report.json").read_text())
    assert report["runs"] == 4 and not report["failures"]
    assert report["cells"]["cartpole-pole"]["harl"]["mean"] == pytest.approx(
        np.mean([r["mean_return"] for r in runs.values() if r["algo"] == "harl"])
    )
    assert report["expert"]["cartpole-pole"]["mean"] == pytest.approx(ex_scores.pop())
    md = (out / "report.md").read_text()
    assert "| Cart Pole / Pole / C |" in md
    # the report names what produced it: the command as run, a commit, the machine
    prov = report["provenance"]
    assert prov["command"] == shlex.join(["spacebot", *argv]) and report["wall_seconds"] > 0
    assert f"Command: `{prov['command']}` at commit `{prov['commit']}`" in md
    assert _is_png(out / "fig_6_4_6_5_cartpole-pole.png")
    before = _mtimes(jobs)
    _forbid(monkeypatch, "harl_job", "expert_job")
    assert cli.main(argv) == 0
    assert _mtimes(jobs) == before


def test_thesis_budgets_are_sections_5_1_6_and_6_2_2():
    from warp_spacebot.training.orchid import orchid_config

    o = ex.orchid_experiment_config("thesis")
    assert (o.seeds, o.baseline_trials, o.iterations) == (10, 20, None)
    ppo = orchid_config("Pendulum-v1", "thesis").ppo
    assert ppo.max_iterations * ppo.num_envs * ppo.num_steps_per_env == 10_000_000  # o x p
    assert o.baseline_inner_iterations * ppo.num_envs * ppo.num_steps_per_env == 1_000_000
    assert ex.harl_experiment_config("thesis").seeds == 3
    assert ex.orchid_experiment_config("quick", seeds=5).seeds == 5
    with pytest.raises(ValueError, match="starts"):
        ex.orchid_experiment_config("quick", starts="random")
