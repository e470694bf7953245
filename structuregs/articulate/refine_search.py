"""The steps of the joint refinement against depth (:mod:`structuregs.articulate.refine`): a
joint of fixed type as a small parameter vector, the moved points of a part, the truncated
distance score, and the searches that follow the ICP (Nelder-Mead on the score, a slide's travel
on a grid, the snap of a slide onto its flat front)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg
from scipy.optimize import minimize, minimize_scalar
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from structuregs.articulate.depth_clouds import DepthClouds
from structuregs.articulate.refine_types import RefineConfig
from structuregs.geometry import axis_angle_matrix
from structuregs.model.init_points import unexplained
from structuregs.model.types import OrientedBox, RigidMotion


def _tangent_basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


class _JointParams:
    """A joint of fixed type as a small parameter vector around a starting joint.

    revolute: [a, b, c, d, dq] -> axis = exp(a e1 + b e2) u0, pivot = p0 + c e1 + d e2,
    angle = q0 + dq. prismatic: [a, b, ds] -> axis as above, travel = s0 + ds."""

    def __init__(self, jtype: str, axis: np.ndarray, pivot: np.ndarray, amount: float) -> None:
        self.jtype = jtype
        self.u0 = np.asarray(axis, float) / np.linalg.norm(axis)
        self.p0 = np.asarray(pivot, float)
        self.q0 = float(amount)
        self.e1, self.e2 = _tangent_basis(self.u0)
        self.size = 5 if jtype == "revolute" else 3

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        u = Rotation.from_rotvec(x[0] * self.e1 + x[1] * self.e2).apply(self.u0)
        if self.jtype == "revolute":
            return u, self.p0 + x[2] * self.e1 + x[3] * self.e2, self.q0 + x[4]
        return u, self.p0, self.q0 + x[2]

    def motion(self, x: np.ndarray) -> RigidMotion:
        u, p, q = self.unpack(x)
        if self.jtype == "revolute":
            R = axis_angle_matrix(u, q)
            return RigidMotion(R, p - R @ p)
        return RigidMotion(np.eye(3), q * u)


def _inverse(m: RigidMotion) -> RigidMotion:
    return RigidMotion(m.R.T, -m.R.T @ m.t)


def _param_steps(start: _JointParams, voxel: float, extent: float) -> np.ndarray:
    """Per parameter of ``start``, the change that moves the part's points by about one voxel
    (an angle: a voxel at ``extent``, the part's half-diagonal; a position: a voxel)."""
    turn = voxel / max(extent, voxel)
    if start.jtype == "revolute":
        return np.array([turn, turn, voxel, voxel, turn])
    return np.array([turn, turn, voxel])


def _carried(
    start: _JointParams, x: np.ndarray, pairs: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]]
) -> np.ndarray:
    """[N, 3] the source points of the ICP's ``pairs`` (per direction: source points, their
    matches and the matches' normals; state 0's carried forward, state 1's backward) under
    ``x``."""
    m = start.motion(x)
    out = [(m if s == 0 else _inverse(m)).apply(p[0]) for s, p in enumerate(pairs)]
    return np.concatenate(out) if out else np.zeros((0, 3))


def _unobserved(
    start: _JointParams,
    x: np.ndarray,
    pairs: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
    voxel: float,
    extent: float,
    share: float,
    move: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """The directions of the parameters of ``start`` at ``x`` that the point-to-plane residual
    of ``pairs`` barely observes, and the share of each one's point motion that it sees.

    A direction v moves the matched points by J v (J: [N, 3, size], the points' Jacobian); the
    residual sees n . J v of it (n: the matches' normals). The share seen, |n . J v|^2 / |J v|^2,
    is lowest along the eigenvectors of the generalized problem A v = s B v (A = the
    point-to-plane normal equations, B = the point-to-point ones); the directions whose share is
    below ``share`` are returned, as rows [k, size] scaled to move the points by one voxel
    (RMS). A flat part's in-plane motion is one: a lid turned about a hinge that moved along the
    bisector of the lid's two planes slides within both of them, and only the lid's edges (a
    few per cent of its points) see it; ``voxel`` and ``extent`` (the part's half-diagonal)
    set the finite differences. The third value: the RMS point motion (m) of the parameter
    change ``move`` along those directions (0 without it)."""
    nrm = np.concatenate([p[2] for p in pairs]) if pairs else np.zeros((0, 3))
    if len(nrm) < start.size or share <= 0:
        return np.zeros((0, start.size)), np.zeros(0), 0.0
    steps = _param_steps(start, voxel, extent)
    n = len(nrm)
    J = np.empty((n, 3, start.size))
    for i in range(start.size):
        dx = np.zeros(start.size)
        dx[i] = 0.5 * steps[i]
        J[:, :, i] = (_carried(start, x + dx, pairs) - _carried(start, x - dx, pairs)) / steps[i]
    plane = np.einsum("nk,nki->ni", nrm, J)
    A = plane.T @ plane / n
    B = np.einsum("nki,nkj->ij", J, J) / n
    B += 1e-12 * np.trace(B) * np.eye(start.size)
    seen, V = scipy.linalg.eigh(A, B)  # V^T B V = I: unit RMS point motion (m) per column
    low = seen < share
    along = 0.0
    if move is not None and low.any():
        along = float(np.linalg.norm(V[:, low].T @ B @ np.asarray(move, float)))
    return (V[:, low] * voxel).T, seen[low], along


def _moved_points(
    clouds: DepthClouds, state: int, box: OrientedBox, pad: float, cfg: RefineConfig
) -> np.ndarray:
    """Points of ``state`` inside ``box`` that the other state's cloud does not explain."""
    pts = clouds.points[state]
    inside = pts[box.contains(pts, pad=pad)]
    if len(inside) == 0:
        return inside
    return inside[unexplained(inside, clouds.trees[1 - state], cfg.moved_voxels * clouds.voxel)]


def _moved_box(box: OrientedBox, m: RigidMotion) -> OrientedBox:
    return OrientedBox(
        center=m.apply(box.center[None])[0],
        rotation=m.R @ box.rotation,
        half_extents=np.asarray(box.half_extents, float),
    )


def _surface_distance(
    surface: tuple[np.ndarray, np.ndarray, cKDTree],
    query: np.ndarray,
    cap: float,
    radius: float,
    k: int = 4,
    facing: np.ndarray | None = None,
) -> np.ndarray:
    """[N] distance of each ``query`` point to the nearest of the discs of ``radius`` centred
    on ``surface``'s points (points, normals, tree) in their tangent planes, capped at ``cap``:
    the gap along the normal, plus what lies beyond the disc's rim in the plane. Among the
    ``k`` nearest surface points; with ``facing`` ([N, 3], the query points' oriented normals)
    only those whose normal faces the same side."""
    pts, nrm, tree = surface
    if len(query) == 0:
        return np.zeros(0)
    k = min(k, len(pts))
    d, idx = tree.query(query, k=k, distance_upper_bound=cap)
    d, idx = d.reshape(len(query), k), idx.reshape(len(query), k)
    near = np.isfinite(d)
    idx = np.where(near, idx, 0)
    if facing is not None:
        near &= np.einsum("ijk,ik->ij", nrm[idx], facing) > 0
    diff = query[:, None, :] - pts[idx]
    normal = np.einsum("ijk,ijk->ij", diff, nrm[idx])
    tangent = np.sqrt(np.maximum(np.einsum("ijk,ijk->ij", diff, diff) - normal**2, 0.0))
    dist = np.hypot(normal, np.maximum(tangent - radius, 0.0))
    return np.minimum(np.where(near, dist, cap).min(axis=1), cap)


def _score(
    clouds: DepthClouds,
    src: Sequence[np.ndarray],
    m: RigidMotion,
    cap: float,
    cfg: RefineConfig,
) -> tuple[float, float]:
    """Truncated mean distance (:func:`_surface_distance`) of the moved points carried by ``m``
    (forward for state 0's, backward for state 1's) to the other state's moved surface, and the
    share of them within ``cap``; points that the other state's cameras could not have seen
    (more than ``exposure_voxels`` behind its surfaces in every view) do not count."""
    dist = []
    tol = cfg.exposure_voxels * clouds.voxel
    radius = cfg.surfel_voxels * clouds.voxel
    for s, mm in ((0, m), (1, _inverse(m))):
        carried = mm.apply(src[s])
        shown = clouds.exposed(carried, 1 - s, tol)
        facing = clouds.normals_of(src[s][shown], s) @ mm.R.T if clouds.oriented else None
        surface = clouds.moved_surface(1 - s, cfg.moved_voxels)
        dist.append(_surface_distance(surface, carried[shown], cap, radius, facing=facing))
    d = np.concatenate(dist)
    if len(d) == 0:
        return math.inf, 0.0
    return float(np.mean(d)), float(np.mean(d < cap))


def _polish(
    clouds: DepthClouds,
    src: Sequence[np.ndarray],
    start: _JointParams,
    x: np.ndarray,
    steps: np.ndarray,
    cap: float,
    cfg: RefineConfig,
    seed: int = 0,
) -> np.ndarray:
    """``x`` moved by a Nelder-Mead search that lowers the truncated mean distance of the
    moved points (at most 4000 per state) to the other state's moved surface, with the points'
    visibility fixed at ``x``. ``steps``: the initial simplex's size per parameter."""
    rng = np.random.default_rng(seed)
    m = start.motion(x)
    tol = cfg.exposure_voxels * clouds.voxel
    radius = cfg.surfel_voxels * clouds.voxel
    pts, normals, surfaces = [], [], []
    for s, mm in ((0, m), (1, _inverse(m))):
        p = src[s][clouds.exposed(mm.apply(src[s]), 1 - s, tol)]
        if len(p) > 4000:
            p = p[rng.choice(len(p), 4000, replace=False)]
        pts.append(p)
        normals.append(clouds.normals_of(p, s) if clouds.oriented else None)
        surfaces.append(clouds.moved_surface(1 - s, cfg.moved_voxels))
    if min(len(p) for p in pts) < 3:
        return x

    def score(xv: np.ndarray) -> float:
        dist = []
        for s, mm in ((0, start.motion(xv)), (1, _inverse(start.motion(xv)))):
            n = normals[s]
            facing = None if n is None else n @ mm.R.T
            dist.append(
                _surface_distance(surfaces[s], mm.apply(pts[s]), cap, radius, facing=facing)
            )
        return float(np.mean(np.concatenate(dist)))

    sol = minimize(
        score,
        x,
        method="Nelder-Mead",
        options={
            "initial_simplex": np.vstack([x, x + np.diag(steps)]),
            "maxfev": cfg.polish_evals,
            "xatol": 1e-3 * float(steps.min()),
            "fatol": 1e-3 * cap,
        },
    )
    return sol.x if sol.fun < score(x) else x


def _face_normal(
    points: np.ndarray, tol: float, min_share: float, seed: int = 0
) -> np.ndarray | None:
    """The unit normal of the plane that holds at least ``min_share`` of ``points`` within
    ``tol`` (open3d's RANSAC, then principal axes of those points), else None. A handle or a
    frame's edge among a drawer front's points leaves the plane where it is; fitted to all the
    points it would tilt by a degree or two."""
    if len(points) < 10:
        return None
    import open3d as o3d

    o3d.utility.random.seed(int(seed))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, float)))
    _, inliers = cloud.segment_plane(distance_threshold=float(tol), ransac_n=3, num_iterations=1000)
    idx = np.asarray(inliers, dtype=np.int64)
    if len(idx) < max(min_share * len(points), 10):
        return None
    c = points[idx] - points[idx].mean(axis=0)
    return np.linalg.eigh(c.T @ c / len(c))[1][:, 0]


def _snap_to_front(
    clouds: DepthClouds,
    src: Sequence[np.ndarray],
    start: _JointParams,
    x: np.ndarray,
    cap: float,
    cfg: RefineConfig,
    box: OrientedBox | None = None,
) -> tuple[np.ndarray, float]:
    """A slide's parameters ``x`` with the axis turned onto the normal of its closed-state
    front (``src[0]``, when flat) and the travel searched again, when that explains the depth
    about as well; returns the parameters and the angle turned (0 when not snapped).

    ``box`` (the part's state-0 box): the two slides are compared on the open state's moved
    points in either one's carried box. ``src[1]`` holds those of the box carried by the fit's
    motion, and a tilted box takes in what sits beside the open drawer (the cabinet's inside,
    seen through the opening) and leaves out some of the drawer: on those points alone the
    fit's tilt explains the depth best, whatever the truth."""
    n = _face_normal(src[0], clouds.voxel, cfg.front_snap_share)
    u, _, _ = start.unpack(x)
    if n is None:
        return x, 0.0
    n = n if n @ u > 0 else -n
    turn = math.degrees(math.acos(min(1.0, float(n @ u))))
    if turn > cfg.front_snap_deg or turn < cfg.front_snap_min_deg:
        return x, 0.0
    # the rotation taking the start axis to n, as the parameters' tangent rotation vector
    cross = np.cross(start.u0, n)
    angle = math.atan2(float(np.linalg.norm(cross)), float(start.u0 @ n))
    rv = cross / max(float(np.linalg.norm(cross)), 1e-12) * angle
    x_snap = np.array([rv @ start.e1, rv @ start.e2, x[2]])
    if box is not None:
        pad = 3.0 * clouds.voxel
        beside = _moved_points(clouds, 1, _moved_box(box, start.motion(x_snap)), pad, cfg)
        src = (src[0], np.unique(np.concatenate([src[1], beside]), axis=0))
    xs, snapped = _search_travel(clouds, src, start, x_snap, cap, cfg)
    current = _score(clouds, src, start.motion(x), cap, cfg)[0]
    if snapped <= current * (1.0 + cfg.front_snap_tolerance):
        return xs, turn
    return x, 0.0


def _search_travel(
    clouds: DepthClouds,
    src: Sequence[np.ndarray],
    start: _JointParams,
    x: np.ndarray,
    cap: float,
    cfg: RefineConfig,
) -> tuple[np.ndarray, float]:
    """A slide's parameters ``x`` with the travel (along the axis ``x`` gives) searched again:
    a grid over +-4 caps, then a bounded search around the grid's best; returns them and their
    ``_score``. The score is bumpy along the travel (a drawer's front lands on the edge of its
    own frame a centimetre short), which the ICP and the simplex search do not leave."""

    def score(ds: float) -> float:
        return _score(clouds, src, start.motion(x + np.array([0.0, 0.0, ds])), cap, cfg)[0]

    grid = np.linspace(-4.0 * cap, 4.0 * cap, 33)
    best = float(grid[int(np.argmin([score(float(g)) for g in grid]))])
    h = float(grid[1] - grid[0])
    sol = minimize_scalar(
        score, bounds=(best - h, best + h), method="bounded", options={"xatol": 1e-4}
    )
    return x + np.array([0.0, 0.0, float(sol.x)]), float(sol.fun)
