"""HARL-A runs (thesis ch. 6): resuming, the importable modification network, the test set,
the space robot at +-2 % (sec. 6.2.7) and the BipedalWalker leg morphologies (table 6.1)."""

import copy
import dataclasses
import importlib.util
import json

import pytest
import torch
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict

from warp_spacebot.envs import make
from warp_spacebot.training.harl import (
    SPACE_ROBOT_MORPHOLOGY,
    TINY_HARL,
    MorphologyVecEnv,
    _nominal_overrides,
    expert_spec,
    harl_config,
    harl_rsl_rl_cfg,
    space_robot_setting,
    test_designs,
    train_harl,
)
from warp_spacebot.training.harl import adversary as harl_adversary
from warp_spacebot.training.harl import expert as harl_expert
from warp_spacebot.training.ppo import TINY, PPOConfig

TASK = "CartPoleSameMaterial-Thesis-v0"
SPACE = "space-robot/inner-bp/relocate"

#: A seconds-long HARL-A schedule on top of TINY PPO networks: the tiny budget with two PPO
#: iterations per outer update and three adversary epochs (each test sets ``system_updates``).
TINY_A = {**TINY_HARL, "policy_iterations": 2, "adversary_epochs": 3}


def _tiny(cfg, **kw):
    ppo = dataclasses.replace(cfg.ppo, **TINY)
    return dataclasses.replace(cfg, ppo=ppo, expert_ppo=ppo, **{**TINY_A, **kw})


class _Cut(Exception):
    """Stands in for an interruption (a killed job) after an outer update."""


def _json(x):
    return json.loads(json.dumps(x))


def test_interrupted_run_resumes_from_its_checkpoints(tmp_path, monkeypatch):
    """Cut a 3-update HARL-A run after 2 updates, resume it: 3 updates in all, the first 2
    entries of the history as saved, the flow (and its Adam state) starting from
    ``adversary_1.pt``, the expert loaded rather than retrained, PPO iterations 0..5 without
    repeats; a complete run returns as it is; a different config is refused."""
    cfg = _tiny(harl_config(algo="harl-a"), system_updates=3)
    log = str(tmp_path)

    def cut(entry):
        if entry.get("update") == 1:
            raise _Cut

    with pytest.raises(_Cut):
        train_harl(cfg, log_dir=log, progress=cut)
    saved_history = json.loads((tmp_path / "history.json").read_text())
    assert [h["update"] for h in saved_history] == [0, 1]
    saved = torch.load(tmp_path / "adversary_1.pt", weights_only=True)
    assert saved["optimizer_state_dict"]["state"]  # Adam moments are saved too

    def no_retraining(*args, **kwargs):
        raise AssertionError("the expert was retrained instead of loaded")

    starts = []
    real_fit = harl_adversary.fit_flow

    def spy(flow, *args, optimizer=None, **kwargs):
        starts.append(({k: v.clone() for k, v in flow.state_dict().items()},
                       copy.deepcopy(optimizer.state_dict())))  # fmt: skip
        return real_fit(flow, *args, optimizer=optimizer, **kwargs)

    # patched where train_harl's steps look them up (the run's expert, the adversary update)
    monkeypatch.setattr(harl_expert, "train_expert", no_retraining)
    monkeypatch.setattr(harl_adversary, "fit_flow", spy)
    res = train_harl(cfg, log_dir=log)
    assert len(res.history) == 3 and _json(res.history[:2]) == saved_history
    assert [h["iteration"] for h in res.history] == [2, 4, 6]
    seconds = [h["seconds"] for h in res.history]
    assert seconds == sorted(seconds) and res.seconds >= seconds[-1]  # wall time counts on
    assert len(starts) == 1  # only the third update trained the flow
    flow0, opt0 = starts[0]
    assert all(torch.equal(flow0[k], v) for k, v in saved["flow_state_dict"].items())
    steps = {s["step"].item() for s in opt0["state"].values()}
    assert steps == {3 * 2}  # 3 adversary epochs in each of the 2 saved updates
    models = sorted(int(p.stem.split("_")[1]) for p in tmp_path.glob("model_*.pt"))
    assert models == list(range(6))
    assert len(json.loads((tmp_path / "history.json").read_text())) == 3

    again = train_harl(cfg, log_dir=log)  # complete: nothing left to train
    assert len(starts) == 1 and _json(again.history) == _json(res.history)
    with pytest.raises(ValueError, match="another config.*adversary_lr"):
        train_harl(dataclasses.replace(cfg, adversary_lr=1e-2), log_dir=log)


def _expert_checkpoint(path, obs, cfg: PPOConfig):
    from rsl_rl.utils import resolve_class

    spec = expert_spec(cfg)
    cls, kw = resolve_class({k: v for k, v in spec.items() if k != "obs_groups"})
    expert = cls(obs, {"actor": spec["obs_groups"]}, "actor", 1, **kw)
    torch.save({"actor_state_dict": expert.state_dict()}, path)
    return expert


def test_modification_network_round_trips_through_an_rsl_rl_checkpoint(tmp_path):
    """Runner built from a cfg that names the class and the expert's file: learn, save, load
    into a fresh runner from the same cfg, and the actions match; the expert is frozen and not
    in the checkpoint."""
    env = make(TASK, num_envs=4, seed=0, **_nominal_overrides())
    obs = TensorDict(env.get_observations(), batch_size=[4])
    expert_cfg = PPOConfig(**TINY)
    _expert_checkpoint(tmp_path / "expert.pt", obs, expert_cfg)
    ppo = dataclasses.replace(expert_cfg, actor_obs_groups=("design", "policy"),
                              critic_obs_groups=("critic", "design"))  # fmt: skip
    cfg = harl_rsl_rl_cfg(ppo, expert_spec(expert_cfg),
                          expert_checkpoint=str(tmp_path / "expert.pt"))  # fmt: skip
    assert isinstance(cfg["actor"]["class_name"], str)
    json.dumps(cfg)  # the whole cfg is plain data
    runner = OnPolicyRunner(MorphologyVecEnv(env, [1]), copy.deepcopy(cfg),
                            log_dir=str(tmp_path / "run"), device="cpu")  # fmt: skip
    runner.learn(num_learning_iterations=2)
    actor = runner.alg.actor
    assert not any(p.requires_grad for p in actor.expert.parameters())
    ckpt = torch.load(tmp_path / "run" / "model_1.pt", weights_only=True)
    assert not any("expert" in k for k in ckpt["actor_state_dict"])
    env2 = make(TASK, num_envs=4, seed=1, **_nominal_overrides())
    fresh = OnPolicyRunner(MorphologyVecEnv(env2, [1]), copy.deepcopy(cfg), log_dir=None,
                           device="cpu")  # fmt: skip
    obs = runner.env.get_observations()
    with torch.no_grad():
        a_trained = runner.get_inference_policy()(obs)
        assert not torch.allclose(fresh.get_inference_policy()(obs), a_trained)
        fresh.load(str(tmp_path / "run" / "model_1.pt"))
        assert torch.allclose(fresh.get_inference_policy()(obs), a_trained, atol=1e-6)


def test_quick_preset_evaluates_on_the_thesis_test_set():
    """Sec. 6.2.2: 500 seeded morphologies from the range (a batched 500-env cart-pole
    episode costs about 0.3 s, so the quick preset uses all of them)."""
    cfg = harl_config(algo="harl-a", preset="quick")
    assert cfg.eval_designs == 500
    a, b = test_designs(cfg.low, cfg.high, cfg.eval_designs), test_designs(cfg.low, cfg.high)
    assert a.shape == (500, 1) and torch.equal(a, b)
    assert bool(((a >= 0.5) & (a <= 10.0)).all()) and 4.5 < float(a.mean()) < 6.0


def test_space_robot_setting_is_eq_5_21_within_2_percent():
    s = space_robot_setting()
    env = make(SPACE, num_envs=1, **s["env_overrides"])
    names = env.design_names
    assert [names[c] for c in s["columns"]] == list(SPACE_ROBOT_MORPHOLOGY)
    nominal = env.design[0, list(s["columns"])].double()
    assert torch.allclose(torch.tensor(s["low"], dtype=torch.float64), 0.98 * nominal)
    assert torch.allclose(torch.tensor(s["high"], dtype=torch.float64), 1.02 * nominal)
    # a given design (e.g. ORCHID's, by column name) is the centre and the env's nominal design
    s2 = space_robot_setting(design={"l2": 0.4, "m_sc": 20.0, "dx": 0.3}, fraction=0.05)
    assert s2["low"][0] == pytest.approx(0.38) and s2["high"][6] == pytest.approx(21.0)
    assert s2["low"][1] == pytest.approx(0.95 * float(nominal[1]))
    robot = s2["env_overrides"]["design"]
    assert robot.link_lengths[1] == 0.4 and robot.base_mass == 20.0 and robot.base_dims[0] == 0.3
    with pytest.raises(ValueError, match="unknown entries.*'l9'"):
        space_robot_setting(design={"l9": 1.0})
    with pytest.raises(ValueError, match="fraction"):
        space_robot_setting(fraction=1.5)
    with pytest.raises(ValueError, match="space-robot task"):
        space_robot_setting(TASK)


def test_tiny_space_robot_harl_a_keeps_designs_within_2_percent():
    """Tiny HARL-A on the relocate sub-mission, 7-D RealNVP adversary: every design the
    policy's envs, the learning-potential copies and the adversary produce lies within +-2 %
    of the nominal design, and the non-varied columns stay nominal."""
    s = space_robot_setting()
    cfg = _tiny(harl_config(algo="harl-a", **s), system_updates=1, policy_iterations=1)
    res = train_harl(cfg)
    lo, hi = torch.tensor(cfg.low), torch.tensor(cfg.high)
    cols = list(cfg.columns)
    design = res.runner.env.env.design.double()
    nominal = make(SPACE, num_envs=1, **cfg.env_overrides).design[0].double()
    assert res.flow.dim == 7
    for v in (design[:, cols], torch.tensor(res.history[0]["designs"]), res.flow.sample(2000)):
        assert bool(((v >= lo - 1e-9) & (v <= hi + 1e-9)).all())
        assert bool(((v - 0.5 * (lo + hi)).abs() > 0.01 * (hi - lo)).any())  # not all nominal
    others = [c for c in range(design.shape[1]) if c not in cols]
    assert torch.allclose(design[:, others], nominal[others].expand(len(design), -1))
    # the policy reads v, s and the setting's extra groups (none at the registry defaults)
    assert res.runner.alg.actor.obs_groups == ["design", "policy", *cfg.obs_groups_extra]


def test_cli_space_robot_design_2pct_tiny(tmp_path):
    from warp_spacebot.cli import main

    run = tmp_path / "run"
    argv = ["harl", "--vary", "design-2pct", "--algo", "harl", "--tiny", "--out", str(run)]
    assert main(argv) == 0
    rep = json.loads((run / "report.json").read_text())
    s = space_robot_setting()
    d = torch.tensor(rep["test_set"]["designs"])
    assert d.shape == (4, 7)
    assert bool(((d >= torch.tensor(s["low"])) & (d <= torch.tensor(s["high"]))).all())
    assert len(rep["expert_returns"]) == 4 and not (run / "return_vs_morphology.png").exists()


_BIPEDAL = importlib.util.find_spec("warp_spacebot.envs.bipedal_walker") is not None


@pytest.mark.skipif(not _BIPEDAL, reason="warp_spacebot.envs.bipedal_walker is not there yet")
@pytest.mark.parametrize("vary", ["leg-1d-A", "leg-8d-C"])
def test_cli_bipedal_walker_legs_tiny(tmp_path, vary):
    """Table 6.1's leg morphologies from the env's ``morphology()``: 1-D (CDF flow, sweep plot)
    and 8-D (RealNVP adversary, no sweep)."""
    from warp_spacebot.cli import main
    from warp_spacebot.envs.bipedal_walker import morphology

    run = tmp_path / "run"
    argv = ["harl", "--vary", vary, "--algo", "harl-a", "--tiny", "--out", str(run)]
    assert main(argv) == 0
    rep = json.loads((run / "report.json").read_text())
    dim = int(vary[4])
    columns, low, high = morphology(dim, vary[-1])
    cfg = json.loads((run / "config.json").read_text())["harl"]
    assert tuple(cfg["columns"]) == tuple(columns) and tuple(cfg["low"]) == tuple(low)
    d = torch.tensor(rep["history"][0]["designs"])
    assert d.shape[1] == dim
    assert bool(((d >= torch.tensor(low)) & (d <= torch.tensor(high))).all())
    saved = torch.load(run / "adversary_0.pt", weights_only=True)["flow_state_dict"]
    assert any(k.endswith("S.0.weight") for k in saved) == (dim == 8)  # RealNVP for 8-D
    assert (run / "return_vs_morphology.png").exists() == (dim == 1)
