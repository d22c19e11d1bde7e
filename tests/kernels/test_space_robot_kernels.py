"""Gradient checks of the space-robot env kernels (kernels/space_robot/) that its taped
transition and differentiable observation launch: ``split_state``, ``join_state``,
``arm_inertia``, ``actuate`` and ``observe``. Not checked: ``pose_collisions`` and
``env_post_step`` (flags, rewards and in-place state write-back, never taped; its
step is pinned (to a measured tolerance) by
``tests/envs/space_robot/test_space_robot_regression.py``)."""

import numpy as np
import pytest
import warp as wp
from kernel_checks import (
    assert_gradcheck,
    assert_tape_matches_fd,
    named,
    random_state,
    rng,
    zeros,
)

from warp_spacebot.kernels import space_robot as K
from warp_spacebot.kernels.space_robot.params import ACTUATOR_ARRAYS


def test_split_and_join_state_gradcheck(sim):
    q, u = random_state(sim, 40)
    n, nq, nv = sim.num_envs, sim.nq, sim.nv
    state = np.concatenate([q, u], axis=1)
    assert_gradcheck(
        K.split_state,
        dim=(n, nq + nv),
        inputs=[named(state), nq],
        outputs=[zeros((n, nq)), zeros((n, nv))],
    )
    assert_gradcheck(
        K.join_state,
        dim=(n, nq + nv),
        inputs=[named(q), named(u), nq],
        outputs=[zeros((n, nq + nv))],
    )


def _mass_matrix(sim, q):
    n, nv = sim.num_envs, sim.nv
    D = wp.zeros((n, nv, nv), dtype=wp.float64, device="cpu")
    wp.launch(
        sim.kernels.mass_matrix_kernel, dim=n, inputs=[named(q), *sim.body_arrays()[:4]],
        outputs=[D], device="cpu",
    )  # fmt: skip
    return D.numpy()


def test_arm_inertia_gradcheck(sim):
    q, _ = random_state(sim, 41)
    n, nm = sim.num_envs, sim.nm
    assert_gradcheck(
        K.arm_inertia, dim=(n, nm, nm), inputs=[named(_mass_matrix(sim, q))],
        outputs=[zeros((n, nm, nm))],
    )  # fmt: skip


# Envs here saturate: the target modes' torques are scaled down together (``scale`` in
# ``actuate``), the case whose adjoint was wrong before the kernel's loops were unrolled and
# its accelerations no longer read back from its own output (now ``servo_accelerations``
# writes them in a launch of its own and ``actuate`` only reads them).
@pytest.mark.parametrize("mode", ["torque", "joint_position", "joint_velocity"])
def test_actuate_gradcheck(sim, env, mode):
    """All three action modes with the servo on (the env's constants): each launch, and in
    the target modes ``servo_accelerations`` -> ``actuate`` composed as the env runs them."""
    g = rng(42)
    q, u = random_state(sim, 43)
    n, nm, nv = sim.num_envs, sim.nm, sim.nv
    action = g.uniform(-0.8, 0.8, (n, nv))
    arm = np.stack([_mass_matrix(sim, q)[i, 6:, 6:] for i in range(n)])  # SPD, pose-like
    free = 1.0 / np.diagonal(np.linalg.inv(arm), axis1=1, axis2=2)
    m = K.ACTION_MODES[mode]
    act = K.actuator_params(
        {name: getattr(env._act, name) for name in ACTUATOR_ARRAYS}, m, 1, env.dtype
    )

    def actuate_inputs(q, u, action, arm, accel):
        return [q, u, action, arm, named(free, requires_grad=False), accel, act, nm]

    accel = np.zeros((n, nm))
    if mode != "torque":
        servo_inputs = [named(q), named(u), named(action), named(arm), act]
        assert_gradcheck(
            K.servo_accelerations, dim=(n, nm), inputs=servo_inputs, outputs=[zeros((n, nm))]
        )
        out = zeros((n, nm))
        wp.launch(
            K.servo_accelerations, dim=(n, nm), inputs=servo_inputs, outputs=[out], device="cpu"
        )
        accel = out.numpy()
        torques = np.einsum("njk,nk->nj", arm, accel)
        assert np.any(np.abs(torques) > act.joint_torque.numpy())  # the common scaling is on

        def composed(q, u, action, arm):
            acc = wp.zeros((n, nm), dtype=q.dtype, device="cpu", requires_grad=True)
            tau = wp.zeros((n, nv), dtype=q.dtype, device="cpu", requires_grad=True)
            wp.launch(
                K.servo_accelerations, dim=(n, nm), inputs=[q, u, action, arm, act],
                outputs=[acc], device="cpu",
            )  # fmt: skip
            wp.launch(
                K.actuate, dim=n, inputs=actuate_inputs(q, u, action, arm, acc),
                outputs=[tau], device="cpu",
            )  # fmt: skip
            return [tau]

        assert_gradcheck(composed, None, [named(x) for x in (q, u, action, arm)])
    assert_gradcheck(
        K.actuate,
        dim=n,
        inputs=actuate_inputs(named(q), named(u), named(action), named(arm), named(accel)),
        outputs=[zeros((n, nv))],
    )


@pytest.mark.parametrize("obs_mode", [K.OBS_RELATIVE, K.OBS_THESIS])
def test_observe_tape_matches_finite_differences(sim, env, obs_mode):
    """``observe`` writes float32 observations from float64 states: gradcheck's FD of float32
    outputs would be round-off over ``eps``, so the tape's adjoint is compared to central
    differences of float64 sums of the outputs with a larger step (kernel_checks)."""
    g = rng(44)
    n = env.num_envs
    q, u = random_state(sim, 45)
    q, u = q[:n], u[:n]
    pose = np.concatenate([g.standard_normal((n, 3)), q[:, 3:7]], axis=1)  # p, quat xyzw
    ip = env.task.ip.copy()
    ip[K.I_OBS] = obs_mode
    ints = [wp.array(v, dtype=wp.int32, device="cpu") for v in ([0, 1], [0, 0])]  # attached, phase
    # the attached env holds its payload turned 10 deg about z (a latch within tolerance)
    half = np.radians(10.0) / 2
    held = [
        wp.array([[0.0, 0.0, 0.0], [0.002, -0.001, 0.0]], dtype=wp.vec3d, device="cpu"),
        wp.array(
            [[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, np.sin(half), np.cos(half)]],
            dtype=wp.quatd,
            device="cpu",
        ),
    ]
    consts = [K.task_params(env.task.fp, ip, env.dtype), env.nm]

    def launch(q, u, ee_pose, ee_vel):
        obs = wp.zeros((n, env.obs_dim), dtype=wp.float32, device="cpu", requires_grad=True)
        tobs = wp.zeros((n, 6), dtype=wp.float32, device="cpu", requires_grad=True)
        progress = wp.zeros((n, 3), dtype=wp.float32, device="cpu")  # not differentiated
        wp.launch(
            K.observe, dim=n, inputs=[q, u, ee_pose, ee_vel, ints[0], *held, ints[1], *consts],
            outputs=[obs, tobs, progress], device="cpu",
        )  # fmt: skip
        return obs, tobs

    inputs = [named(q), named(u), named(pose, 7), named(0.2 * g.standard_normal((n, 6)), 6)]
    # quaternion normalisation and atan2 curve strongly: the step's truncation error is ~2e-4
    assert_tape_matches_fd(launch, inputs, seed=46, atol=1e-3, rtol=1e-3)
