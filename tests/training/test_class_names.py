"""Class names from a run folder's JSON reach rsl_rl's importer only through the allow-list
of :mod:`warp_spacebot.training.class_names` (issue 30, item 7): an edited ``run.json`` or
``config.json`` imports nothing and the command says which field holds which value."""

import json
import sys

import pytest

from warp_spacebot.cli import main
from warp_spacebot.training.class_names import (
    check_class_name,
    check_class_names,
    resolve_class_name,
)

#: Module names no allowed class lives in: a test fails if a check imported one.
CANARY = "warp_spacebot_canary_module_never_imported"


@pytest.mark.parametrize(
    "name",
    [
        "PPO",
        "MLPModel",
        "GaussianDistribution",
        "rsl_rl.algorithms.ppo:PPO",
        "rsl_rl.models.MLPModel",
        "warp_spacebot.training.orchid:OrchidPPO",
        "warp_spacebot.training.orchid.pid_policy:PIDController",
        "warp_spacebot.training.harl:ModificationActor",
    ],
)
def test_the_package_and_rsl_rl_classes_resolve(name):
    cls = resolve_class_name(name, "field")
    assert isinstance(cls, type) and cls.__name__ == name.replace(":", ".").rsplit(".", 1)[-1]


@pytest.mark.parametrize(
    "name",
    [
        "os:system",
        "os.system",
        "subprocess:Popen",
        "builtins:eval",
        f"{CANARY}:PPO",  # an allowed class name in another module
        "warp_spacebot.training.orchid:train_orchid",  # a package function, not a class
        "rsl_rl.utils:resolve_callable",
        "rsl_rl.algorithms.ppo:PPO.__init__",
        "",
        42,
        None,
    ],
)
def test_any_other_name_is_refused_before_an_import(name):
    with pytest.raises(ValueError, match=r"run\.json train\.actor_class=.* is not an allowed"):
        check_class_name(name, "run.json train.actor_class")
    assert CANARY not in sys.modules


def test_a_stored_name_of_a_moved_module_reads_in_its_current_spelling():
    """``results/space-medium``'s ORCHID run names the class by its module before the move:
    it resolves to the same class object, and rsl_rl gets the importable new name."""
    from warp_spacebot.training.orchid.mission import MissionOrchidPPO

    old = "warp_spacebot.training.orchid_mission:MissionOrchidPPO"
    new = check_class_name(old, "config.json rsl_rl.algorithm.class_name")
    assert new == "warp_spacebot.training.orchid.mission:MissionOrchidPPO"
    assert resolve_class_name(old, "f") is resolve_class_name(new, "f") is MissionOrchidPPO
    # the module that defines a class a facade re-exports (as to_jsonable writes it)
    from warp_spacebot.training.orchid import OrchidPPO

    defined = f"{OrchidPPO.__module__}:{OrchidPPO.__qualname__}"
    assert resolve_class_name(defined, "f") is OrchidPPO


@pytest.mark.parametrize(
    "name",
    [
        "warp_spacebot.training.orchid_mission:Bogus",
        "warp_spacebot.training.no_such_module:OrchidPPO",
        "warp_spacebot.training.checkpoint:OrchidPPO",
    ],
)
def test_a_bogus_package_name_is_refused_naming_field_value_and_allowed(name):
    with pytest.raises(ValueError) as err:
        check_class_name(name, "run.json train.algorithm_class")
    msg = str(err.value)
    assert msg.startswith(f"run.json train.algorithm_class={name!r} is not an allowed class")
    assert "allowed: rsl_rl's" in msg and "warp_spacebot.training.orchid:OrchidPPO" in msg


def test_nested_class_names_are_checked_with_their_path():
    cfg = {
        "actor": {"class_name": "MLPModel", "distribution_cfg": {"class_name": "os:system"}},
        "critic": [{"class_name": "MLPModel"}],
    }
    with pytest.raises(ValueError, match=r"config\.json actor\.distribution_cfg\.class_name="):
        check_class_names(cfg, "config.json")
    check_class_names({"actor": {"class_name": "MLPModel"}, "x": [1, {"y": 2}]}, "ok")


def test_ppo_config_refuses_a_stored_name_and_keeps_class_objects():
    from warp_spacebot.training.orchid import OrchidPPO
    from warp_spacebot.training.ppo import PPOConfig

    with pytest.raises(ValueError, match=r"PPOConfig\.algorithm_class='os:system'"):
        PPOConfig(algorithm_class="os:system")
    with pytest.raises(ValueError, match=r"PPOConfig\.critic_class='pathlib:Path'"):
        PPOConfig(critic_class="pathlib:Path")
    assert PPOConfig(algorithm_class=OrchidPPO).algorithm_class is OrchidPPO  # code: trusted


def _train_run(tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["train", "--task", "space-robot/inner-bp/relocate", "--preset", "tiny"]
    assert main([*argv, "--iterations", "1", "--out", str(run), "--no-progress"]) == 0
    capsys.readouterr()
    return run


@pytest.mark.parametrize(
    ("field", "value"),
    [("actor_class", "os:system"), ("algorithm_class", f"{CANARY}:Evil")],
)
def test_mission_refuses_an_edited_run_json_before_flying(tmp_path, capsys, field, value):
    run = _train_run(tmp_path, capsys)
    meta = json.loads((run / "run.json").read_text())
    meta["train"][field] = value
    (run / "run.json").write_text(json.dumps(meta))
    out = tmp_path / "mission"
    argv = ["mission", "--policies", str(run), "oracle", "oracle", "oracle"]
    assert main([*argv, "--episodes", "1", "--out", str(out), "--no-usd"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spacebot mission: error: ")
    assert f"PPOConfig.{field}={value!r} is not an allowed class" in err[0]
    assert "run.json" in err[0]
    assert not out.exists() and CANARY not in sys.modules


@pytest.mark.parametrize("text", ["{not json", '["a list"]', '{"task": "Nope-v0", "train": {}}'])
def test_mission_refuses_a_damaged_run_json(tmp_path, capsys, text):
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text(text)
    argv = ["mission", "--policies", str(run), "oracle", "oracle", "oracle"]
    assert main([*argv, "--out", str(tmp_path / "m"), "--no-usd"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run.json" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "m").exists()


def test_harl_refuses_an_orchid_run_naming_another_class(tmp_path, capsys):
    """``harl --orchid-run``: the run's ``rsl_rl`` actor config names ``class_name``s that
    :func:`~warp_spacebot.training.harl.space.orchid_expert` builds; an edited one is refused
    before the checkpoint is read or anything trains."""
    run = tmp_path / "orchid"
    run.mkdir()
    conf = {
        "mission": "inner_bp",
        "mission_orchid": {},
        "env": {"relocate": {}},
        "rsl_rl": {
            "obs_groups": {"actor": ["policy"]},
            "actor": {
                "class_name": "MLPModel",
                "distribution_cfg": {"class_name": f"{CANARY}:Gaussian"},
            },
        },
    }
    (run / "config.json").write_text(json.dumps(conf))
    (run / "checkpoint.pt").write_bytes(b"never read")
    out = tmp_path / "harl"
    argv = ["harl", "--vary", "design-2pct", "--orchid-run", str(run), "--tiny"]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spacebot harl: error: ")
    assert "rsl_rl actor.distribution_cfg.class_name=" in err[0] and CANARY in err[0]
    assert not out.exists() and CANARY not in sys.modules


def test_build_expert_refuses_a_spec_naming_another_class():
    import torch
    from tensordict import TensorDict

    from warp_spacebot.training.harl.expert import build_expert

    obs = TensorDict({"policy": torch.zeros(1, 4)}, batch_size=[1])
    with pytest.raises(ValueError, match=r"expert spec class_name='collections:OrderedDict'"):
        build_expert(obs, 1, {"class_name": "collections:OrderedDict"}, state_dict={})
