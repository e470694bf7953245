"""Where a run's files live: one frozen object per folder kind, built from the folder's path.

A run folder (``structuregs run``/``demo``, or stage folders gathered under one OUT):

    OUT/
      config.toml          every setting of the run (structuregs.settings)
      capture/             the capture (demo render, or photos posed by sfm; sfm.json inside)
      fit/                 parts.json, gaussians/, losses.csv, config.json, train_info.json,
                           checkpoint.pt, init.json (and config.toml when `fit` wrote it)
      fit.partial/         the fit's work folder while it trains (checkpoints for --resume)
      articulate/          joints.json
      mesh/                meshes.json and one mesh per part
      asset/               model.urdf, model.xml, scene.xml, meshes/, expected_limits.json
      check/               report.json, junit.xml
      nvs/                 held-out views (<view>_pred.png, <view>_gt.png)
      eval.json, report.html, pipeline.json

Every name is defined once here; the on-disk names are part of the file format (a rerun, the
report, ``eval`` and ``batch`` read them), so they do not change. The layouts only compute
paths: building one touches no file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

SETTINGS_FILE = "config.toml"
"""The resolved settings tree, in a run folder and in a folder a stage command wrote."""

CAPTURE_DIR = "capture"
FIT_DIR = "fit"
ARTICULATE_DIR = "articulate"
MESH_DIR = "mesh"
ASSET_DIR = "asset"
CHECK_DIR = "check"
NVS_DIR = "nvs"
EVAL_FILE = "eval.json"
REPORT_FILE = "report.html"
SUMMARY_FILE = "pipeline.json"
PARTIAL_SUFFIX = ".partial"

# inside the stage folders
PARTS_FILE = "parts.json"
GAUSSIANS_DIR = "gaussians"
TRAIN_CONFIG_FILE = "config.json"
TRAIN_INFO_FILE = "train_info.json"
LOSSES_FILE = "losses.csv"
CHECKPOINT_FILE = "checkpoint.pt"
INIT_FILE = "init.json"
JOINTS_FILE = "joints.json"
MESH_INDEX_FILE = "meshes.json"
URDF_FILE = "model.urdf"
MJCF_FILE = "model.xml"
SCENE_FILE = "scene.xml"
EXPECTED_LIMITS_FILE = "expected_limits.json"
MESHES_DIR = "meshes"
CHECK_REPORT_FILE = "report.json"
JUNIT_FILE = "junit.xml"
SFM_REPORT_FILE = "sfm.json"
EXPORT_SETTINGS_FILE = "config.json"
"""In an asset folder ``structuregs export`` wrote: the settings tree it used, as JSON."""

STAGE_DIRS = (CAPTURE_DIR, FIT_DIR, ARTICULATE_DIR, MESH_DIR, ASSET_DIR, CHECK_DIR, NVS_DIR)
"""The sub-folders of a run folder, in the order the stages write them."""


@dataclass(frozen=True)
class CaptureLayout:
    """A capture folder (``capture/``): only the files other stages read by name."""

    root: Path

    @property
    def sfm_report(self) -> Path:
        """``sfm.json``: what structure-from-motion registered, its frame and masks (photos)."""
        return self.root / SFM_REPORT_FILE


@dataclass(frozen=True)
class FitLayout:
    """A fit folder, as ``structuregs fit`` (or the run's fit stage) writes it."""

    root: Path

    @property
    def parts(self) -> Path:
        return self.root / PARTS_FILE

    @property
    def gaussians(self) -> Path:
        return self.root / GAUSSIANS_DIR

    @property
    def train_config(self) -> Path:
        """``config.json``: the training settings the fit used (a resumed fit keeps them)."""
        return self.root / TRAIN_CONFIG_FILE

    @property
    def train_info(self) -> Path:
        return self.root / TRAIN_INFO_FILE

    @property
    def losses(self) -> Path:
        return self.root / LOSSES_FILE

    @property
    def checkpoint(self) -> Path:
        return self.root / CHECKPOINT_FILE

    @property
    def init(self) -> Path:
        return self.root / INIT_FILE

    @property
    def settings(self) -> Path:
        return self.root / SETTINGS_FILE


@dataclass(frozen=True)
class AssetLayout:
    """An asset folder (``structuregs export``/``convert``, a run's ``asset/``)."""

    root: Path

    @property
    def urdf(self) -> Path:
        return self.root / URDF_FILE

    @property
    def mjcf(self) -> Path:
        return self.root / MJCF_FILE

    @property
    def scene(self) -> Path:
        """``scene.xml``: the MJCF model with a floor and lights (what viewers open first)."""
        return self.root / SCENE_FILE

    @property
    def expected_limits(self) -> Path:
        return self.root / EXPECTED_LIMITS_FILE

    @property
    def meshes(self) -> Path:
        return self.root / MESHES_DIR


@dataclass(frozen=True)
class RunLayout:
    """A run folder ``OUT``: ``RunLayout(out).fit.parts`` is ``OUT/fit/parts.json``."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    @property
    def settings(self) -> Path:
        return self.root / SETTINGS_FILE

    @property
    def capture_dir(self) -> Path:
        return self.root / CAPTURE_DIR

    @property
    def capture(self) -> CaptureLayout:
        return CaptureLayout(self.capture_dir)

    @property
    def fit_dir(self) -> Path:
        return self.root / FIT_DIR

    @property
    def fit(self) -> FitLayout:
        return FitLayout(self.fit_dir)

    @property
    def fit_partial(self) -> Path:
        """The fit's work folder beside ``fit/`` (kept for ``--resume`` after an interrupt)."""
        return self.root / (FIT_DIR + PARTIAL_SUFFIX)

    @property
    def articulate_dir(self) -> Path:
        return self.root / ARTICULATE_DIR

    @property
    def joints(self) -> Path:
        return self.articulate_dir / JOINTS_FILE

    @property
    def mesh_dir(self) -> Path:
        return self.root / MESH_DIR

    @property
    def mesh_index(self) -> Path:
        return self.mesh_dir / MESH_INDEX_FILE

    @property
    def asset_dir(self) -> Path:
        return self.root / ASSET_DIR

    @property
    def asset(self) -> AssetLayout:
        return AssetLayout(self.asset_dir)

    @property
    def check_dir(self) -> Path:
        return self.root / CHECK_DIR

    @property
    def check_report(self) -> Path:
        return self.check_dir / CHECK_REPORT_FILE

    @property
    def check_junit(self) -> Path:
        return self.check_dir / JUNIT_FILE

    @property
    def nvs_dir(self) -> Path:
        return self.root / NVS_DIR

    @property
    def eval(self) -> Path:
        return self.root / EVAL_FILE

    @property
    def report(self) -> Path:
        return self.root / REPORT_FILE

    @property
    def summary(self) -> Path:
        """``pipeline.json``: the run's resolved settings, stage timings and paths."""
        return self.root / SUMMARY_FILE


def stage_settings_file(path: Path | str) -> Path | None:
    """The saved settings a stage command run on ``path`` starts from, or None.

    ``path`` is the stage's input (a fit folder, an asset folder or a model file in one, a
    capture folder). Its own folder's ``config.toml`` comes first (a folder a stage command
    wrote, or a run folder itself), then the run folder's when ``path`` is one of a run's stage
    folders (``OUT/fit``, ``OUT/asset``, ``OUT/capture`` ...). Only folders that structuregs
    wrote count (they carry its output marker), so a user's unrelated ``config.toml`` is never
    taken for one of ours."""
    from structuregs.io_utils import is_tool_output

    p = Path(path)
    folder = p if p.is_dir() else p.parent
    if (folder / SETTINGS_FILE).is_file() and is_tool_output(folder):
        return folder / SETTINGS_FILE
    run = folder.parent
    if folder.name in STAGE_DIRS and (run / SETTINGS_FILE).is_file() and is_tool_output(run):
        return run / SETTINGS_FILE
    return None


__all__ = [
    "AssetLayout",
    "CaptureLayout",
    "FitLayout",
    "RunLayout",
    "SETTINGS_FILE",
    "STAGE_DIRS",
    "stage_settings_file",
]
