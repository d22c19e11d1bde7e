"""Hard-gated ORCHID on the space robot (thesis sec. 5.1, 5.2.1, 5.2.7): the design space on
the env's columns, the differentiable observation against the env's own, J_v against finite
differences, the summed mission objective and its one design step, a tiny mission run
(config, report, tensorboard logs, USD, resume), the comparison against Ta-DAH + PPO and the
CLI."""

import dataclasses
import json

import pytest
import torch
from rsl_rl.algorithms import PPO

from warp_spacebot import cli
from warp_spacebot.envs.registry import get_task
from warp_spacebot.envs.space_robot import SUB_MISSION_KEYS, default_design
from warp_spacebot.training.orchid import DesignVecEnv, differentiable_observation
from warp_spacebot.training.orchid.design_space import DesignDistribution, design_space_for
from warp_spacebot.training.orchid.mission import (
    MissionOrchid,
    compare_mission,
    mission_design_objective,
    train_mission_orchid,
)
from warp_spacebot.training.orchid.mission_config import (
    MissionOrchidConfig,
    mission_design_space,
    mission_orchid_config,
    mission_robot,
)
from warp_spacebot.training.orchid.mission_report import evaluate_mission

NAMES = ("l2", "l3", "l4", "dx", "dy", "dz", "m_sc")


def _tiny(subs=tuple(SUB_MISSION_KEYS), **kw):
    return mission_orchid_config("inner-bp", "tiny", sub_missions=subs, eval_episodes=2, **kw)


def _rollouts_only(tr, monkeypatch):
    """Every sub-mission's rsl_rl ``learn`` iteration with the PPO epochs skipped: each
    storage keeps its rollout, and actor, critic and the shared distribution stay as they
    collected it (the design objective is still recorded)."""
    monkeypatch.setattr(PPO, "update", lambda self: (self.storage.clear(), {})[1])
    tr.learn_sub_missions()
    monkeypatch.undo()


# ------------------------------------------------------------------------------ design space


def test_design_space_is_eq_5_21_on_the_env_columns_at_tadah():
    space = design_space_for("space-robot/inner-bp/grasp")
    assert space.names == NAMES
    tadah = default_design("inner_bp")
    init = dict(zip(space.names, space.tensor("init").tolist()))
    assert init["l2"] == pytest.approx(tadah.link_lengths[1])
    assert init["l4"] == pytest.approx(tadah.link_lengths[3])
    assert [init[n] for n in ("dx", "dy", "dz")] == pytest.approx(list(tadah.base_dims))
    assert init["m_sc"] == pytest.approx(tadah.base_mass)
    # seven joints: l2..l6; the zero-length link inserted before joint Nm-1 starts alpha in
    seven = mission_design_space("pm", 7)
    assert seven.names == ("l2", "l3", "l4", "l5", "l6", "dx", "dy", "dz", "m_sc")
    assert seven.entries[3].init == pytest.approx(seven.entries[3].resolved_alpha)
    # DesignVecEnv writes the entries into the right columns and keeps the env's payload
    env = get_task("space-robot/inner-bp/relocate-payload").make_env(num_envs=3)
    denv = DesignVecEnv(env, space, seed=0)
    dist = DesignDistribution(space)
    denv.set_sampler(dist.sample)
    d = env.design
    cols = [env.design_names.index(n) for n in NAMES]
    v = dist.bound(denv.get_observations()["design_sample"])
    assert torch.allclose(d[:, cols], v.to(d))
    assert (d[:, env.layout.payload_mass] == env.task.payload_mass).all()
    assert (d[:, env.layout.link_lengths.start] == 0).all()
    # the flags and the payload's pose in the end effector (the nominal grasp after a reset)
    assert denv.get_observations()["context"].tolist() == [[1.0, 0.0] + [0.0] * 6 + [1.0]] * 3


# ------------------------------------------------------------------------------ observation


@pytest.mark.parametrize("setting", ["default", "thesis"])
def test_differentiable_observation_equals_the_env_observation(setting):
    from warp_spacebot.envs.space_robot import THESIS_SETTINGS

    torch.manual_seed(0)
    over = THESIS_SETTINGS if setting == "thesis" else {}
    # thesis layout: the payload box centre (world); default: the error to the target (base)
    cols = slice(-10, -7) if setting == "thesis" else slice(0, 3)
    for sub in ("relocate-payload", "grasp"):
        env = get_task(f"space-robot/inner-bp/{sub}").make_env(num_envs=3, seed=1, **over)
        for _ in range(4):
            env.step(torch.rand(3, env.num_actions) * 2 - 1)
        if sub == "grasp":  # latch the payload as the kernel's grasp test would
            env.phase[:] = 1
            env.attached[:] = 1
            env._attach(torch.arange(3))
        obs = env.get_observations()
        ctx = env.step_context()
        assert ctx[:, :2].tolist() == [[1.0, float(sub == "grasp")]] * 3
        assert torch.equal(ctx[:, 2:], env.payload_pose)
        groups = env.differentiable_observation(env.state, env.design, ctx)
        assert torch.equal(groups["critic"], obs["critic"])
        assert torch.equal(groups["target"], env.target_observation())
        assert torch.equal(
            differentiable_observation(env, env.state, env.design, ctx), obs["critic"]
        )
        # the flags matter: without the payload attached its box sits stowed (thesis), the
        # moving element is the end effector and the target is the grasp iSSI (default)
        free = differentiable_observation(env, env.state, env.design, torch.zeros_like(ctx))
        assert not torch.allclose(free, obs["critic"])
        # the carried payload's pose follows the arm: a gradient in the link lengths
        d = env.design.requires_grad_()
        out = differentiable_observation(env, env.state, d, ctx)
        out[:, cols].sum().backward()
        assert d.grad[:, env.layout.link_lengths][:, 1:4].abs().min() > 0.1


# ------------------------------------------------------------------------------ J_v gradient


@pytest.mark.parametrize("setting", ["thesis", "default"])
@pytest.mark.parametrize("horizon", [1, 3])
def test_space_robot_value_gradient_matches_finite_differences(horizon, setting, monkeypatch):
    """J_v (k = 1, and k = 3 with policy-recomputed actions) of the payload-carrying relocate
    sub-mission through the differentiable observation and transition, float64 physics,
    actor and critic (the observation itself is float32). The thesis's joint torques are
    linear in the action; the default joint servo clips torques and rates, so there the
    actions are scaled down to stay inside the clips (their kinks break a finite
    difference, not the gradient)."""
    from warp_spacebot.envs.space_robot import THESIS_SETTINGS

    over = (
        {"env_overrides": dict(THESIS_SETTINGS, max_episode_steps=8)} if setting == "thesis" else {}
    )
    cfg = _tiny(("relocate-payload",), **over)
    tr = MissionOrchid(cfg)
    alg = tr.algs["relocate-payload"]
    if setting == "default":  # a near-still policy: states and actions inside the clips
        with torch.no_grad():
            last = [m for m in alg.actor.modules() if isinstance(m, torch.nn.Linear)][-1]
            last.weight.mul_(0.01)
            last.bias.mul_(0.01)
            alg.actor.distribution.std_param.fill_(1e-3)
    _rollouts_only(tr, monkeypatch)
    alg.critic.double().eval()
    alg.actor.double().eval()
    st = alg.storage
    obs, actions = st.observations.clone(), st.actions.clone()
    dones = st.dones.clone().bool().squeeze(-1)
    mean, std = (p.clone().double() for p in st.distribution_params[:2])
    u0 = obs["design_sample"].to(torch.float64)

    def j_v(shift):
        return alg.value_objective(
            u0 + shift, obs, actions.double(), dones, mean, std, horizon=horizon
        )

    shift = torch.zeros(u0.shape[-1], dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(j_v(shift), shift)
    scale = tr.space.tensor("scale")
    fd = torch.zeros_like(grad)
    with torch.no_grad():
        for j in range(len(fd)):
            e = torch.zeros_like(grad)
            e[j] = 0.02 * scale[j]
            fd[j] = (j_v(e) - j_v(-e)) / (2 * e[j])
    err = ((grad - fd) * scale).abs().max() / (fd * scale).abs().max()
    print(f"k={horizon} J_v grad", grad.tolist(), "FD", fd.tolist(), "rel err", float(err))
    assert (fd * scale).abs().max() > 1e-3
    assert err < 1e-3


def test_space_robot_design_gradient_splits_into_dynamics_kinematics_and_critic_input(
    monkeypatch,
):
    """On the space robot the design reaches J_v through the dynamics and the observation's
    forward kinematics, and with the design-input critic (an option) through its input too:
    every part is nonzero, they sum to J_v's gradient, the training logs them per sub-mission
    and iteration (the history and rsl_rl's scalars), and the default critic has no input
    part."""
    from warp_spacebot.training.orchid import VALUE_PATHS

    for option in (True, False):
        tr = MissionOrchid(_tiny(("relocate-payload",), critic_design_input=option))
        assert tr.cfg.critic_design_input is option
        _rollouts_only(tr, monkeypatch)
        info = tr.algs["relocate-payload"].design_record.info
        parts = {n: torch.tensor(info[f"grad_{n}"], dtype=torch.float64) for n in VALUE_PATHS}
        print(option, {n: round(float(g.norm()), 6) for n, g in parts.items()})
        assert float(parts["dynamics"].norm()) > 0 and float(parts["observation"].norm()) > 0
        assert (float(parts["critic_design"].norm()) > 0) is option
        total = tr.algs["relocate-payload"].design_record.grads[0]  # J_v's and J_vd's
        j_vd = torch.tensor(info["grad_J_vd"], dtype=torch.float64)
        assert torch.allclose(sum(parts.values()) + j_vd, total, rtol=1e-9, atol=1e-15)
        assert info["grad_J_v"] == pytest.approx(sum(parts.values()).tolist(), rel=1e-12)
    entry = tr.iterate()
    logged = entry["sub_missions"]["relocate-payload"]
    assert {f"grad_{n}" for n in (*VALUE_PATHS, "J_vd")} <= set(logged)


def test_committed_space_medium_run_loads_as_it_ran():
    """``results/space-medium``'s ORCHID run trained before issue 28: its ``config.json``
    names the design-input critic; the design-update fields it lacks map to what it ran with
    (Adam, unweighted J_vd), not to today's defaults; its checkpoint loads into that config
    and not into today's default (a state-only critic)."""
    from pathlib import Path

    from warp_spacebot.training.orchid import design_update_as_stored
    from warp_spacebot.training.orchid.mission_config import mission_config_as_stored

    run = Path(__file__).resolve().parents[3] / "results/space-medium/runs/inner-bp.orchid.s0"
    stored = json.loads((run / "config.json").read_text())
    fields = design_update_as_stored(stored["mission_orchid"])
    assert fields["design_optimizer"] == "adam" and fields["direct_samples"] == "unweighted"
    assert fields["critic_design_gradient"] is True and fields["design_samples"] == 2048
    small = dict(num_envs=2)  # the networks do not depend on the env count
    new = mission_orchid_config("inner-bp", "quick", env_overrides={"curriculum": True})
    new = dataclasses.replace(new, ppo=dataclasses.replace(new.ppo, **small))
    assert new.ppo.critic_obs_groups == ("critic",) and new.design_optimizer == "sgd"
    old = mission_config_as_stored(new, stored)
    assert old.ppo.critic_obs_groups == ("critic", "design") and old.critic_design_input
    assert old.design_optimizer == "adam" and old.direct_samples == "unweighted"
    tr = MissionOrchid(old)
    tr.load(run / "checkpoint.pt")
    assert tr.iteration == 80 and isinstance(tr.design_optimizer, torch.optim.Adam)
    with pytest.raises(RuntimeError, match="size mismatch"):
        MissionOrchid(new).load(run / "checkpoint.pt")


# ------------------------------------------------------------------------------ mission objective


def test_mission_design_step_ascends_the_summed_sub_mission_gradient(monkeypatch):
    """Each sub-mission's update records the gradient of its objective on its rollout; the
    design step sums them: the gradient of the summed objective on the same rollouts in one
    graph (:func:`mission_design_objective`). J_vd is left out here (its episodes are used up
    by the recording), J_v is the whole objective."""
    cfg = _tiny(direct_design_coef=0.0)
    tr = MissionOrchid(cfg)
    assert all(a.design_dist is tr.design_dist for a in tr.algs.values())
    _rollouts_only(tr, monkeypatch)
    recorded = {k: a.design_record for k, a in tr.algs.items()}
    total, parts = mission_design_objective(tr.algs)
    mean = tr.design_dist.mean
    per = {k: torch.autograd.grad(p[0], mean, retain_graph=True)[0] for k, p in parts.items()}
    (grad_total,) = torch.autograd.grad(total, mean)
    for k, g in per.items():
        assert g.abs().sum() > 0, f"no design gradient from {k}"
        assert torch.allclose(recorded[k].grads[0], g, rtol=1e-9, atol=1e-12), k
        assert recorded[k].objective == pytest.approx(float(parts[k][0].detach()), rel=1e-12)
        assert recorded[k].info["J_v"] == pytest.approx(parts[k][1]["J_v"], rel=1e-12)
    assert torch.allclose(grad_total, sum(per.values()), rtol=1e-9, atol=1e-12)
    assert not torch.allclose(per["relocate"], per["fine-manipulation"])
    # the design step: L_v times the sum of the recorded gradients, its norm capped
    before = mean.detach().clone()
    entry = tr.design_step()
    assert entry["grad"] == pytest.approx(grad_total.tolist(), rel=1e-9, abs=1e-12)
    assert entry["objective"] == pytest.approx(float(total.detach()), rel=1e-12)
    step = cfg.design_lr * grad_total
    step = step * min(1.0, cfg.design_max_step / float(step.norm()))
    assert torch.allclose(mean.detach() - before, step, rtol=1e-9, atol=1e-15)  # ascent
    with pytest.raises(RuntimeError, match="no design objective recorded"):
        tr.design_step()  # the records were used up
    # one whole mission iteration (rsl_rl's learn with the PPO update): one more step
    tr.iterate()
    assert tr.iteration == 1 and len(tr.history) == 1
    assert set(tr.history[0]["sub_missions"]["grasp"]) == {
        "J_v",
        "J_vd",
        "episodes",
        "mean_episode_return",
        "grad_J_v",
        "grad_dynamics",
        "grad_observation",
        "grad_critic_design",
        "grad_J_vd",
    }


# ------------------------------------------------------------------------------ run, outputs


@pytest.mark.slow
def test_tiny_mission_run_writes_outputs_usd_and_resumes(tmp_path):
    from pxr import Usd

    cfg = _tiny()
    res = train_mission_orchid(cfg, out_dir=tmp_path)
    for name in (
        "config.json",
        "report.json",
        "report.md",
        "design.usda",
        "design_trajectory.png",
        "checkpoint.pt",
    ):
        assert (tmp_path / name).is_file(), name
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["iterations"] == 2 and len(report["history"]) == 2
    # rsl_rl's tensorboard logs: one event file per sub-mission for the whole run (not one
    # per learn call), rsl_rl's own scalars plus the design entries, no model_<it>.pt
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    for key in SUB_MISSION_KEYS:
        events = list((tmp_path / key).glob("events.out.tfevents.*"))
        assert len(events) == 1, key
        assert not list((tmp_path / key).glob("model_*.pt")), key
        acc = EventAccumulator(str(events[0]))
        acc.Reload()
        tags = set(acc.Tags()["scalars"])
        assert {
            "Loss/value",
            "Loss/design_objective",
            "Loss/design_J_vd",
            "Loss/design_l2",
            "Loss/design_m_sc_std",
            "Perf/collection_time",
        } <= tags, key
        j_v = acc.Scalars("Loss/design_objective")
        assert [e.step for e in j_v] == [0, 1]
        assert [e.value for e in j_v] == pytest.approx(
            [h["sub_missions"][key]["J_v"] for h in report["history"]], rel=1e-6
        )
        # iteration 1's rollout was drawn from the design after iteration 0's step
        l2 = acc.Scalars("Loss/design_l2")[1].value
        assert l2 == pytest.approx(report["history"][0]["mean"][NAMES.index("l2")], rel=1e-6)
    assert set(report["scores"]) == set(SUB_MISSION_KEYS)
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["mission_orchid"]["ppo"]["num_envs"] == cfg.ppo.num_envs
    assert set(config["env"]) == set(SUB_MISSION_KEYS)
    # the USD robot is the final design
    stage = Usd.Stage.Open(str(tmp_path / "design.usda"))
    root = stage.GetDefaultPrim()
    dims = list(root.GetAttribute("spacebot:baseDims").Get())
    assert dims == pytest.approx([res.design[n] for n in ("dx", "dy", "dz")], rel=1e-6)
    mass = root.GetAttribute("spacebot:baseMass").Get()
    assert mass == pytest.approx(res.design["m_sc"], rel=1e-6)
    links = list(root.GetAttribute("spacebot:linkLengths").Get())
    assert links[1:4] == pytest.approx([res.design[n] for n in ("l2", "l3", "l4")], rel=1e-6)
    robot = mission_robot("inner-bp", res.design)
    assert robot.base_dims == pytest.approx(tuple(dims), rel=1e-6)
    # save/load round trip restores the shared distribution, its optimiser and the runners
    fresh = MissionOrchid(cfg)
    assert not torch.equal(fresh.design_dist.mean, res.trainer.design_dist.mean)
    fresh.load(tmp_path / "checkpoint.pt")
    assert torch.equal(fresh.design_dist.mean, res.trainer.design_dist.mean)
    assert torch.equal(fresh.design_dist.log_std, res.trainer.design_dist.log_std)
    assert fresh.design_optimizer.state_dict() == res.trainer.design_optimizer.state_dict()
    a, b = fresh.algs["grasp"].actor, res.trainer.algs["grasp"].actor
    assert all(torch.equal(x, y) for x, y in zip(a.parameters(), b.parameters()))
    assert fresh.iteration == 2
    # a rerun in the same folder resumes (two more iterations, not four)
    res2 = train_mission_orchid(cfg, out_dir=tmp_path, iterations=3)
    assert res2.report["iterations"] == 3 and len(res2.report["history"]) == 3
    assert res2.report["history"][:2] == report["history"]
    steps = set()  # the resumed run logs iteration 2 (a new event file of the new runner)
    for f in (tmp_path / "grasp").glob("events.out.tfevents.*"):
        acc = EventAccumulator(str(f))
        acc.Reload()
        steps |= {e.step for e in acc.Scalars("Loss/design_objective")}
    assert steps == {0, 1, 2}


def test_config_checks_fields():
    with pytest.raises(ValueError, match="mission"):
        MissionOrchidConfig(mission="mars")
    with pytest.raises(ValueError, match="sub_missions"):
        MissionOrchidConfig(sub_missions=("relocate", "dock"))
    with pytest.raises(ValueError, match="preset"):
        mission_orchid_config("inner-bp", "huge")
    cfg = mission_orchid_config("outer-bp", "quick", seed=3, iterations=5)
    assert cfg.ppo.seed == 3 and cfg.ppo.max_iterations == 5
    assert cfg.env_cfg("relocate").start == "shell"  # the registry defaults
    assert cfg.env_cfg("grasp").max_episode_steps is None
    assert dataclasses.replace(cfg, nm=6).env_cfg("grasp").resolved_design().nm == 6
    thesis = mission_orchid_config("pm", "thesis")  # sec. 5.1.6 budget, table 5.4's 100 episodes
    assert thesis.ppo.max_iterations == 4000 and thesis.eval_episodes == 100
    assert thesis.ppo.num_envs * thesis.ppo.num_steps_per_env == 2500


@pytest.mark.slow
def test_compare_mission_tiny_and_cli(tmp_path):
    res = compare_mission("inner-bp", seed=0, out_dir=tmp_path / "cmp", tiny=True)
    assert set(res["orchid"]["scores"]) == set(res["tadah"]["scores"]) == set(SUB_MISSION_KEYS)
    for side in ("orchid", "tadah"):
        for s in res[side]["scores"].values():
            assert s["mean_return"] <= s["max_return"] and 0.0 <= s["success_rate"] <= 1.0
    tadah = default_design("inner_bp")
    assert res["tadah"]["design"]["m_sc"] == tadah.base_mass
    assert res["orchid"]["design"] != res["tadah"]["design"]
    assert json.loads((tmp_path / "cmp" / "compare.json").read_text())["wins"] == res["wins"]
    assert (tmp_path / "cmp" / "orchid" / "design.usda").is_file()
    # the CLI: a mission name without sub-mission runs the hard-gated mission
    out = tmp_path / "cli"  # --out is the run folder
    assert (
        cli.main(["orchid", "--task", "space-robot/pm", "--iterations", "1", "--out", str(out)])
        == 0
    )
    report = json.loads((out / "report.json").read_text())
    assert report["mission"] == "pm" and report["iterations"] == 1


def test_single_sub_mission_orchid_runs_on_the_space_robot():
    """The classic entrypoint on one sub-mission: DesignVecEnv, the context group and the
    space-robot design space work through ``train_orchid`` too."""
    from warp_spacebot.training.orchid import orchid_config, train_orchid
    from warp_spacebot.training.ppo import TINY

    cfg = orchid_config(
        "space-robot/outer-bp/grasp",
        "quick",
        env_overrides={"max_episode_steps": 8, "check_feasibility": False},
    )
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **TINY))
    res = train_orchid(cfg, eval_envs=2)
    assert set(res.design) == set(NAMES)
    assert len(res.history) == 2 and all(h["grad_J_v"] != [0.0] * 7 for h in res.history)


def test_chained_evaluation_flies_the_whole_mission_with_one_robot():
    """With ``carry_state`` every sub-mission after the first starts where the same robot's
    previous one ended: the first sub-mission scores as in the per-sub-mission evaluation, the
    later ones differ (they do not start from their own start conditions)."""
    from warp_spacebot.control.mission_runner import MissionRunner
    from warp_spacebot.envs.space_robot import SpaceRobotConfig

    cfg = mission_orchid_config("inner-bp", "tiny", eval_episodes=3)
    nv = 6 + cfg.nm
    rng = torch.Generator().manual_seed(0)
    push = torch.rand(nv, generator=rng) * 2 - 1  # a constant command: the robot moves

    def policy(obs):
        return push.expand(obs["policy"].shape[0], nv).clone()

    pols = {k: policy for k in SUB_MISSION_KEYS}
    plain = evaluate_mission(cfg, None, pols)
    chained = evaluate_mission(cfg, None, pols, carry_state=True)
    assert list(chained) == list(SUB_MISSION_KEYS)
    assert chained["relocate"] == plain["relocate"]
    later = [
        k
        for k in tuple(SUB_MISSION_KEYS)[1:]
        if chained[k]["mean_return"] != pytest.approx(plain[k]["mean_return"], rel=1e-6)
    ]
    assert later, (plain, chained)
    with pytest.raises(ValueError, match="every sub-mission"):
        evaluate_mission(
            dataclasses.replace(cfg, sub_missions=("relocate",)), None, pols, carry_state=True
        )
    configs = {
        k: SpaceRobotConfig(mission="inner_bp", sub_mission=k, num_envs=2) for k in SUB_MISSION_KEYS
    }
    with pytest.raises(ValueError, match="not both"):
        MissionRunner("inner-bp", pols, configs=configs, max_episode_steps=5)
    with pytest.raises(ValueError, match="num_envs differ"):
        MissionRunner(
            "inner-bp",
            pols,
            configs={**configs, "grasp": dataclasses.replace(configs["grasp"], num_envs=3)},
        )


def test_the_report_note_says_which_env_settings_ran():
    """The quick preset runs the registry's sub-missions, the thesis preset the thesis's."""
    from warp_spacebot.training.orchid.mission_report import env_note

    assert env_note(mission_orchid_config("pm", "quick")).startswith(
        "the registry's default sub-missions"
    )
    assert env_note(mission_orchid_config("pm", "thesis")).startswith("the thesis's settings")
    tiny = env_note(mission_orchid_config("pm", "tiny"))
    assert tiny.startswith("the registry's default") and "max_episode_steps=8" in tiny
    over = mission_orchid_config(
        "pm", "thesis", sub_mission_overrides={"grasp": {"max_episode_steps": 50}}
    )
    assert env_note(over) == (
        "the thesis's settings (sec. 3.2.4, `SpaceRobotConfig.thesis()`) with "
        "grasp: max_episode_steps=50."
    )
