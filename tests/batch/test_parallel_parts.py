"""Per-part stages inside one run: TSDF fusion per part and CoACD per link, side by side within the
cores given, give exactly what one at a time gives."""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np
import pytest
import trimesh

from exporters.collision import PRESETS, decompose_links
from structuregs.batch.cores import CORES_ENV, cores_given, parallel_map
from structuregs.mesh import MeshConfig, extract_part_meshes, hemisphere_cameras
from structuregs.mesh.synthetic import gaussians_on_mesh
from structuregs.model.types import FitResult, FittedPart, OrientedBox, RigidMotion


def test_cores_given_reads_the_batch_share(monkeypatch):
    monkeypatch.setenv(CORES_ENV, "3")
    assert cores_given() == 3
    monkeypatch.setenv(CORES_ENV, "zero")
    assert cores_given() >= 1  # an unusable value falls back to the machine's CPUs


def test_parallel_map_keeps_order_runs_side_by_side_and_raises_after_all_finish():
    active, peak, lock = [0], [0], threading.Lock()

    def slow(x):
        with lock:
            active[0] += 1
            peak[0] = max(peak[0], active[0])
        time.sleep(0.05 * (3 - x))  # later items finish first
        with lock:
            active[0] -= 1
        return x * x

    assert parallel_map(slow, [0, 1, 2], workers=3) == [0, 1, 4]
    assert peak[0] == 3
    finished = []

    def fail_one(x):
        time.sleep(0.02 * x)
        finished.append(x)
        if x == 0:
            raise ValueError("part 0")
        return x

    with pytest.raises(ValueError, match="part 0"):
        parallel_map(fail_one, [0, 1, 2], workers=2)
    assert sorted(finished) == [0, 1, 2]  # no thread left running


def _two_part_fit():
    base = trimesh.creation.box([0.3, 0.3, 0.1])
    base.apply_translation([0, 0, 0.05])
    lid = trimesh.creation.box([0.2, 0.2, 0.04])
    lid.apply_translation([0, 0, 0.16])
    parts = []
    for k, (name, mesh, color) in enumerate(
        (("base", base, (0.3, 0.3, 0.9)), ("lid", lid, (0.9, 0.2, 0.2)))
    ):
        box = OrientedBox(mesh.bounds.mean(0), np.eye(3), (mesh.extents / 2) * 1.03)
        parts.append(
            FittedPart(
                k,
                name,
                k == 0,
                box,
                RigidMotion.identity(),
                gaussians_on_mesh(mesh, 1200, color, seed=k),
            )
        )
    return FitResult(parts)


def test_tsdf_parts_in_parallel_match_one_at_a_time():
    fit = _two_part_fit()
    cams = hemisphere_cameras(8, center=(0, 0, 0.1), radius=1.2, width=48, height=48, fov_deg=45)
    cfg = MeshConfig(voxel_fraction=1 / 40, face_budget=1500, use_state1=False)
    serial = extract_part_meshes(fit, cams, None, cfg, workers=1)
    parallel = extract_part_meshes(fit, cams, None, cfg, workers=2)
    assert list(parallel) == ["base", "lid"]
    for name in serial:
        assert np.array_equal(serial[name].vertices, parallel[name].vertices), name
        assert np.array_equal(serial[name].faces, parallel[name].faces), name
    assert parallel["lid"].vertices[:, 2].min() > 0.11  # each part kept to its own box


def test_coacd_links_in_parallel_match_one_at_a_time():
    cross = trimesh.boolean.union(
        [trimesh.creation.box([0.3, 0.04, 0.04]), trimesh.creation.box([0.04, 0.3, 0.04])]
    )
    meshes = {"arm": cross, "knob": trimesh.creation.cylinder(0.03, 0.05, sections=16)}
    cfg = replace(PRESETS["quick"], threshold=0.05, use_cache=False)
    serial, _ = decompose_links(meshes, replace(cfg, workers=1))
    parallel, report = decompose_links(meshes, replace(cfg, workers=2))
    assert list(parallel) == ["arm", "knob"]
    assert {r.method for r in report.links.values()} == {"coacd"}
    assert len(parallel["arm"]) >= 2  # a cross is not convex
    for name in serial:
        assert len(serial[name]) == len(parallel[name])
        for a, b in zip(serial[name], parallel[name]):
            assert np.allclose(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
