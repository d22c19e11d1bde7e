"""The space robot's default settings: feasible, learnable, physically sized.

Random and zero actions, collision-free starts and the feasibility bound on all 12 registry
tasks; observation continuity at the Euler singularities; the joint servo's limits; the
reward's ordering of behaviours; the default transition against finite differences. (The
oracle's tests are in tests/control/.)
"""

import math

import numpy as np
import pytest
import torch

from warp_spacebot.design import BASE_ACTUATORS, ActuatorLimits
from warp_spacebot.envs.registry import make, names
from warp_spacebot.envs.space_robot import START_DEFAULTS, SpaceRobotEnv, default_design
from warp_spacebot.envs.space_robot.task import (
    EPISODE_MARGIN,
    default_actuator_limits,
    joint_loads,
)
from warp_spacebot.kernels import space_robot as K
from warp_spacebot.torch_reference import quat_to_matrix

#: The registry defaults (the ``-arm`` variants, not yet the defaults, have their own
#: checks in ``test_space_robot_arm.py``: their base-deviation bound ends random episodes in
#: a few steps by design).
SPACE_TASKS = [n for n in names() if n.startswith("space-robot/") and not n.endswith("-arm")]


def test_twelve_tasks():
    assert len(SPACE_TASKS) == 12


@pytest.mark.parametrize("task", SPACE_TASKS)
def test_defaults_are_feasible_and_random_is_worse_than_zero(task):
    """The issue's acceptance checks at the registry defaults: episodes at least 1.5x the
    feasibility bound; no collision in the first 50 steps under zero action; random actions
    last >= 20 steps on average and earn less than zero action."""
    n, horizon = 16, 60
    env = make(task, num_envs=n, seed=3)
    assert env.episode_time >= 1.5 * env.feasibility.total
    assert env.episode_time >= EPISODE_MARGIN * env.feasibility.total - env.cfg.control_period
    gen = torch.Generator().manual_seed(4)
    results = {}
    for name in ("zero", "random"):
        env.reset()
        ret = torch.zeros(n, dtype=torch.float64)
        alive = torch.ones(n, dtype=torch.bool)
        length = torch.zeros(n)
        for k in range(horizon):
            a = torch.zeros(n, env.nv, dtype=torch.float64)
            if name == "random":
                a = torch.rand(n, env.nv, generator=gen, dtype=torch.float64) * 2 - 1
            _, rew, term, trunc, ex = env.step(a)
            if name == "zero" and k < 50:
                assert not ex["events"][:, 1].any(), f"{task}: zero action collided at step {k}"
            ret += rew.double() * alive
            length += alive
            alive &= ~(term | trunc)
        results[name] = (float(ret.mean()), float(length.mean()))
    print(task, results)
    assert results["random"][1] >= 20.0
    assert results["zero"][0] > results["random"][0]


def test_infeasible_config_names_the_bound():
    with pytest.raises(
        ValueError,
        match=r"cannot be completed in max_episode_steps=20 x 0.1 s"
        r".*feasibility bound is .*translation",
    ):
        SpaceRobotEnv(num_envs=1, max_episode_steps=20)
    env = SpaceRobotEnv(num_envs=1, max_episode_steps=20, check_feasibility=False)
    assert env.max_episode_length == 20


def test_feasibility_bound_is_a_bang_bang_time():
    """Translation: rest to rest over r_max at F / M; with a smaller start radius it falls
    as sqrt(r)."""
    far = SpaceRobotEnv(num_envs=1, start_radius=(0.5, 2.0))
    near = SpaceRobotEnv(num_envs=1, start_radius=(0.5, 0.5))
    mass = far.robot_design.total_mass
    expect = 2.0 * math.sqrt((2.0 - 0.05) / (far.actuators.base_force / mass))
    assert far.feasibility.translation == pytest.approx(expect, rel=1e-6)
    ratio = near.feasibility.translation / far.feasibility.translation
    assert ratio == pytest.approx(math.sqrt(0.45 / 1.95), rel=1e-6)


def _quat_about(axis: int, angle: float) -> torch.Tensor:
    q = torch.zeros(4, dtype=torch.float64)
    q[axis] = math.sin(angle / 2)
    q[3] = math.cos(angle / 2)
    return q


def _qmul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    x1, y1, z1, w1 = a
    x2, y2, z2, w2 = b
    return torch.stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ]
    )


@pytest.mark.parametrize("where", ["pitch+90", "pitch-90", "yaw+180", "yaw-180"])
def test_default_observation_is_continuous(where):
    """1e-3 rad of attitude change moves the default observation by less than 1e-2 at the
    Euler singularity (pitch +-90 deg) and at the yaw wrap (+-180 deg); the thesis's Euler
    angles jump there (which shows the check can fail)."""
    axis, angle = {
        "pitch+90": (1, math.pi / 2),
        "pitch-90": (1, -math.pi / 2),
        "yaw+180": (2, math.pi - 5e-4),
        "yaw-180": (2, -math.pi + 5e-4),
    }[where]
    base = _quat_about(axis, angle)
    g = torch.Generator().manual_seed(6)
    jumps = {}
    for obs_kind in ("relative", "thesis"):
        env = SpaceRobotEnv(num_envs=8, observation=obs_kind, check_feasibility=False)
        s = env.state
        s[:, 3:7] = base
        for k in range(1, 8):  # 1e-3 rad about random axes
            ax = torch.randn(3, generator=g, dtype=torch.float64)
            ax = ax / ax.norm()
            dq = torch.cat(
                [math.sin(5e-4) * ax, torch.tensor([math.cos(5e-4)], dtype=torch.float64)]
            )
            s[k, 3:7] = _qmul(dq, base)
            s[k, :3] = s[0, :3]
        env.set_state(s)
        obs = env.get_observations()["policy"]
        jumps[obs_kind] = float((obs[1:] - obs[0]).abs().max())
    print(where, jumps)
    assert jumps["relative"] < 1e-2
    if where.startswith("pitch"):
        assert jumps["thesis"] > 0.1


def test_servo_holds_the_rate_and_position_limits():
    """Full torque on the wrist roll: the servo keeps it under its rate limit; a position
    target past the joint limit stops at the limit. Without the servo (the thesis's
    actuators, same torque) the rate limit is broken at once."""
    env = SpaceRobotEnv(num_envs=2, action_mode="torque", check_feasibility=False)
    a = torch.zeros(2, env.nv, dtype=torch.float64)
    a[:, 6 + 4] = 1.0
    rate = env.actuators.joint_arrays(env.nm, env.robot_design.joint_limits)["rate"]
    for _ in range(30):
        _, _, _, _, ex = env.step(a)
        assert float(env.state[:, env.nq + 6 + 4].abs().max()) <= rate[4] * 1.02
        assert not ex["events"][:, 2].any()
    off = SpaceRobotEnv(
        num_envs=1,
        action_mode="torque",
        check_feasibility=False,
        actuator_limits=ActuatorLimits(joint_torque=env.actuators.joint_torque, servo=False),
    )
    off.step(a[:1])
    assert float(off.state[0, off.nq + 6 + 4].abs()) > 2.0 * rate[4]
    lim = env.robot_design.joint_limits
    pos = SpaceRobotEnv(
        num_envs=1,
        joint_target_range=math.pi,
        check_feasibility=False,
        start_radius=(3.0, 3.0),
        max_episode_steps=400,
    )
    a = torch.zeros(1, pos.nv, dtype=torch.float64)
    a[0, 6 + 4] = 1.0  # target pi, beyond the 170 deg limit
    peak = 0.0
    for _ in range(300):
        pos.step(a)
        peak = max(peak, float(pos.state[0, 7 + 4]))
    assert lim * 0.9 < peak <= lim * 1.02


def test_position_target_is_tracked():
    env = SpaceRobotEnv(num_envs=2, check_feasibility=False)
    a = torch.zeros(2, env.nv, dtype=torch.float64)
    a[:, 6:] = torch.tensor([0.1, -0.2, 0.15, 0.05, -0.1])
    for _ in range(40):
        env.step(a)
    theta = env.state[:, 7 : env.nq]
    np.testing.assert_allclose(
        theta.numpy(), (a[:, 6:] * env.cfg.joint_target_range).numpy(), atol=2e-3
    )


def test_arm_inertia_kernel_is_the_schur_complement():
    env = SpaceRobotEnv(num_envs=3, sub_mission="relocate-payload")
    env.step(torch.rand(3, env.nv, dtype=torch.float64) * 2 - 1)
    q = env.state[:, : env.nq]
    D = env.sim.mass_matrix(q)
    dbm = D[:, :6, 6:]
    ref = D[:, 6:, 6:] - dbm.transpose(1, 2) @ torch.linalg.solve(D[:, :6, :6], dbm)
    env._servo_inertia(env._q_view, env._bodies(), env._arm_inertia_wp, env._free_inertia_wp)
    torch.testing.assert_close(env._arm_inertia, ref, rtol=1e-10, atol=1e-12)
    assert bool((torch.linalg.eigvalsh(ref) > 0).all())


def test_default_joint_torques_are_the_documented_ones():
    """The numbers in warp_spacebot.envs.space_robot.task's docstring."""
    bp = default_actuator_limits(default_design("inner_bp"), "inner_bp").joint_torque
    pm = default_actuator_limits(default_design("pm"), "pm").joint_torque
    print("joint torques", bp, pm, joint_loads(default_design("pm"), "pm"))
    assert bp == pytest.approx((0.58, 1.3, 2.9, 4.7, 0.55))
    assert pm == pytest.approx((1.2, 1.7, 7.4, 13.0, 7.3))


def test_base_actuators_follow_table_4_4():
    from warp_spacebot.tadah.components import REACTION_WHEELS

    by_name = {w.name: w for w in REACTION_WHEELS}
    for ff, b in BASE_ACTUATORS.items():
        if b.wheel in by_name:
            assert b.wheel_torque == by_name[b.wheel].max_torque
            assert by_name[b.wheel].required_u <= int(ff[:-1])
        assert b.base_torque == pytest.approx(b.wheel_torque + b.thruster_couple)
    assert BASE_ACTUATORS["24U"].wheel == "HoneyBee Robotics"
    assert BASE_ACTUATORS["27U"].wheel == "Bradford RW"


def test_joint_servo_refuses_an_arm_longer_than_its_unrolled_loops():
    nm = int(K.SERVO_JOINTS) + 1
    design = default_design("inner_bp", nm)
    with pytest.raises(ValueError, match="action_mode='joint_position'.*at most"):
        SpaceRobotEnv(num_envs=1, design=design)


def test_per_joint_limits_accept_a_scalar_and_name_a_bad_tuple():
    assert ActuatorLimits(joint_torque=2.0).joint_arrays(5, 3.0)["torque"].tolist() == [2.0] * 5
    with pytest.raises(ValueError, match="joint_torque.*one per joint"):
        ActuatorLimits(joint_torque=(1.0, 2.0)).joint_arrays(5, 3.0)
    with pytest.raises(ValueError, match="base_force"):
        ActuatorLimits(base_force=-1.0)


def test_hovering_near_the_target_beats_crashing_into_it():
    """Fine manipulation 5 cm in front of the hub's iSSI, 30 deg off its axis (no
    connection): staying put earns more than thrusting into the hub; every failure penalty
    exceeds the effort an episode can cost."""
    env = SpaceRobotEnv(
        num_envs=2,
        sub_mission="fine-manipulation",
        start_radius=(0.05, 0.05),
        start_attitude_deg=0.0,
    )
    a = torch.zeros(2, env.nv, dtype=torch.float64)
    ts = env.task_state()
    toward = -ts["target_axis"][1]  # into the hub
    R = env.task_state()["ee_pose"]  # the base frame is the end-effector frame at zero pose
    from warp_spacebot.torch_reference import quat_to_matrix

    a[1, :3] = quat_to_matrix(R[1:2, 3:])[0].T @ toward
    ret = torch.zeros(2, dtype=torch.float64)
    alive = torch.ones(2, dtype=torch.bool)
    crashed = False
    for _ in range(60):
        _, rew, term, trunc, ex = env.step(a)
        ret += rew.double() * alive
        crashed |= bool(ex["events"][1, 1])
        alive &= ~(term | trunc)
    print("hover / crash returns", ret.tolist(), crashed)
    assert crashed and float(ret[0]) > float(ret[1])
    scales = env.cfg.progress_reward
    assert scales.collision > scales.effort * env.max_episode_length


def test_shell_starts_are_clear_and_on_the_approach_side():
    env = SpaceRobotEnv(num_envs=64, mission="pm", sub_mission="relocate-payload", seed=2)
    ts = env.task_state()
    rel = ts["moving"] - ts["target"]
    dist = rel.norm(dim=1)
    lo, hi = env.cfg.start_spec().radius
    assert bool(((dist > lo - 0.02) & (dist < hi + 0.02)).all())
    cos = (rel / dist.unsqueeze(1) * ts["target_axis"]).sum(1)
    assert bool((cos > math.cos(math.radians(env.cfg.start_spec().cone_deg)) - 0.02).all())
    _, _, _, _, ex = env.step(torch.zeros(64, env.nv, dtype=torch.float64))
    assert not ex["events"][:, 1].any() and env.start_collisions == 0


def test_curriculum_grows_the_start_radius():
    env = SpaceRobotEnv(num_envs=128, sub_mission="grasp", curriculum=True)
    lo, hi = env.cfg.start_spec().radius
    assert env.start_radius == pytest.approx(0.08 * hi)
    dist = env.target_observation()[:, :3].norm(dim=1)  # to the grasp iSSI
    assert float(dist.max()) < 0.08 * hi + 0.01
    events = torch.zeros(128, 5, dtype=torch.bool)
    events[:, 0] = True
    log = env._track_episodes(torch.ones(128, dtype=torch.bool), events)
    scale = 0.08 + 0.92 / 5
    assert env.start_radius == pytest.approx(scale * hi) == log["/curriculum/radius"]
    env.reset()
    dist = env.target_observation()[:, :3].norm(dim=1)
    assert float(dist.min()) > scale * lo - 0.01 and float(dist.max()) > 0.08 * hi + 0.01
    failures = torch.zeros(128, 5, dtype=torch.bool)
    env._track_episodes(torch.ones(128, dtype=torch.bool), failures)  # 0 % success: no growth
    assert env.start_radius == pytest.approx(scale * hi)


def _start_turns_deg(env: SpaceRobotEnv) -> np.ndarray:
    """Each env's end-effector rotation away from the goal attitude [deg] (N,)."""
    rot = quat_to_matrix(env.end_effector_pose()[:, 3:7].double()).numpy()
    rel = rot @ env.task.goal_rot.T
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return np.degrees(np.arccos(cos))


def _grow_fully(env: SpaceRobotEnv) -> None:
    wins = torch.zeros(env.num_envs, 5, dtype=torch.bool)
    wins[:, 0] = True
    for _ in range(5):
        env._track_episodes(torch.ones(env.num_envs, dtype=torch.bool), wins)
    env.reset()


def test_fine_manipulation_curriculum_also_shrinks_the_start_turn():
    full = START_DEFAULTS["fine-manipulation"].attitude_deg
    env = SpaceRobotEnv(
        num_envs=128, mission="pm", sub_mission="fine-manipulation", curriculum=True, seed=3
    )
    first = _start_turns_deg(env)
    assert first.max() < 0.08 * full + 0.01 and first.max() > 0.5 * 0.08 * full
    _grow_fully(env)
    assert env.curriculum_scale == pytest.approx(1.0)
    assert full + 0.01 > _start_turns_deg(env).max() > 0.8 * full


def test_relocate_payload_curriculum_keeps_the_full_start_turn():
    full = START_DEFAULTS["relocate-payload"].attitude_deg
    env = SpaceRobotEnv(
        num_envs=128, mission="pm", sub_mission="relocate-payload", curriculum=True, seed=3
    )
    assert not env.cfg.start_spec().curriculum_turn
    assert _start_turns_deg(env).max() > 0.8 * full  # the first, 0.08-scaled shell


def test_registry_fine_manipulation_weights_the_axis_error_more():
    from warp_spacebot.control.mission_runner import mission_configs
    from warp_spacebot.envs.registry import get_task
    from warp_spacebot.envs.space_robot import REGISTRY_OVERRIDES, ProgressRewardScales

    fine = REGISTRY_OVERRIDES["fine-manipulation"]["progress_reward"]
    assert fine.orientation > ProgressRewardScales().orientation
    for mission in ("inner-bp", "outer-bp", "pm"):
        for key in ("relocate", "grasp", "relocate-payload", "fine-manipulation"):
            cfg = get_task(f"space-robot/{mission}/{key}").make_env_cfg()
            want = fine if key == "fine-manipulation" else ProgressRewardScales()
            assert cfg.progress_reward == want
            assert mission_configs(mission, num_envs=1)[key].progress_reward == want


def test_nonfinite_action_flags_only_that_env():
    clean = SpaceRobotEnv(num_envs=3, seed=1)
    dirty = SpaceRobotEnv(num_envs=3, seed=1)
    a = torch.full((3, clean.nv), 0.3, dtype=torch.float64)
    bad = a.clone()
    bad[1, 2] = float("nan")
    s_before = dirty.state[1].clone()
    _, r0, _, _, _ = clean.step(a)
    _, r1, term, _, ex = dirty.step(bad)
    assert ex["nonfinite"].tolist() == [False, True, False] and bool(term[1])
    assert torch.equal(dirty.state[[0, 2]], clean.state[[0, 2]])
    assert torch.equal(r1[[0, 2]], r0[[0, 2]]) and float(r1[1]) == 0.0
    assert torch.equal(dirty.state[1], s_before)


def test_default_transition_matches_finite_differences():
    """The default actuators (joint position servo with the arm's inertia on the tape):
    gradients in state, action and design against central differences (float64)."""
    env = SpaceRobotEnv(num_envs=2, sub_mission="relocate-payload", seed=3)
    g = torch.Generator().manual_seed(0)
    s = env.state.clone()
    s[:, env.nq :] = 0.002 * torch.randn(2, env.nv, generator=g, dtype=torch.float64)
    # small commands: no torque limit or rate envelope clips (their kinks break the check)
    a = 0.003 * torch.randn(2, env.nv, generator=g, dtype=torch.float64)
    d = env.design.clone()
    w = torch.randn(2, env.state_dim, generator=g, dtype=torch.float64)

    def loss(s_, a_, d_):
        return (w * env.transition(s_, a_, d_)).sum()

    s_, a_, d_ = (x.clone().requires_grad_(True) for x in (s, a, d))
    grads = torch.autograd.grad(loss(s_, a_, d_), (s_, a_, d_))
    eps = 1e-5
    checks = [(0, (1, c)) for c in (0, 4, 8, 9, env.nq + 1, env.nq + 4, env.nq + 7)]
    checks += [(1, (0, c)) for c in (0, 4, 6, 8)]
    checks += [(2, (0, c)) for c in (0, 3, 5, 6, env.layout.payload_mass)]
    with torch.no_grad():
        for pos, idx in checks:
            args_p, args_m = [s, a, d], [s, a, d]
            args_p[pos], args_m[pos] = args_p[pos].clone(), args_m[pos].clone()
            args_p[pos][idx] += eps
            args_m[pos][idx] -= eps
            fd = (loss(*args_p) - loss(*args_m)) / (2 * eps)
            print(pos, idx, float(grads[pos][idx]), float(fd))
            assert float(grads[pos][idx]) == pytest.approx(float(fd), rel=2e-4, abs=1e-6)
    with torch.no_grad():
        nxt = env.transition(s, a, d)
    env.set_state(s)
    env.step(a)
    torch.testing.assert_close(env.state, nxt, atol=1e-9, rtol=1e-9)
