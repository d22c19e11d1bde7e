"""End causes of :func:`warp_spacebot.envs.rollout.rollout` on the classic envs: a termination
is a success only where the env says termination is its goal (MountainCar), a failure
elsewhere (CartPole's falling pole). The space robot's causes are tested with its events
(tests/envs/space_robot/test_space_robot_latch.py)."""

import torch

from warp_spacebot.envs.registry import make
from warp_spacebot.envs.rollout import rollout


def test_a_mountain_car_at_its_goal_is_a_success():
    env = make("MountainCar-v0", num_envs=8, seed=3)

    def pump(obs):  # push along the velocity: the energy-pumping policy reaches the goal
        v = obs["policy"][:, 1]
        return torch.where(v >= 0, 2, 0)

    records = rollout(env, pump)
    assert [r.end for r in records] == ["success"] * 8
    assert all(r.success and r.length < env.cfg.max_episode_steps for r in records)

    def idle(obs):  # no push: the car never leaves the valley
        return torch.ones(env.num_envs, dtype=torch.long)

    assert {r.end for r in rollout(env, idle)} == {"time_limit"}


def test_a_falling_pole_is_a_failure():
    env = make("CartPole-v1", num_envs=4, seed=3)
    records = rollout(env, lambda obs: torch.ones(env.num_envs, dtype=torch.long))
    assert [r.end for r in records] == ["failure"] * 4
    assert not any(r.success for r in records)
