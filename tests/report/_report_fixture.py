"""Tiny synthetic inputs for ``structuregs.report.html.build_report`` (no training, no rendering
of a real asset): a two-state capture of 2 views per state at 32x32, a two-part FitResult with a
few hundred Gaussians (base box + a door that rotates about a vertical hinge), a losses.csv, an
MJCF with one limited hinge, a sim-check and a metrics dict."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from structuregs.capture.types import Camera, Capture, StateCapture, View
from structuregs.geometry import look_at
from structuregs.model.types import FitResult, FittedPart, OrientedBox, PartGaussians, RigidMotion

SIZE = 32
HINGE = "door_hinge"
LOWER, UPPER = 0.0, 1.2
SH_C0 = 0.28209479177387814

MJCF = f"""<mujoco model="tiny_door">
  <compiler angle="radian"/>
  <visual><global offwidth="320" offheight="240"/></visual>
  <worldbody>
    <light pos="0 -1 2" dir="0 0.5 -1"/>
    <body name="base">
      <geom type="box" size="0.2 0.1 0.2" pos="0 0 0.2" rgba="0.5 0.5 0.5 1"/>
      <body name="door" pos="0.2 -0.1 0.2">
        <joint name="{HINGE}" type="hinge" axis="0 0 1" range="{LOWER} {UPPER}" limited="true"/>
        <geom type="box" size="0.2 0.01 0.2" pos="-0.2 -0.01 0" rgba="0.9 0.2 0.1 1"
              mass="0.5"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def make_camera(eye) -> Camera:
    K = np.array([[40.0, 0, SIZE / 2], [0, 40.0, SIZE / 2], [0, 0, 1]])
    return Camera(K=K, viewmat=look_at(eye, (0.0, 0.0, 0.2)), width=SIZE, height=SIZE)


def make_capture() -> Capture:
    rng = np.random.default_rng(0)
    states = []
    for s, name in enumerate(("start", "end")):
        views = []
        for i, eye in enumerate([(0.3, -1.5, 0.8), (-0.6, -1.4, 0.6)]):
            rgb = np.zeros((SIZE, SIZE, 3), np.uint8)
            rgb[8:24, 8:24] = (120 + 60 * s, 80, 40)  # a square, different per state
            rgb[8:24, 8:24] += rng.integers(0, 20, (16, 16, 3), dtype=np.uint8)
            mask = np.zeros((SIZE, SIZE), bool)
            mask[8:24, 8:24] = True
            views.append(View(f"{i:04d}", rgb, mask, make_camera(eye)))
        states.append(StateCapture(name, views))
    return Capture(states=tuple(states))


def _gaussians(box: OrientedBox, rgb, n: int, seed: int) -> PartGaussians:
    rng = np.random.default_rng(seed)
    local = rng.uniform(-1, 1, (n, 3)) * box.half_extents
    means = box.center + local @ box.rotation.T
    covars = np.tile(np.eye(3) * 0.02**2, (n, 1, 1))
    sh = np.zeros((n, 1, 3))
    sh[:, 0] = (np.asarray(rgb, float) - 0.5) / SH_C0
    return PartGaussians(means=means, covars=covars, opacities=np.full(n, 0.9), sh=sh)


def make_fit() -> FitResult:
    base = OrientedBox(np.array([0.0, 0.0, 0.2]), np.eye(3), np.array([0.2, 0.1, 0.2]))
    door = OrientedBox(np.array([0.0, -0.11, 0.2]), np.eye(3), np.array([0.2, 0.01, 0.2]))
    a = 0.8  # door opens by 0.8 rad about the hinge line x = 0.2, y = -0.1
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    pivot = np.array([0.2, -0.1, 0.0])
    motion = RigidMotion(R, pivot - R @ pivot)
    return FitResult(
        parts=[
            FittedPart(
                0,
                "base",
                True,
                base,
                RigidMotion.identity(),
                _gaussians(base, (0.5, 0.5, 0.5), 150, 1),
            ),
            FittedPart(1, "door", False, door, motion, _gaussians(door, (0.9, 0.2, 0.1), 100, 2)),
        ]
    )


JOINTS = [
    {
        "name": HINGE,
        "type": "revolute",
        "parent": "base",
        "child": "door",
        "axis": [0.0, 0.0, 1.0],
        "pivot": [0.2, -0.1, 0.2],
        "amount": 0.8,
        "lower": LOWER,
        "upper": UPPER,
        "screw_residual": 0.001,
    }
]

# the shape of sim_checks' report.json (CheckReport.to_dict())
CHECK = {
    "asset": "tiny_door",
    "models": ["model.xml"],
    "exit_code": 0,
    "load_error": None,
    "counts": {"pass": 1, "warn": 1, "fail": 0, "skip": 0},
    "seconds": 0.5,
    "config": {"duration": 2.0},
    "results": [
        {
            "model": "mujoco",
            "name": "stability",
            "status": "pass",
            "subject": "model",
            "message": "no NaN, max speed 1e-4 m/s",
        },
        {
            "model": "pybullet",
            "name": "joint_limits",
            "status": "warn",
            "subject": HINGE,
            "message": "limit reached in 0.1 s",
        },
    ],
}


def make_metrics() -> dict:
    """An eval.json as the pipeline writes it (EvalReport.to_dict()), with one warning."""
    from structuregs.eval.evaluate import EvalReport, PartMetrics

    part = PartMetrics(
        pred_part="door",
        gt_part="link_0",
        pred_joint=HINGE,
        gt_joint="joint_0",
        pred_type="revolute",
        gt_type="revolute",
        type_correct=True,
        axis_error_deg=0.25,
        pivot_error=0.004,
        motion_error=1.5,
        motion_error_unit="deg",
        cd_movable=2.5,
    )
    rep = EvalReport(
        parts=[part],
        cd_whole=0.75,
        cd_static=1.25,
        psnr=31.5,
        ssim=0.95,
        n_views=2,
        warnings=["part count differs: ground truth has 2 movable part(s)"],
        unmatched_gt=["link_1"],
        config={"n_points": 10000, "chamfer": "paris"},
    )
    return rep.to_dict()


def write_inputs(tmp: Path) -> dict:
    """Write losses.csv and model.xml under tmp; return ReportInputs keyword arguments."""
    steps = np.arange(0, 200, 10)
    lines = ["step,total,image,coverage,sat,zero"]
    for s in steps:
        lines.append(
            f"{s},{2.0 * np.exp(-s / 50) + 0.01:.6f},{np.exp(-s / 60):.6f},"
            f"{0.1 * np.exp(-s / 30) + 1e-4:.6f},{0.01:.6f},0"
        )
    (tmp / "losses.csv").write_text("\n".join(lines) + "\n")
    (tmp / "model.xml").write_text(MJCF)
    return {
        "title": "tiny door report",
        "capture": make_capture(),
        "fit": make_fit(),
        "joints": JOINTS,
        "losses_csv": tmp / "losses.csv",
        "asset_model": tmp / "model.xml",
        "check": CHECK,
        "metrics": make_metrics(),
        "timings": {"fit": 12.5, "mesh": 3.25},
        "n_views": 2,
    }
