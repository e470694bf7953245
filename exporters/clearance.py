"""Clearance between a parent's collision hulls and the moving parts they would block.

Coarse CoACD hulls of a cabinet body fill the space of its door or drawer. In the MJCF the pair
is excluded from contact, but a URDF cannot exclude contacts, MuJoCo collides a world-welded
parent with its children, and PyBullet with self-collision does too: the door cannot close.

For every movable joint, the hulls of the links welded to the parent are carved by boxes
(grown by ``clearance``) whose union holds the moving subtree over the joint's range and at
q = 0. A slide gets one box with an edge along the slide axis, as long as the whole sweep: the
moving part's tightest box may be tilted from the axis (a fitted drawer box is rarely exact),
and copies of a tilted box placed along the slide leave wedges of the sweep uncovered. A hinge
gets one box per angle interval (see ``_sweep_boxes``). Carving one
convex hull A by a box B keeps the pieces A ∩ {outside face f of B} for the six faces f of B:
each is convex and their union is A minus B exactly. Hulls that do not meet a box are kept as
they are; tiny pieces are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from exporters.collision import CollisionConfig, CollisionReport, cap_vertices, decompose_links
from structuregs.geometry import axis_angle_matrix, pose
from structuregs.safety import slow_progress

# Pieces smaller than this fraction of the link's hull volume are dropped (slivers).
MIN_PIECE_FRACTION = 1e-4
# When one piece of a carved hull keeps this fraction of its volume, only that piece is kept.
KEEP_ONE_FRACTION = 0.9


@dataclass
class Box:
    center: np.ndarray  # [3] world
    axes: np.ndarray  # [3, 3] columns, world
    half: np.ndarray  # [3]

    def moved(self, T: np.ndarray) -> Box:
        return Box(T[:3, :3] @ self.center + T[:3, 3], T[:3, :3] @ self.axes, self.half)


@dataclass
class ClearanceReport:
    carved: dict[str, tuple[int, int]] = field(default_factory=dict)  # link: (before, after)
    notes: list[str] = field(default_factory=list)


def _obb(points: np.ndarray) -> Box:
    to_origin, extents = trimesh.bounds.oriented_bounds(points)
    inv = np.linalg.inv(to_origin)
    return Box(inv[:3, 3].copy(), inv[:3, :3].copy(), 0.5 * np.asarray(extents, float))


def _separated(v: np.ndarray, normals: np.ndarray, box: Box, gap: float) -> bool:
    """SAT on the box axes and the hull's face normals (conservative: may miss separation)."""
    half = box.half + gap
    for n in np.vstack([box.axes.T, normals]):
        proj = v @ n
        c = box.center @ n
        r = float(np.abs(box.axes.T @ n) @ half)
        if proj.min() >= c + r or proj.max() <= c - r:
            return True
    return False


def _clip(hull: trimesh.Trimesh, n: np.ndarray, d: float) -> trimesh.Trimesh | None:
    """hull ∩ {x : n . x >= d} (convex)."""
    v = np.asarray(hull.vertices, float)
    s = v @ n - d
    if s.max() <= 0:
        return None
    if s.min() >= 0:
        return hull
    e = hull.edges_unique
    s0, s1 = s[e[:, 0]], s[e[:, 1]]
    cross = (s0 > 0) != (s1 > 0)
    t = s0[cross] / (s0[cross] - s1[cross])
    a, b = v[e[cross, 0]], v[e[cross, 1]]
    pts = np.vstack([v[s >= 0], a + t[:, None] * (b - a)])
    if len(pts) < 4:
        return None
    try:
        out = trimesh.convex.convex_hull(pts)
    except Exception:
        return None
    return out if out.volume > 0 else None


def carve(hull: trimesh.Trimesh, box: Box, gap: float) -> list[trimesh.Trimesh]:
    """Convex pieces covering ``hull`` minus ``box`` grown by ``gap``."""
    if _separated(np.asarray(hull.vertices), np.asarray(hull.face_normals), box, gap):
        return [hull]
    pieces = []
    for i in range(3):
        axis = box.axes[:, i]
        for sign in (1.0, -1.0):
            n = sign * axis
            piece = _clip(hull, n, float(n @ box.center) + box.half[i] + gap)
            if piece is not None:
                pieces.append(piece)
    # A box that only grazes the hull: one trimmed piece keeps almost all of it, and the other
    # (heavily overlapping) pieces would only multiply the hull count.
    best = max(pieces, key=lambda h: h.volume, default=None)
    if best is not None and best.volume >= KEEP_ONE_FRACTION * hull.volume:
        return [best]
    return pieces


def _contains(outer: trimesh.Trimesh, pts: np.ndarray, tol: float = 1e-9) -> bool:
    n = np.asarray(outer.face_normals)
    d = np.einsum("ij,ij->i", n, np.asarray(outer.triangles_center))
    return bool(np.all(pts @ n.T <= d + tol))


def prune_contained(pieces: list[trimesh.Trimesh]) -> list[trimesh.Trimesh]:
    """Drop pieces that lie inside another piece (repeated carving makes many)."""
    kept: list[trimesh.Trimesh] = []
    for p in sorted(pieces, key=lambda h: -h.volume):
        v = np.asarray(p.vertices)
        if not any(_contains(k, v) for k in kept):
            kept.append(p)
    return kept


def _hulls_overlap(hulls_a, hull_b, Ta, Tb, gap: float) -> bool:
    """Whether any of ``hulls_a`` (frame Ta) comes within ``gap`` of ``hull_b`` (frame Tb),
    by SAT on both hulls' face normals (conservative: edge-edge axes are skipped)."""
    vb = np.asarray(hull_b.vertices) @ Tb[:3, :3].T + Tb[:3, 3]
    nb = np.asarray(hull_b.face_normals) @ Tb[:3, :3].T
    for ha in hulls_a:
        va = np.asarray(ha.vertices) @ Ta[:3, :3].T + Ta[:3, 3]
        na = np.asarray(ha.face_normals) @ Ta[:3, :3].T
        separated = False
        for n in np.vstack([na, nb]):
            pa, pb = va @ n, vb @ n
            if pa.min() >= pb.max() + gap or pb.min() >= pa.max() + gap:
                separated = True
                break
        if not separated:
            return True
    return False


def _hinge_motion(origin_world: np.ndarray, axis_local: np.ndarray, q: float) -> np.ndarray:
    """World transform turning the child subtree by q about the joint's axis line."""
    R0, p = origin_world[:3, :3], origin_world[:3, 3]
    a = R0 @ (axis_local / np.linalg.norm(axis_local))
    R = axis_angle_matrix(a, q)
    return pose(R, p - R @ p)


def _slide_box(points: np.ndarray, axis: np.ndarray, lower: float, upper: float) -> Box:
    """The box with an edge along ``axis`` (unit) that holds ``points`` moved by every
    q in [min(lower, 0), max(upper, 0)] along it: exactly their sweep's bounding box."""
    a = axis / np.linalg.norm(axis)
    u = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    T2, _ = trimesh.bounds.oriented_bounds_2D(points @ np.stack([u, v], 1))
    # T2 maps plane coordinates into the rectangle's frame: its rows are the rectangle's axes
    e1, e2 = T2[0, :2] @ np.stack([u, v]), T2[1, :2] @ np.stack([u, v])
    axes = np.stack([a, e1, e2], 1)
    local = points @ axes
    lo, hi = local.min(0), local.max(0)
    lo[0] += min(lower, 0.0)
    hi[0] += max(upper, 0.0)
    return Box(axes @ (0.5 * (lo + hi)), axes, 0.5 * (hi - lo))


def _sweep_boxes(
    lower: float,
    upper: float,
    box0: Box,
    origin_world: np.ndarray,
    axis_local: np.ndarray,
    chord: float,
    max_boxes: int = 64,
) -> list[Box]:
    """Boxes whose union covers the moving box's sweep about a hinge over [lower, upper] (and
    q = 0). Per interval [qa, qb], the box in the mid-angle frame that holds the corners at both
    ends, grown by the arc's sagitta, contains every point's arc over the interval."""
    a = origin_world[:3, :3] @ (axis_local / np.linalg.norm(axis_local))
    p = origin_world[:3, 3]
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    corners = box0.center + (signs * box0.half) @ box0.axes.T  # [8, 3]
    rel = corners - p
    radius = float(np.max(np.linalg.norm(rel - np.outer(rel @ a, a), axis=1)))
    step = 2.0 * np.arcsin(min(1.0, chord / max(2.0 * radius, 1e-9)))
    n = min(max(int(np.ceil((upper - lower) / max(step, 1e-9))), 1), max_boxes)
    edges = np.linspace(lower, upper, n + 1)
    boxes = []
    for qa, qb in zip(edges[:-1], edges[1:]):
        mid = _hinge_motion(origin_world, axis_local, 0.5 * (qa + qb))
        axes = mid[:3, :3] @ box0.axes
        pts = np.vstack(
            [
                corners @ _hinge_motion(origin_world, axis_local, q)[:3, :3].T
                + _hinge_motion(origin_world, axis_local, q)[:3, 3]
                for q in (qa, qb)
            ]
        )
        local = pts @ axes  # coordinates along the mid-frame box axes
        lo, hi = local.min(0), local.max(0)
        sagitta = radius * (1.0 - np.cos(0.5 * (qb - qa)))
        center = axes @ (0.5 * (lo + hi))
        boxes.append(Box(center, axes, 0.5 * (hi - lo) + sagitta))
    if not lower <= 0.0 <= upper:
        boxes.append(box0)  # the rest pose, outside the range
    return boxes


def carve_clearance(
    hulls: dict[str, list[trimesh.Trimesh]],
    joints: list,  # exporters.asset.Joint-like: name, type, parent, child, origin, axis, limits
    clearance: float = 0.002,
    sweep_chord: float = 0.02,
    max_hulls: int = 64,
) -> tuple[dict[str, list[trimesh.Trimesh]], ClearanceReport]:
    """Carve the hulls of each joint's parent side so its moving side clears them by
    ``clearance`` (m) over the joint range. ``hulls`` are in link frames; returns new hulls.

    A revolute sweep is covered by one box per angle interval; ``sweep_chord`` (m) bounds how
    far the box tip moves per interval (so how much more than the sweep is carved)."""
    report = ClearanceReport()
    children = {j.child for j in joints}
    links = set(hulls) | {j.parent for j in joints} | children
    roots = [n for n in links if n not in children]
    if len(roots) != 1 or clearance < 0:
        return hulls, report  # the asset's own validation reports a bad tree
    by_parent: dict[str, list] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    world = {roots[0]: np.eye(4)}
    stack = [roots[0]]
    while stack:
        name = stack.pop()
        for j in by_parent.get(name, []):
            if j.child in world:
                return hulls, report  # cycle: validation reports it
            world[j.child] = world[name] @ np.asarray(j.origin, float)
            stack.append(j.child)

    def subtree(name: str) -> list[str]:
        out, todo = [], [name]
        while todo:
            n = todo.pop()
            out.append(n)
            todo.extend(j.child for j in by_parent.get(n, []))
        return out

    parent_of = {j.child: j for j in joints}

    def weld_group(name: str) -> list[str]:
        top = name
        while top in parent_of and parent_of[top].type == "fixed":
            top = parent_of[top].parent
        group, todo = [], [top]
        while todo:
            n = todo.pop()
            group.append(n)
            todo.extend(j.child for j in by_parent.get(n, []) if j.type == "fixed")
        return group

    out = {k: list(v) for k, v in hulls.items()}
    before = {k: len(v) for k, v in hulls.items()}
    total_volume = {k: sum(h.volume for h in v) for k, v in hulls.items()}
    for j in slow_progress(joints, "clearance sweep, joints"):
        if j.type == "fixed" or j.limits is None:
            continue
        lower, upper = float(j.limits.lower), float(j.limits.upper)
        if not (np.isfinite(lower) and np.isfinite(upper) and lower < upper):
            continue  # continuous or invalid: validation reports invalid ones
        moving = [n for n in subtree(j.child) if out.get(n)]
        static = [n for n in weld_group(j.parent) if out.get(n)]
        if not moving or not static:
            continue
        pts = np.vstack(
            [
                np.asarray(h.vertices) @ world[n][:3, :3].T + world[n][:3, 3]
                for n in moving
                for h in out[n]
            ]
        )
        origin_world = world[j.child]
        axis = np.asarray(j.axis, float)
        if j.type == "prismatic":
            boxes = [_slide_box(pts, origin_world[:3, :3] @ axis, lower, upper)]
        else:
            box0 = _obb(pts)
            chord = max(2.0 * float(box0.half.min()), sweep_chord)
            boxes = _sweep_boxes(lower, upper, box0, origin_world, axis, chord)
        for box in boxes:
            for n in static:
                Tinv = np.linalg.inv(world[n])
                local = Box(
                    Tinv[:3, :3] @ box.center + Tinv[:3, 3], Tinv[:3, :3] @ box.axes, box.half
                )
                pieces = []
                for h in out[n]:
                    pieces.extend(carve(h, local, clearance))
                floor = MIN_PIECE_FRACTION * total_volume[n]
                out[n] = prune_contained([p for p in pieces if p.volume >= floor])
    # Other pairs of links that do not move together (siblings such as a door beside a drawer)
    # must not overlap at rest either: the larger link is carved around the other's hulls.
    group_of: dict[str, str] = {}
    for n in sorted(world):
        for m in weld_group(n):
            group_of.setdefault(m, n)
    names = sorted(n for n in out if out[n] and n in world)
    for ia, a in enumerate(names):
        for b in names[ia + 1 :]:
            if group_of[a] == group_of[b]:
                continue
            big, small = (a, b) if total_volume[a] >= total_volume[b] else (b, a)
            Tinv = np.linalg.inv(world[big])
            for h in out[small]:
                pts = np.asarray(h.vertices) @ world[small][:3, :3].T + world[small][:3, 3]
                box = _obb(pts)
                local = Box(
                    Tinv[:3, :3] @ box.center + Tinv[:3, 3], Tinv[:3, :3] @ box.axes, box.half
                )
                if all(
                    _separated(np.asarray(p.vertices), np.asarray(p.face_normals), local, clearance)
                    for p in out[big]
                ):
                    continue
                # only carve where the hulls themselves overlap, not just their boxes
                if not _hulls_overlap(out[big], h, world[big], world[small], clearance):
                    continue
                pieces = []
                for p in out[big]:
                    pieces.extend(carve(p, local, clearance))
                floor = MIN_PIECE_FRACTION * total_volume[big]
                out[big] = prune_contained([p for p in pieces if p.volume >= floor])
    for n in out:
        if len(out[n]) > max_hulls:
            out[n] = sorted(out[n], key=lambda h: -h.volume)[:max_hulls]
            report.notes.append(f"{n}: kept the {max_hulls} largest carved pieces")
        if not out[n] and hulls.get(n):
            out[n] = list(hulls[n])
            report.notes.append(f"{n}: carving removed every hull; kept the uncarved hulls")
        original = hulls.get(n, [])
        if len(out[n]) != len(original) or any(a is not b for a, b in zip(out[n], original)):
            report.carved[n] = (before.get(n, 0), len(out[n]))
        # stable order, independent of the carving order
        out[n].sort(key=lambda h: (*np.round(h.centroid, 9).tolist(), round(float(h.volume), 15)))
    return out, report


def collision_hulls(
    shapes: dict[str, trimesh.Trimesh],
    joints: list,  # as carve_clearance's
    cfg: CollisionConfig,
    carve_parents: bool = True,
) -> tuple[dict[str, list[trimesh.Trimesh]], CollisionReport, ClearanceReport | None]:
    """The convex hulls of each link's shape (link frame), carved by ``carve_clearance`` when
    ``cfg.clearance >= 0`` and ``carve_parents`` -> (hulls, decomposition report, carving
    report or None when not carved)."""
    hulls, report = decompose_links(shapes, cfg)
    carved = None
    if carve_parents and cfg.clearance >= 0:
        hulls, carved = carve_clearance(
            hulls, joints, cfg.clearance, cfg.clearance_chord, max_hulls=4 * cfg.max_convex_hull
        )
    # carving and the convex-hull fallback can exceed CoACD's vertex cap
    hulls = {k: [cap_vertices(h, cfg.max_ch_vertex) for h in v] for k, v in hulls.items()}
    return hulls, report, carved
