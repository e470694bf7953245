"""Screenshot the web viewer of `structuregs view` with headless Chromium (WebGL in software).

    python benchmarks/screenshot_viewer.py OUT docs/images/viewer.png --joint joint_lid=0.9

Serves the viewer of OUT (a run folder, an asset folder or a URDF) on a free localhost port,
sets the joints given with --joint NAME=VALUE, shows the collision hulls with --hulls, and
takes a screenshot once the page has had --wait seconds to load and draw. Needs Chromium
(Debian/Ubuntu: ``apt-get install -y chromium``; or CHROMIUM=/path/to/chrome). Exit status: 0
written, 1 Chromium failed or wrote nothing, 2 Chromium or the input not found.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from screenshot_report import find_chromium  # noqa: E402


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("path", type=Path, help="run folder, asset folder or URDF")
    ap.add_argument("out", type=Path, help="PNG to write")
    ap.add_argument("--joint", action="append", default=[], help="NAME=VALUE (rad or m)")
    ap.add_argument("--hulls", action="store_true", help="show the collision hulls")
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=800)
    ap.add_argument("--wait", type=float, default=60.0, help="seconds the page loads and draws")
    ap.add_argument(
        "--crop", default=None, help="X0,Y0,X1,Y1: keep this box of the screenshot (pixels)"
    )
    args = ap.parse_args(argv)

    from structuregs.errors import StructureGSError
    from structuregs.viewer.scene import load_scene
    from structuregs.viewer.server import WebViewer

    exe = find_chromium()
    if exe is None:
        print("error: Chromium not found (apt-get install -y chromium)", file=sys.stderr)
        return 2
    try:
        scene = load_scene(args.path)
    except StructureGSError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    app = WebViewer(scene, port=0)
    try:
        q = np.zeros(len(scene.joints))
        for item in args.joint:
            name, _, value = item.partition("=")
            if name not in scene.joint_names:
                print(f"error: --joint {item}: joints are {scene.joint_names}", file=sys.stderr)
                return 2
            q[scene.joint_names.index(name)] = float(value)
        for j, v in zip(scene.joints, q):
            app.sliders[j.name].value = float(v)  # the GUI shows the pose it draws
        app.set_configuration(q)
        app.show_hulls.value = bool(args.hulls)
        out = args.out.resolve()
        out.parent.mkdir(parents=True, exist_ok=True)
        out.unlink(missing_ok=True)
        with tempfile.TemporaryDirectory(prefix="structuregs-chromium-") as udd:
            cmd = [
                exe,
                "--headless",
                "--no-sandbox",
                "--disable-dev-shm-usage",
                "--use-angle=swiftshader",  # WebGL without a GPU
                "--enable-unsafe-swiftshader",
                "--ignore-gpu-blocklist",
                "--no-first-run",
                "--hide-scrollbars",
                f"--user-data-dir={udd}",
                f"--window-size={args.width},{args.height}",
                f"--virtual-time-budget={int(args.wait * 1000)}",
                f"--screenshot={out}",
                app.url,
            ]
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
        if proc.returncode != 0 or not out.is_file() or out.stat().st_size == 0:
            tail = "\n".join((proc.stderr or "").strip().splitlines()[-15:])
            print(f"error: Chromium exited {proc.returncode}:\n{tail}", file=sys.stderr)
            return 1
    finally:
        app.stop()
    if args.crop:
        from PIL import Image

        box = tuple(int(v) for v in args.crop.split(","))
        with Image.open(out) as im:
            im.crop(box).save(out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
