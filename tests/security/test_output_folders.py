"""Never delete or replace a folder the tool did not write; never write over an input.

Every refused command below must leave a sentinel file (a user's thesis) and the input capture
exactly as they were, and exit 2 with a one-line error naming the folder.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from helpers.safety import CUBE_URDF, thesis, tiny_fit
from helpers.safety import one_line_error as _one_line_error
from structuregs.errors import StructureGSError
from structuregs.io_utils import (
    OUTPUT_MARKER,
    atomic_output_dir,
    check_separate,
    ensure_output_dir,
    is_tool_output,
    remove_output_dir,
)

FIT = ("--steps", "2", "--device", "cpu", "--no-progress", "--image-size", "16")


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


# ---- the helper ---------------------------------------------------------------------------------
def test_helper_replaces_only_marked_folders(tmp_path):
    user = tmp_path / "user"
    keep = thesis(user)
    with (
        pytest.raises(StructureGSError, match="not written by structuregs"),
        atomic_output_dir(user, overwrite=True) as tmp,
    ):
        (tmp / "x").write_text("new")
    assert keep.is_file() and not (user / "x").exists()
    with pytest.raises(StructureGSError, match="not written by structuregs"):
        remove_output_dir(user)
    with pytest.raises(StructureGSError, match="not written by structuregs"):
        ensure_output_dir(user, kind="test")
    assert keep.is_file()

    ours = tmp_path / "ours"
    with atomic_output_dir(ours, kind="test") as tmp:
        (tmp / "a").write_text("1")
    assert is_tool_output(ours) and (ours / "a").read_text() == "1"
    with (
        pytest.raises(StructureGSError, match="exists; pass --overwrite"),
        atomic_output_dir(ours, overwrite=False),
    ):
        pass
    with atomic_output_dir(ours, overwrite=True) as tmp:
        (tmp / "b").write_text("2")
    assert (ours / "b").is_file() and not (ours / "a").exists()
    # a failing block leaves the previous output and no temporary folder
    with pytest.raises(RuntimeError), atomic_output_dir(ours) as tmp:
        (tmp / "c").write_text("3")
        raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ours", "user"]
    assert (ours / "b").is_file() and not (ours / "c").exists()
    # a file where a folder should go, and an empty folder (nothing to lose)
    (tmp_path / "file").write_text("x")
    with (
        pytest.raises(StructureGSError, match="not a folder"),
        atomic_output_dir(tmp_path / "file"),
    ):
        pass
    (tmp_path / "empty").mkdir()
    with atomic_output_dir(tmp_path / "empty") as tmp:
        pass
    assert (tmp_path / "empty" / OUTPUT_MARKER).is_file()


def test_helper_refuses_outputs_overlapping_inputs(tmp_path):
    cap = tmp_path / "data" / "cap"
    cap.mkdir(parents=True)
    for out, word in (
        (cap, "is the input"),
        (tmp_path / "data", "contains the input"),
        (tmp_path, "contains the input"),
        (cap / "fit", "is inside the input"),
    ):
        with pytest.raises(StructureGSError, match=word):
            check_separate(out, [cap])
        with pytest.raises(StructureGSError, match=word), atomic_output_dir(out, inputs=[cap]):
            pass
    check_separate(tmp_path / "data" / "fit", [cap, None])  # a sibling is fine
    assert cap.is_dir()


def test_killed_writer_leaves_no_temporary_folder_behind(tmp_path):
    """A writer killed inside the atomic block (as a killed ``convert``) leaves ``.out.tmp-PID-*``;
    the next write to the same folder removes it."""
    out = tmp_path / "asset"
    code = textwrap.dedent(f"""
        import os, signal
        from structuregs.io_utils import atomic_output_dir
        cm = atomic_output_dir({str(out)!r})
        tmp = cm.__enter__()
        (tmp / "model.urdf").write_text("half written")
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run(
        [sys.executable, "-c", code], env=dict(os.environ), capture_output=True, check=False
    )
    assert proc.returncode == -signal.SIGKILL
    left = sorted(p.name for p in tmp_path.iterdir())  # the lock file ends with the next writer
    assert len(left) == 2 and left[0] == ".asset.lock" and left[1].startswith(".asset.tmp-")
    assert not out.exists()
    # a live writer's temporary folder is never touched
    live = tmp_path / f".asset.tmp-{os.getpid()}-live"
    live.mkdir()
    (live / OUTPUT_MARKER).write_text("{}")
    with atomic_output_dir(out) as tmp:
        (tmp / "model.urdf").write_text("complete")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["asset", live.name])
    assert (out / "model.urdf").read_text() == "complete"


# ---- fit ----------------------------------------------------------------------------------------
def test_fit_resume_without_checkpoint_keeps_the_folder(tmp_path, cli, capture_dir):
    out = tmp_path / "results"
    keep = thesis(out)
    code, _, err = cli("fit", capture_dir, "--out", out, "--resume", *FIT)
    _one_line_error(code, err, str(out))
    assert keep.is_file() and sorted(p.name for p in out.iterdir()) == ["thesis.tex"]
    code, _, err = cli("fit", capture_dir, "--out", out, "--overwrite", *FIT)
    _one_line_error(code, err, "not written by structuregs", str(out))
    assert keep.is_file()
    # nothing to resume in a fresh folder either: an error, not a silent fresh start
    code, _, err = cli("fit", capture_dir, "--out", tmp_path / "new", "--resume", *FIT)
    _one_line_error(code, err, "no checkpoint to resume")
    assert not (tmp_path / "new").exists() and not (tmp_path / "new.partial").exists()


@pytest.mark.parametrize("flag", ["--overwrite", "--resume"])
def test_fit_never_writes_over_its_capture(tmp_path, cli, capture_dir, flag):
    before = _snapshot(capture_dir)
    parent = capture_dir.parent
    keep = thesis(parent)
    for out in (capture_dir, parent, capture_dir / "fit"):
        code, _, err = cli("fit", capture_dir, "--out", out, flag, *FIT)
        _one_line_error(code, err, "input")
    assert _snapshot(capture_dir) == before and keep.is_file()
    assert sorted(p.name for p in parent.iterdir()) == ["cap", "thesis.tex"]
    keep.unlink()


def test_unwritable_out_is_a_one_line_error(tmp_path, cli, capture_dir):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    code, _, err = cli("fit", capture_dir, "--out", blocker / "fit", *FIT)
    _one_line_error(code, err, "cannot write", str(blocker / "fit"))
    code, _, err = cli("init", capture_dir, "--out", blocker / "init.json")
    _one_line_error(code, err, "cannot write")
    assert blocker.read_text() == "not a folder"


# ---- run / demo ---------------------------------------------------------------------------------
def test_run_refuses_a_folder_it_did_not_write_or_the_capture(tmp_path, cli, capture_dir):
    out = tmp_path / "mine"
    keep = thesis(out)
    code, _, err = cli("run", capture_dir, "--out", out, "--device", "cpu", "--steps", "2")
    _one_line_error(code, err, "not written by structuregs", str(out))
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"] and keep.is_file()
    before = _snapshot(capture_dir)
    for bad in (capture_dir, capture_dir / "run"):
        code, _, err = cli("run", capture_dir, "--out", bad, "--device", "cpu", "--steps", "2")
        _one_line_error(code, err, "is inside the input")
    assert _snapshot(capture_dir) == before


# ---- convert ------------------------------------------------------------------------------------
def test_convert_refuses_user_folders_and_its_input(tmp_path, cli):
    src = tmp_path / "box.urdf"
    src.write_text(CUBE_URDF)
    out = tmp_path / "converted"
    keep = thesis(out)
    code, _, err = cli("convert", src, "--out", out, "--overwrite", "--preset", "quick")
    _one_line_error(code, err, "not written by structuregs", str(out))
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]
    code, _, err = cli("convert", src, "--out", tmp_path, "--overwrite", "--preset", "quick")
    _one_line_error(code, err, "contains the input")
    assert src.read_text() == CUBE_URDF and keep.is_file()
    code, _, err = cli("convert", src, "--out", tmp_path / "ok", "--preset", "quick")
    assert code == 0, err
    assert is_tool_output(tmp_path / "ok") and (tmp_path / "ok" / "model.xml").is_file()
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name or ".old-" in p.name]


@pytest.mark.parametrize("command", ["render", "convert", "articulate", "run", "export"])
def test_unwritable_out_fails_up_front_for_every_command(tmp_path, cli, capture_dir, command):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    out = blocker / "out"
    src = tmp_path / "box.urdf"
    src.write_text(CUBE_URDF)
    args = {
        "render": (
            "render",
            "builtin:drawer",
            "--out",
            out,
            "--views",
            "2",
            "--width",
            "16",
            "--height",
            "16",
            "--quiet",
        ),
        "convert": ("convert", src, "--out", out, "--preset", "quick"),
        "articulate": ("articulate", tmp_path / "no_fit", "--out", out),
        "run": ("run", capture_dir, "--out", out, "--device", "cpu"),
        "export": ("export", tmp_path / "no_fit", "--out", out),
    }[command]
    if command in ("articulate", "export"):
        tiny_fit(tmp_path / "no_fit")
    code, _, err = cli(*args)
    _one_line_error(code, err, "cannot write the output folder", str(out))
    assert blocker.read_text() == "not a folder"
