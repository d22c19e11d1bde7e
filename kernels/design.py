"""Design -> rigid-body properties, as a differentiable Warp kernel.

From the raw design numbers of each env (base dims and mass, link lengths, payload mass and
size, link, end-effector and mount model constants) the kernel derives every body's mass, centre of
mass, principal inertia and the joint frames. It runs on the tape in front of the dynamics,
so gradients of any simulated quantity reach the raw design numbers.

Bodies (``docs/CONVENTIONS.md``, "Robot model"): body 0 is the base box, body i (1..Nm) is
link i: the joint-i actuator (a solid cylinder along the link x axis, centred on joint i) plus
the aluminium tube of length l_i from joint i to joint i+1. The last body also carries the
end-effector iSSI (a solid cylinder after the tube) and the payload box after that. All parts
lie on the link's x axis and are symmetric about it, so each body's principal axes are its
frame axes and its inertia is stored as three principal moments.
"""

from typing import Any

import warp as wp

# Column order of the per-env ``model`` array (warp_spacebot.design.MODEL_CONSTANT_NAMES).
M_TUBE_LIN_DENSITY = wp.constant(0)
M_TUBE_RO = wp.constant(1)
M_TUBE_RI = wp.constant(2)
M_ACT_MASS = wp.constant(3)
M_ACT_R = wp.constant(4)
M_ACT_L = wp.constant(5)
M_EE_MASS = wp.constant(6)
M_EE_R = wp.constant(7)
M_EE_H = wp.constant(8)
M_MOUNT_X = wp.constant(9)
M_MOUNT_Y = wp.constant(10)
M_MOUNT_Z = wp.constant(11)


@wp.func
def box_inertia(m: Any, size: Any):
    """Principal moments [kg m^2] of a uniform box of mass ``m`` and edge lengths ``size``."""
    k = m / type(m)(12.0)
    return type(size)(
        k * (size[1] * size[1] + size[2] * size[2]),
        k * (size[0] * size[0] + size[2] * size[2]),
        k * (size[0] * size[0] + size[1] * size[1]),
    )


@wp.func
def cylinder_x_inertia(m: Any, r_out: Any, r_in: Any, length: Any):
    """Principal moments about the COM of a (hollow) cylinder along x: (Ixx, Iyy = Izz)."""
    r2 = r_out * r_out + r_in * r_in
    return m * r2 / type(m)(2.0), m * (type(m)(3.0) * r2 + length * length) / type(m)(12.0)


# Column layout of the packed per-env design vector (warp_spacebot.sim.DesignLayout):
# [dx, dy, dz, m_sc, l_1 .. l_Nm, m_payload, px, py, pz].
D_BASE_MASS = wp.constant(3)
D_LINK0 = wp.constant(4)


@wp.func
def payload_columns(design: wp.array2d(dtype=Any), e: int, nm: int):
    """Env ``e``'s payload columns of the design: mass [kg] and box size ``(px, py, pz)`` [m]."""
    k = D_LINK0 + nm
    return design[e, k], wp.vector(design[e, k + 1], design[e, k + 2], design[e, k + 3])


@wp.kernel
def bodies_from_design(
    nm: int,
    design: wp.array2d(dtype=Any),
    model: wp.array2d(dtype=Any),
    # outputs
    body_mass: wp.array2d(dtype=Any),
    body_com: wp.array2d(dtype=Any),
    body_inertia: wp.array2d(dtype=Any),
    joint_offset: wp.array2d(dtype=Any),
    ee_offset: wp.array(dtype=Any),
):
    """Launch over (num_envs, Nm + 1); thread (e, i) writes body i of env e.

    Shapes: design (N, 8 + Nm) packed as [dx, dy, dz [m], m_sc [kg], l_1..l_Nm [m],
    m_payload [kg], px, py, pz [m]]; model (N, 12) link, end-effector and mount constants. Outputs:
    body_mass (N, Nm+1) [kg]; body_com (N, Nm+1) vec3 in the body frame [m]; body_inertia
    (N, Nm+1) vec3 principal moments about the COM [kg m^2]; joint_offset (N, Nm) vec3, joint j
    in its parent frame [m]; ee_offset (N,) vec3, end-effector frame in the last body [m].
    """
    e, i = wp.tid()
    zero = design[e, D_BASE_MASS] - design[e, D_BASE_MASS]
    half = zero + type(zero)(0.5)
    if i == 0:
        dims = wp.vector(design[e, 0], design[e, 1], design[e, 2])
        body_mass[e, 0] = design[e, D_BASE_MASS]
        body_com[e, 0] = wp.vector(zero, zero, zero)
        body_inertia[e, 0] = box_inertia(design[e, D_BASE_MASS], dims)
        # The arm mounts at the centre of the +X face (fig. 3.4), plus the design's
        # mount_offset (a study option, zero by default).
        joint_offset[e, 0] = wp.vector(
            half * dims[0] + model[e, M_MOUNT_X], model[e, M_MOUNT_Y], model[e, M_MOUNT_Z]
        )
        return

    length = design[e, D_LINK0 + i - 1]
    m_act = model[e, M_ACT_MASS]
    m_tube = model[e, M_TUBE_LIN_DENSITY] * length
    ixx_a, iyy_a = cylinder_x_inertia(m_act, model[e, M_ACT_R], zero, model[e, M_ACT_L])
    ixx_t, iyy_t = cylinder_x_inertia(m_tube, model[e, M_TUBE_RO], model[e, M_TUBE_RI], length)
    x_t = half * length

    # Parts along x: (mass, x of COM, Ixx, Iyy about own COM, Izz about own COM).
    m_sum = m_act + m_tube
    mx_sum = m_tube * x_t
    ixx = ixx_a + ixx_t
    iyy_own = iyy_a + iyy_t
    izz_own = iyy_a + iyy_t
    mxx_sum = m_tube * x_t * x_t
    if i == nm:
        m_ee = model[e, M_EE_MASS]
        h_ee = model[e, M_EE_H]
        ixx_e, iyy_e = cylinder_x_inertia(m_ee, model[e, M_EE_R], zero, h_ee)
        x_e = length + half * h_ee
        m_p, size = payload_columns(design, e, nm)
        ip = box_inertia(m_p, size)
        x_p = length + h_ee + half * size[0]
        m_sum = m_sum + m_ee + m_p
        mx_sum = mx_sum + m_ee * x_e + m_p * x_p
        mxx_sum = mxx_sum + m_ee * x_e * x_e + m_p * x_p * x_p
        ixx = ixx + ixx_e + ip[0]
        iyy_own = iyy_own + iyy_e + ip[1]
        izz_own = izz_own + iyy_e + ip[2]
        ee_offset[e] = wp.vector(length + h_ee, zero, zero)
    else:
        joint_offset[e, i] = wp.vector(length, zero, zero)

    x_c = mx_sum / m_sum
    # Parallel-axis shift of the transverse moments to the body COM: sum m x^2 - M X^2.
    shift = mxx_sum - m_sum * x_c * x_c
    body_mass[e, i] = m_sum
    body_com[e, i] = wp.vector(x_c, zero, zero)
    body_inertia[e, i] = wp.vector(ixx, iyy_own + shift, izz_own + shift)
