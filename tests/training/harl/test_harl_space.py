"""HARL-A on the space robot with ORCHID's design and policy as the expert (thesis sec. 6.2.7,
table 6.5): the expert read from a hard-gated ORCHID mission run acts as the run's actor, the
HARL env at the centre is the ORCHID env at the final design, the +-2 % range is centred on
the final design, a HARL run uses the ORCHID expert without training one, mismatches raise,
and the CLI / experiment options."""

import dataclasses
import json
import os
import shutil

import pytest
import torch
from tensordict import TensorDict

from warp_spacebot import cli
from warp_spacebot.envs import make
from warp_spacebot.envs.space_robot import SpaceRobotEnv
from warp_spacebot.training import experiments as ex
from warp_spacebot.training.harl import (
    SPACE_ROBOT_MORPHOLOGY,
    TINY_HARL,
    _nominal_overrides,
    build_expert,
    harl_config,
    orchid_expert,
    space_robot_setting,
    train_harl,
)
from warp_spacebot.training.orchid.mission import mission_orchid_config, train_mission_orchid
from warp_spacebot.training.ppo import TINY

SUBS = ("relocate", "grasp")
RELOCATE = "space-robot/inner-bp/relocate"

#: A seconds-long HARL-A schedule on top of TINY PPO networks: the tiny budget, less the
#: expert's iterations (the expert is the ORCHID run's, none is trained).
TINY_A = {k: v for k, v in TINY_HARL.items() if k != "expert_iterations"}


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    """A tiny inner-BP mission run (the budget of test_orchid_mission.py, two sub-missions)."""
    torch.manual_seed(0)
    out = tmp_path_factory.mktemp("mission")
    cfg = mission_orchid_config("inner-bp", "tiny", sub_missions=SUBS, eval_episodes=2)
    res = train_mission_orchid(cfg, out_dir=out)
    return out, cfg, res


def _random_obs(env, steps: int = 3, seed: int = 0) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    obs, _ = env.reset()
    for _ in range(steps):
        a = torch.rand(env.num_envs, env.num_actions, generator=g) * 2 - 1
        obs, *_ = env.step(a)
    return TensorDict(obs, batch_size=[env.num_envs])


# ------------------------------------------------------------------------------ the expert


def test_orchid_expert_acts_as_the_mission_runners_actor(mission):
    out, cfg, res = mission
    for sub in SUBS:
        oe = orchid_expert(out, sub)
        assert oe.design == pytest.approx(res.design, rel=1e-12)  # the shared mean, bounded
        assert oe.obs_groups == ("policy",) and oe.iteration == 2  # the target is in "policy"
        assert oe.task == f"space-robot/inner-bp/{sub}"
        assert all(not p.requires_grad for p in oe.actor.parameters()) and not oe.actor.training
        # the HARL env (the run's settings, the ORCHID robot) and the runner's own env
        env = make(oe.task, num_envs=6, seed=3, **_nominal_overrides(oe.env_overrides))
        obs = _random_obs(env)
        runner_actor = res.trainer.runners[sub].get_inference_policy()  # eval mode
        with torch.no_grad():
            mine, theirs = oe.actor(obs), runner_actor(obs)
        assert torch.equal(mine, theirs)
        assert mine.shape == (6, env.num_actions) and float(mine.std(0).max()) > 1e-4
        # an actor of the same spec with fresh weights acts differently: the weights matter
        fresh = build_expert(
            obs,
            env.num_actions,
            oe.spec,
            state_dict={
                k: v * 1.5 + 0.1 if v.is_floating_point() else v
                for k, v in oe.actor.state_dict().items()
            },
        )
        with torch.no_grad():
            assert not torch.allclose(fresh(obs), mine)
        # the same weights through the checkpoint path the HARL config records
        again = build_expert(obs, env.num_actions, oe.spec, checkpoint=oe.checkpoint)
        with torch.no_grad():
            assert torch.equal(again(obs), mine)


def test_harl_env_at_the_centre_is_the_orchid_env_at_the_final_design(mission):
    """Same observations, design row and transitions as the mission's own sub-mission env
    with the final design written into its columns (ORCHID's DesignVecEnv path)."""
    out, cfg, res = mission
    s = space_robot_setting(RELOCATE, orchid_run=str(out))
    harl_env = make(RELOCATE, num_envs=3, seed=11, **_nominal_overrides(s["env_overrides"]))
    orchid_env = SpaceRobotEnv(cfg.env_cfg("relocate", num_envs=3, seed=11))
    row = orchid_env.design[0].clone()
    for name, value in res.design.items():
        row[orchid_env.design_names.index(name)] = value
    a_obs, _ = harl_env.reset()
    b_obs, _ = orchid_env.reset(design=row)
    assert torch.allclose(harl_env.design, orchid_env.design, rtol=1e-12, atol=0)
    g = torch.Generator().manual_seed(1)
    for _ in range(4):
        for k in ("policy", "critic"):
            assert torch.allclose(a_obs[k], b_obs[k], rtol=1e-6, atol=1e-6), k
        act = torch.rand(3, harl_env.num_actions, generator=g) * 2 - 1
        a_obs, ra, *_ = harl_env.step(act)
        b_obs, rb, *_ = orchid_env.step(act)
        assert torch.allclose(ra, rb, rtol=1e-6, atol=1e-6)
    assert harl_env.cfg.max_episode_steps == 8  # the run's


def test_setting_range_is_2_percent_of_the_final_design(mission):
    out, _, res = mission
    report = json.loads((out / "report.json").read_text())
    s = space_robot_setting(RELOCATE, orchid_run=str(out))
    centre = torch.tensor(
        [report["design"][n] for n in SPACE_ROBOT_MORPHOLOGY], dtype=torch.float64
    )
    assert torch.allclose(torch.tensor(s["low"], dtype=torch.float64), 0.98 * centre, rtol=1e-12)
    assert torch.allclose(torch.tensor(s["high"], dtype=torch.float64), 1.02 * centre, rtol=1e-12)
    # the ORCHID design differs from Ta-DAH's: the centre really moved
    tadah = space_robot_setting(RELOCATE)
    assert not torch.allclose(torch.tensor(tadah["low"], dtype=torch.float64), 0.98 * centre)
    assert s["expert_checkpoint"] == str(out / "checkpoint.pt")
    assert s["expert_spec"]["state_dict_key"] == ["runners", "relocate", "actor_state_dict"]
    assert s["obs_groups_extra"] == ()
    assert "expert_iterations" not in s and "expert_ppo" not in s
    robot = s["env_overrides"]["design"]
    assert robot.base_mass == pytest.approx(res.design["m_sc"], rel=1e-12)
    assert robot.link_lengths[1:4] == pytest.approx([res.design[n] for n in ("l2", "l3", "l4")])


def test_tiny_harl_a_run_uses_the_orchid_expert_and_trains_none(mission, tmp_path):
    out, _, res = mission
    s = space_robot_setting(RELOCATE, orchid_run=str(out))
    cfg = harl_config(algo="harl-a", **s)
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **TINY), **TINY_A)
    log = tmp_path / "harl"
    result = train_harl(cfg, log_dir=str(log))
    assert not (log / "expert").exists()  # no expert run
    assert (log / "model_0.pt").is_file() and (log / "progress_1.pt").is_file()
    env = make(RELOCATE, num_envs=4, seed=5, **_nominal_overrides(cfg.env_overrides))
    obs = _random_obs(env)
    policy_actor = result.runner.alg.actor
    runner_actor = res.trainer.runners["relocate"].get_inference_policy()
    with torch.no_grad():
        assert torch.equal(policy_actor.expert_action(obs), runner_actor(obs))
        assert torch.equal(result.expert(obs), runner_actor(obs))
    assert policy_actor.obs_groups == ["design", "policy"]
    lo, hi = torch.tensor(cfg.low), torch.tensor(cfg.high)
    v = result.runner.env.env.design.double()[:, list(cfg.columns)]
    assert bool(((v >= lo - 1e-9) & (v <= hi + 1e-9)).all())
    # the run's config names its own copy of the expert, not the mission's moving checkpoint
    written = json.loads((log / "config.json").read_text())
    snap = log / "expert_snapshot.pt"
    assert written["policy_actor"]["expert_checkpoint"] == str(snap)
    saved = torch.load(snap, weights_only=True)["actor_state_dict"]
    for k, v in orchid_expert(out, "relocate").actor.state_dict().items():
        assert torch.equal(saved[k], v)


def test_resumed_harl_run_keeps_its_expert_when_the_orchid_run_moves_on(mission, tmp_path):
    """The expert is the run's snapshot: continuing (here: overwriting) the ORCHID run's
    checkpoint does not change the expert of a resumed HARL run."""
    out, _, _ = mission
    copy = tmp_path / "mission"
    shutil.copytree(out, copy)
    s = space_robot_setting(RELOCATE, orchid_run=str(copy))
    cfg = harl_config(algo="harl", **s)
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **TINY), **TINY_A)
    log = tmp_path / "harl"
    first = train_harl(cfg, log_dir=str(log))
    env = make(RELOCATE, num_envs=4, seed=5, **_nominal_overrides(cfg.env_overrides))
    obs = _random_obs(env)
    with torch.no_grad():
        before = first.expert(obs)
    ck = torch.load(copy / "checkpoint.pt", weights_only=True)
    sd = ck["runners"]["relocate"]["actor_state_dict"]
    for k, v in sd.items():
        if v.is_floating_point():
            sd[k] = v * 1.5 + 0.1
    torch.save(ck, copy / "checkpoint.pt")
    with torch.no_grad():  # the moved checkpoint really acts differently now
        assert not torch.allclose(orchid_expert(copy, "relocate").actor(obs), before)
    resumed = train_harl(dataclasses.replace(cfg, system_updates=2), log_dir=str(log))
    assert len(resumed.history) == 2
    with torch.no_grad():
        assert torch.equal(resumed.expert(obs), before)
        assert torch.equal(resumed.runner.alg.actor.expert_action(obs), before)


def test_mismatches_raise_clear_errors(mission, tmp_path):
    out, _, _ = mission
    with pytest.raises(ValueError, match=r"observation"):
        orchid_expert(out, "relocate", env_overrides={"observation": "thesis"})
    with pytest.raises(ValueError, match=r"12 actions.*'nm': \(5, 6\)"):
        orchid_expert(out, "relocate", env_overrides={"nm": 6})
    with pytest.raises(ValueError, match=r"sub_mission='fine-manipulation'.*allowed.*grasp"):
        orchid_expert(out, "fine-manipulation")
    with pytest.raises(ValueError, match="has no config.json"):
        orchid_expert(tmp_path, "relocate")
    with pytest.raises(ValueError, match="'inner-bp' mission run.*space-robot/pm/relocate"):
        space_robot_setting("space-robot/pm/relocate", orchid_run=str(out))
    with pytest.raises(ValueError, match="design and orchid_run"):
        space_robot_setting(RELOCATE, design={"l2": 0.3}, orchid_run=str(out))
    # a config.json that this env config cannot reproduce
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    conf = json.loads((copy / "config.json").read_text())
    conf["env"]["relocate"]["warp_drive"] = 1.0
    (copy / "config.json").write_text(json.dumps(conf))
    with pytest.raises(ValueError, match=r"env fields \['warp_drive'\] are not fields"):
        orchid_expert(copy, "relocate")
    # a checkpoint of another arm than its config.json says: the weights do not fit
    conf["env"]["relocate"].pop("warp_drive")
    conf["env"]["relocate"]["nm"] = 7
    (copy / "config.json").write_text(json.dumps(conf))
    with pytest.raises(ValueError, match=r"mlp\.0\.weight.*\(16, 44\), \(16, 50\)"):
        orchid_expert(copy, "relocate")
    with pytest.raises(ValueError, match="expert_spec"):
        dataclasses.replace(harl_config(), expert_spec={"obs_groups": ["policy"]})


# ------------------------------------------------------------------------------ CLI, experiment


def test_cli_and_experiment_use_the_orchid_run(mission, tmp_path, capsys):
    out, _, _ = mission
    run = tmp_path / "cli"  # --out is the run folder
    argv = [
        "harl",
        "--vary",
        "design-2pct",
        "--algo",
        "harl",
        "--tiny",
        "--orchid-run",
        str(out),
        "--out",
        str(run),
    ]
    assert cli.main(argv) == 0
    rep = json.loads((run / "report.json").read_text())
    assert rep["expert_source"]["kind"] == "orchid" and not (run / "expert").exists()
    assert "ORCHID's relocate policy, iteration 2" in (run / "report.md").read_text()
    capsys.readouterr()
    assert (
        cli.main(
            [
                "harl",
                "--vary",
                "pole",
                "--orchid-run",
                str(out),
                "--tiny",
                "--out",
                str(tmp_path / "bad"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.startswith("spacebot harl: error: --orchid-run needs --vary design-2pct")
    assert not (tmp_path / "bad").exists()
    # the experiment plan: the run's sub-missions ORCHID-centred with its experts, no expert
    # jobs; the sub-missions the run lacks are skipped with the reason
    cfg = ex.harl_experiment_config(
        "quick", seeds=1, tiny=True, orchid_runs=(str(out),), algos=("harl",)
    )
    experts, runs, skipped = ex.plan_harl(cfg, str(tmp_path / "plan"))
    space = {j.kwargs["setting"]: j for j in runs if j.kwargs["setting"].startswith("space-")}
    assert all(j.kwargs["task"] == "CartPoleSameMaterial-Thesis-v0" for j in experts)
    assert set(space) == {"space-inner-bp-relocate", "space-inner-bp-grasp"}
    for j in space.values():
        assert j.kwargs["overrides_setting"]["expert_checkpoint"] == str(out / "checkpoint.pt")
        assert j.kwargs["expert_key"] is None
    assert "sub_mission='fine-manipulation'" in skipped["space-inner-bp-fine-manipulation"]
    assert (
        "orchid_runs" in cfg.budget()
        and "orchid_runs" not in ex.harl_experiment_config("quick").budget()
    )
    # one tiny run through the experiment CLI: table 6.5 says where centre and expert came from
    eo = tmp_path / "exp"
    assert (
        cli.main(
            [
                "experiment",
                "harl",
                "--tiny",
                "--seeds",
                "1",
                "--backend",
                "serial",
                "--orchid-run",
                str(out),
                "--only",
                "space-inner-bp-relocate.harl",
                "--out",
                str(eo),
            ]
        )
        == 0
    )
    assert sorted(os.listdir(eo / "jobs")) == ["space-inner-bp-relocate.harl.s0.json"]
    job = json.loads((eo / "jobs" / "space-inner-bp-relocate.harl.s0.json").read_text())
    assert job["expert_source"]["kind"] == "orchid" and job["expert_mean_return"] is not None
    # table 6.5's success rates: the run's test set scored per morphology (tiny: 4 of them)
    run_rep = json.loads(
        (eo / "runs" / "space-inner-bp-relocate.harl.s0" / "report.json").read_text()
    )
    assert len(run_rep["successes"]) == len(run_rep["returns"]) == 4
    assert job["success_rate"] == pytest.approx(sum(run_rep["successes"]) / 4)
    assert 0.0 <= job["expert_success_rate"] <= 1.0
    md = (eo / "report.md").read_text()
    assert "Table 6.5" in md and "hard-gated ORCHID run" in md and str(out) in md
    assert "Success rate on the same test morphologies" in md
    nominal = ex.harl_markdown(
        {**ex.aggregate_harl([job]), "config": {"preset": "quick", "seeds": 1}}
    )
    assert "no `--orchid-run` given" in nominal


def test_evaluation_drops_a_training_start_curriculum(monkeypatch):
    """An ORCHID run's env settings carry its start curriculum; HARL's test morphologies are
    scored on the task's own starts."""
    from warp_spacebot.envs.registry import get_task
    from warp_spacebot.training.harl import evaluation

    seen = []

    class Spy:
        def __init__(self, spec):
            self.spec = spec

        def make_env(self, **kw):
            env = self.spec.make_env(**kw)
            seen.append(env.cfg.curriculum)
            return env

    monkeypatch.setattr(evaluation, "get_task", lambda t: Spy(get_task(t)))
    task = "space-robot/inner-bp/relocate"
    over = {"curriculum": True, "max_episode_steps": 2, "check_feasibility": False}

    def policy(obs):
        return torch.zeros(obs.batch_size[0], 11)

    ret = evaluation.evaluate_designs(
        policy, task, torch.tensor([[32.5], [33.0]]), [3], env_overrides=over
    )
    assert seen == [False] and ret.shape == (2,) and bool(torch.isfinite(ret).all())
