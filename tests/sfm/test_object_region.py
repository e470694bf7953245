"""The object's SfM points and box (structuregs.sfm.masks.object_region), and the check that
they stand on the floor: a model folded onto itself puts them under it."""

import numpy as np
import pytest


def _scene(rng, below: bool):
    """Floor points around the origin and the faces of a 0.4 x 0.3 x 0.3 m box standing on it
    (or, ``below``, the box mirrored under the floor, as a folded model triangulates it)."""
    floor = np.c_[rng.uniform(-1.5, 1.5, (3000, 2)), np.zeros(3000)]
    u = rng.uniform(-1, 1, (2400, 3)) * [0.2, 0.15, 0.15]
    face = rng.integers(0, 3, len(u))
    u[face == 0, 0] = np.sign(u[face == 0, 0]) * 0.2
    u[face == 1, 1] = np.sign(u[face == 1, 1]) * 0.15
    u[face == 2, 2] = 0.15
    box = u + [0.0, 0.0, 0.15]
    if below:
        box[:, 2] *= -1
    return np.concatenate([floor, box])


def test_the_box_on_the_floor_is_found():
    from structuregs.sfm.masks import object_region

    pts = _scene(np.random.default_rng(0), below=False)
    r = object_region(pts, np.array([0.0, 0.0, 0.15]), scene_scale=1.0)
    assert np.allclose(r.center[:2], 0, atol=0.03)
    assert 0.28 < 2 * r.center[2] < 0.36  # the box's top (0.3 m) with its margin
    assert r.contains(np.array([[0.0, 0.0, 0.2]]))[0]
    assert not r.contains(np.array([[0.6, 0.0, 0.1]]))[0]


def test_object_points_under_the_floor_are_a_clear_error():
    from structuregs.errors import CaptureError
    from structuregs.sfm.masks import object_region

    pts = _scene(np.random.default_rng(0), below=True)
    with pytest.raises(
        CaptureError, match="under the floor: the photos were matched to look-alike"
    ):
        object_region(pts, np.array([0.0, 0.0, -0.1]), scene_scale=1.0)
