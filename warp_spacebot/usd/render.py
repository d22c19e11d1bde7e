"""Reading stages back: world transforms of every prim (:func:`world_transforms`) and
quick matplotlib pictures (:func:`render_stage`: two views, or a strip of rollout frames,
written as PNG).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from warp_spacebot.io import atomic_path


def world_transforms(stage, time=None) -> dict[str, np.ndarray]:
    """World 4x4 matrices (column-vector convention) of every xformable prim, instance
    proxies included, keyed by prim path, at ``time`` (a time code; None: the default)."""
    if not isinstance(stage, Usd.Stage):
        stage = Usd.Stage.Open(str(stage))
    cache = UsdGeom.XformCache(Usd.TimeCode.Default() if time is None else time)
    out = {}
    for prim in stage.Traverse(Usd.TraverseInstanceProxies()):
        if prim.IsA(UsdGeom.Xformable):
            out[str(prim.GetPath())] = np.array(cache.GetLocalToWorldTransform(prim)).T
    return out


def _gprim_polygons(prim, M: np.ndarray) -> list[tuple[np.ndarray, tuple]]:
    """World-space polygons (K, 3) with colours approximating a gprim."""

    def color():
        c = UsdGeom.Gprim(prim).GetDisplayColorAttr().Get()
        return tuple(c[0]) if c else (0.6, 0.6, 0.6)

    def tf(p):
        p = np.asarray(p, dtype=np.float64)
        return p @ M[:3, :3].T + M[:3, 3]

    polys = []
    if prim.IsA(UsdGeom.Cube):
        s = 0.5 * UsdGeom.Cube(prim).GetSizeAttr().Get()
        c = np.array([[x, y, z] for x in (-s, s) for y in (-s, s) for z in (-s, s)])
        faces = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
        w = tf(c)
        polys += [(w[list(f)], color()) for f in faces]
    elif prim.IsA(UsdGeom.Cylinder):
        cyl = UsdGeom.Cylinder(prim)
        r, h, ax = cyl.GetRadiusAttr().Get(), cyl.GetHeightAttr().Get(), cyl.GetAxisAttr().Get()
        a = np.linspace(0, 2 * np.pi, 17)[:-1]
        ring = np.column_stack([r * np.cos(a), r * np.sin(a)])
        perm = {"X": (2, 0, 1), "Y": (1, 2, 0), "Z": (0, 1, 2)}[ax]
        for z in (-h / 2, h / 2):
            loc = np.column_stack([ring, np.full(len(a), z)])[:, perm]
            polys.append((tf(loc), color()))
        # a long cylinder also as a side quad through its axis, so struts show up
        for d in ((1, 0), (0, 1)):
            q = np.array(
                [
                    [d[0] * r, d[1] * r, -h / 2],
                    [d[0] * r, d[1] * r, h / 2],
                    [-d[0] * r, -d[1] * r, h / 2],
                    [-d[0] * r, -d[1] * r, -h / 2],
                ]
            )
            polys.append((tf(q[:, perm]), color()))
    elif prim.IsA(UsdGeom.Mesh):
        mesh = UsdGeom.Mesh(prim)
        pts = tf(np.asarray(mesh.GetPointsAttr().Get()))
        counts, idx = mesh.GetFaceVertexCountsAttr().Get(), mesh.GetFaceVertexIndicesAttr().Get()
        k = 0
        for n in counts:
            polys.append((pts[list(idx[k : k + n])], color()))
            k += n
    elif prim.IsA(UsdGeom.BasisCurves):
        crv = UsdGeom.BasisCurves(prim)
        pts = tf(np.asarray(crv.GetPointsAttr().Get()))
        k = 0
        for n in crv.GetCurveVertexCountsAttr().Get():
            polys.append((pts[k : k + n], color()))
            k += n
    return polys


def _stage_polygons(stage, time) -> list[tuple[np.ndarray, tuple]]:
    cache = UsdGeom.XformCache(time)
    polys = []
    for prim in stage.Traverse(Usd.TraverseInstanceProxies()):
        if prim.IsA(UsdGeom.PointInstancer):
            pi = UsdGeom.PointInstancer(prim)
            mats = pi.ComputeInstanceTransformsAtTime(time, time)
            protos = pi.GetPrototypesRel().GetTargets()
            idx = pi.GetProtoIndicesAttr().Get(time)
            M_pi = np.array(cache.GetLocalToWorldTransform(prim)).T
            for m, k in zip(mats, idx):
                proto = stage.GetPrimAtPath(protos[k])
                M = M_pi @ np.array(m).T
                for sub in Usd.PrimRange(proto, Usd.TraverseInstanceProxies()):
                    if sub.IsA(UsdGeom.Gprim):
                        Ml = (
                            M @ np.array(cache.ComputeRelativeTransform(sub, proto)[0]).T
                            if sub != proto
                            else M
                        )
                        polys += _gprim_polygons(sub, Ml)
            continue
        if not prim.IsA(UsdGeom.Gprim):
            continue
        if any(a.IsA(UsdGeom.PointInstancer) for a in _ancestors(prim)):
            continue  # prototypes are drawn through their instancer
        M = np.array(cache.GetLocalToWorldTransform(prim)).T
        polys += _gprim_polygons(prim, M)
    return polys


def _ancestors(prim):
    p = prim.GetParent()
    while p and p.GetPath() != Sdf.Path.absoluteRootPath:
        yield p
        p = p.GetParent()


def _draw(ax, polys, view: str, title: str) -> None:
    from matplotlib.collections import PolyCollection

    axes = {"front": (0, 1, 2), "side": (0, 2, 1), "top": (0, 1, 2)}[view]
    u, v, depth = axes
    sign = -1.0 if view == "side" else 1.0  # side view looks along +y (depth = -y)
    order = sorted(range(len(polys)), key=lambda i: sign * polys[i][0][:, depth].mean())
    # struts (2-point polylines) become degenerate polygons so one depth-sorted collection
    # draws faces and struts in the right order
    faces, fcol, ecol, lw = [], [], [], []
    for i in order:
        pts, col = polys[i]
        uv = pts[:, [u, v]]
        if len(pts) == 2:
            faces.append(np.vstack([uv, uv[::-1]]))
            fcol.append(col)
            ecol.append(col)
            lw.append(1.0)
        else:
            faces.append(uv)
            fcol.append(col)
            ecol.append((0.0, 0.0, 0.0))
            lw.append(0.2)
    if faces:
        ax.add_collection(PolyCollection(faces, facecolors=fcol, edgecolors=ecol, linewidths=lw))
    allp = np.concatenate([p[0][:, [u, v]] for p in polys]) if polys else np.zeros((1, 2))
    lo, hi = allp.min(0), allp.max(0)
    pad = 0.05 * max(float((hi - lo).max()), 0.1)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("xyz"[u] + " [m]")
    ax.set_ylabel("xyz"[v] + " [m]")
    ax.set_title(title, fontsize=9)


def render_stage(stage_path, png_path, frames: int = 6, dpi: int = 110) -> Path:
    """A quick matplotlib picture of any stage this package writes.

    Telescope and module stages: front (looking down the optical axis) and side views; robot
    stages: the zero pose from the side and from above; rollouts: a strip of ``frames``
    frames (side view of the robots, with the telescope as context in the first panel).

    Args:
        stage_path: A ``.usda`` written by this module.
        png_path: Output PNG (written atomically).
        frames: Number of frames in a rollout strip (>= 1).
        dpi: Resolution.

    Raises:
        ValueError: The stage cannot be opened or has nothing to draw.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stage = Usd.Stage.Open(str(stage_path))
    if stage is None:
        raise ValueError(f"stage {stage_path!r} cannot be opened")
    root = stage.GetDefaultPrim()
    kind_attr = root.GetAttribute("spacebot:stageKind") if root else None
    kind = kind_attr.Get() if kind_attr and kind_attr.HasValue() else "module"
    if frames < 1:
        raise ValueError(f"frames={frames!r} is not allowed: it must be >= 1")
    if kind == "rollout":
        t0, t1 = stage.GetStartTimeCode(), stage.GetEndTimeCode()
        times = np.linspace(t0, t1, frames) if frames > 1 else [t0]
        robots = stage.GetPrimAtPath("/Rollout/Robots")
        n = len(times)
        fig, axs = plt.subplots(2, n + 1, figsize=(3.0 * (n + 1), 5.6), squeeze=False)
        polys = _stage_polygons(stage, Usd.TimeCode(float(times[0])))
        _draw(axs[0, 0], polys, "side", "scene (side), t = 0")
        _draw(axs[1, 0], polys, "front", "scene (front), t = 0")
        for k, t in enumerate(times):
            tc = Usd.TimeCode(float(t))
            cache = UsdGeom.XformCache(tc)
            rp = []
            for prim in Usd.PrimRange(robots):
                if prim.IsA(UsdGeom.Gprim):
                    rp += _gprim_polygons(prim, np.array(cache.GetLocalToWorldTransform(prim)).T)
            sec = (float(t) - t0) / stage.GetTimeCodesPerSecond()
            _draw(axs[0, k + 1], rp, "side", f"robots x-z, t = {sec:.2f} s")
            _draw(axs[1, k + 1], rp, "top", f"robots x-y, t = {sec:.2f} s")
    else:
        polys = _stage_polygons(stage, Usd.TimeCode.Default())
        if not polys:
            raise ValueError(f"stage {stage_path!r} has no geometry to draw")
        views = (
            (("side", "side (x-z)"), ("top", "top (x-y)"))
            if kind == "robot"
            else (("front", "front (x-y, along -z)"), ("side", "side (x-z)"))
        )
        fig, axs = plt.subplots(1, 2, figsize=(10, 5))
        for ax, (view, title) in zip(axs, views):
            _draw(ax, polys, view, f"{root.GetName()}: {title}")
    fig.tight_layout()
    png_path = Path(png_path)
    try:
        with atomic_path(png_path) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return png_path
