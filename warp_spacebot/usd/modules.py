"""Module stages: one stage per part kind of :mod:`warp_spacebot.missions.telescope` under
``modules/`` (:data:`MODULE_FILES`), in the part's own frame, and the deployed BP module's
``connection`` variants (:func:`bp_connection_kinds`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import UsdGeom, Vt

from warp_spacebot import missions as tel_data
from warp_spacebot.usd.geometry import (
    _box,
    _curves,
    _cylinder,
    _issi_ref,
    _mass_api,
    _prism_mesh,
)
from warp_spacebot.usd.stage import _attr, _authoring, _StageFile, _vec3f, validate_stage


@dataclass(frozen=True)
class _Module:
    """How one module stage is built: its root prim ``/<name>``, layer documentation and
    ``spacebot:`` attributes after ``moduleKind``, then ``body(stage, root, name)`` (its
    geometry and mass), then the ``/<name>/Interfaces`` of ``interfaces()`` (None: none, or
    the body authors them)."""

    name: str
    doc: str
    body: Callable
    interfaces: Callable[[], list] | None = None
    attrs: dict = field(default_factory=dict)


def _mass_items_attr(root, items) -> None:
    _attr(
        root,
        "massItems",
        [f"{it.name}: {it.quantity} x {it.unit_mass:g} kg ({it.source})" for it in items],
    )


def _interfaces(stage, name: str, interfaces) -> None:
    """The ``/<name>/Interfaces`` scope: an iSSI per ``(name, role, position, quat)``."""
    UsdGeom.Scope.Define(stage, f"/{name}/Interfaces")
    for iname, role, pos, q in interfaces:
        _issi_ref(stage, f"/{name}/Interfaces/{iname}", iname, role, pos, q, "./issi.usda")


def _issi_body(stage, root, name: str) -> None:
    h = tel_data.ISSI_HEIGHT
    _cylinder(
        stage, f"/{name}/Body", tel_data.ISSI_DIAMETER / 2, h, center=(0, 0, -h / 2), color="issi"
    )


def _subassembly_body(n: int):
    """The body of the ``n``-segment PM sub-assembly."""

    def body(stage, root, name: str) -> None:
        lay = tel_data.subassembly_local_layout(n)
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

    return body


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


def _bp_module_body(stage, root, name: str) -> None:
    _mass_items_attr(root, tel_data.BP_MODULE_MASS_TABLE)
    nodes = tel_data.bp_module_node_points()
    front, rear = nodes[:6], nodes[6:]
    struts = [(front[i], front[(i + 1) % 6]) for i in range(6)]
    struts += [(rear[i], rear[(i + 1) % 6]) for i in range(6)]
    struts += [(front[i], rear[i]) for i in range(6)]
    struts += [(front[i], rear[(i + 1) % 6]) for i in range(6)]  # side diagonals
    _curves(stage, f"/{name}/Truss", np.asarray(struts), 0.04, "truss")
    variants = bp_connection_kinds()
    anyv = next(iter(variants.values()))
    pm = sorted(anyv["pm"].items())
    _interfaces(stage, name, [(iname, role, pos, q) for iname, (pos, q, role) in pm])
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


def _bp_stowed_body(stage, root, name: str) -> None:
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


def _hub_body(stage, root, name: str) -> None:
    hexv = tel_data.hexagon_vertices(tel_data.BP_FLAT_TO_FLAT)
    _prism_mesh(stage, f"/{name}/Body", hexv, -tel_data.HUB_DEPTH_OURS, 0.0, "hub")


def _sm_body(stage, root, name: str) -> None:
    t = tel_data.SM_THICKNESS_OURS
    _cylinder(
        stage, f"/{name}/Mirror", tel_data.SM_DIAMETER / 2, t, center=(0, 0, t / 2), color="sm"
    )
    feet, heads = tel_data.sm_truss_feet_and_heads()
    origin = np.array([0.0, 0.0, tel_data.Z_PM + tel_data.SM_DISTANCE])
    legs = np.stack([feet - origin, heads - origin], axis=1)
    _curves(stage, f"/{name}/Truss", legs, 2 * tel_data.TRUSS_LEG_RADIUS_OURS, "truss")


def _satellite_body(stage, root, name: str) -> None:
    _box(stage, f"/{name}/Body", tel_data.SATELLITE_SIZE_OURS, color="satellite")


def _subassembly(n: int) -> _Module:
    return _Module(
        "PMSubAssembly",
        f"PM sub-assembly of {n} segments (thesis table "
        "A.3, option a of table A.2). Frame: mount segment centre on the "
        "mirror surface, +x along the piece, +z the optical axis.",
        _subassembly_body(n),
        lambda: tel_data.subassembly_interfaces_local(n),
        {"segmentCount": n},
    )


#: Module kind -> how its stage is built (the keys of :data:`MODULE_FILES`).
_MODULES: dict[str, _Module] = {
    "issi": _Module(
        "ISSI",
        "iSSI standard interface (thesis table A.1). "
        "Frame: mating-face centre, +z out of the face.",
        _issi_body,
        attrs={
            "mass": tel_data.ISSI_MASS,
            "diameter": tel_data.ISSI_DIAMETER,
            "height": tel_data.ISSI_HEIGHT,
        },
    ),
    "pm_subassembly_3": _subassembly(3),
    "pm_subassembly_4": _subassembly(4),
    "bp_module": _Module(
        "BPModule",
        "Deployed back-plane module: hexagonal PacTruss, "
        "4 m flat-to-flat, 2 m deep, 13.2 kg (thesis sec. A.5). Frame: "
        "front-face centre, +x towards the first flat, +z towards the PM.",
        _bp_module_body,  # its interfaces: the PM ones, then the variants' side ones
    ),
    "bp_module_stowed": _Module(
        "BPModuleStowed",
        "Stowed back-plane module: a 2.0 x 0.4 x 0.4 m "
        "bundle (ours), 13.2 kg. Frame: bundle centre, +x along it.",
        _bp_stowed_body,
        tel_data.bp_stowed_interfaces_local,
    ),
    "hub": _Module(
        "Hub",
        "Telescope hub (ours: 4 m flat-to-flat, 3 m deep). "
        "Frame: front-face centre on the optical axis.",
        _hub_body,
        tel_data.hub_interfaces_local,
        {"massNote": "the thesis gives no hub mass"},
    ),
    "secondary_mirror": _Module(
        "SecondaryMirror",
        "Secondary mirror, 2.4 m, 4.55 m in front of the "
        "PM, on a triangular truss (thesis sec. A.6). Frame: mirror vertex, "
        "+z away from the PM.",
        _sm_body,
        tel_data.sm_interfaces_local,
        {
            "diameter": tel_data.SM_DIAMETER,
            "distanceFromPrimary": tel_data.SM_DISTANCE,
            "massNote": "the thesis gives no SM or truss mass",
        },
    ),
    "transport_satellite": _Module(
        "TransportSatellite",
        "Transport satellite (ours: 1.8 x 1.8 x 4.0 m box) "
        "with a docking iSSI (+z) and a hand-over port (-x).",
        _satellite_body,
        tel_data.satellite_interfaces_local,
        {"massNote": "the thesis gives no satellite mass"},
    ),
}


#: Module kind -> file name under ``modules/`` (issi first: the others reference it).
MODULE_FILES: dict[str, str] = {kind: f"{kind}.usda" for kind in _MODULES}


@_authoring
def _module_stage(path, kind: str, validate: bool = True) -> Path:
    """Build the stage of module ``kind`` (:data:`_MODULES`) at ``path``."""
    spec = _MODULES[kind]
    sf = _StageFile(path, spec.name, "module", spec.doc)
    for key, value in {"moduleKind": kind, **spec.attrs}.items():
        _attr(sf.root, key, value)
    spec.body(sf.stage, sf.root, spec.name)
    if spec.interfaces is not None:
        _interfaces(sf.stage, spec.name, spec.interfaces())
    return sf.commit(validate)


def write_module_stages(folder, validate: bool = True) -> list[Path]:
    """Write one stage per module kind (:data:`MODULE_FILES`) into ``folder``.

    Returns:
        The written paths.
    """
    folder = Path(folder)
    out = []
    for kind, fname in MODULE_FILES.items():  # issi first: the others reference it
        out.append(_module_stage(folder / fname, kind, validate=False))
    if validate:  # after all are written, so references resolve
        for p in out:
            errors = validate_stage(p)
            if errors:
                raise RuntimeError(f"{p.name} fails USD validation: " + "; ".join(errors[:5]))
    return out
