import dataclasses
import json

import numpy as np
import pytest
from _init_synth import CABINET, DRAWER, DRAWER_TRAVEL, aabb, box_capture, drawer_capture, moved
from scipy.spatial.transform import Rotation

from structuregs.errors import FitError
from structuregs.model.init import (
    InitConfig,
    boxes_to_tensors,
    canonicalize_box,
    fit_box,
    initialize_parts,
    split_cluster,
)
from structuregs.model.types import OrientedBox


def _box_points(box: OrientedBox, n=4000, seed=0):
    u = np.random.default_rng(seed).uniform(-1, 1, (n, 3))
    return box.center + (u * box.half_extents) @ box.rotation.T


@pytest.fixture(scope="module")
def drawer_hull():
    cap = drawer_capture(n_views=16, size=64)
    return cap, initialize_parts(cap, InitConfig(resolution=48))


def test_drawer_from_hull(drawer_hull):
    _, res = drawer_hull
    d = res.diagnostics
    vox = d["voxel_size"]
    assert res.num_parts == 2
    # the drawer is hidden inside the cabinet at state 0: its cue comes from state 1
    assert d["moving_state"] == 1 and d["part_init_state"] == [1]
    assert d["n_moving"][0] < 0.01 * d["n_moving"][1]
    base, part = res.boxes
    # base ~ cabinet in x-y (the bottom is loose: no camera looks from below)
    assert np.all(base.contains(CABINET.corners(), pad=1e-9 + vox))
    assert (
        np.abs(
            np.diff(
                np.abs(base.corners()[:, :2] - CABINET.center[:2]).max(0) - CABINET.half_extents[:2]
            )
        ).max()
        < 4 * vox
    )
    assert np.abs(base.half_extents[:2] - CABINET.half_extents[:2]).max() < 4 * vox
    # part ~ the protruding piece of the drawer at state 1, upright
    drawer1 = moved(DRAWER, np.eye(3), DRAWER_TRAVEL)
    protruding = aabb((-0.18, -0.375, 0.02), (0.18, -0.175 - d["motion_threshold"], 0.27))
    assert part.contains(protruding.corners(), pad=1.5 * vox).all()
    assert abs(part.center[0] - drawer1.center[0]) < 2 * vox
    assert abs((part.center[1] - part.half_extents[1]) - (-0.375)) < 2 * vox  # front face
    assert abs(part.rotation[2, 2]) > 0.999
    # only voxels the cameras see are classified: no phantom wedge under the drawer, and the box
    # does not reach back into the cabinet
    bottom, top = part.center[2] - part.half_extents[2], part.center[2] + part.half_extents[2]
    assert drawer1.center[2] - drawer1.half_extents[2] - 3 * vox < bottom
    assert top < drawer1.center[2] + drawer1.half_extents[2] + 3 * vox
    assert part.center[1] + part.half_extents[1] < CABINET.center[1] - CABINET.half_extents[1] + vox
    # T1 = identity, labels consistent with the box
    for m in res.motions:
        assert np.allclose(m.R, np.eye(3)) and np.allclose(m.t, 0)
    p1, l1 = res.points[1], res.labels[1]
    assert (l1 == 1).sum() == d["cluster_sizes"][0]
    assert part.contains(p1[l1 == 1], pad=1e-6).all()
    assert (res.motion_cue[1][l1 == 1] > d["motion_threshold"]).all()
    assert json.loads(json.dumps(d))["moving_state"] == 1  # diagnostics are plain JSON
    s, R, t = boxes_to_tensors(res.boxes)
    assert s.shape == (2, 3) and R.shape == (2, 3, 3) and t.shape == (2, 3)


def test_drawer_from_depth_has_no_phantom_bottom():
    cap = drawer_capture(n_views=16, size=64, depth=True)
    res = initialize_parts(cap, InitConfig(resolution=48))
    d = res.diagnostics
    assert d["point_source"] == "hull+depth" and res.num_parts == 2
    vox = d["voxel_size"]
    base, part = res.boxes
    # depth sees the surfaces: the base box now matches the cabinet in z too
    assert np.abs(base.center - CABINET.center).max() < 2 * vox
    assert np.abs(base.half_extents - CABINET.half_extents).max() < 2 * vox
    assert part.center[1] < -0.2 and abs(part.rotation[2, 2]) > 0.999
    # all hull voxels give a taller base (the phantom under the object); depth, or keeping only
    # the hull voxels that cameras see, remove most of it
    hull_all = initialize_parts(
        cap, InitConfig(resolution=48, point_source="hull", hull_points="all")
    )
    hull_vis = initialize_parts(cap, InitConfig(resolution=48, point_source="hull"))
    assert hull_all.boxes[0].half_extents[2] > base.half_extents[2] + 2 * vox
    assert hull_vis.boxes[0].half_extents[2] < hull_all.boxes[0].half_extents[2] - vox


def test_revolute_door_gets_a_rotated_box():
    door0 = aabb((-0.2, -0.2, 0.0), (0.2, -0.18, 0.4))  # front panel of a cabinet
    body = aabb((-0.2, -0.18, 0.0), (0.2, 0.2, 0.4))
    hinge = np.array([0.2, -0.2, 0.0])
    R = Rotation.from_rotvec([0, 0, np.radians(60)]).as_matrix()  # swings open (outwards) around z
    door1 = moved(door0, R, hinge - R @ hinge)
    cap = box_capture([body, door0], [body, door1], n_views=20, size=64, depth=True)
    res = initialize_parts(cap)
    assert res.num_parts == 2 and res.diagnostics["moving_state"] == 1
    part = res.boxes[1]
    thin = np.argmin(part.half_extents)
    normal = part.rotation[:, thin]
    expect = R @ np.array([0.0, 1.0, 0.0])  # the door's normal after opening
    assert abs(normal @ expect) > np.cos(np.radians(8))
    assert np.linalg.norm(part.center - door1.center) < 0.05


def test_two_drawers_and_num_parts():
    # with depth: a hull alone fills the slot between two pulled-out drawers and merges them
    top = aabb((-0.18, -0.175, 0.32), (0.18, 0.15, 0.56))
    bottom = aabb((-0.18, -0.175, 0.04), (0.18, 0.15, 0.28))
    body = aabb((-0.2, -0.175, 0.0), (0.2, 0.175, 0.6))
    out = np.array([0.0, -0.22, 0.0])
    cap = box_capture(
        [body, top, bottom],
        [body, moved(top, np.eye(3), out), moved(bottom, np.eye(3), 0.8 * out)],
        n_views=16,
        size=64,
        depth=True,
    )
    res = initialize_parts(cap, InitConfig(resolution=48))
    assert res.num_parts == 3
    zs = sorted(b.center[2] for b in res.boxes[1:])
    assert zs[0] < 0.3 < zs[1]
    assert initialize_parts(cap, InitConfig(resolution=48, num_parts=3)).num_parts == 3
    two = initialize_parts(cap, InitConfig(resolution=48, num_parts=2))  # keeps the largest cluster
    assert two.num_parts == 2 and two.diagnostics["cluster_sizes"][0] == max(
        res.diagnostics["cluster_sizes"]
    )
    with pytest.raises(
        FitError, match=r"num_parts=4 asks for 3 movable.*2 moving cluster\(s\) in state 1"
    ):
        initialize_parts(cap, InitConfig(resolution=48, num_parts=4))


def test_bad_inputs_are_clear_errors(drawer_hull):
    cap, _ = drawer_hull
    v = cap.end.views[3]
    empty = dataclasses.replace(v, mask=np.zeros_like(v.mask))
    bad = dataclasses.replace(
        cap,
        states=(
            cap.start,
            dataclasses.replace(cap.end, views=cap.end.views[:3] + [empty] + cap.end.views[4:]),
        ),
    )
    with pytest.raises(FitError, match=r"state 'end', view '0003': the object mask is empty"):
        initialize_parts(bad)
    same = dataclasses.replace(cap, states=(cap.start, cap.start))
    with pytest.raises(FitError, match="no moving points found"):
        initialize_parts(same, InitConfig(resolution=24))
    no_views = dataclasses.replace(cap, states=(cap.start, dataclasses.replace(cap.end, views=[])))
    with pytest.raises(FitError, match=r"state 1 \('end'\) has no views"):
        initialize_parts(no_views)
    with pytest.raises(FitError, match="num_parts counts the base"):
        initialize_parts(cap, InitConfig(num_parts=1))
    with pytest.raises(FitError, match="no depth maps"):
        initialize_parts(cap, InitConfig(point_source="depth"))
    with pytest.raises(FitError, match="no moving part found"):
        initialize_parts(cap, InitConfig(resolution=24, min_cluster_points=10**7))


def test_moving_state_options(drawer_hull):
    cap, auto = drawer_hull
    both = initialize_parts(cap, InitConfig(resolution=48, moving_state="both"))
    assert both.num_parts == 2 and both.diagnostics["moving_state"] == "both"
    assert np.allclose(
        both.boxes[1].center, auto.boxes[1].center, atol=2 * auto.diagnostics["voxel_size"]
    )
    with pytest.raises(FitError, match="no moving part found"):
        initialize_parts(cap, InitConfig(resolution=32, moving_state=0))  # hidden at state 0


def test_fit_box_recovers_rotated_boxes():
    rng = np.random.default_rng(0)
    for k in range(5):
        R = Rotation.random(random_state=k).as_matrix()
        truth = OrientedBox(rng.normal(size=3), R, rng.uniform(0.1, 0.5, 3))
        box = fit_box(_box_points(truth, seed=k), method="obb")
        assert np.allclose(np.sort(box.half_extents), np.sort(truth.half_extents), atol=0.01)
        assert np.allclose(box.center, truth.center, atol=0.01)
        assert truth.contains(box.corners(), pad=0.03).all()
        assert np.linalg.det(box.rotation) == pytest.approx(1.0)


def test_fit_box_auto_prefers_upright_for_skewed_hulls_but_keeps_tilted_slabs():
    # an upright box plus a sheared "shadow" wedge under it, as a hull from above gives
    box = aabb((-0.2, -0.3, 0.0), (0.2, 0.0, 0.25))
    pts = _box_points(box)
    wedge = pts[pts[:, 2] < 0.05].copy()
    wedge[:, 2] -= 0.08 * (wedge[:, 1] + 0.3) / 0.3
    cloud = np.concatenate([pts, wedge])
    auto = fit_box(cloud)
    assert abs(auto.rotation[2, 2]) > 0.999
    # a lid opened by 54 degrees: much tighter in its own frame -> tilted box
    R = Rotation.from_rotvec([np.radians(54), 0, 0]).as_matrix()
    lid = OrientedBox(np.zeros(3), R, np.array([0.175, 0.125, 0.006]))
    tilted = fit_box(_box_points(lid))
    assert tilted.half_extents.min() < 0.01
    assert fit_box(_box_points(lid), method="upright").half_extents.min() > 0.05


def test_canonicalize_box_is_the_same_box():
    R = Rotation.from_rotvec([0.1, 2.5, -0.4]).as_matrix()
    box = OrientedBox(np.array([0.1, 0.2, 0.3]), R, np.array([0.1, 0.2, 0.3]))
    c = canonicalize_box(box)

    def key(b):
        return np.sort(np.round(b.corners(), 9).view("f8,f8,f8"), axis=0)

    assert np.array_equal(key(c), key(box))
    assert np.trace(c.rotation) >= np.trace(R) - 1e-12
    assert np.allclose(canonicalize_box(c).rotation, c.rotation)


def test_split_cluster_separates_touching_boxes_only():
    door = aabb((-0.2, -0.3, 0.0), (0.2, -0.28, 0.4))  # thin slab
    drawer = aabb((-0.2, -0.5, 0.4), (0.2, -0.28, 0.55))  # box on top of it, touching
    pts = np.concatenate([_box_points(door, 3000, 1), _box_points(drawer, 3000, 2)])
    a, b, ratio = split_cluster(pts, 30)
    assert ratio < 0.5
    tops = sorted([pts[a][:, 2].mean(), pts[b][:, 2].mean()])
    assert tops[0] < 0.4 < tops[1]
    sides = [pts[a], pts[b]]
    for piece, box in zip(sorted(sides, key=lambda p: p[:, 2].mean()), (door, drawer)):
        assert box.contains(piece, pad=0.01).mean() > 0.98
    single = _box_points(aabb((0, 0, 0), (0.3, 0.2, 0.1)), 3000, 3)
    assert split_cluster(single, 30)[2] > 0.9
    assert split_cluster(single[:50], 30) is None


def test_num_parts_splits_merged_hull_clusters():
    # two drawers pulled out by different amounts one above the other: a hull fills the slot
    # between them and merges them into an L; num_parts=3 cuts it into two boxes. (An L has two
    # near-equal cuts, so which one is not asserted; pulled out by the same amount the drawers
    # form one box, no cut helps, and the init raises FitError.)
    top = aabb((-0.18, -0.175, 0.32), (0.18, 0.15, 0.56))
    bottom = aabb((-0.18, -0.175, 0.04), (0.18, 0.15, 0.28))
    body = aabb((-0.2, -0.175, 0.0), (0.2, 0.175, 0.6))
    out = np.array([0.0, -0.24, 0.0])
    cap = box_capture(
        [body, top, bottom],
        [body, moved(top, np.eye(3), out), moved(bottom, np.eye(3), 0.45 * out)],
        n_views=16,
        size=64,
    )
    auto = initialize_parts(cap, InitConfig(resolution=48))
    assert auto.num_parts == 2  # merged
    res = initialize_parts(cap, InitConfig(resolution=48, num_parts=3))
    assert res.num_parts == 3 and len(res.diagnostics["cluster_splits"]["1"]) == 1
    merged = auto.boxes[1]
    vox = res.diagnostics["voxel_size"]
    assert all(merged.contains(b.corners(), pad=vox).all() for b in res.boxes[1:])
    two = sum(np.prod(2 * b.half_extents) for b in res.boxes[1:])
    assert two < 0.75 * np.prod(2 * merged.half_extents)
    # the far end of the top drawer is in one of the two boxes
    far = np.array([0.0, top.center[1] - top.half_extents[1] + out[1] + vox, top.center[2]])
    assert any(b.contains(far[None], pad=vox)[0] for b in res.boxes[1:])
    same = box_capture(
        [body, top, bottom],
        [body, moved(top, np.eye(3), out), moved(bottom, np.eye(3), out)],
        n_views=12,
        size=48,
    )
    with pytest.raises(FitError, match="num_parts=3 asks for 2 movable"):
        initialize_parts(same, InitConfig(resolution=40, num_parts=3))
