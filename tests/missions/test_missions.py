"""Missions as data: table 3.1 components, table 5.4 sequences, telescope targets."""

from __future__ import annotations

import numpy as np
import pytest

from warp_spacebot import missions as T
from warp_spacebot.missions import (
    MISSION_NAMES,
    PayloadKind,
    Requirement,
    Task,
    build_missions,
    get_mission,
    make_sub_mission,
    parse_payload,
    parse_requirement,
    parse_task,
    thesis_designs,
)
from warp_spacebot.missions import missions as M

TEL = T.build_telescope()
MISSIONS = build_missions()


def test_table_3_1_components():
    assert {t.value for t in Task} == {"fine_manipulation", "grasp", "relocate"}
    assert {r.value for r in Requirement} == {"connect_issi", "disconnect_issi", "move_within"}
    assert parse_task("Fine manipulation") is Task.FINE_MANIPULATION
    assert parse_task("Relocation") is Task.RELOCATE  # table 3.1's spelling
    assert parse_payload("nothing") is PayloadKind.NONE
    assert parse_requirement("Connect-iSSI") is Requirement.CONNECT_ISSI


@pytest.mark.parametrize(
    "fn, name, allowed",
    [
        (parse_task, "dance", "grasp"),
        (parse_payload, "rock", "bp_module"),
        (parse_requirement, "hover", "move_within"),
        (parse_task, 3, "relocate"),
    ],
)
def test_unknown_names_raise(fn, name, allowed):
    with pytest.raises(ValueError) as exc:
        fn(name)
    assert repr(name) in str(exc.value) and allowed in str(exc.value)


def test_sequences_follow_table_5_4():
    assert tuple(MISSIONS) == MISSION_NAMES
    payload = {
        "inner_bp": PayloadKind.BP_MODULE,
        "outer_bp": PayloadKind.BP_MODULE,
        "pm": PayloadKind.PM_SUBASSEMBLY_3,
    }
    for name, m in MISSIONS.items():
        tasks = [s.task for s in m.sub_missions]
        assert tasks == [Task.RELOCATE, Task.GRASP, Task.RELOCATE, Task.FINE_MANIPULATION]
        assert [s.payload for s in m.sub_missions] == [PayloadKind.NONE] + [payload[name]] * 3
        assert [s.requirement for s in m.sub_missions] == [
            Requirement.MOVE_WITHIN,
            Requirement.DISCONNECT_ISSI,
            Requirement.MOVE_WITHIN,
            Requirement.CONNECT_ISSI,
        ]


def test_missions_reference_interfaces_that_exist_and_fit_the_telescope():
    for m in MISSIONS.values():
        assert m.part in TEL.parts and m.payload_source in TEL.parts
        # in the assembled telescope the part sits on the destination
        assert TEL.interfaces[m.part_interface].mate == m.destination
        assert TEL.interfaces[m.part_interface].part == m.part
        for s in m.sub_missions:
            moving, fixed = s.interfaces
            assert fixed in TEL.interfaces
            assert moving == "end_effector" or moving in TEL.interfaces
            assert s.start.end_effector_at in TEL.interfaces
            if s.start.payload_at is not None:
                assert s.start.payload_at in TEL.interfaces
            assert all(p in TEL.parts for p in s.start.assembled)
            f = TEL.interfaces[fixed]
            np.testing.assert_allclose(s.target_normal, f.normal, atol=1e-12)
            if s.requirement is Requirement.MOVE_WITHIN:
                d = np.asarray(s.target_position) - np.asarray(f.position)
                assert np.linalg.norm(d) == pytest.approx(M.STANDOFF_OURS)
                assert d @ f.normal == pytest.approx(M.STANDOFF_OURS)  # in front of it
            else:
                np.testing.assert_allclose(s.target_position, f.position, atol=1e-12)
        relocate, grasp, carry, connect = m.sub_missions
        # the grasp pulls the payload's stowage iSSI off the satellite port: a real connection
        assert tuple(sorted(grasp.interfaces)) in TEL.connections()
        assert TEL.interfaces[grasp.interfaces[0]].part == m.payload_source
        # the end effector goes to the payload's grasp iSSI, and holds it afterwards
        g = TEL.interfaces[relocate.interfaces[1]]
        assert g.part == m.payload_source and "grasp" in g.role
        assert all(
            s.start.end_effector_at == g.id and s.start.latched for s in (grasp, carry, connect)
        )
        # the same iSSI that held the payload on the satellite connects it at the end
        assert carry.interfaces[0] == connect.interfaces[0] == grasp.interfaces[0]
        assert connect.interfaces[1] == m.destination
        # chained start conditions
        np.testing.assert_allclose(connect.start.moving_position, carry.target_position)
        port = TEL.interfaces[grasp.interfaces[1]]
        gap = np.asarray(carry.start.moving_position) - np.asarray(port.position)
        assert np.linalg.norm(gap) == pytest.approx(grasp.tolerance)
        assert connect.tolerance == M.ISSI_AXIAL_TOLERANCE == 0.003  # table A.1


def test_mission_start_states():
    inner = {p.id for p in TEL.bp_modules if p.info["ring"] == "inner"}
    assert MISSIONS["inner_bp"].assembled_before == ()
    assert TEL.interfaces[MISSIONS["inner_bp"].destination].part == "hub"
    outer = MISSIONS["outer_bp"]
    assert set(outer.assembled_before) == inner
    assert TEL.parts[outer.part].info["ring"] == "outer"
    assert TEL.interfaces[outer.destination].part in inner
    pm = MISSIONS["pm"]
    assert set(pm.assembled_before) == {p.id for p in TEL.bp_modules}
    assert TEL.interfaces[pm.destination].part in pm.assembled_before
    assert TEL.parts[pm.part].kind == "pm_subassembly_3"


def test_payload_masses():
    masses = {m.name: m.sub_missions[1].payload_spec().mass for m in MISSIONS.values()}
    assert masses == {"inner_bp": 13.2, "outer_bp": 13.2, "pm": 57.69}
    assert MISSIONS["pm"].sub_missions[0].payload_spec().mass == 0.0


def test_make_sub_mission_bad_input():
    ok = make_sub_mission("relocate", "none", "move_within", ("end_effector", "hub/issi_bp0"))
    assert ok.tolerance == M.MOVE_TOLERANCE_OURS
    with pytest.raises(ValueError, match="hub/nope"):
        make_sub_mission("grasp", "bp_module", "connect_issi", ("bp00/issi_hub", "hub/nope"))
    with pytest.raises(ValueError, match="end_effector"):
        make_sub_mission("grasp", "bp_module", "connect_issi", ("end_effector", "hub/issi_bp0"))
    with pytest.raises(ValueError, match="tolerance"):
        make_sub_mission(
            "grasp", "bp_module", "connect_issi", ("bp00/issi_hub", "hub/issi_bp0"), tolerance=-1.0
        )
    with pytest.raises(ValueError, match="payload='rock'"):
        make_sub_mission("grasp", "rock", "connect_issi", ("bp00/issi_hub", "hub/issi_bp0"))
    with pytest.raises(ValueError, match="inner_bp"):
        get_mission("mars")
    assert get_mission("Outer-BP").name == "outer_bp"


def test_thesis_designs():
    d = thesis_designs()
    assert d["tadah_inner_bp"].form_factor == "24U" and d["tadah_pm"].form_factor == "27U"
    assert d["tadah_inner_bp"].reach == pytest.approx(0.602)  # table 4.7 total reach
    assert d["orchid_inner_bp"].reach == pytest.approx(0.5)  # sec. 5.2.7
    assert d["orchid_outer_bp"].reach == pytest.approx(0.9)  # sec. 5.2.7: "0.9 m"
    assert d["orchid_pm"].base_mass == 81.0 and d["orchid_pm"].form_factor is None
    assert all(x.nm == 5 for x in d.values())
