"""PM sub-assembly geometry and mass, and the payloads the robot carries (no pxr).

An n-segment sub-assembly (n = 3, 4) in its own frame: segment layout, iSSIs and mass
properties (table A.3); :func:`payload_spec`, the payload of a sub-mission (table 3.1) as the
robot carries it. The sub-assembly split and the iSSI columns are described in
:mod:`warp_spacebot.missions.telescope`; frames and units in ``docs/CONVENTIONS.md``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from warp_spacebot.design import Payload
from warp_spacebot.missions.components import PayloadKind, parse_payload
from warp_spacebot.missions.parts import (
    BP_MODULE_MASS,
    BP_STOWED_SIZE_OURS,
    COLUMN_RADIUS_OURS,
    GROUP_PARTITION,
    ISSI_HEIGHT,
    LATTICE_ANGLE,
    SEGMENT_DEPTH_OURS,
    SEGMENT_FLAT_TO_FLAT,
    SQRT3,
    Z_COLUMN_END,
    Z_PM,
    Z_PM_BP_MATE,
    Z_SEGMENT_REAR,
    MassProperties,
    frame_quat,
    hexagon_vertices,
    quat_to_matrix,
    rot_z,
    subassembly_mass_items,
    tuple3,
)

__all__ = [
    "PIECE_AXIS_ANGLE",
    "axial_to_xy",
    "subassembly_local_layout",
    "subassembly_interfaces_local",
    "subassembly_mass",
    "PayloadSpec",
    "payload_spec",
]


# ----------------------------------------------------------------------------- module geometry
def _lattice_basis() -> tuple[np.ndarray, np.ndarray]:
    """Segment lattice basis vectors e1, e2 (2,) [m] in the telescope frame."""
    R = rot_z(LATTICE_ANGLE)[:2, :2]
    return R @ np.array([1.0, 0.0]), R @ np.array([0.5, 0.5 * SQRT3])


def axial_to_xy(cells) -> np.ndarray:
    """Axial segment-lattice coordinates (K, 2) -> xy (K, 2) [m] in the telescope frame."""
    e1, e2 = _lattice_basis()
    c = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    return c[:, :1] * e1 + c[:, 1:] * e2


#: Direction angle of the straight pieces' long axis (the j axis of the segment lattice).
PIECE_AXIS_ANGLE = LATTICE_ANGLE + math.pi / 3


def subassembly_local_layout(n: int) -> dict:
    """Geometry of an n-segment sub-assembly (n = 3, 4) in its own frame.

    The frame's origin is the mount segment's centre on the mirror surface, +x along the
    piece's long axis (the lattice j axis), +z the optical axis.

    Returns:
        dict with ``segments`` (n, 3) segment centres [m], ``segment_angle`` (flat-normal
        angle of the segment hexagons in this frame [rad]), ``mount`` index of the mount
        segment, and ``grasp_dir`` (3,) the direction the grasp iSSIs face.
    """
    piece = next(p for p in GROUP_PARTITION if len(p) == n)
    xy = axial_to_xy(piece) - axial_to_xy(piece[:1])
    R = rot_z(-PIECE_AXIS_ANGLE)[:2, :2]
    xy = xy @ R.T
    seg = np.column_stack([xy, np.zeros(n)])
    seg[np.abs(seg) < 1e-12] = 0.0
    return {
        "segments": seg,
        "segment_angle": LATTICE_ANGLE - PIECE_AXIS_ANGLE,  # = -60 deg: flats face +-x
        "mount": 0,
        "grasp_dir": np.array([0.0, 1.0, 0.0]),
    }


def _segment_plate_inertia(m: float) -> np.ndarray:
    a = SEGMENT_FLAT_TO_FLAT / SQRT3  # circumradius
    t = SEGMENT_DEPTH_OURS
    ixx = 5.0 / 24.0 * m * a * a + m * t * t / 12.0
    return np.diag([ixx, ixx, 5.0 / 12.0 * m * a * a])


def subassembly_interfaces_local(n: int) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """iSSIs of an n-segment sub-assembly in its frame: ``(name, role, position, quat)``."""
    lay = subassembly_local_layout(n)
    g = lay["grasp_dir"]
    out = []
    z_mid = 0.5 * (Z_SEGMENT_REAR + Z_COLUMN_END)
    for k, c in enumerate(lay["segments"]):
        spare = "" if k == lay["mount"] else "_spare"
        suffix = "" if k == lay["mount"] else f"_s{k}"
        bp_pos = np.array([c[0], c[1], Z_PM_BP_MATE])
        out.append(
            (f"issi_bp{suffix}", f"pm_backplane{spare}", bp_pos, frame_quat([0, 0, -1], [1, 0, 0]))
        )
        gr_pos = np.array([c[0], c[1], z_mid]) + g * (COLUMN_RADIUS_OURS + ISSI_HEIGHT)
        out.append((f"issi_grasp{suffix}", f"pm_grasp{spare}", gr_pos, frame_quat(g, [0, 0, 1])))
    return out


@functools.cache
def subassembly_mass(n: int) -> MassProperties:
    """Mass properties of an n-segment sub-assembly in its frame (table A.3 masses).

    Segments are uniform hexagonal plates; iSSIs, columns, the rear cover and the unlisted
    remainder are placed at their centres (the last two at the segments' mean position on
    the rear face).
    """
    lay = subassembly_local_layout(n)
    items = {it.name: it for it in subassembly_mass_items(n)}
    seg = lay["segments"]
    z_plate = 0.5 * (Z_PM + Z_SEGMENT_REAR)
    masses, points, own = [], [], []
    for c in seg:
        m = items["PM segment and wave front control sensing"].unit_mass
        masses.append(m)
        points.append([c[0], c[1], z_plate])
        own.append(_segment_plate_inertia(m))
    for _, _, p, q in subassembly_interfaces_local(n):
        masses.append(items["iSSI module"].unit_mass)
        points.append(p - quat_to_matrix(q)[:, 2] * 0.5 * ISSI_HEIGHT)  # body centre
        own.append(np.zeros((3, 3)))
    col = items["iSSI support column"]
    for c in seg[: col.quantity]:
        masses.append(col.unit_mass)
        points.append([c[0], c[1], 0.5 * (Z_SEGMENT_REAR + Z_COLUMN_END)])
        own.append(np.zeros((3, 3)))
    centre = [seg[:, 0].mean(), seg[:, 1].mean(), Z_SEGMENT_REAR]
    for name in ("Rear cover", "table A.3 TOTAL minus its rows"):
        if name in items:
            masses.append(items[name].total)
            points.append(centre)
            own.append(np.zeros((3, 3)))
    return MassProperties.from_points(masses, points, own)


@dataclass(frozen=True)
class PayloadSpec:
    """A payload as the robot carries it, from the telescope data.

    Attributes:
        kind: ``"none"``, ``"bp_module"``, ``"pm_subassembly_3"`` or ``"pm_subassembly_4"``.
        mass: [kg] (13.2, 57.69, 76.65; table A.3, sec. A.5).
        box_size: (3,) box [m] along the end-effector x, y, z axes, the model of
            :class:`warp_spacebot.design.Payload` (near face on the end-effector face).
        com: (3,) true centre of mass in the grasp-iSSI frame [m] (+z out of the face, so
            a payload lies at negative z).
        inertia: (3,) principal moments about the COM [kg m^2].
    """

    kind: str
    mass: float
    box_size: tuple[float, float, float]
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]

    def as_design_payload(self):
        """A :class:`warp_spacebot.design.Payload` (mass, box size)."""
        return Payload(self.mass, self.box_size)


def payload_spec(kind: str) -> PayloadSpec:
    """The payload the robot carries in a sub-mission (table 3.1 payloads).

    The box is the part's extent along the grasping end effector's axes (its x points into
    the part, out of the end-effector face): the stowed BP bundle (ours, 2.0 x 0.4 x 0.4 m,
    grasped at one end) and a PM sub-assembly's bounding box seen from its grasp iSSI.
    Because :class:`~warp_spacebot.design.Payload` puts the centre at ``box_size[0] / 2``
    in front of the end effector, the PM sub-assembly's centre of mass is placed further out
    than it is (``com`` gives the true one).

    Raises:
        ValueError: Unknown kind (the message lists the allowed ones).
    """
    k = parse_payload(kind)
    if k is PayloadKind.NONE:
        return PayloadSpec("none", 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    if k is PayloadKind.BP_MODULE:
        L, w, h = BP_STOWED_SIZE_OURS
        m = BP_MODULE_MASS
        inertia = (m * (w * w + h * h) / 12, m * (L * L + h * h) / 12, m * (L * L + w * w) / 12)
        return PayloadSpec(k.value, m, (L, w, h), (0.0, 0.0, -0.5 * L), tuple3(inertia))
    n = 3 if k is PayloadKind.PM_SUBASSEMBLY_3 else 4
    mp = subassembly_mass(n)
    name, _, gpos, gq = next(i for i in subassembly_interfaces_local(n) if i[1] == "pm_grasp")
    R = quat_to_matrix(gq)
    lay = subassembly_local_layout(n)
    hexv = hexagon_vertices(SEGMENT_FLAT_TO_FLAT, lay["segment_angle"])
    pts = [np.r_[c[:2] + v, z] for c in lay["segments"] for v in hexv for z in (Z_PM, Z_COLUMN_END)]
    local = (np.asarray(pts) - gpos) @ R  # into the grasp frame
    # end-effector x = -z of the grasp frame (into the part)
    ext_x = float(-local[:, 2].min())
    ext_y = float(np.ptp(local[:, 1]))
    ext_z = float(np.ptp(local[:, 0]))
    com = (np.asarray(mp.com) - gpos) @ R
    return PayloadSpec(k.value, mp.mass, (ext_x, ext_y, ext_z), tuple3(com), mp.inertia)
