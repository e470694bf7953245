"""Readers for what ``structuregs eval`` scores: the capture's ``gt.json`` and a pipeline output.

Pipeline output layout read by ``read_prediction`` (see docs/metrics.md):
    OUT/
      articulate/joints.json     written by structuregs.articulate.write_joints
      mesh/meshes.json           written by structuregs.mesh.write_part_meshes
      mesh/<part>.ply|.obj       one mesh per part, world frame, state 0
      nvs/<view>_pred.png        optional: rendered held-out views ...
      nvs/<view>_gt.png          ... and their ground truth, for PSNR/SSIM
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from structuregs.articulate.joints import JointEstimate, read_joints
from structuregs.capture.types import GroundTruth
from structuregs.errors import CaptureError, StructureGSError
from structuregs.io_utils import read_json
from structuregs.run_layout import MESH_INDEX_FILE, RunLayout

MESH_SUFFIXES = (".ply", ".obj", ".stl", ".off", ".glb")


def read_ground_truth(path: Path | str) -> GroundTruth:
    """Read ground truth: our ``gt.json`` (or a capture folder holding one;
    ``structuregs.capture.io.read_gt``, docs/capture_format.md) or a PARIS ``trans.json``
    (``read_paris_gt``: parts "static" and "dynamic", meshes from ``start/`` beside it)."""
    from structuregs.capture.io import read_gt, read_paris_gt

    path = Path(path)
    if path.is_dir():
        path = path / "gt.json" if (path / "gt.json").is_file() else path / "trans.json"
    if not path.is_file():
        raise CaptureError(
            f"ground-truth file not found: {path} (render the capture with ground truth)"
        )
    data = read_json(path, what="ground-truth file")
    if isinstance(data, dict) and "trans_info" in data:
        return read_paris_gt(path)
    return read_gt(path)


def read_prediction_meshes(mesh_dir: Path) -> dict:
    """Part name -> trimesh.Trimesh from ``mesh/meshes.json`` (or every mesh file in the folder)."""
    import trimesh

    from structuregs.mesh.io import read_part_meshes

    mesh_dir = Path(mesh_dir)
    index = mesh_dir / MESH_INDEX_FILE
    if index.is_file():
        return read_part_meshes(mesh_dir)
    files: dict[str, Path] = {}
    if mesh_dir.is_dir():
        for f in sorted(mesh_dir.iterdir()):
            if f.suffix.lower() in MESH_SUFFIXES:
                files.setdefault(f.stem, f)
    out = {}
    for name, f in files.items():
        if not f.is_file():
            raise StructureGSError(f"mesh of part {name!r} listed in {index} not found: {f}")
        out[name] = trimesh.load(f, force="mesh", process=False)
    return out


def read_nvs_pairs(nvs_dir: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """(rendered, ground truth) image pairs from ``<view>_pred.png`` / ``<view>_gt.png``."""
    from PIL import Image

    nvs_dir = Path(nvs_dir)
    if not nvs_dir.is_dir():
        return []
    pairs = []
    for pred in sorted(nvs_dir.glob("*_pred.png")):
        gt = pred.with_name(pred.name[: -len("_pred.png")] + "_gt.png")
        if not gt.is_file():
            raise StructureGSError(f"{pred} has no ground-truth image {gt.name} beside it")
        pairs.append(
            (np.asarray(Image.open(pred).convert("RGB")), np.asarray(Image.open(gt).convert("RGB")))
        )
    return pairs


def read_prediction(out_dir: Path | str) -> tuple[list[JointEstimate], dict, list]:
    """(joints, part meshes, held-out image pairs) from a pipeline output folder."""
    run = RunLayout(Path(out_dir))
    joints_path = run.joints
    if not joints_path.is_file():
        raise StructureGSError(
            f"{joints_path} not found: `structuregs eval` expects a pipeline output folder with "
            "articulate/joints.json and mesh/ (run `structuregs run` or the articulate stage first)"
        )
    joints = read_joints(joints_path)
    meshes = read_prediction_meshes(run.mesh_dir)
    return joints, meshes, read_nvs_pairs(run.nvs_dir)
