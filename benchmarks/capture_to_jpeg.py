"""Copy a capture (our format) with its RGB images as JPEG and its masks as separate PNGs.

A 100-view 800x800 PartNet capture is ~63 MB as RGBA PNG and ~16 MB as JPEG q95 + 1-bit-like
PNG masks, which is what fits the GPU machine's 64 MiB transfer (benchmarks/README.md). Phone
captures are JPEG anyway; the masks stay exact. Depth maps and part labels are not copied.

    python benchmarks/capture_to_jpeg.py SRC_CAPTURE DST_CAPTURE [--quality 95]
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
from PIL import Image


def convert(src: Path, dst: Path, quality: int = 95) -> Path:
    if not (src / "capture.json").is_file():
        raise SystemExit(f"{src} is not a capture folder in our format (no capture.json)")
    tmp = dst.with_name(f".{dst.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name in ("capture.json", "gt.json"):
        if (src / name).is_file():
            shutil.copy(src / name, tmp / name)
    if (src / "gt_meshes").is_dir():
        shutil.copytree(src / "gt_meshes", tmp / "gt_meshes")
    for state in ("start", "end"):
        cams = json.loads((src / state / "cameras.json").read_text())
        (tmp / state / "images").mkdir(parents=True)
        (tmp / state / "masks").mkdir()
        for v in cams["views"]:
            with Image.open(src / state / v["file"]) as im:
                rgba = np.asarray(im.convert("RGBA"))
            stem = Path(v["file"]).stem
            Image.fromarray(rgba[..., :3]).save(
                tmp / state / "images" / f"{stem}.jpg", quality=quality
            )
            mask = ((rgba[..., 3] > 127) * 255).astype(np.uint8)
            Image.fromarray(mask).save(tmp / state / "masks" / f"{stem}.png", optimize=True)
            v["file"] = f"images/{stem}.jpg"
            v["mask"] = f"masks/{stem}.png"
            v.pop("parts", None)
            v.pop("depth", None)
        (tmp / state / "cameras.json").write_text(json.dumps(cams, indent=1))
    if dst.exists():
        shutil.rmtree(dst)
    tmp.rename(dst)
    return dst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("src", type=Path)
    ap.add_argument("dst", type=Path)
    ap.add_argument("--quality", type=int, default=95)
    a = ap.parse_args()
    print(f"wrote {convert(a.src, a.dst, a.quality)}")


if __name__ == "__main__":
    main()
