"""PPO config -> rsl_rl contract, plug-in classes, the entrypoint, and CartPole learning."""

import dataclasses
import json
import time

import pytest
import torch
from rsl_rl.algorithms import PPO

from warp_spacebot.training.ppo import (
    TINY,
    PPOConfig,
    evaluate,
    main,
    make_runner,
    to_rsl_rl,
    train,
)


def test_runner_learns_saves_and_loads(tmp_path):
    """Contract with rsl_rl 5.5.1: build, learn two iterations, checkpoint, load, infer."""
    cfg = dataclasses.replace(PPOConfig(**TINY), actor_obs_groups=("policy", "design"))
    runner = make_runner("Pendulum-v1", cfg, log_dir=str(tmp_path))
    runner.learn(num_learning_iterations=2)
    ckpts = sorted(p.name for p in tmp_path.glob("model_*.pt"))
    assert ckpts == ["model_0.pt", "model_1.pt"]
    saved = json.loads((tmp_path / "config.json").read_text())
    assert saved["task"] == "Pendulum-v1"
    assert saved["train"]["num_envs"] == saved["env"]["num_envs"] == 4
    runner.load(str(tmp_path / "model_1.pt"))
    policy = runner.get_inference_policy()
    actions = policy(runner.env.get_observations())
    assert actions.shape == (4, 1) and torch.isfinite(actions).all()
    # the actor sees the design group: 3 observations + 2 design columns
    assert runner.alg.actor.obs_dim == 5


def test_to_rsl_rl_is_fresh_and_complete():
    cfg = PPOConfig()
    a, b = to_rsl_rl(cfg), to_rsl_rl(cfg)
    assert a == b and a is not b and a["algorithm"] is not b["algorithm"]
    for key in ("num_steps_per_env", "obs_groups", "algorithm", "actor", "critic", "save_interval"):
        assert key in a
    assert a["obs_groups"] == {"actor": ["policy"], "critic": ["critic"]}


class _DesignAwarePPO(PPO):
    """A stand-in for ORCHID/HARL-A: a PPO subclass with an extra constructor argument."""

    def __init__(self, actor, critic, storage, design_lr=0.0, **kw):
        super().__init__(actor, critic, storage, **kw)
        self.design_lr = design_lr


def test_algorithm_class_plugs_in():
    cfg = dataclasses.replace(
        PPOConfig(**TINY), algorithm_class=_DesignAwarePPO, algorithm_kwargs={"design_lr": 0.07}
    )
    runner = make_runner("CartPole-v1", cfg)
    assert isinstance(runner.alg, _DesignAwarePPO) and runner.alg.design_lr == 0.07
    runner.learn(num_learning_iterations=1)


def test_entrypoint_tiny(capsys):
    assert main(["--task", "CartPole-v1", "--tiny"]) == 0
    assert "CartPole-v1: 2 iterations" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("schedule", "cosine", ["schedule", "'cosine'", "adaptive"]),
        ("num_envs", 0, ["num_envs", "0", "int >= 1"]),
        ("gamma", 1.5, ["gamma", "1.5", "(0, 1]"]),
        ("actor_hidden_dims", [64], ["actor_hidden_dims", "[64]", "tuple"]),
    ],
)
def test_bad_config_raises_value_error(field, value, words):
    with pytest.raises(ValueError) as info:
        PPOConfig(**{field: value})
    for w in words:
        assert w in str(info.value)


@pytest.mark.slow
def test_ppo_trains_cartpole_to_max_episode_length():
    """OnPolicyRunner + PPO reaches CartPole-v1's 500 steps in every evaluation episode."""
    t0 = time.perf_counter()
    res = train("CartPole-v1", eval_envs=16, eval_every=10, target_length=500)
    m = res.metrics
    print(
        f"\nCartPole-v1 PPO: {res.iterations} iterations, {res.env_steps} env steps, "
        f"learn {res.seconds:.1f} s (total {time.perf_counter() - t0:.1f} s); "
        f"deterministic eval on 16 envs: mean length {m['mean_length']:.1f}, "
        f"min length {m['min_length']:.0f}, "
        f"mean return {m['mean_return']:.1f}"
    )
    assert m["min_length"] == 500, m


def test_evaluate_counts_episode_lengths():
    from warp_spacebot.envs import make

    env = make("CartPole-v1", num_envs=4)
    m = evaluate(lambda obs: torch.ones(4, 1), env)  # always push right: falls in ~10 steps
    assert 5 <= m["min_length"] <= m["mean_length"] < 30 and m["mean_return"] == m["mean_length"]
