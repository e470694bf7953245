"""Screenshot a structuregs report (or any local HTML file) with headless Chromium, offline.

    python benchmarks/screenshot_report.py out/demo/report.html report.png
    python benchmarks/screenshot_report.py REPORT.html OUT.png --width 1280 --height 6000

Needs Chromium (Debian/Ubuntu: ``sudo apt-get install -y chromium``; or set CHROMIUM=/path/to/
chrome). The page is loaded from a file:// URL with host resolution disabled
(``--host-resolver-rules``), so anything the report tried to fetch from the network would be
missing in the screenshot: a complete picture is evidence that the report is self-contained.
Exit status: 0 written, 1 Chromium failed or wrote nothing, 2 Chromium or the report not found.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome")


def find_chromium() -> str | None:
    """The Chromium executable: $CHROMIUM, else the first of CANDIDATES on PATH, else None."""
    env = os.environ.get("CHROMIUM")
    if env and Path(env).is_file():
        return env
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


def chromium_command(
    chromium: str, html: Path, png: Path, user_data_dir: Path, width: int = 1280, height: int = 4000
) -> list[str]:
    return [
        chromium,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--no-default-browser-check",
        "--hide-scrollbars",
        "--mute-audio",
        "--host-resolver-rules=MAP * ~NOTFOUND",
        f"--user-data-dir={user_data_dir}",
        f"--screenshot={png}",
        f"--window-size={width},{height}",
        html.resolve().as_uri(),
    ]


def screenshot(
    html: Path | str,
    png: Path | str,
    width: int = 1280,
    height: int = 4000,
    timeout: float = 180.0,
    chromium: str | None = None,
) -> Path:
    """Write a ``width`` x ``height`` PNG of the page; returns its path.

    Raises FileNotFoundError (no Chromium, no HTML file) or RuntimeError (Chromium failed or wrote
    no image; the message carries the end of its stderr)."""
    html, png = Path(html), Path(png).resolve()
    if not html.is_file():
        raise FileNotFoundError(f"report not found: {html}")
    exe = chromium or find_chromium()
    if exe is None:
        raise FileNotFoundError(
            "Chromium not found: install it (Debian/Ubuntu: apt-get install -y "
            "chromium) or set CHROMIUM=/path/to/chrome"
        )
    png.parent.mkdir(parents=True, exist_ok=True)
    png.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="structuregs-chromium-") as udd:
        cmd = chromium_command(exe, html, png, Path(udd), width, height)
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
        except subprocess.TimeoutExpired as e:
            raise RuntimeError(
                f"Chromium did not finish in {timeout:.0f} s: {' '.join(cmd)}"
            ) from e
    if proc.returncode != 0 or not png.is_file() or png.stat().st_size == 0:
        tail = "\n".join((proc.stderr or "").strip().splitlines()[-15:])
        raise RuntimeError(
            f"Chromium exited {proc.returncode} without a screenshot at {png}:\n{tail}"
        )
    return png


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__,
    )
    ap.add_argument("report", type=Path, help="report.html (any local HTML file)")
    ap.add_argument("out", type=Path, help="PNG to write")
    ap.add_argument("--width", type=int, default=1280, help="viewport width in CSS pixels")
    ap.add_argument(
        "--height",
        type=int,
        default=4000,
        help="viewport height: the screenshot covers this much of the page",
    )
    ap.add_argument("--timeout", type=float, default=180.0, help="seconds before giving up")
    args = ap.parse_args(argv)
    try:
        out = screenshot(args.report, args.out, args.width, args.height, args.timeout)
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"wrote {out} ({args.width}x{args.height})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
