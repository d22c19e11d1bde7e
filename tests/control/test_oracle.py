"""The reference controllers of warp_spacebot.control.oracle: the base-flight Oracle (a short
task, the cross thrust's share of the wheel torque, its gains' checks, the grasp's approach
attitude), the ArmOracle on the ``-arm`` tasks with the base held, and reference_controller's
choice between them (through ``spacebot oracle``)."""

import math

import pytest
import torch
from tests_support import ARM_TASKS_ONE_FAST

from warp_spacebot.control import ArmOracle, Oracle
from warp_spacebot.envs.registry import make
from warp_spacebot.envs.rollout import rollout, summarize
from warp_spacebot.torch_reference import quat_to_matrix


def test_oracle_solves_a_short_task():
    env = make("space-robot/inner-bp/grasp", num_envs=16, seed=5)
    s = summarize(rollout(env, Oracle(env)))
    print(s)
    assert s["success_rate"] >= 0.9
    assert s["end_causes"].get("collision", 0.0) == 0.0


@pytest.mark.parametrize("share", [None, 0.6])
def test_oracle_gives_cross_thrust_the_wheel_torque_attitude_leaves(share):
    """PM relocate-payload's approach lies across the base -> centre-of-mass line, so its
    thrust torques the robot. At rest in the goal attitude the attitude loop asks for no
    torque, and the oracle lets the cross thrust take up to ``cross_max`` of the wheels (more
    than the ``cross_plan`` share its speed profile assumes); with both shares equal it
    keeps to that share."""
    from warp_spacebot.control import OracleGains

    env = make("space-robot/pm/relocate-payload", num_envs=16, seed=3, start_attitude_deg=0.0)
    env.reset()
    g = OracleGains() if share is None else OracleGains(cross_plan=share, cross_max=share)
    act = Oracle(env, g)().to(torch.float64)
    q = env.state.to(torch.float64)[:, : env.nq]
    env._bodies()
    r = q[:, :3] - env.sim.system_com(q).to(torch.float64)
    R = quat_to_matrix(q[:, 3:7] / q[:, 3:7].norm(dim=1, keepdim=True))
    f = (R @ (act[:, :3] * env.actuators.base_force).unsqueeze(-1)).squeeze(-1)
    used = torch.linalg.cross(r, f).norm(dim=1) / env.actuators.base_torque
    assert torch.all(act.abs() <= 1.0)
    assert torch.all(used <= g.cross_max + 1e-6), used
    if share is None:
        # the starts need more cross thrust than the planned share: the spare torque is used
        assert float(used.max()) > g.cross_plan + 0.1, used
        assert float(used.max()) == pytest.approx(g.cross_max, abs=0.02), used


@pytest.mark.parametrize(
    ("kw", "text"),
    [
        ({"cross_plan": 0.0}, "OracleGains.cross_plan=0.0 is invalid; allowed: a share in (0, 1]"),
        ({"cross_max": 0.5}, "OracleGains.cross_max=0.5 is invalid; allowed: a share in [cross"),
        ({"cross_max": 1.5}, "OracleGains.cross_max=1.5 is invalid"),
    ],
)
def test_oracle_gains_name_a_bad_share(kw, text):
    from warp_spacebot.control import OracleGains

    with pytest.raises(ValueError) as err:
        OracleGains(**kw)
    assert text in str(err.value)


def test_oracle_hands_the_grasp_its_approach_attitude():
    """The first relocation's requirement checks only the axis; the oracle also turns the roll
    about it onto the grasp's (``task.end_rot``), or the grasp's approach can hit the payload."""
    env = make(
        "space-robot/pm/relocate",
        num_envs=6,
        seed=3,
        start_radius=(0.5, 0.6),
        max_episode_steps=400,
    )
    oracle = Oracle(env)
    obs, _ = env.reset()
    end_rot = torch.as_tensor(env.task.end_rot)
    angles = {}
    with torch.inference_mode():
        for _ in range(env.max_episode_length):
            obs, _, term, trunc, extras = env.step(oracle(obs))
            ee = env.task_state()["ee_pose"]
            for i in (
                (extras["events"][:, 0] & ~torch.tensor([k in angles for k in range(6)]))
                .nonzero()
                .flatten()
                .tolist()
            ):
                rot = quat_to_matrix(ee[i, 3:] / ee[i, 3:].norm())
                cos = ((torch.trace(end_rot.T @ rot) - 1.0) / 2.0).clamp(-1.0, 1.0)
                angles[i] = math.degrees(math.acos(float(cos)))
            if len(angles) == 6:
                break
    print(angles)
    assert len(angles) == 6  # every robot arrived
    assert max(angles.values()) < 5.0  # within 5 deg of the grasp's attitude, roll included


@pytest.mark.parametrize("task", ARM_TASKS_ONE_FAST)
def test_oracle_succeeds_with_the_base_held(task):
    """The arm oracle (resolved-rate arm, base held by wheels and thrusters) completes every
    episode of 4 from the randomised starts, the base within its bounds throughout."""
    n = 4
    env = make(task, num_envs=n, seed=11)
    env.reset()
    oracle = ArmOracle(env)
    done = torch.zeros(n, dtype=torch.bool)
    success = torch.zeros(n, dtype=torch.bool)
    worst = torch.zeros(n, 2, dtype=torch.float64)
    for _ in range(env.max_episode_length):
        _, _, term, trunc, ex = env.step(oracle())
        dev = env.deviation()
        now = torch.stack([dev["base_position"], dev["base_attitude"]], 1)
        worst = torch.where(done.unsqueeze(1), worst, torch.maximum(worst, now))
        success |= ex["events"][:, 0] & ~done
        done |= term | trunc
        if done.all():
            break
    assert success.all(), f"{task}: {list(env.episode_ends)}"
    assert float(worst[:, 0].max()) <= 0.02 and float(worst[:, 1].max()) <= 2.0
    if "/grasp-" in task:
        assert env.phase.bool().all()  # latched, then pulled


def test_spacebot_oracle_flies_an_arm_task_with_the_arm_oracle(tmp_path, capsys):
    """``spacebot oracle`` (and the oracle row beside ``spacebot train``'s policy) picks the
    task's reference controller: on an ``-arm`` task the arm oracle, which succeeds with the
    base held; the base-flight oracle is kept for the sub-missions."""
    import json

    from warp_spacebot.cli import main
    from warp_spacebot.control import Oracle, reference_controller

    out = tmp_path / "oracle.json"
    task = "space-robot/inner-bp/grasp-arm"
    assert main(["oracle", "--task", task, "--episodes", "4", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["success_rate"] == 1.0, res
    assert isinstance(reference_controller(make(task, num_envs=1)), ArmOracle)
    base = make("space-robot/inner-bp/grasp", num_envs=1)
    assert type(reference_controller(base)) is Oracle
