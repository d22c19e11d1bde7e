"""Honest episode ends and an honest latch (issues 27 item 4 and 26 item 2).

* A step that meets the requirement while colliding is a collision: no success event, no
  completion reward, and the roll-out records a collision.
* The grasp's latch holds the payload where it is: attaching moves no mass (the system
  COM of robot + stowed payload is the same before and after), the payload's connecting iSSI
  stays on its port at any tilt the latch accepts, so zero action never completes the
  grasp; the disconnect needs a pull along the port's axis.
"""

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from warp_spacebot.envs.rollout import end_causes, rollout
from warp_spacebot.envs.space_robot import SpaceRobotConfig, SpaceRobotEnv
from warp_spacebot.kernels import space_robot as K

QUIET = {"reset_noise_position": 0.0, "reset_noise_joint": 0.0}


def _vec(env, k):
    return torch.as_tensor(env.task.fp[k : k + 3], dtype=torch.float64)


def _rotated_about(state, centre, rot):
    """``state`` with every robot turned rigidly by ``rot`` (3, 3) about ``centre`` (3,)."""
    s = state.clone()
    c = torch.as_tensor(centre, dtype=torch.float64)
    r = torch.as_tensor(rot, dtype=torch.float64)
    s[:, :3] = c + (s[:, :3] - c) @ r.T
    quat = Rotation.from_matrix(rot) * Rotation.from_quat(s[:, 3:7].numpy())
    s[:, 3:7] = torch.as_tensor(quat.as_quat())
    return s


def _colliding_on_target(env):
    """The PM relocation's end effector on its target (the requirement holds: the thesis's
    relocation checks the position only), the whole robot turned 30 deg about the end
    effector so that it hits the transport satellite."""
    s = env.state
    s[:, :3] += env.target_observation()[:, :3].double()
    env.set_state(s)
    ee = env.end_effector_pose()[0, :3].double().numpy()
    turn = Rotation.from_rotvec(math.radians(30.0) * np.array([0.0, 1.0, 0.0])).as_matrix()
    return _rotated_about(env.state, ee, turn)


def _relocate(**kw):
    return SpaceRobotEnv(
        SpaceRobotConfig.thesis(num_envs=1, mission="pm", sub_mission="relocate", **QUIET, **kw)
    )


def test_requirement_met_while_colliding_is_a_collision():
    env = _relocate()
    s = _colliding_on_target(env)
    env.set_state(s)
    d = float(env.target_observation()[0, :3].norm())
    assert d < float(env.task.fp[K.P_TOL])  # the requirement holds in this state
    # the same turn without an obstacle there is a success: the check is not trivial
    clear = _relocate()
    s0 = clear.state
    s0[:, :3] += clear.target_observation()[:, :3].double()
    clear.set_state(s0)
    _, _, _, _, ex0 = clear.step(torch.zeros(1, clear.nv))
    assert ex0["events"][0].tolist() == [True, False, False, False, False]

    _, rew, term, trunc, ex = env.step(torch.zeros(1, env.nv))
    terms = {k.split("/")[-1]: float(v) for k, v in ex["log"].items() if "/reward/" in k}
    print("events", ex["events"][0].tolist(), "reward", float(rew[0]), terms)
    assert float(env.target_observation()[0, :3].norm()) < float(env.task.fp[K.P_TOL])
    assert ex["events"][0].tolist() == [False, True, False, False, False]
    assert terms["completion"] == 0.0 and terms["collision"] < 0.0
    assert float(rew[0]) < 0.0
    assert bool(term[0]) and not bool(trunc[0])  # collisions end the episode, as a collision
    assert end_causes(env, term, trunc, ex) == ["collision"]
    assert env.episode_ends[-1] == "collision"


def test_progress_reward_pays_no_completion_on_a_colliding_step():
    env = _relocate(reward="progress", observation="relative")
    env.set_state(_colliding_on_target(env))
    _, _, term, _, ex = env.step(torch.zeros(1, env.nv))
    terms = {k.split("/")[-1]: float(v) for k, v in ex["log"].items() if "/reward/" in k}
    assert ex["events"][0].tolist()[:2] == [False, True] and bool(term[0])
    assert terms["completion"] == 0.0 and terms["collision"] < 0.0


def test_end_causes_rank_a_collision_above_success():
    """Events that name both (as an env without the kernel's rule might hand out)."""
    env = _relocate()
    term, trunc = torch.tensor([True, True]), torch.tensor([False, False])

    class _Two:
        num_envs = 2

    ev = torch.tensor([[1, 1, 0, 0, 0], [1, 0, 0, 0, 0]], dtype=torch.bool)
    assert end_causes(_Two(), term, trunc, {"events": ev}) == ["collision", "success"]
    assert env.num_envs == 1


def test_rollout_records_the_collision_not_a_success():
    env = _relocate()
    bad = _colliding_on_target(env)
    calls = []

    def policy(obs):
        if not calls:  # the first step of the round starts from the colliding state
            env.set_state(bad)
        calls.append(1)
        return torch.zeros(1, env.nv)

    (rec,) = rollout(env, policy, 1)
    print(rec)
    assert rec.end == "collision" and not rec.success and rec.length == 1


# ----------------------------------------------------------------------------- the latch
def _grasp(mission="inner_bp", **kw):
    return SpaceRobotEnv(
        SpaceRobotConfig.thesis(num_envs=1, mission=mission, sub_mission="grasp", **QUIET, **kw)
    )


def _tilted_latch_state(env, tilt_deg, rate=0.0):
    """The zero-pose arm's end effector on the grasp iSSI, the robot turned ``tilt_deg``
    about the iSSI centre (about an axis across the iSSI's axis): within the latch's 15 deg
    axis tolerance. All at rest but a shoulder rate ``rate`` [rad/s]."""
    s = env.state
    s[:, 7 : env.nq] = 0.0  # zero arm pose: the end effector mates the grasp iSSI
    env.set_state(s)
    centre = env.end_effector_pose()[0, :3].double().numpy()
    turn = Rotation.from_rotvec(math.radians(tilt_deg) * np.array([0.0, 0.0, 1.0])).as_matrix()
    s = _rotated_about(env.state, centre, turn)
    s[:, env.nq :] = 0.0
    s[0, env.nq + 6 + 1] = rate
    return s


def _payload_com_world(env, rel):
    """World COM of the dynamics' payload box held at ``rel`` (7,) in the end effector."""
    ee = env.end_effector_pose()[0].double()
    r_ee = torch.as_tensor(Rotation.from_quat(ee[3:].numpy()).as_matrix())
    r_rel = torch.as_tensor(Rotation.from_quat(rel[3:].numpy()).as_matrix())
    ahead = torch.tensor([0.5 * env.task.payload_size[0], 0.0, 0.0], dtype=torch.float64)
    return ee[:3] + r_ee @ (rel[:3] + r_rel @ ahead)


@pytest.mark.parametrize("tilt", [0.0, 5.0, 10.0, 14.9])
def test_tilted_latch_moves_nothing_and_zero_action_never_disconnects(tilt):
    env = _grasp()
    env.set_state(_tilted_latch_state(env, tilt))
    port, port_n = _vec(env, K.P_PORT), _vec(env, K.P_PORT_N)
    # the stowed payload's COM (dynamics box at its stowed pose) and the robot's
    stow = torch.as_tensor(env.task.fp[K.P_STOW_P : K.P_STOW_P + 3])
    r_stow = torch.as_tensor(
        Rotation.from_quat(env.task.fp[K.P_STOW_Q : K.P_STOW_Q + 4]).as_matrix()
    )
    c_pay = stow + r_stow @ torch.tensor([0.5 * env.task.payload_size[0], 0.0, 0.0]).double()
    m_pay = float(env.task.payload_mass)
    m_rob = float(env.robot_design.total_mass)
    env.momentum()  # syncs the body properties
    c_rob = env.sim.system_com(env.state[:, : env.nq])[0].double()
    com_before = (m_rob * c_rob + m_pay * c_pay) / (m_rob + m_pay)

    _, _, term, _, ex = env.step(torch.zeros(1, env.nv))
    assert int(env.attached[0]) == 1 and int(env.phase[0]) == 1
    assert not ex["events"].any() and not term.any()
    rel = env.payload_pose[0].double()
    angle = 2.0 * math.degrees(math.acos(min(1.0, abs(float(rel[6])))))
    print(f"tilt {tilt} deg: payload turned {angle:.3f} deg in the end effector")
    assert angle == pytest.approx(tilt, abs=0.05)
    # the payload did not move: its connecting iSSI is on its port, its mass where it was
    ts = env.task_state()
    assert float((ts["moving"][0] - port).norm()) < 1e-6
    assert float(-(ts["axis"][0] @ port_n)) > math.cos(math.radians(1e-3))
    env.momentum()
    com_after = env.sim.system_com(env.state[:, : env.nq])[0].double()
    assert float((_payload_com_world(env, rel) - c_pay).norm()) < 1e-6
    assert float((com_after - com_before).norm()) < 1e-6

    # zero action: the robot at rest holds the payload on its port, the task never ends
    for _ in range(40):
        _, _, term, trunc, ex = env.step(torch.zeros(1, env.nv))
        assert not ex["events"][0, 0] and not term.any()
    axial = float((env.task_state()["moving"][0] - port) @ port_n)
    assert abs(axial) < 1e-6

    # a sideways slide of 0.15 m (across the port's axis) is not a disconnect
    s = env.state
    side = torch.linalg.cross(port_n, torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))
    s[0, :3] += 0.15 * side / side.norm()
    env.set_state(s)
    _, _, term, _, ex = env.step(torch.zeros(1, env.nv))
    assert not ex["events"][0, 0]
    # a pull of 0.15 m along the port's axis is
    s = env.state
    s[0, :3] += 0.15 * port_n - 0.15 * side / side.norm()
    env.set_state(s)
    _, rew, term, _, ex = env.step(torch.zeros(1, env.nv))
    assert ex["events"][0].tolist() == [True, False, False, False, False] and bool(term[0])
    assert float(rew[0]) > 999.0


@pytest.mark.parametrize("tilt", [0.0, 14.9])
def test_tilted_latch_conserves_momentum_and_the_dynamics_stay_consistent(tilt):
    """A moving capture at a tilt (``u+ = D_new^-1 D_old u-`` with the payload's mass where
    it is), then joint torques only: the momentum of robot + payload stays put."""
    env = _grasp()
    env.set_state(_tilted_latch_state(env, tilt, rate=0.02))
    P0, H0 = env.momentum()
    env.step(torch.zeros(1, env.nv))
    assert int(env.attached[0]) == 1
    P1, H1 = env.momentum()
    assert torch.allclose(P1, P0, atol=1e-9) and torch.allclose(H1, H0, atol=1e-9)
    assert float(P0.norm()) > 1e-3
    act = torch.zeros(1, env.nv)
    act[0, 6 + 1], act[0, 6 + 2] = 0.01, -0.01
    for _ in range(20):
        env.step(act)
    P2, H2 = env.momentum()
    assert float((P2 - P1).norm()) < 1e-3 * float(P1.norm()) + 1e-9
    assert float((H2 - H1).norm()) < 1e-3 * float(H1.norm()) + 1e-9


@pytest.mark.parametrize("mission", ["inner_bp", "pm"])
def test_placed_payload_inertia_is_the_exact_tensor(mission):
    """The last body's COM, moments and products of inertia with a 14.9 deg latch against
    the tensor summed here from the link's own parts and the turned payload box; the
    products change the whole robot's angular response (the mass matrix's base block)."""
    env = _grasp(mission)
    nm = env.nm
    nominal = env.sim.body_properties()  # no payload yet
    env.set_state(_tilted_latch_state(env, 14.9))
    env.step(torch.zeros(1, env.nv))
    env.momentum()
    placed = env.sim.body_properties()
    assert placed["inertia"].shape[1] == nm + 2  # the bodies' moments and the products row
    rel = env.payload_pose[0].double()
    m_l = float(nominal["mass"][0, nm])
    c_l = nominal["com"][0, nm].double()
    i_l = torch.diag(nominal["inertia"][0, nm].double())
    m_p = float(env.task.payload_mass)
    a, b, c = env.task.payload_size
    moments = torch.tensor([b * b + c * c, a * a + c * c, a * a + b * b], dtype=torch.float64)
    i_p = torch.diag(moments) * m_p / 12
    r = torch.as_tensor(Rotation.from_quat(rel[3:].numpy()).as_matrix())
    ee = placed["ee_offset"][0].double()
    c_p = ee + rel[:3] + r @ torch.tensor([0.5 * a, 0.0, 0.0], dtype=torch.float64)
    m = m_l + m_p
    com = (m_l * c_l + m_p * c_p) / m

    def shift(mass, d):
        return mass * (d @ d * torch.eye(3, dtype=torch.float64) - torch.outer(d, d))

    exact = i_l + shift(m_l, c_l - com) + r @ i_p @ r.T + shift(m_p, c_p - com)
    assert float(placed["mass"][0, nm]) == pytest.approx(m)
    assert torch.allclose(placed["com"][0, nm].double(), com, atol=1e-12)
    assert torch.allclose(placed["inertia"][0, nm].double(), torch.diagonal(exact), rtol=1e-9)
    prod = torch.stack([exact[0, 1], exact[0, 2], exact[1, 2]])
    assert torch.allclose(placed["inertia"][0, nm + 1].double(), prod, rtol=1e-9, atol=1e-12)
    assert float(placed["com"][0, nm][1:].norm()) > 0.05  # the tilt moved the COM off axis
    # the products are in the dynamics: the base block of the mass matrix with them left
    # out responds differently to a torque
    products = exact - torch.diag(torch.diagonal(exact))
    q = env.state[:, : env.nq]
    r_base = torch.as_tensor(Rotation.from_quat(q[0, 3:7].numpy()).as_matrix())
    r_link = torch.as_tensor(
        Rotation.from_quat(env.end_effector_pose()[0, 3:].double().numpy()).as_matrix()
    )
    j_model = env.sim.mass_matrix(q)[0, 3:6, 3:6].double()
    j_without = j_model - r_base.T @ r_link @ products @ r_link.T @ r_base
    inv_m, inv_w = torch.linalg.inv(j_model), torch.linalg.inv(j_without)
    err = float(torch.linalg.matrix_norm(inv_m - inv_w, 2) / torch.linalg.matrix_norm(inv_m, 2))
    print(f"{mission}: products up to {float(products.abs().max()):.3f} kg m^2; leaving them")
    print(f"out would change the angular response by {100 * err:.1f} %")
    assert float(products.abs().max()) > 0.05


def test_nominal_latch_keeps_the_design_kernels_bodies_bit_for_bit():
    """A payload held at the nominal grasp (identity) leaves the design kernel's body
    properties untouched (so sub-missions that start holding it are unchanged)."""
    env = SpaceRobotEnv(SpaceRobotConfig.thesis(num_envs=2, sub_mission="relocate-payload"))
    env.momentum()
    props = env.sim.body_properties()
    raw = env.sim.compute_bodies(env.sim._design)
    assert torch.equal(props["com"], torch.as_tensor(raw["com"].numpy()))
    assert torch.equal(props["inertia"][:, : env.nm + 1], torch.as_tensor(raw["inertia"].numpy()))
    assert not props["inertia"][:, env.nm + 1].any()  # no products of inertia


def test_payload_pose_carries_into_the_next_sub_mission():
    """set_payload_pose moves the payload's moving element (relocate-payload) with it."""
    env = SpaceRobotEnv(SpaceRobotConfig.thesis(num_envs=1, sub_mission="relocate-payload"))
    before = env.task_state()["moving"][0].clone()
    turn = Rotation.from_rotvec(math.radians(10.0) * np.array([0.0, 0.0, 1.0]))
    env.set_payload_pose(torch.tensor([[0.0, 0.0, 0.0, *turn.as_quat()]]))
    after = env.task_state()["moving"][0]
    conn = float(_vec(env, K.P_CONN_E).norm())
    moved = float((after - before).norm())
    assert moved == pytest.approx(2.0 * conn * math.sin(math.radians(5.0)), rel=1e-6)
    env.reset()
    assert torch.equal(
        env.payload_pose[0], torch.tensor([0.0, 0, 0, 0, 0, 0, 1], dtype=env.payload_pose.dtype)
    )
    with pytest.raises(ValueError, match="zero quaternion"):
        env.set_payload_pose(torch.zeros(1, 7))


def test_generated_dynamics_use_the_products_of_inertia():
    """Kinetic energy of the robot spinning rigidly (joints locked) about its base after a
    14.9 deg latch, from the generated dynamics against ``1/2 w^T J w`` with ``J`` summed
    here from the body poses, masses, COMs, moments and the last body's products (and
    clearly not the one without the products)."""
    env = _grasp()
    env.set_state(_tilted_latch_state(env, 14.9))
    env.step(torch.zeros(1, env.nv))
    env.momentum()
    props = env.sim.body_properties()
    nb = env.nm + 1
    q = env.state[:, : env.nq].clone()
    poses = env.sim.body_poses(q)[0].double()
    base_p = poses[0, :3]
    r0 = torch.as_tensor(Rotation.from_quat(q[0, 3:7].numpy()).as_matrix())
    eye = torch.eye(3, dtype=torch.float64)
    j_sum, j_products = torch.zeros(3, 3, dtype=torch.float64), None
    for k in range(nb):
        rk = torch.as_tensor(Rotation.from_quat(poses[k, 3:].numpy()).as_matrix())
        own = torch.diag(props["inertia"][0, k].double())
        c = poses[k, :3] + rk @ props["com"][0, k].double() - base_p
        m = float(props["mass"][0, k])
        j_sum += rk @ own @ rk.T + m * (c @ c * eye - torch.outer(c, c))
        if k == nb - 1:
            pxy, pxz, pyz = props["inertia"][0, nb].double().tolist()
            prod = torch.tensor([[0, pxy, pxz], [pxy, 0, pyz], [pxz, pyz, 0]]).double()
            j_products = rk @ prod @ rk.T
    gaps = []
    for w in ([0.0, 0.0, 0.05], [0.05, 0.0, 0.0], [0.03, -0.04, 0.02]):
        u = torch.zeros(1, env.nv, dtype=torch.float64)
        w_base = torch.tensor(w, dtype=torch.float64)
        u[0, 3:6] = w_base  # base angular velocity in the base frame, base COM at rest
        energy = float(env.sim.kinetic_energy(q, u)[0])
        w_world = r0 @ w_base
        expect = 0.5 * float(w_world @ (j_sum + j_products) @ w_world)
        without = 0.5 * float(w_world @ j_sum @ w_world)
        print(w, energy, expect, without)
        assert energy == pytest.approx(expect, rel=1e-8)
        gaps.append(abs(expect - without) / expect)
    assert max(gaps) > 1e-2  # the products are not negligible here


def test_stored_context_resimulates_a_tilted_latch_exactly():
    """A 10 deg latch, then a step: the differentiable step and observation of the stored
    state with its stored context (which holds the latch's payload pose) equal the env's own,
    for a batch of num_envs and of another size, and still after the env has moved on (a
    reset puts its payload back at the nominal grasp)."""
    env = _grasp()
    env.set_state(_tilted_latch_state(env, 10.0))
    env.step(torch.zeros(1, env.nv))
    assert int(env.attached[0]) == 1
    pose = env.payload_pose
    assert float(pose[0, 6]) < math.cos(math.radians(4.0))  # turned about 10 deg
    ctx, s, d = env.step_context(), env.state, env.design
    assert ctx.dtype == torch.float64 and torch.equal(ctx[:, 2:], pose)
    a = torch.zeros(1, env.nv, dtype=torch.float64)
    a[0, 6 + 1], a[0, 6 + 2] = 0.3, -0.2
    env.step(a)
    want, want_obs = env.state, env.get_observations()["critic"]
    env.reset()  # the env's own pose is now the nominal one
    assert torch.equal(env.payload_pose[:, 6], torch.ones(1, dtype=env.payload_pose.dtype))
    for b in (1, 3):
        rows = [x.expand(b, -1) for x in (s, a, d, ctx)]
        got = env.transition(*rows[:3], context=rows[3])
        assert torch.allclose(got, want.expand(b, -1), rtol=0.0, atol=1e-12)
        flags = torch.cat([ctx[:, :2], pose], dim=1).expand(b, -1)
        obs = env.differentiable_observation(got, rows[2], flags)["critic"]
        assert torch.allclose(obs, want_obs.expand(b, -1), rtol=0.0, atol=1e-6)
    # without the pose a batch of another size steps the payload at the nominal grasp
    nominal = env.transition(*[x.expand(3, -1) for x in (s, a, d)])
    assert float((nominal - want).abs().max()) > 1e-9
    with pytest.raises(ValueError, match="context has shape"):
        env.transition(s, a, d, context=ctx[:, :5])


def test_set_state_restores_the_latch_pose():
    """A state saved with its payload pose (``set_state(..., payload_pose=...)``) steps as
    the env did from it, after a reset (nominal pose); without it the pose is kept."""
    env = _grasp()
    env.set_state(_tilted_latch_state(env, 10.0))
    env.step(torch.zeros(1, env.nv))
    s, pose = env.state, env.payload_pose
    a = torch.zeros(1, env.nv, dtype=torch.float64)
    a[0, 6 + 1] = 0.3
    env.step(a)
    want = env.state
    env.reset()
    env.attached[:], env.phase[:] = 1, 1
    env._attach(torch.arange(1))  # the payload columns of a latched env
    env.set_state(s)
    assert torch.equal(env.payload_pose[:, 6], torch.ones(1, dtype=pose.dtype))  # kept
    env.set_state(s, payload_pose=pose)
    assert torch.equal(env.payload_pose, pose)
    env.step(a)
    assert torch.allclose(env.state, want, rtol=0.0, atol=1e-12)


def test_route_planner_collides_with_the_turned_payload():
    """``collides(..., payload_pose=...)``: the nominal grasp is exactly the default; a
    payload turned 15 deg in the end effector changes what collides, and the robot is
    placed so that the turned payload's moving element is at the point asked about."""
    env = SpaceRobotEnv(SpaceRobotConfig.thesis(num_envs=1, sub_mission="relocate-payload"))
    ts = env.task_state()
    r0 = Rotation.from_quat(ts["ee_pose"][0, 3:].numpy()).as_matrix()
    pts = ts["moving"][0].numpy() + np.random.default_rng(0).uniform(-3.0, 3.0, (2000, 3))
    rots = np.repeat(r0[None], len(pts), 0)
    free = env.collides(pts, rots, True)
    nominal = np.array([0.0] * 6 + [1.0])
    assert torch.equal(env.collides(pts, rots, True, payload_pose=nominal), free)
    turn = Rotation.from_rotvec(math.radians(15.0) * np.array([0.0, 0.0, 1.0]))
    pose = np.array([0.0, 0.0, 0.0, *turn.as_quat()])
    turned = env.collides(pts, rots, True, payload_pose=pose)
    assert int((turned != free).sum()) > 10
    # the placement: the turned payload's connecting iSSI on the point
    held = torch.as_tensor(turn.as_matrix()) @ _vec(env, K.P_CONN_E)
    q = env._placements(torch.as_tensor(pts[:1]), torch.as_tensor(rots[:1]), env.design, held[None])
    s = env.state
    s[:, : env.nq] = q
    env.set_state(s, payload_pose=torch.as_tensor(pose)[None])
    assert float((env.task_state()["moving"][0] - torch.as_tensor(pts[0])).norm()) < 1e-9
    with pytest.raises(ValueError, match="payload_pose"):
        env.collides(pts, rots, True, payload_pose=np.zeros(7))
