"""The telescope stage: ``telescope.usda`` composes the module stages
(:mod:`warp_spacebot.usd.modules`) by instanceable references, one per part of
:func:`warp_spacebot.missions.telescope.build_telescope`.
"""

from __future__ import annotations

from pathlib import Path

from pxr import UsdGeom, UsdPhysics

from warp_spacebot import missions as tel_data
from warp_spacebot.usd.geometry import _place
from warp_spacebot.usd.modules import MODULE_FILES
from warp_spacebot.usd.stage import _attr, _authoring, _StageFile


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
        "appendix A (warp_spacebot.missions.telescope). Frame: PM surface centre, "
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
