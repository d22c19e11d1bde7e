"""``spacebot experiment space``: table 5.4 on the space robot, its report, designs and USD."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from warp_spacebot import cli
from warp_spacebot.training import experiments as ex

pytest.importorskip("pxr")
from pxr import Usd  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def space_run(tmp_path_factory):
    """One tiny experiment on the inner-BP mission, both robots (run in-process)."""
    out = tmp_path_factory.mktemp("space") / "exp"
    argv = ["experiment", "space", "--tiny", "--only", "inner-bp", "--backend", "serial"]
    argv += ["--design-gradients", "--out", str(out)]
    assert cli.main(argv) == 0
    return out, argv


def _robot_attrs(path) -> dict[str, np.ndarray]:
    stage = Usd.Stage.Open(str(path))  # held: a prim outlives no stage
    prim = stage.GetDefaultPrim()
    return {
        n: np.atleast_1d(np.array(prim.GetAttribute(f"spacebot:{n}").Get(), dtype=float))
        for n in ("baseDims", "baseMass", "linkLengths")
    }


@pytest.mark.slow
def test_tiny_experiment_writes_every_table_figure_and_robot(space_run):
    out, _ = space_run
    report = json.loads((out / "report.json").read_text())
    assert report["runs"] == 2 and not report["failures"]
    assert report["provenance"]["command"].startswith("spacebot experiment space --tiny")
    inner = report["missions"]["inner-bp"]
    subs = ("relocate", "grasp", "relocate-payload", "fine-manipulation")
    assert tuple(inner["sub_missions"]) == subs
    for key in subs:  # both robots, each with the policy and the oracle on the same robot
        for meth in ("orchid", "tadah"):
            row = inner["sub_missions"][key][meth]
            assert row["ppo"]["success_rate"]["n"] == 1 and row["oracle"]["mean_return"]["n"] == 1
            assert sum(row["ppo"]["end_causes"].values()) == pytest.approx(1.0)
    job = json.loads((out / "jobs" / "inner-bp.orchid.s0.json").read_text())
    assert (
        inner["sub_missions"]["grasp"]["orchid"]["ppo"]["mean_return"]["mean"]
        == (job["sub_missions"]["grasp"]["ppo"]["mean_return"])
    )
    assert set(inner["whole_mission"]) == {"orchid", "tadah"}
    assert job["whole_mission"]["oracle"]["episodes"] == 2
    assert job["whole_mission"]["ppo"]["design"] == job["design"]  # flown with ORCHID's robot
    tadah = json.loads((out / "jobs" / "inner-bp.tadah.s0.json").read_text())
    assert tadah["design"] == tadah["initial_design"] and tadah["trajectory"] == []
    assert len(job["trajectory"]) == 1 and job["design"] != job["initial_design"]
    # the figure, the tables, the robots
    assert report["figures"] == ["design_inner-bp.png"]
    assert (out / "design_inner-bp.png").read_bytes()[:8] == PNG
    md = (out / "report.md").read_text()
    tables = ex.parse_markdown_tables(md)
    # table 5.4, the whole mission, the designs, the gradient split
    assert [r["sub-mission"] for r in tables[0]] == [s for s in subs for _ in range(2)]
    assert {r["controller"] for r in tables[1]} == {"ppo", "oracle"}
    assert report["usd_designs"]["designs"] == ["designs/inner-bp_s0.usda"]
    # --design-gradients: J_v through the critic and the physics alone, J_vd, per sub-mission
    split = report["design_gradients"]["inner-bp.orchid.s0"]
    assert split["names"] == job["design_names"] and set(split["sub_missions"]) == set(subs)
    for g in split["sub_missions"].values():
        assert len(g["j_v"]) == len(g["j_v_physics"]) == len(g["j_vd"]) == 7
        assert np.isfinite(g["j_v"]).all() and np.linalg.norm(g["j_v"]) > 0
        assert 0 <= g["physics_share"] and -1 <= g["cosine"] <= 1
    assert len(tables) == 4 and "physics share" in tables[3][0]


@pytest.mark.slow
def test_the_design_table_matches_the_usd_robots(space_run):
    out, _ = space_run
    report = json.loads((out / "report.json").read_text())
    design = report["missions"]["inner-bp"]["orchid_designs"][0]["design"]
    rows = ex.parse_markdown_tables((out / "report.md").read_text())[2]
    assert "ORCHID final" in rows[0]
    table = {r["entry"]: float(r["ORCHID final"].split(" +- ")[0]) for r in rows}
    assert table == pytest.approx({k: round(v, 3) for k, v in design.items()}, abs=1e-9)
    usd = _robot_attrs(out / "designs" / "inner-bp_s0.usda")
    np.testing.assert_allclose(usd["baseDims"], [table["dx"], table["dy"], table["dz"]], atol=5e-4)
    np.testing.assert_allclose(usd["baseMass"], [table["m_sc"]], atol=5e-4)
    np.testing.assert_allclose(
        usd["linkLengths"][1:4], [table[f"l{i}"] for i in (2, 3, 4)], atol=5e-4
    )
    # the links the design leaves alone are the Ta-DAH robot's
    from warp_spacebot.envs.space_robot import default_design

    tadah = default_design("inner_bp", 5)
    np.testing.assert_allclose(usd["linkLengths"][[0, 4]], np.array(tadah.link_lengths)[[0, 4]])


@pytest.mark.slow
def test_a_rerun_reuses_the_finished_jobs(space_run, monkeypatch):
    out, argv = space_run
    before = {p: os.stat(out / "jobs" / p).st_mtime_ns for p in os.listdir(out / "jobs")}

    def fail(**kwargs):
        raise AssertionError("a finished job was run again")

    monkeypatch.setattr(ex, "space_job", fail)
    assert cli.main(argv) == 0
    assert {p: os.stat(out / "jobs" / p).st_mtime_ns for p in os.listdir(out / "jobs")} == before


def _result(method, seed, success, ret, mission="pm"):
    sub = {
        "ppo": {
            "episodes": 4,
            "success_rate": success,
            "mean_return": ret,
            "max_return": ret + 1,
            "mean_final_distance": 0.1,
            "end_causes": {"success": success, "time_limit": 1 - success},
        },
        "oracle": {
            "episodes": 4,
            "success_rate": 1.0,
            "mean_return": 9.0,
            "max_return": 9.0,
            "mean_final_distance": 0.0,
            "end_causes": {"success": 1.0},
        },
    }
    names = ["l2", "m_sc"]
    flight = {"mission_success_rate": success, "mean_mission_time": 100.0 + seed, "episodes": 4}
    return {
        "experiment": "space",
        "mission": mission,
        "method": method,
        "seed": seed,
        "iterations": 3,
        "env_steps_per_sub_mission": 24,
        "seconds": 10.0 + seed,
        "nm": 5,
        "design_names": names,
        "initial_design": {"l2": 0.3, "m_sc": 30.0},
        "design": {"l2": 0.3, "m_sc": 30.0 + (seed if method == "orchid" else 0)},
        "design_std": {"l2": 0.0, "m_sc": 0.0},
        "trajectory": [[0.3, 30.0 + seed]] if method == "orchid" else [],
        "sub_missions": {"relocate": sub},
        "whole_mission": {"ppo": flight, "oracle": {**flight, "mission_success_rate": 1.0}},
    }


def test_aggregate_counts_wins_on_the_seed_means():
    runs = [
        _result("orchid", 0, 0.5, 2.0),
        _result("orchid", 1, 0.25, 4.0),
        _result("tadah", 0, 0.75, 1.0),
        _result("tadah", 1, 0.75, 1.0),
    ]
    report = ex.aggregate_space(runs)
    pm = report["missions"]["pm"]
    o = pm["sub_missions"]["relocate"]["orchid"]["ppo"]
    assert o["mean_return"]["mean"] == pytest.approx(3.0)
    assert o["mean_return"]["std"] == pytest.approx(np.std([2.0, 4.0], ddof=1))
    assert o["end_causes"] == pytest.approx({"success": 0.375, "time_limit": 0.625})
    # ORCHID: higher mean return (3 > 1), lower success (0.375 < 0.75)
    c = report["claims"]
    assert (c["orchid_wins_mean_return"], c["orchid_wins_success_rate"]) == (1, 0)
    assert c["sub_missions_compared"] == 1
    assert pm["designs"]["orchid"]["m_sc"]["mean"] == pytest.approx(30.5)
    assert pm["designs"]["thesis"] == ex.THESIS_DESIGNS["pm"]
    assert pm["whole_mission"]["tadah"]["ppo"]["success_rate"]["mean"] == pytest.approx(0.75)
    md = ex.space_markdown(report)
    assert "higher on 1 of 1 sub-missions by mean return and on 0 by success rate" in md
    only = ex.aggregate_space(runs[:2])  # one robot: nothing compared, still a report
    assert only["claims"]["sub_missions_compared"] == 0
    assert ex.parse_markdown_tables(ex.space_markdown(only))


def test_parse_markdown_tables():
    text = "x\n\n| a | b |\n|---|:-:|\n| 1 | two |\n| 3 | 4 |\n\ny\n| c |\n| --- |\n| 5 |\n"
    assert ex.parse_markdown_tables(text) == [
        [{"a": "1", "b": "two"}, {"a": "3", "b": "4"}],
        [{"c": "5"}],
    ]
    with pytest.raises(ValueError, match="line 6: a table row of 3 cells under a header of 2"):
        ex.parse_markdown_tables("| a | b |\n|---|---|\n| 1 | 2 |\n\n| a | b |\n| 1 | 2 | 3 |\n")


@pytest.mark.parametrize("name", ["space", "orchid", "harl"])
def test_dry_run_checks_and_writes_nothing(tmp_path, capsys, name):
    out = tmp_path / "never"
    assert cli.main(["experiment", name, "--dry-run", "--out", str(out)]) == 0
    assert "dry run:" in capsys.readouterr().out and not out.exists()
    bad = ["experiment", name, "--dry-run", "--only", "no-such-setting", "--out", str(out)]
    assert cli.main(bad) == 2
    assert "no-such-setting" in capsys.readouterr().err and not out.exists()


def test_space_config_rejects_bad_budgets():
    assert ex.space_experiment_config().iterations == 80
    thesis = ex.space_experiment_config("thesis")
    assert (thesis.iterations, thesis.curriculum, thesis.design_samples) == (4000, False, None)
    assert thesis.mission_preset == "thesis"
    with pytest.raises(ValueError, match="preset='quick'; allowed"):
        ex.space_experiment_config("quick")
    with pytest.raises(ValueError, match="design_samples"):
        ex.space_experiment_config(design_samples=0)
    with pytest.raises(ValueError, match="missions"):
        ex.space_experiment_config(missions=("moon",))
    ids = ex.space_settings()
    assert len(ids) == 6 and ids[:2] == ["inner-bp.orchid", "inner-bp.tadah"]
    jobs = ex.plan_space(ex.space_experiment_config(seeds=2), "x", ["pm"])
    assert [j.key for j in jobs] == ["pm.orchid.s0", "pm.orchid.s1", "pm.tadah.s0", "pm.tadah.s1"]


def test_physics_gradient_only_reaches_every_orchid_runner(tmp_path, capsys):
    """``--physics-gradient-only`` detaches the critic's design input in every sub-mission's
    ORCHID update, keeps its own budget (another folder) and says so in the report."""
    from warp_spacebot.training.experiments.space_jobs import _mission_cfg
    from warp_spacebot.training.orchid.mission import MissionOrchid

    cfg = ex.space_experiment_config(tiny=True, physics_gradient_only=True)
    jobs = ex.plan_space(cfg, str(tmp_path), ["inner-bp.orchid"])
    kw = jobs[0].kwargs
    assert kw["physics_gradient_only"] is True
    assert (
        "physics_gradient_only"
        not in ex.plan_space(
            ex.space_experiment_config(tiny=True), str(tmp_path), ["inner-bp.orchid"]
        )[0].kwargs
    )  # earlier folders' job kwargs stay as they were
    assert cfg.budget()["physics_gradient_only"] is True
    assert "physics_gradient_only" not in ex.space_experiment_config().budget()
    for flag in (True, False):
        args = [kw[k] for k in ("mission", "seed", "preset", "iterations", "eval_episodes")]
        mcfg = _mission_cfg(*args, kw["curriculum"], kw["design_samples"], flag)
        runners = MissionOrchid(mcfg).runners
        assert {r.alg.critic_design_gradient for r in runners.values()} == {not flag}
    with pytest.raises(ValueError, match="physics_gradient_only"):
        ex.space_experiment_config(physics_gradient_only=1)
    g = {"j_v": [3.0, 4.0], "j_vd": [0.0, 1.0], "physics_share": 0.2, "cosine": 0.5}
    md = ex.space_markdown(
        {
            "runs": 0,
            "missions": {},
            "claims": ex.aggregate_space([])["claims"],
            "config": {"preset": "medium", "physics_gradient_only": True},
            "design_gradients": {"k.s0": {"sub_missions": {"relocate": {**g, "episodes": 3}}}},
        }
    )
    assert "`--physics-gradient-only`: the critic's design input detached" in md
    # the probe's J_v goes through the critic: not what these runs trained on
    assert "design mean with the critic's design input (these runs trained on" in md
    assert "| k.s0 | relocate | 5 | 0.200 | 0.50 | 1 | 3 |" in md
    argv = ["experiment", "space", "--physics-gradient-only", "--only", "inner-bp.orchid"]
    assert cli.main([*argv, "--dry-run", "--out", str(tmp_path / "p")]) == 0
    assert "inner-bp.orchid.s0" in capsys.readouterr().out
