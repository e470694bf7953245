"""Static checks of the mesh files a model refers to: paths that resolve, formats MuJoCo loads,
unique basenames, and geometry a simulator can use (>= 4 finite vertices, a 3D convex hull)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from sim_checks.config import CheckConfig
from sim_checks.model_info import ModelInfo, is_uri
from sim_checks.report import FAIL, WARN, CheckResult
from sim_checks.rules import rule_results

MESH_EXTENSIONS = (".obj", ".stl")
MIN_HULL_VOLUME = 1e-12  # m^3; below this MuJoCo reports "mesh volume is too small"


def check_mesh_paths(info: ModelInfo, cfg: CheckConfig) -> list[CheckResult]:
    name = "static.mesh_paths"
    bad = []
    seen: dict[str, Path] = {}
    path_roles: dict[Path, set[str]] = {}
    for mr in info_meshes(info):
        if mr.path is not None:
            path_roles.setdefault(mr.path, set()).add(mr.role)
    for mr in _unique_refs(info):
        fn = mr.filename
        subj = fn
        found = mr.path is not None and mr.path.is_file()
        if is_uri(fn) or Path(fn).is_absolute():
            kind = f"a URI ({fn.split('://')[0]}://)" if is_uri(fn) else "an absolute path"
            if found:
                bad.append(
                    CheckResult(
                        name,
                        cfg.opinion,
                        f"link {mr.link!r}: mesh {fn!r} is {kind}, found at {mr.path}; a path "
                        "relative to the model file keeps the asset folder self-contained",
                        subject=subj,
                        details={"link": mr.link, "path": str(mr.path)},
                    )
                )
            else:
                hint = (
                    "; pass --package-path NAME=DIR or set ROS_PACKAGE_PATH"
                    if fn.startswith("package://")
                    else ""
                )
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"link {mr.link!r}: mesh {fn!r} is {kind} that does not resolve to a "
                        f"file{hint}",
                        subject=subj,
                        details={"link": mr.link},
                    )
                )
                continue
        elif not found:
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"link {mr.link!r}: mesh file {fn!r} not found (looked at {mr.path})",
                    subject=subj,
                    details={"link": mr.link, "path": str(mr.path)},
                )
            )
            continue
        if mr.path.suffix.lower() not in MESH_EXTENSIONS:
            visual = mr.role == "visual"
            bad.append(
                CheckResult(
                    name,
                    WARN if visual else FAIL,
                    f"link {mr.link!r}: {mr.role} mesh {fn!r} is {mr.path.suffix}; MuJoCo loads "
                    "only .obj/.stl (and .msh)"
                    + (", so the MuJoCo checks leave this visual out" if visual else ""),
                    subject=subj,
                )
            )
        base = mr.path.name
        if base in seen and seen[base] != mr.path:
            # MuJoCo drops URDF visuals by default; only our discardvisual="false" load sees a
            # visual and a collision mesh of one basename clash
            both_collision = all(
                "collision" in path_roles.get(q, set()) for q in (mr.path, seen[base])
            )
            bad.append(
                CheckResult(
                    name,
                    FAIL if both_collision else WARN,
                    f"mesh basename {base!r} is used by two files ({seen[base]} and {mr.path}); MuJoCo names "
                    "mesh assets by basename, rename one",
                    subject=subj,
                )
            )
        seen.setdefault(base, mr.path)
    n = len({m.filename for m in info_meshes(info)})
    return rule_results(
        name, bad, f"{n} mesh references resolve to .obj/.stl files, unique basenames"
    )


def info_meshes(info: ModelInfo):
    for lk in info.links:
        yield from lk.meshes


def _unique_refs(info: ModelInfo):
    seen = set()
    for m in info_meshes(info):
        key = (m.filename, m.link)
        if key not in seen:
            seen.add(key)
            yield m


def _mesh_problem(p: Path, trimesh) -> str | None:
    try:
        mesh = trimesh.load(str(p), force="mesh", process=False, skip_materials=True)
    except Exception as e:  # noqa: BLE001
        return f"does not load ({type(e).__name__}: {e})"
    v = np.asarray(mesh.vertices, dtype=float)
    if len(v) < 4:
        return f"has {len(v)} vertices (< 4)"
    if not np.all(np.isfinite(v)):
        return "has non-finite vertices"
    from scipy.spatial import ConvexHull, QhullError

    try:  # qhull directly: trimesh's convex_hull repairs the hull mesh too, not needed here
        vol = float(ConvexHull(v).volume)
    except (QhullError, ValueError):  # flat or degenerate: no 3D hull
        vol = 0.0
    if not vol > MIN_HULL_VOLUME:
        return f"is flat: convex hull volume {vol:.3g} m^3"
    return None


def check_mesh_geometry(info: ModelInfo) -> list[CheckResult]:
    """Meshes load with >= 4 finite vertices and a convex hull of non-zero volume.

    A collision mesh failing this breaks MuJoCo ("mesh volume is too small", "coplanar
    vertices"); a visual-only mesh failing it is a warning (it needs inertia="shell" in MJCF).
    """
    name = "static.mesh_geometry"
    bad = []
    done: dict[Path, str | None] = {}
    roles: dict[Path, set[str]] = {}
    for mr in info_meshes(info):
        if mr.path is not None and mr.path.is_file():
            roles.setdefault(mr.path, set()).add(mr.role)
    if roles:
        import trimesh  # seconds to import: only for a model with mesh files
    for p, rs in sorted(roles.items()):
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")  # trimesh divides by a zero volume on flat meshes
            why = _mesh_problem(p, trimesh)
        done[p] = why
        if why:
            status = FAIL if "collision" in rs else WARN
            bad.append(
                CheckResult(
                    name,
                    status,
                    f"mesh {p.name} ({'/'.join(sorted(rs))}) {why}",
                    subject=p.name,
                    details={"path": str(p), "roles": sorted(rs)},
                )
            )
    return rule_results(
        name, bad, f"{len(done)} mesh files load with >= 4 finite vertices and volume > 0"
    )
