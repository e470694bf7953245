"""The web viewer over the network on localhost: the page is served over HTTP, the scene comes
down the page's websocket (viser's wire format, read as the browser reads it), and setting a
joint's slider from the client moves the part's link, its Gaussians and its joint axis."""

from __future__ import annotations

import time
import urllib.request

import msgspec
import numpy as np
import pytest
import viser
import zstandard
from scipy.spatial.transform import Rotation
from viser._messages import GuiUpdateMessage, ViewerCameraMessage
from websockets.sync.client import connect

from helpers.viewer_run import HINGE, HINGE_AXIS, LID_RANGE, make_viewer_run
from structuregs.errors import StructureGSError
from structuregs.viewer.scene import load_scene
from structuregs.viewer.server import WebViewer


class Client:
    """A websocket client speaking viser's protocol, as the page's JavaScript does."""

    def __init__(self, url: str) -> None:
        self.ws = connect(
            url.replace("http://", "ws://"),
            subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
            max_size=None,
        )
        self.messages: list[dict] = []
        self._zstd = zstandard.ZstdDecompressor()

    def send(self, message) -> None:
        self.ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))

    def read_until(self, done, timeout: float = 10.0) -> list[dict]:
        """Messages received until ``done(new_messages)`` holds (or ``timeout`` seconds)."""
        new: list[dict] = []
        end = time.monotonic() + timeout
        while not done(new):
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(f"timed out; got {[m['type'] for m in new][-20:]}")
            raw = self.ws.recv(timeout=left)
            assert isinstance(raw, bytes)
            n = int.from_bytes(raw[:8], "little")
            size = int.from_bytes(raw[8:16], "little")
            body = self._zstd.decompress(raw[16 : 16 + size], max_output_size=n)
            new += msgspec.msgpack.decode(body)["messages"]
        self.messages += new
        return new

    def close(self) -> None:
        self.ws.close()


@pytest.fixture(scope="module")
def viewer(tmp_path_factory):
    run = make_viewer_run(tmp_path_factory.mktemp("viewer") / "run")
    app = WebViewer(load_scene(run), port=0)
    yield app
    app.stop()


def _last(messages: list[dict], kind: str, name: str) -> dict | None:
    hits = [m for m in messages if m["type"] == kind and m.get("name") == name]
    return hits[-1] if hits else None


def test_page_scene_and_slider_over_localhost(viewer):
    assert viewer.url.startswith("http://127.0.0.1:")
    with urllib.request.urlopen(viewer.url + "/", timeout=10) as r:
        page = r.read().decode()
    assert r.status == 200 and "<html" in page.lower() and "<script" in page.lower()

    client = Client(viewer.url)
    try:
        scene = client.read_until(lambda m: any(x["type"] == "ReplayDoneMessage" for x in m))
        names = {m.get("name") for m in scene}
        kinds = {(m["type"], m.get("name")) for m in scene}
        # both parts' Gaussians, each under its link's frame, with all their Gaussians
        for link in ("base", "lid"):
            assert ("GaussianSplatsMessage", f"/gaussians/{link}/splats") in kinds
        # visual meshes and collision hulls (the hulls hidden until their toggle is set)
        assert "/asset/visual/lid" in names and "/asset/collision/lid" in names
        assert sum(m["type"] == "GlbMessage" for m in scene) == 4  # 2 links x (visual, hull)
        hidden = _last(scene, "SetSceneNodeVisibilityMessage", "/asset/collision")
        assert hidden is not None and hidden["visible"] is False
        # the joint axis and the 8 cameras of the capture, 4 per state
        assert "/axes/joint_lid/line" in names
        frusta = [m["name"] for m in scene if m["type"] == "CameraFrustumMessage"]
        assert sorted(frusta) == sorted(
            [f"/cameras/state0/{k}" for k in range(4)]
            + [f"/cameras/state1/{k}" for k in range(4, 8)]
        )
        # one slider per joint, with the URDF's limits
        sliders = [m for m in scene if m["type"] == "GuiSliderMessage"]
        assert len(sliders) == 1
        props = sliders[0]["props"]
        assert props["label"].startswith("joint_lid")
        assert (props["min"], props["max"]) == pytest.approx(LID_RANGE)

        # a browser reports its camera first; then it moves the slider
        client.send(
            ViewerCameraMessage(
                (1.0, 0.0, 0.0, 0.0),
                (1.0, -1.0, 1.0),
                1.0,
                0.01,
                100.0,
                480,
                640,
                (0.0, 0.0, 0.1),
                (0.0, 0.0, 1.0),
            )  # fmt: skip
        )
        time.sleep(0.3)  # the server registers the client on its first camera message
        q = 0.9
        client.send(GuiUpdateMessage(sliders[0]["uuid"], {"value": q}))
        moved = client.read_until(
            lambda m: all(
                _last(m, "SetOrientationMessage", n) is not None
                for n in ("/gaussians/lid", "/asset/visual/lid", "/axes/joint_lid")
            )
        )
    finally:
        client.close()
    want = Rotation.from_rotvec(HINGE_AXIS * q).as_quat(scalar_first=True)
    for node in ("/gaussians/lid", "/asset/visual/lid", "/axes/joint_lid"):
        wxyz = np.asarray(_last(moved, "SetOrientationMessage", node)["wxyz"])
        assert abs(float(np.dot(wxyz, want))) == pytest.approx(1.0, abs=1e-6), node
    # the hinge stays where it is; the lid's front edge rises by sin(q) x its depth
    assert np.allclose(viewer.link_pose("lid")[:3, 3], HINGE)
    front = viewer.link_pose("lid") @ np.array([0.4, 0.0, 0.0, 1.0])
    assert front[2] - HINGE[2] == pytest.approx(0.4 * np.sin(q), abs=1e-9)
    assert _last(moved, "SetOrientationMessage", "/gaussians/base") is None  # the base stays


def test_collision_toggle_and_limits(viewer):
    viewer.show_hulls.value = True
    assert viewer.urdf.show_collision
    viewer.show_hulls.value = False
    assert not viewer.urdf.show_collision
    viewer.set_configuration(np.array([5.0]))  # past the upper limit: clipped to it
    R = viewer.link_pose("lid")[:3, :3]
    assert np.allclose(R, Rotation.from_rotvec(HINGE_AXIS * LID_RANGE[1]).as_matrix())


def test_scene_of_an_asset_alone_and_bad_inputs(tmp_path):
    run = make_viewer_run(tmp_path / "run", gaussians_per_part=20)
    inside = load_scene(run / "asset")  # an asset folder in a run folder finds the run's fit
    assert set(inside.gaussians) == {"base", "lid"} and len(inside.cameras) == 8
    (tmp_path / "alone").mkdir()
    for f in (run / "asset").iterdir():
        if f.is_file():
            (tmp_path / "alone" / f.name).write_bytes(f.read_bytes())
    alone = load_scene(tmp_path / "alone" / "model.urdf")
    assert alone.gaussians == {} and alone.cameras == [] and alone.joint_names == ["joint_lid"]
    with pytest.raises(StructureGSError, match="not found"):
        load_scene(tmp_path / "missing")
    (tmp_path / "alone" / "model.urdf").unlink()
    with pytest.raises(StructureGSError, match="no model.urdf beside"):
        load_scene(tmp_path / "alone" / "model.xml")


def test_state_1_pose_puts_the_gaussians_where_the_fit_has_them(viewer):
    """The Gaussians in their link's frame, posed by the URDF at state 1 (joints.json's amount),
    are the fit's Gaussians moved by the part's motion T1: the viewer's frames and the
    exporter's agree."""
    from structuregs.model.io import load_fit
    from structuregs.viewer.splats import state_gaussians

    assert viewer.scene.state1 == {"joint_lid": pytest.approx(1.0)}
    fit = load_fit(viewer.scene.fit_dir)
    for state in (1, 0):
        viewer.show_state(state)
        assert viewer.sliders["joint_lid"].value == pytest.approx(state * 1.0)
        for part in fit.parts:
            want = state_gaussians(part, state)
            local = viewer.scene.gaussians[part.name]
            T = viewer.link_pose(part.name)
            assert np.allclose(local.means @ T[:3, :3].T + T[:3, 3], want.means, atol=1e-9)
            R = T[:3, :3]
            assert np.allclose(R @ local.covars @ R.T, want.covars, atol=1e-12)
