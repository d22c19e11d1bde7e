"""The telescope's numbers, small frame maths, mass budgets and part records (no pxr).

The numbers of thesis appendix A (with their table) and ours (named ``*_OURS``), the planes
of the telescope frame, quaternion helpers, the mass budgets of tables A.3 and sec. A.5 and
the :class:`Interface` / :class:`Part` records that :func:`warp_spacebot.missions.telescope.
build_telescope` fills. The telescope frame, the lattice and the thesis inconsistencies are
described in :mod:`warp_spacebot.missions.telescope`; frames and units in
``docs/CONVENTIONS.md``.
"""

from __future__ import annotations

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
    "SEGMENT_DEPTH_OURS",
    "COLUMN_LENGTH_OURS",
    "COLUMN_RADIUS_OURS",
    "HUB_DEPTH_OURS",
    "SM_THICKNESS_OURS",
    "TRUSS_LEG_RADIUS_OURS",
    "TRUSS_FOOT_RADIUS_OURS",
    "SATELLITE_SIZE_OURS",
    "SATELLITE_OFFSET_OURS",
    "BP_STOWED_SIZE_OURS",
    "SATELLITE_CARGO",
    "Z_PM",
    "Z_SEGMENT_REAR",
    "Z_COLUMN_END",
    "Z_PM_BP_MATE",
    "Z_BP_FRONT",
    "Z_BP_MID",
    "Z_HUB_REAR",
    "SQRT3",
    "LATTICE_ANGLE",
    "GROUP_PARTITION",
    "quat_from_matrix",
    "quat_to_matrix",
    "rot_z",
    "frame_quat",
    "hexagon_vertices",
    "tuple3",
    "tuple4",
    "MassItem",
    "SUBASSEMBLY_MASS_TABLE",
    "BP_MODULE_MASS_TABLE",
    "subassembly_mass_items",
    "MassProperties",
    "Interface",
    "Part",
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

SQRT3 = math.sqrt(3.0)
#: Rotation of the segment lattice: the super-lattice vector 3 e1 + 2 e2 lies on +X.
LATTICE_ANGLE = -math.atan2(SQRT3, 4.0)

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


def rot_z(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about +z by ``angle`` [rad]."""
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
    r = flat_to_flat / SQRT3
    a = angle + math.pi / 6 + np.arange(6) * math.pi / 3
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def tuple3(v) -> tuple[float, float, float]:
    """A (3,) array as a tuple of floats."""
    return tuple(float(x) for x in np.asarray(v, dtype=np.float64).reshape(3))


def tuple4(v) -> tuple[float, float, float, float]:
    """A (4,) array as a tuple of floats."""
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


#: Table A.3's row names (the same for both sub-assembly kinds).
_TABLE_A3_ROWS = (
    "PM segment and wave front control sensing",
    "iSSI module",
    "Rear cover",
    "iSSI support column",
)
#: Table A.3 as printed: per sub-assembly kind (3 or 4 segments), its rows
#: ``(name, unit mass [kg], quantity, printed row total [kg])`` and its printed TOTAL [kg].
SUBASSEMBLY_MASS_TABLE: dict[int, dict] = {
    n: {
        "rows": tuple((name, *row) for name, row in zip(_TABLE_A3_ROWS, rows, strict=True)),
        "total": total,
    }
    for n, rows, total in (
        (3, ((17.3, 3, 51.9), (0.9, 6, 5.4), (0.02, 1, 0.02), (0.06, 3, 0.17)), 57.69),
        (4, ((17.3, 4, 69.2), (0.9, 8, 7.2), (0.01, 1, 0.01), (0.06, 4, 0.24)), 76.65),
    )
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
        return MassProperties(M, tuple3(c), tuple3(vals), tuple4(quat_from_matrix(vecs)))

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
