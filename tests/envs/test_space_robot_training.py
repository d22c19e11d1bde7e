"""rsl_rl on the space-robot tasks: runner contract on every sub-mission, a learning check,
the mission runner (hard gating) and the benchmark's quick mode."""

import dataclasses
import json

import pytest
import torch

import warp_spacebot.envs as envs
from warp_spacebot.design import ActuatorLimits
from warp_spacebot.envs.space_robot import SUB_MISSION_KEYS, MissionRunner, task_name
from warp_spacebot.missions import MISSION_NAMES
from warp_spacebot.training.ppo import TINY, PPOConfig, make_runner


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


@pytest.mark.parametrize("task", [task_name(m, k) for m in MISSION_NAMES for k in SUB_MISSION_KEYS])
def test_runner_three_iterations_save_load(task, tmp_path):
    cfg = dataclasses.replace(PPOConfig(**TINY), max_iterations=3)
    runner = make_runner(task, cfg, log_dir=str(tmp_path), env_overrides={"max_episode_steps": 6})
    runner.learn(num_learning_iterations=3)
    ckpts = sorted(p.name for p in tmp_path.glob("model_*.pt"))
    assert "model_2.pt" in ckpts
    runner.load(str(tmp_path / "model_2.pt"))
    policy = runner.get_inference_policy()
    obs = runner.env.get_observations()
    act = policy(obs)
    assert act.shape == (TINY["num_envs"], runner.env.num_actions)
    assert torch.isfinite(act).all()
    assert json.loads((tmp_path / "config.json").read_text())["task"] == task


def test_ppo_raises_relocate_return():
    """Seeded PPO on the relocate sub-mission: the mean return of the episodes finished in the
    last iteration beats the first one's. Overrides (ours, to make 20 short iterations carry
    a signal): a 1 m start, 50 N thrusters, a passive arm (1 mN m joint motors, no speed
    rating), 5 RK4 substeps per action and 50-step episodes; the policy sees the target group.
    """
    cfg = PPOConfig(num_envs=64, num_steps_per_env=50, max_iterations=1, save_interval=1000,
                    seed=0, actor_hidden_dims=(32, 32), critic_hidden_dims=(32, 32),
                    init_noise_std=0.5, entropy_coef=0.0, learning_rate=3e-3,
                    num_learning_epochs=4, num_mini_batches=4,
                    actor_obs_groups=("policy", "target"), critic_obs_groups=("critic", "target"))
    over = dict(observe_target=True, start_distance=1.0, substeps=5, max_episode_steps=50,
                max_joint_rate=1e3,
                actuator_limits=ActuatorLimits(base_force=50.0, base_torque=0.265,
                                               joint_torque=1e-3))
    runner = make_runner("space-robot/inner-bp/relocate", cfg, env_overrides=over)
    env = runner.env.env
    means = []
    for _ in range(12):
        runner.learn(num_learning_iterations=1)
        r = env.pop_completed_returns()
        assert len(r) == 64  # every env finishes exactly one 50-step episode per iteration
        means.append(sum(r) / len(r))
    print("mean episode return per iteration", [round(m, 2) for m in means])
    assert means[-1] > means[0] + 3.0


def _zero_policy(nv):
    return lambda obs: torch.zeros(obs["policy"].shape[0], nv)


def test_mission_runner_hard_gating():
    nv = 11
    runner = MissionRunner("inner-bp", [_zero_policy(nv)] * 4, num_envs=3, max_episode_steps=5)
    report = runner.run()
    scores = report.scores()
    assert list(scores) == list(SUB_MISSION_KEYS)
    for s in scores.values():
        assert s["avg"] <= s["max"] and s["success_rate"] == 0.0
        assert -1000 < s["avg"] < 0
    print(report.table())
    # state carried: the grasp env started where the relocate env ended
    reloc, grasp = runner.envs["relocate"], runner.envs["grasp"]
    assert torch.allclose(grasp.state[:, :3], reloc.state[:, :3], atol=0.05)
    with pytest.raises(ValueError, match="missing"):
        MissionRunner("pm", {"relocate": _zero_policy(nv)}, num_envs=1)


def test_envs_package_front():
    env = envs.make("space-robot/pm/fine-manipulation", num_envs=2, nm=7)
    assert isinstance(env, envs.SpaceRobotEnv) and env.nv == 13
    assert "space-robot/outer-bp/relocate-payload" in envs.names()


def test_benchmark_quick(tmp_path):
    from warp_spacebot.bench import load_benchmark

    mod = load_benchmark("space_robot")
    assert mod.main(["--quick", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "space_robot.json").read_text())
    row = data["env"][0]
    assert row["rsl_rl_env_steps_per_s"] > 0 and row["dynamics_raw_steps_per_s"] > 0
    assert 0 < data["ppo"]["simulation_fraction"] < 1
