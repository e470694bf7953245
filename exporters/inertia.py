"""Mass properties of a link from the union of its convex hulls, and inertia safe to write.

The union (manifold3d boolean through trimesh) is watertight, so its volume integrals are exact
for the collision geometry; overlapping hulls are not counted twice. If the boolean fails, the
hulls' own integrals are summed (overlaps counted twice) and the result says so.

MuJoCo checks the triangle inequality of the principal moments with no tolerance, so the
numbers are checked again *after* they are rounded for the file, and nudged isotropically when
needed (see :func:`writable_inertia`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import trimesh

from structuregs.errors import ExportError

# Relative margin kept in a + b >= c (principal moments) after rounding, as a fraction of the
# trace: large enough to survive MuJoCo's own eigen-decomposition round-off, small enough not
# to change the physics (1e-6 of the trace).
TRIANGLE_MARGIN = 1e-6
# Significant digits of every float the writers emit.
FLOAT_DIGITS = 9


def fmt(x: float, digits: int = FLOAT_DIGITS) -> str:
    """Fixed-precision float text used by every writer (no '-0')."""
    s = f"{float(x):.{digits}g}"
    return "0" if s in ("-0", "0", "-0.0") else s


def fmt_vec(v: Sequence[float] | np.ndarray, digits: int = FLOAT_DIGITS) -> str:
    return " ".join(fmt(x, digits) for x in v)


@dataclass
class MassProperties:
    mass: float  # kg
    com: np.ndarray  # [3] link frame
    inertia: np.ndarray  # [3, 3] about com, link-frame axes
    volume: float  # m^3
    method: str  # "union" or "sum of hulls"


def mass_properties(
    hulls: list[trimesh.Trimesh],
    name: str,
    density: float | None = 1000.0,
    mass: float | None = None,
) -> MassProperties:
    """Mass, center of mass and inertia of the solid union of ``hulls`` (link frame).

    ``mass`` (kg), if given, wins over ``density`` (kg/m^3): the shape's density is scaled so the
    link weighs ``mass``.
    """
    if not hulls:
        raise ExportError(f"link {name!r}: no collision hulls to compute mass properties from")
    if mass is not None and not (np.isfinite(mass) and mass > 0):
        raise ExportError(f"link {name!r}: target mass must be > 0 kg, got {mass}")
    if mass is None and not (density is not None and np.isfinite(density) and density > 0):
        raise ExportError(f"link {name!r}: density must be > 0 kg/m^3, got {density}")
    solid, method = _union(hulls)
    if solid is not None:
        vol = float(solid.volume)
        com = np.asarray(solid.center_mass, float)
        inertia_unit = np.asarray(solid.moment_inertia, float)  # density 1, about com
    else:
        vol, first, second = 0.0, np.zeros(3), np.zeros((3, 3))
        for h in hulls:
            mp = h.mass_properties  # density 1
            vol += mp.volume
            first += mp.volume * mp.center_mass
            # inertia about the origin: I_com + m (|c|^2 E - c c^T)
            c = mp.center_mass
            second += mp.inertia + mp.volume * (c @ c * np.eye(3) - np.outer(c, c))
        com = first / vol if vol > 0 else np.zeros(3)
        inertia_unit = second - vol * (com @ com * np.eye(3) - np.outer(com, com))
    if not vol > 0:
        raise ExportError(f"link {name!r}: collision hulls have zero volume ({vol:.3g} m^3)")
    if mass is not None:
        rho = mass / vol
    else:
        assert density is not None  # checked above
        rho = float(density)
    m = rho * vol
    inertia = 0.5 * (inertia_unit + inertia_unit.T) * rho
    check_principal(inertia, name)
    return MassProperties(m, com, inertia, vol, method)


def _union(hulls: list[trimesh.Trimesh]) -> tuple[trimesh.Trimesh | None, str]:
    if len(hulls) == 1:
        return hulls[0], "union"
    try:
        solid = trimesh.boolean.union(hulls, engine="manifold")
        if solid.is_watertight and solid.volume > 0:
            return solid, "union"
    except Exception:
        pass
    return None, "sum of hulls"


def check_principal(inertia: np.ndarray, name: str) -> np.ndarray:
    """Principal moments (ascending); ExportError unless positive and triangle-consistent."""
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    a, b, c = moments
    if not a > 0:
        raise ExportError(f"link {name!r}: inertia is not positive definite, moments {moments}")
    if a + b < c:
        raise ExportError(f"link {name!r}: moments {moments} break the triangle inequality")
    return moments


def writable_inertia(
    inertia: np.ndarray, digits: int = FLOAT_DIGITS, margin: float = TRIANGLE_MARGIN
) -> np.ndarray:
    """``inertia`` as it will read back from the file, with a + b >= c + margin * trace.

    If rounding (or a flat part) leaves less margin, an isotropic ``d * E`` is added: that keeps
    the principal axes and raises a + b - c by exactly d.
    """
    inertia = 0.5 * (np.asarray(inertia, float) + np.asarray(inertia, float).T)
    for _ in range(8):
        written = np.array([[float(fmt(x, digits)) for x in row] for row in inertia])
        written = 0.5 * (written + written.T)
        a, b, c = np.linalg.eigvalsh(written)
        slack = a + b - c - margin * (a + b + c)
        if a > 0 and slack >= 0:
            return written
        inertia = inertia + (max(-slack, 0.0) * 2 + abs(a) * (a <= 0) + 1e-12) * np.eye(3)
    raise ExportError(f"inertia {inertia.tolist()} cannot be written with a valid triangle margin")
