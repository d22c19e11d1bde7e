"""ORCHID (issue 7): CELU bounding, J_v gradients vs finite differences, the design step,
OnPolicyRunner training with checkpoints, the CLI, and the CartPole physics check."""

import copy
import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from warp_spacebot import cli
from warp_spacebot.envs.adapters import RslRlVecEnv
from warp_spacebot.envs.registry import make
from warp_spacebot.training.orchid import (
    VALUE_PATHS,
    DesignVecEnv,
    OrchidPPO,
    make_orchid_runner,
    orchid_config,
    train_orchid,
)
from warp_spacebot.training.orchid.design_space import (
    DesignDistribution,
    DesignEntry,
    DesignSpace,
    celu_bound,
    design_space_for,
    space_robot_design_space,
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
    """dJ_v/d(design offset) through the Warp bridge (and the policy for k = 3) vs central FD.

    The state-only critic leaves the simulator's gradient alone (~5e-3): the observations are
    float32, whose rounding is ~1 % of it in a difference of step 1e-4, so h = 1e-3 (where
    the FD agrees to ~1e-3 of the gradient, against ~3e-2 at 1e-4)."""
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
    h = 1e-3
    eye = torch.eye(2, dtype=torch.float64)
    fd = torch.stack([(j_v(h * e) - j_v(-h * e)) / (2 * h) for e in eye])
    print(f"k={k}: autograd {grad.tolist()}  finite differences {fd.tolist()}")
    assert float(grad.abs().max()) > 1e-4
    assert torch.allclose(grad, fd.detach(), rtol=2e-3, atol=1e-6)


def test_value_gradient_splits_into_its_paths_and_the_switch_keeps_the_dynamics():
    """With the design-input critic, J_v's gradient = dynamics path + the critic's design-input
    path (the pendulum's observation does not depend on the design: that path is 0), each
    path's part as :meth:`OrchidPPO.value_objective` hands it out (``paths``) equal to the
    gradient with the other paths detached, and ``critic_design_gradient=False`` leaves the
    dynamics path only. The default critic reads the state only."""
    assert make_orchid_runner(_tiny("Pendulum-v1")).alg.critic.obs_dim == 3
    runner = make_orchid_runner(_tiny("Pendulum-v1", critic_design_input=True))
    alg = runner.alg
    assert alg.critic.obs_dim == 3 + 2
    obs, actions, dones, mean, std = _collect(runner)
    alg.actor.double()
    alg.critic.double()
    base = obs["design_sample"]

    def grad(switch=True, detach=()):
        alg.critic_design_gradient = switch
        delta = torch.zeros(2, dtype=torch.float64, requires_grad=True)
        taps = {}
        j = alg.value_objective(base + delta, obs, actions, dones, mean, std, detach=detach,
                                paths=taps)  # fmt: skip
        (g,) = torch.autograd.grad(j, delta, retain_graph=True, allow_unused=True)
        g = torch.zeros_like(delta) if g is None else g
        parts = {}
        for name, tap in taps.items():
            (at,) = torch.autograd.grad(j, tap, retain_graph=True, allow_unused=True)
            at = torch.zeros_like(tap) if at is None else at  # a path the env has not
            parts[name] = torch.autograd.grad(tap, delta, at, retain_graph=True)[0]
        return g, parts

    full, parts = grad()
    assert set(parts) == {"dynamics", "observation", "critic_design"}
    print(f"dJ_v/dv full {full.tolist()} parts { {k: v.tolist() for k, v in parts.items()} }")
    assert (
        float(parts["dynamics"].abs().max()) > 0 and float(parts["critic_design"].abs().max()) > 0
    )
    assert float(parts["observation"].abs().max()) == 0.0
    assert torch.allclose(full, sum(parts.values()), rtol=1e-9, atol=1e-15)
    for name in parts:
        others = tuple(n for n in parts if n != name)
        alone, _ = grad(detach=others)
        assert torch.allclose(alone, parts[name], rtol=1e-9, atol=1e-15), name
    physics, only = grad(switch=False)
    assert set(only) == {"dynamics"}
    assert torch.allclose(physics, parts["dynamics"], rtol=1e-9, atol=1e-15)
    with pytest.raises(ValueError, match="critic_design_gradient"):
        orchid_config("Pendulum-v1", critic_design_gradient=1)
    with pytest.raises(ValueError, match="detach"):
        alg.value_objective(base, obs, actions, dones, mean, std, detach=("critic",))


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
    # the state-only critic's (simulator's) gradient is ~5e-3: L_v = 1 steps ~5e-3 scale units
    cfg = dataclasses.replace(_tiny("Pendulum-v1"), direct_design_coef=0.0, design_lr=1.0)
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


def test_design_step_follows_the_gradient_and_a_zero_gradient_does_not_drift():
    """The default step (algorithm 1, line 14) is ``L_v * grad``, capped at
    ``design_max_step``: proportional to the gradient below the cap, the direction kept above
    it, and an entry whose true gradient is zero, whose estimate is zero-mean noise of 1e-6,
    stays where it is. Adam (the rule before issue 28) walks that entry by ~L_v per update."""
    cfg = dataclasses.replace(_tiny("Pendulum-v1"), design_lr=0.1)
    assert cfg.design_optimizer == "sgd" and cfg.design_max_step == pytest.approx(0.07)

    def steps(alg, grads):
        dist = alg.design_dist
        start = dist.mean.detach().clone()
        for g in grads:
            alg.design_gradients = lambda g=g: (0.0, (g, torch.zeros_like(dist.log_std)), {
                "J_v": 0.0, "J_vd": 0.0, "episodes": 0,
                **{f"grad_{n}": [0.0, 0.0] for n in ("J_v", *VALUE_PATHS, "J_vd")},
            })  # fmt: skip
            alg.design_step()
        return dist.mean.detach() - start

    alg = make_orchid_runner(cfg).alg
    one = steps(alg, [torch.tensor([0.1, -0.2], dtype=torch.float64)])
    two = steps(alg, [torch.tensor([0.2, -0.4], dtype=torch.float64)])
    assert torch.allclose(one, torch.tensor([0.01, -0.02], dtype=torch.float64), rtol=1e-12)
    assert torch.allclose(two, 2 * one, rtol=1e-12)  # twice the gradient, twice the step
    big = steps(alg, [torch.tensor([30.0, 40.0], dtype=torch.float64)])  # lr |g| = 5 > 0.07
    assert float(big.norm()) == pytest.approx(0.07, rel=1e-12)
    assert torch.allclose(big / big.norm(), torch.tensor([0.6, 0.8], dtype=torch.float64))
    noise = torch.Generator().manual_seed(0)
    grads = [
        torch.tensor([1e-6 * float(torch.randn((), generator=noise)), 1.0], dtype=torch.float64)
        for _ in range(50)
    ]
    drift = steps(make_orchid_runner(cfg).alg, grads)
    adam = steps(make_orchid_runner(dataclasses.replace(cfg, design_optimizer="adam")).alg, grads)
    print(f"50 steps, entry 0 (true gradient 0): SGD {float(drift[0]):.2e}, Adam "
          f"{float(adam[0]):.2e}; entry 1 (gradient 1): SGD {float(drift[1]):.3f}, Adam "
          f"{float(adam[1]):.3f}")  # fmt: skip
    assert abs(float(drift[0])) < 1e-5 and float(drift[1]) == pytest.approx(50 * 0.07, rel=1e-9)
    assert abs(float(adam[0])) > 0.05  # the old rule drifts: the test can tell them apart
    with pytest.raises(ValueError, match="design_optimizer"):
        orchid_config("Pendulum-v1", design_optimizer="rmsprop")
    with pytest.raises(ValueError, match="design_max_step"):
        orchid_config("Pendulum-v1", design_max_step=0.0)


def test_direct_objective_is_eq_5_12_on_policy_and_clips_stale_episodes():
    """J_vd on episodes drawn from the current distribution: ``"clip"``'s gradient is eq.
    5.12's ``A grad log p`` (the ratio is 1, exactly). After the distribution moved 100 std,
    the same episodes add nothing under ``"clip"`` (ratio ~ 0) and ``"current"`` drops them,
    while ``"unweighted"`` (the rule before issue 28) gets from them a log-std gradient ~20
    times the on-policy one (the mean's shift cancels against the baseline; the squared
    distance, ~1e4 std^2, does not)."""
    alg = make_orchid_runner(_tiny("CartPole-Thesis-v0")).alg
    dist = alg.design_dist
    gen = torch.Generator().manual_seed(0)
    _, u = dist.sample(64, gen)
    ret = 100.0 + 50.0 * (u[:, 1] - 1.0) / 0.1 + torch.randn(64, generator=gen, dtype=u.dtype)
    with torch.no_grad():
        logq = dist.log_prob(u)

    def grad(mode):
        alg.direct_samples = mode
        alg._finished_u, alg._finished_return, alg._finished_logq = [u], [ret], [logq]
        j, n = alg.direct_objective()
        if not j.requires_grad:
            return torch.zeros(4, dtype=torch.float64), n
        return torch.cat(torch.autograd.grad(j, [dist.mean, dist.log_std])), n  # (4,)

    clip, n = grad("clip")
    plain, n_plain = grad("unweighted")
    current, n_current = grad("current")
    assert n == n_plain == n_current == 64
    assert float(clip[1]) > 1.0  # the longer poles had the higher returns
    assert torch.allclose(clip, plain, rtol=1e-12) and torch.allclose(current, plain, rtol=1e-12)
    with torch.no_grad():
        dist.mean[1] += 100 * dist.std[1]  # the distribution moved on: old samples ~100 std out
    stale, n = grad("clip")
    plain, _ = grad("unweighted")
    current, n_current = grad("current")
    print(f"stale J_vd gradient: clip {stale.tolist()}, unweighted {plain.tolist()}")
    assert n == 64 and n_current == 0 and float(current.abs().max()) == 0.0
    assert float(stale.abs().max()) < 1e-6
    assert float(plain.abs().max()) > 10 * float(clip.abs().max())
    with pytest.raises(ValueError, match="direct_samples"):
        orchid_config("Pendulum-v1", direct_samples="all")


def test_rollouts_record_the_density_each_episode_was_drawn_with():
    """Every finished episode carries ``log q(u)`` of the distribution its design was drawn
    from: before a design step all are the current one's (``"current"`` keeps them all);
    across a step the episodes that started before it keep the old density."""
    cfg = dataclasses.replace(_tiny("CartPole-Thesis-v0"), design_lr=1.0)
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, num_envs=16,
                                                           num_steps_per_env=48))  # fmt: skip
    runner = make_orchid_runner(cfg)
    alg = runner.alg
    _collect(runner)
    old = copy.deepcopy(alg.design_dist)
    u, logq = torch.cat(alg._finished_u), torch.cat(alg._finished_logq)
    assert len(u) > 4 and torch.equal(logq, alg.design_dist.log_prob(u).detach())
    alg.design_step()  # moves the distribution, forgets the finished episodes
    runner.alg.storage.clear()
    _collect(runner)
    u, logq = torch.cat(alg._finished_u), torch.cat(alg._finished_logq)
    with torch.no_grad():
        by_old, by_new = old.log_prob(u), alg.design_dist.log_prob(u)
    assert not torch.allclose(by_old, by_new)
    from_old, from_new = logq == by_old, logq == by_new
    assert bool((from_old | from_new).all()) and bool(from_old.any()) and bool(from_new.any())


# ------------------------------------------------------------------------------ runner


def test_orchid_trains_through_on_policy_runner_and_checkpoints_round_trip(tmp_path):
    runner = make_orchid_runner(_tiny("CartPole-Thesis-v0"), log_dir=str(tmp_path))
    alg = runner.alg
    assert isinstance(alg, OrchidPPO) and isinstance(runner.env, DesignVecEnv)
    assert alg.critic.obs_dim == 4  # the thesis's critic: the state only
    runner.learn(num_learning_iterations=2)
    assert len(alg.design_history) == 2
    # the gradient decomposition is logged as it trains: J_v's paths sum to its gradient
    for h in alg.design_history:
        parts = [h[f"grad_{n}"] for n in VALUE_PATHS]
        assert h["grad_J_v"] == pytest.approx([sum(p) for p in zip(*parts)], rel=1e-12)
        assert h["grad_critic_design"] == [0.0, 0.0] and len(h["grad_J_vd"]) == 2
        assert any(v != 0 for v in h["grad_dynamics"])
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
    assert isinstance(fresh.alg.design_optimizer, torch.optim.SGD)
    assert fresh.alg.design_optimizer.state_dict() == alg.design_optimizer.state_dict()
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
    assert written["orchid"]["ppo"]["critic_obs_groups"] == ["critic"]  # the thesis's critic
    assert report["critic"].startswith("state only") and report["direct_samples"] == "clip"
    rc = cli.main(
        ["orchid", "--task", "Pendulum-v1", "--iterations", "1", "--out",
         str(tmp_path / "critic"), "--critic-design-input"]
    )  # fmt: skip
    assert rc == 0
    written = json.loads((tmp_path / "critic" / "config.json").read_text())
    assert written["orchid"]["ppo"]["critic_obs_groups"] == ["critic", "design"]
    labelled = json.loads((tmp_path / "critic" / "report.json").read_text())["critic"]
    assert "design-input critic" in labelled


# ------------------------------------------------------------------------------ physics


def _short_pole_history(seed: int, iterations: int) -> list[dict]:
    """ORCHID's design history with its defaults from a short 0.4 m pole on CartPole."""
    space = DesignSpace(
        (
            DesignEntry("cart_mass", 0.1, 20.0, 1.0, 0.1, alpha=0.05),
            DesignEntry("pole_length", 0.1, 20.0, 0.4, 0.05, alpha=0.05),
        )
    )
    cfg = orchid_config("CartPole-Thesis-v0", "quick", design_space=space)
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, seed=seed))
    return train_orchid(cfg, iterations=iterations).history


@pytest.mark.slow
def test_cartpole_simulator_gradient_points_at_a_longer_pole(one_torch_thread):
    """Fast variant of the outcome test below: in the first 5 iterations from a 0.4 m pole,
    J_v's dynamics path (logged every iteration) points at a longer pole. Measured (seeds
    1-10): in 80-100 % of those iterations (mean 94 %; only iteration 0, with the untrained
    critic, was ever the other way); the bound 0.6 on the pooled 15 is about 6 seed stds of
    a 3-seed mean below that."""
    longer = [h["grad_dynamics"][1] > 0 for s in (1, 2, 3) for h in _short_pole_history(s, 5)]
    print(f"dynamics gradient at a longer pole: {longer}")
    assert float(np.mean(longer)) > 0.6


@pytest.mark.slow
def test_cartpole_orchid_lengthens_a_short_pole(one_torch_thread):
    """Longer poles fall more slowly (angular acceleration ~ 1 / length), so balancing gets
    easier: from a short 0.4 m pole ORCHID with its defaults (state-only critic, k = 1,
    clipped J_vd, capped gradient steps) should lengthen it, and the simulator's gradient
    (the dynamics path of J_v, logged every iteration) should say so.

    Measured on the 2-core development machine (20 iterations, seeds 1-10; the same with
    MKL's AVX2 path): the pole length averaged over iterations 11-20 was 0.632, 0.546,
    0.519, 0.580, 0.497, 0.686, 0.544, 0.615, 0.419, 0.464 (mean 0.550, seed std 0.081: one
    seed alone can end below its start, seed 9's minimum was 0.341); the dynamics gradient
    pointed at a longer pole in 80-100 % of the iterations of every seed (mean 93 %, seed std
    7 %), while J_vd's pointed there in 45-65 % (it is noisy, and the step cap, 0.07 per
    step, lets it set most steps). So the test pools 6 seeds: their mean length has a seed
    std of about 0.033, and the bound 0.43 is 3.6 of those below the 10-seed mean (seeds
    1-6 measured 0.577); the pooled fraction of the 120 dynamics gradients (measured 0.93,
    seed std of a 6-seed mean 0.03) must exceed 0.7. 30-70 s (idle to busy machine), hence
    ``slow``. (With the design-input critic of the runs before issue 28 the pole went past
    0.7 m, led by the critic's slope in its design input.)
    """
    means, longer = [], []
    for seed in range(1, 7):
        history = _short_pole_history(seed, 20)
        lengths = [h["mean"][1] for h in history]
        means.append(float(np.mean(lengths[10:])))
        longer += [h["grad_dynamics"][1] > 0 for h in history]
        print(f"seed {seed}: pole length [m] over iterations 11-20 {means[-1]:.3f}, last "
              f"{lengths[-1]:.3f}; dynamics gradient at a longer pole in "
              f"{np.mean(longer[-20:]):.0%} of the iterations")  # fmt: skip
    print(f"6-seed mean {np.mean(means):.3f} (seed std {np.std(means, ddof=1):.3f}); "
          f"dynamics gradient longer in {np.mean(longer):.0%}")  # fmt: skip
    assert float(np.mean(means)) > 0.43, means
    assert float(np.mean(longer)) > 0.7


def test_bench_orchid_quick_writes_ratios(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[3] / "benchmarks" / "bench_orchid.py"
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
    # sec. 5.1.2: the critic's input is the actor's (the state); algorithm 1's design step
    assert p.critic_obs_groups == ("critic",) and not cfg.critic_design_input
    assert cfg.design_optimizer == "sgd" and cfg.horizon == 1 and cfg.direct_samples == "clip"
    option = orchid_config("Pendulum-v1", "thesis", critic_design_input=True)
    assert option.ppo.critic_obs_groups == ("critic", "design") and option.critic_design_input
    with pytest.raises(ValueError, match="horizon"):
        orchid_config("Pendulum-v1", "quick", horizon=0)
    with pytest.raises(ValueError, match="preset"):
        orchid_config("Pendulum-v1", "fast")
