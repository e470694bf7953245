"""Write and read a fit folder (layout in ``structuregs.model.types``).

``parts.json`` holds every part's box (state 0) and motion T1; ``gaussians/part_K.ply`` holds its
Gaussians in the world frame at state 0 as a standard binary 3DGS PLY (x, y, z, nx, ny, nz,
f_dc_*, f_rest_* (channel-major, as graphdeco writes them), opacity (logit), scale_* (log),
rot_* (wxyz)), so common splat viewers open it. World covariances are turned into scale and
rotation by eigen-decomposition; reading it back rebuilds them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from structuregs.errors import StructureGSError
from structuregs.geometry import matrix_to_quat, quat_to_matrix
from structuregs.io_utils import read_json, write_json
from structuregs.model.types import FitResult, FittedPart, OrientedBox, PartGaussians, RigidMotion
from structuregs.run_layout import GAUSSIANS_DIR, PARTS_FILE

_MIN_VAR = 1e-14  # floor on covariance eigenvalues before the log (degenerate Gaussians)
_EPS_OPACITY = 1e-6


def _covars_to_scale_rot(covars: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World covariances [N, 3, 3] -> log std-devs [N, 3] and quaternions [N, 4] (wxyz)."""
    sym = 0.5 * (covars + np.swapaxes(covars, -1, -2))
    evals, evecs = np.linalg.eigh(sym)
    det = np.linalg.det(evecs)
    evecs[det < 0, :, 2] *= -1  # make the eigenvector frame a proper rotation
    log_scales = 0.5 * np.log(np.maximum(evals, _MIN_VAR))
    quats = matrix_to_quat(evecs) if len(evecs) else np.zeros((0, 4))
    return log_scales, quats


def _scale_rot_to_covars(log_scales: np.ndarray, quats: np.ndarray) -> np.ndarray:
    if len(quats) == 0:
        return np.zeros((0, 3, 3))
    R = quat_to_matrix(quats)
    L = R * np.exp(log_scales)[:, None, :]
    return L @ np.swapaxes(L, -1, -2)


def write_gaussians_ply(path: Path | str, g: PartGaussians) -> None:
    """Binary little-endian 3DGS PLY of one part's Gaussians."""
    n = len(g)
    sh = np.asarray(g.sh, dtype=np.float64)  # [N, K, 3]
    n_rest = sh.shape[1] - 1
    log_scales, quats = _covars_to_scale_rot(np.asarray(g.covars, dtype=np.float64))
    op = np.clip(np.asarray(g.opacities, dtype=np.float64), _EPS_OPACITY, 1 - _EPS_OPACITY)
    cols: list[tuple[str, np.ndarray]] = []
    for i, a in enumerate("xyz"):
        cols.append((a, g.means[:, i]))
    for a in ("nx", "ny", "nz"):
        cols.append((a, np.zeros(n)))
    for c in range(3):
        cols.append((f"f_dc_{c}", sh[:, 0, c]))
    rest = np.transpose(sh[:, 1:, :], (0, 2, 1)).reshape(n, 3 * n_rest)  # channel-major
    for j in range(3 * n_rest):
        cols.append((f"f_rest_{j}", rest[:, j]))
    cols.append(("opacity", np.log(op / (1 - op))))
    for i in range(3):
        cols.append((f"scale_{i}", log_scales[:, i]))
    for i in range(4):
        cols.append((f"rot_{i}", quats[:, i]))
    data = np.empty(n, dtype=[(name, "<f4") for name, _ in cols])
    for name, v in cols:
        data[name] = v
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {n}"]
    header += [f"property float {name}" for name, _ in cols]
    header += ["end_header"]
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(data.tobytes())


def read_gaussians_ply(path: Path | str) -> PartGaussians:
    """Read a PLY written by :func:`write_gaussians_ply` (or any float-only 3DGS PLY)."""
    p = Path(path)
    if not p.is_file():
        raise StructureGSError(f"Gaussian PLY not found: {p}")
    raw = p.read_bytes()
    end = raw.find(b"end_header\n")
    if not raw.startswith(b"ply") or end < 0:
        raise StructureGSError(f"{p} is not a PLY file (no 'ply' magic / end_header)")
    header = raw[:end].decode("ascii").splitlines()
    if "format binary_little_endian 1.0" not in header:
        raise StructureGSError(f"{p}: only binary_little_endian PLY is supported")
    n, names, in_vertex = 0, [], False
    types = {"float": "<f4", "float32": "<f4", "double": "<f8", "uchar": "u1", "int": "<i4"}
    for line in header:
        tok = line.split()
        if tok[:2] == ["element", "vertex"]:
            n, in_vertex = int(tok[2]), True
        elif tok and tok[0] == "element":
            in_vertex = False
        elif tok and tok[0] == "property" and in_vertex:
            if tok[1] not in types:
                raise StructureGSError(f"{p}: unsupported PLY property type {tok[1]!r}")
            names.append((tok[2], types[tok[1]]))
    data = np.frombuffer(raw, dtype=names, count=n, offset=end + len(b"end_header\n"))
    have = set(data.dtype.names or ())
    need = {"x", "y", "z", "f_dc_0", "opacity", "scale_0", "rot_0"}
    if not need <= have:
        raise StructureGSError(f"{p}: not a 3DGS PLY, missing {sorted(need - have)}")
    f = lambda k: data[k].astype(np.float64)  # noqa: E731
    means = np.stack([f("x"), f("y"), f("z")], -1)
    n_rest = sum(1 for k in have if k.startswith("f_rest_")) // 3
    sh = np.zeros((n, 1 + n_rest, 3))
    sh[:, 0] = np.stack([f(f"f_dc_{c}") for c in range(3)], -1)
    if n_rest:
        rest = np.stack([f(f"f_rest_{j}") for j in range(3 * n_rest)], -1)
        sh[:, 1:] = np.transpose(rest.reshape(n, 3, n_rest), (0, 2, 1))
    log_scales = np.stack([f(f"scale_{i}") for i in range(3)], -1)
    quats = np.stack([f(f"rot_{i}") for i in range(4)], -1)
    quats /= np.maximum(np.linalg.norm(quats, axis=-1, keepdims=True), 1e-12)
    opac = 1.0 / (1.0 + np.exp(-f("opacity")))
    return PartGaussians(
        means=means, covars=_scale_rot_to_covars(log_scales, quats), opacities=opac, sh=sh
    )


def _part_record(p: FittedPart, ply: str | None) -> dict:
    return {
        "id": int(p.id),
        "name": p.name,
        "is_base": bool(p.is_base),
        "box": {
            "center": np.round(np.asarray(p.box.center, float), 9),
            "rotation": np.round(np.asarray(p.box.rotation, float), 9),
            "half_extents": np.round(np.asarray(p.box.half_extents, float), 9),
        },
        "motion": {
            "R": np.round(np.asarray(p.motion.R, float), 9),
            "t": np.round(np.asarray(p.motion.t, float), 9),
        },
        "ply": ply,
        "num_gaussians": len(p.gaussians) if p.gaussians is not None else 0,
    }


def save_fit(fit_dir: Path | str, fit: FitResult) -> None:
    """Write ``parts.json`` and ``gaussians/part_K.ply`` into ``fit_dir`` (created if needed)."""
    d = Path(fit_dir)
    (d / GAUSSIANS_DIR).mkdir(parents=True, exist_ok=True)
    records = []
    for p in fit.parts:
        ply = None
        if p.gaussians is not None:
            ply = f"{GAUSSIANS_DIR}/part_{p.id}.ply"
            write_gaussians_ply(d / ply, p.gaussians)
        records.append(_part_record(p, ply))
    write_json(d / PARTS_FILE, {"capture": fit.capture_path, "parts": records})


def load_fit(fit_dir: Path | str, with_gaussians: bool = True) -> FitResult:
    """Read a fit folder written by :func:`save_fit` / ``structuregs fit``."""
    d = Path(fit_dir)
    meta = read_json(d / PARTS_FILE, what="fit parts file")
    parts = []
    try:
        for r in meta["parts"]:
            g = None
            if with_gaussians and r.get("ply"):
                g = read_gaussians_ply(d / r["ply"])
            parts.append(
                FittedPart(
                    id=int(r["id"]),
                    name=str(r["name"]),
                    is_base=bool(r["is_base"]),
                    box=OrientedBox(
                        center=np.asarray(r["box"]["center"], float),
                        rotation=np.asarray(r["box"]["rotation"], float),
                        half_extents=np.asarray(r["box"]["half_extents"], float),
                    ),
                    motion=RigidMotion(
                        R=np.asarray(r["motion"]["R"], float), t=np.asarray(r["motion"]["t"], float)
                    ),
                    gaussians=g,
                )
            )
    except (KeyError, TypeError, ValueError) as e:
        raise StructureGSError(
            f"{d / PARTS_FILE} is malformed ({e!r}); re-run `structuregs fit`"
        ) from e
    if sum(p.is_base for p in parts) != 1:
        raise StructureGSError(f"{d / PARTS_FILE} must have exactly one base part")
    return FitResult(parts=parts, capture_path=meta.get("capture"))
