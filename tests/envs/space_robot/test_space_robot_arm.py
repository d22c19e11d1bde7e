"""The arm tasks ``space-robot/<mission>/<grasp|fine-manipulation>-arm`` (issue 26 items 1
and 3): table 3.3's arm poses, the base-deviation bound, zero action (the arm oracle's tests
are in tests/control/test_oracle.py)."""

import math

import numpy as np
import pytest
import torch
from tests_support import ARM_TASKS, ARM_TASKS_ONE_FAST

from warp_spacebot.envs.registry import make
from warp_spacebot.envs.rollout import end_causes
from warp_spacebot.envs.space_robot import SpaceRobotConfig
from warp_spacebot.envs.space_robot.defaults import ARM_TASK_DEFAULTS
from warp_spacebot.envs.space_robot.task import PM_FINE_PATH_START
from warp_spacebot.missions import Task, table_3_3_poses

EXACT = {"reset_noise_joint": 0.0, "reset_noise_position": 0.0}


def _distance(env) -> torch.Tensor:
    ts = env.task_state()
    return (ts["target"] - ts["moving"]).norm(dim=1)


def test_six_arm_tasks_are_registered():
    assert len(ARM_TASKS) == 6
    for mission in ("inner-bp", "outer-bp", "pm"):
        for sub in ("grasp", "fine-manipulation"):
            assert f"space-robot/{mission}/{sub}-arm" in ARM_TASKS
    cfg = make(ARM_TASKS[0], num_envs=1).cfg
    assert cfg.start == "arm"
    assert cfg.base_position_bound == ARM_TASK_DEFAULTS.base_position_bound == 0.02
    assert cfg.base_attitude_bound_deg == ARM_TASK_DEFAULTS.base_attitude_bound_deg == 2.0
    # the existing sub-missions keep flying the base, without a bound
    plain = make("space-robot/inner-bp/grasp", num_envs=1).cfg
    assert plain.start == "shell" and plain.base_position_bound is None
    with pytest.raises(ValueError, match="start"):
        SpaceRobotConfig(sub_mission="relocate", start="arm")


@pytest.mark.parametrize("nm", [5, 6])
@pytest.mark.parametrize("task", ARM_TASKS)
def test_start_pose_is_table_3_3_and_the_goal_pose_reaches_the_target(task, nm):
    """The start joints are table 3.3's (grasp: its start pose; fine manipulation: zero, PM
    with the wrist roll at its final value and partway along the path); the base is at rest
    and placed so that table 3.3's goal pose puts the moving element on its target (0 m, the
    goal axis), while the start is well away from it (the arm must do the motion)."""
    env = make(task, num_envs=2, nm=nm, **EXACT)
    env.reset()
    grasp = "/grasp-" in task
    start, final = table_3_3_poses(Task.GRASP if grasp else Task.FINE_MANIPULATION, nm)
    want = start[6:] if grasp else np.zeros(nm)
    if task.startswith("space-robot/pm/fine"):
        want = PM_FINE_PATH_START * final[6:]
        want[-1] = final[-1]
    got = env.state[:, 7 : env.nq].numpy()
    np.testing.assert_allclose(got, np.broadcast_to(want, got.shape), atol=1e-12)
    if grasp:  # e.g. 5 joints: 5, -5, 0, -45, -90 deg
        np.testing.assert_allclose(np.degrees(got[0, [0, 1, 3]]), [5.0, -5.0, -45.0])
    assert float(env.state[:, env.nq :].abs().max()) == 0.0  # at rest
    assert float(_distance(env).min()) > 0.04
    # the goal pose, base where it is: on the target
    s = env.state.clone()
    s[:, 7 : env.nq] = torch.as_tensor(env.task.arm_goal_joints)
    env.set_state(s)
    ts = env.task_state()
    assert float(_distance(env).max()) < 1e-6
    assert float((ts["axis"] * -ts["target_axis"]).sum(1).min()) > 1.0 - 1e-9


def test_training_starts_vary_around_the_table_pose():
    env = make("space-robot/inner-bp/grasp-arm", num_envs=64, seed=5)
    env.reset()
    start = torch.as_tensor(env.task.start_joints)
    off = env.state[:, 7 : env.nq].double() - start
    assert float(off.abs().max()) <= ARM_TASK_DEFAULTS.joint_noise + 1e-12
    assert float(off.std()) > 0.3 * ARM_TASK_DEFAULTS.joint_noise / math.sqrt(3)
    assert not env.step(torch.zeros(64, env.nv))[4]["events"][:, 1].any()  # clear starts


@pytest.mark.parametrize(
    "task", ["space-robot/inner-bp/grasp-arm", "space-robot/pm/fine-manipulation-arm"]
)
def test_base_flight_breaks_the_deviation_bound(task):
    """Full thrust along the base's x with the arm held in its start pose: the base moves
    as the whole robot, its momentum growing by the thrust impulse F t (up to the small turn
    of the thrust direction with the base), and the episode ends as a failure
    (cause "deviation", the collision penalty) on the step the drift passes 0.02 m."""
    env = make(task, num_envs=2, **EXACT)
    env.reset()
    hold = torch.as_tensor(env.task.start_joints) / env.cfg.joint_target_range
    a = torch.zeros(2, env.nv, dtype=torch.float64)
    a[:, 0] = 1.0
    a[:, 6:] = hold
    p0 = env.momentum()[0].clone()
    steps = 0
    while True:
        last = env.deviation()["base_position"].clone()
        _, rew, term, trunc, ex = env.step(a.to(env.torch_dtype))
        steps += 1
        if term.any() or steps > 100:
            break
        p = env.momentum()[0]
        t = steps * env.cfg.control_period
        force = env.actuators.base_force
        assert float((p - p0).norm(dim=1).sub(force * t).abs().max()) < 1e-4 * force * t
    assert term.all() and not trunc.any()
    assert ex["deviated"].all() and not ex["events"][:, 0].any()
    assert float(last.max()) <= 0.02 < float(env.deviation()["base_position"].min())
    assert list(env.episode_ends)[-2:] == ["deviation", "deviation"]
    assert end_causes(env, term, trunc, ex) == ["deviation", "deviation"]  # the rollout's name
    assert float(rew.max()) < -0.5 * env.cfg.progress_reward.collision
    assert ex["log"]["/episode_end/deviation"] == 1.0


def test_a_turn_of_the_base_breaks_the_attitude_bound():
    env = make("space-robot/outer-bp/fine-manipulation-arm", num_envs=1, **EXACT)
    env.reset()
    a = torch.zeros(1, env.nv)
    a[:, 5] = 1.0  # wheels about z, the arm held at zero
    for _ in range(200):
        _, _, term, _, ex = env.step(a)
        if term.any():
            break
    assert ex["deviated"].all() and env.deviation()["base_attitude"][0] > 2.0
    assert env.deviation()["base_position"][0] < 0.02


def test_relocate_joint_deviation_bound():
    """Relocate with the arm kept in its initial pose (table 3.2): a joint moved more than
    the bound ends the episode; holding the zero pose does not."""
    env = make("space-robot/inner-bp/relocate", num_envs=2, joint_deviation_bound_deg=5.0)
    env.reset()
    a = torch.zeros(2, env.nv)
    a[1, 8] = 0.2  # joint 3 toward 18 deg
    ended = torch.zeros(2, dtype=torch.bool)
    for _ in range(40):
        _, _, term, _, ex = env.step(a)
        ended |= term & ex["deviated"]
    assert ended.tolist() == [False, True]


@pytest.mark.parametrize("task", ARM_TASKS_ONE_FAST)
def test_zero_action_fails(task):
    n = 8
    env = make(task, num_envs=n, seed=2)
    env.reset()
    done = torch.zeros(n, dtype=torch.bool)
    success = torch.zeros(n, dtype=torch.bool)
    a = torch.zeros(n, env.nv)
    for _ in range(env.max_episode_length):
        _, _, term, trunc, ex = env.step(a)
        success |= ex["events"][:, 0] & ~done
        done |= term | trunc
        if done.all():
            break
    assert done.all() and not success.any()
