"""ORCHID (issue 7): CELU bounding, J_v gradients vs finite differences, the design step,
OnPolicyRunner training with checkpoints, the CLI, and the CartPole physics check."""

import dataclasses
import json
import math

import pytest
import torch

from warp_spacebot import cli
from warp_spacebot.envs.adapters import RslRlVecEnv
from warp_spacebot.envs.registry import make
from warp_spacebot.training.design_space import (
    DesignDistribution,
    DesignEntry,
    DesignSpace,
    celu_bound,
    design_space_for,
    space_robot_design_space,
)
from warp_spacebot.training.orchid import (
    DesignVecEnv,
    OrchidPPO,
    make_orchid_runner,
    orchid_config,
    train_orchid,
)
from warp_spacebot.training.ppo import TINY


def _tiny(task, **kw):
    """An ORCHID config with the PPO smoke budget."""
    cfg = orchid_config(task, "quick", **kw)
    tiny = {**TINY, "logger": "tensorboard"}
    return dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **tiny))


def _collect(runner):
    """One rsl_rl rollout (as OnPolicyRunner.learn does), without the update."""
    alg, env = runner.alg, runner.env
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(runner.cfg["num_steps_per_env"]):
            actions = alg.act(obs)
            obs, rew, dones, extras = env.step(actions)
            alg.process_env_step(obs, rew, dones, extras)
    st = alg.storage
    mean, std = (p.clone() for p in st.distribution_params[:2])
    return (
        st.observations.clone(),
        st.actions.clone(),
        st.dones.clone().bool().squeeze(-1),
        mean,
        std,
    )


# ------------------------------------------------------------------------------ design space


def test_celu_keeps_designs_in_bounds_with_nonzero_gradients():
    low = torch.tensor([0.1, 0.5, -math.inf])
    high = torch.tensor([20.0, math.inf, 2.0])
    alpha = torch.tensor([0.05, 0.1, 0.2])
    # beyond ~30 alpha the exponential tail rounds onto the bound in float64; stay inside that
    u = (
        torch.stack(
            [
                torch.linspace(-1.0, 21.0, 2001),
                torch.linspace(-2.0, 30.0, 2001),
                torch.linspace(-30.0, 7.0, 2001),
            ],
            -1,
        )
        .double()
        .requires_grad_(True)
    )
    v = celu_bound(u, low, high, alpha)
    assert bool((v > low.double()).all() and (v < high.double()).all())
    (g,) = torch.autograd.grad(v.sum(), u)
    assert bool((g > 0).all()) and bool((g <= 1 + 1e-12).all())
    inside = (u > (low + alpha).double()) & (u < (high - alpha).double())
    assert torch.allclose(v[inside], u[inside])
    assert torch.allclose(g[inside], torch.ones((), dtype=torch.float64))
    # C1 at the joint low + alpha: the slope tends to 1 from below
    j = torch.tensor([[0.15 - 1e-7, 0.6, 0.0]], dtype=torch.float64, requires_grad=True)
    (gj,) = torch.autograd.grad(celu_bound(j, low, high, alpha).sum(), j)
    assert abs(float(gj[0, 0]) - 1.0) < 1e-5
    # far outside: still within the closed box
    far = celu_bound(torch.tensor([[-1e3, -1e3, 1e3]], dtype=torch.float64), low, high, alpha)
    assert float(far[0, 0]) >= 0.1 and float(far[0, 1]) >= 0.5 and float(far[0, 2]) <= 2.0


def test_design_distribution_starts_at_the_initial_design_and_samples_in_bounds():
    space = DesignSpace(
        (
            DesignEntry("pole_length", 0.1, 20.0, 0.12, 0.5, alpha=0.05),
            DesignEntry("cart_mass", 0.1, 20.0, 1.0, 0.1),
        )
    )
    dist = DesignDistribution(space)
    assert torch.allclose(dist.design(), torch.tensor([0.12, 1.0], dtype=torch.float64))
    v, u = dist.sample(10_000, torch.Generator().manual_seed(0))
    assert bool((v > 0.1).all() and (v < 20.0).all())
    assert torch.allclose(dist.bound(u), v)
    assert torch.allclose(dist.reparameterise(u), u)  # same values, now differentiable
    assert abs(float(u[:, 1].std()) - 0.1) < 0.01
    assert space_robot_design_space(5).names == ("l2", "l3", "l4", "dx", "dy", "dz", "m_sc")
    assert space_robot_design_space(7).dim == 9
    assert design_space_for("Pendulum-v1").names == ("mass", "length")


# ------------------------------------------------------------------------------ J_v gradients


@pytest.mark.parametrize("k", [1, 3])
def test_value_objective_gradient_matches_finite_differences(k):
    """dJ_v/d(design offset) through the Warp bridge (and the policy for k = 3) vs central FD."""
    cfg = _tiny("Pendulum-v1", horizon=k)
    ppo = dataclasses.replace(cfg.ppo, actor_obs_groups=("policy", "design"))
    cfg = dataclasses.replace(cfg, ppo=ppo)
    runner = make_orchid_runner(cfg)
    alg = runner.alg
    obs, actions, dones, mean, std = _collect(runner)
    alg.actor.double()
    alg.critic.double()
    base = obs["design_sample"]

    def j_v(delta):
        return alg.value_objective(base + delta, obs, actions, dones, mean, std)

    delta = torch.zeros(2, dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(j_v(delta), delta)
    h = 1e-4
    eye = torch.eye(2, dtype=torch.float64)
    fd = torch.stack([(j_v(h * e) - j_v(-h * e)) / (2 * h) for e in eye])
    print(f"k={k}: autograd {grad.tolist()}  finite differences {fd.tolist()}")
    assert float(grad.abs().max()) > 1e-4
    assert torch.allclose(grad, fd.detach(), rtol=2e-3, atol=1e-6)


def test_critic_design_gradient_switch_removes_exactly_the_critic_input_path():
    """J_v's gradient = physics path + the critic's design-input path; with
    ``critic_design_gradient=False`` only the physics path is left."""
    runner = make_orchid_runner(_tiny("Pendulum-v1"))
    alg = runner.alg
    obs, actions, dones, mean, std = _collect(runner)
    alg.actor.double()
    alg.critic.double()
    base = obs["design_sample"]

    def grad(switch):
        alg.critic_design_gradient = switch
        delta = torch.zeros(2, dtype=torch.float64, requires_grad=True)
        j = alg.value_objective(base + delta, obs, actions, dones, mean, std)
        return torch.autograd.grad(j, delta)[0]

    full, physics = grad(True), grad(False)
    # the critic-input path alone: next states fixed, the design differentiable
    t_len, n = actions.shape[:2]
    b = t_len * n
    delta = torch.zeros(2, dtype=torch.float64, requires_grad=True)
    design = alg.design_rows((base + delta).reshape(b, -1))
    with torch.no_grad():
        s_next = alg.env.env.transition(
            obs["state"].reshape(b, -1), alg.env.env_actions(actions.reshape(b, -1)), design
        )
    nxt = alg._groups(s_next, design, obs.reshape(b), alg.critic)
    critic_path = torch.autograd.grad(alg.critic(nxt).mean(), delta)[0]
    print(f"dJ_v/dv full {full.tolist()} physics {physics.tolist()} critic {critic_path.tolist()}")
    assert float(physics.abs().max()) > 0 and float(critic_path.abs().max()) > 0
    assert torch.allclose(full, physics + critic_path, rtol=1e-6, atol=1e-12)
    with pytest.raises(ValueError, match="critic_design_gradient"):
        orchid_config("Pendulum-v1", critic_design_gradient=1)


def test_horizon_three_adds_the_policy_path():
    """k = 3 re-simulates through recomputed actions: a different gradient than k = 1, and the
    same value where every window starts at the stored state (k = 1 on the first steps)."""
    runner = make_orchid_runner(_tiny("Pendulum-v1", horizon=3))
    alg = runner.alg
    obs, actions, dones, mean, std = _collect(runner)
    grads = []
    for k in (1, 3, "episode"):
        delta = torch.zeros(2, dtype=torch.float64, requires_grad=True)
        j = alg.value_objective(
            obs["design_sample"] + delta, obs, actions, dones, mean, std, horizon=k
        )
        grads.append(torch.autograd.grad(j, delta)[0])
    print("dJ_v/dv for k = 1, 3, episode:", [g.tolist() for g in grads])
    assert not torch.allclose(grads[0], grads[1], rtol=1e-3)
    # the first stored step has a one-step window for every k
    one = {
        k: alg.value_objective(
            obs["design_sample"][:1], obs[:1], actions[:1], dones[:1], mean[:1], std[:1], horizon=k
        )
        for k in (1, 3)
    }
    assert torch.allclose(one[1], one[3])


def test_design_samples_estimates_j_v_on_a_random_subset():
    """J_v on all transitions when the subset covers them, a seeded (reproducible) estimate
    of the same mean on fewer, a clear error off horizon 1."""
    runner = make_orchid_runner(_tiny("Pendulum-v1"))
    alg = runner.alg
    obs, actions, dones, mean, std = _collect(runner)
    alg.actor.double()
    alg.critic.double()
    u = obs["design_sample"].clone().requires_grad_(True)
    full = alg.value_objective(u, obs, actions, dones, mean, std)
    b = actions.shape[0] * actions.shape[1]
    alg.design_samples = b  # every transition, in another order
    assert float(alg.value_objective(u, obs, actions, dones, mean, std).detach()) == pytest.approx(
        float(full.detach()), rel=1e-12
    )
    alg.design_samples = b // 4
    estimates = []
    for seed in (0, 0, 1):
        torch.manual_seed(seed)
        j = alg.value_objective(u, obs, actions, dones, mean, std)
        (g,) = torch.autograd.grad(j, u)
        assert bool(torch.isfinite(g).all()) and int((g.abs().sum(-1) > 0).sum()) <= b // 4
        estimates.append(float(j.detach()))
    assert estimates[0] == estimates[1] != estimates[2]  # seeded; another seed, other rows
    with pytest.raises(ValueError, match="design_samples=8 with horizon=3"):
        orchid_config("Pendulum-v1", "quick", horizon=3, design_samples=8)
    with pytest.raises(ValueError, match="design_samples"):
        orchid_config("Pendulum-v1", "quick", design_samples=0)


def test_design_step_with_frozen_networks_raises_value_objective():
    cfg = dataclasses.replace(_tiny("Pendulum-v1"), direct_design_coef=0.0, design_lr=1e-2)
    runner = make_orchid_runner(cfg)
    alg = runner.alg
    obs, actions, dones, mean, std = _collect(runner)
    dist = alg.design_dist
    eps = ((obs["design_sample"] / dist.scale - dist.mean) / dist.std).detach()

    def j_v():  # J_v at the current parameters with this rollout's design noise held fixed
        with torch.no_grad():
            u = dist.scale * (dist.mean + dist.std * eps)
            return float(alg.value_objective(u, obs, actions, dones, mean, std))

    nets = [p.detach().clone() for p in (*alg.actor.parameters(), *alg.critic.parameters())]
    before = j_v()
    info = alg.design_step()
    after = j_v()
    print(f"J_v before {before:.6f} after one design step {after:.6f}")
    assert abs(info["design_J_v"] - before) < 1e-6
    assert after > before
    for p, q in zip(nets, (*alg.actor.parameters(), *alg.critic.parameters())):
        assert torch.equal(p, q)


# ------------------------------------------------------------------------------ runner


def test_orchid_trains_through_on_policy_runner_and_checkpoints_round_trip(tmp_path):
    runner = make_orchid_runner(_tiny("CartPole-Thesis-v0"), log_dir=str(tmp_path))
    alg = runner.alg
    assert isinstance(alg, OrchidPPO) and isinstance(runner.env, DesignVecEnv)
    assert alg.critic.obs_dim == 4 + 2  # the critic reads the design group
    runner.learn(num_learning_iterations=2)
    assert len(alg.design_history) == 2
    assert sorted(p.name for p in tmp_path.glob("model_*.pt")) == ["model_0.pt", "model_1.pt"]
    assert json.loads((tmp_path / "config.json").read_text())["orchid"]["horizon"] == 1
    # every env draws its own design per episode, inside the bounds
    d = runner.env.env.design
    assert d.unique(dim=0).shape[0] == d.shape[0] and bool((d > 0.1).all())

    fresh = make_orchid_runner(_tiny("CartPole-Thesis-v0"))
    assert not torch.equal(fresh.alg.design_dist.mean, alg.design_dist.mean)
    fresh.load(str(tmp_path / "model_1.pt"))
    for name in ("mean", "log_std"):
        assert torch.equal(getattr(fresh.alg.design_dist, name), getattr(alg.design_dist, name))
    s_old = alg.design_optimizer.state_dict()["state"]
    s_new = fresh.alg.design_optimizer.state_dict()["state"]
    assert all(torch.equal(s_old[i]["exp_avg"], s_new[i]["exp_avg"]) for i in s_old)
    assert fresh.alg.design_history == alg.design_history
    fresh.learn(num_learning_iterations=1)  # and training goes on from there


def test_train_orchid_resumes_from_its_checkpoints(tmp_path):
    """An interrupted run (2 of 4 iterations) continues from its latest checkpoint: the design
    trajectory of the first part is kept, training goes on to 4 iterations in all, and another
    config in the same folder is refused."""
    cfg = dataclasses.replace(_tiny("CartPole-Thesis-v0"), design_lr=0.2)
    out = str(tmp_path / "run")
    first = train_orchid(cfg, iterations=2, out_dir=out)
    assert len(first.history) == 2
    saved = torch.load(tmp_path / "run" / "model_1.pt", weights_only=True)
    assert saved["design_history"] == first.history
    again = train_orchid(cfg, iterations=4, out_dir=out)
    assert again.runner.current_learning_iteration == 3
    assert len(again.history) == 4 and again.history[:2] == first.history
    assert (tmp_path / "run" / "model_3.pt").is_file()
    done = train_orchid(cfg, iterations=4, out_dir=out)  # finished: nothing left to train
    assert len(done.history) == 4 and done.history == again.history
    # steps and seconds span the same 4 iterations (the clock is saved with the checkpoints)
    assert again.resumed_iterations == 2 and done.resumed_iterations == 4
    assert again.env_steps == 2 * first.env_steps and again.seconds > first.seconds > 0
    assert done.seconds == again.seconds
    # a truncated newest checkpoint (a full disk, a killed copy) is skipped with a warning
    previous = max(
        int(p.stem[6:]) for p in (tmp_path / "run").glob("model_*.pt") if p.name != "model_3.pt"
    )
    data = (tmp_path / "run" / "model_3.pt").read_bytes()
    (tmp_path / "run" / "model_3.pt").write_bytes(data[: len(data) // 3])
    with pytest.warns(UserWarning, match=r"skipping checkpoint '.*model_3\.pt' cannot be loaded"):
        redone = train_orchid(cfg, iterations=4, out_dir=out)
    assert redone.resumed_iterations == previous + 1 and len(redone.history) == 4
    with pytest.raises(ValueError, match="another config"):
        train_orchid(dataclasses.replace(cfg, design_lr=0.1), iterations=4, out_dir=out)


def test_orchid_refuses_plain_adapters_and_uniform_design_sampling():
    cfg = _tiny("CartPole-Thesis-v0")
    from rsl_rl.runners import OnPolicyRunner

    from warp_spacebot.training.orchid import rsl_rl_cfg

    with pytest.raises(TypeError, match="DesignVecEnv"):
        OnPolicyRunner(RslRlVecEnv(make("CartPole-Thesis-v0", num_envs=4)), rsl_rl_cfg(cfg))
    with pytest.raises(ValueError, match="design_low"):
        DesignVecEnv(
            make("CartPoleSameMaterial-Thesis-v0", num_envs=4), design_space_for("CartPole-v1")
        )


def test_cli_orchid_writes_config_checkpoints_figure_and_report(tmp_path, capsys):
    rc = cli.main(
        [
            "orchid",
            "--task",
            "Pendulum-v1",
            "--horizon",
            "3",
            "--preset",
            "quick",
            "--iterations",
            "2",
            "--out",
            str(tmp_path / "run"),
        ]
    )
    assert rc == 0
    run = tmp_path / "run"  # --out is the run folder
    for name in ("config.json", "design_trajectory.png", "report.json", "report.md", "model_1.pt"):
        assert (run / name).is_file(), name
    report = json.loads((run / "report.json").read_text())
    assert report["horizon"] == 3 and len(report["history"]) == 2
    assert set(report["design"]) == {"mass", "length"}
    assert "final design" in capsys.readouterr().out
    rc = cli.main(
        [
            "orchid",
            "--task",
            "Pendulum-v1",
            "--iterations",
            "1",
            "--out",
            str(tmp_path / "physics"),
            "--physics-gradient-only",
        ]
    )
    assert rc == 0
    written = json.loads((tmp_path / "physics" / "config.json").read_text())
    assert written["orchid"]["critic_design_gradient"] is False


# ------------------------------------------------------------------------------ physics


def test_cartpole_orchid_lengthens_a_short_pole():
    """Longer poles fall more slowly (angular acceleration ~ 1 / length), so balancing gets
    easier: from a short 0.4 m pole ORCHID should lengthen it."""
    space = DesignSpace(
        (
            DesignEntry("cart_mass", 0.1, 20.0, 1.0, 0.1, alpha=0.05),
            DesignEntry("pole_length", 0.1, 20.0, 0.4, 0.05, alpha=0.05),
        )
    )
    cfg = orchid_config("CartPole-Thesis-v0", "quick", design_space=space)
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, seed=1))
    res = train_orchid(cfg, iterations=20)
    lengths = [h["mean"][1] for h in res.history]
    print(
        f"pole length [m]: start 0.400, after 10 iterations {lengths[9]:.3f}, after 20 "
        f"{lengths[-1]:.3f} (std {res.design_std['pole_length']:.3f}); cart mass "
        f"{res.design['cart_mass']:.3f} kg; eval mean return {res.metrics['mean_return']:.0f}"
    )
    assert lengths[-1] > 0.4 + 0.3


def test_bench_orchid_quick_writes_ratios(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_orchid.py"
    spec = importlib.util.spec_from_file_location("bench_orchid", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--quick", "--iterations", "1", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "orchid.json").read_text())
    names = [r["name"] for r in data["rows"]]
    assert names == ["ppo", "orchid_k1", "orchid_k3"] and data["errors"] == []
    assert all(r["seconds"] > 0 and r["ratio_to_ppo"] > 0 for r in data["rows"])


# ------------------------------------------------------------------------------ PID (algorithm 2)


def test_pid_gains_are_per_episode_and_drive_the_actions():
    runner = make_orchid_runner(_tiny("CartPoleContinuous-Thesis-v0", controller="pid"))
    obs, actions, dones, mean, std = _collect(runner)
    gains = obs["pid_gains"]  # (T, N, 3)
    same = (gains[1:] == gains[:-1]).all(-1)
    assert bool(same[~dones[:-1]].all())  # constant within an episode
    assert bool((~same[dones[:-1]]).all())  # redrawn at every reset
    x = obs["policy"]
    law = (
        gains[..., 0] * x[..., 2]
        + gains[..., 1] * obs["pid_integral"][..., 0]
        + gains[..., 2] * x[..., 3]
    )
    assert torch.allclose(actions[..., 0], law, atol=1e-6)
    # the re-simulated J_v runs with the PID law inside the window
    j = runner.alg.value_objective(obs["design_sample"], obs, actions, dones, mean, std, horizon=3)
    assert torch.isfinite(j)


def test_pid_resimulation_integrates_the_error_along_the_window():
    """With k = "episode" every window starts at its episode's first step, so only the stored
    integral there may be used: the re-simulation integrates the error of its own states after
    it. Corrupting every other stored integral must not change the re-simulated next states,
    which (at the stored design) equal the rollout's."""
    runner = make_orchid_runner(_tiny("CartPoleContinuous-Thesis-v0", controller="pid"))
    obs, actions, dones, mean, std = _collect(runner)
    assert float(obs["pid_gains"][..., 1].abs().min()) > 1e-4  # k_I != 0: the integral acts
    starts = torch.zeros_like(dones)
    starts[0] = True
    starts[1:] = dones[:-1]
    corrupt = obs.clone()
    corrupt["pid_integral"] = torch.where(
        starts.unsqueeze(-1), obs["pid_integral"], obs["pid_integral"] + 5.0
    )
    alg = runner.alg
    t_len, n = actions.shape[:2]
    design = alg.design_rows(obs["design_sample"].reshape(t_len * n, -1))
    x = alg._resimulate(obs["state"], design, corrupt, actions, dones, mean, std, "episode")
    clean = alg._resimulate(obs["state"], design, obs, actions, dones, mean, std, "episode")
    assert torch.equal(x, clean)
    x = x.reshape(t_len, n, -1)
    keep = ~dones[:-1]  # rows whose next state is the stored one
    assert int(keep.sum()) > 0
    # using the corrupted integrals inside the window would be off by ~0.1-0.3
    err = (x[:-1][keep] - obs["state"][1:][keep].to(x.dtype)).abs().max()
    assert float(err) < 1e-9, float(err)


@pytest.mark.parametrize("k", [2, 3])
def test_mlp_resimulation_at_the_stored_design_reproduces_the_rollout(k):
    """k-step windows replay the window's first stored action, then the policy's mean plus the
    stored Gaussian noise: at the stored design every next state is the rollout's."""
    runner = make_orchid_runner(_tiny("CartPoleContinuous-Thesis-v0"))
    obs, actions, dones, mean, std = _collect(runner)
    alg = runner.alg
    t_len, n = actions.shape[:2]
    with torch.no_grad():
        design = alg.design_rows(obs["design_sample"].reshape(t_len * n, -1))
        x = alg._resimulate(obs["state"], design, obs, actions, dones, mean, std, k)
    x = x.reshape(t_len, n, -1)
    keep = ~dones[:-1]
    err = (x[:-1][keep] - obs["state"][1:][keep].to(x.dtype)).abs().max()
    # float32 actions recomputed from float32 observations: a few ulp of the action
    assert float(err) < 1e-5, float(err)


def test_pid_gains_move_on_cartpole():
    cfg = orchid_config("CartPoleContinuous-Thesis-v0", "quick", controller="pid")
    res = train_orchid(cfg, iterations=15)
    actor = res.runner.alg.actor
    start = torch.tensor([1.0, 0.0, 0.1])
    moved = (actor.gain_mean.detach() - start).abs()
    print(
        f"PID gains (k_P, k_I, k_D) {actor.gain_mean.tolist()} from {start.tolist()}; design "
        f"{res.design}; eval mean return {res.metrics['mean_return']:.0f}"
    )
    assert float(moved.max()) > 0.2


def test_thesis_preset_is_section_5_1_6():
    cfg = orchid_config("Pendulum-v1", "thesis")
    p = cfg.ppo
    assert p.num_envs * p.num_steps_per_env == 2500 and p.max_iterations == 4000  # p, o
    assert p.num_learning_epochs == 4 and p.learning_rate == 7e-4 and cfg.design_lr == 7e-2
    assert p.actor_hidden_dims == (64, 64, 64) and p.activation == "tanh"
    assert "design" in p.critic_obs_groups
    with pytest.raises(ValueError, match="horizon"):
        orchid_config("Pendulum-v1", "quick", horizon=0)
    with pytest.raises(ValueError, match="preset"):
        orchid_config("Pendulum-v1", "fast")
