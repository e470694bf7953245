"""`structuregs batch check` on a folder of good and broken assets: verdicts, the same manifest
from the local pool and from Ray, resuming a killed batch, and never touching foreign folders."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from structuregs.batch import comparable, read_results, run_batch
from tests.batch._corpus import EXPECTED

REPO = Path(__file__).resolve().parents[2]
# a shorter stability run keeps each check near a second; the verdicts do not depend on it
OPTIONS = {"duration": 0.5}


def _verdicts(rows):
    return {r["id"]: (r["verdict"], r["failed_rules"]) for r in rows}


def _assert_expected(rows):
    got = _verdicts(rows)
    assert sorted(got) == sorted(EXPECTED)
    for tid, (verdict, rule) in EXPECTED.items():
        assert got[tid][0] == verdict, (tid, got[tid])
        if rule is not None:
            assert rule in got[tid][1], (tid, got[tid])
        else:
            assert got[tid][1] == [], (tid, got[tid])


def _csv_without_times(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [
            {k: v for k, v in row.items() if not k.startswith("seconds_")}
            for row in csv.DictReader(f)
        ]


def test_local_and_ray_give_the_same_manifest(corpus, tmp_path):
    ray = pytest.importorskip("ray")
    local = run_batch("check", corpus, tmp_path / "local", jobs=2, options=OPTIONS, progress=False)
    _assert_expected(local.rows)
    assert local.exit_code == 2  # an asset could not be loaded
    good = next(r for r in local.rows if r["id"] == "cabinets__good")
    assert {j["type"] for j in good["joints"]} == {"revolute", "prismatic"}
    assert (tmp_path / "local" / good["outputs"]["thumbnail"]).is_file()
    report = json.loads((tmp_path / "local" / good["outputs"]["report"]).read_text())
    assert report["exit_code"] == 0

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = run_batch(
            "check", corpus, tmp_path / "ray", engine="ray", options=OPTIONS, progress=False
        )
        # workers without the driver's disk: outputs come back through Ray's object store
        shipped = run_batch(
            "check",
            corpus,
            tmp_path / "shipped",
            engine="ray",
            options=OPTIONS,
            shared_disk=False,
            progress=False,
        )
    finally:
        ray.shutdown()
    assert comparable(remote.rows) == comparable(local.rows)
    assert comparable(shipped.rows) == comparable(local.rows)
    for r in shipped.rows:
        for rel in r["outputs"].values():
            assert (tmp_path / "shipped" / rel).is_file(), rel
    assert (
        json.loads((tmp_path / "shipped" / "cabinets__good" / "report.json").read_text())[
            "exit_code"
        ]
        == 0
    )
    assert _csv_without_times(tmp_path / "ray" / "results.csv") == _csv_without_times(
        tmp_path / "local" / "results.csv"
    )
    assert read_results(tmp_path / "ray")["batch"]["engine"] == "ray"
    html = (tmp_path / "ray" / "index.html").read_text()
    assert html.count("<tr>") == len(EXPECTED) + 1  # header + one row per asset
    assert 'src="cabinets__good/thumb.png"' in html and "not loaded" in html


def _task_folders(out: Path) -> dict[str, float]:
    """Complete task folders -> mtime of their result.json."""
    return {
        p.name: (p / "result.json").stat().st_mtime
        for p in out.iterdir()
        if p.is_dir() and not p.name.startswith(".") and (p / "result.json").is_file()
    }


def _start_batch(corpus: Path, out: Path, jobs: int) -> subprocess.Popen:
    """`structuregs batch check` in its own process group, with SIGINT at its default (a shell
    started without job control ignores SIGINT in its children)."""
    cmd = [
        sys.executable,
        "-m",
        "structuregs.cli",
        "batch",
        "check",
        str(corpus),
        "--out",
        str(out),
        "--jobs",
        str(jobs),
        "--duration",
        "3",
        "--quiet",
    ]
    return subprocess.Popen(
        cmd,
        cwd=REPO,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # noqa: PLW1509


def _wait_for(condition, seconds: float = 120.0) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not condition():
        time.sleep(0.05)
    assert condition(), "the batch did not get there in time"


def _partials(out: Path) -> list[Path]:
    return [p for p in out.iterdir() if ".tmp-" in p.name] if out.is_dir() else []


def test_killed_batch_resumes_with_the_remaining_tasks(corpus, tmp_path):
    out = tmp_path / "out"
    proc = _start_batch(corpus, out, jobs=1)
    try:
        _wait_for(lambda: out.is_dir() and _task_folders(out))
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its workers, mid-task
        proc.communicate()
    before = _task_folders(out)
    assert 0 < len(before) < len(EXPECTED)
    # no half-written asset: every folder named like a task is complete
    named = {p.name for p in out.iterdir() if p.is_dir() and not p.name.startswith(".")}
    assert named == set(before)

    outcome = run_batch("check", corpus, out, jobs=2, options={"duration": 3.0}, progress=False)
    assert outcome.reused == sorted(before)
    assert outcome.ran == sorted(set(EXPECTED) - set(before))
    after = _task_folders(out)
    assert {k: after[k] for k in before} == before  # complete tasks were not redone
    assert not [p for p in out.iterdir() if ".tmp-" in p.name or ".old-" in p.name]
    _assert_expected(outcome.rows)
    assert read_results(out)["batch"]["complete"] is True


def _pool_workers(parent: int) -> list[int]:
    """Process ids of the spawned pool workers of ``parent`` (from /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmd = (stat.parent / "cmdline").read_bytes()
        except OSError:
            continue
        if int(fields[1]) == parent and b"spawn_main" in cmd:
            found.append(int(stat.parent.name))
    return found


def test_a_worker_that_dies_fails_only_the_task_it_ran(corpus, tmp_path):
    out = tmp_path / "out"
    proc = _start_batch(corpus, out, jobs=1)
    try:
        _wait_for(lambda: _partials(out))
        running = [p.name.split(".tmp-")[0].lstrip(".") for p in _partials(out)]
        workers = _pool_workers(proc.pid)
        assert len(running) == 1 and len(workers) == 1, (running, workers)
        os.kill(workers[0], signal.SIGKILL)  # as the out-of-memory killer would
        proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 2
    rows = {r["id"]: r for r in read_results(out)["tasks"]}
    assert sorted(rows) == sorted(EXPECTED)  # the batch went on with a new worker
    failed = [tid for tid, r in rows.items() if r["status"] == "error"]
    assert failed == running
    assert "worker process running this task died" in rows[running[0]]["error"]
    assert not _partials(out)
    for tid, row in rows.items():
        if tid not in running:
            assert row["verdict"] == EXPECTED[tid][0], (tid, row)


def test_ctrl_c_stops_the_batch_and_leaves_no_partial_folder(corpus, tmp_path):
    out = tmp_path / "out"
    proc = _start_batch(corpus, out, jobs=2)
    try:
        _wait_for(lambda: _partials(out))
        time.sleep(0.5)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal sends
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "run the same command again" in err
    left = [p.name for p in out.iterdir() if p.is_dir()]
    assert all((out / name / "result.json").is_file() for name in left), left  # no partial task
    assert len(left) < len(EXPECTED)
    assert read_results(out)["batch"]["complete"] is False


def test_changed_options_redo_only_that_task_and_foreign_folders_are_kept(corpus, tmp_path):
    out = tmp_path / "out"
    manifest = tmp_path / "assets.yaml"
    manifest.write_text(
        "defaults: {duration: 1.0}\nassets:\n  - assets/cabinets/good\n"  # beside the manifest
        f"  - path: {corpus}/loose/wrap.xml\n    name: lid\n"
    )
    first = run_batch("check", manifest, out, jobs=1, progress=False)
    assert [r["id"] for r in first.rows] == ["assets__cabinets__good", "lid"]
    (out / "elsewhere").mkdir()

    manifest.write_text(
        manifest.read_text() + "    skip: [pybullet]\n"
        f"  - path: {corpus}/loose/flap.urdf\n    name: elsewhere\n"
    )
    second = run_batch("check", manifest, out, jobs=1, progress=False)
    assert second.reused == ["assets__cabinets__good"] and second.ran == ["elsewhere", "lid"]
    rows = {r["id"]: r for r in second.rows}
    assert rows["lid"]["options"]["skip"] == ["pybullet"]
    assert "pybullet" not in {
        r["name"].split(".")[0]
        for r in json.loads((out / "lid" / "report.json").read_text())["results"]
    }
    assert rows["elsewhere"]["status"] == "error"
    assert "was not written by structuregs batch" in rows["elsewhere"]["error"]
    assert list((out / "elsewhere").iterdir()) == []  # left as it was
    assert second.exit_code == 2


def test_cli_exit_code_and_outputs(corpus, tmp_path):
    good_only = tmp_path / "good_only"
    shutil.copytree(corpus / "cabinets" / "good", good_only / "good")
    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "structuregs.cli",
            "batch",
            "check",
            str(good_only),
            "--out",
            str(out),
            "--duration",
            "1",
            "--quiet",
        ],
        cwd=REPO,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "1 passed, 0 failed" in proc.stdout
    rows = _csv_without_times(out / "results.csv")
    assert [(r["id"], r["verdict"], r["joint_types"]) for r in rows] == [
        ("good", "pass", "prismatic;revolute")
    ]
