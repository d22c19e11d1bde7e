"""SpaceRobotEnv with the thesis's settings (``SpaceRobotConfig.thesis``): reward terms, sizes,
adapters, grasp dynamics, designs, transition FD. The defaults are tested in
``test_space_robot_defaults.py``."""

import math

import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode

from warp_spacebot import missions as tel
from warp_spacebot.design import RobotDesign
from warp_spacebot.envs.factory import make_gym, make_rsl_rl
from warp_spacebot.envs.registry import make, names
from warp_spacebot.envs.space_robot import (
    SUB_MISSION_KEYS,
    THESIS_SETTINGS,
    SpaceRobotConfig,
    task_name,
)
from warp_spacebot.envs.space_robot import SpaceRobotEnv as _Env
from warp_spacebot.sim import SpaceRobotSim

QUIET = {"reset_noise_position": 0.0, "reset_noise_joint": 0.0}


def SpaceRobotEnv(**kw):  # noqa: N802 (the thesis-settings env under the class's name)
    return _Env(SpaceRobotConfig.thesis(**kw))


def _terms(extras):
    return {k.split("/")[-1]: float(v) for k, v in extras["log"].items() if "/reward/" in k}


def _move_to_target(env):
    """Translate every robot so its moving element sits exactly on the target."""
    s = env.state
    s[:, :3] += env.target_observation()[:, :3].double()
    env.set_state(s)


@pytest.mark.parametrize("sub", ["relocate", "fine-manipulation"])
def test_on_target_completes_with_1000(sub):
    env = SpaceRobotEnv(num_envs=2, sub_mission=sub, **QUIET)
    _move_to_target(env)
    assert float(env.target_observation()[:, :3].abs().max()) < 1e-6
    _, rew, term, trunc, ex = env.step(torch.zeros(2, env.nv))
    terms = _terms(ex)
    print(sub, rew.tolist(), terms)
    assert term.all() and not trunc.any()
    assert terms["completion"] == 1000.0
    assert abs(terms["distance"]) < 1e-5 and terms["collision"] == 0.0
    assert torch.allclose(rew, torch.full((2,), 1000.0), atol=1e-4)
    assert ex["events"][:, 0].all()


def test_one_step_away_is_not_complete():
    """The same state 0.3 m off the connect target: no completion, reward = -distance."""
    env = SpaceRobotEnv(num_envs=1, sub_mission="fine-manipulation", **QUIET)
    d0 = float(env.target_observation()[0, :3].norm())
    _, rew, term, _, ex = env.step(torch.zeros(1, env.nv))
    assert not term.any() and abs(d0 - 0.3) < 1e-6
    assert float(rew[0]) == pytest.approx(-0.3, abs=1e-3)
    # 2 mm off axis but 20 deg tilted: outside table A.1's 15 deg, so no connection
    cfg_ok = SpaceRobotEnv(
        num_envs=1, sub_mission="fine-manipulation", angle_tolerance_deg=25.0, **QUIET
    )
    for e, expect in ((env, False), (cfg_ok, True)):
        e.reset()
        s = e.state
        # rotate the whole robot by 20 deg about the world z axis around the target
        ang = math.radians(20.0)
        c, s_ = math.cos(ang), math.sin(ang)
        Rz = torch.tensor([[c, -s_, 0], [s_, c, 0], [0, 0, 1]], dtype=torch.float64)
        target = torch.tensor(e.task.fp[0:3])
        mp = target - e.target_observation()[0, :3].double()
        base = s[0, :3]
        s[0, :3] = target + Rz @ (base - mp)
        qz = torch.tensor([0, 0, math.sin(ang / 2), math.cos(ang / 2)], dtype=torch.float64)
        x1, y1, z1, w1 = qz
        x2, y2, z2, w2 = s[0, 3:7]
        s[0, 3:7] = torch.stack(
            [
                w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
                w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            ]
        )
        e.set_state(s)
        assert float(e.target_observation()[0, :3].norm()) < 2e-3
        _, _, term, _, ex = e.step(torch.zeros(1, e.nv))
        assert bool(ex["events"][0, 0]) is expect


def test_link_inside_transport_satellite_collides():
    """Only the wrist enters sat_bp (the base stays outside): collision penalty, episode ends."""
    env = SpaceRobotEnv(num_envs=2, sub_mission="relocate", **QUIET)
    sat = tel.build_telescope().parts["sat_bp"]
    # base axes = world axes, zero arm: the arm points along +x, at the satellite's -x face
    s = env.state
    s[:, 3:7] = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64)
    s[:, 7 : env.nq] = 0.0
    env.set_state(s)
    ee = env.end_effector_pose()[:, :3]
    face_x = sat.position[0] - 0.5 * tel.SATELLITE_SIZE_OURS[0]
    goal = torch.tensor([face_x + 0.06, sat.position[1], sat.position[2]], dtype=torch.float64)
    s = env.state
    s[0, :3] += goal - ee[0]
    s[1, :3] += goal - ee[1] - torch.tensor([0.2, 0.0, 0.0], dtype=torch.float64)  # 14 cm clear
    env.set_state(s)
    base = env.state[0, :3]
    assert float(base[0]) + 0.2 < face_x  # the base box (dx = 0.4) is outside the satellite
    _, rew, term, _, ex = env.step(torch.zeros(2, env.nv))
    print("collision", rew.tolist(), ex["events"].tolist())
    assert ex["events"][0, 1] and term[0]
    assert not ex["events"][1, 1] and not term[1]
    assert float(rew[0]) == pytest.approx(-30.0 - float(-rew[1]), abs=0.3)


def test_time_limit_penalty_and_final_velocity():
    env = SpaceRobotEnv(
        num_envs=1, sub_mission="fine-manipulation", **{**QUIET, "max_episode_steps": 3}
    )
    act = torch.zeros(1, env.nv)
    act[0, 0] = 1.0  # thrusters: the base moves, so the final-velocity term is nonzero
    for _ in range(2):
        _, _, term, trunc, ex = env.step(act)
        assert not term.any() and not trunc.any() and _terms(ex)["time_limit"] == 0.0
    _, rew, term, trunc, ex = env.step(act)
    terms = _terms(ex)
    speed = float(env.state[0, env.nq : env.nq + 3].norm())
    assert trunc.all() and not term.any()
    assert terms["time_limit"] == -30.0
    assert terms["final_base_velocity"] == pytest.approx(-speed, rel=1e-5) and speed > 0
    assert float(rew[0]) == pytest.approx(sum(terms.values()), abs=1e-4)


def test_actuator_limit_exceeded():
    """Full joint torque drives a joint past its 2 rad/s rating: -30 and termination."""
    env = SpaceRobotEnv(num_envs=2, sub_mission="relocate", **QUIET)
    act = torch.zeros(2, env.nv)
    act[0, 6 + 4] = 1.0  # wrist roll of env 0 at 30 N m
    ended = False
    for _ in range(5):
        _, _, term, _, ex = env.step(act)
        if ex["events"][0, 2]:
            ended = bool(term[0])
            assert _terms(ex)["actuator_limit"] == pytest.approx(-15.0)  # batch mean of -30, 0
            break
    assert ended and not ex["events"][1, 2]


@pytest.mark.parametrize("nm", [5, 6, 7])
def test_sizes(nm):
    env = make("space-robot/inner-bp/grasp", num_envs=3, nm=nm, **THESIS_SETTINGS)
    n = 6 + nm
    obs = env.get_observations()
    assert obs["policy"].shape == (3, 2 * n + 10) and "target" not in obs  # off by default
    assert env.target_observation().shape == (3, 6)
    with_target = make(
        "space-robot/inner-bp/grasp", num_envs=3, nm=nm, observe_target=True, **THESIS_SETTINGS
    )
    assert with_target.get_observations()["target"].shape == (3, 6)
    assert env.single_observation_space.shape == (2 * n + 10,)
    assert env.single_action_space.shape == (n,) and env.num_actions == n
    assert len(env.observation_names) == 2 * n + 10
    _, rew, *_ = env.step(torch.zeros(3, n))
    assert torch.isfinite(rew).all()
    # thesis payload entries: BP module, 13.2 kg, 2.0 x 0.4 x 0.4 m
    assert torch.allclose(obs["policy"][:, -1], torch.tensor(13.2))
    assert torch.allclose(obs["policy"][0, -4:-1], torch.tensor([2.0, 0.4, 0.4]))


def test_registry_names_and_overrides():
    ns = names()
    space = [n for n in ns if n.startswith("space-robot/") and not n.endswith("-arm")]
    assert len([n for n in ns if n.startswith("space-robot/") and n.endswith("-arm")]) == 6
    assert len(space) == 12 and "space-robot/inner-bp/grasp" in space and "CartPole-v1" in ns
    assert task_name("outer_bp", "fine-manipulation") in space
    with pytest.raises(ValueError, match="allowed fields"):
        make("space-robot/pm/relocate", num_envs=1, not_a_field=3)
    with pytest.raises(ValueError, match="sub_mission"):
        SpaceRobotConfig(sub_mission="dance")
    with pytest.raises(ValueError, match="nm"):
        SpaceRobotConfig(nm=6, design=RobotDesign.from_form_factor("24U"))
    six = RobotDesign.from_form_factor("24U", link_lengths=(0.0, 0.3, 0.25, 0.0, 0.05, 0.0))
    assert make("space-robot/outer-bp/grasp", num_envs=1, design=six).nv == 12
    with pytest.raises(ValueError, match="speed_tolerance"):
        SpaceRobotConfig(speed_tolerance=-1.0)
    env = _Env(num_envs=1)
    with pytest.raises(ValueError, match="l1"):
        env.set_design(torch.tensor([0.4, 0.2, 0.3, 30.0, 0.1, 0.3, 0.2, 0.05, 0, 0, 0, 0, 0]))


def test_autoreset_gym_next_step():
    vec = make_gym(
        "space-robot/inner-bp/relocate",
        num_envs=2,
        **{**THESIS_SETTINGS, **QUIET, "max_episode_steps": 2},
    )
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs0, _ = vec.reset(seed=1)
    a = np.zeros((2, vec.env.nv), np.float32)
    a[:, 0] = 1.0
    vec.step(a)
    obs, rew, term, trunc, _ = vec.step(a)
    assert trunc.all() and not term.any() and (rew < -25).all()
    obs, rew, term, trunc, _ = vec.step(a)  # the reset step: reward 0, flags False
    assert (rew == 0).all() and not term.any() and not trunc.any()
    np.testing.assert_allclose(obs, obs0, atol=1e-6)  # noise-free resets: the start again
    assert int(vec.env.episode_length_buf.max()) == 0


def test_autoreset_rsl_rl():
    vec = make_rsl_rl(
        "space-robot/inner-bp/relocate",
        num_envs=2,
        **{**THESIS_SETTINGS, **QUIET, "max_episode_steps": 2},
    )
    first = vec.get_observations()["policy"].clone()
    a = torch.zeros(2, vec.num_actions)
    a[:, 0] = 1.0
    _, _, dones, ex = vec.step(a)
    assert not dones.any()
    obs, rew, dones, ex = vec.step(a)
    assert dones.all() and ex["time_outs"].all() and (rew < -25).all()
    # rsl_rl: the observation returned with done is the next episode's first one
    assert torch.allclose(obs["policy"], first, atol=1e-6)
    assert int(vec.episode_length_buf.max()) == 0
    # a terminal (success) is a done without time-out
    _move_to_target(vec.env)
    _, rew, dones, ex = vec.step(torch.zeros_like(a))
    assert dones.all() and not ex["time_outs"].any() and (rew > 999).all()


def test_nonfinite_env_is_flagged_and_reset_alone():
    vec = make_rsl_rl("space-robot/inner-bp/relocate", num_envs=3, **THESIS_SETTINGS)
    s = vec.env.state
    s[1, vec.env.nq] = float("nan")
    vec.env.set_state(s)
    _, rew, dones, ex = vec.step(torch.zeros(3, vec.num_actions))
    assert ex["nonfinite"].tolist() == [False, True, False] and vec.env.nonfinite_count == 1
    assert dones.tolist() == [0, 1, 0] and float(rew[1]) == 0.0
    assert torch.isfinite(vec.env.state).all()  # env 1 was reset
    assert torch.isfinite(rew).all()


def _latched_grasp_env(rate=0.0):
    env = SpaceRobotEnv(num_envs=1, sub_mission="grasp", **QUIET)
    s = env.state
    s[:, 7 : env.nq] = 0.0  # zero arm pose: the end effector mates the grasp iSSI
    s[0, env.nq + 6 + 1] = rate  # a slow shoulder rate: a small relative velocity
    env.set_state(s)
    return env


def test_grasp_attaches_payload_and_conserves_momentum():
    env = _latched_grasp_env(rate=0.02)
    mass_before = float(env.sim.body_properties()["mass"][0, -1])
    P0, H0 = env.momentum()
    _, rew, term, _, ex = env.step(torch.zeros(1, env.nv))  # no forces: momentum is conserved
    assert int(env.attached[0]) == 1 and int(env.phase[0]) == 1 and not term.any()
    mass_after = float(env.sim.body_properties()["mass"][0, -1])
    assert mass_after == pytest.approx(mass_before + 13.2)
    P1, H1 = env.momentum()  # now with the 13.2 kg payload in the dynamics
    print("momentum before/after attach", P0.tolist(), P1.tolist(), H0.tolist(), H1.tolist())
    assert torch.allclose(P1, P0, atol=1e-9) and torch.allclose(H1, H0, atol=1e-9)
    assert float(P0.norm()) > 1e-3  # the check is not trivially zero
    # joint torques only (internal forces): momentum stays conserved with the payload on
    # (shoulder and elbow: the light wrist roll makes RK4 at dt 0.01 stiff, API_NOTES sec. 6)
    act = torch.zeros(1, env.nv)
    act[0, 6 + 1], act[0, 6 + 2] = 0.01, -0.01
    for _ in range(20):
        _, _, term, _, ex = env.step(act)
    assert not ex["events"][0, 1]
    P2, H2 = env.momentum()
    print("momentum after 20 steps", P2.tolist(), H2.tolist())
    assert float((P2 - P1).norm()) < 1e-3 * float(P1.norm()) + 1e-9
    assert float((H2 - H1).norm()) < 1e-3 * float(H1.norm()) + 1e-9
    assert float((P2 - P1).norm()) > 0 or float((H2 - H1).norm()) > 0  # it did integrate


def test_grasp_changes_the_dynamics():
    """Same state and thrust, with and without the attached payload. Under a constant external
    force the system COM moves by F dt^2 / (2 M) whatever the internal forces, so the ratio
    of the COM displacements is M_robot / (M_robot + 13.2 kg) when the payload is in the
    dynamics; the joint motion differs too."""
    free = SpaceRobotEnv(num_envs=1, sub_mission="grasp", **QUIET)
    held = _latched_grasp_env()
    held.step(torch.zeros(1, held.nv))
    assert int(held.attached[0]) == 1
    s = held.state
    s[:, 7 : held.nq] += 0.3  # off the grasp iSSI: the free robot must not latch this step
    act = torch.zeros(1, free.nv)
    act[0, 0] = 1.0  # thrusters along the base x axis
    moved = {}
    for name, env in (("free", free), ("held", held)):
        env.set_state(s)
        env.momentum()  # syncs the body properties
        c0 = env.sim.system_com(env.state[:, : env.nq]).clone()
        env.step(act)
        c1 = env.sim.system_com(env.state[:, : env.nq])
        moved[name] = float((c1 - c0).norm())
    assert int(free.attached[0]) == 0
    m_robot = free.robot_design.total_mass
    ratio = m_robot / (m_robot + 13.2)
    print("COM displacement free / holding", moved, "ratio", moved["held"] / moved["free"], ratio)
    assert moved["held"] / moved["free"] == pytest.approx(ratio, rel=1e-3)
    assert not torch.allclose(free.state[0, free.nq + 6 :], held.state[0, held.nq + 6 :], rtol=0.05)


def test_per_env_designs_differ_and_match_single_sims():
    d0 = RobotDesign.from_form_factor("24U", link_lengths=(0.0, 0.298, 0.252, 0.052, 0.0))
    d1 = RobotDesign(
        base_dims=(0.8, 0.8, 0.3), base_mass=97.0, link_lengths=(0.0, 0.2, 0.4, 0.5, 0.0)
    )
    env = SpaceRobotEnv(num_envs=2, sub_mission="relocate", **QUIET)
    rows = torch.tensor(np.stack([env.layout.pack(d0), env.layout.pack(d1)]))
    env.reset(design=rows)
    assert torch.allclose(env.design, rows)
    act = torch.tensor([[0.3, -0.2, 0.1, 0.5, -0.5, 0.2, 0.02, 0.01, -0.02, 0.01, 0.01]] * 2)
    s0 = env.state.clone()
    env.step(act)
    s1 = env.state
    assert not torch.allclose(s1[0, env.nq :], s1[1, env.nq :], atol=1e-6)
    for k, d in enumerate((d0, d1)):
        sim = SpaceRobotSim(d, num_envs=1)
        sim.set_state(s0[k : k + 1, : env.nq], s0[k : k + 1, env.nq :])
        tau = torch.zeros(1, env.nv, dtype=torch.float64)
        from warp_spacebot.missions.parts import quat_to_matrix

        R = torch.tensor(quat_to_matrix(s0[k, 3:7].numpy()))
        tau[0, :3] = R @ (act[k, :3].double() * 5.0)
        tau[0, 3:6] = act[k, 3:6].double() * 0.265
        tau[0, 6:] = act[k, 6:].double() * 30.0
        sim.step(tau)
        q, u = sim.state()
        torch.testing.assert_close(s1[k], torch.cat([q[0], u[0]]), atol=1e-12, rtol=1e-10)


def test_transition_matches_finite_differences():
    env = SpaceRobotEnv(num_envs=2, sub_mission="relocate-payload", **QUIET)
    g = torch.Generator().manual_seed(0)
    s = env.state.clone()
    s[:, env.nq :] = 0.05 * torch.randn(2, env.nv, generator=g, dtype=torch.float64)
    a = (0.3 * torch.randn(2, env.nv, generator=g, dtype=torch.float64)).clamp(-0.9, 0.9)
    d = env.design.clone()
    w = torch.randn(2, env.state_dim, generator=g, dtype=torch.float64)

    def loss(s_, a_, d_):
        return (w * env.transition(s_, a_, d_)).sum()

    s_, a_, d_ = (x.clone().requires_grad_(True) for x in (s, a, d))
    gs, ga, gd = torch.autograd.grad(loss(s_, a_, d_), (s_, a_, d_))
    eps = 1e-5  # the loss sums metre-sized positions: smaller steps hit round-off
    lay = env.layout
    checks = [
        ("design", d, gd, (0, c)) for c in (0, 2, 3, 5, 6, lay.payload_mass, lay.payload_size.start)
    ]
    checks += [("state", s, gs, (1, c)) for c in (0, 4, 8, env.nq + 1, env.nq + 4, env.nq + 8)]
    checks += [("action", a, ga, (0, c)) for c in (0, 4, 7)]
    with torch.no_grad():
        for name, x, grad, idx in checks:
            xp, xm = x.clone(), x.clone()
            xp[idx] += eps
            xm[idx] -= eps
            args = {"state": (s, a, d), "action": (s, a, d), "design": (s, a, d)}[name]
            pos = {"state": 0, "action": 1, "design": 2}[name]
            ap, am = list(args), list(args)
            ap[pos], am[pos] = xp, xm
            fd = (loss(*ap) - loss(*am)) / (2 * eps)
            print(name, idx, float(grad[idx]), float(fd))
            assert float(grad[idx]) == pytest.approx(float(fd), rel=1e-4, abs=1e-6)
    # the transition is the env's step (payload and design of the env)
    with torch.no_grad():
        nxt = env.transition(s, a, d)
    env.set_state(s)
    env.step(a.float())
    torch.testing.assert_close(env.state, nxt, atol=1e-6, rtol=1e-6)


def test_sub_mission_keys_cover_the_missions():
    from warp_spacebot.missions import build_missions

    for mission in build_missions().values():
        assert len(mission.sub_missions) == len(SUB_MISSION_KEYS)


@pytest.mark.parametrize("mission", ["inner_bp", "outer_bp", "pm"])
def test_every_sub_mission_starts_clear_and_can_be_completed(mission):
    """No event at the start of any sub-mission; each requirement can be met without a
    collision: relocate / connect on target, the grasp latches, then the disconnect."""
    for sub in SUB_MISSION_KEYS:
        env = SpaceRobotEnv(num_envs=2, mission=mission, sub_mission=sub)
        _, _, term, _, ex = env.step(torch.zeros(2, env.nv))
        assert not ex["events"].any() and not term.any(), (mission, sub)
    for sub in ("relocate", "fine-manipulation"):
        env = SpaceRobotEnv(num_envs=1, mission=mission, sub_mission=sub, **QUIET)
        _move_to_target(env)
        _, rew, _, _, ex = env.step(torch.zeros(1, env.nv))
        assert ex["events"][0].tolist() == [True, False, False, False, False], (mission, sub)
    env = SpaceRobotEnv(num_envs=1, mission=mission, sub_mission="grasp", **QUIET)
    s = env.state
    s[:, 7 : env.nq] = 0.0
    env.set_state(s)
    _, rew, term, _, ex = env.step(torch.zeros(1, env.nv))
    assert int(env.attached[0]) == 1 and not ex["events"].any() and not term.any()
    # phase 1: pull the payload 0.15 m off its port (along the port's normal)
    port_n = torch.tensor(env.task.fp[15:18])
    s = env.state
    s[0, :3] += 0.15 * port_n
    s[0, env.nq :] = 0.0
    env.set_state(s)
    _, rew, term, _, ex = env.step(torch.zeros(1, env.nv))
    assert ex["events"][0].tolist() == [True, False, False, False, False] and term[0]
    assert float(rew[0]) > 999.0


@pytest.mark.parametrize(
    "offset, speed, connects",
    [(0.002, 0.0, True), (0.004, 0.0, False), (0.0, 0.02, True), (0.0, 0.1, False)],
)
def test_connect_tolerances(offset, speed, connects):
    """Table A.1: within 3 mm of the destination iSSI; and (ours) slower than 0.05 m/s."""
    env = SpaceRobotEnv(num_envs=1, sub_mission="fine-manipulation", **QUIET)
    _move_to_target(env)
    s = env.state
    side = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)  # across the hub's +x normal
    s[0, :3] += offset * side
    s[0, env.nq : env.nq + 3] = speed * side  # the whole robot drifts sideways
    env.set_state(s)
    _, rew, term, _, ex = env.step(torch.zeros(1, env.nv))
    assert bool(ex["events"][0, 0]) is connects and bool(term[0]) is connects


def test_design_row_sets_named_entries_for_a_reset():
    env = SpaceRobotEnv(num_envs=2, sub_mission="relocate", **QUIET)
    row = env.design_row({"l2": 0.4, "m_sc": 50.0})
    names = list(env.design_names)
    assert float(row[names.index("l2")]) == 0.4 and float(row[names.index("m_sc")]) == 50.0
    untouched = [i for i, n in enumerate(names) if n not in ("l2", "m_sc")]
    assert torch.equal(row[untouched], env.design[0][untouched])
    env.reset(design=row)
    assert torch.equal(env.design[1], row)
    assert torch.equal(env.design_row({}), env.design[0])
    with pytest.raises(ValueError, match=r"design entries \['l9'\] are not allowed"):
        env.design_row({"l9": 0.1})


def test_pose_collision_test_checks_the_robot_it_is_given():
    """``collides`` with a robot's design row agrees with the env's own collision event of
    that robot; without one it checks the config's nominal robot. Both robots stand with the
    zero-pose arm along +y beside the transport satellite's -x face, the base centre 0.3 m
    from it: the nominal base (dy = 0.2 m, half of it towards the face) is clear, one with
    dy = 1 m reaches 0.2 m into the satellite (an ORCHID design set at reset is such a
    robot: the oracle's route planner must test that body, not the nominal one). Then the
    arms point along +x with the moving element 6 cm inside that face: the wide robot, whose
    last link is also 0.3 m longer, touches it with its wrist (its own link lengths place
    the links)."""
    env = SpaceRobotEnv(num_envs=2, sub_mission="relocate", **QUIET)
    sat = tel.build_telescope().parts["sat_bp"]
    face_x = sat.position[0] - 0.5 * tel.SATELLITE_SIZE_OURS[0]
    dy = env.design_names.index("dy")
    assert float(env.design[0, dy]) <= 0.4
    wide = env.design[0].clone()
    wide[dy] = 1.0
    wide[env.design_names.index(f"l{env.nm}")] += 0.3
    env.set_design(wide, [1])
    s = env.state
    half = math.sqrt(0.5)  # base turned +90 deg about z: its x (the arm) along world +y
    s[:, 3:7] = torch.tensor([0.0, 0.0, half, half], dtype=torch.float64)
    s[:, 7 : env.nq] = 0.0
    s[:, :3] = torch.tensor([face_x - 0.3, sat.position[1] - 0.6, sat.position[2]])
    s[:, env.nq :] = 0.0
    env.set_state(s)
    ts = env.task_state()
    pts = ts["moving"].numpy()
    rots = np.stack([tel.quat_to_matrix(p) for p in ts["ee_pose"][:, 3:].numpy()])
    # the wide robot first: the check's cached robots start as the nominal one
    own = {
        i: bool(env.collides(pts[i : i + 1], rots[i : i + 1], design=env.design[i])[0])
        for i in (1, 0)
    }
    nominal = env.collides(pts, rots).tolist()
    _, _, _, _, ex = env.step(torch.zeros(2, env.nv))
    assert ex["events"][:, 1].tolist() == [False, True]
    assert own == {0: False, 1: True}
    assert nominal == [False, False]
    s[:, 3:7] = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64)
    env.set_state(s)
    goal = torch.tensor([face_x + 0.06, sat.position[1], sat.position[2]], dtype=torch.float64)
    s[:, :3] += goal - env.end_effector_pose()[:, :3].double()
    env.set_state(s)
    ts = env.task_state()
    pts = ts["moving"].numpy()
    rots = np.stack([tel.quat_to_matrix(p) for p in ts["ee_pose"][:, 3:].numpy()])
    assert bool(env.collides(pts[1:], rots[1:], design=env.design[1])[0])
    _, _, _, _, ex = env.step(torch.zeros(2, env.nv))
    assert ex["events"][:, 1].tolist() == [True, True]
    with pytest.raises(ValueError, match=r"design has shape \(3,\); allowed: one design row"):
        env.collides(pts[:1], rots[:1], design=[1.0, 2.0, 3.0])
