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


def _tiny_experiment(kind: str, seeds: int, only: str, out) -> list[str]:
    """``spacebot experiment <kind> --tiny`` argv: ``seeds`` seeds, serial, ``--only`` into
    ``out``."""
    argv = ["experiment", kind, "--tiny", "--seeds", str(seeds), "--backend", "serial"]
    return [*argv, "--only", only, "--out", str(out)]


def test_cli_tiny_orchid_experiment_writes_report_and_resumes(tmp_path, monkeypatch, capsys):
    out = tmp_path / "orchid"
    argv = _tiny_experiment("orchid", 2, "pendulum.ppo.orchid-k1,pendulum.ppo.ppo", out)
    assert cli.main(argv) == 0
    jobs = out / "jobs"
    assert sorted(os.listdir(jobs)) == [
        f"pendulum.ppo.{m}.s{s}.json" for m in ("orchid-k1", "ppo") for s in (0, 1)
    ]
    runs = [json.loads((jobs / f).read_text()) for f in sorted(os.listdir(jobs))]
    for r in runs:  # each run has its own folder with its config and checkpoints
        assert (out / "runs" / r["run"] / "config.json").is_file()
    assert (out / "runs" / "pendulum.ppo.orchid-k1.s0" / "model_1.pt").is_file()
    # Halton starts: seed 0 at (1/2, 1/3), seed 1 at (1/4, 2/3) of [0.05, 20] x [0.1, 40]
    assert runs[0]["initial_design"] == pytest.approx({"mass": 10.025, "length": 13.4})
    assert runs[1]["initial_design"] == pytest.approx({"mass": 5.0375, "length": 26.7})
    for r in runs:  # the learning curve: one point per iteration (tiny: no episode finished)
        assert len(r["curve"]) == 2 and all(v is None or isinstance(v, float) for v in r["curve"])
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
    argv = _tiny_experiment("orchid", 1, "pendulum.pid.grid,pendulum.pid.orchid-k1", out)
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
    argv = _tiny_experiment("harl", 2, "cartpole-pole.harl,cartpole-pole.ppo", out)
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


# ---------------------------------------------------------------------------------------------
# Issue 28 item 3: comparisons that can separate methods
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("preset,iterations", [("quick", None), ("quick", 60), ("thesis", None)])
def test_baselines_get_twice_orchids_env_steps_in_20_trials(preset, iterations):
    """Table 5.2's rule: a random / CMA-ES search gets 20 trials and 2 x one ORCHID run's env
    steps (thesis: 20 x 1e6 against 4000 x 2500), whatever the preset's ORCHID budget."""
    from warp_spacebot.training.experiments.orchid_config import BASELINE_STEP_RATIO
    from warp_spacebot.training.orchid import orchid_config

    extra = {} if iterations is None else {"iterations": iterations}
    cfg = ex.orchid_experiment_config(preset, **extra)
    ppo = orchid_config("Pendulum-v1", preset).ppo
    orchid_steps = (cfg.iterations or ppo.max_iterations) * ppo.num_envs * ppo.num_steps_per_env
    search = cfg.baseline_trials * cfg.baseline_inner_iterations * ppo.num_envs
    search *= ppo.num_steps_per_env
    assert cfg.baseline_trials == 20 and BASELINE_STEP_RATIO == 2
    assert search == 2 * orchid_steps
    jobs, _ = ex.plan_orchid(cfg, "unused", ["pendulum.ppo.random"])
    assert jobs[0].kwargs["trials"] == 20
    assert jobs[0].kwargs["inner_iterations"] == cfg.baseline_inner_iterations
    # an explicit trial count keeps the ratio; tiny keeps its seconds-long budget
    assert ex.orchid_experiment_config("quick", baseline_trials=10).baseline_inner_iterations == 6
    assert ex.orchid_experiment_config("quick", tiny=True).baseline_trials == 2


def test_halton_starts_differ_in_every_entry_and_keep_earlier_seeds():
    from warp_spacebot.training.orchid.baselines import search_box
    from warp_spacebot.training.orchid.design_space import design_space_for

    for task in ("CartPole-Thesis-v0", "Pendulum-v1", "MountainCarContinuous-v0"):
        starts = [ex._start_design(task, "halton", s, 4) for s in range(10)]
        low, high = search_box(design_space_for(task), 40.0)
        for i, a in enumerate(starts):
            assert all(lo < v < hi for v, lo, hi in zip(a.values(), low, high)), (task, a)
            for b in starts[i + 1 :]:
                assert all(a[n] != pytest.approx(b[n]) for n in a), (task, a, b)
    # the default, and the planned jobs use it: seed 1's start does not depend on --seeds
    assert ex.orchid_experiment_config("quick").starts == "halton"
    plans = [
        ex.plan_orchid(
            ex.orchid_experiment_config("quick", seeds=n), "u", ["cartpole.ppo.orchid-k1"]
        )
        for n in (2, 5)
    ]
    s1 = [next(j.kwargs["start"] for j in jobs if j.key.endswith(".s1")) for jobs, _ in plans]
    assert s1[0] == s1[1] == ex._start_design("CartPole-Thesis-v0", "halton", 1, 4)
    # the grid starts of the thesis's wording share an entry between seeds 0 and 1 in 2-D
    g0, g1 = (ex._start_design("CartPole-Thesis-v0", "grid", s, 4) for s in (0, 1))
    assert g0["cart_mass"] == g1["cart_mass"]


def _moving_results(finals_from_starts):
    """Two ORCHID cells from the same Halton starts: ``orchid-k1``'s finals are
    ``finals_from_starts(start)``, ``orchid-k3``'s are the starts (the design did not move)."""
    out = []
    for s in range(4):
        start = ex._start_design("CartPole-Thesis-v0", "halton", s, 4)
        for method, final in (("orchid-k1", finals_from_starts(start)), ("orchid-k3", start)):
            r = _orchid_result(method, s, 100.0, final, 1.0)
            out.append({**r, "initial_design": start})
    return out


def test_agreement_compares_the_spread_of_finals_to_the_spread_of_starts():
    from warp_spacebot.training.experiments.orchid_report import spread_ratio

    # k1 moves each start 90 % of the way to (3, 2): the spread shrinks to a tenth
    def converge(d):
        return {
            "cart_mass": 3 + 0.1 * (d["cart_mass"] - 3),
            "pole_length": 2 + 0.1 * (d["pole_length"] - 2),
        }

    results = _moving_results(converge)
    rep = ex.aggregate_orchid(results)
    cells = {c["method"]: c for c in rep["cells"]}
    for name in ("cart_mass", "pole_length"):
        k1, k3 = cells["orchid-k1"]["spread"][name], cells["orchid-k3"]["spread"][name]
        assert k1["ratio"] == pytest.approx(0.1) and k3["ratio"] == pytest.approx(1.0)
        starts = [r["initial_design"][name] for r in results if r["method"] == "orchid-k1"]
        assert k1["start_std"] == pytest.approx(np.std(starts, ddof=1))
    md = ex.orchid_markdown(rep)
    assert "### Agreement across seeds from different starts" in md
    row = next(
        ln for ln in md.splitlines() if ln.startswith("| Cart Pole | PPO | ORCHID | cart_mass")
    )
    assert row.endswith("| 0.1 |")
    # the same start for every seed (or one run): no ratio, no row
    same = [{**r, "initial_design": {"cart_mass": 1.0, "pole_length": 1.0}} for r in results]
    assert spread_ratio(same, "cart_mass")["ratio"] is None
    assert spread_ratio(results[:1], "cart_mass")["ratio"] is None


def test_learning_curve_reads_the_runs_tensorboard_files_later_entry_first(tmp_path):
    """A resumed run logs its redone iterations again, in a second file: the later entry
    counts; an iteration without an entry is None."""
    from torch.utils.tensorboard import SummaryWriter

    from warp_spacebot.training.experiments.orchid_jobs import _learning_curve

    for i, points in enumerate(([(0, 1.0), (1, 2.0), (2, 3.0)], [(2, 30.0), (3, 4.0)])):
        w = SummaryWriter(log_dir=str(tmp_path), filename_suffix=f".{i}")
        for step, v in points:
            w.add_scalar("Train/mean_reward", v, step, walltime=100.0 * i + step)
            w.add_scalar("Loss/value", -v, step, walltime=100.0 * i + step)
        w.close()
    assert _learning_curve(str(tmp_path), 6) == [1.0, 2.0, 30.0, 4.0, None, None]
    assert _learning_curve(str(tmp_path / "none"), 2) == [None, None]


def test_learning_speed_is_env_steps_to_threshold_and_curve_mean():
    from warp_spacebot.training.experiments.orchid_config import RETURN_THRESHOLDS
    from warp_spacebot.training.experiments.orchid_report import curve_mean, steps_to_threshold

    thr = RETURN_THRESHOLDS["cartpole"]
    assert steps_to_threshold([None, 10.0, thr, 1000.0], 4000, thr) == 3000  # 3rd of 4 points
    assert steps_to_threshold([10.0, 20.0], 4000, thr) is None
    assert steps_to_threshold([], 4000, thr) is None
    assert curve_mean([None, 1.0, 3.0]) == 2.0 and curve_mean(None) is None
    # two methods that both saturate at 1000 by the end: the fast one reaches it sooner
    fast, slow = [500.0, 1000.0, 1000.0, 1000.0], [0.0, 100.0, 300.0, 1000.0]
    results = [
        {**_orchid_result(m, s, 1000.0, {"cart_mass": 1.0, "pole_length": 1.0}, 1.0), "curve": c}
        for m, c in (("orchid-k1", fast), ("ppo", slow))
        for s in range(2)
    ]
    results.append(_orchid_result("grid", 0, 1000.0, {"cart_mass": 1.0, "pole_length": 1.0}, 1.0))
    cells = {c["method"]: c for c in ex.aggregate_orchid(results)["cells"]}
    assert cells["orchid-k1"]["return"]["mean"] == cells["ppo"]["return"]["mean"] == 1000.0
    assert cells["orchid-k1"]["steps_to_threshold"]["mean"] == 250  # 1000 steps / 4 points
    assert cells["ppo"]["steps_to_threshold"]["mean"] == 750
    assert cells["orchid-k1"]["curve_mean"]["mean"] == 875.0
    assert (cells["ppo"]["reached"], cells["ppo"]["curves"]) == (2, 2)
    assert cells["grid"]["curves"] == 0  # a result without a curve (an older job)
    md = ex.orchid_markdown(ex.aggregate_orchid(results))
    assert (
        "| Cart Pole | PPO | ORCHID | 250 | 250 +- 0 | 2/2 | 875.0 +- 0.0 | 1000.0 +- 0.0 |" in md
    )
    assert not any(ln.startswith("| Cart Pole | PPO | Grid Search | 250") for ln in md.splitlines())


def test_table_5_2_states_the_budget_rule_and_ratios():
    results = [
        {**_orchid_result("orchid-k1", 0, 1.0, {"cart_mass": 1.0}, 1.0), "env_steps": 61440},
        {**_orchid_result("random", 0, 1.0, {"cart_mass": 1.0}, 1.0), "env_steps": 122880},
    ]
    md = ex.orchid_markdown(ex.aggregate_orchid(results))
    assert "20 trials with 2 x one ORCHID run's env steps" in md
    assert "| Cart Pole | PPO | n/a | n/a | 2.00 | 1.00 | n/a |" in md


def test_budgets_record_the_orchid_rule_and_refuse_an_older_folder(tmp_path):
    from warp_spacebot.training.checkpoint import ConfigMismatchError
    from warp_spacebot.training.experiments.common import _write_experiment
    from warp_spacebot.training.experiments.orchid_config import orchid_rule
    from warp_spacebot.training.orchid import orchid_config

    cfg = ex.orchid_experiment_config("quick", tiny=True)
    rule = cfg.budget()["orchid_rule"]
    default = orchid_config()
    assert rule == orchid_rule()
    assert rule["critic_design_input"] is False and not default.critic_design_input
    for name in ("design_optimizer", "design_max_step", "direct_samples", "direct_clip"):
        assert rule[name] == getattr(default, name), name
    assert (rule["design_optimizer"], rule["direct_samples"]) == ("sgd", "clip")
    # a folder whose experiment.json has the same budget without the rule (written before it
    # was recorded) or under the earlier rule is refused, its jobs not reused
    jobs, _ = ex.plan_orchid(cfg, str(tmp_path), ["pendulum.ppo.ppo"])
    for old_rule in (None, {**rule, "design_optimizer": "adam", "direct_samples": "unweighted"}):
        folder = tmp_path / f"old-{old_rule is None}"
        old = {k: v for k, v in json.loads(json.dumps(cfg.budget())).items() if k != "orchid_rule"}
        if old_rule is not None:
            old["orchid_rule"] = old_rule
        folder.mkdir()
        (folder / "experiment.json").write_text(json.dumps({"experiment": "orchid", "budget": old}))
        with pytest.raises(ConfigMismatchError, match="use another --out"):
            _write_experiment(str(folder), "orchid", cfg, jobs, {})
    _write_experiment(str(tmp_path / "new"), "orchid", cfg, jobs, {})  # a fresh folder: fine
    _write_experiment(str(tmp_path / "new"), "orchid", cfg, jobs, {})  # and the same rule again
    # the space experiment's budget records its runs' rule, physics-only runs included
    space = ex.space_experiment_config("medium", tiny=True)
    assert space.budget()["orchid_rule"] == {**rule, "critic_design_gradient": True}
    phys = ex.space_experiment_config("medium", tiny=True, physics_gradient_only=True).budget()
    assert phys["orchid_rule"]["critic_design_gradient"] is False


def _tiny_job_numbers(out, env_extra):
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("MKL_CBWR",)}
    env.update(env_extra)
    argv = ["experiment", "orchid", "--tiny", "--seeds", "1", "--backend", "serial"]
    argv += ["--only", "pendulum.ppo.orchid-k1", "--out", str(out)]
    code = "import sys; from warp_spacebot import cli; sys.exit(cli.main(sys.argv[1:]))"
    subprocess.run([sys.executable, "-c", code, *argv], env=env, check=True, capture_output=True)
    job = json.loads((out / "jobs" / "pendulum.ppo.orchid-k1.s0.json").read_text())
    report = json.loads((out / "report.json").read_text())
    math = report["provenance"]["math"]
    assert math["MKL_CBWR"] == env_extra.get("MKL_CBWR", "COMPATIBLE") and math["torch_cpu"]
    assert f"torch kernels {math['torch_cpu']}" in (out / "report.md").read_text()
    keys = ("final_return", "metrics", "design", "design_std", "curve", "env_steps")
    return {k: job[k] for k in keys}


@pytest.mark.slow
def test_a_tiny_job_gives_identical_numbers_in_fresh_processes(tmp_path):
    """Reproducible on one host: two fresh processes of ``spacebot experiment`` (MKL_CBWR
    pinned by the CLI) give the same numbers, bit for bit.

    Across hosts (measured on the 2-core AVX2 machine, cart-pole ORCHID k=1, seed 0, the quick
    budget's 30 iterations, evaluation return): MKL_CBWR=COMPATIBLE 173.1 with MKL's default
    kernels and with ``MKL_ENABLE_INSTRUCTIONS=SSE4_2`` alike (the MKL path is pinned); without
    it 97.6; with it but torch's own kernels at another level (``ATEN_CPU_CAPABILITY=default``,
    as on a host whose torch dispatch differs, e.g. AVX-512) 85.8. The final designs agree to
    0.2 units. MKL_CBWR does not pin torch's kernels: the provenance records them."""
    a = _tiny_job_numbers(tmp_path / "a", {})
    b = _tiny_job_numbers(tmp_path / "b", {})
    assert a == b
    assert a["design"] != pytest.approx({"mass": 10.025, "length": 13.4})  # the design moved
