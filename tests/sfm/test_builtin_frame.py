"""Built-in furniture in the sfm stage: the wall behind the object, found among the SfM points
of photos taken from its front only, bounds the object's box and the visual hull."""

import numpy as np
import pytest

from structuregs.capture.types import Camera, View
from structuregs.geometry import look_at
from structuregs.model.visual_hull import carve
from structuregs.sfm.frame import Wall, azimuth_gap, clip_to_wall, wall_plane
from structuregs.sfm.masks import ObjectRegion

WALL_Y = 1.0
LOOK = np.array([0.0, 0.75, 0.4])  # the unit's centre, 0.25 m in front of the wall


def _scene(rng):
    """Floor (z = 0), the wall (y = 1, facing -y) and a unit in front of it, as SfM points."""
    floor = np.c_[rng.uniform(-2, 2, (3000, 2)) - [0, 1], np.zeros(3000)]
    floor = floor[floor[:, 1] < WALL_Y]
    wall = np.c_[rng.uniform(-2, 2, 2500), np.full(2500, WALL_Y), rng.uniform(0, 2, 2500)]
    front = np.c_[rng.uniform(-0.25, 0.25, 800), np.full(800, 0.5), rng.uniform(0, 0.8, 800)]
    side = np.c_[np.full(300, 0.25), rng.uniform(0.5, 1.0, 300), rng.uniform(0, 0.8, 300)]
    pts = np.vstack([floor, wall, front, side])
    return pts + rng.normal(0, 0.002, pts.shape)


def _arc(half_deg: float, n: int = 24) -> np.ndarray:
    az = np.radians(-90 + np.linspace(-half_deg, half_deg, n))
    return LOOK + 1.5 * np.c_[np.cos(az), np.sin(az), np.full(n, 0.5)]


def test_azimuth_gap_of_an_arc_and_of_a_walk_around():
    assert azimuth_gap(_arc(70), LOOK) == pytest.approx(360 - 140, abs=1e-6)
    assert azimuth_gap(_arc(180, 25)[:-1], LOOK) == pytest.approx(15, abs=1e-6)


def test_the_wall_is_found_behind_the_object_not_its_front():
    rng = np.random.default_rng(0)
    pts = _scene(rng)
    wall = wall_plane(pts, _arc(70), LOOK, threshold=0.01, reach=1.5, seed=0)
    assert wall is not None
    assert np.allclose(wall.normal, [0, -1, 0], atol=0.02)
    assert wall.distance(np.array([[0.0, WALL_Y, 0.3]]))[0] == pytest.approx(0, abs=0.005)
    assert wall.distance(LOOK[None])[0] == pytest.approx(0.25, abs=0.01)


def test_no_wall_for_a_walk_around_the_object():
    rng = np.random.default_rng(1)
    pts = _scene(rng)
    walk = _arc(180, 25)[:-1]
    assert wall_plane(pts, walk, LOOK, threshold=0.01, reach=1.5, seed=0) is None


def test_the_object_box_is_cut_back_to_the_wall():
    wall = Wall(np.array([0.0, -1.0, 0.0]), WALL_Y, 100)
    a = np.radians(5.0)
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
    region = ObjectRegion(np.array([0, 0.8, 0.4]), R, np.array([0.3, 0.3, 0.4]), np.arange(3))
    out = clip_to_wall(region, wall)
    back = wall.distance(out.corners()).min()
    assert back == pytest.approx(-0.3 * np.sin(a), abs=0.002)  # the back face turned by 5 deg
    assert out.half[1] < 0.3 and out.half[0] == pytest.approx(0.3)
    front = out.center - out.half[1] * R[:, 1]  # the front face did not move
    assert np.allclose(front, region.center - 0.3 * R[:, 1], atol=1e-9)


def test_the_hull_of_front_views_ends_at_the_wall():
    # a box 0.4 m wide, 0.2 deep, 0.4 high against the wall; its silhouettes in front photos
    lo, hi = np.array([-0.2, 0.8, 0.0]), np.array([0.2, 1.0, 0.4])
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (0, 0.4)]
    )
    K = np.array([[200.0, 0, 80], [0, 200.0, 60], [0, 0, 1]])
    views = []
    for k, eye in enumerate(_arc(60, 8)):
        cam = Camera(K=K, viewmat=look_at(eye, np.array([0.0, 0.9, 0.2])), width=160, height=120)
        from structuregs.model.visual_hull import convex_silhouette

        mask = convex_silhouette(corners, cam)
        views.append(View(f"{k}", np.zeros((120, 160, 3), np.uint8), mask, cam))
    box_lo, box_hi = np.array([-0.5, 0.5, 0.0]), np.array([0.5, 2.0, 0.6])
    open_hull = carve(views, box_lo, box_hi, resolution=40)
    assert open_hull.points[:, 1].max() > WALL_Y + 0.1  # the shadow of the box behind it
    hull = carve(views, box_lo, box_hi, resolution=40, halfspace=[0.0, -1.0, 0.0, WALL_Y])
    assert hull.points[:, 1].max() <= WALL_Y + hull.voxel_size
    assert 0.6 < hull.points[:, 1].min() < 0.8 + hull.voxel_size  # the front: carved by the views


def test_a_worktop_plane_does_not_lift_the_marker_frame():
    """A plain floor gives fewer SfM points than the unit's worktop: the largest horizontal
    plane is then 0.75 m above the marker, and the frame must not take its height."""
    from scipy.spatial.transform import Rotation

    from structuregs.capture.markers import MarkerSpec
    from structuregs.sfm.frame import marker_frame

    rng = np.random.default_rng(3)
    R_true = Rotation.from_euler("xyz", [20, -35, 110], degrees=True).as_matrix()
    s_true, t_true = 0.37, np.array([0.4, -1.2, 2.0])  # x_world = s R x_sfm + t
    mk = MarkerSpec.parse("DICT_4X4_50:0:0.2")
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    detections, sfm_cams = {}, {}
    for i, eye in enumerate(_arc(70, 6) - LOOK + [0, 0.4, 0]):
        V = look_at(eye, np.zeros(3))
        pix, _ = Camera(K=K, viewmat=V, width=640, height=480).project(mk.corners())
        detections[f"start/{i:04d}.jpg"] = pix + rng.normal(0, 0.2, pix.shape)
        Vs = np.eye(4)
        Vs[:3, :3] = V[:3, :3] @ R_true
        Vs[:3, 3] = (V[:3, :3] @ t_true + V[:3, 3]) / s_true
        sfm_cams[f"start/{i:04d}.jpg"] = (K, Vs)

    def sfm_plane(height):  # the world plane z = height in the SfM frame
        n_w = np.array([0.0, 0.0, 1.0])
        return R_true.T @ n_w, float(n_w @ t_true - height) / s_true

    origin_sfm = (np.zeros(3) - t_true) @ R_true / s_true
    for height, used in ((0.0, True), (0.75, False)):
        wf = marker_frame(detections, sfm_cams, mk, 6, plane=sfm_plane(height))
        assert np.allclose(wf.apply(origin_sfm[None])[0], 0.0, atol=5e-3), height
        assert (wf.details.get("z_from") == "support plane") == used
        assert (wf.details["marker_off_plane_sides"] > 0.25) == (not used)
