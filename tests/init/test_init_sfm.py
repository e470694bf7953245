"""The init from SfM-like points (rendered depth sampled to 3000 points per state with 2 mm noise,
depth maps dropped): "hull+sfm" against the hull alone on the same capture."""

import itertools
import math

import numpy as np
import pytest
from _sfm_synth import aabb_box, box_iou, gt_part_state1, with_sfm_points

from structuregs.errors import FitError
from structuregs.model.init import InitConfig, initialize_parts


def _render(tmp_path_factory, asset: str, name: str, views: int = 20, size: int = 64):
    render = pytest.importorskip("structuregs.capture.render")
    from structuregs.capture.io import read_capture

    out = tmp_path_factory.mktemp(name) / "capture"
    render.render_capture(
        asset,
        out,
        render.RenderConfig(
            views=views, width=size, height=size, progress=False, depth=True, part_labels=False
        ),
    )
    return read_capture(out)


def _scores(cap, res) -> dict:
    """Per GT movable part: (IoU, centre error, fraction of its state-1 surface covered) of the
    init box assigned to it (the assignment maximizing the summed IoU)."""
    gt = {p.name: gt_part_state1(cap, p.name) for p in cap.gt.parts if p.movable}
    boxes = {n: aabb_box(v) for n, v in gt.items()}
    names = sorted(gt)
    perm = max(
        itertools.permutations(range(1, res.num_parts), len(names)),
        key=lambda p: sum(box_iou(res.boxes[k], boxes[n]) for k, n in zip(p, names)),
    )
    vox = res.diagnostics["voxel_size"]
    return {
        n: (
            box_iou(res.boxes[k], boxes[n]),
            float(np.linalg.norm(res.boxes[k].center - boxes[n].center)),
            float(res.boxes[k].contains(gt[n], pad=vox).mean()),
        )
        for n, k in zip(names, perm)
    }


def _angle(R) -> float:
    return math.degrees(math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


def test_drawer_hull_vs_hull_sfm(tmp_path_factory):
    """The drawer is easy for the hull; hull+sfm finds it as well (measured IoU 0.35-0.36 over
    seeds 0-2 against 0.377 for the hull, centre errors 0.117-0.118 m against 0.109 m: the GT box
    is the whole drawer, of which only the part pulled out is seen moving)."""
    cap = with_sfm_points(
        _render(tmp_path_factory, "builtin:drawer", "sfm_drawer"), n=3000, noise=0.002, seed=0
    )
    assert all(v.depth is None for st in cap.states for v in st.views)
    hull = initialize_parts(cap, InitConfig(num_parts=2, point_source="hull"))
    sfm = initialize_parts(cap, InitConfig(num_parts=2))  # auto: no depth, points in both states
    assert sfm.diagnostics["point_source"] == "hull+sfm" and sfm.diagnostics["moving_state"] == 1
    assert sfm.diagnostics["n_sfm_points"][1][1] > 0.9 * 3000  # nearly all inside the masks
    ((iou_h, err_h, cov_h),) = _scores(cap, hull).values()
    ((iou_s, err_s, cov_s),) = _scores(cap, sfm).values()
    assert iou_s > 0.3 and err_s < 0.13 and cov_s > 0.4
    assert iou_s > iou_h - 0.04 and err_s < err_h + 0.02
    # the estimate (0.137 m along +y, from state 1 back to 0) is right but, as with depth points
    # on this object, not confident enough to be used (the drawer's inside lands on nothing)
    est = sfm.diagnostics["motion_estimate"][0]
    assert abs(np.linalg.norm(est["translation"]) - 0.14) < 0.02 and est["rotation_deg"] < 5


def test_two_doors_need_the_points(tmp_path_factory):
    """Two doors opened 0.85 rad: their hull fills the space between them (one cluster, so
    num_parts=3 fails), the SfM points keep them apart and measure both turns."""
    cap = with_sfm_points(
        _render(tmp_path_factory, "builtin:two_door", "sfm_two_door"), n=3000, noise=0.002, seed=1
    )
    with pytest.raises(FitError, match="only 0 moving cluster.* 1 moving cluster"):
        initialize_parts(cap, InitConfig(num_parts=3, point_source="hull"))
    res = initialize_parts(cap, InitConfig(num_parts=3, point_source="hull+sfm"))
    scores = _scores(cap, res)
    for name, (
        iou,
        err,
        cover,
    ) in scores.items():  # measured: left 0.22 / 0.068 m / 0.66, right 0.29 / 0.029 m / 0.85
        assert iou > 0.15 and err < 0.1 and cover > 0.5, (name, scores)
    angles = sorted(_angle(res.motions[k].R) for k in res.estimated_parts)
    assert len(angles) == 2, res.diagnostics["motion_estimate"]
    assert all(abs(a - math.degrees(0.85)) < 4.0 for a in angles), res.diagnostics[
        "motion_estimate"
    ]


def test_sfm_source_errors(tmp_path_factory):
    from dataclasses import replace

    from structuregs.capture.types import StateCapture

    cap = with_sfm_points(
        _render(tmp_path_factory, "builtin:drawer", "sfm_err", views=8, size=32), n=500
    )
    no_pts = replace(cap, states=(StateCapture("start", cap.states[0].views), cap.states[1]))
    assert initialize_parts(no_pts, InitConfig(resolution=24)).diagnostics["point_source"] == "hull"
    with pytest.raises(
        FitError, match=r"point_source='hull\+sfm' but state\(s\) \['start'\] have no 3D points"
    ):
        initialize_parts(no_pts, InitConfig(point_source="hull+sfm"))
    far = replace(
        cap,
        states=(
            StateCapture("start", cap.states[0].views, points=cap.states[0].points + 5.0),
            cap.states[1],
        ),
    )
    with pytest.raises(
        FitError, match=r"state 'start': none of its 500 3D points projects inside the object mask"
    ):
        initialize_parts(far, InitConfig(point_source="sfm", resolution=24))


def test_partnet_40147_hull_vs_hull_sfm(tmp_path_factory, partnet_dir):
    """A door right under a drawer (PartNet 40147, 30 views at 128 px): the hull's moving
    cluster holds both (one box over the door and drawer, the other box on nothing: IoU 0.466
    and 0.0); hull+sfm gives each its own box and both motions (door 44-48 deg, drawer 0.29-0.32 m
    over seeds 0-1)."""
    cap = with_sfm_points(
        _render(
            tmp_path_factory,
            str(partnet_dir / "sapien_storage_40147"),
            "sfm_40147",
            views=30,
            size=128,
        ),
        n=3000,
        noise=0.002,
        seed=0,
    )
    kinds = {p.name: cap.gt.joint(p.joint).type for p in cap.gt.parts if p.movable}
    door = next(n for n, t in kinds.items() if t == "revolute")
    drawer = next(n for n, t in kinds.items() if t == "prismatic")
    hull = _scores(cap, initialize_parts(cap, InitConfig(num_parts=3, point_source="hull")))
    res = initialize_parts(cap, InitConfig(num_parts=3, point_source="hull+sfm"))
    sfm = _scores(cap, res)
    assert min(v[0] for v in hull.values()) < 0.05  # one of the two hull boxes misses its part
    assert sfm[door][1] < 0.1 and sfm[drawer][0] > 0.25 and min(v[0] for v in sfm.values()) > 0.1
    assert sum(v[1] for v in sfm.values()) < sum(v[1] for v in hull.values()) - 0.2
    est = {k: res.motions[k] for k in res.estimated_parts}
    assert len(est) == 2
    angles = sorted((_angle(m.R), float(np.linalg.norm(m.t))) for m in est.values())
    assert angles[0][0] < 5 and abs(angles[0][1] - 0.3) < 0.04  # the drawer
    assert abs(angles[1][0] - 45.0) < 5  # the door
