"""The post-fit half of the pipeline on oracle fits (Gaussians on the ground-truth meshes, T1 from
the ground-truth joints), so that every number below is independent of training quality:

    render_capture -> oracle fit (OUT/fit) -> run_pipeline(from_stage="articulate")
        -> articulate/joints.json, mesh/, asset/, check/report.json, eval.json, report.html

Objects: builtin:drawer (prismatic), builtin:laptop (revolute) and the PartNet microwave
(revolute, a door 1.3 m tall), rendered at 64 px with 16 views per state.

Tolerances (stated once, used below):
- joints: axis < 0.5 deg, pivot line distance < 5 mm, amount/range within 1 %;
- meshes: watertight; mean exact point-to-mesh distance GT -> mesh (completeness) below 2.5 %
  of the GT part's bounding-box diagonal, mesh -> GT (accuracy) below 2.5 % too, 7 % for the
  two parts with a cavity (see ACCURATE_TOL_FRAC);
- exported kinematics: MuJoCo FK of the child at q = amount reproduces T1 to 1e-6.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import trimesh

from helpers.oracle import oracle_fit
from structuregs.capture.io import read_capture
from structuregs.capture.render import RenderConfig, render_capture
from structuregs.eval.metrics import sample_surface
from structuregs.model.io import load_fit, save_fit
from structuregs.pipeline.run import run_pipeline
from structuregs.settings.resolve import from_options

REPO = Path(__file__).resolve().parents[2]
MICROWAVE = (
    REPO.parent / "shared" / "assets" / "partnet" / "gensim2_microwave_7304" / "mobility.urdf"
)
OBJECTS = {"drawer": "builtin:drawer", "laptop": "builtin:laptop", "microwave": str(MICROWAVE)}

VIEWS, SIZE, GAUSSIANS = 16, 64, 2000
AXIS_TOL_DEG = 0.5
PIVOT_TOL_M = 5e-3
RANGE_TOL_FRAC = 0.01
COMPLETE_TOL_FRAC = 0.025
# mesh -> GT accuracy: 2.5 % of the diagonal, except where a part has a cavity that only a few
# views see into (the drawer's carcass, the microwave's oven): the mesh stage fills voxels no
# view updated inside the part's box (docs/post_processing.md), so those parts come out partly
# solid (measured 4.6 % and 4.1 % of the diagonal; 1.6 / 1.7 voxel with exact depth instead of
# Gaussians, so it is the Gaussians' splatted depth at the opening plus that rule).
ACCURATE_TOL_FRAC = {"drawer": 0.07, "laptop": 0.025, "microwave": 0.07}
FK_TOL = 1e-6
CFG = from_options(
    device="cpu",
    mesh_image_size=SIZE,
    face_budget=2000,
    max_hulls=4,
    check_duration=0.5,
    progress=False,
)
TIMINGS: dict[str, float] = {}


@pytest.fixture(scope="session", autouse=True)
def _cold_coacd_cache(tmp_path_factory):
    """A CoACD cache of this test run only: timings are cold-cache, nothing shared is touched."""
    old = os.environ.get("STRUCTUREGS_COACD_CACHE")
    os.environ["STRUCTUREGS_COACD_CACHE"] = str(tmp_path_factory.mktemp("coacd_cache"))
    yield
    if old is None:
        os.environ.pop("STRUCTUREGS_COACD_CACHE", None)
    else:
        os.environ["STRUCTUREGS_COACD_CACHE"] = old


class Run:
    def __init__(self, name: str, capture_dir: Path, out: Path, summary: dict, seconds: float):
        self.name, self.capture_dir, self.out, self.summary = name, capture_dir, out, summary
        self.seconds = seconds
        self.capture = read_capture(capture_dir)
        self.gt = self.capture.gt

    def joints(self) -> list[dict]:
        return json.loads((self.out / "articulate" / "joints.json").read_text())["joints"]


_RUNS: dict[str, Run] = {}


def _capture(name: str, root: Path) -> Path:
    if name == "microwave" and not MICROWAVE.is_file():
        pytest.skip(f"shared asset not found: {MICROWAVE}")
    cap = root / "capture"
    if not (cap / "gt.json").is_file():
        render_capture(
            OBJECTS[name],
            cap,
            RenderConfig(views=VIEWS, width=SIZE, height=SIZE, seed=0, progress=False),
            overwrite=True,
        )
    return cap


def get_run(name: str, tmp_path_factory) -> Run:
    """Render + oracle fit + run_pipeline(from 'articulate'), once per object per session."""
    if name not in _RUNS:
        t0 = time.perf_counter()
        root = tmp_path_factory.mktemp(f"oracle_{name}")
        cap = _capture(name, root)
        out = root / "out"
        save_fit(out / "fit", oracle_fit(read_capture(cap), GAUSSIANS))
        summary = run_pipeline(cap, out, CFG, from_stage="articulate", name=name)
        _RUNS[name] = Run(name, cap, out, summary, time.perf_counter() - t0)
        TIMINGS[name] = _RUNS[name].seconds
        print(
            f"\n[oracle {name}] {_RUNS[name].seconds:.1f} s, stages "
            f"{ {k: round(v, 1) for k, v in summary['timings'].items()} }"
        )
    return _RUNS[name]


@pytest.fixture(params=list(OBJECTS))
def run(request, tmp_path_factory) -> Run:
    return get_run(request.param, tmp_path_factory)


def _signed_axis(axis, amount) -> np.ndarray:
    a = np.asarray(axis, float) * np.sign(amount)
    return a / np.linalg.norm(a)


def _angle_deg(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _line_distance(p1, d1, p2, d2) -> float:
    p1, d1, p2, d2 = (np.asarray(x, float) for x in (p1, d1, p2, d2))
    n = np.cross(d1, d2)
    if np.linalg.norm(n) < 1e-9:  # parallel lines
        w = p2 - p1
        return float(np.linalg.norm(w - (w @ d1) / (d1 @ d1) * d1))
    return float(abs((p2 - p1) @ n) / np.linalg.norm(n))


def surface_distance(a, b, n: int = 3000) -> tuple[float, float]:
    """(accuracy, completeness): mean exact distance of samples of a to surface b, and of
    samples of b to surface a."""
    pa, pb = sample_surface(a, n, 1), sample_surface(b, n, 2)
    d1 = np.abs(trimesh.proximity.closest_point(b, pa)[1])
    d2 = np.abs(trimesh.proximity.closest_point(a, pb)[1])
    return float(d1.mean()), float(d2.mean())


# ------------------------------------------------------------------------------------ joints


def test_joints_recover_ground_truth(run):
    joints = run.joints()
    assert len(joints) == len(run.gt.joints) == 1
    (j,), (g,) = joints, run.gt.joints
    assert j["child"] == g.child or j["child"] in [p.name for p in run.gt.parts if p.movable]
    assert j["type"] == g.type
    assert (
        _angle_deg(_signed_axis(j["axis"], j["amount"]), _signed_axis(g.axis, g.amount))
        < AXIS_TOL_DEG
    )
    if g.type == "revolute":
        assert _line_distance(j["pivot"], j["axis"], g.pivot, g.axis) < PIVOT_TOL_M
    assert abs(abs(j["amount"]) - abs(g.amount)) < RANGE_TOL_FRAC * abs(g.amount)
    # the range spans the two observed states: [min(0, q1), max(0, q1)]
    lo, hi = sorted((0.0, j["amount"]))
    tol = RANGE_TOL_FRAC * abs(g.amount)
    assert abs(j["lower"] - lo) < tol and abs(j["upper"] - hi) < tol
    assert j["upper"] - j["lower"] == pytest.approx(abs(g.amount), rel=RANGE_TOL_FRAC)


# ------------------------------------------------------------------------------------ meshes


def test_part_meshes_watertight_and_close_to_gt(run):
    index = json.loads((run.out / "mesh" / "meshes.json").read_text())
    by_name = {r["name"]: r for r in index["parts"]}
    assert sorted(by_name) == sorted(p.name for p in run.gt.parts)
    report = {}
    cavity_free = {"drawer", "link_1", "screen", "base"} - {"base"} | (
        {"base"} if run.name == "laptop" else set()
    )
    for p in run.gt.parts:
        rec = by_name[p.name]
        mesh = trimesh.load(run.out / "mesh" / rec["file"], force="mesh", process=True)
        gt = trimesh.load(p.mesh, force="mesh", process=True)
        assert mesh.is_watertight and rec["watertight"], f"{p.name}: not watertight"
        assert len(mesh.faces) <= CFG.mesh.face_budget * 1.1
        diag = float(np.linalg.norm(gt.extents))
        acc, comp = surface_distance(mesh, gt)
        report[p.name] = (round(acc * 1000, 1), round(comp * 1000, 1), round(diag, 3))
    print(f"[oracle {run.name}] mesh->gt, gt->mesh mean distance (mm), GT diagonal (m): {report}")
    for name, (acc, comp, diag) in report.items():
        assert comp < COMPLETE_TOL_FRAC * diag * 1000, (run.name, name, report[name])
        tol = COMPLETE_TOL_FRAC if name in cavity_free else ACCURATE_TOL_FRAC[run.name]
        assert acc < tol * diag * 1000, (run.name, name, report[name])


# ------------------------------------------------------------------------------------ asset


def _fk_motion(model_path: Path, joint: str, child: str, q: float):
    """Relative world motion (R, t) of body ``child`` between qpos0 and joint = q."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(model_path))
    d = mujoco.MjData(m)
    jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, child)
    assert jid >= 0 and bid >= 0, f"{model_path.name}: no joint {joint!r} / body {child!r}"
    mujoco.mj_kinematics(m, d)
    R0, p0 = d.xmat[bid].reshape(3, 3).copy(), d.xpos[bid].copy()
    d.qpos[m.jnt_qposadr[jid]] = q
    mujoco.mj_kinematics(m, d)
    R1, p1 = d.xmat[bid].reshape(3, 3).copy(), d.xpos[bid].copy()
    R = R1 @ R0.T
    return R, p1 - R @ p0, (float(m.jnt_range[jid][0]), float(m.jnt_range[jid][1]))


def test_asset_files_compile_and_reproduce_gt_motion(run):
    from structuregs.articulate import joint_motion

    asset = run.out / "asset"
    for f in ("model.urdf", "model.xml", "scene.xml", "expected_limits.json"):
        assert (asset / f).is_file(), f
    (j,), (g,) = run.joints(), run.gt.joints
    gt_motion = joint_motion(g.type, g.axis, g.pivot, g.amount)
    for model in ("model.urdf", "model.xml", "scene.xml"):
        R, t, rng = _fk_motion(asset / model, j["name"], j["child"], j["amount"])
        assert np.abs(R - gt_motion.R).max() < FK_TOL, model
        assert np.abs(t - gt_motion.t).max() < FK_TOL, model
        assert rng == pytest.approx((j["lower"], j["upper"]), abs=1e-6), model
    spec = json.loads((asset / "expected_limits.json").read_text())["joints"][j["name"]]
    assert spec["type"] == g.type
    assert (spec["lower"], spec["upper"]) == pytest.approx((j["lower"], j["upper"]), abs=1e-6)
    assert _angle_deg(spec["axis"], j["axis"]) < 1e-4


def test_sim_check_passes(run):
    rep = json.loads((run.out / "check" / "report.json").read_text())
    failed = [
        (r["model"], r["name"], r["message"]) for r in rep["results"] if r["status"] == "fail"
    ]
    assert rep["exit_code"] == 0 and not failed, failed
    assert rep["counts"]["pass"] >= 30
    assert run.summary["check"] == "pass"
    assert (run.out / "check" / "junit.xml").is_file()


def test_eval_near_zero_joint_errors(run):
    ev = json.loads((run.out / "eval.json").read_text())
    s = ev["summary"]
    assert s["type_accuracy"] == 1.0
    assert s["axis_error_deg"] < 1e-3
    if run.gt.joints[0].type == "revolute":
        assert s["pivot_error"] < 1e-4 and s["geodesic_error_deg"] < 1e-3
    else:
        assert s["pivot_error"] is None and s["translation_error"] < 1e-6
    assert not ev["unmatched_gt"] and not ev["unmatched_pred"]
    # Chamfer (PARIS convention: squared distances x 1000) of a TSDF mesh against the GT mesh;
    # bounded by the mesh test's tolerance: (2 % of the diagonal)^2 x 1000 per side.
    diag = max(
        float(np.linalg.norm(trimesh.load(p.mesh, force="mesh").extents)) for p in run.gt.parts
    )
    bound = 2 * (ACCURATE_TOL_FRAC[run.name] * diag) ** 2 * 1000
    for k in ("cd_static", "cd_movable", "cd_whole"):
        assert s[k] is not None and 0 <= s[k] < bound, (k, s[k], bound)


def test_report_self_contained_with_joints_table(run):
    html = (run.out / "report.html").read_text()
    refs = re.findall(r"""(?:src|href)\s*=\s*['"]?([^'" >]+)""", html)
    assert refs and all(r.startswith(("data:", "#")) for r in refs), [
        r[:60] for r in refs if not r.startswith("data:")
    ]
    assert not re.search(r"https?://(?!www\.w3\.org/2000/svg)", html)
    joints_section = html.split("<h2>Joints</h2>", 1)[1].split("<h2>", 1)[0]
    j = run.joints()[0]
    for cell in (j["name"], j["type"], j["child"]):
        assert f">{cell}<" in joints_section, cell
    assert "data:image/gif" in html, "the MuJoCo sweep of the asset is missing"
    assert "could not render" not in html.lower()


# ------------------------------------------------------------------------------------ reruns


def _env_headless() -> dict:
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL", "PYOPENGL_PLATFORM")
    }
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def test_cli_run_from_articulate_matches_api(tmp_path_factory):
    """`structuregs run CAPTURE --out OUT --from articulate` in a fresh process with no display
    and no MUJOCO_GL: same joints and byte-identical model files as the in-process run, the sim
    check passes and the report has its MuJoCo sweep."""
    ref = get_run("laptop", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli_run") / "out"
    shutil.copytree(ref.out / "fit", out / "fit")
    cmd = [
        sys.executable,
        "-m",
        "structuregs.cli",
        "run",
        str(ref.capture_dir),
        "--out",
        str(out),
        "--from",
        "articulate",
        "--device",
        "cpu",
        "--name",
        "laptop",
        "--mesh-image-size",
        str(SIZE),
        "--face-budget",
        str(CFG.mesh.face_budget),
        "--max-hulls",
        str(CFG.collision.max_convex_hull),
        "--check-duration",
        str(CFG.check.duration),
    ]
    p = subprocess.run(
        cmd, check=False, capture_output=True, text=True, env=_env_headless(), timeout=600
    )
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    for key in ("URDF:", "MJCF:", "report:", "sim check: pass"):
        assert key in p.stdout, p.stdout
    assert (out / "articulate" / "joints.json").read_text() == (
        ref.out / "articulate" / "joints.json"
    ).read_text()
    for f in ("model.urdf", "model.xml"):
        assert (out / "asset" / f).read_bytes() == (ref.out / "asset" / f).read_bytes(), f
    html = (out / "report.html").read_text()
    assert "data:image/gif" in html and "could not render" not in html.lower()


def test_rerun_from_mesh_reuses_fit_and_joints(tmp_path_factory):
    """--from mesh keeps fit/ and articulate/ as they are and uses joints.json from disk: an
    edited limit there ends up in the asset."""
    ref = get_run("drawer", tmp_path_factory)
    out = tmp_path_factory.mktemp("rerun") / "out"
    shutil.copytree(ref.out, out)
    jpath = out / "articulate" / "joints.json"
    data = json.loads(jpath.read_text())
    data["joints"][0]["upper"] = 1.5 * data["joints"][0]["upper"]
    jpath.write_text(json.dumps(data))
    fit_before = {f.name: f.read_bytes() for f in (out / "fit").rglob("*") if f.is_file()}
    mesh_json = out / "mesh" / "meshes.json"
    mesh_mtime = mesh_json.stat().st_mtime_ns
    summary = run_pipeline(ref.capture_dir, out, CFG, from_stage="mesh", name="drawer")
    assert {f.name: f.read_bytes() for f in (out / "fit").rglob("*") if f.is_file()} == fit_before
    assert jpath.read_text() == json.dumps(data)  # articulate was not rerun
    assert mesh_json.stat().st_mtime_ns != mesh_mtime  # mesh was
    assert summary["check"] == "pass"
    assert summary["timings"]["articulate"] == ref.summary["timings"]["articulate"]  # kept
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(out / "asset" / "model.xml"))
    assert m.jnt_range[0][1] == pytest.approx(data["joints"][0]["upper"], abs=1e-6)
    # from a later stage with a missing earlier folder: a clear error, nothing run
    shutil.rmtree(out / "mesh")
    from structuregs.errors import StructureGSError

    with pytest.raises(StructureGSError, match="meshes.json"):
        run_pipeline(ref.capture_dir, out, CFG, from_stage="export", name="drawer")


def test_from_report_keeps_check_verdict(tmp_path_factory):
    """--from report does not rerun the checks but still reports their verdict."""
    ref = get_run("laptop", tmp_path_factory)
    out = tmp_path_factory.mktemp("from_report") / "out"
    shutil.copytree(ref.out, out)
    summary = run_pipeline(ref.capture_dir, out, CFG, from_stage="report", name="laptop")
    assert summary["check"] == "pass"
    rep = json.loads((out / "check" / "report.json").read_text())
    rep["exit_code"] = 1
    (out / "check" / "report.json").write_text(json.dumps(rep))
    assert run_pipeline(ref.capture_dir, out, CFG, from_stage="report")["check"] == "fail"


def test_from_eval_with_held_out_views_scores_nvs(tmp_path_factory):
    """holdout_every=4: nvs/ gets a rendered and a ground-truth image per held-out view and
    eval.json PSNR/SSIM from them (oracle Gaussians colored from the images: measured 19.1 dB,
    SSIM 0.69 at 64 px)."""
    ref = get_run("laptop", tmp_path_factory)
    out = tmp_path_factory.mktemp("nvs") / "out"
    shutil.copytree(ref.out, out)
    cfg = from_options(device="cpu", holdout_every=4, progress=False)
    run_pipeline(ref.capture_dir, out, cfg, from_stage="eval", name="laptop")
    preds = sorted((out / "nvs").glob("*_pred.png"))
    assert len(preds) == 2 * (VIEWS // 4)
    assert all(p.with_name(p.name.replace("_pred", "_gt")).is_file() for p in preds)
    ev = json.loads((out / "eval.json").read_text())
    assert ev["n_views"] == len(preds)
    assert ev["summary"]["psnr"] > 16.0 and ev["summary"]["ssim"] > 0.55, ev["summary"]
    assert ev["summary"]["axis_error_deg"] < 1e-3


# ------------------------------------------------------------------------------------ export CLI


def test_export_cli_on_oracle_fit(tmp_path_factory):
    """`structuregs export FIT_DIR --out ASSET`: joints from the fit's T1, meshes, URDF/MJCF."""
    from typer.testing import CliRunner

    from structuregs.cli import app

    ref = get_run("laptop", tmp_path_factory)
    asset = tmp_path_factory.mktemp("export_cli") / "laptop"  # also laid out as a ROS package
    res = CliRunner().invoke(
        app,
        [
            "export",
            str(ref.out / "fit"),
            "--out",
            str(asset),
            "--name",
            "laptop",
            "--ros-package",
            "laptop",
            "--device",
            "cpu",
            "--mesh-image-size",
            str(SIZE),
            "--face-budget",
            str(CFG.mesh.face_budget),
            "--max-hulls",
            str(CFG.collision.max_convex_hull),
        ],
    )
    assert res.exit_code == 0, (res.output, res.exception)
    assert "1 joints" in res.output
    for f in ("model.urdf", "model.xml", "scene.xml", "expected_limits.json", "joints.json"):
        assert (asset / f).is_file(), f
    assert (asset / "package.xml").is_file() and "package://laptop/meshes/" in (
        asset / "urdf" / "laptop.urdf"
    ).read_text()
    (j,) = json.loads((asset / "joints.json").read_text())["joints"]
    assert j == ref.joints()[0]
    # the same fit and settings as the pipeline run: the same model files
    for f in ("model.urdf", "model.xml"):
        assert (asset / f).read_bytes() == (ref.out / "asset" / f).read_bytes(), f

    # a fit whose recorded capture is gone: a clear message naming --capture
    fit2 = tmp_path_factory.mktemp("export_cli_bad") / "fit"
    fit = load_fit(ref.out / "fit")
    fit.capture_path = "no/such/capture"
    save_fit(fit2, fit)
    res = CliRunner().invoke(app, ["export", str(fit2), "--out", str(fit2.parent / "a")])
    assert res.exit_code != 0 and "--capture" in str(res.exception)
    assert not (fit2.parent / "a").exists()


# ------------------------------------------------------------------------------------ view


@pytest.mark.slow  # 20-40 s on 2 cores: the viewer loads the laptop's textured meshes and Gaussians
def test_view_without_display_serves_the_laptop_run(tmp_path_factory):
    from helpers.viewer_run import view_cli

    ref = get_run("laptop", tmp_path_factory)
    with view_cli(ref.out, _env_headless(), 0) as (_, url, lines):
        page = urllib.request.urlopen(url, timeout=30).read()
    assert b"<html" in page.lower()
    out = "".join(lines)
    assert "model.urdf" in out and "Gaussians of" in out and "cameras from" in out


def test_view_of_a_folder_without_a_model(tmp_path_factory):
    """Reported before anything is served (no display here: the web viewer's path)."""
    empty = tmp_path_factory.mktemp("empty_asset")
    p = subprocess.run(
        [sys.executable, "-m", "structuregs.cli", "view", str(empty)],
        check=False,
        capture_output=True,
        text=True,
        env=_env_headless(),
        timeout=120,
    )
    assert p.returncode == 2 and "no model.urdf or mobility.urdf" in p.stderr


# ------------------------------------------------------------------------------------ config


def test_stage_settings_follow_the_preset(tmp_path_factory):
    """quick -> the quick mesh and CoACD presets; explicit fields override; pipeline.json
    records what the stages actually used."""
    from exporters.collision import PRESETS
    from structuregs.mesh import mesh_preset
    from structuregs.pipeline.stages import collision_config, mesh_config

    q = from_options(device="cpu")
    assert mesh_config(q).voxel_fraction == mesh_preset("quick").voxel_fraction
    assert mesh_config(q).max_image_size == mesh_preset("quick").max_image_size
    assert collision_config(q) == PRESETS["quick"]
    p = from_options(
        preset="paper", device="cpu", mesh_image_size=200, face_budget=1234, max_hulls=3
    )
    assert mesh_config(p).max_image_size == 200 and mesh_config(p).face_budget == 1234
    assert mesh_config(p).voxel_fraction == mesh_preset("paper").voxel_fraction
    assert collision_config(p).max_convex_hull == 3
    assert collision_config(p).resolution == PRESETS["paper"].resolution
    ref = get_run("laptop", tmp_path_factory)
    resolved = json.loads((ref.out / "pipeline.json").read_text())["resolved"]
    assert resolved["mesh"]["max_image_size"] == SIZE
    assert resolved["collision"]["max_convex_hull"] == CFG.collision.max_convex_hull
    used = json.loads((ref.out / "mesh" / "meshes.json").read_text())["config"]
    assert used == resolved["mesh"]


def test_export_stage_merges_fixed_parts_into_the_base(tmp_path_factory):
    """A part whose joint is 'fixed' stays in the asset (merged into the base link) instead of
    vanishing; with no movable part left, a clear error."""
    import dataclasses

    import mujoco

    from structuregs.articulate import JointEstimate
    from structuregs.errors import StructureGSError
    from structuregs.mesh import read_part_meshes
    from structuregs.pipeline.stages import export_stage

    ref = get_run("laptop", tmp_path_factory)
    fit = load_fit(ref.out / "fit")
    meshes = read_part_meshes(ref.out / "mesh")
    (real,) = [JointEstimate.from_dict(j) for j in ref.joints()]
    # a third part: a copy of the screen shifted 5 cm below the base, "fixed"
    extra = meshes["screen"].copy()
    extra.apply_translation([0.0, 0.0, -0.05])
    meshes["stand"] = extra
    fixed = dataclasses.replace(
        real, name="joint_stand", child="stand", type="fixed", lower=0.0, upper=0.0, amount=0.0
    )
    out = tmp_path_factory.mktemp("fixed") / "asset"
    export_stage(fit, [real, fixed], meshes, out, CFG, "laptop")
    m = mujoco.MjModel.from_xml_path(str(out / "model.xml"))
    assert m.njnt == 1
    m_ref = mujoco.MjModel.from_xml_path(str(ref.out / "asset" / "model.xml"))
    base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base")
    base_ref = mujoco.mj_name2id(m_ref, mujoco.mjtObj.mjOBJ_BODY, "base")
    # the stand (~0.84 l) joins the base (~1.6 l): the base link gets its mass too
    assert m.body_mass[base] > 1.3 * m_ref.body_mass[base_ref], (m.body_mass, m_ref.body_mass)
    assert m.body_subtreemass[0] == pytest.approx(m.body_mass.sum())
    with pytest.raises(StructureGSError, match="no movable part"):
        export_stage(fit, [fixed], meshes, out.parent / "none", CFG, "laptop")
    assert not (out.parent / "none").exists()
