"""The README's install line works in a root shell without sudo and on a fresh image."""

import re
import subprocess
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _install_line() -> str:
    text = README.read_text()
    block = re.search(r"## Quick start.*?```bash\n(.*?)\n```", text, re.DOTALL).group(1)
    (line,) = [ln for ln in block.splitlines() if "apt-get install" in ln]
    return line


def test_install_line_refreshes_lists_and_needs_no_sudo_as_root():
    line = _install_line()
    assert not line.lstrip().startswith("sudo")
    assert line.index("apt-get update") < line.index("apt-get install")
    assert subprocess.run(["bash", "-n", "-c", line], check=False).returncode == 0
    # the sudo prefix it computes: empty for root, "sudo" for any other user
    prefix = line.split(";")[0]
    for uid, expected in (("0", ""), ("1000", "sudo")):
        probe = prefix.replace("$(id -u)", uid) + '; printf "%s" "$SUDO"'
        assert (
            subprocess.run(
                ["bash", "-c", probe], capture_output=True, text=True, check=False
            ).stdout
            == expected
        )
