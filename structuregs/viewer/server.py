"""The web viewer: a viser server showing a ``ViewerScene`` in the browser.

The page holds the asset's visual meshes (and its collision hulls on a toggle), a slider per
joint with the URDF's limits, the fitted Gaussians of each part riding on their link, each
joint's axis, and the capture's cameras (state 0 blue, state 1 orange). Moving a slider sets
the joint; the link frames are placed by yourdfpy's forward kinematics of the URDF.

Scene node names (stable, read by tests and scripts): ``/asset`` (viser's URDF tree),
``/gaussians/<link>``, ``/axes/<joint>``, ``/cameras/state<S>/<k>``.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from structuregs.viewer.scene import ViewerScene, load_urdf, sh_to_rgb

STATE_COLORS = ((40, 110, 220), (235, 140, 30))  # cameras of state 0 / state 1
AXIS_COLOR = (220, 30, 30)


def _wxyz(R: np.ndarray) -> np.ndarray:
    from structuregs.geometry import matrix_to_quat

    return matrix_to_quat(np.asarray(R, float)[None])[0]


def _extent(scene: ViewerScene, robot) -> tuple[np.ndarray, float]:
    """Center and radius of what is shown, for the initial camera and the glyph sizes."""
    pts = [g.means for g in scene.gaussians.values() if len(g)]
    bounds = robot.scene.bounds if robot.scene is not None and robot.scene.geometry else None
    if bounds is not None:
        pts.append(np.asarray(bounds))
    if not pts:
        return np.zeros(3), 0.5
    allp = np.concatenate(pts)
    lo, hi = allp.min(0), allp.max(0)
    return (lo + hi) / 2, max(float(np.linalg.norm(hi - lo)) / 2, 0.05)


class WebViewer:
    """A running viewer of ``scene`` on ``host:port`` (the next free port from ``port`` up; 0:
    any free one). ``url`` tells the one taken."""

    def __init__(self, scene: ViewerScene, host: str = "127.0.0.1", port: int = 8080) -> None:
        import viser
        from viser.extras import ViserUrdf

        self.scene = scene
        self._lock = threading.Lock()
        self._robot = load_urdf(scene.urdf)  # forward kinematics (no meshes)
        self.server = viser.ViserServer(host=host, port=port, label="structuregs", verbose=False)
        srv = self.server
        srv.scene.set_up_direction("+z")
        self.urdf = ViserUrdf(
            srv, scene.urdf, root_node_name="/asset", load_meshes=True, load_collision_meshes=True
        )
        self.urdf.show_collision = False
        meshes = load_urdf(scene.urdf, meshes=True)
        center, radius = _extent(scene, meshes)
        self._link_nodes: dict[str, object] = {}
        for link, g in scene.gaussians.items():
            frame = srv.scene.add_frame(f"/gaussians/{link}", show_axes=False)
            self._link_nodes[link] = frame
            srv.scene.add_gaussian_splats(
                f"/gaussians/{link}/splats",
                centers=g.means.astype(np.float32),
                covariances=g.covars.astype(np.float32),
                rgbs=sh_to_rgb(g.sh).astype(np.float32),
                opacities=g.opacities.reshape(-1, 1).astype(np.float32),
            )
        self._axis_nodes: dict[str, object] = {}
        for j in scene.joints:
            frame = srv.scene.add_frame(f"/axes/{j.name}", show_axes=False)
            self._axis_nodes[j.name] = frame
            a = j.axis / max(float(np.linalg.norm(j.axis)), 1e-12)
            seg = np.stack([-a * radius, a * radius])[None].astype(np.float32)
            srv.scene.add_line_segments(
                f"/axes/{j.name}/line",
                points=seg,
                colors=AXIS_COLOR,
                thickness=4.0,
                thickness_units="screen",
            )
            srv.scene.add_label(f"/axes/{j.name}/label", j.name, position=tuple(a * radius * 1.05))
        self._camera_nodes = {
            s: srv.scene.add_frame(f"/cameras/state{s}", show_axes=False)
            for s in sorted({c.state for c in scene.cameras})
        }
        for k, cam in enumerate(scene.cameras):
            c2w = cam.c2w()
            srv.scene.add_camera_frustum(
                f"/cameras/state{cam.state}/{k}",
                fov=cam.vertical_fov(),
                aspect=cam.width / cam.height,
                scale=radius * 0.12,
                thickness=1.5,
                thickness_units="screen",
                color=STATE_COLORS[cam.state % 2],
                wxyz=_wxyz(c2w[:3, :3]),
                position=c2w[:3, 3],
            )
        srv.initial_camera.look_at = tuple(center)
        srv.initial_camera.position = tuple(center + radius * np.array([1.5, -1.7, 1.0]))
        self._build_gui()
        self.set_configuration(np.zeros(len(scene.joints)))

    # ------------------------------------------------------------------------------------ GUI
    def _build_gui(self) -> None:
        gui = self.server.gui
        self.sliders: dict[str, Any] = {}  # viser slider handles (their value is settable)
        with gui.add_folder("Joints"):
            for j in self.scene.joints:
                unit = "m" if j.type == "prismatic" else "rad"
                step = (j.upper - j.lower) / 200 if j.upper > j.lower else 1e-3
                slider = gui.add_slider(
                    f"{j.name} ({unit})",
                    min=j.lower,
                    max=j.upper,
                    step=step,
                    initial_value=min(max(0.0, j.lower), j.upper),
                )
                slider.on_update(lambda _event: self._sliders_changed())
                self.sliders[j.name] = slider
            if self.scene.state1:
                poses = gui.add_button_group("pose", ("state 0", "state 1"))
                poses.on_click(lambda e: self.show_state(int(e.target.value[-1])))
        with gui.add_folder("Show"):
            self.show_meshes = gui.add_checkbox("meshes", initial_value=True)
            self.show_hulls = gui.add_checkbox("collision hulls", initial_value=False)
            self.show_gaussians = gui.add_checkbox(
                "Gaussians", initial_value=bool(self.scene.gaussians)
            )
            self.show_axes = gui.add_checkbox("joint axes", initial_value=True)
            self.show_cameras = gui.add_checkbox("cameras", initial_value=bool(self.scene.cameras))
        self.show_meshes.on_update(lambda _e: self._toggle())
        self.show_hulls.on_update(lambda _e: self._toggle())
        self.show_gaussians.on_update(lambda _e: self._toggle())
        self.show_axes.on_update(lambda _e: self._toggle())
        self.show_cameras.on_update(lambda _e: self._toggle())
        self._toggle()

    def _toggle(self) -> None:
        self.urdf.show_visual = bool(self.show_meshes.value)
        self.urdf.show_collision = bool(self.show_hulls.value)
        for node in self._link_nodes.values():
            node.visible = bool(self.show_gaussians.value)  # type: ignore[attr-defined]
        for node in self._axis_nodes.values():
            node.visible = bool(self.show_axes.value)  # type: ignore[attr-defined]
        for node in self._camera_nodes.values():
            node.visible = bool(self.show_cameras.value)

    def show_state(self, state: int) -> None:
        """Set every joint to its value at the captured ``state`` (0: q = 0; 1: joints.json)."""
        q = np.array(
            [self.scene.state1.get(j.name, 0.0) if state else 0.0 for j in self.scene.joints]
        )
        for j, v in zip(self.scene.joints, q):
            self.sliders[j.name].value = float(np.clip(v, j.lower, j.upper))
        self.set_configuration(q)

    def _sliders_changed(self) -> None:
        self.set_configuration(
            np.array([float(self.sliders[j.name].value) for j in self.scene.joints])
        )

    # ------------------------------------------------------------------------------ the poses
    def link_pose(self, link: str) -> np.ndarray:
        """World pose [4, 4] of ``link`` at the current configuration."""
        with self._lock:
            return np.asarray(self._robot.get_transform(link, self.scene.root_link))

    def set_configuration(self, q: np.ndarray) -> None:
        """Joint values in the order of ``scene.joints`` (clipped to the limits)."""
        lo = np.array([j.lower for j in self.scene.joints])
        hi = np.array([j.upper for j in self.scene.joints])
        q = np.clip(np.asarray(q, float), lo, hi)
        with self._lock:
            self._robot.update_cfg(q)
            self.urdf.update_cfg(q)
            poses = {
                link: np.asarray(self._robot.get_transform(link, self.scene.root_link))
                for link in {*self._link_nodes, *(j.child for j in self.scene.joints)}
            }
        with self.server.atomic():
            for link, node in self._link_nodes.items():
                node.wxyz = _wxyz(poses[link][:3, :3])  # type: ignore[attr-defined]
                node.position = poses[link][:3, 3]  # type: ignore[attr-defined]
            for j in self.scene.joints:
                node = self._axis_nodes[j.name]
                node.wxyz = _wxyz(poses[j.child][:3, :3])  # type: ignore[attr-defined]
                node.position = poses[j.child][:3, 3]  # type: ignore[attr-defined]

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def stop(self) -> None:
        self.server.stop()
