"""Geometry authoring helpers: transform ops, display colours, shapes (cylinder, box,
prism mesh, struts as curves), ``UsdPhysics`` mass properties and instanced iSSI references.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, UsdGeom, UsdPhysics

from warp_spacebot import missions as tel_data
from warp_spacebot.usd.stage import _attr, _r, _vec3d, _vec3f, to_gf_quat

_COLORS = {
    "issi": (0.55, 0.55, 0.6),
    "mirror": (0.95, 0.8, 0.2),
    "mirror4": (0.95, 0.65, 0.15),
    "column": (0.4, 0.4, 0.4),
    "truss": (0.75, 0.75, 0.8),
    "hub": (0.5, 0.75, 0.95),
    "sm": (0.85, 0.85, 0.9),
    "satellite": (0.6, 0.35, 0.7),
    "cargo": (0.8, 0.5, 0.3),
    "base": (0.7, 0.7, 0.72),
    "link": (0.3, 0.5, 0.8),
    "actuator": (0.25, 0.25, 0.3),
    "payload": (0.9, 0.55, 0.2),
}


def _place(xformable, position=None, quat=None, scale=None) -> None:
    x = UsdGeom.Xformable(xformable)
    if position is not None:
        x.AddTranslateOp().Set(_vec3d(position))
    if quat is not None:
        x.AddOrientOp().Set(to_gf_quat(quat))
    if scale is not None:
        x.AddScaleOp().Set(_vec3f(scale))


def _color(gprim, key) -> None:
    UsdGeom.Gprim(gprim).CreateDisplayColorAttr([Gf.Vec3f(*_COLORS[key])])


def _cylinder(stage, path, radius, height, axis="Z", center=(0, 0, 0), color="column"):
    c = UsdGeom.Cylinder.Define(stage, path)
    c.CreateRadiusAttr(_r(radius))
    c.CreateHeightAttr(_r(height))
    c.CreateAxisAttr(axis)
    r, h = float(radius), 0.5 * float(height)
    ext = {"X": (h, r, r), "Y": (r, h, r), "Z": (r, r, h)}[axis]
    c.CreateExtentAttr([Gf.Vec3f(*(-e for e in ext)), Gf.Vec3f(*ext)])
    _place(c, position=center)
    _color(c, color)
    return c


def _box(stage, path, size, center=(0, 0, 0), quat=None, color="base"):
    c = UsdGeom.Cube.Define(stage, path)
    c.CreateSizeAttr(1.0)
    c.CreateExtentAttr([Gf.Vec3f(-0.5, -0.5, -0.5), Gf.Vec3f(0.5, 0.5, 0.5)])
    _place(c, position=center, quat=quat, scale=size)
    _color(c, color)
    return c


def _prism_mesh(stage, path, polygon_xy: np.ndarray, z0: float, z1: float, color: str):
    """A right prism over a convex polygon (K, 2) between z0 < z1."""
    k = len(polygon_xy)
    pts = [_vec3f((x, y, z1)) for x, y in polygon_xy]
    pts += [_vec3f((x, y, z0)) for x, y in polygon_xy]
    counts = [k, k] + [4] * k
    idx = list(range(k)) + list(range(2 * k - 1, k - 1, -1))
    for i in range(k):
        j = (i + 1) % k
        idx += [i, k + i, k + j, j]
    m = UsdGeom.Mesh.Define(stage, path)
    m.CreatePointsAttr(pts)
    m.CreateFaceVertexCountsAttr(counts)
    m.CreateFaceVertexIndicesAttr(idx)
    m.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    lo = np.r_[polygon_xy.min(0), z0]
    hi = np.r_[polygon_xy.max(0), z1]
    m.CreateExtentAttr([_vec3f(lo), _vec3f(hi)])
    _color(m, color)
    return m


def _curves(stage, path, segments: np.ndarray, width: float, color: str):
    """Straight struts: segments (K, 2, 3) as linear basis curves."""
    c = UsdGeom.BasisCurves.Define(stage, path)
    c.CreateTypeAttr(UsdGeom.Tokens.linear)
    c.CreateCurveVertexCountsAttr([2] * len(segments))
    pts = segments.reshape(-1, 3)
    c.CreatePointsAttr([_vec3f(p) for p in pts])
    c.CreateWidthsAttr([float(width)])
    c.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    c.CreateExtentAttr([_vec3f(pts.min(0) - width), _vec3f(pts.max(0) + width)])
    _color(c, color)
    return c


def _mass_api(prim, mp: tel_data.MassProperties, rigid: bool = True, kinematic: bool = False):
    if rigid:
        rb = UsdPhysics.RigidBodyAPI.Apply(prim)
        if kinematic:
            rb.CreateKinematicEnabledAttr(True)
    ma = UsdPhysics.MassAPI.Apply(prim)
    ma.CreateMassAttr(_r(mp.mass))
    ma.CreateCenterOfMassAttr(_vec3f(mp.com))
    ma.CreateDiagonalInertiaAttr(_vec3f(mp.inertia))
    ma.CreatePrincipalAxesAttr(to_gf_quat(mp.principal_axes))


def _issi_ref(stage, path, name, role, position, quat, issi_asset):
    x = UsdGeom.Xform.Define(stage, path)
    _place(x, position, quat)
    p = x.GetPrim()
    p.GetReferences().AddReference(issi_asset)
    p.SetInstanceable(True)
    _attr(p, "interfaceName", name)
    _attr(p, "role", role)
    return p
