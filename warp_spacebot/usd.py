"""USD stages of the telescope, its modules, the robots and rollouts (the only module that
imports ``pxr``).

Every stage written here is Z up, 1 metre per unit, has a default prim that holds all of
its content, passes every ``pxr.UsdValidation`` validator with zero errors
(:func:`validate_stage`), and is written atomically: it is exported to a temporary file in
the destination folder and moved into place with ``os.replace``, so a failed export leaves
no half-written file.

Stages (``spacebot:stageKind`` on the default prim says which):

* ``module``: one per part kind of :mod:`warp_spacebot.telescope` under ``modules/``
  (:data:`MODULE_FILES`), in the part's own frame. Parts meant to be simulated as payloads
  (BP modules, PM sub-assemblies) are ``UsdPhysics`` rigid bodies with ``MassAPI`` (mass,
  centre of mass, diagonal inertia, principal axes); the others carry their facts as
  ``spacebot:`` attributes. iSSIs are instanced references to ``issi.usda`` named after the
  interface, with ``spacebot:interfaceName`` and ``spacebot:role``. The three kinds of
  deployed BP module (inner ring, outer-ring corner, outer-ring edge: their side iSSIs face
  different ways) are one stage with a ``connection`` variant set.
* ``telescope``: ``telescope.usda`` composes the modules by instanceable references: 342
  segments are 7 hexagon meshes in the two sub-assembly stages (a ``PointInstancer`` each),
  instanced 108 times. Parts carry ``spacebot:partId``; the interface id of an iSSI prim is
  ``<partId>/<interfaceName>``. Assembled parts and stowed cargo are kinematic bodies (they
  are fixed to the telescope or to a satellite).
* ``robot``: a :class:`~warp_spacebot.design.RobotDesign` as a ``UsdPhysics`` articulation:
  ``ArticulationRootAPI`` on the robot prim, one rigid body per body of
  :class:`~warp_spacebot.sim.SpaceRobotSim` (base, link 1..Nm; the iSSI end effector and
  any payload merged into the last link, as in the simulator) with the simulator's own mass
  properties, revolute joints with axis, local frames and limits [deg], a free base (no
  joint to the world), zero gravity, plus visual geometry.
* ``rollout``: robots' bodies (and the payload, a child of the last link) as time-sampled
  transforms over a reference to the telescope stage, ``timeCodesPerSecond = 1 / dt``.

Quaternions are (x, y, z, w) everywhere in the package; :func:`to_gf_quat` and
:func:`from_gf_quat` are the one place that converts to and from ``Gf.Quatf(w, x, y, z)``.
"""

from __future__ import annotations

import functools
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, UsdValidation, Vt

from warp_spacebot import telescope as tel_data
from warp_spacebot.design import RobotDesign, joint_axes
from warp_spacebot.io import atomic_path

__all__ = [
    "MODULE_FILES",
    "to_gf_quat",
    "from_gf_quat",
    "validate_stage",
    "write_module_stages",
    "write_telescope_stage",
    "write_robot_stage",
    "write_rollout_stage",
    "build_assets",
    "robot_body_properties",
    "render_stage",
    "default_robot_placement",
    "world_transforms",
]

#: Module kind -> file name under ``modules/``.
MODULE_FILES: dict[str, str] = {
    "issi": "issi.usda",
    "pm_subassembly_3": "pm_subassembly_3.usda",
    "pm_subassembly_4": "pm_subassembly_4.usda",
    "bp_module": "bp_module.usda",
    "bp_module_stowed": "bp_module_stowed.usda",
    "hub": "hub.usda",
    "secondary_mirror": "secondary_mirror.usda",
    "transport_satellite": "transport_satellite.usda",
}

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


# ----------------------------------------------------------------------------- basics
def to_gf_quat(q_xyzw) -> Gf.Quatf:
    """Quaternion (x, y, z, w) -> ``Gf.Quatf(w, x, y, z)``."""
    x, y, z, w = (round(float(v), 9) + 0.0 for v in q_xyzw)
    return Gf.Quatf(w, x, y, z)


def from_gf_quat(q) -> np.ndarray:
    """``Gf.Quatf`` / ``Gf.Quatd`` -> (4,) float64 quaternion (x, y, z, w)."""
    im = q.GetImaginary()
    return np.array([im[0], im[1], im[2], q.GetReal()], dtype=np.float64)


def _r(x) -> float:
    """Round to 1e-9 (and drop -0.0) so written files do not depend on last-bit noise."""
    return round(float(x), 9) + 0.0


def _vec3f(v) -> Gf.Vec3f:
    return Gf.Vec3f(*(_r(x) for x in v))


def _vec3d(v) -> Gf.Vec3d:
    return Gf.Vec3d(*(_r(x) for x in v))


def validate_stage(stage) -> list[str]:
    """Run every registered ``UsdValidation`` validator on a stage.

    Args:
        stage: A ``Usd.Stage`` or a path to open.

    Returns:
        ``"<error name>: <message>"`` for every error (empty when the stage is valid).
    """
    if not isinstance(stage, Usd.Stage):
        stage = Usd.Stage.Open(str(stage))
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    return [
        f"{e.GetName()}: {e.GetMessage()}"
        for e in errors
        if e.GetType() == UsdValidation.ValidationErrorType.Error
    ]


_LIVE: list = []  # stage files being authored (discarded if their builder fails)


def _authoring(fn):
    """Discard the temporary files of a builder that raises."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        mark = len(_LIVE)
        try:
            return fn(*args, **kwargs)
        except BaseException:
            for sf in _LIVE[mark:]:
                sf.discard()
            raise
        finally:
            del _LIVE[mark:]

    return wrapper


class _StageFile:
    """A stage authored directly in a temporary file next to its destination (so relative
    references resolve while authoring), moved into place by :meth:`commit`."""

    def __init__(self, path, root_name: str, stage_kind: str, doc: str):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{self.path.stem}.", suffix=".usda", dir=self.path.parent
        )
        os.close(fd)
        os.unlink(tmp)
        self.tmp = tmp
        _LIVE.append(self)
        try:
            self.stage = Usd.Stage.CreateNew(tmp)
            UsdGeom.SetStageUpAxis(self.stage, UsdGeom.Tokens.z)
            UsdGeom.SetStageMetersPerUnit(self.stage, 1.0)
            self.root = UsdGeom.Xform.Define(self.stage, f"/{root_name}").GetPrim()
            self.stage.SetDefaultPrim(self.root)
            self.stage.GetRootLayer().documentation = doc
            _attr(self.root, "stageKind", stage_kind)
        except BaseException:
            self.discard()
            raise

    def __enter__(self) -> _StageFile:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.discard()

    def discard(self) -> None:
        """Remove the temporary file."""
        if os.path.exists(self.tmp):
            os.unlink(self.tmp)

    def commit(self, validate: bool = True) -> Path:
        """Save, optionally validate, and move into place (atomic)."""
        try:
            if not self.stage.GetRootLayer().Save():
                raise OSError(f"could not save the stage to {self.tmp}")
            if validate:
                errors = validate_stage(self.stage)
                if errors:
                    raise RuntimeError(
                        f"{self.path.name} fails USD validation: " + "; ".join(errors[:5])
                    )
            os.replace(self.tmp, self.path)
        except BaseException:
            self.discard()
            raise
        return self.path


_SDF_TYPES = {
    str: Sdf.ValueTypeNames.String,
    float: Sdf.ValueTypeNames.Double,
    int: Sdf.ValueTypeNames.Int,
    bool: Sdf.ValueTypeNames.Bool,
}


def _attr(prim: Usd.Prim, name: str, value, type_name=None) -> None:
    """A custom ``spacebot:<name>`` attribute."""
    if type_name is None:
        if isinstance(value, (tuple, list, np.ndarray)):
            arr = list(value)
            if arr and isinstance(arr[0], str):
                type_name = Sdf.ValueTypeNames.StringArray
            else:
                type_name = Sdf.ValueTypeNames.DoubleArray
                value = Vt.DoubleArray([float(v) for v in arr])
        else:
            type_name = _SDF_TYPES[type(value)]
    prim.CreateAttribute(f"spacebot:{name}", type_name, custom=True).Set(value)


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


# ----------------------------------------------------------------------------- modules
@_authoring
def _issi_stage(path, validate: bool = True):
    sf = _StageFile(
        path,
        "ISSI",
        "module",
        "iSSI standard interface (thesis table A.1). "
        "Frame: mating-face centre, +z out of the face.",
    )
    stage, root = sf.stage, sf.root
    _cylinder(
        stage,
        "/ISSI/Body",
        tel_data.ISSI_DIAMETER / 2,
        tel_data.ISSI_HEIGHT,
        center=(0, 0, -tel_data.ISSI_HEIGHT / 2),
        color="issi",
    )
    _attr(root, "moduleKind", "issi")
    _attr(root, "mass", tel_data.ISSI_MASS)
    _attr(root, "diameter", tel_data.ISSI_DIAMETER)
    _attr(root, "height", tel_data.ISSI_HEIGHT)
    return sf.commit(validate)


def _mass_items_attr(root, items) -> None:
    _attr(
        root,
        "massItems",
        [f"{it.name}: {it.quantity} x {it.unit_mass:g} kg ({it.source})" for it in items],
    )


@_authoring
def _subassembly_stage(path, n: int, validate: bool = True):
    name = "PMSubAssembly"
    sf = _StageFile(
        path,
        name,
        "module",
        f"PM sub-assembly of {n} segments (thesis table "
        "A.3, option a of table A.2). Frame: mount segment centre on the "
        "mirror surface, +x along the piece, +z the optical axis.",
    )
    stage, root = sf.stage, sf.root
    lay = tel_data.subassembly_local_layout(n)
    _attr(root, "moduleKind", f"pm_subassembly_{n}")
    _attr(root, "segmentCount", n)
    _mass_items_attr(root, tel_data.subassembly_mass_items(n))
    _mass_api(root, tel_data.subassembly_mass(n))
    # one hexagon plate mesh, instanced n times
    inst = UsdGeom.PointInstancer.Define(stage, f"/{name}/Segments")
    hexv = tel_data.hexagon_vertices(tel_data.SEGMENT_FLAT_TO_FLAT, lay["segment_angle"])
    proto = _prism_mesh(
        stage,
        f"/{name}/Segments/Prototypes/Segment",
        hexv,
        tel_data.Z_SEGMENT_REAR,
        tel_data.Z_PM,
        "mirror" if n == 3 else "mirror4",
    )
    inst.CreatePrototypesRel().SetTargets([proto.GetPath()])
    inst.CreateProtoIndicesAttr([0] * n)
    inst.CreatePositionsAttr(Vt.Vec3fArray([_vec3f(c) for c in lay["segments"]]))
    _attr(inst.GetPrim(), "segmentMass", tel_data.SEGMENT_MASS)
    col_len = tel_data.Z_SEGMENT_REAR - tel_data.Z_COLUMN_END
    for k, c in enumerate(lay["segments"]):
        _cylinder(
            stage,
            f"/{name}/Columns/Column{k}",
            tel_data.COLUMN_RADIUS_OURS,
            col_len,
            center=(c[0], c[1], 0.5 * (tel_data.Z_SEGMENT_REAR + tel_data.Z_COLUMN_END)),
        )
    UsdGeom.Scope.Define(stage, f"/{name}/Interfaces")
    for iname, role, pos, q in tel_data.subassembly_interfaces_local(n):
        _issi_ref(stage, f"/{name}/Interfaces/{iname}", iname, role, pos, q, "./issi.usda")
    return sf.commit(validate)


def bp_connection_kinds(telescope: tel_data.Telescope | None = None) -> dict[str, dict]:
    """The three deployed BP module variants: name -> side-iSSI faces, from the telescope data.

    Returns:
        ``{"inner" | "corner" | "edge": {"faces": {iSSI name: local (position, quat)},
        "mass": MassProperties, "modules": [part ids]}}``.
    """
    tel = telescope or tel_data.build_telescope()
    out: dict[str, dict] = {}
    for p in tel.bp_modules:
        variant = p.info["connection"]
        entry = out.setdefault(variant, {"faces": {}, "mass": p.mass, "modules": [], "pm": {}})
        entry["modules"].append(p.id)
        for iid in p.interfaces:
            itf = tel.interfaces[iid]
            local = (itf.local_position, itf.local_quat, itf.role)
            key = iid.split("/", 1)[1]
            target = entry["pm"] if itf.role == "bp_pm" else entry["faces"]
            if key in target and not np.allclose(target[key][0], local[0], atol=1e-9):
                raise AssertionError(f"BP module {p.id} differs from its variant {variant}")
            target[key] = local
    return out


@_authoring
def _bp_module_stage(path, validate: bool = True):
    name = "BPModule"
    sf = _StageFile(
        path,
        name,
        "module",
        "Deployed back-plane module: hexagonal PacTruss, "
        "4 m flat-to-flat, 2 m deep, 13.2 kg (thesis sec. A.5). Frame: "
        "front-face centre, +x towards the first flat, +z towards the PM.",
    )
    stage, root = sf.stage, sf.root
    _attr(root, "moduleKind", "bp_module")
    _mass_items_attr(root, tel_data.BP_MODULE_MASS_TABLE)
    nodes = tel_data.bp_module_node_points()
    front, rear = nodes[:6], nodes[6:]
    struts = [(front[i], front[(i + 1) % 6]) for i in range(6)]
    struts += [(rear[i], rear[(i + 1) % 6]) for i in range(6)]
    struts += [(front[i], rear[i]) for i in range(6)]
    struts += [(front[i], rear[(i + 1) % 6]) for i in range(6)]  # side diagonals
    _curves(stage, f"/{name}/Truss", np.asarray(struts), 0.04, "truss")
    variants = bp_connection_kinds()
    UsdGeom.Scope.Define(stage, f"/{name}/Interfaces")
    anyv = next(iter(variants.values()))
    for iname, (pos, q, role) in sorted(anyv["pm"].items()):
        _issi_ref(stage, f"/{name}/Interfaces/{iname}", iname, role, pos, q, "./issi.usda")
    vset = root.GetVariantSets().AddVariantSet("connection")
    for vname in ("inner", "corner", "edge"):
        vset.AddVariant(vname)
    for vname in ("inner", "corner", "edge"):
        vset.SetVariantSelection(vname)
        with vset.GetVariantEditContext():
            _mass_api(root, variants[vname]["mass"])
            for iname, (pos, q, role) in sorted(variants[vname]["faces"].items()):
                _issi_ref(stage, f"/{name}/Interfaces/{iname}", iname, role, pos, q, "./issi.usda")
    vset.SetVariantSelection("inner")
    return sf.commit(validate)


@_authoring
def _bp_stowed_stage(path, validate: bool = True):
    name = "BPModuleStowed"
    sf = _StageFile(
        path,
        name,
        "module",
        "Stowed back-plane module: a 2.0 x 0.4 x 0.4 m "
        "bundle (ours), 13.2 kg. Frame: bundle centre, +x along it.",
    )
    stage, root = sf.stage, sf.root
    _attr(root, "moduleKind", "bp_module_stowed")
    L, w, h = tel_data.BP_STOWED_SIZE_OURS
    m = tel_data.BP_MODULE_MASS
    mp = tel_data.MassProperties(
        m,
        (0.0, 0.0, 0.0),
        (m * (w * w + h * h) / 12, m * (L * L + h * h) / 12, m * (L * L + w * w) / 12),
        (0.0, 0.0, 0.0, 1.0),
    )
    _mass_api(root, mp)
    _box(stage, f"/{name}/Bundle", (L, w, h), color="cargo")
    UsdGeom.Scope.Define(stage, f"/{name}/Interfaces")
    for iname, role, pos, q in tel_data.bp_stowed_interfaces_local():
        _issi_ref(stage, f"/{name}/Interfaces/{iname}", iname, role, pos, q, "./issi.usda")
    return sf.commit(validate)


@_authoring
def _hub_stage(path, validate: bool = True):
    name = "Hub"
    sf = _StageFile(
        path,
        name,
        "module",
        "Telescope hub (ours: 4 m flat-to-flat, 3 m deep). "
        "Frame: front-face centre on the optical axis.",
    )
    stage, root = sf.stage, sf.root
    _attr(root, "moduleKind", "hub")
    _attr(root, "massNote", "the thesis gives no hub mass")
    hexv = tel_data.hexagon_vertices(tel_data.BP_FLAT_TO_FLAT)
    _prism_mesh(stage, f"/{name}/Body", hexv, -tel_data.HUB_DEPTH_OURS, 0.0, "hub")
    UsdGeom.Scope.Define(stage, f"/{name}/Interfaces")
    for iname, role, pos, q in tel_data.hub_interfaces_local():
        _issi_ref(stage, f"/{name}/Interfaces/{iname}", iname, role, pos, q, "./issi.usda")
    return sf.commit(validate)


@_authoring
def _sm_stage(path, validate: bool = True):
    name = "SecondaryMirror"
    sf = _StageFile(
        path,
        name,
        "module",
        "Secondary mirror, 2.4 m, 4.55 m in front of the "
        "PM, on a triangular truss (thesis sec. A.6). Frame: mirror vertex, "
        "+z away from the PM.",
    )
    stage, root = sf.stage, sf.root
    _attr(root, "moduleKind", "secondary_mirror")
    _attr(root, "diameter", tel_data.SM_DIAMETER)
    _attr(root, "distanceFromPrimary", tel_data.SM_DISTANCE)
    _attr(root, "massNote", "the thesis gives no SM or truss mass")
    t = tel_data.SM_THICKNESS_OURS
    _cylinder(
        stage, f"/{name}/Mirror", tel_data.SM_DIAMETER / 2, t, center=(0, 0, t / 2), color="sm"
    )
    feet, heads = tel_data.sm_truss_feet_and_heads()
    origin = np.array([0.0, 0.0, tel_data.Z_PM + tel_data.SM_DISTANCE])
    legs = np.stack([feet - origin, heads - origin], axis=1)
    _curves(stage, f"/{name}/Truss", legs, 2 * tel_data.TRUSS_LEG_RADIUS_OURS, "truss")
    UsdGeom.Scope.Define(stage, f"/{name}/Interfaces")
    for iname, role, pos, q in tel_data.sm_interfaces_local():
        _issi_ref(stage, f"/{name}/Interfaces/{iname}", iname, role, pos, q, "./issi.usda")
    return sf.commit(validate)


@_authoring
def _satellite_stage(path, validate: bool = True):
    name = "TransportSatellite"
    sf = _StageFile(
        path,
        name,
        "module",
        "Transport satellite (ours: 1.8 x 1.8 x 4.0 m box) "
        "with a docking iSSI (+z) and a hand-over port (-x).",
    )
    stage, root = sf.stage, sf.root
    _attr(root, "moduleKind", "transport_satellite")
    _attr(root, "massNote", "the thesis gives no satellite mass")
    _box(stage, f"/{name}/Body", tel_data.SATELLITE_SIZE_OURS, color="satellite")
    UsdGeom.Scope.Define(stage, f"/{name}/Interfaces")
    for iname, role, pos, q in tel_data.satellite_interfaces_local():
        _issi_ref(stage, f"/{name}/Interfaces/{iname}", iname, role, pos, q, "./issi.usda")
    return sf.commit(validate)


_MODULE_BUILDERS = {
    "issi": _issi_stage,
    "pm_subassembly_3": lambda path, validate: _subassembly_stage(path, 3, validate),
    "pm_subassembly_4": lambda path, validate: _subassembly_stage(path, 4, validate),
    "bp_module": _bp_module_stage,
    "bp_module_stowed": _bp_stowed_stage,
    "hub": _hub_stage,
    "secondary_mirror": _sm_stage,
    "transport_satellite": _satellite_stage,
}


def write_module_stages(folder, validate: bool = True) -> list[Path]:
    """Write one stage per module kind (:data:`MODULE_FILES`) into ``folder``.

    Returns:
        The written paths.
    """
    folder = Path(folder)
    out = []
    for kind, fname in MODULE_FILES.items():  # issi first: the others reference it
        out.append(_MODULE_BUILDERS[kind](folder / fname, validate=False))
    if validate:  # after all are written, so references resolve
        for p in out:
            errors = validate_stage(p)
            if errors:
                raise RuntimeError(f"{p.name} fails USD validation: " + "; ".join(errors[:5]))
    return out


# ----------------------------------------------------------------------------- telescope
@_authoring
def write_telescope_stage(path, modules_dir="modules", validate: bool = True) -> Path:
    """Write the telescope scene composed from the module stages.

    Args:
        path: Output ``.usda`` path.
        modules_dir: Folder of the module stages, relative to ``path``'s folder (they must
            exist there when validating).
        validate: Run :func:`validate_stage` on the result before moving it into place.
    """
    tel = tel_data.build_telescope()
    sf = _StageFile(
        path,
        "Telescope",
        "telescope",
        "The modular space telescope of thesis "
        "appendix A (warp_spacebot.telescope). Frame: PM surface centre, "
        "+z towards the SM.",
    )
    stage, root = sf.stage, sf.root
    scene = UsdPhysics.Scene.Define(stage, "/Telescope/PhysicsScene")
    scene.CreateGravityMagnitudeAttr(0.0)
    _attr(root, "segmentCount", int(tel.segment_centers.shape[0]))
    _attr(root, "subassemblyCount", len(tel.subassemblies))
    _attr(root, "bpModuleCount", len(tel.bp_modules))
    groups = {
        "hub": "Hub",
        "secondary_mirror": "SecondaryMirror",
        "bp_module": "BackPlane",
        "pm_subassembly_3": "PrimaryMirror",
        "pm_subassembly_4": "PrimaryMirror",
        "transport_satellite": "TransportSatellites",
        "bp_module_stowed": "Cargo",
    }
    for scope in ("BackPlane", "PrimaryMirror", "TransportSatellites", "Cargo"):
        UsdGeom.Xform.Define(stage, f"/Telescope/{scope}")
    for part in tel.parts.values():
        scope = "Cargo" if part.info.get("stowed") else groups[part.kind]
        ppath = (
            f"/Telescope/{scope}"
            if scope in ("Hub", "SecondaryMirror")
            else f"/Telescope/{scope}/{part.id}"
        )
        x = UsdGeom.Xform.Define(stage, ppath)
        _place(x, part.position, part.quat)
        prim = x.GetPrim()
        prim.GetReferences().AddReference(f"./{modules_dir}/{MODULE_FILES[part.kind]}")
        if part.kind == "bp_module":
            prim.GetVariantSets().GetVariantSet("connection").SetVariantSelection(
                part.info["connection"]
            )
        prim.SetInstanceable(True)
        _attr(prim, "partId", part.id)
        _attr(prim, "partKind", part.kind)
        for key in ("ring", "group", "cargo", "cargo_count"):
            if key in part.info:
                val = part.info[key]
                _attr(
                    prim,
                    "".join(w.capitalize() if i else w for i, w in enumerate(key.split("_"))),
                    val,
                )
        if part.info.get("stowed"):
            _attr(prim, "state", "stowed")
        if part.mass is not None:
            # fixed to the assembled telescope or held by a satellite port: kinematic
            UsdPhysics.RigidBodyAPI(prim).CreateKinematicEnabledAttr(True)
    return sf.commit(validate)


# ----------------------------------------------------------------------------- robots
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


# ----------------------------------------------------------------------------- rollouts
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
def default_telescope() -> Path | None:
    """The committed ``usd_assets/telescope.usda`` of this checkout, or None (a wheel)."""
    default = Path(__file__).resolve().parent.parent / "usd_assets" / "telescope.usda"
    return default if default.exists() else None


def flatten_stage(source, path) -> Path:
    """Write ``source``'s composed stage as one self-contained layer at ``path`` (atomic).

    Every reference of ``source`` (the telescope's module stages, ...) is resolved into the
    new file, so it can be copied without the files it came from.

    Args:
        source: A stage file.
        path: Output ``.usda``.

    Returns:
        ``Path(path)``.
    """
    stage = Usd.Stage.Open(str(source))
    if stage is None:
        raise ValueError(f"stage {str(source)!r} cannot be opened")
    layer = stage.Flatten()
    path = Path(path)
    with atomic_path(path) as tmp:
        if not layer.Export(str(tmp)):
            raise OSError(f"cannot write {path}")
    return path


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


# ----------------------------------------------------------------------------- assets
def build_assets(folder, validate: bool = True) -> list[Path]:
    """Regenerate the committed ``usd_assets/`` tree into ``folder``: the module stages, the
    telescope stage and the thesis robots (:func:`warp_spacebot.missions.designs.thesis_designs`).

    Returns:
        Every written path.
    """
    from warp_spacebot.missions.designs import thesis_designs

    folder = Path(folder)
    out = write_module_stages(folder / "modules", validate=validate)
    out.append(write_telescope_stage(folder / "telescope.usda", validate=validate))
    for name, design in thesis_designs().items():
        prim = "".join(w.capitalize() for w in name.split("_"))
        out.append(
            write_robot_stage(
                folder / "robots" / f"{name}.usda", design, name=prim, validate=validate
            )
        )
    return out


# ----------------------------------------------------------------------------- reading back
def world_transforms(stage, time=None) -> dict[str, np.ndarray]:
    """World 4x4 matrices (column-vector convention) of every xformable prim, instance
    proxies included, keyed by prim path, at ``time`` (a time code; None: the default)."""
    if not isinstance(stage, Usd.Stage):
        stage = Usd.Stage.Open(str(stage))
    cache = UsdGeom.XformCache(Usd.TimeCode.Default() if time is None else time)
    out = {}
    for prim in stage.Traverse(Usd.TraverseInstanceProxies()):
        if prim.IsA(UsdGeom.Xformable):
            out[str(prim.GetPath())] = np.array(cache.GetLocalToWorldTransform(prim)).T
    return out


def _gprim_polygons(prim, M: np.ndarray) -> list[tuple[np.ndarray, tuple]]:
    """World-space polygons (K, 3) with colours approximating a gprim."""

    def color():
        c = UsdGeom.Gprim(prim).GetDisplayColorAttr().Get()
        return tuple(c[0]) if c else (0.6, 0.6, 0.6)

    def tf(p):
        p = np.asarray(p, dtype=np.float64)
        return p @ M[:3, :3].T + M[:3, 3]

    polys = []
    if prim.IsA(UsdGeom.Cube):
        s = 0.5 * UsdGeom.Cube(prim).GetSizeAttr().Get()
        c = np.array([[x, y, z] for x in (-s, s) for y in (-s, s) for z in (-s, s)])
        faces = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
        w = tf(c)
        polys += [(w[list(f)], color()) for f in faces]
    elif prim.IsA(UsdGeom.Cylinder):
        cyl = UsdGeom.Cylinder(prim)
        r, h, ax = cyl.GetRadiusAttr().Get(), cyl.GetHeightAttr().Get(), cyl.GetAxisAttr().Get()
        a = np.linspace(0, 2 * np.pi, 17)[:-1]
        ring = np.column_stack([r * np.cos(a), r * np.sin(a)])
        perm = {"X": (2, 0, 1), "Y": (1, 2, 0), "Z": (0, 1, 2)}[ax]
        for z in (-h / 2, h / 2):
            loc = np.column_stack([ring, np.full(len(a), z)])[:, perm]
            polys.append((tf(loc), color()))
        # a long cylinder also as a side quad through its axis, so struts show up
        for d in ((1, 0), (0, 1)):
            q = np.array(
                [
                    [d[0] * r, d[1] * r, -h / 2],
                    [d[0] * r, d[1] * r, h / 2],
                    [-d[0] * r, -d[1] * r, h / 2],
                    [-d[0] * r, -d[1] * r, -h / 2],
                ]
            )
            polys.append((tf(q[:, perm]), color()))
    elif prim.IsA(UsdGeom.Mesh):
        mesh = UsdGeom.Mesh(prim)
        pts = tf(np.asarray(mesh.GetPointsAttr().Get()))
        counts, idx = mesh.GetFaceVertexCountsAttr().Get(), mesh.GetFaceVertexIndicesAttr().Get()
        k = 0
        for n in counts:
            polys.append((pts[list(idx[k : k + n])], color()))
            k += n
    elif prim.IsA(UsdGeom.BasisCurves):
        crv = UsdGeom.BasisCurves(prim)
        pts = tf(np.asarray(crv.GetPointsAttr().Get()))
        k = 0
        for n in crv.GetCurveVertexCountsAttr().Get():
            polys.append((pts[k : k + n], color()))
            k += n
    return polys


def _stage_polygons(stage, time) -> list[tuple[np.ndarray, tuple]]:
    cache = UsdGeom.XformCache(time)
    polys = []
    for prim in stage.Traverse(Usd.TraverseInstanceProxies()):
        if prim.IsA(UsdGeom.PointInstancer):
            pi = UsdGeom.PointInstancer(prim)
            mats = pi.ComputeInstanceTransformsAtTime(time, time)
            protos = pi.GetPrototypesRel().GetTargets()
            idx = pi.GetProtoIndicesAttr().Get(time)
            M_pi = np.array(cache.GetLocalToWorldTransform(prim)).T
            for m, k in zip(mats, idx):
                proto = stage.GetPrimAtPath(protos[k])
                M = M_pi @ np.array(m).T
                for sub in Usd.PrimRange(proto, Usd.TraverseInstanceProxies()):
                    if sub.IsA(UsdGeom.Gprim):
                        Ml = (
                            M @ np.array(cache.ComputeRelativeTransform(sub, proto)[0]).T
                            if sub != proto
                            else M
                        )
                        polys += _gprim_polygons(sub, Ml)
            continue
        if not prim.IsA(UsdGeom.Gprim):
            continue
        if any(a.IsA(UsdGeom.PointInstancer) for a in _ancestors(prim)):
            continue  # prototypes are drawn through their instancer
        M = np.array(cache.GetLocalToWorldTransform(prim)).T
        polys += _gprim_polygons(prim, M)
    return polys


def _ancestors(prim):
    p = prim.GetParent()
    while p and p.GetPath() != Sdf.Path.absoluteRootPath:
        yield p
        p = p.GetParent()


def _draw(ax, polys, view: str, title: str) -> None:
    from matplotlib.collections import PolyCollection

    axes = {"front": (0, 1, 2), "side": (0, 2, 1), "top": (0, 1, 2)}[view]
    u, v, depth = axes
    sign = -1.0 if view == "side" else 1.0  # side view looks along +y (depth = -y)
    order = sorted(range(len(polys)), key=lambda i: sign * polys[i][0][:, depth].mean())
    # struts (2-point polylines) become degenerate polygons so one depth-sorted collection
    # draws faces and struts in the right order
    faces, fcol, ecol, lw = [], [], [], []
    for i in order:
        pts, col = polys[i]
        uv = pts[:, [u, v]]
        if len(pts) == 2:
            faces.append(np.vstack([uv, uv[::-1]]))
            fcol.append(col)
            ecol.append(col)
            lw.append(1.0)
        else:
            faces.append(uv)
            fcol.append(col)
            ecol.append((0.0, 0.0, 0.0))
            lw.append(0.2)
    if faces:
        ax.add_collection(PolyCollection(faces, facecolors=fcol, edgecolors=ecol, linewidths=lw))
    allp = np.concatenate([p[0][:, [u, v]] for p in polys]) if polys else np.zeros((1, 2))
    lo, hi = allp.min(0), allp.max(0)
    pad = 0.05 * max(float((hi - lo).max()), 0.1)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("xyz"[u] + " [m]")
    ax.set_ylabel("xyz"[v] + " [m]")
    ax.set_title(title, fontsize=9)


def render_stage(stage_path, png_path, frames: int = 6, dpi: int = 110) -> Path:
    """A quick matplotlib picture of any stage this package writes.

    Telescope and module stages: front (looking down the optical axis) and side views; robot
    stages: the zero pose from the side and from above; rollouts: a strip of ``frames``
    frames (side view of the robots, with the telescope as context in the first panel).

    Args:
        stage_path: A ``.usda`` written by this module.
        png_path: Output PNG (written atomically).
        frames: Number of frames in a rollout strip (>= 1).
        dpi: Resolution.

    Raises:
        ValueError: The stage cannot be opened or has nothing to draw.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stage = Usd.Stage.Open(str(stage_path))
    if stage is None:
        raise ValueError(f"stage {stage_path!r} cannot be opened")
    root = stage.GetDefaultPrim()
    kind_attr = root.GetAttribute("spacebot:stageKind") if root else None
    kind = kind_attr.Get() if kind_attr and kind_attr.HasValue() else "module"
    if frames < 1:
        raise ValueError(f"frames={frames!r} is not allowed: it must be >= 1")
    if kind == "rollout":
        t0, t1 = stage.GetStartTimeCode(), stage.GetEndTimeCode()
        times = np.linspace(t0, t1, frames) if frames > 1 else [t0]
        robots = stage.GetPrimAtPath("/Rollout/Robots")
        n = len(times)
        fig, axs = plt.subplots(2, n + 1, figsize=(3.0 * (n + 1), 5.6), squeeze=False)
        polys = _stage_polygons(stage, Usd.TimeCode(float(times[0])))
        _draw(axs[0, 0], polys, "side", "scene (side), t = 0")
        _draw(axs[1, 0], polys, "front", "scene (front), t = 0")
        for k, t in enumerate(times):
            tc = Usd.TimeCode(float(t))
            cache = UsdGeom.XformCache(tc)
            rp = []
            for prim in Usd.PrimRange(robots):
                if prim.IsA(UsdGeom.Gprim):
                    rp += _gprim_polygons(prim, np.array(cache.GetLocalToWorldTransform(prim)).T)
            sec = (float(t) - t0) / stage.GetTimeCodesPerSecond()
            _draw(axs[0, k + 1], rp, "side", f"robots x-z, t = {sec:.2f} s")
            _draw(axs[1, k + 1], rp, "top", f"robots x-y, t = {sec:.2f} s")
    else:
        polys = _stage_polygons(stage, Usd.TimeCode.Default())
        if not polys:
            raise ValueError(f"stage {stage_path!r} has no geometry to draw")
        views = (
            (("side", "side (x-z)"), ("top", "top (x-y)"))
            if kind == "robot"
            else (("front", "front (x-y, along -z)"), ("side", "side (x-z)"))
        )
        fig, axs = plt.subplots(1, 2, figsize=(10, 5))
        for ax, (view, title) in zip(axs, views):
            _draw(ax, polys, view, f"{root.GetName()}: {title}")
    fig.tight_layout()
    png_path = Path(png_path)
    try:
        with atomic_path(png_path) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return png_path
