"""Rollout stages: robots' bodies as time-sampled transforms over a reference to the
telescope stage (``timeCodesPerSecond = 1 / dt``), placed in the telescope frame by
:func:`default_robot_placement` unless told otherwise.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

from warp_spacebot import missions as tel_data
from warp_spacebot.design import RobotDesign
from warp_spacebot.usd.assets import default_telescope
from warp_spacebot.usd.robots import _body_names, _body_poses, _design_attrs, _robot_visuals
from warp_spacebot.usd.stage import _attr, _authoring, _StageFile, _vec3d, to_gf_quat


def default_robot_placement() -> np.ndarray:
    """Where rollouts put the sim's world origin in the telescope frame: 1.5 m out of the
    hub's robot docking iSSI (the robots' waiting point), as a pose (7,) (x, y, z, qx, qy,
    qz, qw), no rotation."""
    itf = tel_data.build_telescope().interfaces["hub/issi_robot"]
    pos = np.asarray(itf.position) + 1.5 * itf.normal
    return np.r_[pos, 0.0, 0.0, 0.0, 1.0]


def _compose(placement: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """placement (7,) applied to poses (..., 7)."""
    R = tel_data.quat_to_matrix(placement[3:])
    pos = poses[..., :3] @ R.T + placement[:3]
    px, py, pz, pw = placement[3:]
    x, y, z, w = np.moveaxis(poses[..., 3:], -1, 0)
    quat = np.stack(
        [
            pw * x + px * w + py * z - pz * y,
            pw * y - px * z + py * w + pz * x,
            pw * z + px * y - py * x + pz * w,
            pw * w - px * x - py * y - pz * z,
        ],
        -1,
    )
    return np.concatenate([pos, quat], axis=-1)


@_authoring
def write_rollout_stage(
    path,
    designs: RobotDesign | Sequence[RobotDesign],
    q_traj,
    dt: float,
    env_ids: Sequence[int] | None = None,
    telescope="default",
    placement=None,
    validate: bool = True,
) -> Path:
    """Write a batch rollout as an animated stage over a reference to the telescope.

    Args:
        path: Output ``.usda`` path.
        designs: One design per env of ``q_traj`` (or one for all).
        q_traj: (T+1, N, nq) positions (numpy or torch), e.g. from
            :meth:`~warp_spacebot.sim.SpaceRobotSim.rollout`.
        dt: Time between frames [s]; the stage plays at ``timeCodesPerSecond = 1 / dt``.
        env_ids: Envs to write (default all).
        telescope: Telescope stage to reference: a path, ``"default"`` (the committed
            ``usd_assets/telescope.usda`` of this checkout when it exists) or None (robots
            only). The reference is written relative to ``path``.
        placement: Pose (7,) of the sim's world frame in the telescope frame (position,
            quaternion x, y, z, w); default :func:`default_robot_placement`.
        validate: Validate before moving the file into place.

    Returns:
        The written path.
    """
    import torch

    if isinstance(q_traj, torch.Tensor):
        q_traj = q_traj.detach().cpu().numpy()
    q_traj = np.asarray(q_traj, dtype=np.float64)
    if q_traj.ndim != 3:
        raise ValueError(f"q_traj has shape {q_traj.shape}: expected (T+1, N, nq)")
    n_frames, N, nq = q_traj.shape
    if isinstance(designs, RobotDesign):
        designs = [designs] * N
    designs = list(designs)
    if len(designs) != N:
        raise ValueError(f"{len(designs)} designs for {N} envs: give one per env")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt={dt!r} is not allowed: it must be a finite number > 0 [s]")
    ids = list(range(N)) if env_ids is None else [int(i) for i in env_ids]
    for i in ids:
        if not 0 <= i < N:
            raise ValueError(f"env id {i} is not allowed: choose from 0..{N - 1}")
    if not ids:
        raise ValueError("env_ids=[] is not allowed: give at least one env")
    if not np.all(np.isfinite(q_traj[:, ids])):
        raise ValueError("q_traj has non-finite values in the chosen envs")
    placement = (
        default_robot_placement()
        if placement is None
        else np.asarray(placement, dtype=np.float64).reshape(7)
    )
    path = Path(path)
    if isinstance(telescope, str) and telescope == "default":
        telescope = default_telescope()

    sf = _StageFile(
        path,
        "Rollout",
        "rollout",
        "A batch rollout of warp_spacebot robots over the telescope scene.",
    )
    stage, root = sf.stage, sf.root
    stage.SetTimeCodesPerSecond(1.0 / dt)
    stage.SetFramesPerSecond(1.0 / dt)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(n_frames - 1)
    _attr(root, "dt", float(dt))
    _attr(root, "envIds", Vt.IntArray(ids), Sdf.ValueTypeNames.IntArray)
    _attr(root, "placement", placement.tolist())
    if telescope is not None:
        tprim = UsdGeom.Xform.Define(stage, "/Rollout/Telescope").GetPrim()
        rel = os.path.relpath(Path(telescope).resolve(), path.resolve().parent)
        tprim.GetReferences().AddReference(Path(rel).as_posix())
    UsdGeom.Xform.Define(stage, "/Rollout/Robots")
    by_nm: dict[int, list[int]] = {}
    for i in ids:
        by_nm.setdefault(designs[i].nm, []).append(i)
    for nm, envs in by_nm.items():
        poses = _body_poses([designs[i] for i in envs], q_traj[:, envs])
        if n_frames == 1:
            poses = poses[None]
        poses = _compose(placement, poses)  # (T, n, nb, 7)
        for k, i in enumerate(envs):
            rpath = f"/Rollout/Robots/env_{i:04d}"
            rprim = UsdGeom.Xform.Define(stage, rpath).GetPrim()
            _design_attrs(rprim, designs[i])
            _attr(rprim, "envId", i)
            body_paths = []
            for b, bname in enumerate(_body_names(nm)):
                bpath = f"{rpath}/{bname}"
                xf = UsdGeom.Xform.Define(stage, bpath)
                t_op, o_op = xf.AddTranslateOp(), xf.AddOrientOp()
                for f in range(n_frames):
                    t_op.Set(_vec3d(poses[f, k, b, :3]), Usd.TimeCode(f))
                    o_op.Set(to_gf_quat(poses[f, k, b, 3:]), Usd.TimeCode(f))
                body_paths.append(bpath)
            _robot_visuals(stage, body_paths, designs[i])
    return sf.commit(validate)
