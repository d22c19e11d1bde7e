"""Route planning around the telescope for the sub-mission oracle.

:func:`plan_route` finds way points of the robot's centre of mass from its start to its
target that keep the rigid zero-pose robot clear of the obstacles (the env's own collision
test, :meth:`~warp_spacebot.envs.space_robot.SpaceRobotEnv.collides`), on a lattice with a
start-attitude and a goal-attitude layer (:func:`plan_lattice_route`).
"""

from __future__ import annotations

import heapq

import numpy as np

from warp_spacebot.missions.parts import quat_to_matrix

__all__ = ["plan_route", "plan_lattice_route"]


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    from warp_spacebot.envs.space_robot.task import rotation_between

    return rotation_between(a / np.linalg.norm(a), b / np.linalg.norm(b))


def _slerp(r0: np.ndarray, r1: np.ndarray, f: float) -> np.ndarray:
    """Rotation a fraction ``f`` of the way from ``r0`` to ``r1`` (about their relative axis)."""
    rel = r0.T @ r1
    angle = float(np.arccos(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0)))
    if angle < 1e-9:
        return r0
    w = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    if np.linalg.norm(w) < 1e-9:  # a half turn: the axis from the symmetric part
        vals, vecs = np.linalg.eigh(rel + np.eye(3))
        w = vecs[:, -1]
    k = w / np.linalg.norm(w)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    a = f * angle
    return r0 @ (np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * (K @ K))


def plan_route(
    env,
    start: np.ndarray,
    target: np.ndarray,
    com: np.ndarray,
    *attitude,
    margins: tuple[float, ...] = (2.5, 6.0, 11.0),
    max_nodes: int = 2500,
    clearance: float = 0.2,
    **options,
) -> list[tuple[np.ndarray, bool]]:
    """:func:`plan_lattice_route` in growing boxes (``margins`` [m], the lattice step grown
    so that a box holds at most ``max_nodes``), first with ``clearance`` on every leg, then
    with 5 cm on the first and last (a payload just off its port sits closer than that to its
    satellite): the first route found (the PM sub-assembly's way from its satellite onto the
    back plane goes round the outer BP ring). ``attitude`` (``ee_pose, axis, goal_axis,
    attached``) and ``options`` (``goal_rot``, ``design``, ``payload_pose``: where the end
    effector holds the payload) go to :func:`plan_lattice_route` as they are."""
    for margin in margins:
        lo = np.minimum(com, target) - margin
        hi = np.maximum(com, target) + margin
        spacing = max(0.75, float(np.prod(hi - lo) / max_nodes) ** (1.0 / 3.0))
        for end_clearance in (clearance, 0.05):
            route = plan_lattice_route(
                env,
                start,
                target,
                com,
                *attitude,
                spacing=spacing,
                margin=margin,
                clearance=clearance,
                end_clearance=end_clearance,
                **options,
            )
            if route is not None:
                return route
    return []


def plan_lattice_route(
    env,
    start: np.ndarray,
    target: np.ndarray,
    com: np.ndarray,
    ee_pose: np.ndarray,
    axis: np.ndarray,
    goal_axis: np.ndarray,
    attached: bool,
    *,
    spacing: float = 0.75,
    margin: float = 2.5,
    clearance: float = 0.2,
    end_clearance: float | None = None,
    goal_rot: np.ndarray | None = None,
    design=None,
    payload_pose=None,
) -> list[tuple[np.ndarray, bool]] | None:
    """Way points of the robot's centre of mass from now to where the moving element is on
    ``target`` in the goal attitude, around the obstacles, each with whether the robot may
    turn on the way to it; ``[]`` when the straight way is clear in both attitudes.

    The robot is a rigid zero-pose body (:meth:`SpaceRobotEnv.collides`) placed by its
    centre of mass in one of two attitudes: its start attitude, and its goal attitude
    (``goal_rot``, or the start one turned to put ``axis`` on ``goal_axis``). A lattice of
    ``spacing`` over the box of the start and goal centres grown by ``margin`` has two
    layers, one per attitude;
    the robot first moves in its start attitude to a node where it can turn in place (free
    at 0, 1/4, 1/2, 3/4 and all of the turn: a half turn with a 2 m module next to the
    satellite would sweep it through the satellite), turns about its centre of mass there,
    and goes on in the goal attitude. A node is free if the robot is at least ``clearance``
    from every obstacle there, an edge if it is at a quarter, half and three quarters of
    the way (``end_clearance`` on the first and the last leg); Dijkstra, then every way
    point that a straight line (of the same layer) can skip is dropped.

    Args:
        env: The :class:`~warp_spacebot.envs.space_robot.SpaceRobotEnv`.
        start, target: (3,) moving element now, and its target [m].
        com: (3,) the robot's centre of mass now [m].
        ee_pose: (7,) end-effector pose now (position, quaternion xyzw).
        axis, goal_axis: (3,) the moving element's axis now, and where it must point.
        attached: The payload is carried.
        spacing: Lattice step [m].
        margin: Lattice box beyond the start and goal centres [m].
        clearance: Distance the planned robot keeps from the obstacles [m] (room for the
            controller's tracking error).
        end_clearance: The same on the first and last leg (default ``clearance``).
        goal_rot: (3, 3) end-effector goal attitude (default: the start's turned by the
            smallest rotation that puts ``axis`` on ``goal_axis``).
        design: The robot's ``(D,)`` design row (:meth:`SpaceRobotEnv.collides`; default
            the env config's nominal robot).
        payload_pose: ``(7,)`` where the end effector holds the payload
            (:meth:`SpaceRobotEnv.collides`, e.g. ``env.payload_pose[i]``; default the
            nominal grasp).

    Returns:
        ``[(centre of mass (3,), may_turn), ...]`` without the start, ending before the goal;
        ``[]`` for the straight way, ``None`` when the box holds no route.
    """
    r0 = quat_to_matrix(ee_pose[3:])
    rg = _rotation_between(axis, goal_axis) @ r0 if goal_rot is None else np.asarray(goal_rot)
    offset = r0.T @ (start - com)  # moving element from the centre of mass, ee frame
    c0, cg = np.asarray(com, float), target - rg @ offset

    def free(centres: np.ndarray, rots: list[np.ndarray], clear_m: float = clearance) -> np.ndarray:
        c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
        m = len(c)
        if m == 0:
            return np.ones(0, dtype=bool)
        pts = np.concatenate([c + (r @ offset) for r in rots])
        rr = np.concatenate([np.repeat(r[None], m, 0) for r in rots])
        hit = env.collides(pts, rr, attached, clear_m, design, payload_pose)
        hit = hit.numpy().reshape(len(rots), m)
        return ~hit.any(0)

    turn = [_slerp(r0, rg, f) for f in (0.0, 0.25, 0.5, 0.75, 1.0)]

    def clear(a: np.ndarray, b: np.ndarray, rots: list[np.ndarray], samples: int = 10) -> bool:
        f = np.linspace(0.0, 1.0, samples + 1)[1:, None]
        return bool(free(a + f * (b - a), rots).all())

    # the straight way: the clearance away from its ends, none within 0.5 m of them
    f = np.linspace(0.0, 1.0, 21)[1:, None]
    line = c0 + f * (cg - c0)
    at_ends = (np.linalg.norm(line - c0, axis=1) < 0.5) | (np.linalg.norm(line - cg, axis=1) < 0.5)
    if free(line[~at_ends], [r0, rg]).all() and free(line[at_ends], [r0, rg], 0.0).all():
        return []
    lo = np.minimum(c0, cg) - margin
    hi = np.maximum(c0, cg) + margin
    axes = [np.arange(lo[k], hi[k] + 1e-9, spacing) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    f0, f1 = free(grid, [r0]), free(grid, [rg])
    keep = f0 | f1
    nodes = np.concatenate([grid[keep], c0[None], cg[None]])
    free0 = np.concatenate([f0[keep], [True, False]])
    free1 = np.concatenate([f1[keep], [False, True]])
    can_turn = np.zeros(len(nodes), dtype=bool)
    both = np.nonzero(free0 & free1)[0]
    can_turn[both] = free(nodes[both], turn)
    s_id, t_id = len(nodes) - 2, len(nodes) - 1
    dist = np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=-1)
    reach = np.full(len(nodes), spacing * 1.75)
    reach[[s_id, t_id]] = 2.0 * spacing
    near = (dist < np.maximum(reach[:, None], reach[None, :])) & (dist > 0)
    ii, jj = np.nonzero(np.triu(near))
    m0 = np.ones(len(ii), dtype=bool)
    m1 = np.ones(len(ii), dtype=bool)
    # the first and last legs may be tighter (the payload leaves its port, the moving
    # element arrives at its stand-off)
    ends = np.isin(ii, [s_id, t_id]) | np.isin(jj, [s_id, t_id])
    end_clearance = clearance if end_clearance is None else end_clearance
    for f in (0.25, 0.5, 0.75):
        mids = nodes[ii] + f * (nodes[jj] - nodes[ii])
        for sel, clr in ((~ends, clearance), (ends, end_clearance)):
            if sel.any():
                m0[sel] &= free(mids[sel], [r0], clr)
                m1[sel] &= free(mids[sel], [rg], clr)
    # graph states: (node, layer); layer 0 holds the start attitude, layer 1 the goal one
    adj: dict[tuple[int, int], list[tuple[tuple[int, int], float]]] = {}

    def link(a, b, w):
        adj.setdefault(a, []).append((b, w))
        adj.setdefault(b, []).append((a, w))

    for a, b, g0, g1 in zip(ii.tolist(), jj.tolist(), m0.tolist(), m1.tolist(), strict=True):
        w = float(dist[a, b])
        if g0 and free0[a] and free0[b]:
            link((a, 0), (b, 0), w)
        if g1 and free1[a] and free1[b]:
            link((a, 1), (b, 1), w)
    for k in np.nonzero(can_turn)[0].tolist():
        adj.setdefault((k, 0), []).append(((k, 1), 0.0))  # turn here
    source, goal = (s_id, 0), (t_id, 1)
    best = {source: 0.0}
    prev: dict[tuple[int, int], tuple[int, int]] = {}
    heap = [(0.0, source)]
    while heap:
        d, k = heapq.heappop(heap)
        if k == goal:
            break
        if d > best.get(k, np.inf):
            continue
        for nb, w in adj.get(k, []):
            nd = d + w
            if nd < best.get(nb, np.inf):
                best[nb], prev[nb] = nd, k
                heapq.heappush(heap, (nd, nb))
    if goal not in prev:
        return None
    path = [goal]
    while path[-1] != source:
        path.append(prev[path[-1]])
    states = list(reversed(path))
    # a point's layer is the attitude the robot flies to it in; the turn node comes once,
    # in layer 0 (reached without turning), and the next leg turns first
    pts: list[tuple[np.ndarray, int]] = []
    for k, (n, layer) in enumerate(states):
        if k + 1 < len(states) and states[k + 1][0] == n:
            continue  # the turn: keep the node once, with the layer it was reached in
        if k > 0 and states[k - 1][0] == n:
            pts.append((nodes[n], 0))  # the turn node
            continue
        pts.append((nodes[n], layer))
    rots = {0: [r0], 1: [rg]}
    out, k = [], 0
    while k < len(pts) - 1:
        j = len(pts) - 1
        while j > k + 1 and not (
            all(pts[q][1] == pts[k + 1][1] for q in range(k + 1, j + 1))
            and clear(pts[k][0], pts[j][0], rots[pts[j][1]])
        ):
            j -= 1
        out.append(pts[j])
        k = j
    return [(np.asarray(p, dtype=np.float64), bool(layer)) for p, layer in out[:-1]]
