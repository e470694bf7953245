"""What the web viewer shows, gathered from a run folder, an asset folder or a URDF file.

* the asset: its URDF (visual meshes, collision hulls, joints with their limits);
* the fitted Gaussians of each part, expressed in the frame of the link that carries the part
  (the exporter puts state 0 at q = 0 and the base link frame at the world frame, so a part's
  world Gaussians at state 0 map into its link frame by the link's pose at q = 0);
* the capture's cameras (OpenCV, world-to-camera) of both states.

An asset folder inside a run folder (``OUT/asset``) finds the run's fit and capture beside it;
an asset on its own (e.g. from ``structuregs convert``) shows the asset alone.
Pure numpy and yourdfpy: nothing here starts a server.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from structuregs.errors import StructureGSError
from structuregs.model.types import PartGaussians
from structuregs.run_layout import (
    ARTICULATE_DIR,
    ASSET_DIR,
    CAPTURE_DIR,
    FIT_DIR,
    JOINTS_FILE,
    PARTS_FILE,
    URDF_FILE,
)


@dataclass
class ViewJoint:
    """A movable joint of the URDF: ``axis`` in the child link frame (= the joint frame)."""

    name: str
    type: str  # revolute | prismatic | continuous
    parent: str
    child: str
    axis: np.ndarray  # [3]
    lower: float
    upper: float


@dataclass
class ViewCamera:
    state: int
    name: str
    K: np.ndarray  # [3, 3]
    w2c: np.ndarray  # [4, 4] OpenCV world-to-camera
    width: int
    height: int

    def c2w(self) -> np.ndarray:
        return np.linalg.inv(self.w2c)

    def vertical_fov(self) -> float:
        return float(2.0 * np.arctan2(self.height / 2.0, self.K[1, 1]))


@dataclass
class ViewerScene:
    urdf: Path
    root_link: str
    joints: list[ViewJoint]
    # link name -> Gaussians of the parts it carries, in that link's frame
    gaussians: dict[str, PartGaussians] = field(default_factory=dict)
    cameras: list[ViewCamera] = field(default_factory=list)
    fit_dir: Path | None = None
    capture_dir: Path | None = None
    # joint name -> its value at state 1 (joints.json's amount); state 0 is q = 0
    state1: dict[str, float] = field(default_factory=dict)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]


def load_urdf(path: Path, meshes: bool = False):
    """yourdfpy's URDF of ``path`` (its meshes only with ``meshes``), with a clear error."""
    import yourdfpy

    try:
        return yourdfpy.URDF.load(
            str(path),
            build_scene_graph=True,
            build_collision_scene_graph=meshes,
            load_meshes=meshes,
            load_collision_meshes=meshes,
        )
    except Exception as e:  # yourdfpy raises many kinds (lxml, ValueError, KeyError)
        raise StructureGSError(f"cannot read the URDF {path}: {e}") from e


def _locate(path: Path) -> tuple[Path, Path | None]:
    """(URDF, run folder or None) of what ``structuregs view`` was given."""
    p = Path(path)
    if not p.exists():
        raise StructureGSError(f"{p} not found: give a run folder, an asset folder or a URDF")
    run: Path | None = None
    if p.is_dir() and (p / ASSET_DIR).is_dir():
        run, p = p, p / ASSET_DIR
    if p.is_file():
        urdf = p
        if p.suffix.lower() == ".xml":
            urdf = p.with_name(URDF_FILE)
            if not urdf.is_file():
                raise StructureGSError(
                    f"{p}: the web viewer reads URDF and there is no {URDF_FILE} beside this "
                    "MJCF; give the asset's URDF, or open the MJCF in MuJoCo's viewer "
                    "on a machine with a display (`structuregs view FILE.xml`)"
                )
    else:
        from structuregs.asset_folder import find_model_file

        urdf = find_model_file(p, (URDF_FILE, "mobility.urdf"))
        if urdf.suffix.lower() != ".urdf":
            raise StructureGSError(
                f"{p}: no URDF in this asset folder (found {urdf.name}); the web viewer reads URDF"
            )
    if run is None and urdf.parent.name == ASSET_DIR and (urdf.parent.parent / FIT_DIR).is_dir():
        run = urdf.parent.parent  # OUT/asset/model.urdf
    return urdf, run


def _joints(robot) -> list[ViewJoint]:
    out = []
    for name in robot.actuated_joint_names:
        j = robot.joint_map[name]
        if j.type in ("revolute", "prismatic"):
            if j.limit is None or j.limit.lower is None or j.limit.upper is None:
                raise StructureGSError(f"joint {name!r} of the URDF has no <limit lower upper>")
            lo, hi = float(j.limit.lower), float(j.limit.upper)
        elif j.type == "continuous":
            lo, hi = -np.pi, np.pi
        else:
            raise StructureGSError(
                f"joint {name!r} is of type {j.type!r}; the viewer moves revolute, prismatic "
                "and continuous joints"
            )
        axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), float)
        out.append(ViewJoint(name, j.type, j.parent, j.child, axis, lo, hi))
    return out


def _part_links(fit, asset_dir: Path, links: set[str], root: str) -> dict[str, str]:
    """Fit part name -> URDF link name: the exporter's slug of the part name (asset.json records
    any renaming); a part without a link of its own (a fixed one) rides on the root link."""
    from exporters.asset import slugify
    from structuregs.io_utils import read_json

    renamed: dict[str, str] = {}
    info = asset_dir / "asset.json"
    if info.is_file():
        renamed = dict((read_json(info, what="asset info").get("renamed") or {}).get("links", {}))
    out = {}
    for p in fit.parts:
        link = renamed.get(p.name, slugify(p.name, "link"))
        out[p.name] = link if link in links else root
    return out


def _cameras(capture_dir: Path) -> list[ViewCamera]:
    """The capture's cameras, both states; our capture format is read from its cameras.json
    only (no image is loaded), any other format through the capture reader."""
    from structuregs.capture.types import STATE_NAMES

    cams: list[ViewCamera] = []
    if (capture_dir / "capture.json").is_file():
        from structuregs.io_utils import read_json

        for s, state in enumerate(STATE_NAMES):
            path = capture_dir / state / "cameras.json"
            if not path.is_file():
                continue
            for k, v in enumerate(read_json(path, what="capture cameras").get("views", [])):
                try:
                    cams.append(
                        ViewCamera(
                            s,
                            str(v.get("file", k)),
                            np.asarray(v["K"], float).reshape(3, 3),
                            np.asarray(v["world_to_camera"], float).reshape(4, 4),
                            int(v["width"]),
                            int(v["height"]),
                        )
                    )
                except (KeyError, TypeError, ValueError) as e:
                    raise StructureGSError(
                        f"{path}: view {k} has no valid K/world_to_camera/width/height ({e!r})"
                    ) from e
        return cams
    from structuregs.capture.io import read_capture

    cap = read_capture(capture_dir)
    for s, st in enumerate(cap.states):
        for v in st.views:
            c = v.camera
            cams.append(ViewCamera(s, v.name, c.K, c.viewmat, c.width, c.height))
    return cams


def _state1_values(urdf: Path, run: Path | None, joints: list[ViewJoint]) -> dict[str, float]:
    """Each joint's value at state 1 from the ``joints.json`` beside the URDF (``export``
    writes it into the asset folder) or in the run's ``articulate/``; {} without one."""
    from structuregs.io_utils import read_json

    names = {j.name for j in joints}
    for path in (urdf.parent / JOINTS_FILE, *([run / ARTICULATE_DIR / JOINTS_FILE] if run else [])):
        if path.is_file():
            recs = read_json(path, what="joints file").get("joints", [])
            try:
                return {
                    str(r["name"]): float(r["amount"])
                    for r in recs
                    if r.get("name") in names and r.get("amount") is not None
                }
            except (KeyError, TypeError, ValueError) as e:
                raise StructureGSError(f"{path}: a joint without a numeric amount ({e!r})") from e
    return {}


def load_scene(path: Path | str, with_gaussians: bool = True) -> ViewerScene:
    """The viewer's scene of a run folder, an asset folder or a URDF file."""
    from structuregs.model.io import load_fit

    urdf_path, run = _locate(Path(path))
    robot = load_urdf(urdf_path)
    root = robot.base_link
    scene = ViewerScene(urdf=urdf_path, root_link=root, joints=_joints(robot))
    scene.state1 = _state1_values(urdf_path, run, scene.joints)
    if run is None:
        return scene
    fit_dir = run / FIT_DIR
    if with_gaussians and (fit_dir / PARTS_FILE).is_file():
        fit = load_fit(fit_dir)
        scene.fit_dir = fit_dir
        robot.update_cfg(np.zeros(len(robot.actuated_joint_names)))
        part_link = _part_links(fit, urdf_path.parent, set(robot.link_map), root)
        per_link: dict[str, list[PartGaussians]] = {}
        for p in fit.parts:
            if p.gaussians is None or len(p.gaussians) == 0:
                continue
            link = part_link[p.name]
            T = np.linalg.inv(robot.get_transform(link, root))  # world (state 0) -> link
            R, t = T[:3, :3], T[:3, 3]
            g = p.gaussians
            per_link.setdefault(link, []).append(
                PartGaussians(g.means @ R.T + t, R @ g.covars @ R.T, g.opacities, g.sh)
            )
        from structuregs.viewer.splats import concat_gaussians

        scene.gaussians = {k: concat_gaussians(v) for k, v in per_link.items()}
    cap = run / CAPTURE_DIR
    if not cap.is_dir() and scene.fit_dir is not None:
        from structuregs.io_utils import read_json

        recorded = read_json(fit_dir / PARTS_FILE, what="fit parts file").get("capture")
        cap = Path(recorded) if recorded else cap
    if cap.is_dir():
        scene.capture_dir = cap
        scene.cameras = _cameras(cap)
    return scene


def sh_to_rgb(sh: np.ndarray) -> np.ndarray:
    """[N, K, 3] SH coefficients -> [N, 3] RGB in [0, 1] of their view-independent (DC) term."""
    from structuregs.mesh.synthetic import SH_C0  # numpy only (render.sh imports torch)

    return np.clip(0.5 + SH_C0 * np.asarray(sh)[:, 0, :], 0.0, 1.0)
