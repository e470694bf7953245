"""Finding the model file(s) of an asset folder: one rule for every command that takes a folder.

A folder is looked up in two steps: first the well-known names the caller prefers, in order
(the exporter writes ``model.urdf`` and ``model.xml``, PartNet-Mobility ships ``mobility.urdf``,
a scene with a floor is ``scene.xml``); failing those, the folder's one URDF or MJCF file.
Several candidates and none of the known names is an error naming what was found.
"""

from __future__ import annotations

import re
from pathlib import Path

from structuregs.errors import AssetError

EXPORTED_MODEL_NAMES = ("model.urdf", "model.xml")  # what the exporter writes into an asset folder
RENDER_MODEL_NAMES = ("mobility.urdf", "model.urdf", "model.xml", "scene.xml")
VIEW_MODEL_NAMES = ("scene.xml", "model.xml", "model.urdf")
_MJCF_ROOT = re.compile(rb"<mujoco[\s>/]")


def is_mjcf(path: Path) -> bool:
    """Whether an .xml file is an MJCF model (its root element, within the first 4 KiB, is
    ``<mujoco>``); unreadable files are not."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        return False
    return bool(_MJCF_ROOT.search(head))


def find_model_files(
    folder: Path | str, names: tuple[str, ...] = EXPORTED_MODEL_NAMES, first: bool = False
) -> list[Path]:
    """Model files of an asset folder: those of ``names`` it holds, in that order (only the first
    one with ``first``); failing that, its single ``.urdf`` or MJCF ``.xml`` file.

    Raises AssetError naming the folder and the files found when neither rule gives a model.
    """
    p = Path(folder)
    if not p.is_dir():
        raise AssetError(f"asset folder {p} not found")
    known = [p / n for n in names if (p / n).is_file()]
    if known:
        return known[:1] if first else known
    cands = sorted(p.glob("*.urdf")) + [x for x in sorted(p.glob("*.xml")) if is_mjcf(x)]
    if len(cands) == 1:
        return cands
    known_names = ", ".join(names[:-1]) + f" or {names[-1]}" if len(names) > 1 else names[0]
    if not cands:
        raise AssetError(f"folder {p}: no {known_names} and no other URDF/MJCF file in it")
    found = [c.name for c in cands][:8]
    raise AssetError(
        f"folder {p}: no {known_names}, and {len(cands)} other URDF/MJCF files ({found}); "
        "pass the one to use"
    )


def find_model_file(folder: Path | str, names: tuple[str, ...] = EXPORTED_MODEL_NAMES) -> Path:
    """The one model file of an asset folder (the first of ``names`` present, else its single
    URDF/MJCF file); see :func:`find_model_files`."""
    return find_model_files(folder, names, first=True)[0]
