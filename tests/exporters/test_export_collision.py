"""CoACD wrapper (caps, cache, fallback on timeout or crash) and mass properties from hulls."""

from __future__ import annotations

import dataclasses
import xml.sax.saxutils  # noqa: F401

import numpy as np
import pytest
import trimesh
from _export_helpers import TEST_COLLISION

from exporters import collision
from exporters.collision import decompose, decompose_links
from exporters.inertia import TRIANGLE_MARGIN, fmt, mass_properties, writable_inertia
from structuregs.errors import ExportError


def _l_shape() -> trimesh.Trimesh:
    a = trimesh.creation.box(extents=(0.4, 0.1, 0.1))
    b = trimesh.creation.box(extents=(0.1, 0.4, 0.1))
    b.apply_translation((0.15, 0.15, 0.0))
    return trimesh.boolean.union([a, b], engine="manifold")


@pytest.fixture()
def cfg(tmp_path):
    return dataclasses.replace(
        TEST_COLLISION, max_convex_hull=3, max_ch_vertex=16, cache_dir=str(tmp_path / "cache")
    )


def test_caps_cache_and_determinism(cfg):
    mesh = _l_shape()
    first = decompose(mesh, "L", cfg)
    assert first.report.method == "coacd"
    assert 2 <= len(first.hulls) <= 3  # an L is not convex, and the cap holds
    assert all(len(h.vertices) <= 16 for h in first.hulls)
    assert all(h.is_convex and h.is_watertight for h in first.hulls)
    # the hulls cover the L: their union has at least the L's volume, and not much more
    union = trimesh.boolean.union(first.hulls, engine="manifold")
    assert mesh.volume * 0.999 <= union.volume <= mesh.volume * 1.5
    again = decompose(mesh, "L", cfg)
    assert again.report.method == "coacd (cached)"
    for a, b in zip(first.hulls, again.hulls):
        np.testing.assert_array_equal(a.vertices, b.vertices)
    fresh = decompose(mesh, "L", dataclasses.replace(cfg, use_cache=False))
    assert fresh.report.method == "coacd"
    for a, b in zip(first.hulls, fresh.hulls):  # seeded: same hulls without the cache
        np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-9)


def test_timeout_falls_back_to_convex_hull(cfg):
    mesh = _l_shape()
    res = decompose(mesh, "L", dataclasses.replace(cfg, timeout_s=0.01, use_cache=False))
    assert res.report.method == "convex hull (fallback)"
    assert "timed out" in res.report.message
    assert len(res.hulls) == 1
    assert res.hulls[0].volume == pytest.approx(mesh.convex_hull.volume, rel=1e-9)


def test_crash_falls_back(cfg, monkeypatch):
    # A worker that dies (CoACD aborting looks the same to the parent: non-zero exit).
    monkeypatch.setattr(collision.sys, "executable", "/bin/false")
    res = decompose(_l_shape(), "L", dataclasses.replace(cfg, use_cache=False))
    assert res.report.method == "convex hull (fallback)"
    assert "exited with code 1" in res.report.message


def test_links_in_parallel_keep_order(cfg):
    meshes = {"b": _l_shape(), "a": trimesh.creation.box(extents=(0.1, 0.2, 0.3))}
    hulls, report = decompose_links(meshes, cfg)
    assert list(hulls) == ["b", "a"] and list(report.links) == ["b", "a"]
    assert report.links["a"].hull_count == 1
    assert "a: 1 hulls" in report.summary()


@pytest.mark.parametrize(
    "mesh,pattern",
    [
        (trimesh.Trimesh(), "mesh is empty"),
        (trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], process=False), "flat"),
        (
            trimesh.Trimesh(
                [[0, 0, 0], [1, 0, 0], [np.nan, 1, 0], [0, 0, 1]],
                [[0, 1, 2], [0, 1, 3]],
                process=False,
            ),
            "NaN",
        ),
    ],
)
def test_bad_mesh_rejected_before_coacd(mesh, pattern, cfg):
    with pytest.raises(ExportError, match=f"part 'door': .*{pattern}"):
        decompose_links({"base": trimesh.creation.box(), "door": mesh}, cfg)


def test_mass_properties_of_overlapping_hulls_use_the_union():
    a = trimesh.creation.box(extents=(0.4, 0.1, 0.1))
    b = trimesh.creation.box(extents=(0.1, 0.4, 0.1))
    b.apply_translation((0.15, 0.15, 0.0))  # overlaps a in a 0.1 x 0.1 x 0.1 block
    mp = mass_properties([a, b], "L", density=1000.0)
    assert mp.method == "union"
    # manifold3d works in float32-ish precision: 1e-6 relative
    assert mp.volume == pytest.approx(0.004 + 0.004 - 0.001, rel=1e-6)
    assert mp.mass == pytest.approx(7.0, rel=1e-6)
    ref = _l_shape().mass_properties
    np.testing.assert_allclose(mp.com, ref.center_mass, atol=1e-7)
    np.testing.assert_allclose(mp.inertia, ref.inertia * 1000.0, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize(
    "inertia",
    [
        np.diag([1.0, 1.0, 2.0]),  # flat lamina: a + b == c exactly
        np.diag(
            [0.123456789012, 0.876543210987, 0.999999999999]
        ),  # a + b - c = 1e-12, lost in rounding
        np.array([[0.5, 0.2, 0.0], [0.2, 0.5, 0.0], [0.0, 0.0, 1.0]]),  # rotated lamina
    ],
)
def test_writable_inertia_keeps_triangle_margin_and_mujoco_accepts(inertia, tmp_path):
    import mujoco

    out = writable_inertia(inertia)
    a, b, c = np.linalg.eigvalsh(out)
    assert a + b - c >= TRIANGLE_MARGIN * (a + b + c) * 0.999
    assert np.abs(out - inertia).max() <= 1e-5 * np.trace(inertia)  # physics barely changes
    full = " ".join(
        fmt(x) for x in [out[0, 0], out[1, 1], out[2, 2], out[0, 1], out[0, 2], out[1, 2]]
    )
    xml = (
        f'<mujoco><worldbody><body><joint type="hinge"/><inertial pos="0 0 0" mass="1" '
        f'fullinertia="{full}"/></body></worldbody></mujoco>'
    )
    mujoco.MjModel.from_xml_string(xml)  # raises on a triangle violation
    # MuJoCo does reject a violation as small as 5e-4 of the trace: the margin matters.
    with pytest.raises(ValueError, match=r"A \+ B >= C"):
        mujoco.MjModel.from_xml_string(xml.replace(full, "1 1 2.002 0 0 0"))
