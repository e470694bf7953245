"""Raster overlays and small figures for the report: boxes and joint axes over images, loss curves
as inline SVG, PNG data URIs. Pure numpy + Pillow, no plotting library."""

from __future__ import annotations

import base64
import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from structuregs.capture.types import Camera
from structuregs.model.types import OrientedBox

# Part colors (base first), chosen to stay distinct on wood and white surfaces.
PART_COLORS = [
    (90, 90, 90),
    (230, 60, 50),
    (40, 150, 230),
    (250, 180, 30),
    (60, 190, 90),
    (170, 80, 220),
    (240, 120, 200),
    (20, 200, 200),
]
_BOX_EDGES = [
    (0, 1),
    (0, 2),
    (0, 4),
    (1, 3),
    (1, 5),
    (2, 3),
    (2, 6),
    (3, 7),
    (4, 5),
    (4, 6),
    (5, 7),
    (6, 7),
]


def part_color(k: int) -> tuple[int, int, int]:
    return PART_COLORS[k % len(PART_COLORS)]


def png_data_uri(rgb: np.ndarray) -> str:
    """[H, W, 3|4] uint8 or float in [0, 1] -> 'data:image/png;base64,...'."""
    arr = np.asarray(rgb)
    if arr.dtype != np.uint8:
        arr = (np.clip(arr, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="PNG", optimize=True)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def gif_data_uri(frames: Sequence[np.ndarray], duration_ms: int = 120) -> str:
    """Animated GIF of uint8 RGB frames, looping back and forth."""
    imgs = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    seq = imgs + imgs[-2:0:-1]
    buf = io.BytesIO()
    seq[0].save(
        buf, format="GIF", save_all=True, append_images=seq[1:], duration=duration_ms, loop=0
    )
    return "data:image/gif;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _segment_in_front(p0: np.ndarray, p1: np.ndarray, camera: Camera, near: float = 1e-3):
    """Clip a world segment against the camera's near plane; None if fully behind."""
    V = camera.viewmat
    c0 = V[:3, :3] @ p0 + V[:3, 3]
    c1 = V[:3, :3] @ p1 + V[:3, 3]
    if c0[2] < near and c1[2] < near:
        return None
    if c0[2] < near or c1[2] < near:
        s = (near - c0[2]) / (c1[2] - c0[2])
        cut = c0 + s * (c1 - c0)
        c0, c1 = (cut, c1) if c0[2] < near else (c0, cut)
    uv0 = camera.K @ c0
    uv1 = camera.K @ c1
    return uv0[:2] / uv0[2], uv1[:2] / uv1[2]


def draw_overlay(
    rgb: np.ndarray,  # [H, W, 3] uint8
    camera: Camera,
    boxes: Sequence[OrientedBox] = (),
    axes: Sequence[tuple[np.ndarray, np.ndarray, str]] = (),  # (point [3], direction [3], label)
    axis_length: float = 0.5,
    width: int = 2,
) -> np.ndarray:
    """Draw box wireframes (colored by part index) and joint axes (arrows) over an image."""
    img = Image.fromarray(np.asarray(rgb, dtype=np.uint8)).convert("RGB")
    draw = ImageDraw.Draw(img)
    for k, box in enumerate(boxes):
        corners = box.corners()
        for a, b in _BOX_EDGES:
            seg = _segment_in_front(corners[a], corners[b], camera)
            if seg is not None:
                draw.line([tuple(seg[0]), tuple(seg[1])], fill=part_color(k), width=width)
    for j, (point, direction, label) in enumerate(axes):
        d = np.asarray(direction, float)
        d = d / (np.linalg.norm(d) + 1e-12)
        p0 = np.asarray(point, float) - 0.5 * axis_length * d
        p1 = np.asarray(point, float) + 0.5 * axis_length * d
        seg = _segment_in_front(p0, p1, camera)
        if seg is None:
            continue
        color = (255, 230, 0) if j % 2 == 0 else (0, 255, 180)
        draw.line([tuple(seg[0]), tuple(seg[1])], fill=color, width=width + 1)
        tip = np.asarray(seg[1])
        back = np.asarray(seg[0]) - tip
        n = np.linalg.norm(back)
        if n > 1e-6:
            back = back / n * min(10.0, 0.3 * n)
            for ang in (0.45, -0.45):
                c, s = math.cos(ang), math.sin(ang)
                wing = tip + np.array([c * back[0] - s * back[1], s * back[0] + c * back[1]])
                draw.line([tuple(tip), tuple(wing)], fill=color, width=width + 1)
        draw.text((float(tip[0]) + 3, float(tip[1]) + 3), label, fill=color)
    return np.asarray(img)


# Columns of losses.csv that are counts or settings, not loss terms.
_NOT_LOSSES = {"step", "num_gaussians", "n", "sh_degree", "lr", "time", "seconds", "elapsed"}


def read_loss_csv(path: Path) -> dict[str, list[tuple[int, float]]]:
    """losses.csv (a 'step' column and one column per loss term) -> {term: [(step, value)]}."""
    series: dict[str, list[tuple[int, float]]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            step = int(float(row.get("step", 0)))
            for key, val in row.items():
                if key in _NOT_LOSSES or key.startswith("n_") or val in (None, ""):
                    continue
                try:
                    v = float(val)
                except ValueError:
                    continue
                if math.isfinite(v):
                    series.setdefault(key, []).append((step, v))
    return series


def loss_curves_svg(
    series: dict[str, list[tuple[int, float]]], width: int = 720, height: int = 300
) -> str:
    """One log-scale SVG plot of all loss terms (terms that are all zero are left out)."""
    pad_l, pad_r, pad_t, pad_b = 60, 150, 15, 35
    items = {k: v for k, v in series.items() if v and any(y > 0 for _, y in v)}
    if not items:
        return "<p>No loss curves recorded.</p>"
    steps = [s for v in items.values() for s, _ in v]
    ys = [y for v in items.values() for _, y in v if y > 0]
    x0, x1 = min(steps), max(max(steps), min(steps) + 1)
    ly0, ly1 = math.floor(math.log10(min(ys))), math.ceil(math.log10(max(ys)))
    if ly1 == ly0:
        ly1 += 1
    W, H = width - pad_l - pad_r, height - pad_t - pad_b

    def px(s: float) -> float:
        return pad_l + (s - x0) / (x1 - x0) * W

    def py(y: float) -> float:
        return pad_t + (1 - (math.log10(max(y, 10.0**ly0)) - ly0) / (ly1 - ly0)) * H

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'font-family="sans-serif" font-size="11">',
        f'<rect x="{pad_l}" y="{pad_t}" width="{W}" height="{H}" fill="none" stroke="#999"/>',
    ]
    for e in range(ly0, ly1 + 1):
        y = py(10.0**e)
        out.append(f'<line x1="{pad_l}" x2="{pad_l + W}" y1="{y:.1f}" y2="{y:.1f}" stroke="#eee"/>')
        out.append(f'<text x="{pad_l - 5}" y="{y + 4:.1f}" text-anchor="end">1e{e}</text>')
    for s in np.linspace(x0, x1, 5):
        out.append(
            f'<text x="{px(s):.1f}" y="{pad_t + H + 15}" text-anchor="middle">{int(s)}</text>'
        )
    out.append(f'<text x="{pad_l + W / 2}" y="{height - 4}" text-anchor="middle">step</text>')
    palette = [
        "#d62728",
        "#1f77b4",
        "#2ca02c",
        "#ff7f0e",
        "#9467bd",
        "#8c564b",
        "#e377c2",
        "#17becf",
        "#7f7f7f",
        "#bcbd22",
    ]
    for i, (name, pts) in enumerate(sorted(items.items())):
        col = palette[i % len(palette)]
        stride = max(1, len(pts) // 400)
        poly = " ".join(f"{px(s):.1f},{py(y):.1f}" for s, y in pts[::stride] if y > 0)
        out.append(f'<polyline points="{poly}" fill="none" stroke="{col}" stroke-width="1.5"/>')
        ly = pad_t + 12 + 15 * i
        out.append(
            f'<line x1="{pad_l + W + 10}" x2="{pad_l + W + 30}" y1="{ly - 4}" '
            f'y2="{ly - 4}" stroke="{col}" stroke-width="2"/>'
        )
        out.append(f'<text x="{pad_l + W + 35}" y="{ly}">{name}</text>')
    out.append("</svg>")
    return "\n".join(out)
