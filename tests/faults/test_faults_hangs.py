"""Hangs and runaway resources: named pipes, unbounded settings, YAML alias bombs, a Ray
address where nothing listens, batch workers that outlive their parent, resumes that miss a
changed input, long loops that print nothing."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import time

import pytest

from helpers.safety import CUBE_URDF, one_line_error, tree_hashes
from structuregs.errors import StructureGSError

pytestmark = pytest.mark.timeout(120)  # a hang fails the test instead of the CI job


# ---- named pipes -------------------------------------------------------------------------------
def test_check_refuses_a_named_pipe_as_mesh_or_model(cli, tmp_path):
    os.mkfifo(tmp_path / "lid.obj")
    (tmp_path / "box.urdf").write_text(
        CUBE_URDF.replace('<box size="0.2 0.2 0.02"/>', '<mesh filename="lid.obj"/>')
    )
    before = tree_hashes(tmp_path / "box.urdf")
    t0 = time.monotonic()
    code, out, _ = cli("check", tmp_path / "box.urdf")  # exit 2: the model is not loaded
    assert time.monotonic() - t0 < 60
    assert code == 2 and "LOAD ERROR" in out and "link 'lid' mesh" in out, out
    assert "is a named pipe (FIFO), not a regular file" in out.splitlines()[0], out
    os.mkfifo(tmp_path / "pipe.urdf")
    code, out, _ = cli("check", tmp_path / "pipe.urdf")
    assert code == 2 and "pipe.urdf is a named pipe" in out.splitlines()[0], out
    assert tree_hashes(tmp_path / "box.urdf") == before


# ---- settings are bounded when they are resolved --------------------------------------------------
@pytest.mark.parametrize(
    ("args", "key"),
    [
        (("--check-duration", "1e300"), "check.duration"),
        (("--set", "check.duration=1e300"), "check.duration"),
        (("--set", "check.tolerances.penetration=nan"), "check.tolerances.penetration"),
    ],
)
def test_check_settings_are_bounded(cli, tmp_path, args, key):
    (tmp_path / "box.urdf").write_text(CUBE_URDF)
    before = tree_hashes(tmp_path)
    code, _, err = cli("check", tmp_path / "box.urdf", "--json", tmp_path / "r.json", *args)
    one_line_error(code, err, key)
    assert tree_hashes(tmp_path) == before


@pytest.mark.parametrize(
    ("item", "words"),
    [
        ("train.steps=1000000000000", ("train.steps", "sensible maximum")),
        ("train.image_size=100000", ("train.image_size", "sensible maximum")),
        ("collision.timeout_s=nan", ("collision.timeout_s", "finite")),
        ("check.pybullet_timeout=-1", ("pybullet_timeout", "must be > 0")),
        ("export.density=0", ("export.density", "above 0")),
        ("train.lr.means=inf", ("train.lr.means", "finite")),
        ("init.motion.max_free=-0.1", ("init.motion.max_free", "negative")),
        ("sfm.max_image_size=1000000", ("sfm.max_image_size", "sensible maximum")),
    ],
)
def test_every_setting_is_finite_and_bounded(cli, item, words):
    code, _, err = cli("config", "show", "--set", item)
    one_line_error(code, err, *words)


def test_fit_refuses_a_huge_image_size_before_any_work(cli, tmp_path, capture_dir):
    before = tree_hashes(capture_dir)
    code, _, err = cli("fit", capture_dir, "--out", tmp_path / "fit", "--image-size", "100000")
    one_line_error(code, err, "train.image_size")
    assert not (tmp_path / "fit").exists() and tree_hashes(capture_dir) == before


def test_the_presets_pass_the_bounds():
    from structuregs.safety import check_setting_bounds
    from structuregs.settings.keys import flat_tree
    from structuregs.settings.tree import PRESETS, ConfigError

    for cfg in PRESETS.values():
        check_setting_bounds(flat_tree(cfg.to_dict()), ConfigError)


# ---- YAML alias bombs ------------------------------------------------------------------------------
BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [{', '.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefgh", "bcdefghi", strict=True)
)


def test_batch_refuses_a_yaml_alias_bomb(cli, tmp_path):
    import resource

    manifest = tmp_path / "batch.yaml"
    manifest.write_text(BOMB + "assets: [*i]\n")
    before = tree_hashes(tmp_path)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    code, _, err = cli("batch", "check", manifest, "--out", tmp_path / "out")
    one_line_error(code, err, str(manifest), "YAML aliases", "alias bomb")
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0 < 200_000  # KiB
    assert tree_hashes(tmp_path) == before and not (tmp_path / "out").exists()


def test_expected_limits_yaml_is_capped_too(tmp_path):
    from sim_checks.expect import load_spec

    spec = tmp_path / "limits.yaml"
    spec.write_text(BOMB)
    with pytest.raises(StructureGSError, match="alias bomb"):
        load_spec(spec)
    spec.write_text("joints:\n  hinge: &l {type: revolute, lower: 0, upper: 1}\n  lid: *l\n")
    load_spec(spec)  # a few aliases are fine


# ---- Ray: nothing listening -----------------------------------------------------------------------
def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_address_where_nothing_listens_is_a_clear_error():
    from structuregs.safety import check_reachable

    port = _closed_port()
    t0 = time.monotonic()
    with pytest.raises(StructureGSError, match=f"--address 127.0.0.1:{port}: cannot connect"):
        check_reachable(f"127.0.0.1:{port}", "--address", timeout_s=5)
    with pytest.raises(StructureGSError, match="cannot connect"):
        check_reachable(f"ray://127.0.0.1:{port}", "--address", timeout_s=5)
    assert time.monotonic() - t0 < 10
    check_reachable("auto", "--address")  # Ray finds the cluster itself


@pytest.mark.slow
def test_batch_ray_with_nothing_listening_stops(cli, tmp_path):
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "box.urdf").write_text(CUBE_URDF)
    port = _closed_port()
    code, _, err = cli("batch", "check", tmp_path / "in", "--out", tmp_path / "out",
                       "--engine", "ray", "--address", f"127.0.0.1:{port}")  # fmt: skip
    one_line_error(code, err, "cannot connect")
    assert not (tmp_path / "out").exists()


# ---- batch workers end with their parent ----------------------------------------------------------
_POOL = textwrap.dedent("""
    import concurrent.futures as cf, multiprocessing as mp, os, time
    from structuregs.batch.engines import _init_worker
    if __name__ == "__main__":
        pool = cf.ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"),
                                      initializer=_init_worker, initargs=(None,))
        print(pool.submit(os.getpid).result(), flush=True)
        pool.submit(time.sleep, 300)
        time.sleep(300)
""")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie is dead
        return f.read().split(")")[-1].split()[0] != "Z"


def test_batch_workers_end_when_their_parent_is_killed(tmp_path):
    script = tmp_path / "pool.py"
    script.write_text(_POOL)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True,
                              env=env)  # fmt: skip
    assert parent.stdout is not None
    worker = int(parent.stdout.readline())
    assert _alive(worker)
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 15
    while _alive(worker) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(worker), "the worker outlived its killed parent"


# ---- batch resume sees changed content -------------------------------------------------------------
def test_batch_resume_is_keyed_on_the_inputs_content(tmp_path):
    from structuregs.batch.inputs import collect_tasks
    from structuregs.batch.tasks import RESULT_FILE, completed_row
    from structuregs.io_utils import write_json

    src = tmp_path / "in"
    src.mkdir()
    (src / "box.urdf").write_text(CUBE_URDF.replace("<box", '<mesh filename="m.obj"/><box', 1))
    (src / "m.obj").write_text("v 0 0 0\n")
    (task,) = collect_tasks(src, "check", tmp_path / "out")
    out = tmp_path / "out" / task.id
    out.mkdir(parents=True)
    row = {"id": task.id, "status": "pass"}
    write_json(out / RESULT_FILE, {"format": "structuregs-batch-task", "version": 1,
                                   "task": task.key(), "row": row})  # fmt: skip
    assert completed_row(task) == row  # the same content: complete
    (src / "m.obj").write_text("v 0 0 1\n")  # a file the model names changed
    assert completed_row(task) is None
    (src / "m.obj").write_text("v 0 0 0\n")
    assert completed_row(task) == row
    (src / "box.urdf").write_bytes(os.urandom(64))  # the model itself replaced
    assert completed_row(task) is None


@pytest.mark.slow
def test_batch_check_reruns_a_replaced_asset(cli, tmp_path):
    src = tmp_path / "in"
    src.mkdir()
    (src / "box.urdf").write_text(CUBE_URDF)
    code, out, err = cli("batch", "check", src, "--out", tmp_path / "out")
    assert code in (0, 1) and "1 ran" in out + err, out + err
    code, out, err = cli("batch", "check", src, "--out", tmp_path / "out")
    assert "0 ran, 1 already complete" in out + err, out + err  # unchanged: reused
    (src / "box.urdf").write_bytes(os.urandom(256))  # replaced: checked again, not loadable
    code, out, err = cli("batch", "check", src, "--out", tmp_path / "out")
    assert code == 2 and "1 ran, 0 already complete" in out and "1 not loadable" in out, out


# ---- long loops print ---------------------------------------------------------------------------
def test_long_loops_report_progress(capsys):
    from structuregs.safety import slow_progress

    assert list(slow_progress(range(3), "clearance sweep, joints", after_s=0, every_s=0)) == [
        0,
        1,
        2,
    ]
    err = capsys.readouterr().err.splitlines()
    assert err[0].strip() == "clearance sweep, joints: 1/3" and err[-1].endswith("3/3 done")
    assert list(slow_progress(range(3), "quick", after_s=60)) == [0, 1, 2]
    assert capsys.readouterr().err == ""  # short loops stay quiet
