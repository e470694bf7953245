"""The benchmark suite (benchmarks/suite.py) and its table building (benchmarks/suite_tables.py)
on fabricated result records."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def suite():
    spec = importlib.util.spec_from_file_location("bench_suite", REPO / "benchmarks" / "suite.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["bench_suite"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def tables(suite):
    """The table module, as the suite imports it (the suite puts the repository on the path)."""
    import benchmarks.suite_tables

    return benchmarks.suite_tables


def _metrics(**kw):
    base = {
        k: None
        for k in (
            "axis_error_deg",
            "pivot_error",
            "geodesic_error_deg",
            "translation_error",
            "cd_static",
            "cd_movable",
            "cd_whole",
            "psnr",
            "ssim",
            "type_accuracy",
        )
    }
    base.update(kw)
    return base


@pytest.fixture()
def results():
    return [
        {
            "object": "gensim2_stapler_press_103099",
            "setting": "dense",
            "train_views": 100,
            "status": "ok",
            "check": "pass",
            "metrics": _metrics(
                axis_error_deg=1.23456,
                pivot_error=0.0123,
                geodesic_error_deg=2.5,
                cd_static=12.346,
                cd_movable=123.456,
                cd_whole=0.5,
                psnr=30.0,
                ssim=0.9,
                type_accuracy=1.0,
            ),
            "timings": {"render": 10.0, "fit": 100.0, "mesh": 5.26},
        },
        {
            "object": "builtin:drawer",
            "setting": "dense",
            "train_views": 100,
            "status": "ok",
            "check": "fail",
            "metrics": _metrics(
                axis_error_deg=3.0,
                translation_error=0.02,
                cd_static=2.0,
                cd_movable=4.0,
                cd_whole=1.0,
                psnr=20.0,
                ssim=0.7,
                type_accuracy=1.0,
            ),
            "parts": [{"gt_type": "prismatic", "pred_type": "prismatic", "type_correct": True}],
            "timings": {"render": 20.0, "fit": 50.0, "mesh": 1.0},
        },
        {
            "object": "my_thing",
            "setting": "dense",
            "train_views": 100,
            "status": "error",
            "failed_stage": "mesh",
            "error": "MeshError: part 'link_1' has no surface",
            "metrics": None,
            "timings": {"render": 3.0, "fit": 7.0},
        },
        {
            "object": "builtin:drawer",
            "setting": "sparse",
            "train_views": 10,
            "status": "ok",
            "check": "pass",
            "metrics": _metrics(axis_error_deg=9.0),
            "timings": {"fit": 1.0},
        },
    ]


def _row(table: str, label: str) -> list[str]:
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[0] == label:
            return cells[1:]
    raise AssertionError(f"no row {label!r} in\n{table}")


def test_fmt_value(tables):
    assert tables.fmt_value(None) == "-"
    assert tables.fmt_value(float("nan")) == "-"
    assert tables.fmt_value(0.0004) == "0.000"
    assert tables.fmt_value(1.23456) == "1.235"
    assert tables.fmt_value(12.346) == "12.35"
    assert tables.fmt_value(123.456) == "123.5"
    assert tables.fmt_value(-2.0) == "-2.000"


def test_metric_table_cells_paper_and_mean(tables, results):
    t = tables.metric_table(results, "dense")
    header = t.splitlines()[0]
    # objects in the given order, paper counterparts named, then the mean
    assert (
        header.index("gensim2_stapler_press_103099 (paper: PARIS Stapler)")
        < header.index("drawer (paper: PARIS Storage)")
        < header.index("my_thing")
        < header.index("mean (paper: PARIS mean)")
    )
    assert "my_thing (paper" not in header
    ang = _row(t, "Ang Err (deg)")
    assert ang == ["1.235 (0.128)", "3.000 (0.034)", "-", "2.117 (0.088)"]
    pos = _row(t, "Pos Err (m, revolute)")
    assert pos == ["0.012 (0.003)", "-", "-", "0.012 (0.001)"]
    geo = _row(t, "Geo Dist (deg, revolute)")
    assert geo[0] == "2.500 (0.163)" and geo[3] == "2.500 (0.066)"
    tr = _row(t, "Trans Err (m, prismatic)")
    assert tr == ["-", "0.020 (0.000)", "-", "0.020 (0.001)"]
    cds = _row(t, "CD-s (x1000)")
    assert cds[0] == "12.35 (5.360)" and cds[1] == "2.000 (1.576)"
    assert cds[3] == "7.173 (1.558)"  # (12.346 + 2.0) / 2
    cdm = _row(t, "CD-m (x1000)")
    assert cdm[0] == "123.5 (1.123)" and cdm[3] == "63.73 (1.400)"
    psnr = _row(t, "PSNR (dB) ↑")
    assert psnr == ["30.00", "20.00", "-", "25.00 (43.39)"]  # no per-scene PSNR in the paper
    assert _row(t, "SSIM ↑")[3] == "0.800 (0.995)"
    assert _row(t, "joint type correct ↑") == ["1.000", "1.000", "-", "1.000"]
    status = _row(t, "status")
    assert status == ["ok, check pass", "ok, check fail", "FAILED at mesh", "2/3 ok"]


def test_metric_table_sparse_has_no_dta(tables):
    recs = [
        {
            "object": "sapien_storage_40147",
            "setting": "sparse",
            "status": "ok",
            "metrics": _metrics(axis_error_deg=1.0),
        },
        {
            "object": "sapien_storage_40147",
            "setting": "dense",
            "status": "ok",
            "metrics": _metrics(axis_error_deg=1.0),
        },
    ]
    sparse = tables.metric_table(recs, "sparse")
    assert "DTA" not in sparse.splitlines()[0]  # the paper has DTA-Multi in one setting only
    assert _row(sparse, "Ang Err (deg)") == ["1.000", "1.000 (0.701)"]
    dense = tables.metric_table(recs, "dense")
    assert "(paper: DTA Storage)" in dense.splitlines()[0]
    assert _row(dense, "Ang Err (deg)")[0] == "1.000 (1.353)"  # (2.165 + 0.542) / 2 = 1.3535


def test_wrong_joint_type_shows_F(tables):
    recs = [
        {
            "object": "builtin:drawer",
            "setting": "dense",
            "status": "ok",
            "metrics": _metrics(axis_error_deg=80.87, type_accuracy=0.0),
            "parts": [{"gt_type": "prismatic", "pred_type": "revolute", "type_correct": False}],
        }
    ]
    t = tables.metric_table(recs, "dense")
    assert _row(t, "Ang Err (deg)")[0] == "80.87 (0.034)"
    assert _row(t, "Trans Err (m, prismatic)")[0] == "F (0.000)"
    assert _row(t, "Pos Err (m, revolute)")[0] == "-"  # not applicable to a prismatic GT joint
    assert _row(t, "Geo Dist (deg, revolute)")[0] == "-"
    assert _row(t, "joint type correct ↑")[0] == "0.000"


def test_timing_table(tables, results):
    t = tables.timing_table(results, "dense")
    assert _row(t, "render") == ["10.0", "20.0", "3.0", "11.0"]
    assert _row(t, "fit") == ["100.0", "50.0", "7.0", "52.3"]
    assert _row(t, "mesh") == ["5.3", "1.0", "-", "3.1"]
    assert _row(t, "check") == ["-", "-", "-", "-"]
    assert _row(t, "**total**") == ["115.3", "71.0", "10.0", "65.4"]


def test_build_markdown_sections_failures_and_notes(tables, results):
    md = tables.build_markdown(results, {"machine": "test box (2 CPUs)"})
    assert "- machine: test box (2 CPUs)" in md
    assert md.index("## dense (100 training views per state)") < md.index("## sparse (10 training")
    assert "- my_thing: stage `mesh`: MeshError: part 'link_1' has no surface" in md
    assert md.count("Wall time per stage:") == 2
    assert "indicative only" in md
    assert "- gensim2_stapler_press_103099 ~ PARIS Stapler:" in md


def test_views_to_render_keeps_training_count(suite):
    from structuregs.pipeline.stages import split_holdout  # noqa: F401  (the rule mirrored)

    assert suite.views_to_render(10, 0) == 10
    assert suite.views_to_render(10, 8) == 11  # view 4 held out -> 10 left
    assert suite.views_to_render(100, 8) == 114  # 14 held out (4, 12, ..., 108)
    n = suite.views_to_render(100, 8)
    assert n - len([i for i in range(n) if i % 8 == 4]) == 100


def test_stage_log_records_current_and_done(suite):
    import io

    log = suite._StageLog(io.StringIO())
    log.write("[structuregs] stage fit ...\n[structuregs] stage fit done in 12.5 s\n")
    log.write("[structuregs] stage mesh ...\nsomething\n")
    assert log.done == {"fit": 12.5} and log.current == "mesh"


def _args(suite, tmp_path, **kw):
    ns = suite.argparse.Namespace(
        out=str(tmp_path),
        size=16,
        seed=0,
        holdout_every=8,
        preset="quick",
        steps=5,
        device="cpu",
        check_duration=0.1,
        progress=False,
        reuse=False,
        depth=False,
        num_parts="auto",
    )
    for k, v in kw.items():
        setattr(ns, k, v)
    return ns


def test_run_one_records_stage_failures_and_goes_on(tables, suite, tmp_path, monkeypatch):
    import structuregs.capture.render as render_mod
    import structuregs.pipeline.run as pipeline_mod
    from structuregs.errors import AssetError, StructureGSError

    rendered = []

    def fake_render(asset, out_dir, cfg, overwrite=False):
        if asset == "builtin:laptop":
            raise AssetError("no movable joint in laptop")
        rendered.append(cfg.views)
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        (Path(out_dir) / "gt.json").write_text("{}")

    def fake_run(capture, out, cfg, from_stage="fit", name="object", **kw):
        print("[structuregs] stage fit ...")
        print("[structuregs] stage fit done in 4.5 s")
        print("[structuregs] stage articulate ...")
        print("[structuregs] stage articulate done in 0.5 s")
        print("[structuregs] stage mesh ...")
        raise StructureGSError("TSDF found no surface for part 'part_1'\nsecond line")

    monkeypatch.setattr(render_mod, "render_capture", fake_render)
    monkeypatch.setattr(pipeline_mod, "run_pipeline", fake_run)
    args = _args(suite, tmp_path)
    bad = suite.run_one("builtin:laptop", "sparse", args)
    assert bad["status"] == "error" and bad["failed_stage"] == "render"
    assert bad["error"] == "AssetError: no movable joint in laptop"
    rec = suite.run_one("builtin:drawer", "sparse", args)
    assert rendered == [11]  # 10 training views + 1 held out
    assert rec["status"] == "error" and rec["failed_stage"] == "mesh"
    assert rec["error"] == "StructureGSError: TSDF found no surface for part 'part_1'"
    assert rec["timings"]["fit"] == 4.5 and rec["timings"]["articulate"] == 0.5
    assert "mesh" not in rec["timings"]
    saved = json.loads((tmp_path / "sparse" / "builtin_drawer" / "result.json").read_text())
    assert saved["failed_stage"] == "mesh"
    assert "second line" in (tmp_path / "sparse" / "builtin_drawer" / "error.txt").read_text()
    md = tables.build_markdown([bad, rec])
    assert "FAILED at render" in md and "FAILED at mesh" in md
    assert "| fit | - | 4.5 | 4.5 |" in md


def test_reuse_skips_render_and_fit(suite, tmp_path, monkeypatch):
    import structuregs.capture.render as render_mod
    import structuregs.pipeline.run as pipeline_mod

    calls = {"render": 0, "run": []}

    def fake_render(asset, out_dir, cfg, overwrite=False):
        calls["render"] += 1
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        (Path(out_dir) / "gt.json").write_text("{}")

    def fake_run(capture, out, cfg, from_stage="fit", name="object", **kw):
        calls["run"].append(from_stage)
        out = Path(out)
        (out / "fit").mkdir(parents=True, exist_ok=True)
        (out / "fit" / "parts.json").write_text("[]")
        timings = {"fit": 9.0, "mesh": 1.0} if from_stage == "fit" else {"mesh": 2.0}
        if calls["run"] == ["fit"]:
            raise RuntimeError("mesh broke")  # first run: fit done, mesh failed
        summary = {"timings": timings, "check": "pass"}
        (out / "pipeline.json").write_text(json.dumps(summary))
        (out / "eval.json").write_text(
            json.dumps({"summary": {"axis_error_deg": 0.5}, "parts": []})
        )
        return summary

    monkeypatch.setattr(render_mod, "render_capture", fake_render)
    monkeypatch.setattr(pipeline_mod, "run_pipeline", fake_run)
    first = suite.run_one("builtin:drawer", "dense", _args(suite, tmp_path))
    assert first["status"] == "error" and calls == {"render": 1, "run": ["fit"]}
    # the fit folder exists but the first record has no fit time (it failed): refit
    second = suite.run_one("builtin:drawer", "dense", _args(suite, tmp_path, reuse=True))
    assert calls == {"render": 1, "run": ["fit", "fit"]}
    assert second["status"] == "ok" and second["timings"]["fit"] == 9.0
    # everything done with the same options: nothing reruns, the timings are the recorded ones
    third = suite.run_one("builtin:drawer", "dense", _args(suite, tmp_path, reuse=True))
    assert calls == {"render": 1, "run": ["fit", "fit"]}
    assert third["timings"] == second["timings"] and third["metrics"] == {"axis_error_deg": 0.5}
    # other steps: the capture is reused, the fit is not
    suite.run_one("builtin:drawer", "dense", _args(suite, tmp_path, reuse=True, steps=7))
    assert calls == {"render": 1, "run": ["fit", "fit", "fit"]}
