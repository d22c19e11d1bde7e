"""The PID controller of algorithm 2 outside training: evaluation with the error integral."""

import dataclasses

import torch

from warp_spacebot.envs.registry import get_task
from warp_spacebot.training.orchid import make_orchid_runner, orchid_config
from warp_spacebot.training.orchid.pid_policy import IntegratingPolicy, evaluate_controller
from warp_spacebot.training.ppo import TINY, evaluate

TASK = "CartPoleContinuous-Thesis-v0"


def _pid_runner():
    cfg = orchid_config(TASK, "quick", controller="pid")
    return make_orchid_runner(dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **TINY)))


def _eval_env():
    # a fresh env per evaluation: each reset draws new initial states from the env's RNG
    return get_task(TASK).make_env(num_envs=8, seed=1, design_low=None, design_high=None)


def test_integral_and_actions_are_those_of_training():
    """Fed the training env's observations, the evaluation wrapper rebuilds the stored
    ``pid_integral`` step by step (restarting at every episode end) and acts the same."""
    runner = _pid_runner()
    env, actor = runner.env, runner.alg.actor
    with torch.no_grad():
        actor.gain_mean.copy_(torch.tensor([1.0, 5.0, 0.1]))  # k_I != 0
    wrapper = IntegratingPolicy(actor, env.env.cfg.tau)
    obs = env.get_observations()
    restarts = 0
    with torch.inference_mode():
        for _ in range(120):
            a = wrapper(obs.exclude("pid_integral"))
            assert torch.allclose(wrapper.integral, obs["pid_integral"], atol=1e-6)
            assert torch.allclose(a, actor(obs), atol=1e-6)
            obs, _, dones, _ = env.step(a)
            if bool(dones.any()):
                restarts += 1
                keep = ~dones.bool().unsqueeze(-1)
                wrapper.integral = torch.where(keep, wrapper.integral, 0.0)  # a new episode
    assert restarts > 0  # the restart rule was exercised
    assert float(obs["pid_integral"].abs().max()) > 1e-3


def test_pid_evaluation_uses_the_integral_term():
    actor = _pid_runner().get_inference_policy()
    with torch.no_grad():
        actor.gain_mean.copy_(torch.tensor([1.0, 0.0, 0.1]))
    # k_I = 0: the integral is the only difference, so both evaluations agree exactly
    no_ki = evaluate(actor, _eval_env())
    assert evaluate_controller(actor, _eval_env()) == no_ki
    with torch.no_grad():
        actor.gain_mean.copy_(torch.tensor([1.0, 5.0, 0.1]))
    plain, with_integral = evaluate(actor, _eval_env()), evaluate_controller(actor, _eval_env())
    print(
        f"k = (1, 5, 0.1): mean length without the integral {plain['mean_length']:.1f}, "
        f"with it {with_integral['mean_length']:.1f} (k_I = 0: {no_ki['mean_length']:.1f})"
    )
    assert plain == no_ki  # the plain evaluation silently drops k_I
    assert abs(plain["mean_length"] - with_integral["mean_length"]) > 10.0
