"""End to end: the init on captures rendered by structuregs.capture.render (MuJoCo, 64x64)."""

import numpy as np
import pytest
import trimesh

from structuregs.model.init import InitConfig, initialize_parts


def _render(tmp_path_factory, name: str, depth: bool = False):
    render = pytest.importorskip("structuregs.capture.render")
    from structuregs.capture.io import read_capture

    out = tmp_path_factory.mktemp(name) / "capture"
    render.render_capture(
        f"builtin:{name}",
        out,
        render.RenderConfig(
            views=20, width=64, height=64, progress=False, depth=depth, part_labels=False
        ),
    )
    return read_capture(out)


def _gt_state1_vertices(cap, part_name: str, samples: int = 0) -> np.ndarray:
    """GT part vertices (or ``samples`` seeded surface samples) moved to state 1."""
    from scipy.spatial.transform import Rotation

    part = next(p for p in cap.gt.parts if p.name == part_name)
    joint = cap.gt.joint(part.joint)
    mesh = trimesh.load(part.mesh, force="mesh")
    v = (
        np.asarray(mesh.vertices)
        if not samples
        else np.asarray(trimesh.sample.sample_surface(mesh, samples, seed=0)[0])
    )
    if joint.type == "prismatic":
        return v + joint.amount * joint.axis
    R = Rotation.from_rotvec(joint.amount * joint.axis).as_matrix()
    return (v - joint.pivot) @ R.T + joint.pivot


@pytest.fixture(scope="module")
def drawer(tmp_path_factory):
    return _render(tmp_path_factory, "drawer")


def test_builtin_drawer(drawer):
    res = initialize_parts(drawer, InitConfig(resolution=48))
    d = res.diagnostics
    assert res.num_parts == 2 and d["moving_state"] == 1
    vox = d["voxel_size"]
    v1 = _gt_state1_vertices(drawer, "drawer")
    base_v = np.asarray(
        trimesh.load(
            next(p for p in drawer.gt.parts if p.name == "base").mesh, force="mesh"
        ).vertices
    )
    front = base_v[:, 1].min()
    # the part's box covers the drawer where it sticks out of the cabinet at state 1
    out = v1[v1[:, 1] < front - d["motion_threshold"]]
    assert len(out) > 8
    assert res.boxes[1].contains(out, pad=1.5 * vox).mean() > 0.95
    # and the base box covers the cabinet
    assert res.boxes[0].contains(base_v, pad=1.5 * vox).mean() > 0.95
    # the init box is at most a few voxels wider than the drawer (x is the drawer's width)
    assert res.boxes[1].half_extents[0] < 0.5 * np.ptp(v1[:, 0]) + 4 * vox


def test_builtin_lid_box(tmp_path_factory):
    cap = _render(tmp_path_factory, "lid_box")
    res = initialize_parts(cap, InitConfig(resolution=48))
    d = res.diagnostics
    assert res.num_parts == 2 and d["moving_state"] == 1
    v1 = _gt_state1_vertices(cap, "lid", samples=4000)
    # the lid near its hinge is within the motion threshold of the box: not a moving point
    hinge_z = cap.gt.joint("lid_hinge").pivot[2]
    visible = v1[v1[:, 2] > hinge_z + d["motion_threshold"] + d["voxel_size"]]
    assert len(visible) > 0.5 * len(v1)
    lid_box = res.boxes[1]
    assert lid_box.contains(visible, pad=1.5 * d["voxel_size"]).mean() > 0.95
    assert np.linalg.norm(lid_box.center - visible.mean(0)) < 0.05


def test_partnet_storage_40147_with_depth(tmp_path_factory, partnet_dir):
    """A door under a drawer: the two touch and DBSCAN merges them; num_parts=3 cuts them apart."""
    render = pytest.importorskip("structuregs.capture.render")
    from structuregs.capture.io import read_capture

    out = tmp_path_factory.mktemp("pn40147") / "capture"
    render.render_capture(
        partnet_dir / "sapien_storage_40147" / "mobility.urdf",
        out,
        render.RenderConfig(
            views=30, width=128, height=128, progress=False, depth=True, part_labels=False
        ),
    )
    cap = read_capture(out)
    res = initialize_parts(cap, InitConfig(num_parts=3))
    vox = res.diagnostics["voxel_size"]
    gt = {p.name: _gt_state1_vertices(cap, p.name, samples=3000) for p in cap.gt.parts if p.movable}
    joint_type = {p.name: cap.gt.joint(p.joint).type for p in cap.gt.parts if p.movable}
    cover = {
        n: [float(b.contains(v, pad=vox).mean()) for b in res.boxes[1:]] for n, v in gt.items()
    }
    door = next(n for n, t in joint_type.items() if t == "revolute")
    drawer = next(n for n, t in joint_type.items() if t == "prismatic")
    # one box per part (the drawer's box covers the part that sticks out: about half of it)
    assert max(cover[door]) > 0.7 and max(cover[drawer]) > 0.4
    assert int(np.argmax(cover[door])) != int(np.argmax(cover[drawer]))
