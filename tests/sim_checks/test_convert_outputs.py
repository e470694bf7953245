"""`structuregs convert` outputs of the PartNet objects pass every check (URDF, MJCF and their
consistency), with the expected_limits.json the exporters write beside them.

History worth keeping: the first convert outputs failed the MuJoCo contact rules in model.urdf
(parent hulls filled the door/drawer space by 34-85 mm at rest; the MJCF hid it with <exclude>
pairs, which a URDF cannot express); with hull clearance one door still swept into a frame hull
right after opening (caught by mujoco.reachability, not by the limit poses). Now all pass.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from sim_checks import CheckConfig, run_checks

PARTNET = Path(__file__).resolve().parents[3] / "shared" / "assets" / "partnet"
OBJECTS = (
    sorted(p.name for p in PARTNET.iterdir() if (p / "mobility.urdf").is_file())
    if PARTNET.is_dir()
    else []
)
FAST = "gensim2_microwave_7304"  # few hulls: converts in seconds

convert_mod = pytest.importorskip("exporters.convert")


def _converted(obj: str, tmp_path_factory) -> Path:
    from exporters.collision import PRESETS

    out = tmp_path_factory.mktemp("convert") / obj
    cfg = convert_mod.ConvertConfig(collision=dataclasses.replace(PRESETS["quick"], workers=2))
    convert_mod.convert(PARTNET / obj / "mobility.urdf", out, cfg)
    return out


def _params():
    return [pytest.param(o, marks=() if o == FAST else pytest.mark.slow) for o in OBJECTS]


@pytest.mark.parametrize("obj", _params())
def test_convert_output_passes_every_check(obj, tmp_path_factory):
    # our own output is held to the house rules: the strict check `structuregs run` applies
    rep = run_checks(_converted(obj, tmp_path_factory), CheckConfig(duration=2.0, strict=True))
    assert rep.load_error is None and [Path(m).name for m in rep.models] == [
        "model.urdf",
        "model.xml",
    ]
    assert rep.exit_code == 0, [(r.model, r.name, r.subject, r.message) for r in rep.failures()]
    ran = {(r.model, r.name) for r in rep.results if r.status == "pass"}
    for rule in ("expect.limits", "mujoco.reachability", "mujoco.stability", "static.inertial"):
        assert ("model.urdf", rule) in ran and ("model.xml", rule) in ran, (
            rule
        )  # expected_limits.json used
    for rule in ("pybullet.position_control", "yourdfpy.fk_agreement"):
        assert ("model.urdf", rule) in ran, rule
    assert rep.by_name("consistency.urdf_mjcf")[0].status == "pass"
