"""A drawer's collision hulls leave its inside empty: a 3 cm, 50 g box dropped into the opened
drawer comes to rest on the drawer's floor in MuJoCo, for the true panels of the demo drawer and
for a drawer fused from depth views (TSDF) and decomposed by CoACD the way `structuregs export`
does it, with the refinement of ``CollisionConfig.max_fill`` on. The control: without it the
quick preset's hulls fill most of the drawer."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
import trimesh

from exporters.build import BuildConfig, JointSpec, PartMeshes, asset_from_parts
from exporters.collision import PRESETS, concave_fill
from exporters.demo_assets import builtin_asset
from exporters.writer import write_asset
from helpers.oracle import obb_of

BOX = 0.03  # m, edge of the dropped box
BOX_MASS = 0.05  # kg


def drop_box(mjcf, joint: str, interior, at_xy, seconds: float = 2.0):
    """Open ``joint`` to its upper limit (held there), drop the box from 5 cm above the rim of
    ``interior`` = (lo, hi), the drawer's inner AABB in its body frame, above ``at_xy`` (body
    frame), and step ``seconds``. Returns the box's resting center in the body frame and its
    speed (m/s)."""
    spec = mujoco.MjSpec.from_file(str(mjcf))
    m0 = spec.compile()
    j = m0.joint(joint)
    body = int(m0.jnt_bodyid[j.id])
    upper = float(m0.jnt_range[j.id][1])
    d0 = mujoco.MjData(m0)
    d0.qpos[m0.jnt_qposadr[j.id]] = upper
    mujoco.mj_forward(m0, d0)
    R, p = d0.xmat[body].reshape(3, 3).copy(), d0.xpos[body].copy()
    top = float(interior[1][2])
    probe = spec.worldbody.add_body(
        name="probe", pos=R @ np.array([at_xy[0], at_xy[1], top + 0.05]) + p
    )
    probe.add_freejoint()
    probe.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[BOX / 2] * 3, mass=BOX_MASS)
    m = spec.compile()
    d = mujoco.MjData(m)
    qa, da = m.jnt_qposadr[m.joint(joint).id], m.jnt_dofadr[m.joint(joint).id]
    pb = m.body("probe").id
    for _ in range(int(seconds / m.opt.timestep)):
        d.qpos[qa], d.qvel[da] = upper, 0.0  # the drawer held open
        mujoco.mj_step(m, d)
    R, p = d.xmat[body].reshape(3, 3), d.xpos[body]
    return R.T @ (d.xpos[pb] - p), float(np.linalg.norm(d.cvel[pb][3:]))


def assert_rests_on_floor(rest, speed, interior, slack: float = 0.012):
    lo, hi = (np.asarray(a, float) for a in interior)
    assert speed < 1e-2, f"box still moving at {speed:.3g} m/s"
    assert np.all(rest[:2] > lo[:2]) and np.all(rest[:2] < hi[:2]), (rest, lo, hi)
    # on the floor, not on a hull that fills the drawer (the rim is 0.1 m or more above)
    assert lo[2] + BOX / 2 - 0.003 < rest[2] < lo[2] + BOX / 2 + slack, (rest[2], lo[2])


# the demo drawer's inside at q = 0, world frame: walls x +-0.172, front y -0.175, back 0.14,
# floor z 0.028, rim 0.255
LO_IN, HI_IN = np.array([-0.172, -0.175, 0.028]), np.array([0.172, 0.14, 0.255])


def _drop_into_demo_drawer(base, drawer, slide, tmp_path, at_xy):
    """Export ``base`` + ``drawer`` (world meshes of the demo drawer's links, the drawer on
    ``slide``) with the quick CoACD preset, refinement on, and drop the box above ``at_xy`` (world, q = 0);
    returns (rest, speed, interior) in the drawer's link frame."""
    cfg = dataclasses.replace(
        PRESETS["quick"], cache_dir=str(tmp_path / "coacd"), max_fill=0.2, max_convex_hull=12
    )
    asset = asset_from_parts(
        PartMeshes("cabinet", base),
        [(PartMeshes("drawer", drawer), slide)],
        BuildConfig(name="drawer", collision=cfg),
    )
    out = write_asset(asset, tmp_path / "drawer")
    origin = np.asarray(drawer.vertices, float).mean(0)  # prismatic link frame: axes of the world
    interior = (LO_IN - origin, HI_IN - origin)
    rest, speed = drop_box(out.mjcf, "joint_drawer", interior, np.asarray(at_xy) - origin[:2])
    return rest, speed, interior


def test_true_drawer_holds_a_box(tmp_path):
    # the demo drawer, its panels as hulls: inner floor z 0.028, walls x +-0.172, y -0.175..0.14
    out = write_asset(builtin_asset("drawer"), tmp_path / "drawer")
    m = mujoco.MjModel.from_xml_path(str(out.mjcf))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    origin = d.xpos[m.body("drawer").id].copy()  # body frame = world axes at q = 0
    interior = (LO_IN - origin, HI_IN - origin)
    # the part out of the cabinet at 0.28 m travel: y -0.175..0.105 at q = 0
    rest, speed = drop_box(out.mjcf, "drawer_slide", interior, np.array([0, -0.035]) - origin[:2])
    assert_rests_on_floor(rest, speed, interior, slack=0.002)


def _demo_drawer_meshes() -> dict[str, trimesh.Trimesh]:
    """The demo drawer's true meshes, one per link: its box panels, concatenated."""
    from structuregs.capture.builtins import get_builtin

    meshes = {}
    for link in get_builtin("drawer").links:
        boxes = []
        for part in link.parts:
            for panel in part.panels:
                lo, hi = np.asarray(panel.lo, float), np.asarray(panel.hi, float)
                boxes.append(trimesh.creation.box(extents=hi - lo).apply_translation((lo + hi) / 2))
        meshes[link.name] = trimesh.util.concatenate(boxes)
    return meshes


@pytest.mark.slow
def test_true_drawer_meshes_through_coacd_hold_a_box(tmp_path):
    # the true meshes through the exporter (quick CoACD preset, as `structuregs export` runs
    # it): about 3 min on 2 shared cores
    meshes = _demo_drawer_meshes()
    slide = JointSpec("prismatic", np.array([0.0, -1.0, 0.0]), np.zeros(3), 0.0, 0.28)
    rest, speed, interior = _drop_into_demo_drawer(
        meshes["cabinet"], meshes["drawer"], slide, tmp_path, [0, -0.035]
    )
    # CoACD's manifold preprocessing (30 voxels across) thickens the 1 cm floor
    assert_rests_on_floor(rest, speed, interior, slack=0.02)


W, D, H, T = 0.30, 0.24, 0.12, 0.015  # drawer box: width, depth, height, wall (m)


def _drawer_panels() -> trimesh.Trimesh:
    panels = [
        ((-W / 2, -D / 2, 0), (W / 2, D / 2, T)),  # bottom
        ((-W / 2, -D / 2, T), (-W / 2 + T, D / 2, H)),  # sides
        ((W / 2 - T, -D / 2, T), (W / 2, D / 2, H)),
        ((-W / 2 + T, -D / 2, T), (W / 2 - T, -D / 2 + T, H)),  # front, back
        ((-W / 2 + T, D / 2 - T, T), (W / 2 - T, D / 2, H)),
    ]
    boxes = []
    for lo, hi in panels:
        b = trimesh.creation.box(extents=np.subtract(hi, lo))
        b.apply_translation(np.add(lo, hi) / 2)
        boxes.append(b)
    return trimesh.util.concatenate(boxes)


@pytest.fixture(scope="module")
def fused_drawer():
    """The drawer fused from 10 exact depth views at 48 px (~1 cm voxels), as the mesh stage
    fuses a part's rendered views: watertight, walls one to two voxels thick."""
    from structuregs.mesh import MeshConfig, hemisphere_cameras, mesh_from_views
    from structuregs.mesh.synthetic import raycast_views
    from structuregs.model.types import OrientedBox

    box = OrientedBox(np.array([0, 0, H / 2]), np.eye(3), np.array([W / 2, D / 2, H / 2]) * 1.02)
    cams = hemisphere_cameras(10, center=box.center, radius=1.0, width=48, height=48, fov_deg=40)
    views = raycast_views(_drawer_panels(), cams)
    mesh = mesh_from_views(views, box, MeshConfig(voxel_fraction=1 / 32, face_budget=600))
    assert mesh.is_watertight
    return mesh


def _export(mesh, tmp_path, **collision):
    base = trimesh.creation.box(extents=[0.5, 0.5, 0.02])
    base.apply_translation([0, 0, -0.3])  # a base out of the way: only the drawer's hulls count
    # the quick preset's search with the refinement of concave links on (off in that preset)
    refined = {"max_fill": 0.2, "max_convex_hull": 12, **collision}
    cfg = dataclasses.replace(PRESETS["quick"], cache_dir=str(tmp_path / "coacd"), **refined)
    slide = JointSpec("prismatic", np.array([0.0, -1.0, 0.0]), np.zeros(3), 0.0, 0.2)
    asset = asset_from_parts(
        PartMeshes("base", base),
        [(PartMeshes("drawer", mesh), slide)],
        BuildConfig(name="fused", collision=cfg),
    )
    return asset, write_asset(asset, tmp_path / f"asset{len(collision)}")


def test_fused_drawer_hulls_leave_its_inside_empty(fused_drawer, tmp_path):
    # control: the quick preset's own CoACD run merges the walls into hulls that fill it
    coarse, _ = _export(fused_drawer, tmp_path, max_fill=1.0)
    fill_coarse = concave_fill(fused_drawer, coarse.link("drawer").collisions)
    assert fill_coarse is not None and fill_coarse > 0.4

    asset, out = _export(fused_drawer, tmp_path)
    hulls = asset.link("drawer").collisions
    fill = concave_fill(fused_drawer, hulls)
    # walls fused one to two voxels thick: their hulls add a fifth of the inside at most
    assert fill is not None and fill < min(0.25, fill_coarse / 2)
    assert len(hulls) > len(coarse.link("drawer").collisions)
    assert "concave space" in asset.metadata["collision"].links["drawer"].message
    origin = np.asarray(fused_drawer.vertices, float).mean(0)  # prismatic link frame origin
    interior = (
        np.array([-W / 2 + T, -D / 2 + T, T]) - origin,
        np.array([W / 2 - T, D / 2 - T, H]) - origin,
    )
    rest, speed = drop_box(out.mjcf, "joint_drawer", interior, -origin[:2])
    assert_rests_on_floor(rest, speed, interior)


def test_concave_fill_measures_the_filled_share():
    solid = trimesh.creation.box(extents=[0.2, 0.2, 0.2])
    assert concave_fill(solid, [solid]) is None  # nothing concave to fill
    tray = _drawer_panels()  # five panels that touch: closed, their volumes add up
    assert concave_fill(tray, [tray.convex_hull]) == pytest.approx(1.0)
    assert concave_fill(tray, tray.split(only_watertight=True)) == pytest.approx(0.0, abs=1e-9)
    open_mesh = tray.copy()
    open_mesh.update_faces(np.arange(len(open_mesh.faces)) > 0)  # one face missing: no volume
    assert concave_fill(open_mesh, [tray.convex_hull]) is None
    cup = trimesh.creation.box(extents=[W, D, H]).difference(
        trimesh.creation.box(extents=[W - 2 * T, D - 2 * T, H]).apply_translation([0, 0, T])
    )
    assert cup.is_watertight
    assert concave_fill(cup, [cup.convex_hull]) == pytest.approx(1.0)
    walls = [trimesh.creation.box(extents=[W, D, T]).apply_translation([0, 0, T / 2 - H / 2])]
    assert concave_fill(cup, walls) == 0.0  # the floor alone adds nothing to the cup


@pytest.mark.slow
def test_hazy_drawer_fit_holds_a_box_with_the_captures_depth(tmp_path):
    # the demo drawer rendered with depth; an oracle fit (Gaussians on the true part meshes,
    # true motion) plus the haze a fit without depth leaves inside the drawer: 600 translucent
    # Gaussians (opacity 0.12, 12 mm) in its open part. Meshed from the Gaussians alone the drawer is solid;
    # with the capture's depth maps its inside is carved, and a box dropped in stays in it.
    # About 5 min on 2 shared cores.
    from structuregs.articulate import estimate_joints, joint_motion
    from structuregs.capture.io import read_capture
    from structuregs.capture.render import RenderConfig, render_capture
    from structuregs.eval.io import read_ground_truth
    from structuregs.mesh import MeshConfig, extract_part_meshes
    from structuregs.mesh.synthetic import SH_C0, gaussians_on_mesh
    from structuregs.model.types import FitResult, FittedPart, PartGaussians

    cap_dir = render_capture(
        "builtin:drawer",
        tmp_path / "cap",
        RenderConfig(views=16, width=96, height=96, depth=True, progress=False),
    )
    gt, cap = read_ground_truth(cap_dir / "gt.json"), read_capture(cap_dir)
    lo_in, hi_in = LO_IN, HI_IN
    rng = np.random.default_rng(0)
    parts = []
    for i, p in enumerate(gt.parts):
        mesh = trimesh.load(p.mesh, force="mesh")
        box = obb_of(mesh)
        box = dataclasses.replace(box, half_extents=box.half_extents * 1.02)
        g = gaussians_on_mesh(mesh, 3000, seed=i)
        if p.movable:
            n = 600
            # in the part of the drawer the open state shows (the rest never leaves the cabinet)
            top = np.array([hi_in[0], lo_in[1] + gt.joint(p.joint).amount, hi_in[2]])
            haze = rng.uniform(lo_in + 0.02, top - 0.02, size=(n, 3))
            sh = np.zeros((n, 1, 3))
            sh[:, 0] = (0.7 - 0.5) / SH_C0
            g = PartGaussians(
                means=np.vstack([g.means, haze]),
                covars=np.vstack([g.covars, np.tile(np.eye(3) * 0.012**2, (n, 1, 1))]),
                opacities=np.concatenate([g.opacities, np.full(n, 0.12)]),
                sh=np.vstack([g.sh, sh]),
            )
            j = gt.joint(p.joint)
            motion = joint_motion(j.type, j.axis, j.pivot, j.amount)
        else:
            motion = joint_motion("fixed", [0, 0, 1], [0, 0, 0], 0)
        parts.append(FittedPart(i, p.name, not p.movable, box, motion, g))
    fit = FitResult(parts)
    cams0, cams1 = [v.camera for v in cap.start.views], [v.camera for v in cap.end.views]
    cfg = MeshConfig(voxel_fraction=1 / 64, max_image_size=96, face_budget=3000)
    depth = {
        "depth_state0": [v.depth for v in cap.start.views],
        "depth_state1": [v.depth for v in cap.end.views],
    }
    hazy = extract_part_meshes(fit, cams0, cams1, cfg, parts=["drawer"])["drawer"]
    meshes = extract_part_meshes(fit, cams0, cams1, cfg, **depth)
    haze_room = np.prod(top - lo_in - 0.02)  # the solid the haze makes
    assert meshes["drawer"].volume < hazy.volume - 0.7 * haze_room  # carved out

    (joint,) = estimate_joints(fit)
    slide = JointSpec(
        "prismatic", np.asarray(joint.axis), np.asarray(joint.pivot), 0.0, joint.upper
    )
    rest, speed, interior = _drop_into_demo_drawer(
        meshes["base"], meshes["drawer"], slide, tmp_path, [0.0, -0.175 + joint.upper / 2]
    )
    # meshed at 64 voxels across (6 mm) and decomposed by CoACD: the floor comes out thicker
    assert_rests_on_floor(rest, speed, interior, slack=0.03)
