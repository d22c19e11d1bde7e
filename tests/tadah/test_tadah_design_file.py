"""Ta-DAH's design file and ``--design FILE`` of train / orchid / mission (issue 29, item 5)."""

import json

import pytest
from tadah_helpers import SMALL as ONE_BASE

from warp_spacebot.cli import main
from warp_spacebot.envs.space_robot import default_design
from warp_spacebot.tadah import TadahConfig, run_tadah
from warp_spacebot.tadah.design_file import (
    read_design_file,
    write_design_file,
)
from warp_spacebot.tadah.report import command_line
from warp_spacebot.training.orchid.design_space import apply_design

#: Two bases to choose from.
SMALL = {**ONE_BASE, "form_factors": ("24U", "27U")}


@pytest.fixture(scope="module")
def tadah_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tadah")
    r = run_tadah(
        TadahConfig(mission="pm", joints=(5, 6), out=str(out), **SMALL),
        show_progress=False,
        console=False,
    )
    return r, out


def test_tadah_writes_its_robots_as_design_files(tadah_run):
    """design_nmN.json per joint count and design.json (the selected one) read back exactly."""
    r, out = tadah_run
    for nm, oc in r.outcomes.items():
        assert read_design_file(out / f"design_nm{nm}.json") == oc.design()
    data = json.loads((out / "design.json").read_text())
    prov = data["provenance"]
    assert prov["selected"] and prov["mission"] == "pm" and prov["nm"] in (5, 6)
    assert prov["command"] == command_line(r.config)
    assert prov["command"].startswith("spacebot tadah --mission pm --joints 5 6 ")
    assert read_design_file(out / "design.json") == r.outcomes[prov["nm"]].design()
    others = [nm for nm in r.outcomes if nm != prov["nm"]]
    for nm in others:
        other = json.loads((out / f"design_nm{nm}.json").read_text())["provenance"]
        assert not other["selected"]


def test_command_line_reproduces_the_config():
    """The recorded command parses back (through the CLI parser) to the same config."""
    from warp_spacebot.cli import build_parser

    cfg = TadahConfig(mission="outer-bp", joints=(5, 7), dt=0.02, check_power=True, usd=False)
    cmd = command_line(cfg)
    assert "[API" not in cmd
    args = build_parser().parse_args(cmd.split()[1:])
    assert args.mission == "outer-bp" and args.joints == [5, 7] and args.dt == 0.02
    assert args.check_power and args.no_usd and not args.no_plots


def _write(path, obj):
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return path


GOOD = {
    "format": "warp-spacebot-design",
    "version": 1,
    "design": {
        "base_dims": [0.3, 0.3, 0.3],
        "base_mass": 30.0,
        "link_lengths": [0, 0.3, 0.2, 0.1, 0],
    },
}


@pytest.mark.parametrize(
    "content,field",
    [
        ("not json", "not readable JSON"),
        ({**GOOD, "format": "other"}, "field 'format'"),
        ({**GOOD, "version": 2}, "field 'version'"),
        ({**GOOD, "design": {**GOOD["design"], "base_mass": -1}}, "base_mass=-1"),
        ({**GOOD, "design": {**GOOD["design"], "wings": 2}}, "field 'design.wings' is unknown"),
        ({**GOOD, "design": {"base_dims": [0.3, 0.3, 0.3], "base_mass": 3}}, "link_lengths"),
        ({**GOOD, "design": {**GOOD["design"], "payload": {"mass": "x"}}}, "payload.mass='x'"),
        ({**GOOD, "design": {**GOOD["design"], "link_model": {"foo": 1}}}, "link_model.foo"),
        ({**GOOD, "design": {**GOOD["design"], "link_lengths": [0, -0.3, 0.2, 0.1, 0]}}, "l_2"),
    ],
)
def test_bad_design_file_is_one_line_naming_file_and_field(tmp_path, content, field):
    p = _write(tmp_path / "robot.json", content)
    with pytest.raises(ValueError) as e:
        read_design_file(p)
    msg = str(e.value)
    assert "\n" not in msg and "robot.json" in msg and field in msg


def test_good_minimal_file_reads(tmp_path):
    d = read_design_file(_write(tmp_path / "robot.json", GOOD))
    assert d.nm == 5 and d.base_mass == 30.0 and d.link_lengths == (0.0, 0.3, 0.2, 0.1, 0.0)


@pytest.fixture
def six_joint_file(tmp_path):
    robot = default_design("pm", 6).replace(link_lengths=(0.0, 0.25, 0.2, 0.15, 0.1, 0.0))
    return robot, write_design_file(tmp_path / "robot.json", robot, {"tool": "test"})


def test_train_design_flies_the_file_robot(monkeypatch, six_joint_file, tmp_path):
    robot, path = six_joint_file
    seen = {}

    def fake(task, out, preset, **kw):
        seen.update(kw)
        return {"task": task}

    monkeypatch.setattr("warp_spacebot.training.ppo.space.train_space", fake)
    monkeypatch.setattr("warp_spacebot.training.ppo.space.report_line", lambda r: "ok")
    args = ["train", "--task", "space-robot/pm/relocate", "--out", str(tmp_path / "run")]
    assert main([*args, "--design", str(path), "--no-progress"]) == 0
    assert seen["env_overrides"]["design"] == robot


def test_mission_design_flies_the_file_robot(monkeypatch, six_joint_file, tmp_path):
    robot, path = six_joint_file
    seen = {}

    def fake(mission, policies, out, **kw):
        seen.update(kw)
        return {
            "mean_mission_time": None,
            "mission_success_rate": 1.0,
            "episodes": 1,
            "sub_missions": {},
        }

    monkeypatch.setattr("warp_spacebot.training.ppo.space.fly_mission", fake)
    args = ["mission", "--mission", "pm", "--out", str(tmp_path / "m"), "--design", str(path)]
    assert main(args) == 0
    assert seen["overrides"]["design"] == robot


def test_mission_configs_carry_the_design(six_joint_file):
    """What fly_mission builds from the override: every sub-mission flies the 6-joint robot."""
    from warp_spacebot.control.mission_runner import mission_configs

    robot, _ = six_joint_file
    cfgs = mission_configs("pm", 2, seed=1, design=robot)
    assert all(c.resolved_design() == robot for c in cfgs.values())


def test_orchid_design_starts_from_the_file_robot(monkeypatch, six_joint_file, tmp_path):
    robot, path = six_joint_file
    seen = {}

    class Res:
        design, report, seconds = {}, {"iterations": 0, "scores": {}}, 0.0

    def fake(cfg, **kw):
        seen["cfg"] = cfg
        return Res()

    monkeypatch.setattr("warp_spacebot.training.orchid.mission.train_mission_orchid", fake)
    monkeypatch.setattr("warp_spacebot.training.orchid.mission_report.scores_md", lambda s: "")
    args = ["orchid", "--task", "space-robot/pm", "--out", str(tmp_path / "o")]
    assert main([*args, "--design", str(path)]) == 0
    cfg = seen["cfg"]
    assert cfg.nm == 6 and cfg.env_overrides["design"] == robot
    init = dict(zip(cfg.resolved_design_space().names, cfg.resolved_design_space().tensor("init")))
    assert float(init["l3"]) == pytest.approx(0.2) and float(init["l5"]) == pytest.approx(0.1)


def test_apply_design_on_a_sub_mission_orchid_config(six_joint_file):
    """A sub-mission ORCHID config (5 joints by default) starts at the 6-joint file robot."""
    from warp_spacebot.training.orchid import orchid_config

    robot, _ = six_joint_file
    base = orchid_config("space-robot/pm/grasp", "quick")
    assert "l5" not in base.resolved_design_space().names
    cfg = apply_design(base, robot)
    assert cfg.env_overrides["design"] == robot
    space = cfg.resolved_design_space()
    init = dict(zip(space.names, space.tensor("init").tolist()))
    assert init["l4"] == pytest.approx(0.15) and init["l5"] == pytest.approx(0.1)
    assert apply_design(base, None) is base


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "--task", "space-robot/pm/relocate"],
        ["mission", "--mission", "pm"],
        ["orchid", "--task", "space-robot/pm"],
    ],
)
def test_bad_design_option_exits_2_with_one_line(tmp_path, capsys, argv):
    bad = _write(tmp_path / "robot.json", {**GOOD, "design": {**GOOD["design"], "base_mass": 0}})
    assert main([*argv, "--out", str(tmp_path / "o"), "--design", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "robot.json" in err[0] and "base_mass" in err[0]


@pytest.mark.parametrize("which", ["design file robot", "trained robot"])
def test_mission_refuses_a_policy_of_another_joint_count(six_joint_file, tmp_path, capsys, which):
    """A policy trained on a 5-joint robot cannot fly the 6-joint design file's robot (and a
    6-joint run cannot fly the mission's 5-joint Ta-DAH robot): refused before any work."""
    from warp_spacebot.config_io import to_jsonable

    robot, path = six_joint_file
    run = tmp_path / "run"
    run.mkdir()
    env = {} if which == "design file robot" else {"design": to_jsonable(robot)}
    (run / "run.json").write_text(
        json.dumps({"task": "space-robot/pm/relocate", "train": {}, "env": env})
    )
    out = tmp_path / "m"
    argv = ["mission", "--mission", "pm", "--out", str(out), "--policies", str(run)]
    argv += ["oracle"] * 3 + (["--design", str(path)] if which == "design file robot" else [])
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    trained, flown = (5, 6) if which == "design file robot" else (6, 5)
    assert len(err) == 1 and err[0].startswith("spacebot mission: error: --policies")
    assert f"a {trained}-joint robot and this mission flies a {flown}-joint one" in err[0]
    assert not out.exists()
