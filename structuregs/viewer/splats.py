"""The fitted Gaussians as standard 3DGS ``.ply`` files: one per part and one for the whole
object, at each of the two captured states.

A fit stores each part's Gaussians in the world frame at state 0 with full covariances
(``R0 S Sigma S R0^T``: the anisotropic box scaling of StructureGS has no quaternion-and-scale
form of its own). ``structuregs.model.io.write_gaussians_ply`` writes the layout the common splat
viewers read (x, y, z, nx, ny, nz, f_dc_*, f_rest_*, opacity as a logit, scale_* as log
std-devs, rot_* as wxyz) and turns each world covariance into scale and rotation by
eigendecomposition. State 1 moves a part's means and covariances by its rigid motion T1; the
spherical-harmonic coefficients stay as they are, as when the fit renders state 1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from structuregs.errors import StructureGSError
from structuregs.model.io import write_gaussians_ply
from structuregs.model.types import FitResult, FittedPart, PartGaussians

STATES = (0, 1)
INDEX_FILE = "splats.json"


def state_gaussians(part: FittedPart, state: int) -> PartGaussians:
    """``part``'s Gaussians in the world frame at ``state`` (0 or 1)."""
    g = part.gaussians
    if g is None:
        raise StructureGSError(f"part {part.name!r} has no Gaussians (its fit saved none)")
    if state not in STATES:
        raise StructureGSError(f"state {state!r}: choose 0 or 1")
    if state == 0:
        return g
    R, t = np.asarray(part.motion.R, float), np.asarray(part.motion.t, float)
    return PartGaussians(
        means=np.asarray(g.means) @ R.T + t,
        covars=R @ np.asarray(g.covars) @ R.T,
        opacities=g.opacities,
        sh=g.sh,
    )


def concat_gaussians(parts: list[PartGaussians]) -> PartGaussians:
    """One set of the given parts' Gaussians (SH padded with zeros to the highest degree)."""
    k = max(g.sh.shape[1] for g in parts)
    sh = [np.concatenate([g.sh, np.zeros((len(g), k - g.sh.shape[1], 3))], 1) for g in parts]
    return PartGaussians(
        means=np.concatenate([g.means for g in parts]),
        covars=np.concatenate([g.covars for g in parts]),
        opacities=np.concatenate([g.opacities for g in parts]),
        sh=np.concatenate(sh),
    )


def splat_file_name(part: str, state: int) -> str:
    from exporters.asset import slugify

    return f"{slugify(part)}_state{state}.ply"


def write_splats(fit: FitResult, out_dir: Path | str) -> dict:
    """Write ``out_dir/<part>_state<S>.ply`` and ``out_dir/object_state<S>.ply`` for S in 0, 1
    into an existing folder; return the index (also written as ``splats.json``)."""
    from structuregs.io_utils import write_json

    out = Path(out_dir)
    missing = [p.name for p in fit.parts if p.gaussians is None or len(p.gaussians) == 0]
    if missing:
        raise StructureGSError(
            f"parts {missing} have no Gaussians: the fit folder holds none to write as splats "
            "(re-run `structuregs fit`)"
        )
    index: dict = {"states": {}, "parts": {}}
    names = {p.name: splat_file_name(p.name, 0)[: -len("_state0.ply")] for p in fit.parts}
    if "object" in names.values() or len(set(names.values())) < len(names):
        raise StructureGSError(
            f"part names {sorted(names)} clash as splat file names; rename the parts"
        )
    for state in STATES:
        per_part = []
        for p in fit.parts:
            g = state_gaussians(p, state)
            per_part.append(g)
            name = splat_file_name(p.name, state)
            write_gaussians_ply(out / name, g)
            index["parts"].setdefault(p.name, {})[f"state{state}"] = name
        whole = f"object_state{state}.ply"
        write_gaussians_ply(out / whole, concat_gaussians(per_part))
        index["states"][f"state{state}"] = {
            "file": whole,
            "num_gaussians": int(sum(len(g) for g in per_part)),
        }
    write_json(out / INDEX_FILE, index)
    return index
