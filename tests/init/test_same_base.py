"""The init refuses a capture whose object moved between the states, or whose states show two
different objects: the maths on point sets, then the CLI on rendered captures."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from structuregs.model.same_base import measure_base


def _box_surface(half, n: int, rng) -> np.ndarray:
    """Points on the surface of an axis-aligned box centred at the origin."""
    half = np.asarray(half, float)
    p = rng.uniform(-1, 1, (n, 3))
    axis = rng.integers(0, 3, n)
    p[np.arange(n), axis] = np.sign(p[np.arange(n), axis])
    return p * half


def _cabinet(rng, door_deg: float) -> np.ndarray:
    """A cabinet body (0.6 x 0.4 x 0.8 m) with a door (0.6 x 0.02 x 0.8 m) hinged at its front
    left edge, opened by ``door_deg``."""
    body = _box_surface([0.3, 0.2, 0.4], 4000, rng) + [0, 0, 0.4]
    door = _box_surface([0.3, 0.01, 0.4], 1500, rng) + [0.3, -0.21, 0.4]
    hinge = np.array([0.0, -0.21, 0.0])
    R = Rotation.from_euler("z", -door_deg, degrees=True).as_matrix()
    return np.concatenate([body, (door - hinge) @ R.T + hinge])


def test_an_opened_door_keeps_its_base_in_place():
    rng = np.random.default_rng(0)
    r = measure_base([_cabinet(rng, 0.0), _cabinet(rng, 60.0)], d=0.02)
    assert r.identity_share > 0.6 and not r.moved and not r.unrelated


def test_the_whole_object_turned_and_pushed_is_found_moved():
    rng = np.random.default_rng(1)
    a, b = _cabinet(rng, 0.0), _cabinet(rng, 60.0)
    R = Rotation.from_euler("z", 35, degrees=True).as_matrix()
    r = measure_base([a, b @ R.T + [0.4, 0.25, 0.0]], d=0.02)
    assert r.moved and not r.unrelated
    assert r.identity_share < 0.35 and r.moved_share > 0.6


def test_a_different_object_in_the_second_state_is_unrelated():
    rng = np.random.default_rng(2)
    other = _box_surface([0.12, 0.12, 0.5], 5000, rng) + [0.9, 0.9, 0.5]  # a thin pillar beside it
    r = measure_base([_cabinet(rng, 0.0), other], d=0.02)
    assert r.unrelated and not r.moved


@pytest.fixture(scope="module")
def drawer_capture(tmp_path_factory):
    render = pytest.importorskip("structuregs.capture.render")
    out = tmp_path_factory.mktemp("drawer") / "capture"
    render.render_capture(
        "builtin:drawer",
        out,
        render.RenderConfig(views=16, width=64, height=64, progress=False, depth=True),
    )
    return out


def _move_state(capture, out, M: np.ndarray):
    """A copy of ``capture`` whose 'end' photos look as if the object had been moved by ``M``
    (4x4, world frame) before they were taken."""
    import shutil

    shutil.copytree(capture, out)
    path = out / "end" / "cameras.json"
    cams = json.loads(path.read_text())
    for v in cams["views"]:
        v["world_to_camera"] = (np.asarray(v["world_to_camera"]) @ np.linalg.inv(M)).tolist()
    path.write_text(json.dumps(cams))
    return out


def test_cli_init_stops_on_a_moved_object(drawer_capture, tmp_path):
    from tests.helpers.safety import run_main

    M = np.eye(4)
    M[:3, :3] = Rotation.from_euler("z", 25, degrees=True).as_matrix()
    M[:3, 3] = [0.25, 0.1, 0.0]
    moved = _move_state(drawer_capture, tmp_path / "moved", M)
    code, _, err = run_main("init", moved, "--out", tmp_path / "init.json")
    line = " ".join(err.split())
    assert code == 2 and "moved between 'start' and 'end'" in line, err
    assert str(moved) in line and "init.check_base=false" in line
    assert not (tmp_path / "init.json").exists()
