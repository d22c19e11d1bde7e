"""The modular space telescope of thesis appendix A as plain data (no pxr).

Everything the missions, the USD builders and the renderers need about the telescope lives
here: the 342 primary-mirror (PM) segments and their 108 sub-assemblies, the 18 back-plane
(BP) modules, the hub, the secondary mirror (SM) on its truss, the two transport satellites
and every iSSI interface with an id, a pose in the telescope frame and the part it belongs
to. Numbers from the thesis carry their table; numbers the thesis does not give are ours,
named ``*_OURS`` or said to be ours in their docstring.

**Telescope frame** (Sigma T, the world frame of every scene): right-handed, Z up along the
optical axis from the PM towards the SM, origin at the centre of the PM's front surface (the
PM is modelled flat: the Ritchey-Chretien curvature is not given and is ignored), X along
the direction from the hub to back-plane module ``bp00``. Lengths in m, masses in kg,
quaternions (x, y, z, w).

**Primary mirror** (sec. A.4, tables A.2, A.3, fig. A.2). 342 identical hexagonal segments,
1 m flat-to-flat (:data:`SEGMENT_FLAT_TO_FLAT`), 17.3 kg each, on a hexagonal lattice of
1 m pitch (segments touch along their flats, as in a filled honeycomb). They form 18
hexagonal groups of 19 (a centre segment and two rings: the "hexagonal combination of 19
segments" of sec. A.4) tiled around a central group position that the hub takes (like
JWST's missing centre segment): an inner ring of 6 groups and an outer ring of 12. The
groups sit on the super-lattice spanned by the segment-lattice vector (3, 2) (length
sqrt(19) m = 4.36 m); the whole segment lattice is rotated so that this vector is the X axis.
The mirror's outer extent is then 22.3 m vertex to vertex; the thesis's "25 m in diameter"
(sec. A.1) cannot be met by 342 segments of 1 m (a filled 25 m disc holds about 560), so we
keep the segment count and size, which the thesis states precisely.

Each group is split into option-a sub-assemblies (table A.2): five straight 3-segment ones
(sub-assembly 1, table A.3) and one rhombic 4-segment one (sub-assembly 2), 6 per group and
108 in all. Fig. A.2 is not readable in the text; the split :data:`GROUP_PARTITION` is ours:
the only kind of tiling of the 19-hexagon by five copies of one 3-segment shape plus one
4-segment piece with table A.2's maximum dimension of 3 m uses straight trominoes, and we
take the one with all five parallel. Each group's pattern is rotated by the angle of its
position on the ring, so the mirror is six-fold symmetric.

*Thesis inconsistencies*, resolved here: table A.2 says option a has "at most 3 mirrors" per
sub-assembly, but table A.3 lists a 4-mirror sub-assembly 2 and 6 x 3 = 18 != 19; table A.3
and the count of 108 (= 18 x 6) rule, so each group has one 4-segment sub-assembly. Table
A.3's sub-assembly 1 TOTAL (57.69 kg) is not the sum of its rows (51.9 + 5.4 + 0.02 + 0.17 =
57.49 kg, the value the text of sec. A.4 quotes; 3 x 0.06 is also 0.18, not the printed
0.17), and the text quotes 76.75 kg for sub-assembly 2, whose rows and TOTAL give 76.65 kg.
The TOTALs rule (the issue and DESIGN.md use 57.69 kg and 76.65 kg as payload masses); the
0.19 kg by which sub-assembly 1's rows (unit mass x quantity) fall short is kept as an
explicit part, ``"table A.3 TOTAL minus its rows"``, so that parts always sum to the total.

Each segment sits on one iSSI support column behind its centre that carries two iSSIs
(table A.3: 6 iSSIs for 3 segments, 8 for 4): one facing the back-plane ("top facing",
fig. A.3) and one perpendicular to it for robotic grasping. On each sub-assembly the pair
on its *mount* segment (the middle one of a straight piece, one of the two middle ones of a
rhombus) are the interfaces the missions use (roles ``pm_backplane`` and ``pm_grasp``); the
others are spares (roles ``pm_backplane_spare``, ``pm_grasp_spare``).

**Back-plane** (sec. A.5, fig. A.4). 18 hexagonal PacTruss modules, 4 m flat-to-flat and
2 m deep, 13.2 kg each = 4.2 kg truss + 9 iSSIs with their housing units of 1 kg. One module
sits behind each PM group, on the same super-lattice, so neighbouring modules leave a
0.36 m gap (the thesis's sparse tessellation) that the iSSI housing units bridge. Each module
carries 9 iSSIs: 6 on its front face, one under each of its group's sub-assemblies; 1 for
the hub (inner ring) or the inner ring (outer ring); 2 for neighbouring modules. How the
pairs connect is ours, derived from these counts: the 6 inner modules use their "hub" iSSI
on the hub and their two "neighbour" iSSIs for the two outer modules that hang on them (the
corner module straight out, and the edge module next to it counter-clockwise); each of the
12 outer modules uses its "inner" iSSI on that inner module and its two neighbour iSSIs for
its two outer-ring neighbours, so the outer ring closes on itself and touches only BP
modules (sec. A.5), and every module uses exactly its 9 iSSIs.

**Hub, SM, transport satellites.** The hub takes the central group position: a hexagonal
prism 4 m flat-to-flat (ours, the BP module size) with 6 iSSIs for the inner ring, two
docking iSSIs on its rear face for the transport satellites and one robot docking iSSI. The
SM is 2.4 m across and 4.55 m in front of the PM (sec. A.6) on a triangular truss (tripod)
standing on the hub's front face, with a service iSSI on its rear. The two transport
satellites are docked to the hub's rear, one carrying stowed BP modules, one carrying PM
sub-assemblies (sec. 3.1.1; the thesis flies them one after the other, the scene shows
both). Their stowage is not modelled: each presents the next item at its hand-over port
(``cargo_count`` says how many it carries). A stowed BP module is a bundle (ours:
2.0 x 0.4 x 0.4 m, the 2 m longerons folded together) held on the port by the iSSI that
will later connect it to the hub or inner ring, and grasped by one of its front (PM) iSSIs
at the far end. A PM sub-assembly is rigid and travels as it is, held by its back-plane
iSSI.

**iSSI frames.** An interface's pose is the centre of its mating face with the local +z axis
pointing out of the face. Two connected interfaces have the same position and opposite
+z axes (tested); each one's body (199 mm diameter, 48 mm high, table A.1) lies behind its
face.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "ISSI_DIAMETER",
    "ISSI_HEIGHT",
    "ISSI_MASS",
    "SEGMENT_FLAT_TO_FLAT",
    "SEGMENT_MASS",
    "NUM_SEGMENTS",
    "NUM_GROUPS",
    "GROUP_SIZE",
    "NUM_SUBASSEMBLIES",
    "BP_FLAT_TO_FLAT",
    "BP_DEPTH",
    "BP_TRUSS_MASS",
    "BP_ISSI_UNIT_MASS",
    "BP_MODULE_MASS",
    "SM_DIAMETER",
    "SM_DISTANCE",
    "GROUP_PARTITION",
    "MassItem",
    "MassProperties",
    "Interface",
    "Part",
    "Telescope",
    "PayloadSpec",
    "SUBASSEMBLY_MASS_TABLE",
    "BP_MODULE_MASS_TABLE",
    "build_telescope",
    "payload_spec",
    "subassembly_mass",
    "subassembly_mass_items",
    "subassembly_local_layout",
    "quat_from_matrix",
    "quat_to_matrix",
    "hexagon_vertices",
    "frame_quat",
]

# ----------------------------------------------------------------------------- thesis numbers
#: iSSI standard interface (table A.1): diameter [m], height [m], mass [kg].
ISSI_DIAMETER, ISSI_HEIGHT, ISSI_MASS = 0.199, 0.048, 0.9
#: PM segment flat-to-flat width [m] and mass with wave-front sensing and control [kg] (A.4).
SEGMENT_FLAT_TO_FLAT, SEGMENT_MASS = 1.0, 17.3
#: Segment count, group count, segments per group (sec. A.4).
NUM_SEGMENTS, NUM_GROUPS, GROUP_SIZE = 342, 18, 19
#: Option-a sub-assemblies (table A.2): 6 per group.
NUM_SUBASSEMBLIES = 108
#: BP module flat-to-flat [m], depth [m], truss mass without connectors [kg], mass of one iSSI
#: with its housing unit [kg], total [kg] (sec. A.5).
BP_FLAT_TO_FLAT, BP_DEPTH, BP_TRUSS_MASS = 4.0, 2.0, 4.2
BP_ISSI_UNIT_MASS, BP_MODULE_MASS = 1.0, 13.2
#: SM diameter [m] and its distance in front of the PM [m] (sec. A.6).
SM_DIAMETER, SM_DISTANCE = 2.4, 4.55

# ----------------------------------------------------------------------------- our numbers
#: Segment plate depth (mirror, actuators, rear cover) [m] (ours).
SEGMENT_DEPTH_OURS = 0.1
#: iSSI support column length and radius [m] (ours; fig. A.3 shows columns, no size).
COLUMN_LENGTH_OURS, COLUMN_RADIUS_OURS = 0.3, 0.03
#: Hub depth along the optical axis [m] (ours).
HUB_DEPTH_OURS = 3.0
#: SM thickness [m] and tripod leg radius [m] (ours).
SM_THICKNESS_OURS, TRUSS_LEG_RADIUS_OURS = 0.2, 0.04
#: Radius on the hub front face where the tripod legs stand [m] (ours).
TRUSS_FOOT_RADIUS_OURS = 1.8
#: Transport satellite box (x, y, z) [m] and the x offset of each from the axis [m] (ours).
SATELLITE_SIZE_OURS, SATELLITE_OFFSET_OURS = (1.8, 1.8, 4.0), 1.0
#: Stowed BP module bundle (length along its axis, width, width) [m] (ours).
BP_STOWED_SIZE_OURS = (2.0, 0.4, 0.4)
#: Items each transport satellite carries (the 18 BP modules, the 108 PM sub-assemblies).
SATELLITE_CARGO = {"sat_bp": 18, "sat_pm": 108}

#: Z of the PM front surface, of the segment plates' rear, of the columns' far end, of the
#: mating plane between sub-assemblies and BP modules, and of the BP modules' front face.
Z_PM = 0.0
Z_SEGMENT_REAR = Z_PM - SEGMENT_DEPTH_OURS
Z_COLUMN_END = Z_SEGMENT_REAR - COLUMN_LENGTH_OURS
Z_PM_BP_MATE = Z_COLUMN_END - ISSI_HEIGHT
Z_BP_FRONT = Z_PM_BP_MATE - ISSI_HEIGHT
Z_BP_MID = Z_BP_FRONT - 0.5 * BP_DEPTH
Z_HUB_REAR = Z_BP_FRONT - HUB_DEPTH_OURS

_SQ3 = math.sqrt(3.0)
#: Rotation of the segment lattice: the super-lattice vector 3 e1 + 2 e2 lies on +X.
LATTICE_ANGLE = -math.atan2(_SQ3, 4.0)

#: Our option-a split of a 19-segment group (axial segment coordinates (i, j), the group's
#: centre segment at (0, 0)): five straight 3-segment pieces along the j axis and one rhombic
#: 4-segment piece. The first cell of each piece is its mount segment.
GROUP_PARTITION: tuple[tuple[tuple[int, int], ...], ...] = (
    ((-2, 1), (-2, 0), (-2, 2)),
    ((-1, 0), (-1, -1), (-1, 1)),
    ((0, -1), (0, -2), (0, 0)),
    ((1, -1), (1, -2), (1, 0)),
    ((2, -1), (2, -2), (2, 0)),
    ((0, 1), (-1, 2), (0, 2), (1, 1)),
)


# ----------------------------------------------------------------------------- small maths
def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> unit quaternion (x, y, z, w) with w >= 0."""
    R = np.asarray(R, dtype=np.float64)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def quat_to_matrix(q) -> np.ndarray:
    """Unit quaternion (x, y, z, w) -> rotation matrix (3, 3)."""
    x, y, z, w = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def frame_quat(z_axis, x_hint) -> np.ndarray:
    """Quaternion (x, y, z, w) of the frame whose +z is ``z_axis`` and +x is ``x_hint``
    made orthogonal to it."""
    z = np.asarray(z_axis, dtype=np.float64)
    z = z / np.linalg.norm(z)
    x = np.asarray(x_hint, dtype=np.float64)
    x = x - z * float(x @ z)
    x = x / np.linalg.norm(x)
    return quat_from_matrix(np.column_stack([x, np.cross(z, x), z]))


def hexagon_vertices(flat_to_flat: float, angle: float = 0.0) -> np.ndarray:
    """The 6 vertices (6, 2) [m] of a regular hexagon centred at 0 whose first flat normal
    points at ``angle`` [rad] (vertices at angle +- 30 deg, ...)."""
    r = flat_to_flat / _SQ3
    a = angle + math.pi / 6 + np.arange(6) * math.pi / 3
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def _tuple3(v) -> tuple[float, float, float]:
    return tuple(float(x) for x in np.asarray(v, dtype=np.float64).reshape(3))


def _tuple4(v) -> tuple[float, float, float, float]:
    return tuple(float(x) for x in np.asarray(v, dtype=np.float64).reshape(4))


# ----------------------------------------------------------------------------- mass data
@dataclass(frozen=True)
class MassItem:
    """One row of a mass budget.

    Attributes:
        name: What it is.
        unit_mass: Mass of one [kg].
        quantity: How many.
        source: Where the number comes from (a thesis table, or "ours").
    """

    name: str
    unit_mass: float
    quantity: int
    source: str

    @property
    def total(self) -> float:
        """unit_mass x quantity [kg]."""
        return self.unit_mass * self.quantity


#: Table A.3 as printed: per sub-assembly kind (3 or 4 segments), its rows
#: ``(name, unit mass [kg], quantity, printed row total [kg])`` and its printed TOTAL [kg].
SUBASSEMBLY_MASS_TABLE: dict[int, dict] = {
    3: {
        "rows": (
            ("PM segment and wave front control sensing", 17.3, 3, 51.9),
            ("iSSI module", 0.9, 6, 5.4),
            ("Rear cover", 0.02, 1, 0.02),
            ("iSSI support column", 0.06, 3, 0.17),
        ),
        "total": 57.69,
    },
    4: {
        "rows": (
            ("PM segment and wave front control sensing", 17.3, 4, 69.2),
            ("iSSI module", 0.9, 8, 7.2),
            ("Rear cover", 0.01, 1, 0.01),
            ("iSSI support column", 0.06, 4, 0.24),
        ),
        "total": 76.65,
    },
}

#: Sec. A.5 BP module budget: truss without connectors and 9 iSSIs with housing units.
BP_MODULE_MASS_TABLE: tuple[MassItem, ...] = (
    MassItem("PacTruss module without connectors", BP_TRUSS_MASS, 1, "sec. A.5"),
    MassItem("iSSI module with housing unit", BP_ISSI_UNIT_MASS, 9, "sec. A.5"),
)


def subassembly_mass_items(n: int) -> tuple[MassItem, ...]:
    """The mass budget of an n-segment sub-assembly (n = 3, 4) from table A.3.

    The rows' unit mass x quantity, plus, where they fall short of the table's TOTAL, an
    explicit ``"table A.3 TOTAL minus its rows"`` item (0.19 kg for n = 3, none for n = 4),
    so that the items sum to the TOTAL (module docstring).
    """
    tab = SUBASSEMBLY_MASS_TABLE[n]
    items = [MassItem(name, m, k, "table A.3") for name, m, k, _ in tab["rows"]]
    rest = tab["total"] - sum(it.total for it in items)
    if abs(rest) > 1e-9:
        items.append(MassItem("table A.3 TOTAL minus its rows", rest, 1, "table A.3"))
    return tuple(items)


@dataclass(frozen=True)
class MassProperties:
    """Rigid-body mass properties in a part's own frame.

    Attributes:
        mass: [kg].
        com: (3,) centre of mass [m].
        inertia: (3,) principal moments about the COM [kg m^2].
        principal_axes: (4,) quaternion (x, y, z, w) of the principal axes in the part frame.
    """

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]
    principal_axes: tuple[float, float, float, float]

    @staticmethod
    def from_points(masses, points, own_inertia=None) -> MassProperties:
        """Combine parts: masses (K,) [kg] at points (K, 3) [m], each with its own inertia
        tensor about its COM (K, 3, 3) [kg m^2] (default: point masses)."""
        m = np.asarray(masses, dtype=np.float64)
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        M = float(m.sum())
        c = (m[:, None] * p).sum(0) / M
        d = p - c
        eye = np.eye(3)
        inertia = np.einsum(
            "k,kij->ij", m, (d * d).sum(1)[:, None, None] * eye - d[:, :, None] * d[:, None, :]
        )
        if own_inertia is not None:
            inertia = inertia + np.asarray(own_inertia, dtype=np.float64).sum(0)
        vals, vecs = np.linalg.eigh(0.5 * (inertia + inertia.T))
        # canonical signs (largest component of each axis positive, right-handed), so the
        # principal axes do not depend on the LAPACK build
        for k in range(3):
            if vecs[np.argmax(np.abs(vecs[:, k])), k] < 0:
                vecs[:, k] = -vecs[:, k]
        if np.linalg.det(vecs) < 0:
            vecs[:, 2] = -vecs[:, 2]
        return MassProperties(M, _tuple3(c), _tuple3(vals), _tuple4(quat_from_matrix(vecs)))

    def inertia_tensor(self) -> np.ndarray:
        """Full inertia tensor about the COM in the part frame (3, 3) [kg m^2]."""
        R = quat_to_matrix(self.principal_axes)
        return R @ np.diag(self.inertia) @ R.T


# ----------------------------------------------------------------------------- parts
@dataclass(frozen=True)
class Interface:
    """One iSSI interface.

    Attributes:
        id: Unique id, ``"<part id>/<name>"``.
        part: Id of the part it belongs to.
        role: What it is for, e.g. ``"bp_hub"``, ``"pm_grasp"``, ``"hub_dock"``.
        position: (3,) centre of the mating face in the telescope frame [m].
        quat: (4,) frame orientation (x, y, z, w); its +z points out of the mating face.
        local_position: (3,) the same point in the part's frame [m].
        local_quat: (4,) the frame's orientation in the part's frame.
        mate: Id of the interface it is connected to in the assembled telescope, or None.
    """

    id: str
    part: str
    role: str
    position: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    local_position: tuple[float, float, float]
    local_quat: tuple[float, float, float, float]
    mate: str | None = None

    @property
    def normal(self) -> np.ndarray:
        """(3,) unit outward normal of the mating face in the telescope frame."""
        return quat_to_matrix(self.quat)[:, 2]


@dataclass(frozen=True)
class Part:
    """One rigid part of the telescope scene.

    Attributes:
        id: Unique id, e.g. ``"bp07"``, ``"pm03_5"``, ``"hub"``.
        kind: Module kind, one USD stage per kind: ``"pm_subassembly_3"``,
            ``"pm_subassembly_4"``, ``"bp_module"``, ``"bp_module_stowed"``, ``"hub"``,
            ``"secondary_mirror"``, ``"transport_satellite"``.
        position: (3,) origin of the part frame in the telescope frame [m].
        quat: (4,) orientation of the part frame (x, y, z, w).
        mass: Mass properties in the part frame, or None where the thesis gives no mass.
        interfaces: Ids of its interfaces.
        info: Extra facts (ring, group, segment indices, cargo count, ...).
    """

    id: str
    kind: str
    position: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    mass: MassProperties | None
    interfaces: tuple[str, ...] = ()
    info: dict = field(default_factory=dict, compare=False)

    def to_world(self, local_points) -> np.ndarray:
        """Part-frame points (..., 3) -> telescope frame (..., 3) [m]."""
        R = quat_to_matrix(self.quat)
        return np.asarray(local_points, dtype=np.float64) @ R.T + np.asarray(self.position)


# ----------------------------------------------------------------------------- module geometry
def _lattice_basis() -> tuple[np.ndarray, np.ndarray]:
    """Segment lattice basis vectors e1, e2 (2,) [m] in the telescope frame."""
    R = _rot_z(LATTICE_ANGLE)[:2, :2]
    return R @ np.array([1.0, 0.0]), R @ np.array([0.5, 0.5 * _SQ3])


def _axial_to_xy(cells) -> np.ndarray:
    e1, e2 = _lattice_basis()
    c = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    return c[:, :1] * e1 + c[:, 1:] * e2


#: Direction angle of the straight pieces' long axis (the j axis of the segment lattice).
_PIECE_AXIS_ANGLE = LATTICE_ANGLE + math.pi / 3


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
    xy = _axial_to_xy(piece) - _axial_to_xy(piece[:1])
    R = _rot_z(-_PIECE_AXIS_ANGLE)[:2, :2]
    xy = xy @ R.T
    seg = np.column_stack([xy, np.zeros(n)])
    seg[np.abs(seg) < 1e-12] = 0.0
    return {
        "segments": seg,
        "segment_angle": LATTICE_ANGLE - _PIECE_AXIS_ANGLE,  # = -60 deg: flats face +-x
        "mount": 0,
        "grasp_dir": np.array([0.0, 1.0, 0.0]),
    }


def _segment_plate_inertia(m: float) -> np.ndarray:
    a = SEGMENT_FLAT_TO_FLAT / _SQ3  # circumradius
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


def bp_module_node_points() -> np.ndarray:
    """The 12 nodes (12, 3) of a deployed BP module in its frame [m]: hexagon vertices on
    the front face (z = 0) and the rear face (z = -2 m). The frame's origin is the centre of
    the front face, +x towards the first flat."""
    v = hexagon_vertices(BP_FLAT_TO_FLAT)
    return np.vstack(
        [np.column_stack([v, np.zeros(6)]), np.column_stack([v, np.full(6, -BP_DEPTH)])]
    )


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
        from warp_spacebot.design import Payload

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
    from warp_spacebot.missions.components import PayloadKind, parse_payload

    k = parse_payload(kind)
    if k is PayloadKind.NONE:
        return PayloadSpec("none", 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    if k is PayloadKind.BP_MODULE:
        L, w, h = BP_STOWED_SIZE_OURS
        m = BP_MODULE_MASS
        inertia = (m * (w * w + h * h) / 12, m * (L * L + h * h) / 12, m * (L * L + w * w) / 12)
        return PayloadSpec(k.value, m, (L, w, h), (0.0, 0.0, -0.5 * L), _tuple3(inertia))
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
    return PayloadSpec(k.value, mp.mass, (ext_x, ext_y, ext_z), _tuple3(com), mp.inertia)


# ----------------------------------------------------------------------------- the telescope
@dataclass(frozen=True)
class Telescope:
    """The whole telescope scene (module docstring). Build it with :func:`build_telescope`.

    Attributes:
        parts: Part id -> :class:`Part`, in scene order.
        interfaces: Interface id -> :class:`Interface`.
        segment_centers: (342, 3) centres of the segments' front faces [m].
        segment_group: (342,) group (= BP module) index of each segment.
        segment_subassembly: (342,) id of the sub-assembly each segment belongs to.
        segment_angle: Flat-normal angle of every segment hexagon [rad] (all the same).
        group_centers: (18, 3) group centres on the PM surface [m].
    """

    parts: dict[str, Part]
    interfaces: dict[str, Interface]
    segment_centers: np.ndarray
    segment_group: np.ndarray
    segment_subassembly: tuple[str, ...]
    segment_angle: float
    group_centers: np.ndarray

    def parts_of_kind(self, *kinds: str, stowed: bool | None = False) -> list[Part]:
        """Parts of the given kinds in scene order: assembled ones (``stowed=False``, the
        default), the stowed cargo (``True``) or both (``None``)."""
        return [
            p
            for p in self.parts.values()
            if p.kind in kinds and (stowed is None or bool(p.info.get("stowed", False)) == stowed)
        ]

    @property
    def subassemblies(self) -> list[Part]:
        """The 108 PM sub-assemblies."""
        return self.parts_of_kind("pm_subassembly_3", "pm_subassembly_4")

    @property
    def bp_modules(self) -> list[Part]:
        """The 18 deployed BP modules (inner ring first)."""
        return self.parts_of_kind("bp_module")

    def connections(self) -> list[tuple[str, str]]:
        """Every connected interface pair ``(a, b)`` once, with a < b."""
        return sorted(
            {tuple(sorted((i.id, i.mate))) for i in self.interfaces.values() if i.mate is not None}
        )

    def interface(self, interface_id: str) -> Interface:
        """The interface ``interface_id``.

        Raises:
            ValueError: Unknown id (the message gives a few that exist).
        """
        try:
            return self.interfaces[interface_id]
        except KeyError:
            examples = ", ".join(list(self.interfaces)[:4])
            raise ValueError(
                f"interface {interface_id!r} does not exist: ids look like {examples}, ..."
            ) from None


def _group_cells() -> list[tuple[int, int]]:
    return [(i, j) for i in range(-2, 3) for j in range(-2, 3) if abs(i + j) <= 2]


def _ring_layout() -> list[tuple[str, int, np.ndarray]]:
    """(ring, rotation index k, super-lattice centre (2,)) of the 18 groups in id order."""
    a = math.sqrt(19.0)
    D = [a * np.array([math.cos(k * math.pi / 3), math.sin(k * math.pi / 3)]) for k in range(6)]
    out = [("inner", k, D[k]) for k in range(6)]
    for k in range(6):
        out.append(("outer", k, 2 * D[k]))  # corner
        out.append(("outer", k, D[k] + D[(k + 1) % 6]))  # edge
    return out


def _add_interface(store, part_id, name, role, local_pos, local_quat, part_pos, part_R):
    iid = f"{part_id}/{name}"
    lp, lq = np.asarray(local_pos, float), np.asarray(local_quat, float)
    wpos = part_R @ lp + part_pos
    wq = quat_from_matrix(part_R @ quat_to_matrix(lq))
    store[iid] = Interface(iid, part_id, role, _tuple3(wpos), _tuple4(wq), _tuple3(lp), _tuple4(lq))
    return iid


def bp_module_interfaces_local(ring: str, pm_mounts: np.ndarray, faces: dict[str, float]):
    """iSSIs of a deployed BP module in its frame: ``(name, role, position, quat)``.

    Args:
        ring: ``"inner"`` or ``"outer"``.
        pm_mounts: (6, 2) xy of its group's sub-assembly mount columns in the module frame.
        faces: Interface name -> direction angle [rad] of the side it connects through, in
            the module frame (``"issi_hub"`` or ``"issi_inner"``, ``"issi_nb0"``,
            ``"issi_nb1"``).
    """
    out = []
    half_gap = 0.5 * (math.sqrt(19.0) - BP_FLAT_TO_FLAT)
    for name, ang in faces.items():
        n = np.array([math.cos(ang), math.sin(ang), 0.0])
        pos = n * (0.5 * BP_FLAT_TO_FLAT + half_gap) + np.array([0, 0, -0.5 * BP_DEPTH])
        role = {"issi_hub": "bp_hub", "issi_inner": "bp_inner"}.get(name, "bp_neighbour")
        out.append((name, role, pos, frame_quat(n, [0, 0, 1])))
    for k, (x, y) in enumerate(pm_mounts):
        out.append(
            (
                f"issi_pm{k}",
                "bp_pm",
                np.array([x, y, ISSI_HEIGHT]),
                frame_quat([0, 0, 1], [1, 0, 0]),
            )
        )
    return out


def hub_interfaces_local() -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """iSSIs of the hub in its frame (origin on the axis at the BP front plane)."""
    half_gap = 0.5 * (math.sqrt(19.0) - BP_FLAT_TO_FLAT)
    out = []
    for k in range(6):
        ang = k * math.pi / 3
        n = np.array([math.cos(ang), math.sin(ang), 0.0])
        pos = n * (0.5 * BP_FLAT_TO_FLAT + half_gap) + np.array([0, 0, -0.5 * BP_DEPTH])
        out.append((f"issi_bp{k}", "hub_bp", pos, frame_quat(n, [0, 0, 1])))
    for name, sx in (("issi_dock_bp", -1.0), ("issi_dock_pm", 1.0)):
        out.append(
            (
                name,
                "hub_dock",
                np.array([sx * SATELLITE_OFFSET_OURS, 0.0, -HUB_DEPTH_OURS - ISSI_HEIGHT]),
                frame_quat([0, 0, -1], [1, 0, 0]),
            )
        )
    # where a robot waits between missions (ours), clear of the docked satellites
    out.append(
        (
            "issi_robot",
            "hub_robot_dock",
            np.array([0.0, 1.5, -HUB_DEPTH_OURS - ISSI_HEIGHT]),
            frame_quat([0, 0, -1], [1, 0, 0]),
        )
    )
    return out


def satellite_interfaces_local() -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """iSSIs of a transport satellite in its frame (origin at the box centre): the docking
    iSSI on the +z face, the hand-over port on the outer (-x) side face."""
    sx, sy, sz = SATELLITE_SIZE_OURS
    return [
        (
            "issi_dock",
            "satellite_dock",
            np.array([0, 0, 0.5 * sz + ISSI_HEIGHT]),
            frame_quat([0, 0, 1], [1, 0, 0]),
        ),
        (
            "issi_port",
            "satellite_port",
            np.array([-0.5 * sx - ISSI_HEIGHT, 0.0, 0.0]),
            frame_quat([-1, 0, 0], [0, 0, 1]),
        ),
    ]


def bp_stowed_interfaces_local() -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """iSSIs of a stowed BP module (origin at the bundle centre, +x along the bundle): the
    one that will connect it to the hub or the inner ring at -x, a front (PM) iSSI used for
    grasping at +x."""
    L = BP_STOWED_SIZE_OURS[0]
    return [
        (
            "issi_connect",
            "bp_stowed_connect",
            np.array([-0.5 * L - ISSI_HEIGHT, 0, 0]),
            frame_quat([-1, 0, 0], [0, 0, 1]),
        ),
        (
            "issi_grasp",
            "bp_stowed_grasp",
            np.array([0.5 * L + ISSI_HEIGHT, 0, 0]),
            frame_quat([1, 0, 0], [0, 0, 1]),
        ),
    ]


def sm_interfaces_local() -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """The SM's service iSSI in its frame (origin at the mirror's vertex, +z away from the
    PM), on the rear of the module (sec. A.6)."""
    return [
        (
            "issi_service",
            "sm_service",
            np.array([0, 0, SM_THICKNESS_OURS + ISSI_HEIGHT]),
            frame_quat([0, 0, 1], [1, 0, 0]),
        )
    ]


def sm_truss_feet_and_heads() -> tuple[np.ndarray, np.ndarray]:
    """Tripod legs: feet (3, 3) on the hub front face and heads (3, 3) at the SM rim, in the
    telescope frame [m]."""
    ang = math.pi / 2 + np.arange(3) * 2 * math.pi / 3
    feet = np.column_stack(
        [
            TRUSS_FOOT_RADIUS_OURS * np.cos(ang),
            TRUSS_FOOT_RADIUS_OURS * np.sin(ang),
            np.full(3, Z_BP_FRONT),
        ]
    )
    r = 0.5 * SM_DIAMETER
    heads = np.column_stack([r * np.cos(ang), r * np.sin(ang), np.full(3, Z_PM + SM_DISTANCE)])
    return feet, heads


@functools.cache
def build_telescope() -> Telescope:
    """Build the telescope scene data (cached; the result is immutable by convention)."""
    parts: dict[str, Part] = {}
    ifaces: dict[str, Interface] = {}

    def add_part(pid, kind, pos, R, mass, local_ifaces, **info):
        pos = np.asarray(pos, dtype=np.float64)
        ids = tuple(
            _add_interface(ifaces, pid, n, role, lp, lq, pos, R) for n, role, lp, lq in local_ifaces
        )
        parts[pid] = Part(
            pid, kind, _tuple3(pos), _tuple4(quat_from_matrix(R)), mass, ids, dict(info)
        )
        return parts[pid]

    # hub
    add_part("hub", "hub", [0.0, 0.0, Z_BP_FRONT], np.eye(3), None, hub_interfaces_local())

    # PM groups, BP modules
    cells = _group_cells()
    layout = _ring_layout()
    seg_centers, seg_group, seg_sub = [], [], []
    group_centers = []
    pm_parts_by_group = []
    for g, (ring, k, c2) in enumerate(layout):
        Rg = _rot_z(k * math.pi / 3)
        centre = np.array([c2[0], c2[1], Z_PM])
        group_centers.append(centre)
        pieces = []
        for s, piece in enumerate(GROUP_PARTITION):
            n = len(piece)
            xy = _axial_to_xy(piece)
            seg_world = (np.column_stack([xy, np.zeros(n)]) @ Rg.T) + centre
            mount = seg_world[0]
            R = Rg @ _rot_z(_PIECE_AXIS_ANGLE)
            pid = f"pm{g:02d}_{s}"
            pieces.append((pid, mount))
            add_part(
                pid,
                f"pm_subassembly_{n}",
                mount,
                R,
                subassembly_mass(n),
                subassembly_interfaces_local(n),
                group=g,
                ring=ring,
                piece=s,
                segments=tuple(range(len(seg_centers), len(seg_centers) + n)),
            )
            for p in seg_world:
                seg_centers.append(p)
                seg_group.append(g)
                seg_sub.append(pid)
        pm_parts_by_group.append(pieces)
    assert sorted(map(tuple, np.round(_axial_to_xy(cells), 9))) == sorted(
        map(tuple, np.round(_axial_to_xy([c for p in GROUP_PARTITION for c in p]), 9))
    )

    # BP modules: faces toward hub / inner module / neighbours (module frame = group frame
    # rotated so +x points radially outward along the super-lattice direction of k).
    for g, (ring, k, c2) in enumerate(layout):
        th = k * math.pi / 3
        Rm = _rot_z(th)
        pos = np.array([c2[0], c2[1], Z_BP_FRONT])
        connection = "inner" if ring == "inner" else ("corner" if (g - 6) % 2 == 0 else "edge")
        if ring == "inner":
            faces = {"issi_hub": math.pi, "issi_nb0": 0.0, "issi_nb1": math.pi / 3}
        elif (g - 6) % 2 == 0:  # corner module C_k: inner I_k at -D_k, E_{k-1} at -D_{k+1},
            faces = {
                "issi_inner": math.pi,
                "issi_nb0": math.pi + math.pi / 3,
                "issi_nb1": 2 * math.pi / 3,
            }  # E_k at D_{k+2}
        else:  # edge module E_k (frame rotated by k): I_k at -D_{k+1}, C_k at -D_{k+2},
            faces = {
                "issi_inner": math.pi + math.pi / 3,
                "issi_nb0": math.pi + 2 * math.pi / 3,
                "issi_nb1": 2 * math.pi / 3,
            }  # C_{k+1} at D_{k+2}
        mounts = np.array([Rm.T @ (m - pos) for _, m in pm_parts_by_group[g]])[:, :2]
        node = bp_module_node_points()
        iface_local = bp_module_interfaces_local(ring, mounts, faces)
        masses = [BP_TRUSS_MASS / 12.0] * 12 + [BP_ISSI_UNIT_MASS] * 9
        pts = list(node) + [
            p - quat_to_matrix(q)[:, 2] * 0.5 * ISSI_HEIGHT for _, _, p, q in iface_local
        ]
        add_part(
            f"bp{g:02d}",
            "bp_module",
            pos,
            Rm,
            MassProperties.from_points(masses, pts),
            iface_local,
            group=g,
            ring=ring,
            ring_index=k,
            connection=connection,
        )

    # SM with its tripod, satellites, stowed cargo
    add_part(
        "sm",
        "secondary_mirror",
        [0.0, 0.0, Z_PM + SM_DISTANCE],
        np.eye(3),
        None,
        sm_interfaces_local(),
    )
    sx, sy, sz = SATELLITE_SIZE_OURS
    for name, side in (("sat_bp", -1.0), ("sat_pm", 1.0)):
        R = np.eye(3) if side < 0 else _rot_z(math.pi)  # port faces away from the axis
        dock = ifaces[f"hub/issi_dock_{name[4:]}"]
        centre = np.array(dock.position) - np.array([0, 0, ISSI_HEIGHT + 0.5 * sz])
        add_part(
            name,
            "transport_satellite",
            centre,
            R,
            None,
            satellite_interfaces_local(),
            cargo=name[4:],
            cargo_count=SATELLITE_CARGO[name],
        )
    port = ifaces["sat_bp/issi_port"]
    n = port.normal
    L = BP_STOWED_SIZE_OURS[0]
    R = np.column_stack([n, np.cross([0, 0, 1], n), [0, 0, 1]])
    add_part(
        "bp_stowed",
        "bp_module_stowed",
        np.array(port.position) + n * (ISSI_HEIGHT + 0.5 * L),
        R,
        MassProperties.from_points([BP_MODULE_MASS], [[0, 0, 0]]),
        bp_stowed_interfaces_local(),
        stowed=True,
    )
    # PM sub-assembly 3 held on the PM satellite's port by its back-plane iSSI.
    port = ifaces["sat_pm/issi_port"]
    n = port.normal
    bp_local = next(i for i in subassembly_interfaces_local(3) if i[1] == "pm_backplane")
    # rotation that takes the local bp-iSSI normal (0, 0, -1) onto -n (facing the port)
    R = np.column_stack([[0, 0, 1], np.cross(n, [0, 0, 1]), n])
    pos = np.array(port.position) - R @ bp_local[2]
    add_part(
        "pm_stowed",
        "pm_subassembly_3",
        pos,
        R,
        subassembly_mass(3),
        subassembly_interfaces_local(3),
        stowed=True,
    )

    _connect_all(ifaces)
    tel = Telescope(
        parts=parts,
        interfaces=ifaces,
        segment_centers=np.asarray(seg_centers),
        segment_group=np.asarray(seg_group),
        segment_subassembly=tuple(seg_sub),
        segment_angle=LATTICE_ANGLE,
        group_centers=np.asarray(group_centers),
    )
    tel.segment_centers.setflags(write=False)
    tel.segment_group.setflags(write=False)
    tel.group_centers.setflags(write=False)
    return tel


def _connect_all(ifaces: dict[str, Interface]) -> None:
    pairs = []
    for k in range(6):
        c, e, c_next = 6 + 2 * k, 7 + 2 * k, 6 + 2 * ((k + 1) % 6)
        pairs += [
            (f"hub/issi_bp{k}", f"bp{k:02d}/issi_hub"),
            (f"bp{k:02d}/issi_nb0", f"bp{c:02d}/issi_inner"),
            (f"bp{k:02d}/issi_nb1", f"bp{e:02d}/issi_inner"),
            (f"bp{c:02d}/issi_nb1", f"bp{e:02d}/issi_nb0"),
            (f"bp{e:02d}/issi_nb1", f"bp{c_next:02d}/issi_nb0"),
        ]
    for g in range(NUM_GROUPS):
        for s in range(len(GROUP_PARTITION)):
            pairs.append((f"bp{g:02d}/issi_pm{s}", f"pm{g:02d}_{s}/issi_bp"))
    pairs += [
        ("hub/issi_dock_bp", "sat_bp/issi_dock"),
        ("hub/issi_dock_pm", "sat_pm/issi_dock"),
        ("sat_bp/issi_port", "bp_stowed/issi_connect"),
        ("sat_pm/issi_port", "pm_stowed/issi_bp"),
    ]
    for a, b in pairs:
        for x, y in ((a, b), (b, a)):
            old = ifaces[x]
            if old.mate is not None:
                raise AssertionError(f"{x} is connected twice")
            ifaces[x] = Interface(
                old.id,
                old.part,
                old.role,
                old.position,
                old.quat,
                old.local_position,
                old.local_quat,
                y,
            )
