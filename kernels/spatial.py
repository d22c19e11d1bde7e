"""Spatial-algebra building blocks (dtype-generic ``@wp.func``).

Conventions: spatial vectors are pairs of vec3 in the world frame about one reference point O
(the base centre of mass at the current instant, see :mod:`warp_spacebot.kernels.articulation`).
A motion vector (twist) is ``(w, v)``: angular velocity and the velocity of the body point at O.
A force vector (wrench) is ``(n, f)``: moment about O and force. A rigid-body spatial inertia
about O is the triple ``(m, h, J)``: mass [kg], first moment ``h = m c`` [kg m] with ``c`` the
centre of mass relative to O, and rotational inertia about O ``J = I_c - m [c]x [c]x`` [kg m^2].
Composite inertias are plain sums of these triples, which is why this form is used.
"""

from typing import Any

import warp as wp


@wp.func
def rotated_inertia(R: Any, diag: Any):
    """Principal moments ``diag`` (vec3) about body axes -> world inertia ``R diag(d) R^T``."""
    return R @ wp.diag(diag) @ wp.transpose(R)


@wp.func
def inertia_about_point(m: Any, c: Any, I_c: Any):
    """Rotational inertia about O of a body with mass ``m``, COM ``c`` (from O), COM inertia
    ``I_c``."""
    s = wp.skew(c)
    return I_c - m * (s @ s)


@wp.func
def inertia_apply(m: Any, h: Any, J: Any, w: Any, v: Any):
    """Spatial inertia (m, h, J) times twist (w, v) -> momentum wrench (n, f)."""
    return J @ w + wp.cross(h, v), m * v - wp.cross(h, w)


@wp.func
def cross_motion(w: Any, v: Any, xw: Any, xv: Any):
    """Spatial motion cross product ``(w, v) x (xw, xv)``."""
    return wp.cross(w, xw), wp.cross(w, xv) + wp.cross(v, xw)


@wp.func
def cross_force(w: Any, v: Any, n: Any, f: Any):
    """Spatial force cross product ``(w, v) x* (n, f)``."""
    return wp.cross(w, n) + wp.cross(v, f), wp.cross(w, f)


@wp.func
def rotate_x(R: Any, c: Any, s: Any):
    """``R @ Rx(theta)`` given ``c = cos(theta)``, ``s = sin(theta)``: rotate columns 1 and 2."""
    zero = c - c
    one = zero + type(c)(1.0)
    return R @ wp.matrix(one, zero, zero, zero, c, -s, zero, s, c, shape=(3, 3))


@wp.func
def rotate_z(R: Any, c: Any, s: Any):
    """``R @ Rz(theta)`` given ``c = cos(theta)``, ``s = sin(theta)``: rotate columns 0 and 1."""
    zero = c - c
    one = zero + type(c)(1.0)
    return R @ wp.matrix(c, -s, zero, s, c, zero, zero, zero, one, shape=(3, 3))


@wp.func
def column(R: Any, k: int):
    """Column ``k`` of a 3x3 matrix (a body axis expressed in the world frame)."""
    return wp.transpose(R)[k]


@wp.func
def quat_to_euler_zyx(x: Any, y: Any, z: Any, w: Any):
    """Unit quaternion (x, y, z, w) -> Z-Y-X Euler angles (alpha, beta, gamma) [rad].

    ``R = Rz(gamma) Ry(beta) Rx(alpha)``; beta is clamped to [-pi/2, pi/2] at the pole.
    """
    one = type(x)(1.0)
    two = type(x)(2.0)
    alpha = wp.atan2(two * (w * x + y * z), one - two * (x * x + y * y))
    sb = wp.clamp(two * (w * y - z * x), -one, one)
    beta = wp.asin(sb)
    gamma = wp.atan2(two * (w * z + x * y), one - two * (y * y + z * z))
    return wp.vector(alpha, beta, gamma)


@wp.kernel
def euler_zyx_kernel(
    q: wp.array2d(dtype=Any),
    # outputs
    euler: wp.array(dtype=Any),
):
    """Base Euler angles of each env from q (N, nq) (quaternion at columns 3..6) -> (N,) vec3."""
    i = wp.tid()
    n = wp.sqrt(q[i, 3] * q[i, 3] + q[i, 4] * q[i, 4] + q[i, 5] * q[i, 5] + q[i, 6] * q[i, 6])
    euler[i] = quat_to_euler_zyx(q[i, 3] / n, q[i, 4] / n, q[i, 5] / n, q[i, 6] / n)
