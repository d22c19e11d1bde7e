"""Floating-base articulation dynamics, generated per joint count and dtype.

Algorithm, chosen by measurement. The composite-rigid-body algorithm (CRBA) builds the
generalized inertia ``D(q)`` (nv x nv), the recursive Newton-Euler algorithm (RNEA) gives the
bias ``C(q, u) u`` and the inverse dynamics, and an unrolled Cholesky factorisation solves
``udot = D^-1 (tau - C u)``. The articulated-body algorithm (ABA) is generated too
(``algorithm="aba"``) and agrees to ~1e-14. Measured on one core (24U base + 5-joint arm,
1024 robots, RK4, CPU time, best of 3, machine shared): forward robot-steps/s CRBA 403k / ABA
420k in float32 and 363k / 397k in float64; forward + backward (tape) cost CRBA 5.9x / ABA 6.4x
the CRBA forward in float64, i.e. equal within the noise. CRBA stays the default because the
two are equally fast for nv = 11..13, the Cholesky solve of the SPD ``D`` is the more robust
one numerically, and ``D`` and the inverse dynamics are needed anyway (Ta-DAH's manipulability
and base-wrench objectives, the tests), so one set of generated code serves all of them.

Body properties: mass, COM in the body frame and principal moments along the body axes per
body; an ``body_inertia`` array with one row more (``(N, Nm + 2)``) holds, in that row, the
last body's products of inertia ``(J_xy, J_xz, J_yz)`` about its COM in its frame (a payload
held turned, as the space robot's latch may leave it); without the row there are none.

Everything is computed in the world frame about one reference point O: the base centre of mass
at the current instant (so no large lever arms appear when the robot is far from the world
origin). Coordinates (``docs/CONVENTIONS.md``, MuJoCo's free-joint convention):

* ``q`` (nq = 7 + Nm): base position in world [m], base orientation quaternion (x, y, z, w),
  joint angles [rad].
* ``u`` (nv = 6 + Nm): base COM linear velocity in world [m/s], base angular velocity in the
  BASE frame [rad/s], joint rates [rad/s].
* ``tau`` (nv): force on the base in world [N], torque on the base about its COM in the base
  frame [N m], joint torques [N m].

With these coordinates the base columns of the motion subspace are ``(0, e_k)`` (linear) and
``(R0 e_k, 0)`` (angular, about O), and the base's velocity-product acceleration about the fixed
point O is ``(0, -w0 x v0)``; joint j contributes ``S_j = (a_j, r_j x a_j)``.

The kernels are generated as Python source (fully unrolled: one robot's step is straight-line
code with no loops or local arrays), loaded once per (Nm, dtype) as one Warp module, and cached
by Warp on disk by the hash of that source. See :func:`articulation_module`.
"""

from __future__ import annotations

import functools
import importlib.util
import linecache
import sys
import types

from warp_spacebot.kernels import integrators

__all__ = ["articulation_module", "generated_source", "joint_axes", "load_generated_module"]

_DTYPES = {"float32": "wp.float32", "float64": "wp.float64"}


def joint_axes(nm: int) -> tuple[int, ...]:
    """Rotation axis index (0 = x, 2 = z) of each joint in its link frame (fig. 4.2).

    Joint 1 and joint Nm roll about x, all others pitch about z. Raises ``ValueError`` for
    ``nm < 2``. The generated kinematics bake these axes in; :mod:`warp_spacebot.design`
    re-exports this function.
    """
    if nm < 2:
        raise ValueError(f"nm={nm!r} is not allowed: a space-robot arm needs nm >= 2 joints")
    return tuple(0 if (j == 0 or j == nm - 1) else 2 for j in range(nm))


class _Emitter:
    """Writes the unrolled straight-line code shared by all generated functions."""

    def __init__(self, nm: int):
        self.nm = nm
        self.nb = nm + 1
        self.nq = 7 + nm
        self.nv = 6 + nm
        self.axes = joint_axes(nm)
        self.lines: list[str] = []

    def __call__(self, line: str = "") -> None:
        self.lines.append("    " + line if line else "")

    # ---------------------------------------------------------------- kinematics
    def kinematics(self) -> None:
        """R_i (body rotation), r_i (frame origin from O), a_j (joint axis), body inertia about O."""
        e = self
        e("qn = wp.normalize(quatS(q[3], q[4], q[5], q[6]))")
        e("R0 = wp.quat_to_matrix(qn)")
        e("r0 = vec3()")
        e("m0 = body_mass[tid, 0]")
        e("c0 = R0 @ body_com[tid, 0]")
        e("h0 = m0 * c0")
        e("J0 = inertia_about_point(m0, c0, rotated_inertia(R0, body_inertia[tid, 0]))")
        for j in range(1, self.nm + 1):
            rot = "rotate_x" if self.axes[j - 1] == 0 else "rotate_z"
            e(f"r{j} = r{j - 1} + R{j - 1} @ joint_offset[tid, {j - 1}]")
            e(f"R{j} = {rot}(R{j - 1}, wp.cos(q[{6 + j}]), wp.sin(q[{6 + j}]))")
            e(f"a{j} = column(R{j}, {self.axes[j - 1]})")
            e(f"l{j} = wp.cross(r{j}, a{j})")
            e(f"m{j} = body_mass[tid, {j}]")
            e(f"c{j} = r{j} + R{j} @ body_com[tid, {j}]")
            e(f"h{j} = m{j} * c{j}")
            if j < self.nm:
                e(
                    f"J{j} = inertia_about_point(m{j}, c{j}, rotated_inertia(R{j}, body_inertia[tid, {j}]))"
                )
                continue
            # the last body may carry products of inertia (a payload held turned, e.g. by a
            # latch within the iSSI's angle tolerance): an extra row ``body_inertia[:, nb]``
            # = (Ixy, Ixz, Iyz) about its COM in its frame; without the row, none
            e(f"Iown{j} = rotated_inertia(R{j}, body_inertia[tid, {j}])")
            e(f"if body_inertia.shape[1] > {self.nb}:")
            e(f"    prod_v = body_inertia[tid, {self.nb}]")
            e(
                "    prod_m = mat33S(zero, prod_v[0], prod_v[1], prod_v[0], zero, prod_v[2], prod_v[1], prod_v[2], zero)"
            )
            e(f"    Iown{j} = Iown{j} + R{j} @ prod_m @ wp.transpose(R{j})")
            e(f"J{j} = inertia_about_point(m{j}, c{j}, Iown{j})")

    def velocities(self) -> None:
        """Body twists (w_i, v_i) about O."""
        e = self
        e("v0 = vec3(u[0], u[1], u[2])")
        e("w0 = R0 @ vec3(u[3], u[4], u[5])")
        for j in range(1, self.nm + 1):
            e(f"w{j} = w{j - 1} + a{j} * u[{5 + j}]")
            e(f"v{j} = v{j - 1} + l{j} * u[{5 + j}]")

    def rnea(self, acc: str | None) -> None:
        """Generalized forces ``tau_id`` (vecv) for accelerations ``acc`` (None: zero)."""
        e = self
        if acc is None:
            e("A0w = vec3()")
            e("A0v = -wp.cross(w0, v0)")
        else:
            e(f"A0w = R0 @ vec3({acc}[3], {acc}[4], {acc}[5])")
            e(f"A0v = vec3({acc}[0], {acc}[1], {acc}[2]) - wp.cross(w0, v0)")
        for j in range(1, self.nm + 1):
            e(f"cw{j}, cv{j} = cross_motion(w{j}, v{j}, a{j} * u[{5 + j}], l{j} * u[{5 + j}])")
            if acc is None:
                e(f"A{j}w = A{j - 1}w + cw{j}")
                e(f"A{j}v = A{j - 1}v + cv{j}")
            else:
                e(f"A{j}w = A{j - 1}w + a{j} * {acc}[{5 + j}] + cw{j}")
                e(f"A{j}v = A{j - 1}v + l{j} * {acc}[{5 + j}] + cv{j}")
        for j in range(self.nb):
            e(f"pn{j}, pf{j} = inertia_apply(m{j}, h{j}, J{j}, w{j}, v{j})")
            e(f"gn{j}, gf{j} = cross_force(w{j}, v{j}, pn{j}, pf{j})")
            e(f"an{j}, af{j} = inertia_apply(m{j}, h{j}, J{j}, A{j}w, A{j}v)")
            e(f"Fn{j} = an{j} + gn{j}")
            e(f"Ff{j} = af{j} + gf{j}")
        for j in range(self.nm - 1, -1, -1):
            e(f"Fn{j} = Fn{j} + Fn{j + 1}")
            e(f"Ff{j} = Ff{j} + Ff{j + 1}")
        e("Fb = wp.transpose(R0) @ Fn0")
        comps = ["Ff0[0]", "Ff0[1]", "Ff0[2]", "Fb[0]", "Fb[1]", "Fb[2]"]
        comps += [f"wp.dot(a{j}, Fn{j}) + wp.dot(l{j}, Ff{j})" for j in range(1, self.nm + 1)]
        e(f"tau_id = vecv({', '.join(comps)})")

    def composite(self) -> None:
        """Composite inertias (M_i, H_i, K_i) of bodies i..Nm about O."""
        e = self
        n = self.nm
        e(f"M{n} = m{n}")
        e(f"H{n} = h{n}")
        e(f"K{n} = J{n}")
        for j in range(n - 1, -1, -1):
            e(f"M{j} = M{j + 1} + m{j}")
            e(f"H{j} = H{j + 1} + h{j}")
            e(f"K{j} = K{j + 1} + J{j}")

    def mass_matrix_entries(self) -> dict[tuple[int, int], str]:
        """Emit ``D`` and return the expression of each lower-triangle entry (i >= j)."""
        e = self
        D: dict[tuple[int, int], str] = {}
        e("R0T = wp.transpose(R0)")
        e("Dll = M0")
        e("Dla = -(wp.skew(H0) @ R0)")
        e("Daa = R0T @ K0 @ R0")
        for i in range(3):
            for j in range(i + 1):
                D[(i, j)] = "Dll" if i == j else "zero"
        for i in range(3, 6):
            for j in range(3):
                D[(i, j)] = f"Dla[{j}, {i - 3}]"
            for j in range(3, i + 1):
                D[(i, j)] = f"Daa[{i - 3}, {j - 3}]"
        for k in range(1, self.nm + 1):
            e(f"sn{k}, sf{k} = inertia_apply(M{k}, H{k}, K{k}, a{k}, l{k})")
            e(f"sb{k} = R0T @ sn{k}")
            row = 5 + k
            for c in range(3):
                D[(row, c)] = f"sf{k}[{c}]"
                D[(row, 3 + c)] = f"sb{k}[{c}]"
            for j in range(1, k + 1):
                D[(row, 5 + j)] = f"(wp.dot(a{j}, sn{k}) + wp.dot(l{j}, sf{k}))"
        for (i, j), expr in D.items():
            e(f"D_{i}_{j} = {expr}")
        return {key: f"D_{key[0]}_{key[1]}" for key in D}

    def aba(self, out: str) -> None:
        """Articulated-body forward dynamics (Featherstone ch. 7, floating base); vecv ``out``.

        Articulated inertias about O are kept as 3x3 blocks ``[[A, B], [B^T, C]]`` acting on a
        twist (w, v); a rigid body's is ``(J, skew(h), m I)``. Used only when the module is
        built with ``algorithm="aba"`` (the benchmark's comparison, see the module docstring).
        """
        e = self
        n = self.nm
        e("eye = wp.identity(n=3, dtype=S)")
        for j in range(self.nb):
            e(f"IA{j} = J{j}")
            e(f"IB{j} = wp.skew(h{j})")
            e(f"IC{j} = eye * m{j}")
            e(f"pIn{j}, pIf{j} = inertia_apply(m{j}, h{j}, J{j}, w{j}, v{j})")
            e(f"pn{j}, pf{j} = cross_force(w{j}, v{j}, pIn{j}, pIf{j})")
        for j in range(1, n + 1):
            e(f"cw{j}, cv{j} = cross_motion(w{j}, v{j}, a{j} * u[{5 + j}], l{j} * u[{5 + j}])")
        for j in range(n, 0, -1):
            p = j - 1
            e(f"Un{j} = IA{j} @ a{j} + IB{j} @ l{j}")
            e(f"Uf{j} = wp.transpose(IB{j}) @ a{j} + IC{j} @ l{j}")
            e(f"dinv{j} = one / (wp.dot(a{j}, Un{j}) + wp.dot(l{j}, Uf{j}))")
            e(f"uu{j} = tau[{5 + j}] - wp.dot(a{j}, pn{j}) - wp.dot(l{j}, pf{j})")
            e(f"Ia{j} = IA{j} - wp.outer(Un{j}, Un{j}) * dinv{j}")
            e(f"Ib{j} = IB{j} - wp.outer(Un{j}, Uf{j}) * dinv{j}")
            e(f"Ic{j} = IC{j} - wp.outer(Uf{j}, Uf{j}) * dinv{j}")
            e(f"k{j} = uu{j} * dinv{j}")
            e(f"IA{p} = IA{p} + Ia{j}")
            e(f"IB{p} = IB{p} + Ib{j}")
            e(f"IC{p} = IC{p} + Ic{j}")
            e(f"pn{p} = pn{p} + pn{j} + Ia{j} @ cw{j} + Ib{j} @ cv{j} + Un{j} * k{j}")
            e(f"pf{p} = pf{p} + pf{j} + wp.transpose(Ib{j}) @ cw{j} + Ic{j} @ cv{j} + Uf{j} * k{j}")
        # Base: [A B; B^T C] (A0w, A0v) = (R0 tau_b - pn0, f - pf0), by the Schur complement on C.
        e("bn = R0 @ vec3(tau[3], tau[4], tau[5]) - pn0")
        e("bf = vec3(tau[0], tau[1], tau[2]) - pf0")
        e("Cinv = wp.inverse(IC0)")
        e("A0w = wp.inverse(IA0 - IB0 @ Cinv @ wp.transpose(IB0)) @ (bn - IB0 @ (Cinv @ bf))")
        e("A0v = Cinv @ (bf - wp.transpose(IB0) @ A0w)")
        qdd = []
        for j in range(1, n + 1):
            e(f"Pw{j} = A{j - 1}w + cw{j}")
            e(f"Pv{j} = A{j - 1}v + cv{j}")
            e(f"qdd{j} = (uu{j} - wp.dot(Un{j}, Pw{j}) - wp.dot(Uf{j}, Pv{j})) * dinv{j}")
            e(f"A{j}w = Pw{j} + a{j} * qdd{j}")
            e(f"A{j}v = Pv{j} + l{j} * qdd{j}")
            qdd.append(f"qdd{j}")
        e("wdb = wp.transpose(R0) @ A0w")
        e("vd0 = A0v + wp.cross(w0, v0)")
        comps = ["vd0[0]", "vd0[1]", "vd0[2]", "wdb[0]", "wdb[1]", "wdb[2]"] + qdd
        e(f"{out} = vecv({', '.join(comps)})")

    def cholesky_solve(self, rhs: str, out: str) -> None:
        """Solve ``D x = rhs`` with an unrolled Cholesky factorisation; write vecv ``out``."""
        e = self
        nv = self.nv
        for j in range(nv):
            s = " - ".join([f"D_{j}_{j}"] + [f"L_{j}_{k} * L_{j}_{k}" for k in range(j)])
            e(f"L_{j}_{j} = wp.sqrt({s})")
            e(f"inv_{j} = one / L_{j}_{j}")
            for i in range(j + 1, nv):
                s = " - ".join([f"D_{i}_{j}"] + [f"L_{i}_{k} * L_{j}_{k}" for k in range(j)])
                e(f"L_{i}_{j} = ({s}) * inv_{j}")
        for i in range(nv):
            s = " - ".join([f"{rhs}[{i}]"] + [f"L_{i}_{k} * y_{k}" for k in range(i)])
            e(f"y_{i} = ({s}) * inv_{i}")
        for i in range(nv - 1, -1, -1):
            s = " - ".join([f"y_{i}"] + [f"L_{k}_{i} * x_{k}" for k in range(i + 1, nv)])
            e(f"x_{i} = ({s}) * inv_{i}")
        e(f"{out} = vecv({', '.join(f'x_{i}' for i in range(nv))})")


_PROPS = (
    "body_mass: wp.array2d(dtype=S), body_com: wp.array2d(dtype=vec3), "
    "body_inertia: wp.array2d(dtype=vec3), joint_offset: wp.array2d(dtype=vec3)"
)
_PROP_ARGS = "body_mass, body_com, body_inertia, joint_offset"


ALGORITHMS = ("crba", "aba")


def generated_source(nm: int, dtype: str, algorithm: str = "crba") -> str:
    """Python source of the articulation module for ``nm`` joints and ``dtype``.

    ``algorithm`` selects the forward dynamics used by the RK4 step: ``"crba"`` (default:
    CRBA + RNEA + Cholesky) or ``"aba"`` (articulated-body algorithm, kept for comparison).
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm={algorithm!r} is not allowed: choose one of {ALGORITHMS}")
    if dtype not in _DTYPES:
        raise ValueError(f"dtype={dtype!r} is not allowed: choose one of {list(_DTYPES)}")
    joint_axes(nm)  # validates nm
    nq, nv, nb = 7 + nm, 6 + nm, nm + 1
    out: list[str] = [
        f'"""Generated by warp_spacebot.kernels.articulation: Nm={nm}, {dtype}, {algorithm}."""',
        "import warp as wp",
        "from warp_spacebot.kernels.spatial import (column, cross_force, cross_motion,",
        "    inertia_about_point, inertia_apply, rotate_x, rotate_z, rotated_inertia)",
        f"S = {_DTYPES[dtype]}",
        "vec3 = wp.types.vector(3, S)",
        "quatS = wp.types.quaternion(S)",
        "transformS = wp.types.transformation(S)",
        "spatialS = wp.types.vector(6, S)",
        "mat33S = wp.types.matrix((3, 3), S)",
        f"vecq = wp.types.vector({nq}, S)",
        f"vecv = wp.types.vector({nv}, S)",
        f"matv = wp.types.matrix(({nv}, {nv}), S)",
        f"NM = {nm}",
        "",
    ]

    def func(header: str, body) -> None:
        em = _Emitter(nm)
        em("zero = S(0.0)")
        em("one = S(1.0)")
        body(em)
        out.append("@wp.func")
        out.append(header)
        out.extend(em.lines)
        out.append("")

    # --- forward dynamics: udot = D^-1 (tau - C u)
    def fd(em):
        em.kinematics()
        em.velocities()
        if algorithm == "aba":
            em.aba("udot")
        else:
            em.rnea(None)
            em.composite()
            em.mass_matrix_entries()
            em("rhs = tau - tau_id")
            em.cholesky_solve("rhs", "udot")
        em("return udot")

    func(f"def forward_dynamics(q: vecq, u: vecv, tau: vecv, {_PROPS}, tid: int) -> vecv:", fd)

    # --- inverse dynamics: tau = D udot + C u
    def inv(em):
        em.kinematics()
        em.velocities()
        em.rnea("udot")
        em("return tau_id")

    func(f"def inverse_dynamics(q: vecq, u: vecv, udot: vecv, {_PROPS}, tid: int) -> vecv:", inv)

    # --- generalized inertia D(q)
    def mm(em):
        em.kinematics()
        em.composite()
        entries = em.mass_matrix_entries()
        flat = []
        for i in range(nv):
            for j in range(nv):
                flat.append(entries[(i, j)] if i >= j else entries[(j, i)])
        em(f"return matv({', '.join(flat)})")

    func(f"def mass_matrix(q: vecq, {_PROPS}, tid: int) -> matv:", mm)

    # --- momentum about the system COM (world) and kinetic energy
    def mom(em):
        em.kinematics()
        em.velocities()
        em("P = vec3()")
        em("HO = vec3()")
        em("T2 = zero")
        em("Mt = zero")
        em("Ht = vec3()")
        for j in range(nb):
            em(f"pn{j}, pf{j} = inertia_apply(m{j}, h{j}, J{j}, w{j}, v{j})")
            em(f"HO = HO + pn{j}")
            em(f"P = P + pf{j}")
            em(f"T2 = T2 + wp.dot(w{j}, pn{j}) + wp.dot(v{j}, pf{j})")
            em(f"Mt = Mt + m{j}")
            em(f"Ht = Ht + h{j}")
        em("csys = Ht / Mt")
        em("H = HO - wp.cross(csys, P)")
        em("return P, H, S(0.5) * T2, csys")

    func(f"def momentum_energy(q: vecq, u: vecv, {_PROPS}, tid: int):", mom)

    # --- body poses and end-effector pose / twist
    def poses(em):
        em.kinematics()
        em.velocities()
        em("p0 = vec3(q[0], q[1], q[2])")
        for j in range(nb):
            em(f"body_pose[tid, {j}] = transformS(p0 + r{j}, wp.quat_from_matrix(R{j}))")
        em(f"ree = r{nm} + R{nm} @ ee_offset[tid]")
        em(f"ee_pose[tid] = transformS(p0 + ree, wp.quat_from_matrix(R{nm}))")
        # Twist of the last body about O -> velocity of the end-effector point.
        em(f"vee = v{nm} + wp.cross(w{nm}, ree)")
        em(f"ee_vel[tid] = spatialS(w{nm}[0], w{nm}[1], w{nm}[2], vee[0], vee[1], vee[2])")
        em("return 0")

    transf = "transformS"
    spv = "spatialS"
    func(
        f"def kinematics_outputs(q: vecq, u: vecv, {_PROPS}, ee_offset: wp.array(dtype=vec3),"
        f" tid: int, body_pose: wp.array2d(dtype={transf}), ee_pose: wp.array(dtype={transf}),"
        f" ee_vel: wp.array(dtype={spv})) -> int:",
        poses,
    )

    fields = {"nv": nv, "props": _PROPS, "prop_args": _PROP_ARGS}
    out.append(
        _KERNELS.format(
            load_q=", ".join(f"q[tid, {k}]" for k in range(nq)),
            load_u=", ".join(f"u[tid, {k}]" for k in range(nv)),
            forward_dynamics_kernel=_DYNAMICS_KERNEL.format(
                name="forward_dynamics", x="tau", out="udot", **fields
            ),
            inverse_dynamics_kernel=_DYNAMICS_KERNEL.format(
                name="inverse_dynamics", x="udot", out="tau", **fields
            ),
            transf=transf,
            spv=spv,
            **fields,
        )
    )
    return "\n".join(out)


# One kernel per vector-valued dynamics function of (q, u, x): ``out[tid] = name(q, u, x)``.
_DYNAMICS_KERNEL = """
@wp.kernel
def {name}_kernel(q: wp.array2d(dtype=S), u: wp.array2d(dtype=S), {x}: wp.array2d(dtype=S), {props},
                  # outputs
                  {out}: wp.array2d(dtype=S)):
    tid = wp.tid()
    r = {name}(load_q(q, tid), load_v(u, tid), load_v({x}, tid), {prop_args}, tid)
    for k in range({nv}):
        {out}[tid, k] = r[k]
"""

# Thin kernels over the generated funcs. The RK4 step kernel lives in kernels/integrators.py
# and is appended by articulation_module(); these are the evaluation kernels of the sim API.
_KERNELS = """
@wp.func
def load_q(q: wp.array2d(dtype=S), tid: int) -> vecq:
    return vecq({load_q})

@wp.func
def load_v(u: wp.array2d(dtype=S), tid: int) -> vecv:
    return vecv({load_u})

{forward_dynamics_kernel}
{inverse_dynamics_kernel}
@wp.kernel
def mass_matrix_kernel(q: wp.array2d(dtype=S), {props},
                       # outputs
                       D: wp.array3d(dtype=S)):
    tid = wp.tid()
    M = mass_matrix(load_q(q, tid), {prop_args}, tid)
    for i in range({nv}):
        for j in range({nv}):
            D[tid, i, j] = M[i, j]

@wp.kernel
def momentum_kernel(q: wp.array2d(dtype=S), u: wp.array2d(dtype=S), {props},
                    # outputs
                    lin: wp.array(dtype=vec3), ang: wp.array(dtype=vec3), energy: wp.array(dtype=S),
                    com: wp.array(dtype=vec3)):
    tid = wp.tid()
    P, H, T, c = momentum_energy(load_q(q, tid), load_v(u, tid), {prop_args}, tid)
    lin[tid] = P
    ang[tid] = H
    energy[tid] = T
    com[tid] = vec3(q[tid, 0], q[tid, 1], q[tid, 2]) + c

@wp.kernel
def kinematics_kernel(q: wp.array2d(dtype=S), u: wp.array2d(dtype=S), {props}, ee_offset: wp.array(dtype=vec3),
                      # outputs
                      body_pose: wp.array2d(dtype={transf}), ee_pose: wp.array(dtype={transf}),
                      ee_vel: wp.array(dtype={spv})):
    tid = wp.tid()
    kinematics_outputs(load_q(q, tid), load_v(u, tid), {prop_args}, ee_offset, tid, body_pose, ee_pose, ee_vel)
"""


@functools.cache
def articulation_module(nm: int, dtype: str, algorithm: str = "crba") -> types.ModuleType:
    """The generated Warp module for ``nm`` joints, ``dtype`` ("float32" or "float64") and
    forward-dynamics ``algorithm`` ("crba" or "aba").

    The source is registered with :mod:`linecache` so Warp (which reads kernel source through
    :mod:`inspect`) can compile it; its kernels share one Warp module, so all of them compile
    in one go, and Warp's on-disk cache keys them by the source hash.
    """
    source = generated_source(nm, dtype, algorithm) + "\n" + integrators.rk4_source(nm)
    tag = "" if algorithm == "crba" else f"_{algorithm}"
    return load_generated_module(
        f"warp_spacebot.kernels._generated_nm{nm}_{dtype}{tag}",
        f"<warp_spacebot-generated nm={nm} {dtype} {algorithm}>",
        source,
    )


def load_generated_module(name: str, filename: str, source: str) -> types.ModuleType:
    """Execute generated kernel ``source`` as the module ``name`` (put in :data:`sys.modules`).

    The source is registered with :mod:`linecache` under the pseudo file name ``filename``
    (``"<...>"``) so Warp, which reads kernel source through :mod:`inspect`, can compile it.
    The one loader of the package's generated modules (this module's and Ta-DAH's rollout,
    :mod:`warp_spacebot.kernels.tadah_rollout`).
    """
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    spec = importlib.util.spec_from_loader(name, loader=None)
    module = importlib.util.module_from_spec(spec)
    module.__file__ = filename
    sys.modules[name] = module
    exec(compile(source, filename, "exec"), module.__dict__)
    return module
