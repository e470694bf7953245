"""`run --from STAGE` on an existing OUT never leaves the old run's later stages beside the new
one, and a missing library fails the run before the first stage."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import pytest

from helpers.safety import run_main
from helpers.synth import drawer_capture
from structuregs.capture.io import write_capture
from structuregs.errors import MissingDependencyError, StructureGSError
from structuregs.io_utils import atomic_output_dir, ensure_output_dir
from structuregs.pipeline import run as pipeline_run
from structuregs.pipeline.dependencies import check_stage_dependencies
from structuregs.pipeline.run import run_pipeline
from structuregs.settings.resolve import from_options
from structuregs.settings.tree import PipelineConfig
from structuregs.train.config import QUICK, Schedule
from structuregs.train.trainer import fit_capture


@pytest.fixture(scope="module")
def fitted_run(tmp_path_factory):
    """OUT with a real (tiny) fit and, beside it, the later stages of an 'old run'."""
    root = tmp_path_factory.mktemp("run")
    cap, boxes = drawer_capture(n_views=4, size=20, n_gauss=400)
    cap.meta = {}
    cap_dir = write_capture(cap, root / "capture")
    out = ensure_output_dir(root / "out", kind="pipeline run")
    cfg = replace(
        QUICK,
        steps=4,
        image_size=None,
        gaussians_per_part=40,
        structure_points=128,
        device="cpu",
        schedule=Schedule(image_start=0, contact_stop=2, extent_stop=2),
    )
    fit_capture(cap, cfg, out / "fit", boxes=boxes)
    return cap_dir, out


def _old_run(out: Path) -> None:
    for name in ("mesh", "asset", "check", "nvs"):
        with atomic_output_dir(out / name) as tmp:
            (tmp / "old.txt").write_text("from the previous run")
    for name in ("eval.json", "report.html", "pipeline.json"):
        (out / name).write_text("{}")


def test_run_from_a_stage_drops_the_stale_later_stages(fitted_run, monkeypatch, capsys):
    cap_dir, out = fitted_run
    _old_run(out)

    def mesh_fails(*a, **k):
        raise StructureGSError("mesh stage failed")

    monkeypatch.setattr(pipeline_run, "mesh_stage", mesh_fails)
    cfg = from_options(device="cpu", progress=False, pivot_at="box")
    with pytest.raises(StructureGSError, match="mesh stage failed"):
        run_pipeline(cap_dir, out, cfg, from_stage="articulate")
    said = capsys.readouterr().out
    assert (
        "removed the previous run's mesh/, asset/, check/, nvs/, eval.json, report.html, pipeline.json"
        in said
    )
    # what is left is one consistent run: the fit and the joints made from it, nothing older
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "articulate",
        "config.toml",
        "fit",
    ]
    assert (out / "articulate" / "joints.json").is_file()


def test_missing_library_fails_before_the_first_stage(tmp_path, monkeypatch):
    import importlib

    real = importlib.import_module

    def no_open3d(name, *a, **k):
        if name == "open3d":
            raise OSError(
                "libusb-1.0.so.0: cannot open shared object file: No such file or directory"
            )
        return real(name, *a, **k)

    monkeypatch.setattr(importlib, "import_module", no_open3d)
    t0 = time.perf_counter()
    with pytest.raises(
        MissingDependencyError, match="open3d .stage mesh: libusb-1.0.so.0.*apt-get update"
    ):
        run_pipeline("does-not-matter", tmp_path / "out", PipelineConfig(device="cpu"))
    assert not (tmp_path / "out").exists()
    # demo: before rendering the capture or fitting anything
    code, _, err = run_main("demo", "--out", tmp_path / "demo", "--steps", "2")
    assert code == 2 and "open3d" in err and "libusb" in err
    assert not (tmp_path / "demo").exists() and time.perf_counter() - t0 < 60
    # a skipped check group does not need its library
    check_stage_dependencies(["check"], skip_checks=("pybullet",))


def test_out_assembled_from_stage_folders_is_accepted_anything_else_refused(tmp_path):
    from structuregs.io_utils import is_tool_output
    from structuregs.pipeline.run import _adopt_run_folder

    out = tmp_path / "out"
    (out / "fit").mkdir(parents=True)
    (out / ".fit.tmp-123-x").mkdir()
    _adopt_run_folder(out)
    assert is_tool_output(out)
    other = tmp_path / "other"
    (other / "fit").mkdir(parents=True)
    (other / "thesis.tex").write_text("keep")
    _adopt_run_folder(other)
    assert not is_tool_output(other)
    with pytest.raises(StructureGSError, match="not written by structuregs"):
        ensure_output_dir(other, kind="pipeline run")


def test_run_to_articulate_without_the_mesh_libraries_then_from_mesh(fitted_run, monkeypatch):
    """A GPU machine without open3d/CoACD/MuJoCo runs the fit and the joints (``--to
    articulate``); the summary says how to finish, and ``--from mesh`` elsewhere picks it up."""
    import importlib
    import json

    cap_dir, out = fitted_run
    real = importlib.import_module

    def gpu_machine(name, *a, **k):
        if name in ("open3d", "skimage", "coacd", "mujoco", "yourdfpy"):
            raise ImportError(f"No module named {name!r}")
        return real(name, *a, **k)

    monkeypatch.setattr(importlib, "import_module", gpu_machine)
    code, said, err = run_main(
        "run", cap_dir, "--out", out, "--from", "articulate", "--to", "articulate",
        "--device", "cpu", "--set", "joints.pivot_at=box",
    )  # fmt: skip
    assert code == 0, err
    summary = json.loads((out / "pipeline.json").read_text())
    assert summary["stopped_after"] == "articulate"
    assert summary["finish"].endswith(f"--out {out} --from mesh")
    assert summary["urdf"] is None and summary["report"] is None
    assert "finish with: structuregs run" in said and "URDF" not in said
    assert (out / "articulate" / "joints.json").is_file()
    assert not (out / "mesh").exists() and not (out / "report.html").exists()
    monkeypatch.setattr(importlib, "import_module", real)

    # the finishing run starts at the mesh stage from the joints written above, and keeps the
    # earlier stages' timings
    reached = {}

    def mesh_here(fit, capture, out_dir, cfg):
        reached["timings"] = json.loads((out / "pipeline.json").read_text())["timings"]
        raise StructureGSError("mesh stage reached")

    monkeypatch.setattr(pipeline_run, "mesh_stage", mesh_here)
    with pytest.raises(StructureGSError, match="mesh stage reached"):
        run_pipeline(cap_dir, out, from_options(device="cpu", progress=False), from_stage="mesh")
    assert "articulate" in reached["timings"]
    with pytest.raises(StructureGSError, match="--to fit comes before --from mesh"):
        run_pipeline(cap_dir, out, from_options(device="cpu"), from_stage="mesh", to_stage="fit")


def test_run_to_fit_stops_before_the_joints(fitted_run, monkeypatch):
    """``--to fit``: no joints file yet, the summary lists none and says to go on from
    articulate (the fit stage here returns the fixture's fit instead of training again)."""
    import json

    from structuregs.model.io import load_fit

    cap_dir, out = fitted_run
    fit = load_fit(out / "fit")
    monkeypatch.setattr(pipeline_run, "fit_stage", lambda *a, **k: fit)
    summary = run_pipeline(cap_dir, out, from_options(device="cpu"), to_stage="fit")
    assert summary["joints"] == [] and summary["stopped_after"] == "fit"
    assert summary["finish"] == f"structuregs run {cap_dir} --out {out} --from articulate"
    assert json.loads((out / "pipeline.json").read_text())["stopped_after"] == "fit"
    assert not (out / "articulate").exists()
