"""Space-robot collision and iSSI-frame geometry (``@wp.func`` blocks).

**Geometry** (our collision model; the thesis used Panda3D): the base box (27 sample points:
corners, edge midpoints, face centres, centre), each link a capsule from joint i to joint i+1
(the last one to the end-effector face) of radius ``link_radius`` sampled at 4 points, and the
payload box (27 sample points), tested against the signed distance of the obstacles near the
task: oriented boxes (transport satellites, a stowed payload) and hexagonal prisms (the hub
and the back-plane modules). The hexagonal prism distance is the max of its slab distances,
exact inside and on the surface and a lower bound outside (conservative near vertical edges).
Why Warp geometry kernels and not newton's collision pipeline: the obstacles are a handful of
static convex shapes and the robot's shapes move with the generated articulation's poses; a
fused point-versus-SDF test in the same per-env thread costs a few hundred flops per robot
and needs no newton ``Model``/``State`` per env, no broad phase and no contact buffers
(contact forces are not simulated: the thesis's dynamics assume no contact, sec. 3.2).
Self-collision of the arm is not modelled.

The payload frame (:func:`payload_frame`) and the latch pose (:func:`latch_pose`) live here
too: where the carried or stowed payload is, for the collision test, the requirement and the
observation alike.
"""

from typing import Any

import warp as wp

from warp_spacebot.kernels.space_robot.params import OBSTACLE_BOX, OBSTACLE_HEX


@wp.func
def box_sdf(p: Any, half: Any):
    """Signed distance [m] of a point ``p`` (box frame) to a box of half extents ``half``."""
    d = wp.vector(wp.abs(p[0]) - half[0], wp.abs(p[1]) - half[1], wp.abs(p[2]) - half[2])
    zero = d[0] - d[0]
    outside = wp.length(wp.vector(wp.max(d[0], zero), wp.max(d[1], zero), wp.max(d[2], zero)))
    inside = wp.min(wp.max(d[0], wp.max(d[1], d[2])), zero)
    return outside + inside


@wp.func
def hex_prism_sdf(p: Any, half: Any):
    """Signed distance bound [m] of ``p`` (prism frame) to a hexagonal prism.

    ``half = (apothem, unused, half depth)``; the flats' normals lie at 0, 60 and 120 deg
    about the prism's z axis. Max of slab distances: exact inside, a lower bound outside.
    """
    x = p[0]
    c = type(x)(0.5)
    s = type(x)(0.8660254037844386)
    d0 = wp.abs(p[0]) - half[0]
    d1 = wp.abs(c * p[0] + s * p[1]) - half[0]
    d2 = wp.abs(-c * p[0] + s * p[1]) - half[0]
    dz = wp.abs(p[2]) - half[2]
    return wp.max(wp.max(d0, d1), wp.max(d2, dz))


@wp.func
def obstacle_sdf(p: Any, kind: int, centre: Any, rot: Any, half: Any):
    """Signed distance [m] of a world point to one obstacle (``rot``: world from local)."""
    local = wp.transpose(rot) @ (p - centre)
    if kind == OBSTACLE_HEX:
        return hex_prism_sdf(local, half)
    return box_sdf(local, half)


@wp.func
def scene_sdf(p: Any, near: int, obstacles: Any):
    """Smallest signed distance [m] of a world point to the static ``obstacles``
    (:data:`~.params.Obstacles`) whose bit is set in ``near`` (see :func:`near_obstacles`)."""
    x = p[0]
    d = type(x)(1.0e6)
    for k in range(obstacles.kind.shape[0]):
        if (near >> k) & 1 == 1:
            d = wp.min(
                d,
                obstacle_sdf(
                    p, obstacles.kind[k], obstacles.pos[k], obstacles.rot[k], obstacles.half[k]
                ),
            )
    return d


@wp.func
def near_obstacles(c: Any, radius: Any, obstacles: Any):
    """Bit mask of the ``obstacles`` whose bounding sphere meets the sphere (c, radius): a
    cheap broad phase so that the point tests only visit obstacles next to the robot."""
    mask = int(0)
    for k in range(obstacles.pos.shape[0]):
        if wp.length(obstacles.pos[k] - c) < radius + obstacles.bound[k]:
            mask = mask | (1 << k)
    return mask


@wp.func
def box_point(c: Any, rot: Any, half: Any, a: int, b: int, e: int):
    """Sample point (a, b, e) in {-1, 0, 1}^3 of an oriented box, world [m]."""
    h = half[0]
    fa = type(h)(float(a))
    fb = type(h)(float(b))
    fe = type(h)(float(e))
    return c + rot @ wp.vector(fa * half[0], fb * half[1], fe * half[2])


@wp.func
def box_hits_scene(c: Any, rot: Any, half: Any, near: int, obstacles: Any, clearance: Any):
    """1 if any of the box's 27 sample points lies inside an obstacle (or closer to one than
    ``clearance`` [m]), else 0."""
    for a in range(-1, 2):
        for b in range(-1, 2):
            for e in range(-1, 2):
                p = box_point(c, rot, half, a, b, e)
                if scene_sdf(p, near, obstacles) < clearance:
                    return 1
    return 0


@wp.func
def box_hits_box(c: Any, rot: Any, half: Any, oc: Any, orot: Any, ohalf: Any, clearance: Any):
    """1 if a sample point of box (c, rot, half) lies inside box (oc, orot, ohalf) (or closer
    than ``clearance``), else 0."""
    for a in range(-1, 2):
        for b in range(-1, 2):
            for e in range(-1, 2):
                if (
                    obstacle_sdf(box_point(c, rot, half, a, b, e), OBSTACLE_BOX, oc, orot, ohalf)
                    < clearance
                ):
                    return 1
    return 0


@wp.func
def capsule_hits(
    p0: Any,
    p1: Any,
    radius: Any,
    near: int,
    obstacles: Any,
    has_box: int,
    bc: Any,
    brot: Any,
    bhalf: Any,
):
    """1 if the capsule p0-p1 (sampled at 4 points) touches an obstacle or the extra box."""
    for k in range(4):
        p = p0 + (p1 - p0) * (type(radius)(float(k)) / type(radius)(3.0))
        if scene_sdf(p, near, obstacles) < radius:
            return 1
        if has_box == 1:
            if obstacle_sdf(p, OBSTACLE_BOX, bc, brot, bhalf) < radius:
                return 1
    return 0


@wp.func
def payload_frame(attached: int, ee_p: Any, ee_q: Any, rel_p: Any, rel_q: Any, task: Any):
    """Payload frame (origin, quaternion): when attached, the end-effector frame composed
    with the payload's pose in it, ``(rel_p, rel_q)`` (the pose it had there at the latch,
    :func:`latch_pose`; identity for a payload held in its nominal grasp), else stowed."""
    if attached == 1:
        return ee_p + wp.quat_rotate(ee_q, rel_p), ee_q * rel_q
    return task.stow_p, task.stow_q


@wp.func
def latch_pose(ee_p: Any, ee_q: Any, task: Any):
    """The stowed payload's pose in the end-effector frame ``(ee_p, ee_q)`` (position,
    quaternion): what the latch holds it at, so that attaching moves nothing."""
    return wp.quat_rotate_inv(ee_q, task.stow_p - ee_p), wp.quat_inverse(ee_q) * task.stow_q


@wp.func
def robot_collides(
    body_pose: wp.array2d(dtype=Any),
    i: int,
    nm: int,
    ee_p: Any,
    ee_q: Any,
    attached: int,
    rel_p: Any,
    rel_q: Any,
    dims: Any,
    task: Any,
    obstacles: Any,
):
    """1 if env ``i``'s base box, link capsules or carried payload touch an obstacle (or the
    base / links touch the still-stowed payload), else 0. ``dims``: base box (dx, dy, dz);
    ``(rel_p, rel_q)``: the carried payload's pose in the end-effector frame."""
    base_p = wp.transform_get_translation(body_pose[i, 0])
    base_rot = wp.quat_to_matrix(wp.transform_get_rotation(body_pose[i, 0]))
    n_obs = near_obstacles(base_p, task.reach + task.clearance, obstacles)
    has_payload = task.has_payload
    pp, pq = payload_frame(attached, ee_p, ee_q, rel_p, rel_q, task)
    prot = wp.quat_to_matrix(pq)
    pc = pp + prot @ task.box_c
    phalf = task.box_h
    stowed_obstacle = 0
    if has_payload == 1 and attached == 0:
        stowed_obstacle = 1
    base_half = dims * (dims[0] - dims[0] + type(dims[0])(0.5))
    clear = task.clearance
    if box_hits_scene(base_p, base_rot, base_half, n_obs, obstacles, clear) == 1:
        return 1
    if stowed_obstacle == 1:
        if box_hits_box(base_p, base_rot, base_half, pc, prot, phalf, clear) == 1:
            return 1
    radius = task.link_radius + clear
    for j in range(1, nm + 1):
        a = wp.transform_get_translation(body_pose[i, j])
        b = ee_p
        if j < nm:
            b = wp.transform_get_translation(body_pose[i, j + 1])
        if capsule_hits(a, b, radius, n_obs, obstacles, stowed_obstacle, pc, prot, phalf) == 1:
            return 1
    if has_payload == 1 and attached == 1:
        if box_hits_scene(pc, prot, phalf, n_obs, obstacles, clear) == 1:
            return 1
    return 0
