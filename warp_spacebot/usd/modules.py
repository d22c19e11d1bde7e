"""Module stages: one stage per part kind of :mod:`warp_spacebot.telescope` under
``modules/`` (:data:`MODULE_FILES`), in the part's own frame, and the deployed BP module's
``connection`` variants (:func:`bp_connection_kinds`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import UsdGeom, Vt

from warp_spacebot import telescope as tel_data
from warp_spacebot.usd.geometry import (
    _box,
    _curves,
    _cylinder,
    _issi_ref,
    _mass_api,
    _prism_mesh,
)
from warp_spacebot.usd.stage import _attr, _authoring, _StageFile, _vec3f, validate_stage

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
