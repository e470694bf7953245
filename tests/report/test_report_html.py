"""``structuregs.report.html.build_report`` on tiny synthetic inputs: sections, inlined images,
no external references, the joints table, the MuJoCo sweep, loss curves, checks and metrics."""

from __future__ import annotations

import base64
import io
import re
from html.parser import HTMLParser

import numpy as np
import pytest
from _report_fixture import HINGE, LOWER, SIZE, UPPER, write_inputs
from PIL import Image

SECTIONS = [
    "Joints",
    "Input and rendered views",
    "Fitted boxes and joint axes",
    "Loss curves",
    "Exported asset in MuJoCo",
    "Sim checks",
    "Metrics",
    "Timings",
]
SVG_NS = "http://www.w3.org/2000/svg"  # a namespace name, never fetched


class _Doc(HTMLParser):
    """Collects h2 texts, img srcs, every attribute value and table rows (per preceding h2)."""

    def __init__(self):
        super().__init__()
        self.h2, self.imgs, self.attrs, self.tables = [], [], [], {}
        self._in_h2 = self._in_cell = False
        self._row = None
        self._cell = ""

    def handle_starttag(self, tag, attrs):
        d = dict(attrs)
        self.attrs += [(tag, k, v or "") for k, v in attrs]
        if tag == "h2":
            self._in_h2 = True
            self.h2.append("")
        elif tag == "img":
            self.imgs.append(d.get("src", ""))
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._in_cell, self._cell = True, ""

    def handle_endtag(self, tag):
        if tag == "h2":
            self._in_h2 = False
        elif tag in ("td", "th") and self._row is not None:
            self._row.append(self._cell.strip())
            self._in_cell = False
        elif tag == "tr" and self._row is not None:
            self.tables.setdefault(self.h2[-1] if self.h2 else "", []).append(self._row)
            self._row = None

    def handle_data(self, data):
        if self._in_h2:
            self.h2[-1] += data
        if self._in_cell:
            self._cell += data


def _decode(uri: str) -> Image.Image:
    head, b64 = uri.split(",", 1)
    assert head in ("data:image/png;base64", "data:image/gif;base64"), head
    return Image.open(io.BytesIO(base64.b64decode(b64)))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from structuregs.report.html import ReportInputs, build_report

    tmp = tmp_path_factory.mktemp("report")
    out = build_report(ReportInputs(**write_inputs(tmp)), tmp / "report.html")
    text = out.read_text()
    doc = _Doc()
    doc.feed(text)
    return text, doc


def test_sections_in_order_and_nothing_failed(report):
    text, doc = report
    assert doc.h2 == SECTIONS
    assert "<title>tiny door report</title>" in text
    assert "Could not render the fit" not in text
    assert "MuJoCo could not render" not in text
    assert "No loss curves" not in text and "No exported asset" not in text


def test_images_inlined_and_no_external_references(report):
    text, doc = report
    assert doc.imgs and all(src.startswith("data:image/") for src in doc.imgs)
    # 2 states x 2 views x (input + rendered) + 2 states x 2 overlays + 1 GIF + 2 filmstrip frames
    assert len(doc.imgs) == 8 + 4 + 1 + 2
    assert sum(s.startswith("data:image/gif") for s in doc.imgs) == 1
    for tag, key, val in doc.attrs:
        if key in ("src", "href", "srcset", "action", "data", "poster"):
            assert not re.match(r"\s*(https?:)?//", val), (tag, key, val[:80])
    stripped = text.replace(SVG_NS, "")
    assert not re.search(r"https?://", stripped), re.search(r".{40}https?://.{40}", stripped)
    assert "@import" not in text and "url(" not in text
    assert "<script" not in text  # static page, nothing to load


def test_view_images_decode_and_rendered_fit_is_not_blank(report):
    _, doc = report
    inputs = [_decode(s) for s in doc.imgs[:8]]
    assert all(im.size == (SIZE, SIZE) for im in inputs)
    # order per state: input, rendered, input, rendered
    rendered = np.asarray(inputs[1].convert("RGB"), float)
    assert (rendered.sum(-1) > 30).mean() > 0.02  # Gaussians drawn over black, like the inputs
    first = np.asarray(inputs[0].convert("RGB"))
    assert first[16, 16].sum() > 0 and first[0, 0].sum() == 0  # the input square, inlined as is


def test_overlay_draws_boxes_over_the_input(report):
    _, doc = report
    over = np.asarray(_decode(doc.imgs[8]).convert("RGB"), int)
    # small captures are upscaled (nearest) before drawing so that lines stay thin
    assert over.shape[0] % SIZE == 0 and over.shape[0] >= 256 and over.shape[2] == 3
    # box wireframes use the part colors: the door's (230, 60, 50) somewhere in the image
    red = (np.abs(over - np.array([230, 60, 50])).sum(-1) < 40).sum()
    assert red > 0


def test_joints_table_lists_the_joint_and_its_limits(report):
    text, doc = report
    rows = doc.tables["Joints"]
    # at a glance: one narrow row per joint
    header, row = rows[0], rows[1]
    assert header == ["name", "type", "axis", "pivot (m)", "range", "confidence"]
    glance = dict(zip(header, row))
    assert glance["name"] == HINGE and glance["type"] == "revolute"
    assert (
        glance["axis"] == "[0.000, 0.000, 1.000]"
        and glance["pivot (m)"] == "[0.200, -0.100, 0.200]"
    )
    lo, hi = glance["range"].removesuffix(" deg").split(" to ")
    assert float(lo) == pytest.approx(np.degrees(LOWER), abs=0.05)
    assert float(hi) == pytest.approx(np.degrees(UPPER), abs=0.05)
    assert glance["confidence"] == "-"  # the fixture's joint has no confidence record
    # on demand: every field of the joint in its <details>, the raw limits included
    assert text.count("<details class='joint'>") == 1 and f"<summary>{HINGE}</summary>" in text
    details = dict(r for r in rows[2:] if len(r) == 2)
    assert details["child"] == "door" and details["parent"] == "base"
    assert float(details["lower"]) == LOWER and float(details["upper"]) == UPPER
    assert details["axis"] == "[0, 0, 1]" and float(details["screw_residual"]) == 0.001


def test_joint_rows_of_prismatic_and_doubtful_joints():
    from structuregs.report.html import _glance_row

    slide = {"name": "drawer", "type": "prismatic", "axis": [1, 0, 0], "pivot": [0.1, 0, 0]}
    row = _glance_row(
        {**slide, "lower": 0.0, "upper": 0.25, "confidence": {"score": 0.35, "doubtful": True}}
    )
    assert row["range"] == "0 to 250 mm" and row["pivot (m)"] == "-"
    assert row["confidence"] == "0.35 DOUBTFUL"


def test_sim_sweep_moves_the_door(report):
    _, doc = report
    gif = _decode(next(s for s in doc.imgs if s.startswith("data:image/gif")))
    assert gif.size == (320, 240)
    assert gif.n_frames == 8 + 6  # lower -> upper and back (endpoints not repeated)
    frames = []
    for k in (0, 7):
        gif.seek(k)
        frames.append(np.asarray(gif.convert("RGB"), float))
    assert np.abs(frames[0] - frames[1]).mean() > 1.0  # the hinge moved between the limits


def test_loss_curves_checks_metrics_timings(report):
    text, doc = report
    assert (
        text.count("<polyline") == 4
    )  # total, image, coverage, sat; the all-zero term is left out
    assert ">zero<" not in text
    checks = doc.tables["Sim checks"]
    assert ["mujoco", "stability", "pass", "model", "no NaN, max speed 1e-4 m/s"] in checks
    assert "class='warn'>warn<" in text
    assert doc.tables["Metrics"][0] == ["metric", "value"]
    summary = {r[0]: r[1] for r in doc.tables["Metrics"][1:]}
    assert float(summary["axis_error_deg"]) == 0.25 and float(summary["psnr"]) == 31.5
    assert float(summary["cd_whole"]) == 0.75 and float(summary["geodesic_error_deg"]) == 1.5
    assert "part count differs: ground truth has 2 movable part(s)" in text  # eval warnings shown
    timings = doc.tables["Timings"]
    assert timings == [["stage", "seconds"], ["fit", "12.5"], ["mesh", "3.25"]]


def test_report_without_inputs_says_so(tmp_path):
    from structuregs.report.html import ReportInputs, build_report

    text = build_report(ReportInputs(title="empty"), tmp_path / "r.html").read_text()
    for msg in (
        "No capture available",
        "No fit available",
        "No loss curves",
        "No exported asset",
        "Sim checks were not run",
        "metrics were not computed",
    ):
        assert msg in text
