"""Data loss: a report over the model it checked or the truth it read, an output that replaces
another command's folder, two writers in one folder."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from helpers.safety import one_line_error, tiny_fit, tree_hashes
from structuregs.io_utils import OUTPUT_MARKER, atomic_output_dir, mark_output_dir


# ---- reports never over an input -----------------------------------------------------------------
@pytest.mark.parametrize("flag", ["--json", "--junit"])
def test_check_report_never_overwrites_the_model(cli, urdf, flag):
    before = tree_hashes(urdf.parent)
    code, _, err = cli("check", urdf, flag, urdf)
    one_line_error(code, err, flag, "is the input")
    # the asset folder: its model file, and any file inside it
    code, _, err = cli("check", urdf.parent, flag, urdf)
    one_line_error(code, err, flag, "inside the input folder")
    assert tree_hashes(urdf.parent) == before


def test_eval_report_never_overwrites_the_ground_truth(cli, tmp_path, capture_dir):
    (tmp_path / "run").mkdir()
    gt = capture_dir / "gt.json"
    before = tree_hashes(capture_dir)
    code, _, err = cli("eval", tmp_path / "run", "--gt", gt, "--json", gt)
    one_line_error(code, err, "--json", "is the input")
    code, _, err = cli("eval", tmp_path / "run", "--gt", capture_dir, "--json", gt)
    one_line_error(code, err, "--json", "inside the input folder")
    assert tree_hashes(capture_dir) == before


# ---- another command's folder is never replaced ----------------------------------------------
def _asset(folder: Path) -> Path:
    folder.mkdir()
    (folder / "model.urdf").write_text("<robot name='x'/>")
    mark_output_dir(folder, "asset")  # as export/convert mark theirs
    return folder


def test_export_never_replaces_a_fit_a_capture_or_an_asset_unasked(cli, tmp_path, capture_dir):
    fit = tiny_fit(tmp_path / "fit", capture_dir)
    other = tiny_fit(tmp_path / "other_fit", capture_dir)
    asset = _asset(tmp_path / "asset")
    before = tree_hashes(tmp_path, capture_dir)
    for out in (other, capture_dir):  # another kind: never, --overwrite or not
        for extra in ((), ("--overwrite",)):
            code, _, err = cli("export", fit, "--out", out, *extra)
            one_line_error(code, err, str(out.resolve()), "not a asset", "even with --overwrite")
    code, _, err = cli("export", fit, "--out", asset)  # the same kind: only with --overwrite
    one_line_error(code, err, "exists; pass --overwrite")
    code, _, err = cli("convert", fit / "parts.json", "--out", other, "--overwrite")
    one_line_error(code, err, "holds a fit folder")
    assert tree_hashes(tmp_path, capture_dir) == before


def test_articulate_mesh_and_run_never_replace_another_kind(cli, tmp_path, capture_dir):
    fit = tiny_fit(tmp_path / "fit", capture_dir)
    other = tiny_fit(tmp_path / "other_fit", capture_dir)
    (tmp_path / "joints").mkdir()
    mark_output_dir(tmp_path / "joints", "articulate")
    before = tree_hashes(tmp_path, capture_dir)
    code, _, err = cli("articulate", fit, "--out", other, "--overwrite")
    one_line_error(code, err, "holds a fit folder", "not a articulate")
    code, _, err = cli("mesh", fit, "--capture", capture_dir, "--out", other, "--overwrite")
    one_line_error(code, err, "holds a fit folder", "not a mesh")
    code, _, err = cli("run", capture_dir, "--out", other, "--device", "cpu")
    one_line_error(code, err, "holds a fit folder", "not a pipeline run")
    code, _, err = cli("articulate", fit, "--out", tmp_path / "joints")
    one_line_error(code, err, "exists; pass --overwrite")
    assert tree_hashes(tmp_path, capture_dir) == before


def test_export_refuses_another_objects_capture(cli, tmp_path, capture_dir):
    import shutil

    fit = tiny_fit(tmp_path / "fit", capture_dir)
    other = tmp_path / "other_cap"
    shutil.copytree(capture_dir, other)
    cams = other / "start" / "cameras.json"
    cams.write_text(cams.read_text().replace("0.", "1.", 1))  # another capture's cameras
    before = tree_hashes(tmp_path, capture_dir)
    code, _, err = cli("export", fit, "--out", tmp_path / "asset", "--capture", other)
    one_line_error(code, err, "--capture", "is not the one this was made from")
    assert tree_hashes(tmp_path, capture_dir) == before and not (tmp_path / "asset").exists()


# ---- one writer per folder: two real processes ------------------------------------------------
_HOLD = textwrap.dedent("""
    import sys, time
    from structuregs.safety import folder_lock
    with folder_lock(sys.argv[1]):
        print("locked", flush=True)
        time.sleep(60)
""")


def test_a_second_run_into_a_folder_being_written_stops(cli, tmp_path, capture_dir):
    """Another process writes OUT (holds its lock); `structuregs run` into OUT here stops."""
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(out)], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        before = tree_hashes(tmp_path, capture_dir)
        code, _, err = cli("run", capture_dir, "--out", out, "--device", "cpu", "--steps", "2")
        line = one_line_error(code, err, str(out), "is being written by")
        assert f"process {holder.pid}" in line
        assert tree_hashes(tmp_path, capture_dir) == before and not out.exists()
    finally:
        holder.kill()
        holder.wait()
    # the lock ends with its process (kill -9 included): the folder is free again
    with atomic_output_dir(out, kind="test") as tmp:
        (tmp / "a").write_text("1")
    assert (out / "a").read_text() == "1" and not (tmp_path / ".run.lock").exists()


def test_every_writer_into_a_folder_being_written_stops_before_any_work(cli, tmp_path, urdf):
    """The lock is taken when the command starts, not only when it writes: a second render,
    sfm, convert, export, articulate or mesh into a folder another process writes says who
    holds it at once."""
    out = tmp_path / "busy"
    photos = tmp_path / "photos"
    (photos / "start").mkdir(parents=True)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(out)], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        before = tree_hashes(tmp_path)
        for args in (
            ("render", "builtin:drawer", "--out", out),
            ("sfm", photos, "--out", out),
            ("convert", urdf, "--out", out),
            ("export", tmp_path / "fit", "--out", out),
            ("articulate", tmp_path / "fit", "--out", out),
            ("mesh", tmp_path / "fit", "--capture", tmp_path / "cap", "--out", out),
        ):
            code, _, err = cli(*args)
            line = one_line_error(code, err, str(out), "is being written by")
            assert f"process {holder.pid}" in line, args
        assert tree_hashes(tmp_path) == before and not out.exists()
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.slow
def test_two_real_runs_into_one_folder(tmp_path, capture_dir):
    """Two `structuregs run` started together into one --out: one runs, the other stops."""
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    cmd = [sys.executable, "-m", "structuregs.cli", "run", str(capture_dir), "--out", str(out)]
    cmd += ["--device", "cpu", "--steps", "20"]
    procs = [
        subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        for _ in range(2)
    ]
    results = [(p.wait(timeout=900), p.stderr.read() if p.stderr else "") for p in procs]
    refused = [err for _, err in results if "is being written by process" in err]
    assert len(refused) == 1, results  # one ran (its own result), the other stopped at once
    (code, err) = next(r for r in results if r[1] != refused[0])
    assert refused[0].strip().splitlines()[-1].startswith("error:"), refused
    assert "(structuregs run" in refused[0] and "is being written" not in err, results


# ---- leftovers, permissions ------------------------------------------------------------------------
def test_unmarked_temp_folders_of_dead_runs_are_removed(tmp_path):
    out = tmp_path / "asset"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    stale = tmp_path / f".asset.tmp-{dead}-abcd1234"  # a run that died before its marker
    stale.mkdir()
    (stale / "half").write_text("x")
    user = tmp_path / f".asset.tmp-{dead}-my notes"  # not a name the tool makes: kept
    user.mkdir()
    with atomic_output_dir(out, kind="test") as tmp:
        (tmp / "a").write_text("1")
    assert not stale.exists() and user.is_dir() and (out / "a").is_file()


def test_outputs_follow_the_umask(tmp_path):
    from sim_checks.report import CheckReport, write_junit

    old = os.umask(0o022)
    try:
        with atomic_output_dir(tmp_path / "out", kind="test") as tmp:
            (tmp / "a").write_text("1")
        write_junit(CheckReport(asset="x", load_error="x"), tmp_path / "out" / "junit.xml")
    finally:
        os.umask(old)
    assert (tmp_path / "out").stat().st_mode & 0o777 == 0o755
    assert (tmp_path / "out" / "junit.xml").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "out" / OUTPUT_MARKER).stat().st_mode & 0o777 == 0o644


def test_a_full_disk_is_one_line_and_leaves_nothing_half_written(cli, tmp_path, monkeypatch, urdf):
    import errno

    import exporters.writer as writer

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "out" / "meshes"))

    monkeypatch.setattr(writer, "write_mesh_files", full)
    before = tree_hashes(tmp_path)
    code, _, err = cli("convert", urdf, "--out", tmp_path / "out", "--preset", "quick")
    one_line_error(code, err, "No space left on device", "free some disk space")
    assert tree_hashes(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["asset"]  # no .out.tmp-*, no out


def test_a_killed_holder_leaves_the_folder_free(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(out)], stdout=subprocess.PIPE, text=True, env=env
    )
    assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait()
    t0 = time.monotonic()
    with atomic_output_dir(out, kind="test") as tmp:
        (tmp / "a").write_text("1")
    assert time.monotonic() - t0 < 5 and (out / "a").is_file()
