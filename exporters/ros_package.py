"""An asset folder laid out as a ROS package (``export --ros-package NAME``).

    NAME/                  the asset folder, named as the package
      package.xml          format 3; ament_cmake under ROS 2, catkin under ROS 1
      CMakeLists.txt       installs urdf/ and meshes/ into share/NAME
      urdf/NAME.urdf       model.urdf with every mesh as package://NAME/meshes/...
      model.urdf, model.xml, meshes/ ...   the asset as written (MuJoCo, PyBullet and
                                           `structuregs check` read model.urdf's relative paths)

ROS tools (RViz, robot_state_publisher's robot_description, pinocchio, urdfdom) resolve
``package://NAME/...`` by the package's folder: a ROS workspace's ``src/NAME`` or a folder named
NAME on ROS_PACKAGE_PATH (ROS 1) or under AMENT_PREFIX_PATH's ``share/`` (ROS 2, after
installing), so the asset folder must be named NAME.
"""

from __future__ import annotations

import re
from pathlib import Path
from xml.sax.saxutils import escape

from exporters.meshfiles import MESH_DIR
from structuregs.errors import ExportError
from structuregs.run_layout import URDF_FILE

ROS_NAME = re.compile(r"^[a-z][a-z0-9_]*$")  # REP 144: package names
URDF_SUBDIR = "urdf"


def check_ros_package_name(name: str, out_dir: Path | str) -> None:
    """Refuse a package name ROS does not accept, or an asset folder of another name (checked
    before any work: ``package://NAME`` is looked up by the folder's name)."""
    if not ROS_NAME.match(name):
        raise ExportError(
            f"--ros-package {name!r}: a ROS package name is lowercase letters, digits and "
            "underscores, starting with a letter (REP 144), e.g. "
            f"{re.sub(r'[^a-z0-9_]+', '_', name.lower()).strip('_') or 'my_object'}"
        )
    folder = Path(out_dir).resolve().name
    if folder != name:
        raise ExportError(
            f"--ros-package {name}: the asset folder is named {folder!r}, but ROS tools find "
            f"package://{name}/ by the folder's name; write it to --out .../{name}"
        )


def package_urdf_text(urdf_text: str, name: str) -> str:
    """``urdf_text`` with each ``filename="meshes/..."`` as ``package://NAME/meshes/...``."""
    text, n = re.subn(
        rf'filename="{re.escape(MESH_DIR)}/', f'filename="package://{name}/{MESH_DIR}/', urdf_text
    )
    if n == 0 and "<mesh" in urdf_text:
        raise ExportError(f"the URDF's meshes are not under {MESH_DIR}/; cannot lay out a package")
    return text


def _package_xml(name: str, robot: str) -> str:
    return f"""<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>{name}</name>
  <version>0.0.0</version>
  <description>Articulated model {escape(robot)} (URDF, meshes) reconstructed by structuregs.</description>
  <maintainer email="user@example.com">structuregs user</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend condition="$ROS_VERSION == 1">catkin</buildtool_depend>
  <buildtool_depend condition="$ROS_VERSION == 2">ament_cmake</buildtool_depend>
  <exec_depend>urdf</exec_depend>
  <export>
    <build_type condition="$ROS_VERSION == 1">catkin</build_type>
    <build_type condition="$ROS_VERSION == 2">ament_cmake</build_type>
  </export>
</package>
"""


def _cmakelists(name: str) -> str:
    return f"""cmake_minimum_required(VERSION 3.10)
project({name})

if("$ENV{{ROS_VERSION}}" STREQUAL "1")
  find_package(catkin REQUIRED)
  catkin_package()
  install(DIRECTORY {URDF_SUBDIR} {MESH_DIR} DESTINATION ${{CATKIN_PACKAGE_SHARE_DESTINATION}})
else()
  find_package(ament_cmake REQUIRED)
  install(DIRECTORY {URDF_SUBDIR} {MESH_DIR} DESTINATION share/${{PROJECT_NAME}})
  ament_package()
endif()
"""


def write_ros_package(asset_dir: Path | str, name: str) -> Path:
    """Add the package files to an asset folder the exporter wrote; returns the package URDF."""
    d = Path(asset_dir)
    check_ros_package_name(name, d)
    src = d / URDF_FILE
    if not src.is_file():
        raise ExportError(f"{d}: no {URDF_FILE} to lay out as a ROS package")
    text = src.read_text()
    robot = re.search(r'<robot name="([^"]*)"', text)
    urdf = d / URDF_SUBDIR / f"{name}.urdf"
    urdf.parent.mkdir(exist_ok=True)
    urdf.write_text(package_urdf_text(text, name))
    (d / "package.xml").write_text(_package_xml(name, robot.group(1) if robot else name))
    (d / "CMakeLists.txt").write_text(_cmakelists(name))
    return urdf
