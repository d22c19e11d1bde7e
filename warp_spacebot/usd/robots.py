"""Robot stages: a :class:`~warp_spacebot.design.RobotDesign` as a ``UsdPhysics``
articulation with the simulator's own body properties, its visual geometry, and the body
poses from the simulator's kinematics (shared with the rollout stages).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, UsdGeom, UsdPhysics

from warp_spacebot import missions as tel_data
from warp_spacebot.design import RobotDesign
from warp_spacebot.kernels.articulation import joint_axes
from warp_spacebot.usd.geometry import _box, _cylinder, _mass_api, _place
from warp_spacebot.usd.stage import _attr, _authoring, _StageFile, _vec3f


def robot_body_properties(designs: RobotDesign | Sequence[RobotDesign]) -> dict[str, np.ndarray]:
    """Body properties of designs from the Warp simulator (float64 numpy).

    Returns:
        ``mass`` (N, nb), ``com`` (N, nb, 3), ``inertia`` (N, nb, 3), ``joint_offset``
        (N, Nm, 3), ``ee_offset`` (N, 3), ``joint_axis`` (Nm,) (see
        :meth:`warp_spacebot.sim.SpaceRobotSim.body_properties`).
    """
    from warp_spacebot.sim import SpaceRobotSim

    sim = SpaceRobotSim(designs, dtype="float64")
    return {k: v.cpu().numpy() for k, v in sim.body_properties().items()}


def _robot_visuals(stage, body_paths: list[str], design: RobotDesign) -> None:
    """Visual geometry under each body prim (body frames as in the simulator)."""
    lm, ee = design.link_model, design.end_effector
    _box(stage, f"{body_paths[0]}/Visual", design.base_dims, color="base")
    nm = design.nm
    for i in range(nm):
        b = body_paths[i + 1]
        length = design.link_lengths[i]
        _cylinder(
            stage,
            f"{b}/Actuator",
            lm.actuator_radius,
            lm.actuator_length,
            axis="X",
            color="actuator",
        )
        if length > 0:
            _cylinder(
                stage,
                f"{b}/Tube",
                lm.tube_outer_radius,
                length,
                axis="X",
                center=(0.5 * length, 0, 0),
                color="link",
            )
        if i == nm - 1:
            _cylinder(
                stage,
                f"{b}/EndEffector",
                0.5 * ee.diameter,
                ee.height,
                axis="X",
                center=(length + 0.5 * ee.height, 0, 0),
                color="issi",
            )
            if design.payload.mass > 0:
                size = design.payload.size
                _box(
                    stage,
                    f"{b}/Payload",
                    size,
                    center=(length + ee.height + 0.5 * size[0], 0, 0),
                    color="payload",
                )


def _body_names(nm: int) -> list[str]:
    return ["Base"] + [f"Link{i + 1}" for i in range(nm)]


def _design_attrs(prim, design: RobotDesign) -> None:
    _attr(prim, "baseDims", design.base_dims)
    _attr(prim, "baseMass", design.base_mass)
    _attr(prim, "linkLengths", design.link_lengths)
    _attr(prim, "payloadMass", design.payload.mass)
    _attr(prim, "payloadSize", design.payload.size)
    _attr(prim, "jointLimit", design.joint_limits)
    _attr(prim, "formFactor", design.form_factor or "")
    _attr(prim, "jointAxes", ["X" if a == 0 else "Z" for a in joint_axes(design.nm)])


@_authoring
def write_robot_stage(
    path, design: RobotDesign, name: str = "Robot", q=None, validate: bool = True
) -> Path:
    """Write a robot design as a ``UsdPhysics`` articulation (module docstring).

    Args:
        path: Output ``.usda`` path.
        design: The robot.
        name: Default prim name (a valid USD identifier).
        q: Optional pose (nq,) to place the bodies at (default: the zero pose at the origin).
        validate: Validate before moving the file into place.
    """
    if not Sdf.Path.IsValidIdentifier(name):
        raise ValueError(
            f"name={name!r} is not allowed: it must be a USD identifier "
            "(letters, digits, underscores, not starting with a digit)"
        )
    props = robot_body_properties(design)
    nm = design.nm
    names = _body_names(nm)
    sf = _StageFile(
        path,
        name,
        "robot",
        "A free-flying space robot (warp_spacebot "
        "RobotDesign) as a UsdPhysics articulation; body frames as in "
        "SpaceRobotSim (base frame at the base COM, link i frame at "
        "joint i).",
    )
    stage, root = sf.stage, sf.root
    UsdPhysics.ArticulationRootAPI.Apply(root)
    _design_attrs(root, design)
    scene = UsdPhysics.Scene.Define(stage, f"/{name}/PhysicsScene")
    scene.CreateGravityMagnitudeAttr(0.0)
    poses = _zero_pose_bodies(design, props) if q is None else _body_poses(design, q)[0]
    body_paths = []
    for i, bname in enumerate(names):
        bpath = f"/{name}/{bname}"
        x = UsdGeom.Xform.Define(stage, bpath)
        _place(x, poses[i, :3], poses[i, 3:])
        prim = x.GetPrim()
        mp = tel_data.MassProperties(
            float(props["mass"][0, i]),
            tuple(props["com"][0, i]),
            tuple(props["inertia"][0, i]),
            (0.0, 0.0, 0.0, 1.0),
        )
        _mass_api(prim, mp)
        body_paths.append(bpath)
    _robot_visuals(stage, body_paths, design)
    UsdGeom.Scope.Define(stage, f"/{name}/Joints")
    axes = joint_axes(nm)
    lim = math.degrees(design.joint_limits)
    for j in range(nm):
        jnt = UsdPhysics.RevoluteJoint.Define(stage, f"/{name}/Joints/joint{j + 1}")
        jnt.CreateBody0Rel().SetTargets([Sdf.Path(body_paths[j])])
        jnt.CreateBody1Rel().SetTargets([Sdf.Path(body_paths[j + 1])])
        jnt.CreateAxisAttr("X" if axes[j] == 0 else "Z")
        jnt.CreateLocalPos0Attr(_vec3f(props["joint_offset"][0, j]))
        jnt.CreateLocalRot0Attr(Gf.Quatf(1.0, 0.0, 0.0, 0.0))
        jnt.CreateLocalPos1Attr(Gf.Vec3f(0.0, 0.0, 0.0))
        jnt.CreateLocalRot1Attr(Gf.Quatf(1.0, 0.0, 0.0, 0.0))
        jnt.CreateLowerLimitAttr(-lim)
        jnt.CreateUpperLimitAttr(lim)
    return sf.commit(validate)


def _zero_pose_bodies(design: RobotDesign, props) -> np.ndarray:
    """Body poses (nb, 7) at the zero pose with the base at the origin."""
    nb = design.num_bodies
    out = np.zeros((nb, 7))
    out[:, 6] = 1.0
    for j in range(design.nm):
        out[j + 1, :3] = out[j, :3] + props["joint_offset"][0, j]
    return out


def _body_poses(designs, q_frames) -> np.ndarray:
    """Body poses from the simulator's kinematics.

    Args:
        designs: One design or a list (one per env).
        q_frames: (nq,), (N, nq) or (T, N, nq) positions.

    Returns:
        (T, N, nb, 7) poses, position + quaternion (x, y, z, w).
    """
    import torch

    from warp_spacebot.sim import SpaceRobotSim

    designs = [designs] if isinstance(designs, RobotDesign) else list(designs)
    q = np.asarray(
        q_frames.detach().cpu().numpy() if isinstance(q_frames, torch.Tensor) else q_frames,
        dtype=np.float64,
    )
    if q.ndim == 1:
        q = q[None, None]
    elif q.ndim == 2:
        q = q[None]
    T, N, nq = q.shape
    if N != len(designs):
        raise ValueError(f"q has {N} envs but {len(designs)} designs were given")
    sim = SpaceRobotSim(designs, dtype="float64")
    if nq != sim.nq:
        raise ValueError(f"q has {nq} coordinates per env: expected nq = {sim.nq}")
    out = np.empty((T, N, sim.num_bodies, 7))
    for t in range(T):
        out[t] = sim.body_poses(torch.as_tensor(q[t])).cpu().numpy()
    return out if T > 1 else out[0]
