"""The telescope of thesis appendix A as data: counts, geometry, masses, interfaces."""

from __future__ import annotations

import math
from collections import Counter, deque

import numpy as np
import pytest

from warp_spacebot import missions as T

TEL = T.build_telescope()


def _hex_normals(angle):
    return np.array(
        [[math.cos(angle + k * math.pi / 3), math.sin(angle + k * math.pi / 3)] for k in range(3)]
    )


def test_counts():
    assert TEL.segment_centers.shape == (342, 3) == (T.NUM_SEGMENTS, 3)
    subs = TEL.subassemblies
    assert len(subs) == 108
    assert Counter(p.kind for p in subs) == {"pm_subassembly_3": 90, "pm_subassembly_4": 18}
    assert sum(len(p.info["segments"]) for p in subs) == 342
    assert len(TEL.bp_modules) == 18
    assert Counter(p.info["ring"] for p in TEL.bp_modules) == {"inner": 6, "outer": 12}
    assert Counter(TEL.segment_group.tolist()) == {g: 19 for g in range(18)}
    per_group = Counter(p.info["group"] for p in subs)
    assert per_group == {g: 6 for g in range(18)}
    # every interface id unique and owned by the part it names
    listed = [i for p in TEL.parts.values() for i in p.interfaces]
    assert len(listed) == len(set(listed)) == len(TEL.interfaces)
    for iid, itf in TEL.interfaces.items():
        assert itf.id == iid and iid in TEL.parts[itf.part].interfaces


def test_segments_do_not_overlap_and_form_a_honeycomb():
    c = TEL.segment_centers[:, :2]
    d = c[:, None, :] - c[None, :, :]
    proj = np.abs(d @ _hex_normals(TEL.segment_angle).T)  # (342, 342, 3)
    sep = proj.max(axis=2)  # two equal, equally oriented hexagons overlap iff sep < 1 m
    np.fill_diagonal(sep, np.inf)
    assert sep.min() >= T.SEGMENT_FLAT_TO_FLAT - 1e-9
    dist = np.linalg.norm(d, axis=2)
    np.fill_diagonal(dist, np.inf)
    # neighbours across a flat are exactly 1 m apart (a filled honeycomb, no holes in groups)
    assert np.all(np.isclose(dist, 1.0).sum(1) >= 2)
    np.testing.assert_allclose(TEL.segment_centers[:, 2], 0.0)


def test_primary_mirror_extent():
    verts = T.hexagon_vertices(1.0, TEL.segment_angle)
    pts = (TEL.segment_centers[:, None, :2] + verts[None]).reshape(-1, 2)
    r = np.linalg.norm(pts, axis=1)
    assert 22.0 <= 2 * r.max() <= 26.0
    # the hub takes the central group position: no segment within the hub's hexagon
    assert np.linalg.norm(TEL.segment_centers[:, :2], axis=1).min() > 2.0


def test_subassembly_pieces_are_connected_and_small():
    for p in TEL.subassemblies:
        seg = TEL.segment_centers[list(p.info["segments"])]
        n = len(seg)
        # connected through 1 m neighbour links
        adj = np.isclose(np.linalg.norm(seg[:, None] - seg[None], axis=2), 1.0)
        seen, todo = {0}, deque([0])
        while todo:
            k = todo.popleft()
            for j in np.nonzero(adj[k])[0]:
                if j not in seen:
                    seen.add(j)
                    todo.append(j)
        assert len(seen) == n
        # table A.2 option a: maximum dimension 3 m (across flats of a straight piece)
        nrm = _hex_normals(TEL.segment_angle)
        extent = max(np.ptp(seg[:, :2] @ v) + 1.0 for v in nrm)
        assert extent <= 3.0 + 1e-9
        # the part frame puts its segments where the telescope data has them
        lay = T.subassembly_local_layout(n)
        np.testing.assert_allclose(p.to_world(lay["segments"]), seg, atol=1e-9)


def test_secondary_mirror_distance_and_truss():
    sm = TEL.parts["sm"]
    assert sm.position[2] - TEL.segment_centers[:, 2].max() == pytest.approx(4.55, abs=1e-12)
    assert math.hypot(*sm.position[:2]) == pytest.approx(0.0)
    feet, heads = T.sm_truss_feet_and_heads()
    assert feet.shape == heads.shape == (3, 3)
    np.testing.assert_allclose(np.linalg.norm(heads[:, :2], axis=1), T.SM_DIAMETER / 2)
    np.testing.assert_allclose(heads[:, 2], 4.55)
    # the legs stand on the hub's front face, inside its hexagon
    assert np.all(np.linalg.norm(feet[:, :2], axis=1) < T.BP_FLAT_TO_FLAT / 2)
    np.testing.assert_allclose(feet[:, 2], TEL.parts["hub"].position[2])


def test_subassembly_masses_match_table_a3():
    for n, tab in T.SUBASSEMBLY_MASS_TABLE.items():
        items = T.subassembly_mass_items(n)
        assert sum(it.total for it in items) == pytest.approx(tab["total"], abs=1e-12)
        for (name, _unit, _qty, printed), it in zip(tab["rows"], items):
            assert it.name == name and it.total == pytest.approx(printed, abs=0.0101)
        rows = sum(u * q for _, u, q, _ in tab["rows"])
        assert abs(tab["total"] - rows) < 0.2  # the one thesis slip (n=3) is 0.19 kg
        mp = T.subassembly_mass(n)
        assert mp.mass == pytest.approx(tab["total"], abs=1e-12)
        # table A.3: 2 iSSIs per segment and one support column per segment
        qty = {name: q for name, _, q, _ in tab["rows"]}
        assert qty["iSSI module"] == 2 * n == len(T.subassembly_interfaces_local(n))
        assert qty["PM segment and wave front control sensing"] == n
        assert qty["iSSI support column"] == n
    assert (
        abs(
            sum(it.total for it in T.subassembly_mass_items(4))
            - sum(u * q for _, u, q, _ in T.SUBASSEMBLY_MASS_TABLE[4]["rows"])
        )
        < 1e-12
    )
    for p in TEL.subassemblies:
        n = len(p.info["segments"])
        assert p.mass.mass == T.SUBASSEMBLY_MASS_TABLE[n]["total"]
        assert len(p.interfaces) == 2 * n


def test_bp_module_mass_and_interfaces():
    assert sum(it.total for it in T.BP_MODULE_MASS_TABLE) == pytest.approx(13.2, abs=1e-12)
    issi = next(it for it in T.BP_MODULE_MASS_TABLE if "iSSI" in it.name)
    for p in TEL.bp_modules:
        assert p.mass.mass == pytest.approx(13.2, abs=1e-12)
        assert len(p.interfaces) == issi.quantity == 9
        roles = Counter(TEL.interfaces[i].role for i in p.interfaces)
        first = "bp_hub" if p.info["ring"] == "inner" else "bp_inner"
        assert roles == {first: 1, "bp_neighbour": 2, "bp_pm": 6}


def test_mass_properties_physical():
    parts = [TEL.parts["bp00"], TEL.subassemblies[0], TEL.subassemblies[5]]
    for p in parts:
        I = sorted(p.mass.inertia)  # noqa: E741 - the inertia's symbol
        assert I[0] > 0 and I[0] + I[1] >= I[2] - 1e-9  # triangle inequality
    # two point masses: I = m r^2 / 2 about the perpendicular axes through their COM
    mp = T.MassProperties.from_points([1.0, 1.0], [[-1, 0, 0], [1, 0, 0]])
    np.testing.assert_allclose(sorted(mp.inertia), [0.0, 2.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(mp.inertia_tensor(), np.diag([0.0, 2.0, 2.0]), atol=1e-12)


def test_connections_mate_and_structure():
    pairs = TEL.connections()
    for a, b in pairs:
        A, B = TEL.interfaces[a], TEL.interfaces[b]
        assert A.mate == b and B.mate == a
        np.testing.assert_allclose(A.position, B.position, atol=1e-9)
        np.testing.assert_allclose(A.normal, -B.normal, atol=1e-9)
    # interface poses are the part frame applied to the local poses
    for itf in TEL.interfaces.values():
        np.testing.assert_allclose(
            TEL.parts[itf.part].to_world(itf.local_position), itf.position, atol=1e-9
        )
    # inner ring on the hub, outer ring touching BP modules only, all reachable from the hub
    graph = {}
    for a, b in pairs:
        pa, pb = TEL.interfaces[a].part, TEL.interfaces[b].part
        graph.setdefault(pa, set()).add(pb)
        graph.setdefault(pb, set()).add(pa)
    for p in TEL.bp_modules:
        bp_nb = {q for q in graph[p.id] if not q.startswith("pm")}
        if p.info["ring"] == "inner":
            assert "hub" in bp_nb
        else:
            assert all(q.startswith("bp") for q in bp_nb) and len(bp_nb) == 3
    seen, todo = {"hub"}, deque(["hub"])
    while todo:
        for q in graph[todo.popleft()]:
            if q.startswith("bp") and q not in seen:
                seen.add(q)
                todo.append(q)
    assert {p.id for p in TEL.bp_modules} <= seen
    # each sub-assembly hangs on its own group's BP module, its mount inside the front face
    for p in TEL.subassemblies:
        itf = TEL.interfaces[f"{p.id}/issi_bp"]
        bp = TEL.parts[TEL.interfaces[itf.mate].part]
        assert bp.info["group"] == p.info["group"]
        local = np.asarray(itf.position) - np.asarray(bp.position)
        n = _hex_normals(0.0)
        assert np.abs(local[:2] @ n.T).max() <= T.BP_FLAT_TO_FLAT / 2 - T.ISSI_DIAMETER / 2


def test_bp_modules_and_hub_do_not_overlap():
    centres = np.array([p.position[:2] for p in TEL.bp_modules] + [TEL.parts["hub"].position[:2]])
    d = centres[:, None] - centres[None]
    sep = np.abs(d @ _hex_normals(0.0).T).max(axis=2)
    np.fill_diagonal(sep, np.inf)
    gap = sep.min() - T.BP_FLAT_TO_FLAT
    assert 0.3 < gap < 0.4  # the sparse tessellation: sqrt(19) - 4 = 0.36 m


def test_stowed_cargo_on_the_satellites():
    for cargo, sat in (("bp_stowed", "sat_bp"), ("pm_stowed", "sat_pm")):
        held = [
            i for i in TEL.parts[cargo].interfaces if TEL.interfaces[i].mate == f"{sat}/issi_port"
        ]
        assert len(held) == 1
        assert TEL.interfaces[f"{sat}/issi_dock"].mate.startswith("hub/")
    assert TEL.parts["sat_bp"].info["cargo_count"] == 18
    assert TEL.parts["sat_pm"].info["cargo_count"] == 108


def test_payload_specs():
    assert T.payload_spec("bp_module").mass == 13.2
    assert T.payload_spec("pm_subassembly_3").mass == 57.69
    assert T.payload_spec("pm_subassembly_4").mass == 76.65
    assert T.payload_spec("none").mass == 0.0
    p = T.payload_spec("pm_subassembly_3").as_design_payload()
    assert p.mass == 57.69 and min(p.size) > 0
    with pytest.raises(ValueError, match="rock.*bp_module"):
        T.payload_spec("rock")
