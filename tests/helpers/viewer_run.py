"""A run folder of seconds for the viewer, splat and ROS-package tests: a box with a hinged lid.

RUN/fit/      two parts ("base", "lid") of Gaussians on their boxes, the lid's motion T1 a
              rotation of LID_OPEN rad about the hinge; the lid's SH is of degree 1
RUN/asset/    the matching URDF/MJCF asset (the exporter's writer, one box hull per link)
RUN/capture/  8 blank 32 x 32 views, 4 per state
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from exporters.asset import ArticulatedAsset, Joint, JointLimits, Link
from exporters.inertia import mass_properties
from exporters.writer import write_asset
from structuregs.capture.io import write_capture
from structuregs.capture.types import Capture, StateCapture, View
from structuregs.mesh import hemisphere_cameras
from structuregs.mesh.synthetic import gaussians_on_mesh
from structuregs.model.io import save_fit
from structuregs.model.types import FitResult, FittedPart, OrientedBox, PartGaussians, RigidMotion

BASE_EXTENTS = (0.4, 0.3, 0.2)
LID_EXTENTS = (0.4, 0.3, 0.02)
HINGE = np.array([-0.2, 0.0, 0.21])  # on the lid's back edge
HINGE_AXIS = np.array([0.0, -1.0, 0.0])  # positive q lifts the lid's front edge
LID_RANGE = (0.0, 1.2)  # rad
LID_OPEN = 1.0  # rad: the lid's angle at state 1


def _colored_box(extents, center, rgb) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents=np.asarray(extents, float))
    m.apply_translation(center)
    m.visual = trimesh.visual.ColorVisuals(
        m, vertex_colors=np.tile(np.array([*rgb, 255], np.uint8), (len(m.vertices), 1))
    )
    return m


def _link(name: str, mesh: trimesh.Trimesh) -> Link:
    hull = trimesh.Trimesh(mesh.vertices.copy(), mesh.faces.copy())
    mp = mass_properties([hull], name, density=500.0)
    return Link(name, [mesh], [hull], mp.mass, mp.com, mp.inertia)


def lid_motion(angle: float = LID_OPEN) -> RigidMotion:
    R = Rotation.from_rotvec(HINGE_AXIS * angle).as_matrix()
    return RigidMotion(R, HINGE - R @ HINGE)


def make_viewer_run(root: Path, gaussians_per_part: int = 400) -> Path:
    """Write the run folder described above under ``root`` and return it."""
    run = Path(root)
    base_c = np.array([0.0, 0.0, BASE_EXTENTS[2] / 2])
    lid_c = np.array([0.0, 0.0, 0.21])
    base_mesh = _colored_box(BASE_EXTENTS, base_c, (180, 60, 50))
    lid_mesh = _colored_box(LID_EXTENTS, lid_c, (60, 140, 200))

    rng = np.random.default_rng(0)
    g_base = gaussians_on_mesh(base_mesh, gaussians_per_part, color=(0.7, 0.25, 0.2), seed=1)
    g_lid = gaussians_on_mesh(lid_mesh, gaussians_per_part, color=(0.25, 0.55, 0.8), seed=2)
    sh1 = np.concatenate([g_lid.sh, 0.1 * rng.standard_normal((len(g_lid), 3, 3))], axis=1)
    g_lid = PartGaussians(g_lid.means, g_lid.covars, g_lid.opacities, sh1)
    parts = [
        FittedPart(
            0,
            "base",
            True,
            OrientedBox(base_c, np.eye(3), np.array(BASE_EXTENTS) / 2),
            RigidMotion.identity(),
            g_base,
        ),
        FittedPart(
            1,
            "lid",
            False,
            OrientedBox(lid_c, np.eye(3), np.array(LID_EXTENTS) / 2),
            lid_motion(),
            g_lid,
        ),
    ]
    cams = hemisphere_cameras(8, center=(0, 0, 0.12), radius=1.2, width=32, height=32)
    blank = np.zeros((32, 32, 3), np.uint8)
    views = [View(f"{i}", blank, np.zeros((32, 32), bool), c) for i, c in enumerate(cams)]
    cap = write_capture(
        Capture((StateCapture("start", views[:4]), StateCapture("end", views[4:]))),
        run / "capture",
    )
    save_fit(run / "fit", FitResult(parts, capture_path=str(cap)))

    origin = np.eye(4)
    origin[:3, 3] = HINGE
    lid_local = lid_mesh.copy()
    lid_local.apply_translation(-HINGE)
    asset = ArticulatedAsset(
        "box",
        [_link("base", base_mesh), _link("lid", lid_local)],
        [
            Joint(
                "joint_lid",
                "revolute",
                "base",
                "lid",
                origin=origin,
                axis=HINGE_AXIS.copy(),
                limits=JointLimits(*LID_RANGE),
            )
        ],
    )
    joints = {"joints": [{"name": "joint_lid", "type": "revolute", "amount": LID_OPEN}]}
    write_asset(asset, run / "asset", extra_files={"joints.json": joints})
    return run


@contextlib.contextmanager
def view_cli(path: Path, env: dict, port: int, timeout: float = 120.0):
    """``structuregs view PATH --port PORT`` in a process of its own (``env`` without a display
    serves the web viewer); yields (process, the URL it printed); stops it with Ctrl-C (SIGINT)
    and checks that it exits cleanly."""
    cmd = [sys.executable, "-m", "structuregs.cli", "view", str(path), "--port", str(port)]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
    )
    lines: list[str] = []
    try:
        end = time.monotonic() + timeout
        url = None
        assert proc.stdout is not None
        while url is None and time.monotonic() < end:
            line = proc.stdout.readline()
            if not line:
                break  # the process ended
            lines.append(line)
            if line.startswith("web viewer at "):
                url = line.split()[3]
        assert url is not None, "".join(lines)
        yield proc, url, lines
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise
    assert proc.returncode == 0, "".join(lines)
