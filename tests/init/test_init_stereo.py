"""Stereo depth for the initialization of colour-only captures (structuregs.model.init_stereo)."""

from dataclasses import replace

import numpy as np
import pytest

from structuregs.capture.types import Camera, Capture, StateCapture, View
from structuregs.errors import FitError
from structuregs.model.init import InitConfig, initialize_parts
from structuregs.model.init_stereo import downscaled_view, wants_stereo


def _capture(size: int, depth: bool = False, source: str | None = None) -> Capture:
    cam = Camera(K=np.array([[size, 0, size / 2], [0, size, size / 2], [0, 0, 1.0]]),
                 viewmat=np.eye(4), width=size, height=size)  # fmt: skip
    view = View(
        "v0",
        np.zeros((size, size, 3), np.uint8),
        np.ones((size, size), bool),
        cam,
        depth=np.ones((size, size), np.float32) if depth else None,
    )
    states = (StateCapture("start", [view]), StateCapture("end", [view]))
    return Capture(states, meta={} if source is None else {"source": source})


def test_stereo_runs_only_for_colour_only_captures_large_enough_and_not_from_photos():
    cfg = InitConfig()
    assert wants_stereo(_capture(160), cfg)
    assert not wants_stereo(_capture(160, depth=True), cfg)  # rendered depth wins
    assert not wants_stereo(_capture(64), cfg)  # 7 px windows on a 64 px image: the hull
    assert not wants_stereo(_capture(160, source="photos"), cfg)  # sfm ran its own stereo
    assert not wants_stereo(_capture(160), replace(cfg, point_source="hull"))
    assert not wants_stereo(_capture(160), replace(cfg, stereo="off"))
    assert wants_stereo(_capture(64), replace(cfg, stereo="on"))
    assert wants_stereo(_capture(160, source="photos"), replace(cfg, stereo="on"))
    with pytest.raises(ValueError, match="init.stereo"):
        wants_stereo(_capture(160), replace(cfg, stereo="yes"))
    with pytest.raises(ValueError, match="init.stereo_free_space"):
        wants_stereo(_capture(160), replace(cfg, stereo_free_space="hull"))
    with pytest.raises(ValueError, match="init.stereo_max_size"):
        wants_stereo(_capture(160), replace(cfg, stereo_max_size=8))


def test_downscaled_view_keeps_every_pixel_on_its_ray():
    """An 800 x 600 view at most 320 px: a bright 5 x 5 px patch lands where the scaled camera
    projects its world point, the mask is the area-majority one, depth is dropped."""
    from scipy.spatial.transform import Rotation

    K = np.array([[700.0, 0, 410.3], [0, 690.0, 290.7], [0, 0, 1]])
    V = np.eye(4)
    V[:3, :3] = Rotation.from_euler("xyz", [0.1, -0.2, 0.05]).as_matrix()
    V[:3, 3] = [0.1, -0.05, 2.0]
    cam = Camera(K=K, viewmat=V, width=800, height=600)
    X = np.array([[0.3, 0.2, 0.4]])
    u, v = cam.project(X)[0][0]
    rgb = np.zeros((600, 800, 3), np.uint8)
    iu, iv = int(round(u)), int(round(v))
    rgb[iv - 2 : iv + 3, iu - 2 : iu + 3] = 255
    mask = np.zeros((600, 800), bool)
    mask[100:400, 200:500] = True
    view = View("v", rgb, mask, cam, depth=np.ones((600, 800), np.float32))
    small = downscaled_view(view, 320)
    assert (small.width, small.height) == (320, 240) and small.depth is None
    u2, v2 = small.camera.project(X)[0][0]
    ys, xs = np.nonzero(small.rgb[..., 0] > 0)
    w = small.rgb[ys, xs, 0].astype(float)
    # the patch's intensity centroid, at pixel centres, is the projection (<0.05 px)
    assert abs(np.average(xs, weights=w) - (u2 + (iu - u) * 0.4)) < 0.05
    assert abs(np.average(ys, weights=w) - (v2 + (iv - v) * 0.4)) < 0.05
    assert small.mask[40:160, 80:200].all() and small.mask.sum() == 120 * 120
    assert downscaled_view(view, 800) is view


@pytest.mark.slow
def test_two_doors_from_colour_alone_are_apart_with_stereo(tmp_path):
    """builtin two_door, no depth maps: the visual hull merges the two opened doors into one
    blob (FitError); stereo depth of the same views keeps them apart, one box per door."""
    from structuregs.capture import render
    from structuregs.capture.io import read_capture

    out = tmp_path / "capture"
    render.render_capture(
        "builtin:two_door",
        out,
        render.RenderConfig(views=24, width=128, height=128, progress=False, part_labels=False),
    )
    cap = read_capture(out)
    with pytest.raises(FitError, match="moving cluster"):
        initialize_parts(cap, InitConfig(num_parts=3, stereo="off"))
    res = initialize_parts(cap, InitConfig(num_parts=3))
    d = res.diagnostics
    assert d["point_source"] == "hull+depth" and d["stereo"]["used"]
    assert min(d["stereo"]["coverage"].values()) > 0.2
    assert all(v.depth is None for st in cap.states for v in st.views)  # the capture is untouched
    hinges = {j.name: np.asarray(j.pivot) for j in cap.gt.joints}
    for box in res.boxes[1:]:  # each door box beside its own hinge, on opposite sides
        near = min(hinges, key=lambda n: abs(hinges[n][0] - box.center[0]))
        assert abs(hinges[near][0] - box.center[0]) < 0.2
    assert np.sign(res.boxes[1].center[0]) != np.sign(res.boxes[2].center[0])


@pytest.mark.slow
def test_cli_init_accepts_stereo_door_turns_and_marks_them_for_refinement(tmp_path):
    """`structuregs init` on a colour-only builtin two_door (40 views per state, 160 px): the
    stereo points' seen-empty votes let both door turns through (read as exact depth, stereo
    outliers put 40-50 % of each door in seen-empty space and both were refused), and init.json
    marks them to be refined after the fit's motion search."""
    import json

    from typer.testing import CliRunner

    from structuregs.capture import render
    from structuregs.capture.io import read_capture
    from structuregs.cli import app

    cap_dir = tmp_path / "capture"
    render.render_capture(
        "builtin:two_door",
        cap_dir,
        render.RenderConfig(views=40, width=160, height=160, progress=False, part_labels=False),
    )
    out = tmp_path / "init.json"
    r = CliRunner().invoke(app, ["init", str(cap_dir), "--num-parts", "3", "--out", str(out)])
    assert r.exit_code == 0, r.output
    d = json.loads(out.read_text())
    assert d["diagnostics"]["stereo"]["used"]
    gt = read_capture(cap_dir).gt
    true_deg = {round(float(np.degrees(abs(j.amount))), 1) for j in gt.joints}
    for part, est in zip(d["parts"][1:], d["diagnostics"]["motion_estimate"]):
        assert est["accepted"] and est["free"] <= 0.1, est
        assert part["motion"]["refine_after_search"] is True
        assert min(abs(est["rotation_deg"] - t) for t in true_deg) < 5.0, (est, true_deg)
