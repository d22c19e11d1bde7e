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
The TOTALs rule (the issue and ``docs/CONVENTIONS.md`` use 57.69 kg and 76.65 kg as payload
masses); the 0.19 kg by which sub-assembly 1's rows (unit mass x quantity) fall short is kept
as an explicit part, ``"table A.3 TOTAL minus its rows"``, so that parts always sum to the total.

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

The data is split over three modules: :mod:`~warp_spacebot.missions.parts` (the numbers,
frame maths, mass budgets and the :class:`Interface` / :class:`Part` records),
:mod:`~warp_spacebot.missions.payloads` (sub-assembly geometry and mass, the carried
payloads) and this one (the :class:`Telescope` and its builder :func:`build_telescope`).
Frames and units: ``docs/CONVENTIONS.md``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from warp_spacebot.missions.parts import (
    BP_DEPTH,
    BP_FLAT_TO_FLAT,
    BP_ISSI_UNIT_MASS,
    BP_MODULE_MASS,
    BP_STOWED_SIZE_OURS,
    BP_TRUSS_MASS,
    GROUP_PARTITION,
    HUB_DEPTH_OURS,
    ISSI_HEIGHT,
    LATTICE_ANGLE,
    NUM_GROUPS,
    SATELLITE_CARGO,
    SATELLITE_OFFSET_OURS,
    SATELLITE_SIZE_OURS,
    SM_DIAMETER,
    SM_DISTANCE,
    SM_THICKNESS_OURS,
    TRUSS_FOOT_RADIUS_OURS,
    Z_BP_FRONT,
    Z_PM,
    Interface,
    MassProperties,
    Part,
    frame_quat,
    hexagon_vertices,
    quat_from_matrix,
    quat_to_matrix,
    rot_z,
    tuple3,
    tuple4,
)
from warp_spacebot.missions.payloads import (
    PIECE_AXIS_ANGLE,
    axial_to_xy,
    subassembly_interfaces_local,
    subassembly_mass,
)

__all__ = [
    "Telescope",
    "build_telescope",
    "bp_module_node_points",
    "bp_module_interfaces_local",
    "hub_interfaces_local",
    "satellite_interfaces_local",
    "bp_stowed_interfaces_local",
    "sm_interfaces_local",
    "sm_truss_feet_and_heads",
]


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
    store[iid] = Interface(iid, part_id, role, tuple3(wpos), tuple4(wq), tuple3(lp), tuple4(lq))
    return iid


def bp_module_node_points() -> np.ndarray:
    """The 12 nodes (12, 3) of a deployed BP module in its frame [m]: hexagon vertices on
    the front face (z = 0) and the rear face (z = -2 m). The frame's origin is the centre of
    the front face, +x towards the first flat."""
    v = hexagon_vertices(BP_FLAT_TO_FLAT)
    return np.vstack(
        [np.column_stack([v, np.zeros(6)]), np.column_stack([v, np.full(6, -BP_DEPTH)])]
    )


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
            pid, kind, tuple3(pos), tuple4(quat_from_matrix(R)), mass, ids, dict(info)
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
        Rg = rot_z(k * math.pi / 3)
        centre = np.array([c2[0], c2[1], Z_PM])
        group_centers.append(centre)
        pieces = []
        for s, piece in enumerate(GROUP_PARTITION):
            n = len(piece)
            xy = axial_to_xy(piece)
            seg_world = (np.column_stack([xy, np.zeros(n)]) @ Rg.T) + centre
            mount = seg_world[0]
            R = Rg @ rot_z(PIECE_AXIS_ANGLE)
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
    assert sorted(map(tuple, np.round(axial_to_xy(cells), 9))) == sorted(
        map(tuple, np.round(axial_to_xy([c for p in GROUP_PARTITION for c in p]), 9))
    )

    # BP modules: faces toward hub / inner module / neighbours (module frame = group frame
    # rotated so +x points radially outward along the super-lattice direction of k).
    for g, (ring, k, c2) in enumerate(layout):
        th = k * math.pi / 3
        Rm = rot_z(th)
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
        R = np.eye(3) if side < 0 else rot_z(math.pi)  # port faces away from the axis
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
