"""``--usd``: the exported URDF converted to OpenUSD by urdf-usd-converter keeps the joints
(skipped when the converter is not installed: ``pip install 'structuregs[usd]'``)."""

from __future__ import annotations

import importlib.util
import json

import pytest

from exporters.demo_assets import builtin_asset
from exporters.writer import write_asset
from structuregs.errors import MissingDependencyError

HAVE = importlib.util.find_spec("urdf_usd_converter") is not None


@pytest.mark.skipif(not HAVE, reason="urdf-usd-converter not installed")
@pytest.mark.parametrize("obj", ["drawer", "laptop"])
def test_usd_keeps_joint_types_and_limits(tmp_path, obj):
    from exporters.usd import joint_limits, write_usd

    res = write_asset(builtin_asset(obj), tmp_path / obj)
    usd = write_usd(res.out_dir)
    assert usd.suffix == ".usdc" and usd.parent == res.out_dir / "usd"
    want = json.loads((res.out_dir / "expected_limits.json").read_text())["joints"]
    got = joint_limits(usd)
    assert set(got) == set(want)
    for name, w in want.items():
        assert got[name]["type"] == w["type"]
        assert got[name]["lower"] == pytest.approx(w["lower"], abs=1e-6)
        assert got[name]["upper"] == pytest.approx(w["upper"], abs=1e-6)
    assert write_usd(res.out_dir) == usd  # a second run replaces the folder
    assert [p.name for p in res.out_dir.iterdir() if p.name.startswith(".usd-")] == []


@pytest.mark.skipif(HAVE, reason="urdf-usd-converter is installed")
def test_usd_without_the_converter_says_how_to_install_it():
    from exporters.usd import require_converter

    with pytest.raises(MissingDependencyError, match=r"structuregs\[usd\]"):
        require_converter()
