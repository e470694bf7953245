"""The optional libraries each stage needs, checked before the first stage runs so that a
missing one fails the run in seconds, with its install hint, rather than after the fit.
"""

from __future__ import annotations

from collections.abc import Sequence

from structuregs.errors import MissingDependencyError

# (module, stages needing it, install hint); each is imported before the first stage runs, so a
# missing library fails the run in seconds rather than after the fit
STAGE_DEPENDENCIES = (
    ("pycolmap", ("sfm",), "pip install pycolmap"),
    ("cv2", ("sfm",), "pip install opencv-python-headless"),
    ("torch", ("fit",), "pip install torch"),
    (
        "open3d",
        ("mesh",),
        (
            "pip install open3d==0.20.0; on Debian/Ubuntu it also needs libusb: "
            "apt-get update && apt-get install -y libusb-1.0-0 (prefix sudo when not root)"
        ),
    ),
    ("skimage", ("mesh",), "pip install scikit-image"),
    ("coacd", ("export",), "pip install coacd"),
    ("mujoco", ("export", "check"), "pip install mujoco"),
    (
        "pybullet",
        ("check",),
        "pip install pybullet (or skip its checks with skip_checks=('pybullet',))",
    ),
    ("yourdfpy", ("check",), "pip install yourdfpy"),
)


def check_stage_dependencies(stages: Sequence[str], skip_checks: Sequence[str] = ()) -> None:
    """Import every optional library that ``stages`` need; MissingDependencyError listing all
    that are missing, each with its install hint (open3d's libusb included), else nothing."""
    import importlib
    import importlib.util

    missing = []
    for module, used_by, hint in STAGE_DEPENDENCIES:
        needed = [
            s for s in used_by if s in stages and not (s == "check" and module in skip_checks)
        ]
        if not needed:
            continue
        if module == "pybullet":  # imported in a subprocess by the check; importing prints a banner
            ok = importlib.util.find_spec(module) is not None
            reason = "not installed"
        else:
            try:
                importlib.import_module(module)
                ok, reason = True, ""
            except (ImportError, OSError) as e:  # OSError: a missing shared library (libusb)
                ok, reason = (
                    False,
                    str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__,
                )
        if not ok:
            missing.append(f"{module} (stage {', '.join(needed)}: {reason}; {hint})")
    if missing:
        raise MissingDependencyError("missing libraries, nothing was run: " + "; ".join(missing))
