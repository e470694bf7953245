"""structuregs.asset_folder: the one rule that finds the model file(s) in an asset folder."""

import pytest

from structuregs.asset_folder import (
    EXPORTED_MODEL_NAMES,
    RENDER_MODEL_NAMES,
    VIEW_MODEL_NAMES,
    find_model_file,
    find_model_files,
)
from structuregs.errors import AssetError

MJCF = '<?xml version="1.0"?>\n<mujoco model="m"><worldbody/></mujoco>\n'
URDF = '<robot name="r"><link name="base"/></robot>\n'


def _folder(tmp_path, **files):
    for name, text in files.items():
        (tmp_path / name.replace("__", ".")).write_text(text)
    return tmp_path


def test_known_names_in_the_callers_order(tmp_path):
    d = _folder(tmp_path, model__urdf=URDF, model__xml=MJCF, scene__xml=MJCF)
    assert [p.name for p in find_model_files(d)] == ["model.urdf", "model.xml"]  # check: both
    assert find_model_file(d, VIEW_MODEL_NAMES).name == "scene.xml"  # view: the floor scene
    assert find_model_file(d, RENDER_MODEL_NAMES).name == "model.urdf"
    (d / "mobility.urdf").write_text(URDF)
    assert find_model_file(d, RENDER_MODEL_NAMES).name == "mobility.urdf"  # PartNet's own name
    assert find_model_file(d, EXPORTED_MODEL_NAMES).name == "model.urdf"


def test_a_single_other_model_file_is_taken(tmp_path):
    d = _folder(tmp_path, cabinet__xml=MJCF, notes__xml="<notes/>")  # notes.xml is not MJCF
    assert find_model_files(d) == [d / "cabinet.xml"]


def test_ambiguous_and_empty_folders_name_what_they_hold(tmp_path):
    (tmp_path / "two").mkdir()
    d = _folder(tmp_path / "two", a__urdf=URDF, b__xml=MJCF)
    with pytest.raises(AssetError, match=r"2 other URDF/MJCF files \(\['a.urdf', 'b.xml'\]\)"):
        find_model_file(d)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(AssetError, match="no scene.xml, model.xml or model.urdf and no other"):
        find_model_file(empty, VIEW_MODEL_NAMES)
    with pytest.raises(AssetError, match="not found"):
        find_model_files(tmp_path / "missing")
