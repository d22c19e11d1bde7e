"""USD stages: committed assets = builders, validity, composition, newton round trip,
rollouts, rendering, CLI, atomic writes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom, UsdPhysics  # noqa: E402

from warp_spacebot import missions as T  # noqa: E402
from warp_spacebot import usd  # noqa: E402
from warp_spacebot.cli import main as cli_main  # noqa: E402
from warp_spacebot.missions.designs import thesis_designs  # noqa: E402

ASSETS = Path(__file__).resolve().parents[2] / "usd_assets"
TEL = T.build_telescope()


@pytest.fixture(scope="module")
def rebuilt(tmp_path_factory):
    out = tmp_path_factory.mktemp("assets")
    usd.build_assets(out)
    return out


def test_committed_assets_are_what_the_builders_produce(rebuilt):
    new = sorted(p.relative_to(rebuilt).as_posix() for p in rebuilt.rglob("*.usda"))
    old = sorted(p.relative_to(ASSETS).as_posix() for p in ASSETS.rglob("*.usda"))
    assert new == old
    for rel in new:
        assert (rebuilt / rel).read_text() == (ASSETS / rel).read_text(), rel
    # no temporary files were left behind
    assert not [p for p in rebuilt.rglob(".*")]


def test_every_committed_stage_is_valid():
    for p in ASSETS.rglob("*.usda"):
        stage = Usd.Stage.Open(str(p))
        assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
        assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
        assert stage.GetDefaultPrim()
        assert usd.validate_stage(stage) == [], p


def test_validator_catches_a_broken_stage(tmp_path):
    stage = Usd.Stage.CreateNew(str(tmp_path / "bad.usda"))
    UsdGeom.Xform.Define(stage, "/W")
    stage.SetDefaultPrim(stage.GetPrimAtPath("/W"))
    j = UsdPhysics.RevoluteJoint.Define(stage, "/W/j")
    j.CreateBody0Rel().SetTargets(["/W/missing"])
    stage.GetRootLayer().Save()
    errors = usd.validate_stage(stage)
    assert any("MissingUpAxisMetadata" in e for e in errors)
    assert any("JointInvalidPrimRel" in e for e in errors)
    assert cli_main(["usd", "validate", str(tmp_path / "bad.usda")]) == 1


def test_quaternion_helper_round_trip():
    q = np.array([0.1, -0.2, 0.3, 0.9])
    q /= np.linalg.norm(q)
    g = usd.to_gf_quat(q)
    assert g.GetReal() == pytest.approx(q[3], abs=1e-7)
    np.testing.assert_allclose(usd.from_gf_quat(g), q, atol=1e-7)


def _part_prims(stage):
    out = {}
    for prim in stage.Traverse():
        a = prim.GetAttribute("spacebot:partId")
        if a and a.HasValue():
            out[a.Get()] = prim
    return out


def test_telescope_stage_composition_and_interfaces():
    stage = Usd.Stage.Open(str(ASSETS / "telescope.usda"))
    parts = _part_prims(stage)
    assert set(parts) == set(TEL.parts)
    assert all(p.IsInstance() for p in parts.values())
    # instancing: a handful of prototypes, and no mesh authored in the telescope layer itself
    assert len(stage.GetPrototypes()) < 15
    assert "def Mesh" not in (ASSETS / "telescope.usda").read_text()
    # 342 segments through the instancers of the 108 sub-assembly instances
    n_seg = 0
    for prim in stage.Traverse(Usd.TraverseInstanceProxies()):
        if prim.IsA(UsdGeom.PointInstancer) and "PrimaryMirror" in str(prim.GetPath()):
            n_seg += len(UsdGeom.PointInstancer(prim).GetProtoIndicesAttr().Get())
    assert n_seg == 342
    # every interface prim sits where the telescope data says, facing the same way
    cache = UsdGeom.XformCache()
    seen = set()
    for prim in stage.Traverse(Usd.TraverseInstanceProxies()):
        a = prim.GetAttribute("spacebot:interfaceName")
        if not (a and a.HasValue()):
            continue
        owner = prim.GetParent()
        while not owner.GetAttribute("spacebot:partId").HasValue():
            owner = owner.GetParent()
        iid = f"{owner.GetAttribute('spacebot:partId').Get()}/{a.Get()}"
        itf = TEL.interfaces[iid]
        M = np.array(cache.GetLocalToWorldTransform(prim)).T
        np.testing.assert_allclose(M[:3, 3], itf.position, atol=1e-5)
        np.testing.assert_allclose(M[:3, 2], itf.normal, atol=1e-5)
        assert prim.GetAttribute("spacebot:role").Get() == itf.role
        seen.add(iid)
    assert seen == set(TEL.interfaces)
    # masses on the simulated parts, variants on the BP modules
    for pid, prim in parts.items():
        part = TEL.parts[pid]
        mass = (
            UsdPhysics.MassAPI(prim).GetMassAttr().Get()
            if prim.HasAPI(UsdPhysics.MassAPI)
            else None
        )
        if part.mass is None:
            assert mass is None
        else:
            assert mass == pytest.approx(part.mass.mass, rel=1e-6)
            assert UsdPhysics.RigidBodyAPI(prim).GetKinematicEnabledAttr().Get()
        if part.kind == "bp_module":
            sel = prim.GetVariantSets().GetVariantSet("connection").GetVariantSelection()
            assert sel == part.info["connection"]
    # the SM sits 4.55 m in front of the mirror surface
    sm_prim = stage.GetPrimAtPath("/Telescope/SecondaryMirror")
    sm = np.array(cache.GetLocalToWorldTransform(sm_prim)).T
    seg_z = TEL.segment_centers[:, 2].max()
    assert sm[2, 3] - seg_z == pytest.approx(4.55, abs=1e-9)


def test_module_mass_api_matches_data():
    for n in (3, 4):
        stage = Usd.Stage.Open(str(ASSETS / "modules" / f"pm_subassembly_{n}.usda"))
        m = UsdPhysics.MassAPI(stage.GetDefaultPrim())
        mp = T.subassembly_mass(n)
        assert m.GetMassAttr().Get() == pytest.approx(T.SUBASSEMBLY_MASS_TABLE[n]["total"])
        np.testing.assert_allclose(m.GetDiagonalInertiaAttr().Get(), mp.inertia, rtol=1e-6)
        R = T.quat_to_matrix(usd.from_gf_quat(m.GetPrincipalAxesAttr().Get()))
        np.testing.assert_allclose(R @ np.diag(mp.inertia) @ R.T, mp.inertia_tensor(), atol=1e-5)


def _designs_for_round_trip():
    ds = thesis_designs()
    out = dict(ds)
    out["tadah_pm_with_payload"] = ds["tadah_pm"].with_payload(57.69, (0.66, 3.0, 0.4))
    from warp_spacebot.design import RobotDesign

    out["six_joint"] = RobotDesign.from_form_factor(
        "27U", link_lengths=(0.0, 0.246, 0.158, 0.21, 0.151, 0.0)
    )
    return out


def test_robot_stage_physics_parse():
    stage = Usd.Stage.Open(str(ASSETS / "robots" / "tadah_inner_bp.usda"))
    parsed = UsdPhysics.UsdPhysicsLoadStageFromPrimRange(stage, ["/"])
    kinds = {str(k).split(".")[-1]: len(v[0]) for k, v in parsed.items()}
    assert kinds.get("Articulation") == 1
    assert kinds.get("RigidBody") == 6
    assert kinds.get("RevoluteJoint") == 5
    assert "FixedJoint" not in kinds  # free base
    j = UsdPhysics.RevoluteJoint(stage.GetPrimAtPath("/TadahInnerBp/Joints/joint1"))
    assert j.GetAxisAttr().Get() == "X"
    assert j.GetUpperLimitAttr().Get() == pytest.approx(170.0)


@pytest.mark.slow
def test_newton_round_trip(tmp_path):
    """Every exported robot loads in newton with the simulator's masses and inertias, and
    newton's mass matrix equals the Warp core's at random states."""
    newton = pytest.importorskip("newton")
    pytest.importorskip("newton_usd_schemas")
    import torch
    import warp as wp

    from warp_spacebot.sim import SpaceRobotSim

    rng = np.random.default_rng(7)
    paths = {n: ASSETS / "robots" / f"{n}.usda" for n in thesis_designs()}
    designs = _designs_for_round_trip()
    for name in ("tadah_pm_with_payload", "six_joint"):
        paths[name] = usd.write_robot_stage(tmp_path / f"{name}.usda", designs[name])
    worst = 0.0
    for name, path in paths.items():
        d = designs[name]
        b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
        b.add_usd(str(path), floating=True)
        assert b.body_count == d.num_bodies and b.joint_count == 1 + d.nm
        sim = SpaceRobotSim(d, dtype="float64")
        props = {k: v.numpy()[0] for k, v in sim.body_properties().items()}
        np.testing.assert_allclose(np.array(b.body_mass), props["mass"], rtol=1e-6)
        np.testing.assert_allclose(np.array(b.body_com), props["com"], atol=1e-6)
        for i in range(d.num_bodies):
            np.testing.assert_allclose(
                np.array(b.body_inertia[i]).reshape(3, 3),
                np.diag(props["inertia"][i]),
                rtol=1e-5,
                atol=1e-9,
            )
        from warp_spacebot.kernels.articulation import joint_axes

        axes = np.array(b.joint_axis)[-d.nm :]
        np.testing.assert_allclose(axes, np.eye(3)[list(joint_axes(d.nm))], atol=1e-7)
        lim = np.array(b.joint_limit_upper)[-d.nm :]
        np.testing.assert_allclose(lim, d.joint_limits, rtol=1e-6)
        model = b.finalize(device="cpu")
        nv = d.nv
        for _ in range(3):
            q = np.zeros(d.nq)
            q[:3] = rng.normal(size=3)
            qu = rng.normal(size=4)
            q[3:7] = qu / np.linalg.norm(qu)
            q[7:] = rng.uniform(-math.pi, math.pi, d.nm)
            D = sim.mass_matrix(torch.as_tensor(q[None])).numpy()[0]
            state = model.state()
            newton.eval_fk(
                model,
                wp.array(q.astype(np.float32), dtype=wp.float32),
                wp.zeros(model.joint_dof_count, dtype=wp.float32),
                state,
            )
            H = newton.eval_mass_matrix(model, state).numpy()[0].astype(np.float64)
            # newton's free joint takes a world-frame angular velocity, ours a body-frame
            # one: omega_w = R omega_b, so D_ours = T^T H T with T = diag(I, R, I)
            Tm = np.eye(nv)
            Tm[3:6, 3:6] = T.quat_to_matrix(q[3:7])
            Dn = Tm.T @ H @ Tm
            scale = np.sqrt(np.outer(np.diag(D), np.diag(D)))
            err = np.abs(Dn - D) / scale
            worst = max(worst, float(err.max()))
            # stated tolerance: newton works in float32; 1e-4 of sqrt(D_ii D_jj) per entry
            assert err.max() < 1e-4, (name, err.max())
    assert worst > 0.0  # a real comparison happened


def test_copy_stage_keeps_the_telescope_reference(tmp_path):
    import torch

    from warp_spacebot.sim import SpaceRobotSim

    design = thesis_designs()["tadah_inner_bp"]
    sim = SpaceRobotSim(design, dt=0.01, dtype="float64")
    q_traj, _ = sim.rollout(torch.zeros(4, 1, sim.nv, dtype=torch.float64))
    src = usd.write_rollout_stage(
        tmp_path / "a" / "b" / "r.usda", design, q_traj, 0.01, telescope=ASSETS / "telescope.usda"
    )
    dst = usd.copy_stage(src, tmp_path / "c" / "r.usda")
    assert "../" in dst.read_text() and str(tmp_path) not in dst.read_text()  # still relative
    stage = Usd.Stage.Open(str(dst))
    assert stage.GetPrimAtPath("/Rollout/Telescope/PrimaryMirror/pm00_0").IsValid()
    assert stage.GetEndTimeCode() == 4 and usd.validate_stage(stage) == []
    with pytest.raises(ValueError, match="cannot be opened"):
        usd.copy_stage(tmp_path / "missing.usda", tmp_path / "x.usda")


def test_rollout_stage(tmp_path):
    import torch

    from warp_spacebot.sim import SpaceRobotSim

    ds = thesis_designs()
    designs = [ds["tadah_inner_bp"], ds["orchid_outer_bp"].with_payload(13.2, (2.0, 0.4, 0.4))]
    sim = SpaceRobotSim(designs, dt=0.01, dtype="float64")
    rng = np.random.default_rng(3)
    tau = torch.as_tensor(rng.normal(scale=0.2, size=(20, 2, sim.nv)))
    q_traj, _ = sim.rollout(tau)
    place = np.array([1.0, 2.0, -4.0, 0.0, 0.0, math.sin(0.3), math.cos(0.3)])
    path = usd.write_rollout_stage(
        tmp_path / "r.usda",
        designs,
        q_traj,
        0.01,
        env_ids=[1],
        telescope=ASSETS / "telescope.usda",
        placement=place,
    )
    stage = Usd.Stage.Open(str(path))
    assert stage.GetTimeCodesPerSecond() == pytest.approx(100.0)
    assert stage.GetStartTimeCode() == 0 and stage.GetEndTimeCode() == 20
    assert stage.GetPrimAtPath("/Rollout/Telescope/PrimaryMirror/pm00_0").IsValid()
    assert not stage.GetPrimAtPath("/Rollout/Robots/env_0000").IsValid()
    assert stage.GetPrimAtPath("/Rollout/Robots/env_0001/Link5/Payload").IsValid()
    assert usd.validate_stage(stage) == []
    poses = sim.body_poses(q_traj[13]).numpy()[1]
    R = T.quat_to_matrix(place[3:])
    cache = UsdGeom.XformCache(Usd.TimeCode(13))
    for b, name in enumerate(["Base"] + [f"Link{i}" for i in range(1, 6)]):
        M = np.array(
            cache.GetLocalToWorldTransform(stage.GetPrimAtPath(f"/Rollout/Robots/env_0001/{name}"))
        ).T
        np.testing.assert_allclose(M[:3, 3], R @ poses[b, :3] + place[:3], atol=1e-6)
        np.testing.assert_allclose(M[:3, :3], R @ T.quat_to_matrix(poses[b, 3:]), atol=1e-6)
    # bad input
    for kw, word in ((dict(env_ids=[5]), "env id 5"), (dict(dt=0.0), "dt=0.0")):
        args = dict(designs=designs, q_traj=q_traj, dt=0.01, telescope=None)
        args.update(kw)
        with pytest.raises(ValueError, match=word):
            usd.write_rollout_stage(tmp_path / "bad.usda", **args)
    with pytest.raises(ValueError, match="expected"):
        usd.write_rollout_stage(tmp_path / "bad.usda", designs, q_traj[0], 0.01, telescope=None)
    with pytest.raises(ValueError):  # found after the stage file was opened
        usd.write_rollout_stage(
            tmp_path / "bad.usda", designs, q_traj[:, :, :3], 0.01, telescope=None
        )
    assert not (tmp_path / "bad.usda").exists()
    assert not list(tmp_path.glob(".bad.*")), "a failed rollout left its temporary file"
    assert not usd.stage._LIVE, "a rollout's stage file stays referenced after the call"


def test_failed_export_leaves_no_file(tmp_path, monkeypatch):
    # patched where they are looked up: the stage file validates, the robot stage draws
    monkeypatch.setattr(usd.stage, "validate_stage", lambda stage: ["fake: broken"])
    with pytest.raises(RuntimeError, match="fails USD validation"):
        usd.write_robot_stage(tmp_path / "robot.usda", thesis_designs()["tadah_pm"])
    monkeypatch.undo()

    def boom(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(usd.robots, "_robot_visuals", boom)
    with pytest.raises(RuntimeError, match="boom"):
        usd.write_robot_stage(tmp_path / "robot.usda", thesis_designs()["tadah_pm"])
    assert list(tmp_path.iterdir()) == []


def test_render_and_cli(tmp_path):
    import matplotlib.image as mpimg

    assert (
        cli_main(
            [
                "usd",
                "robot",
                "--thesis",
                "orchid_pm",
                "--payload",
                "bp_module",
                "-o",
                str(tmp_path / "robot.usda"),
            ]
        )
        == 0
    )
    assert cli_main(["usd", "robot", "--thesis", "nope", "-o", str(tmp_path / "x.usda")]) == 2
    assert (
        cli_main(
            [
                "usd",
                "rollout",
                "--robot",
                "tadah_inner_bp",
                "--robot",
                "tadah_pm",
                "--task",
                "grasp",
                "--duration",
                "0.2",
                "--telescope",
                str(ASSETS / "telescope.usda"),
                "-o",
                str(tmp_path / "roll.usda"),
            ]
        )
        == 0
    )
    assert cli_main(["usd", "rollout", "--task", "dance", "-o", str(tmp_path / "y.usda")]) == 2
    assert not (tmp_path / "x.usda").exists() and not (tmp_path / "y.usda").exists()
    for stage in (
        ASSETS / "modules" / "pm_subassembly_4.usda",
        tmp_path / "robot.usda",
        tmp_path / "roll.usda",
    ):
        png = tmp_path / f"{stage.stem}.png"
        assert cli_main(["usd", "render", str(stage), "-o", str(png), "--frames", "3"]) == 0
        img = mpimg.imread(png)
        assert img.shape[0] > 100 and img[..., :3].std() > 0.02  # not blank
    # the payload is part of the exported robot's last body
    st = Usd.Stage.Open(str(tmp_path / "robot.usda"))
    last = UsdPhysics.MassAPI(st.GetPrimAtPath("/OrchidPm/Link5")).GetMassAttr().Get()
    assert last > 13.2


def test_simulated_reference_tracks_table_3_3():
    from warp_spacebot.usd.reference import simulate_reference

    ds = thesis_designs()
    q, ref = simulate_reference([ds["tadah_inner_bp"], ds["orchid_pm"]], "grasp", 1.0, 0.01)
    assert q.shape == (101, 2, 12)
    err = np.abs(q - ref.q[:, None]).max()
    assert err < 2e-2  # open-loop computed torque, RK4 with torques held per step
    assert np.abs(ref.q[-1] - ref.q[0]).max() > 1.0  # the motion is large
