"""Sub-missions and missions as data, with start conditions from the telescope geometry.

A **sub-mission** is one task + one payload + one requirement (table 3.1). A **mission** is a
sequence of sub-missions that assembles one module in one place (sec. 3.1.2): the inner BP
mission (a BP module onto the hub), the outer BP mission (a BP module onto the inner ring)
and the PM mission (a mirror sub-assembly onto a BP module). In practice each is repeated
for every module with slightly different start and final states (sec. 3.1.2); we encode the
first of each: ``bp00`` on ``hub/issi_bp0``, ``bp06`` on ``bp00/issi_nb0``, ``pm00_0`` on
``bp00/issi_pm0``.

**Derived sequences.** Fig. 3.3 is not readable in the text. The sequence of every mission
is the one of table 5.4, which lists the four sub-missions of each mission with their
payloads: relocate (no payload), grasp (payload), relocate (payload), fine manipulation
(payload). The requirements are derived from tables 3.1 and 3.2:

1. *relocate, none, move within*: the end effector moves from the robot's waiting point
   (the hub's robot docking iSSI) to a stand-off point in front of the payload's grasp iSSI
   on its transport satellite.
2. *grasp, payload, disconnect iSSI*: the grasp motion of table 3.2 starts with the arm
   away from its zero position and brings it back, and table 5.4 gives this sub-mission a
   payload, so the end effector is already latched onto the grasp iSSI (the iSSI latches
   automatically once aligned, sec. A.3) and the requirement is to pull the payload off the
   satellite: its stowage iSSI disconnects from the satellite's hand-over port.
3. *relocate, payload, move within*: the payload's connecting iSSI moves to a stand-off
   point in front of its destination iSSI.
4. *fine manipulation, payload, connect iSSI*: the small motion of table 3.2 mates the
   payload's connecting iSSI with the destination (alignment within table A.1's 3 mm axial
   and 15 deg tolerances).

The payload's connecting iSSI is the same one that holds it on the satellite (the stowed BP
module's ``issi_connect``, which becomes ``issi_hub`` or ``issi_inner`` of the deployed
module; the sub-assembly's ``issi_bp``), see :mod:`warp_spacebot.missions.telescope`.

Distances that the thesis does not give are ours: the stand-off (:data:`STANDOFF_OURS`) and
the move-within tolerance (:data:`MOVE_TOLERANCE_OURS`); the disconnect requirement asks
for a separation of :data:`DISCONNECT_DISTANCE_OURS`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from warp_spacebot.missions import components as comp
from warp_spacebot.missions import payloads
from warp_spacebot.missions.components import PayloadKind, Requirement, Task
from warp_spacebot.missions.names import mission_key
from warp_spacebot.missions.telescope import Telescope, build_telescope

__all__ = [
    "STANDOFF_OURS",
    "MOVE_TOLERANCE_OURS",
    "DISCONNECT_DISTANCE_OURS",
    "ISSI_AXIAL_TOLERANCE",
    "ISSI_ANGLE_TOLERANCE_DEG",
    "StartCondition",
    "SubMission",
    "Mission",
    "make_sub_mission",
    "build_missions",
    "get_mission",
]

#: Stand-off of relocate targets in front of an interface, along its normal [m] (ours).
STANDOFF_OURS = 0.3
#: "Move within" tolerance of the relocate sub-missions [m] (ours).
MOVE_TOLERANCE_OURS = 0.05
#: Separation that counts as disconnected [m] (ours).
DISCONNECT_DISTANCE_OURS = 0.1
#: iSSI alignment tolerances for a connection (table A.1): axial [m] and all-axis [deg].
ISSI_AXIAL_TOLERANCE, ISSI_ANGLE_TOLERANCE_DEG = 0.003, 15.0


@dataclass(frozen=True)
class StartCondition:
    """The state a sub-mission starts in (what task + payload + requirement leave open).

    Attributes:
        end_effector_at: Interface id the end effector starts at.
        latched: True when the end effector is latched onto ``end_effector_at`` (it holds
            the payload); False when it waits at the stand-off in front of it.
        moving_position: (3,) start position of the sub-mission's moving element (the
            end-effector face, or the payload's connecting iSSI) in the telescope frame [m].
        payload_at: Interface id the payload is held on at the start (a satellite port), or
            None when the payload rides on the end effector or there is none.
        assembled: Ids of the parts already assembled (mission start state).
    """

    end_effector_at: str
    latched: bool
    moving_position: tuple[float, float, float]
    payload_at: str | None
    assembled: tuple[str, ...]


@dataclass(frozen=True)
class SubMission:
    """Task + payload + requirement (table 3.1), with its target from the telescope.

    Attributes:
        name: Short label, e.g. ``"relocate_to_payload"``.
        task: Desired motion (table 3.2).
        payload: What the robot carries.
        requirement: Success requirement.
        interfaces: For connect / disconnect: the pair ``(moving, fixed)`` of interface ids;
            for move within: ``(moving, reference)``, ``moving`` being ``"end_effector"`` or a
            payload interface, ``reference`` the interface whose stand-off is the target.
        target_position: (3,) target point in the telescope frame [m] (the mating point, or
            the stand-off point).
        target_normal: (3,) outward normal of the fixed / reference interface.
        tolerance: Distance tolerance [m] (move within: reach within it; connect: axial
            alignment; disconnect: separation to exceed).
        start: The start condition.
    """

    name: str
    task: Task
    payload: PayloadKind
    requirement: Requirement
    interfaces: tuple[str, str]
    target_position: tuple[float, float, float]
    target_normal: tuple[float, float, float]
    tolerance: float
    start: StartCondition

    def payload_spec(self) -> payloads.PayloadSpec:
        """The payload's mass and box (:func:`warp_spacebot.missions.payloads.payload_spec`)."""
        return payloads.payload_spec(self.payload)


@dataclass(frozen=True)
class Mission:
    """A sequence of sub-missions that assembles one part in one place.

    Attributes:
        name: ``"inner_bp"``, ``"outer_bp"`` or ``"pm"``.
        description: One line.
        part: Id of the part being assembled (its final place in the telescope).
        destination: Interface id the part connects to.
        part_interface: The part's own interface that ends up on ``destination``.
        payload_source: Id of the stowed cargo item that becomes ``part``.
        assembled_before: Ids of parts assembled before the mission starts.
        sub_missions: The sequence.
    """

    name: str
    description: str
    part: str
    destination: str
    part_interface: str
    payload_source: str
    assembled_before: tuple[str, ...]
    sub_missions: tuple[SubMission, ...]


def _vec(v) -> tuple[float, float, float]:
    return tuple(float(x) for x in np.asarray(v, dtype=np.float64).reshape(3))


def make_sub_mission(
    task,
    payload,
    requirement,
    interfaces: Sequence[str],
    *,
    telescope: Telescope | None = None,
    name: str | None = None,
    tolerance: float | None = None,
    start: StartCondition | None = None,
    standoff: float = STANDOFF_OURS,
) -> SubMission:
    """A sub-mission from names, checked against table 3.1 and the telescope.

    Args:
        task: ``"fine_manipulation"``, ``"grasp"`` or ``"relocate"``.
        payload: ``"none"``, ``"bp_module"``, ``"pm_subassembly_3"`` or
            ``"pm_subassembly_4"``.
        requirement: ``"connect_issi"``, ``"disconnect_issi"`` or ``"move_within"``.
        interfaces: ``(moving, fixed)`` interface ids (``moving`` may be ``"end_effector"``
            for move within).
        telescope: Telescope data (default
            :func:`~warp_spacebot.missions.telescope.build_telescope`).
        name: Label (default ``"<task>_<payload>_<requirement>"``).
        tolerance: Default: table A.1's 3 mm for connect, ours for the others.
        start: Start condition (default: the end effector at the stand-off of ``fixed``).
        standoff: Stand-off of the move-within target [m].

    Raises:
        ValueError: Unknown names, interfaces that do not exist, a bad tolerance, or
            ``"end_effector"`` used for a connect / disconnect.
    """
    tel = telescope or build_telescope()
    t = comp.parse_task(task)
    p, r = comp.parse_payload(payload), comp.parse_requirement(requirement)
    ifs = tuple(interfaces)
    if len(ifs) != 2:
        raise ValueError(f"interfaces={interfaces!r} is not allowed: give (moving, fixed) ids")
    moving, fixed = ifs
    fixed_itf = tel.interface(fixed)
    if moving == "end_effector":
        if r is not Requirement.MOVE_WITHIN:
            raise ValueError(
                f"moving='end_effector' is not allowed with requirement {r.value}: "
                "connect / disconnect name two telescope interfaces"
            )
    else:
        tel.interface(moving)
    if tolerance is None:
        tolerance = {
            Requirement.CONNECT_ISSI: ISSI_AXIAL_TOLERANCE,
            Requirement.DISCONNECT_ISSI: DISCONNECT_DISTANCE_OURS,
            Requirement.MOVE_WITHIN: MOVE_TOLERANCE_OURS,
        }[r]
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance={tolerance!r} is not allowed: it must be a finite number > 0")
    n = fixed_itf.normal
    target = np.asarray(fixed_itf.position)
    if r is Requirement.MOVE_WITHIN:
        target = target + standoff * n
    if start is None:
        start = StartCondition(
            fixed, False, _vec(np.asarray(fixed_itf.position) + standoff * n), None, ()
        )
    return SubMission(
        name or f"{t.value}_{p.value}_{r.value}",
        t,
        p,
        r,
        (moving, fixed),
        _vec(target),
        _vec(n),
        float(tolerance),
        start,
    )


def _mission(
    tel, name, description, part, destination, part_interface, cargo, port, payload, assembled
) -> Mission:
    stowed = tel.parts[cargo]
    grasp = next(
        i
        for i in stowed.interfaces
        if "grasp" in tel.interfaces[i].role and not tel.interfaces[i].role.endswith("_spare")
    )
    connect = next(i for i in stowed.interfaces if tel.interfaces[i].mate == port)
    dock = tel.interfaces["hub/issi_robot"]
    dest = tel.interfaces[destination]
    conn = tel.interfaces[connect]
    port_itf = tel.interfaces[port]
    s0 = StartCondition(
        "hub/issi_robot",
        False,
        _vec(np.asarray(dock.position) + STANDOFF_OURS * dock.normal),
        port,
        assembled,
    )
    # grasp: latched onto the grasp iSSI, the payload still on the port
    s1 = StartCondition(grasp, True, conn.position, port, assembled)
    # relocate: the payload has left the port by the disconnect distance
    s2 = StartCondition(
        grasp,
        True,
        _vec(np.asarray(port_itf.position) + DISCONNECT_DISTANCE_OURS * port_itf.normal),
        None,
        assembled,
    )
    # fine manipulation: the connecting iSSI at the stand-off of its destination
    s3 = StartCondition(
        grasp, True, _vec(np.asarray(dest.position) + STANDOFF_OURS * dest.normal), None, assembled
    )
    move, to_dest = Requirement.MOVE_WITHIN, (connect, destination)
    steps = (
        ("relocate_to_payload", Task.RELOCATE, PayloadKind.NONE, move, ("end_effector", grasp), s0),
        ("grasp_payload", Task.GRASP, payload, Requirement.DISCONNECT_ISSI, (connect, port), s1),
        ("relocate_payload", Task.RELOCATE, payload, move, to_dest, s2),
        ("connect_payload", Task.FINE_MANIPULATION, payload, Requirement.CONNECT_ISSI, to_dest, s3),
    )
    subs = tuple(
        make_sub_mission(task, load, req, ifaces, telescope=tel, name=label, start=start)
        for label, task, load, req, ifaces, start in steps
    )
    return Mission(name, description, part, destination, part_interface, cargo, assembled, subs)


def build_missions(telescope: Telescope | None = None) -> dict[str, Mission]:
    """The inner BP, outer BP and PM missions (module docstring)."""
    tel = telescope or build_telescope()
    inner = tuple(p.id for p in tel.bp_modules if p.info["ring"] == "inner")
    all_bp = tuple(p.id for p in tel.bp_modules)
    first_outer = tel.interfaces["bp00/issi_nb0"].mate.split("/")[0]
    return {
        "inner_bp": _mission(
            tel,
            "inner_bp",
            "a BP module from its transport satellite onto the hub (inner ring)",
            "bp00",
            "hub/issi_bp0",
            "bp00/issi_hub",
            "bp_stowed",
            "sat_bp/issi_port",
            PayloadKind.BP_MODULE,
            (),
        ),
        "outer_bp": _mission(
            tel,
            "outer_bp",
            "a BP module from its transport satellite onto the inner ring (outer ring)",
            first_outer,
            "bp00/issi_nb0",
            f"{first_outer}/issi_inner",
            "bp_stowed",
            "sat_bp/issi_port",
            PayloadKind.BP_MODULE,
            inner,
        ),
        "pm": _mission(
            tel,
            "pm",
            "a 3-segment PM sub-assembly from its transport satellite onto a BP module",
            "pm00_0",
            "bp00/issi_pm0",
            "pm00_0/issi_bp",
            "pm_stowed",
            "sat_pm/issi_port",
            PayloadKind.PM_SUBASSEMBLY_3,
            all_bp,
        ),
    }


def get_mission(name: str) -> Mission:
    """One of :data:`MISSION_NAMES`.

    Raises:
        ValueError: Unknown mission name (the message lists the allowed names).
    """
    return build_missions()[mission_key(name)]
