"""`export --ros-package NAME`: the asset folder as a ROS package that pinocchio and urdfdom
load with no mesh folders passed (pinocchio's package_dirs), only the ROS environment's
ROS_PACKAGE_PATH, which a plain relative-path URDF does not get found by."""

from __future__ import annotations

import shutil
import subprocess
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from exporters.ros_package import check_ros_package_name, write_ros_package
from helpers.viewer_run import HINGE, HINGE_AXIS, make_viewer_run
from structuregs.errors import ExportError


@pytest.fixture(scope="module")
def package(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ros")
    run = make_viewer_run(root / "run", gaussians_per_part=10)
    pkg = root / "ws" / "box_lid"
    pkg.parent.mkdir()
    (run / "asset").rename(pkg)
    write_ros_package(pkg, "box_lid")
    return pkg


def test_package_layout(package):
    for f in ("package.xml", "CMakeLists.txt", "urdf/box_lid.urdf", "model.urdf"):
        assert (package / f).is_file(), f
    xml = (package / "package.xml").read_text()
    assert "<name>box_lid</name>" in xml and 'format="3"' in xml
    urdf = (package / "urdf" / "box_lid.urdf").read_text()
    meshes = [line.split('"')[1] for line in urdf.splitlines() if "<mesh filename=" in line]
    assert len(meshes) == 4 and all(m.startswith("package://box_lid/meshes/") for m in meshes)
    assert all((package / m.removeprefix("package://box_lid/")).is_file() for m in meshes)
    # model.urdf keeps the relative paths MuJoCo, PyBullet and `structuregs check` read
    assert 'filename="meshes/' in (package / "model.urdf").read_text()


def test_pinocchio_loads_the_package_without_package_dirs(package, monkeypatch):
    pin = pytest.importorskip("pinocchio")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(package.parent))
    model, collision, visual = pin.buildModelsFromUrdf(str(package / "urdf" / "box_lid.urdf"))
    assert model.nq == 1 and list(model.names)[1:] == ["joint_lid"]
    for geoms in (collision, visual):
        paths = sorted(Path(g.meshPath) for g in geoms.geometryObjects)
        assert len(paths) == 2 and all(p.is_file() and package in p.parents for p in paths)
    # pinocchio's kinematics of the package: the lid turns about the hinge
    data = model.createData()
    q = np.array([0.6])
    pin.forwardKinematics(model, data, q)
    pose = data.oMi[1]
    assert np.allclose(pose.translation, HINGE, atol=1e-9)
    assert np.allclose(pose.rotation, Rotation.from_rotvec(HINGE_AXIS * 0.6).as_matrix())
    # the same asset with relative mesh paths: pinocchio finds no mesh without package_dirs
    with pytest.raises(ValueError, match="could not be found"):
        pin.buildModelsFromUrdf(str(package / "model.urdf"))


def _check_urdf() -> str | None:
    found = shutil.which("check_urdf")
    if found:
        return found
    cmeel = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "bin" / "check_urdf"
    return str(cmeel) if cmeel.is_file() else None  # urdfdom's tool, shipped with `pin`


def test_urdfdom_parses_the_package_urdf(package):
    tool = _check_urdf()
    if tool is None:
        pytest.skip("urdfdom's check_urdf is not installed (pip install pin)")
    p = subprocess.run(
        [tool, str(package / "urdf" / "box_lid.urdf")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    assert "robot name is: box" in p.stdout and "child(1):  lid" in p.stdout


def test_names_are_checked_before_any_work(tmp_path):
    with pytest.raises(ExportError, match="REP 144.*box_lid"):
        check_ros_package_name("Box-Lid", tmp_path / "Box-Lid")
    with pytest.raises(ExportError, match=r"--out \.\.\./box_lid"):
        check_ros_package_name("box_lid", tmp_path / "asset")
    from structuregs.cli import app

    missing_fit = tmp_path / "no_fit"
    res = CliRunner().invoke(
        app, ["export", str(missing_fit), "--out", str(tmp_path / "asset"), "--ros-package", "box"]
    )
    assert res.exit_code != 0 and "--out .../box" in str(res.exception)
    assert not (tmp_path / "asset").exists()
