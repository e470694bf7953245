"""World frame maths: similarity, marker frame, support plane, object-height scale."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from structuregs.capture.markers import MarkerSpec
from structuregs.capture.types import Camera
from structuregs.errors import CaptureError
from structuregs.geometry import look_at
from structuregs.sfm.frame import marker_frame, plane_frame, similarity, support_plane

rng = np.random.default_rng(0)
R_TRUE = Rotation.from_euler("xyz", [20, -35, 110], degrees=True).as_matrix()
S_TRUE, T_TRUE = 0.37, np.array([0.4, -1.2, 2.0])


def to_sfm(X):
    """world -> an arbitrary SfM frame (the inverse of x_world = s R x_sfm + t)."""
    return (np.asarray(X) - T_TRUE) @ R_TRUE / S_TRUE


def test_similarity_recovers_a_known_transform():
    X = rng.normal(size=(10, 3))
    s, R, t = similarity(to_sfm(X), X)
    assert s == pytest.approx(S_TRUE, rel=1e-9)
    np.testing.assert_allclose(R, R_TRUE, atol=1e-9)
    np.testing.assert_allclose(t, T_TRUE, atol=1e-9)


def _cams(n):
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    out = {}
    for i in range(n):
        a = 2 * np.pi * i / n
        eye = np.array([1.2 * np.cos(a), 1.2 * np.sin(a), 0.8])
        out[f"start/{i:04d}.jpg"] = (K, look_at(eye, np.zeros(3)))
    return out


def test_marker_frame_maps_the_sfm_model_onto_the_marker():
    mk = MarkerSpec.parse("DICT_4X4_50:0:0.2")
    world_cams = _cams(6)
    detections, sfm_cams = {}, {}
    for n, (K, V) in world_cams.items():
        cam = Camera(K=K, viewmat=V, width=640, height=480)
        pix, _ = cam.project(mk.corners())
        detections[n] = pix + rng.normal(0, 0.2, pix.shape)
        # the same camera in the SfM frame: x_cam = R_c x_w + t_c with x_w = s R x_sfm + t
        Vs = np.eye(4)
        Vs[:3, :3] = V[:3, :3] @ R_TRUE
        Vs[:3, 3] = (V[:3, :3] @ T_TRUE + V[:3, 3]) / S_TRUE
        sfm_cams[n] = (K, Vs)
    wf = marker_frame(detections, sfm_cams, mk, len(sfm_cams))
    assert wf.scale == pytest.approx(S_TRUE, rel=5e-3)
    np.testing.assert_allclose(wf.R, R_TRUE, atol=5e-3)
    X = rng.uniform(-0.3, 0.3, size=(5, 3))  # an object beside the marker
    np.testing.assert_allclose(wf.apply(to_sfm(X)), X, atol=3e-3)
    # cameras come back to the world frame too (1.4 m away: a few mm)
    n0 = next(iter(sfm_cams))
    np.testing.assert_allclose(wf.camera(sfm_cams[n0][1]), world_cams[n0][1], atol=1e-2)
    assert wf.details["corner_residual_m"] < 3e-3


def test_marker_seen_in_one_photo_is_an_error():
    mk = MarkerSpec.parse("DICT_4X4_50:0:0.2")
    cams = _cams(4)
    with pytest.raises(CaptureError, match="found in 1 of 4"):
        marker_frame({"start/0000.jpg": np.zeros((4, 2))}, cams, mk, 4)


def _scene():
    """Floor (z = 0), a wall (x = -2) with more points than the floor, a 0.5 m box on the floor."""
    floor = np.c_[rng.uniform(-1.5, 1.5, (800, 2)), rng.normal(0, 0.002, 800)]
    wall = np.c_[
        np.full(1500, -2.0) + rng.normal(0, 0.002, 1500),
        rng.uniform(-2, 2, 1500),
        rng.uniform(0, 2, 1500),
    ]
    box = rng.uniform([-0.3, -0.2, 0.0], [0.3, 0.2, 0.5], (400, 3))
    centers = np.array([[1.5 * np.cos(a), 1.5 * np.sin(a), 0.9] for a in np.linspace(0, 6, 8)])
    return floor, wall, box, centers


def test_support_plane_is_the_floor_not_the_bigger_wall():
    floor, wall, box, centers = _scene()
    pts = to_sfm(np.vstack([floor, wall, box]))
    up = R_TRUE.T @ np.array([0, 0, 1.0])
    up = up + np.array([0.1, -0.05, 0.0])  # the cameras' up is only roughly vertical
    n, d, inl = support_plane(pts, up / np.linalg.norm(up), to_sfm(centers), 0.01 / S_TRUE, 0)
    np.testing.assert_allclose(n, R_TRUE.T @ np.array([0, 0, 1.0]), atol=1e-2)
    assert inl[:800].mean() > 0.95 and inl[800:2300].mean() < 0.05


def test_plane_frame_scales_by_the_object_height():
    floor, wall, box, centers = _scene()
    pts = to_sfm(np.vstack([floor, box]))
    n = R_TRUE.T @ np.array([0, 0, 1.0])
    d = -float(n @ to_sfm(np.zeros((1, 3)))[0])
    top = box[:, 2].max()
    wf = plane_frame(n, d, to_sfm(box), 1.0, {})
    assert wf.metric and wf.source == "plane+height"
    Xw = wf.apply(to_sfm(box))
    assert np.percentile(Xw[:, 2], 99.5) == pytest.approx(1.0, rel=1e-6)
    assert wf.scale == pytest.approx(S_TRUE / np.percentile(box[:, 2], 99.5), rel=1e-6)
    assert abs(np.median(Xw[:, 0])) < 0.1 / top and abs(np.median(Xw[:, 1])) < 0.1 / top
    ws = plane_frame(n, d, to_sfm(box), None, {})
    assert not ws.metric and ws.scale == 1.0
    del pts
