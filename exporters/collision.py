"""Convex decomposition of each link's mesh with CoACD (never across links).

CoACD runs in a subprocess per link with a timeout, because it can abort the interpreter on an
empty or NaN mesh and can run for minutes on a non-watertight one. Results are cached on disk
by a hash of the mesh and the settings (``$STRUCTUREGS_COACD_CACHE`` or
``~/.cache/structuregs/coacd``). If CoACD fails or times out, the link falls back to the convex
hull of its mesh and the report says so.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from structuregs.errors import ExportError

CACHE_ENV = "STRUCTUREGS_COACD_CACHE"
# Bumped when the post-processing below changes, so stale cache entries are not reused.
_CACHE_VERSION = 1
# Hulls below this fraction of the link's total hull volume carry no mass and only slow down
# collision detection; MuJoCo also rejects near-zero-volume meshes.
MIN_HULL_FRACTION = 1e-5


@dataclass(frozen=True)
class CollisionConfig:
    """CoACD settings (passed through to ``coacd.run_coacd``) and how it is run."""

    threshold: float = 0.05
    """concavity threshold: lower gives more, tighter hulls"""
    max_convex_hull: int = 16
    """most hulls per link"""
    max_ch_vertex: int = 64
    """most vertices per hull"""
    preprocess_mode: str = "auto"
    """manifold preprocessing: auto, on or off"""
    preprocess_resolution: int = 50
    """voxel resolution of the manifold preprocessing"""
    resolution: int = 1000
    """sampling resolution of the Hausdorff distance (CoACD's own default: 2000)"""
    mcts_nodes: int = 15
    """CoACD's own default: 20"""
    mcts_iterations: int = 80
    """CoACD's own default: 150"""
    mcts_max_depth: int = 2
    """CoACD's own default: 3"""
    seed: int = 0
    """CoACD random seed (output is reproducible for a seed)"""
    timeout_s: float = 600.0
    """per-link limit; on timeout the link falls back to its convex hull"""
    workers: int = 0
    """links decomposed in parallel (each in its own CoACD process); 0 = the cores given to this
    run (``structuregs.batch.cores.cores_given``: $STRUCTUREGS_CORES, else this process's CPUs)"""
    cache_dir: str | None = None
    """default: $STRUCTUREGS_COACD_CACHE or ~/.cache/structuregs/coacd"""
    use_cache: bool = True
    clearance: float = 0.002
    """m; parent hulls are carved to clear each moving part by this much over its range
    (exporters.clearance); negative turns carving off"""
    clearance_chord: float = 0.02
    """m; a revolute sweep is carved in steps that move the part's far end at most this much"""
    max_fill: float = 0.2
    """most of a link's concave space (its convex hull less its mesh: a drawer's inside, the
    room behind a door) that the hulls may fill; above it, while fewer than
    ``max_convex_hull`` hulls came out, CoACD is run again with half the concavity threshold
    (``refine_steps`` times at most); 1 turns this off"""
    refine_steps: int = 2
    """finer CoACD runs at most"""

    def coacd_params(self) -> dict:
        return {
            "threshold": float(self.threshold),
            "max_convex_hull": int(self.max_convex_hull),
            "preprocess_mode": str(self.preprocess_mode),
            "preprocess_resolution": int(self.preprocess_resolution),
            "resolution": int(self.resolution),
            "mcts_nodes": int(self.mcts_nodes),
            "mcts_iterations": int(self.mcts_iterations),
            "mcts_max_depth": int(self.mcts_max_depth),
            "max_ch_vertex": int(self.max_ch_vertex),
            "decimate": True,  # without it CoACD ignores max_ch_vertex
            "merge": True,
            "seed": int(self.seed),
            "real_metric": True,
        }


PRESETS = {
    # A lighter search than CoACD's own defaults (resolution 2000, MCTS 20/150/3), which took
    # over 300 s on one PartNet cabinet link on a loaded 2-core machine. Named like the run
    # preset that uses it (structuregs.settings.tree.PRESETS); "default" is the same settings.
    "paper": CollisionConfig(),
    # CoACD's own search settings and more hulls: slow, for final assets.
    "fine": CollisionConfig(
        max_convex_hull=32,
        resolution=2000,
        mcts_nodes=20,
        mcts_iterations=150,
        mcts_max_depth=3,
        timeout_s=1800.0,
    ),
    # Tests and quick previews: a few hulls per link in seconds. No finer runs for concave
    # links (each costs minutes on 2 cores): `--set collision.max_fill=0.2` and
    # `collision.max_convex_hull=12` give a drawer its floor, four walls and front.
    "quick": CollisionConfig(
        threshold=0.1,
        max_convex_hull=6,
        max_fill=1.0,
        max_ch_vertex=32,
        preprocess_resolution=30,
        resolution=500,
        mcts_nodes=10,
        mcts_iterations=40,
        mcts_max_depth=2,
        timeout_s=120.0,
    ),
}
PRESETS["default"] = PRESETS["paper"]  # the name `structuregs convert` has always used


@dataclass
class HullReport:
    link: str
    method: str  # "coacd", "coacd (cached)", "convex hull (fallback)"
    hull_count: int
    seconds: float
    message: str = ""


@dataclass
class LinkHulls:
    hulls: list[trimesh.Trimesh]
    report: HullReport


@dataclass
class CollisionReport:
    links: dict[str, HullReport] = field(default_factory=dict)
    seconds: float = 0.0  # wall time for all links

    def as_dict(self) -> dict:
        return {"links": {k: asdict(v) for k, v in self.links.items()}, "seconds": self.seconds}

    def summary(self) -> str:
        rows = [
            f"  {r.link}: {r.hull_count} hulls, {r.method}, {r.seconds:.2f} s"
            + (f" ({r.message})" if r.message else "")
            for r in self.links.values()
        ]
        return "\n".join([f"collision: {self.seconds:.2f} s wall"] + rows)


def cache_dir(cfg: CollisionConfig) -> Path:
    if cfg.cache_dir:
        return Path(cfg.cache_dir)
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    return Path.home() / ".cache" / "structuregs" / "coacd"


def mesh_key(mesh: trimesh.Trimesh, cfg: CollisionConfig) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(np.round(np.asarray(mesh.vertices, float), 12)).tobytes())
    h.update(np.ascontiguousarray(np.asarray(mesh.faces, np.int64)).tobytes())
    h.update(json.dumps(cfg.coacd_params(), sort_keys=True).encode())
    h.update(str(_CACHE_VERSION).encode())
    return h.hexdigest()[:32]


def check_solid(mesh: trimesh.Trimesh, name: str) -> trimesh.Trimesh:
    """The convex hull of ``mesh``; ExportError naming ``name`` if it is empty, flat or NaN."""
    if mesh is None or len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise ExportError(f"part {name!r}: mesh is empty (no vertices or faces)")
    v = np.asarray(mesh.vertices, float)
    if not np.all(np.isfinite(v)):
        raise ExportError(f"part {name!r}: mesh has NaN or infinite vertices")
    extent = float(np.max(v.max(0) - v.min(0)))
    # Coplanar/collinear input: the smallest principal spread is zero.
    centered = v - v.mean(0)
    sv = np.linalg.svd(centered, compute_uv=False) if len(v) >= 3 else np.zeros(3)
    if extent <= 0 or len(sv) < 3 or sv[2] <= 1e-9 * max(sv[0], 1e-300):
        raise ExportError(
            f"part {name!r}: mesh is flat (all vertices coplanar or collinear), so it has zero "
            "volume and cannot be simulated; reconstruct it with thickness"
        )
    try:
        hull = trimesh.convex.convex_hull(v)
    except Exception as e:  # qhull raises on degenerate input
        raise ExportError(f"part {name!r}: cannot compute a convex hull ({e})") from e
    if not hull.volume > 1e-9 * extent**3:
        raise ExportError(
            f"part {name!r}: zero-volume part (hull volume {hull.volume:.3g} m^3 for an extent of "
            f"{extent:.3g} m); reconstruct it with thickness"
        )
    return hull


def cap_vertices(hull: trimesh.Trimesh, max_vertices: int) -> trimesh.Trimesh:
    """``hull`` with at most ``max_vertices`` vertices (GPU PhysX takes 64 per hull; carving
    and the convex-hull fallback can give more than CoACD's cap): the convex hull of a subset
    of its vertices, grown greedily from the extreme points along the axes by the vertex
    farthest outside the current subset's hull, so it stays inside the original. Deterministic."""
    from scipy.spatial import ConvexHull, QhullError

    v = np.asarray(hull.vertices, float)
    if max_vertices < 4 or len(v) <= max_vertices:
        return hull
    try:
        v = v[ConvexHull(v).vertices]
    except (QhullError, ValueError):
        return hull
    if len(v) <= max_vertices:
        return trimesh.convex.convex_hull(v)
    chosen = list(
        dict.fromkeys(int(i) for k in range(3) for i in (v[:, k].argmin(), v[:, k].argmax()))
    )
    while len(chosen) < 4:  # a degenerate start (a thin sliver): add the farthest points
        d = np.linalg.norm(v[:, None] - v[chosen][None], axis=2).min(1)
        chosen.append(int(d.argmax()))
    while True:
        try:
            sub = ConvexHull(v[chosen])
        except QhullError:
            d = np.linalg.norm(v[:, None] - v[chosen][None], axis=2).min(1)
            chosen.append(int(d.argmax()))
            continue
        if len(chosen) >= max_vertices:
            break
        out = (v @ sub.equations[:, :3].T + sub.equations[:, 3]).max(1)
        best = int(out.argmax())
        if out[best] <= 1e-12:
            break
        chosen.append(best)
    keep = v[np.asarray(chosen)[sub.vertices]]
    return trimesh.convex.convex_hull(keep)


def _clean_hulls(parts: list[tuple[np.ndarray, np.ndarray]]) -> list[trimesh.Trimesh]:
    hulls = []
    for v, _ in parts:
        v = np.asarray(v, float)
        if len(v) < 4 or not np.all(np.isfinite(v)):
            continue
        try:
            h = trimesh.convex.convex_hull(v)
        except Exception:
            continue
        if h.volume > 0:
            hulls.append(h)
    if not hulls:
        return []
    total = sum(h.volume for h in hulls)
    hulls = [h for h in hulls if h.volume >= MIN_HULL_FRACTION * total]
    # Stable order independent of CoACD's: by centroid, then volume.
    hulls.sort(key=lambda h: (*np.round(h.centroid, 9).tolist(), round(float(h.volume), 15)))
    return hulls


def _save(path: Path, hulls: list[trimesh.Trimesh]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"count": np.array(len(hulls))}
    for i, h in enumerate(hulls):
        arrays[f"v{i}"], arrays[f"f{i}"] = np.asarray(h.vertices), np.asarray(h.faces)
    fd, tmp = tempfile.mkstemp(suffix=".npz", dir=path.parent)
    os.close(fd)
    # numpy's stub types **kwds against savez's own allow_pickle: bool keyword
    np.savez(tmp, **arrays)  # type: ignore[arg-type]
    os.replace(tmp, path)


def _load(path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    data = np.load(path)
    return [(data[f"v{i}"], data[f"f{i}"]) for i in range(int(data["count"]))]


def _run_subprocess(
    mesh: trimesh.Trimesh, cfg: CollisionConfig
) -> list[tuple[np.ndarray, np.ndarray]]:
    with tempfile.TemporaryDirectory(prefix="sgs-coacd-") as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(
            src,
            vertices=np.asarray(mesh.vertices, float),
            faces=np.asarray(mesh.faces, np.int64),
            params=np.array(json.dumps(cfg.coacd_params())),
        )
        env = dict(os.environ, OMP_NUM_THREADS="1")
        proc = subprocess.run(
            [sys.executable, "-m", "exporters._coacd_worker", str(src), str(dst)],
            capture_output=True,
            text=True,
            timeout=cfg.timeout_s,
            env=env,
            cwd=str(Path(__file__).resolve().parents[1]),
        )
        if proc.returncode != 0 or not dst.is_file():
            tail = (proc.stderr or proc.stdout or "").strip().splitlines()[-1:] or [""]
            raise RuntimeError(f"CoACD exited with code {proc.returncode}: {tail[0][:200]}")
        return _load(dst)


def concave_fill(mesh: trimesh.Trimesh, hulls: list[trimesh.Trimesh]) -> float | None:
    """Share of the concave space of ``mesh`` (its convex hull less its volume) that ``hulls``
    fill: (sum of hull volumes - mesh volume) / (convex hull volume - mesh volume), clipped to
    [0, 1]. 0 for hulls that add nothing to the mesh, 1 for one hull around a drawer. None
    when it cannot be told: a mesh that is not watertight (no volume) or nearly convex (less
    than 5 % of its convex hull is concave space, so nothing can be filled)."""
    if not mesh.is_watertight or not hulls:
        return None
    v_mesh = abs(float(mesh.volume))
    v_ch = float(mesh.convex_hull.volume)
    concave = v_ch - v_mesh
    if not (v_ch > 0 and concave > 0.05 * v_ch):
        return None
    v_hulls = sum(float(h.volume) for h in hulls)
    return float(np.clip((v_hulls - v_mesh) / concave, 0.0, 1.0))


def finer(cfg: CollisionConfig) -> CollisionConfig:
    """The next finer CoACD run of the refinement: half the concavity threshold."""
    from dataclasses import replace

    return replace(cfg, threshold=cfg.threshold / 2)


def decompose(
    mesh: trimesh.Trimesh, name: str, cfg: CollisionConfig = CollisionConfig()
) -> LinkHulls:
    """Convex hulls of one link's mesh (same frame as ``mesh``), with a report.

    Hulls that fill more than ``cfg.max_fill`` of the mesh's concave space (``concave_fill``:
    a drawer's inside, which would then hold nothing) are made again with a finer concavity
    threshold, up to ``cfg.refine_steps`` times, while the hull count stays below
    ``cfg.max_convex_hull`` (at the cap a finer threshold cannot add hulls); the run that
    fills least is kept and the report says how far it went."""
    first = _decompose_once(mesh, name, cfg)
    fill = (
        concave_fill(mesh, first.hulls) if first.report.method != "convex hull (fallback)" else None
    )
    if fill is None or fill <= cfg.max_fill or cfg.refine_steps <= 0:
        return first
    best, best_fill, step_cfg = first, fill, cfg
    t = first.report.seconds
    for _ in range(cfg.refine_steps):
        if len(best.hulls) >= cfg.max_convex_hull:
            break
        step_cfg = finer(step_cfg)
        got = _decompose_once(mesh, name, step_cfg)
        t += got.report.seconds
        f = concave_fill(mesh, got.hulls)
        if got.report.method != "convex hull (fallback)" and f is not None and f < best_fill:
            best, best_fill = got, f
        if best_fill <= cfg.max_fill:
            break
    r = best.report
    note = (
        f"hulls filled {fill:.0%} of the concave space at threshold {cfg.threshold:g}; "
        f"{best_fill:.0%} with {r.hull_count} hulls"
    )
    if best_fill > cfg.max_fill:
        note += f", still above {cfg.max_fill:.0%}"
        if r.hull_count >= cfg.max_convex_hull:
            note += f" at the cap of {cfg.max_convex_hull} hulls"
    msg = "; ".join(m for m in (r.message, note) if m)
    return LinkHulls(best.hulls, HullReport(name, r.method, r.hull_count, t, msg))


def _decompose_once(mesh: trimesh.Trimesh, name: str, cfg: CollisionConfig) -> LinkHulls:
    fallback_hull = check_solid(mesh, name)
    t0 = time.perf_counter()
    path = cache_dir(cfg) / f"{mesh_key(mesh, cfg)}.npz"
    if cfg.use_cache and path.is_file():
        try:
            hulls = _clean_hulls(_load(path))
            if hulls:
                return LinkHulls(
                    hulls, HullReport(name, "coacd (cached)", len(hulls), time.perf_counter() - t0)
                )
        except Exception:
            pass  # a corrupt cache entry is recomputed
    message = ""
    try:
        parts = _run_subprocess(mesh, cfg)
        hulls = _clean_hulls(parts)
        if not hulls:
            raise RuntimeError("CoACD returned no usable hull")
        if cfg.use_cache:
            with contextlib.suppress(OSError):  # a read-only cache only costs time
                _save(path, hulls)
        return LinkHulls(hulls, HullReport(name, "coacd", len(hulls), time.perf_counter() - t0))
    except subprocess.TimeoutExpired:
        message = f"CoACD timed out after {cfg.timeout_s:g} s"
    except Exception as e:
        message = str(e)
    return LinkHulls(
        [fallback_hull],
        HullReport(name, "convex hull (fallback)", 1, time.perf_counter() - t0, message),
    )


def decompose_links(
    meshes: dict[str, trimesh.Trimesh], cfg: CollisionConfig = CollisionConfig()
) -> tuple[dict[str, list[trimesh.Trimesh]], CollisionReport]:
    """Decompose each link's mesh separately, ``cfg.workers`` links at a time (0: as many as the
    cores given to this run)."""
    from structuregs.batch.cores import parallel_map

    # Validate all first so a bad part fails before minutes of CoACD on the others.
    for name, mesh in meshes.items():
        check_solid(mesh, name)
    t0 = time.perf_counter()
    names = list(meshes)
    done = parallel_map(lambda n: decompose(meshes[n], n, cfg), names, cfg.workers or None)
    results: dict[str, LinkHulls] = dict(zip(names, done))
    report = CollisionReport(seconds=time.perf_counter() - t0)
    hulls: dict[str, list[trimesh.Trimesh]] = {}
    for name in meshes:  # input order, not completion order
        hulls[name] = results[name].hulls
        report.links[name] = results[name].report
    return hulls, report
