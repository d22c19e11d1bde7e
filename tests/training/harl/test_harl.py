"""HARL / HARL-A (thesis ch. 6): modification network, morphology sampling, expert, training."""

import dataclasses
import time

import pytest
import torch
from tensordict import TensorDict

from warp_spacebot.envs import make
from warp_spacebot.training.harl import (
    MODIFICATION_ACTOR,
    ModificationActor,
    MorphologyVecEnv,
    _groups,
    _nominal_overrides,
    estimate_learning_potential,
    evaluate_designs,
    expert_spec,
    harl_config,
    harl_rsl_rl_cfg,
    load_expert,
    train_expert,
    train_harl,
)
from warp_spacebot.training.ppo import TINY, PPOConfig

TASK = "CartPoleSameMaterial-Thesis-v0"


def _random_expert(obs, cfg: PPOConfig, seed: int = 0):
    """An untrained expert actor of ``cfg``'s network with random (seeded) weights."""
    from rsl_rl.utils import resolve_class

    torch.manual_seed(seed)
    spec = expert_spec(cfg)
    groups = spec.pop("obs_groups")
    cls, kw = resolve_class(spec)
    expert = cls(obs, {"actor": groups}, "actor", 1, **kw)
    with torch.no_grad():  # a non-trivial normaliser too
        expert.obs_normalizer._mean.normal_()
    return expert


def test_modification_network_input_is_v_then_s_then_expert_action(tmp_path):
    """The modification network is named in the rsl_rl cfg and loads its expert from a
    checkpoint path: input v (+) s (+) a_hat (sec. 6.1.1), the expert frozen and outside the
    state_dict."""
    from rsl_rl.utils import resolve_class

    env = make(TASK, num_envs=5, seed=3)
    obs = TensorDict(env.get_observations(), batch_size=[5])
    expert_cfg = PPOConfig(actor_hidden_dims=(8,))
    expert = _random_expert(obs, expert_cfg)
    path = tmp_path / "model_7.pt"
    torch.save({"actor_state_dict": expert.state_dict()}, path)
    ppo = PPOConfig(actor_hidden_dims=(8,), obs_normalization=False)
    cfg = harl_rsl_rl_cfg(ppo, expert_spec(expert_cfg), expert_checkpoint=str(path))
    assert cfg["actor"]["class_name"] == MODIFICATION_ACTOR  # a name, not a class object
    cls, kw = resolve_class(cfg["actor"])
    assert cls is ModificationActor
    groups = {"actor": ["design", "policy"], "critic": ["critic", "design"]}
    actor = cls(obs, groups, "actor", 1, **kw)
    latent = actor.get_latent(obs)
    with torch.no_grad():
        a_hat = expert(obs)
    expected = torch.cat([obs["design"], obs["policy"], a_hat], -1)
    assert latent.shape == (5, 2 + 4 + 1) and torch.allclose(latent, expected, atol=1e-6)
    assert a_hat.abs().max() > 1e-3  # the expert's action is not trivially zero
    assert actor.mlp[0].in_features == 7
    assert actor(obs).shape == (5, 1)
    # the expert is frozen and not part of the trained model
    names = [n for n, _ in actor.named_parameters()] + list(actor.state_dict())
    assert not any("expert" in n for n in names)
    assert not any(p.requires_grad for p in actor.expert.parameters())
    actor.train()
    assert not actor.expert.training
    # rsl_rl's exporters copy a plain MLP and would drop the expert: they are refused
    for export in (actor.as_jit, actor.as_onnx):
        with pytest.raises(NotImplementedError, match="frozen expert is not part of the copy"):
            export()
    # thesis layouts: actor v (+) s, critic s (+) v; PPO has no v; failure modes use the mask
    cfg = harl_config(algo="harl")
    assert _groups(cfg) == (("design", "policy"), ("critic", "design"))
    assert _groups(dataclasses.replace(cfg, algo="ppo")) == (("policy",), ("critic",))
    assert _groups(dataclasses.replace(cfg, failure_modes=True)) == (
        ("failure_mask", "policy"), ("critic", "failure_mask"))  # fmt: skip
    assert _groups(dataclasses.replace(cfg, obs_groups_extra=("target",))) == (
        ("design", "policy", "target"), ("critic", "target", "design"))  # fmt: skip


def test_morphology_env_draws_v_per_episode_and_records_returns():
    env = make(TASK, num_envs=4, seed=0, **_nominal_overrides())
    later = [torch.full((k, 1), 9.0) for k in range(1, 5)] * 50
    draws = iter([torch.full((4, 1), 3.0), torch.full((1, 1), 7.5), *later])
    venv = MorphologyVecEnv(env, [1], sampler=lambda k: next(draws)[:k], record=True)
    assert torch.equal(env.design, torch.tensor([[1.0, 3.0]] * 4, dtype=env.torch_dtype))
    push = torch.ones(4, 1)  # always right: falls in a few dozen steps
    lengths = torch.zeros(4)
    for _ in range(200):
        _, rew, done, _ = venv.step(push)
        lengths += 1
        if bool(done.any()):
            break
    first = done.nonzero().squeeze(-1)
    # the finished env restarted with the next draw, the cart mass stays nominal
    assert env.design[first[0], 1] == 7.5 and bool((env.design[:, 0] == 1.0).all())
    v, ret = venv.episodes[0]
    assert v.tolist() == [3.0] and ret == pytest.approx(float(lengths[0]) - 1, abs=1.0)


def test_failure_mask_follows_the_thresholded_sample():
    env = make(TASK, num_envs=2, seed=0, **_nominal_overrides())
    u = torch.tensor([[0.9, 0.2, 0.6, 0.5], [0.1, 0.7, 0.8, 0.95]], dtype=torch.float64)
    venv = MorphologyVecEnv(env, [1], failure_sampler=lambda k: u[:k])
    mask = env.failure_mask
    assert torch.equal(mask, torch.tensor([[0, 1, 0, 1], [1, 0, 0, 0]], dtype=torch.float32))
    obs = venv.get_observations()
    assert bool((obs["policy"][mask == 1] == 0).all()) and torch.equal(obs["failure_mask"], mask)
    assert torch.equal(venv.morphology(), u)


@pytest.fixture(scope="module")
def expert_run(tmp_path_factory):
    """The quick preset's expert: PPO at the nominal design (pole 1 m, cart 1 kg), 40 iterations."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    log = tmp_path_factory.mktemp("expert")
    cfg = harl_config(algo="harl")
    t0 = time.perf_counter()
    runner = train_expert(TASK, cfg.expert_ppo, cfg.expert_iterations, log_dir=str(log))
    yield cfg, runner, log, time.perf_counter() - t0
    torch.set_num_threads(n)


def test_expert_loads_frozen_from_its_checkpoint(expert_run):
    cfg, runner, log, _ = expert_run
    ckpt = sorted(log.glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1]))[-1]
    expert = load_expert(TASK, cfg.expert_ppo, str(ckpt))
    obs = runner.env.get_observations()
    with torch.no_grad():
        assert torch.allclose(expert(obs), runner.alg.actor(obs))
    assert not any(p.requires_grad for p in expert.parameters())


#: Pole lengths [m] of the off-nominal check, inside the training range [0.5, 10].
OFF_NOMINAL = [0.5, 2.0, 4.0, 5.5, 7.0, 8.5, 10.0]


@pytest.mark.slow
def test_quick_harl_beats_the_frozen_expert_off_nominal(expert_run):
    """Seeded quick HARL (100 PPO iterations, pole length uniform in [0.5, 10] per episode)
    against the frozen expert, 4 episodes per pole length, checked where the expert is
    measurably imperfect (below 90 % of the 1000-step return): there HARL must be better on
    every length and by 50 on average, and it must not pay for it elsewhere (its mean over
    all lengths at least the expert's). Which lengths those are is measured, not assumed:
    the expert a seeded PPO run gives depends on the host's floating point (see
    tests/conftest.py). Measured (MKL_CBWR=COMPATIBLE, also beside a busy-loop process):
    expert 1000 up to 4 m, 201 / 88 / 60 / 65 at 5.5 / 7 / 8.5 / 10 m; HARL 1000 everywhere."""
    cfg, expert_runner, _, expert_s = expert_run
    t0 = time.perf_counter()
    res = train_harl(dataclasses.replace(cfg, system_updates=20), expert=expert_runner.alg.actor)
    lengths = torch.tensor(OFF_NOMINAL, dtype=torch.float64).repeat_interleave(4)[:, None]

    def per_length(policy):
        return evaluate_designs(policy, TASK, lengths, cfg.columns).reshape(-1, 4).mean(1)

    e = per_length(expert_runner.get_inference_policy())
    h = per_length(res.runner.get_inference_policy())
    best = float(make(TASK, num_envs=1).max_episode_length)  # +1 per upright step
    imperfect = e < 0.9 * best
    print(f"\nexpert {expert_s:.1f} s, HARL {time.perf_counter() - t0:.1f} s "
          f"({cfg.system_updates * cfg.policy_iterations} PPO iterations)")  # fmt: skip
    print("pole length [m] | expert return | HARL return | expert imperfect")
    for length, a, b, bad in zip(OFF_NOMINAL, e.tolist(), h.tolist(), imperfect.tolist()):
        print(f"{length:15.2f} | {a:13.1f} | {b:11.1f} | {bad}")
    print(f"{'mean':>15} | {e.mean():13.1f} | {h.mean():11.1f}")
    assert int(imperfect.sum()) >= 2, (
        f"the expert reaches 90 % of {best:.0f} at {OFF_NOMINAL} but at most one length: "
        "there is nothing off nominal to beat it on"
    )
    assert h[imperfect].mean() > e[imperfect].mean() + 50
    assert bool((h[imperfect] > e[imperfect]).all())  # where the expert falls
    assert h.mean() >= e.mean()


def test_learning_potential_copy_leaves_the_policy_untouched(expert_run):
    cfg, expert_runner, _, _ = expert_run
    tiny = dataclasses.replace(
        cfg, algo="harl-a", ppo=dataclasses.replace(cfg.ppo, **TINY), system_updates=1,
        policy_iterations=1, adversary_pairs=3, adversary_epochs=4, lp_num_envs=4,
        lp_steps_per_env=16,
        lp_iterations=2, adversary_batch=32,
    )  # fmt: skip
    res = train_harl(tiny, expert=expert_runner.alg.actor)
    entry = res.history[0]
    assert len(entry["designs"]) == len(entry["learning_potential"]) == 3
    assert all(0.5 <= d[0] <= 10.0 for d in entry["designs"])
    s = res.flow.sample(100)
    assert s.shape == (100, 1) and bool(((s >= 0.5) & (s <= 10.0)).all())
    before = {k: v.clone() for k, v in res.runner.alg.actor.state_dict().items()}
    lp_runner_env = make(TASK, num_envs=4, seed=5, **_nominal_overrides())
    from rsl_rl.runners import OnPolicyRunner

    lp_venv = MorphologyVecEnv(lp_runner_env, [1], record=True)
    ppo = dataclasses.replace(
        tiny.ppo,
        actor_obs_groups=("design", "policy"),
        critic_obs_groups=("critic", "design"),
        num_envs=4,
    )
    lp_cfg = harl_rsl_rl_cfg(
        ppo, expert_spec(cfg.expert_ppo), expert_state_dict=expert_runner.alg.actor.state_dict()
    )
    lp_runner = OnPolicyRunner(lp_venv, lp_cfg, log_dir=None, device="cpu")
    lp, episodes = estimate_learning_potential(res.runner, lp_runner, torch.tensor([9.0]), 2)
    after = res.runner.alg.actor.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)
    assert bool((lp_runner_env.design[:, 1] == 9.0).all())
    assert episodes == len(lp_venv.episodes) and isinstance(lp, float)


@pytest.mark.parametrize("algo", ["ppo", "hcp", "hcp-a"])
def test_baselines_build_and_learn(algo):
    cfg = harl_config(
        algo=algo, ppo=PPOConfig(**TINY), system_updates=1, policy_iterations=1,
        adversary_pairs=2, adversary_epochs=2, lp_num_envs=2, lp_iterations=1, lp_steps_per_env=8,
    )  # fmt: skip
    res = train_harl(cfg)
    widths = {"ppo": 4, "hcp": 6, "hcp-a": 6}
    assert res.runner.alg.actor.obs_dim == widths[algo] and res.expert is None
    assert (res.flow is not None) == (algo == "hcp-a")


@pytest.mark.parametrize(("vary", "width"), [("pole", 1), ("cart-pole", 2), ("failure", 4)])
def test_cli_tiny_harl_a_writes_config_checkpoints_and_report(tmp_path, capsys, vary, width):
    """RealNVP adversary for cart-pole (2-D) and failure modes (4-D), CDF flow for the pole."""
    import json

    from warp_spacebot.cli import main

    failure = vary == "failure"
    run = tmp_path / "run"  # --out is the run folder
    argv = ["harl", "--algo", "harl-a", "--tiny", "--out", str(run)]
    assert main(argv + (["--failure-modes"] if failure else ["--vary", vary])) == 0
    out, err = capsys.readouterr()
    assert "harl-a on" in out
    # two bars that tell the truth: the expert's iterations, then the outer updates
    assert "expert PPO iterations: 100%" in err and "harl-a outer updates: 100%" in err
    assert err.index("expert PPO iterations") < err.index("outer updates")
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["harl"]["algo"] == "harl-a" and cfg["harl"]["failure_modes"] == failure
    assert cfg["policy_ppo"]["actor_obs_groups"][0] == ("failure_mask" if failure else "design")
    assert list(run.glob("model_*.pt")) and (run / "adversary_0.pt").exists()
    assert list((run / "expert").glob("model_*.pt"))
    rep = json.loads((run / "report.json").read_text())
    assert len(rep["returns"]) == len(rep["expert_returns"]) == 4
    assert len(rep["history"][0]["learning_potential"]) == 2
    assert "| frozen expert |" in (run / "report.md").read_text()
    assert (run / "return_vs_morphology.png").exists() == (vary == "pole")
    assert (run / "adversary_density.png").exists() == (vary == "pole")
    if vary == "pole":
        assert len(rep["sweep"]["harl-a"]) == len(rep["sweep"]["expert"]) == 3
    assert all(len(d) == width for d in rep["history"][0]["designs"])
