"""rsl_rl on the space-robot tasks: runner contract on every sub-mission, a learning check,
and the benchmark's quick mode (the mission runner's tests are in
tests/control/test_mission_runner.py)."""

import dataclasses
import json

import pytest
import torch

import warp_spacebot.envs as envs
from warp_spacebot.envs.space_robot import SUB_MISSION_KEYS, task_name
from warp_spacebot.missions import MISSION_NAMES
from warp_spacebot.training.ppo import TINY, PPOConfig, make_runner

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


@pytest.mark.parametrize("task", [task_name(m, k) for m in MISSION_NAMES for k in SUB_MISSION_KEYS])
def test_runner_three_iterations_save_load(task, tmp_path):
    cfg = dataclasses.replace(PPOConfig(**TINY), max_iterations=3)
    runner = make_runner(
        task,
        cfg,
        log_dir=str(tmp_path),
        env_overrides={"max_episode_steps": 6, "check_feasibility": False},
    )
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


@pytest.mark.slow
def test_short_ppo_run_learns_an_easy_relocation():
    """Seeded PPO (the task's own config, 64 envs) on relocate from an easy start (0.3-0.5 m,
    small attitude error, 10 s episodes): the deterministic policy ends closer to the target
    after training than before, and not by ending episodes early: its episodes end by the time
    limit or by success, never by a collision or a joint limit."""
    from warp_spacebot.envs.rollout import rollout, summarize
    from warp_spacebot.training.ppo import space_robot_ppo
    from warp_spacebot.training.ppo.space import policy_fn

    cfg = dataclasses.replace(
        space_robot_ppo(),
        num_envs=64,
        num_steps_per_env=32,
        seed=0,
        actor_hidden_dims=(64, 64),
        critic_hidden_dims=(64, 64),
    )
    over = dict(start_radius=(0.3, 0.5), start_attitude_deg=10.0)
    runner = make_runner("space-robot/inner-bp/relocate", cfg, env_overrides=over)
    ev = envs.make("space-robot/inner-bp/relocate", num_envs=32, seed=9, **over)
    before = summarize(rollout(ev, policy_fn(runner)))
    runner.learn(num_learning_iterations=25)
    after = summarize(rollout(ev, policy_fn(runner)))
    print("before", before)
    print("after", after)
    assert after["mean_final_distance"] < 0.75 * before["mean_final_distance"]
    assert set(after["end_causes"]) <= {"success", "time_limit"}


def test_envs_package_front():
    env = envs.make("space-robot/pm/fine-manipulation", num_envs=2, nm=7)
    assert isinstance(env, envs.SpaceRobotEnv) and env.nv == 13
    assert "space-robot/outer-bp/relocate-payload" in envs.names()


def test_benchmark_quick(tmp_path):
    from warp_spacebot.cli.bench import load_benchmark

    mod = load_benchmark("space_robot")
    assert mod.main(["--quick", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "space_robot.json").read_text())
    row = data["env"][0]
    assert row["rsl_rl_env_steps_per_s"] > 0 and row["dynamics_raw_steps_per_s"] > 0
    assert 0 < data["ppo"]["simulation_fraction"] < 1
    e2e = data["end_to_end"]  # issue 27: the ratios, by wall and by thread CPU time
    assert e2e["task"] == "space-robot/outer-bp/grasp" and e2e["update_threads"] == [1]
    assert set(e2e["steps_per_s"]) == {"env", "reference", "ppo_update_threads_1"}
    assert set(e2e["ratios"]) == {"env_to_reference", "ppo_to_env", "ppo_to_reference"}
    for r in e2e["ratios"].values():
        assert r["wall"] > 0 and r["cpu"] > 0
    assert e2e["targets"] == {"env_to_reference": 1.5, "ppo_to_env": 0.67}
