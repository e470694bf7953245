"""End to end: every PartNet object in ../shared/assets/partnet and every built-in renders both
states; the ground truth matches an independent forward-kinematics computation (yourdfpy)."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from structuregs.capture.assets import resolve_asset
from structuregs.capture.builtins import list_builtins
from structuregs.capture.io import read_capture, write_capture
from structuregs.capture.render import RenderConfig, render_capture
from structuregs.capture.render_cameras import hemisphere_cameras
from tests.conftest import PARTNET, PARTNET_OBJECTS

ASSETS = [f"partnet:{n}" for n in PARTNET_OBJECTS] + [f"builtin:{n}" for n in list_builtins()]
N_VIEWS, SIZE = 8, 64
CFG = RenderConfig(
    views=N_VIEWS, width=SIZE, height=SIZE, depth=True, same_cameras=True, progress=False
)
GT_TOL = 1e-6  # the brief's tolerance: exact kinematics up to float printing
BASE_TOL = 2.0  # 8-bit levels: base pixels away from moving edges must not change
BASE_OUTLIERS = 0.005  # fraction allowed above 10 levels: sub-pixel parts seen edge-on are missed
# by the (single-sample) segmentation pass but blended into the (multisampled) color pass


def _spec(name: str) -> str:
    return str(PARTNET / name.split(":", 1)[1]) if name.startswith("partnet:") else name


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    cache = {}

    def get(name: str) -> Path:
        if name not in cache:
            out = tmp_path_factory.mktemp("cap") / name.replace(":", "_")
            cache[name] = render_capture(_spec(name), out, CFG)
        return cache[name]

    return get


@pytest.mark.parametrize("name", ASSETS)
def test_renders_both_states_with_masks_and_motion(rendered, name):
    cap = read_capture(rendered(name))
    assert [s.name for s in cap.states] == ["start", "end"]
    assert len(cap.start) == len(cap.end) == N_VIEWS
    n_moving = n_changed = 0
    base_diffs = []
    for v0, v1 in zip(cap.start.views, cap.end.views):
        assert v0.rgb.shape == (SIZE, SIZE, 3) and v0.mask.dtype == bool
        assert v0.mask.sum() > 50 and v1.mask.sum() > 50, "object must be visible in every view"
        assert np.array_equal(v0.mask, v0.part_labels > 0)
        for m in (v0.mask, v1.mask):  # default framing keeps the whole object in view
            assert not (m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())
        assert (v0.rgb[~v0.mask] == 0).all()
        l0, l1 = v0.part_labels, v1.part_labels
        d = np.abs(v0.rgb.astype(int) - v1.rgb.astype(int)).max(-1)
        moving = (l0 > 1) | (l1 > 1)
        n_moving += int(moving.sum())
        n_changed += int(((l0 != l1) | (d > 10))[moving].sum())
        # base in both states and away from any moving/background edge (MSAA blends edge colors)
        other = binary_dilation((l0 != 1) | (l1 != 1), iterations=1)
        stable_base = (l0 == 1) & (l1 == 1) & ~other
        base_diffs.append(d[stable_base])
    assert n_moving > 0, "a movable part must be visible"
    assert n_changed / n_moving > 0.3, f"only {n_changed}/{n_moving} moving-part pixels changed"
    base = np.concatenate(base_diffs)
    assert base.size > 50  # the closed laptop hides most of its base
    assert np.quantile(base, 0.99) <= BASE_TOL, (
        f"base pixels changed: 99% quantile {np.quantile(base, 0.99)}"
    )
    assert (base > 10).mean() <= BASE_OUTLIERS


def _yourdfpy_joints(urdf_path: Path, start: dict, end: dict) -> dict:
    """Independent GT: joint axis and origin in the URDF world at the start configuration."""
    import yourdfpy

    robot = yourdfpy.URDF.load(
        str(urdf_path),
        load_meshes=False,
        build_collision_scene_graph=False,
        load_collision_meshes=False,
    )
    cfg = {n: start.get(n, 0.0) for n in robot.actuated_joint_names}
    robot.update_cfg(cfg)
    out = {}
    for name, j in robot.joint_map.items():
        if j.type not in ("revolute", "prismatic") or j.limit.upper <= j.limit.lower:
            continue  # fixed, or locked by a zero range
        # child frame = joint frame moved by q_start; its origin lies on a revolute axis, and for
        # a prismatic joint it is the joint origin carried by the moving part
        T = robot.get_transform(j.child, robot.base_link)
        axis = T[:3, :3] @ (np.asarray(j.axis) / np.linalg.norm(j.axis))
        out[name] = dict(
            type=j.type,
            axis=axis,
            pivot=T[:3, 3],
            child=j.child,
            amount=end[name] - start[name],
            lower=j.limit.lower - start[name],
            upper=j.limit.upper - start[name],
        )
    return out


@pytest.mark.parametrize("name", ASSETS)
def test_gt_joints_match_independent_fk(rendered, name):
    out = rendered(name)
    gt = json.loads((out / "gt.json").read_text())
    urdf = resolve_asset(_spec(name))
    start, end = gt["joint_values"]["start"], gt["joint_values"]["end"]
    ref = _yourdfpy_joints(urdf, start, end)
    assert sorted(ref) == sorted(j["name"] for j in gt["joints"])
    for j in gt["joints"]:
        r = ref[j["name"]]
        assert j["type"] == r["type"] and j["child"] == r["child"]
        np.testing.assert_allclose(j["axis"], r["axis"], atol=GT_TOL)
        np.testing.assert_allclose(j["pivot"], r["pivot"], atol=GT_TOL)
        assert abs(j["amount"] - r["amount"]) < GT_TOL
        assert abs(j["lower"] - r["lower"]) < GT_TOL and abs(j["upper"] - r["upper"]) < GT_TOL
        # default end state: half of each joint's range, start at the lower limit
        assert abs(j["amount"] - 0.5 * (r["upper"] - r["lower"])) < GT_TOL
        assert abs(j["lower"]) < GT_TOL
    parts = {p["name"]: p for p in gt["parts"]}
    assert parts["base"]["movable"] is False
    for j in gt["joints"]:
        assert parts[j["child"]]["movable"] and parts[j["child"]]["joint"] == j["name"]
        assert (out / parts[j["child"]]["mesh"]).is_file()


@pytest.mark.parametrize("name", ["partnet:sapien_storage_40147", "builtin:two_door"])
def test_round_trip_cameras_and_projection(rendered, name, tmp_path):
    out = rendered(name)
    cap = read_capture(out)
    meta = json.loads((out / "capture.json").read_text())
    # cameras read back equal the ones the renderer drew (recomputed here from the same seed)
    fx = 1111.1 * SIZE / 800
    K = np.array([[fx, 0, SIZE / 2], [0, fx, SIZE / 2], [0, 0, 1.0]])
    cams = hemisphere_cameras(
        N_VIEWS,
        np.array(meta["object_center"]),
        CFG.radius * meta["object_radius"],
        K,
        SIZE,
        SIZE,
        seed=CFG.seed,
    )
    for v, c in zip(cap.start.views, cams):
        np.testing.assert_allclose(v.camera.K, c.K, atol=1e-12)
        np.testing.assert_allclose(v.camera.viewmat, c.viewmat, atol=1e-9)
    # GT mesh vertices (state 0) project inside the start masks (2-pixel tolerance at edges and acute corners; a
    # few vertices of sub-pixel features, e.g. a panel seen edge-on at 64 px, are not rasterized)
    import trimesh
    from scipy.spatial import cKDTree

    inside = total = 0
    meshes = [trimesh.load(p.mesh, process=False) for p in cap.gt.parts]
    for mesh in meshes:
        for v in cap.start.views:
            pix, z = v.camera.project(mesh.vertices)
            ij = np.floor(pix).astype(int)
            ok = (z > 0) & (ij[:, 0] >= 0) & (ij[:, 0] < SIZE) & (ij[:, 1] >= 0) & (ij[:, 1] < SIZE)
            m = binary_dilation(v.mask, structure=np.ones((3, 3)), iterations=2)
            inside += int(m[ij[ok, 1], ij[ok, 0]].sum())
            total += int(ok.sum())
    assert total > 1000 and inside >= 0.998 * total, (inside, total)
    # rendered depth back-projects onto the GT surface
    surface = cKDTree(
        np.vstack([trimesh.sample.sample_surface(m, 50000, seed=0)[0] for m in meshes])
    )
    for v in cap.start.views[:2]:
        ys, xs = np.nonzero(v.mask)
        z = v.depth[ys, xs].astype(np.float64)
        rays = np.stack([xs + 0.5, ys + 0.5, np.ones_like(xs)], 1) @ np.linalg.inv(v.camera.K).T
        pts = (rays * z[:, None] - v.camera.viewmat[:3, 3]) @ v.camera.viewmat[:3, :3]
        dist = surface.query(pts)[0] / meta["object_radius"]
        assert np.median(dist) < 0.01 and np.quantile(dist, 0.95) < 0.03, (
            np.median(dist),
            np.quantile(dist, 0.95),
        )
    # write_capture(read_capture(x)) reproduces images, masks, depth and cameras exactly
    again = read_capture(write_capture(cap, tmp_path / "copy"))
    for a, b in zip(cap.end.views, again.end.views):
        assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.mask, b.mask)
        assert np.array_equal(a.depth, b.depth) and np.array_equal(a.part_labels, b.part_labels)
        assert np.array_equal(a.camera.viewmat, b.camera.viewmat) and np.array_equal(
            a.camera.K, b.camera.K
        )
    assert [j.name for j in again.gt.joints] == [j.name for j in cap.gt.joints]
    np.testing.assert_array_equal(again.gt.joints[0].axis, cap.gt.joints[0].axis)
