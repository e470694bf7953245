import numpy as np
import pytest
import torch

from structuregs.geometry import matrix_to_quat
from structuregs.model.io import load_fit, read_gaussians_ply, save_fit
from structuregs.model.parts import PartModel
from structuregs.model.types import OrientedBox


@pytest.fixture()
def model():
    boxes = [
        OrientedBox(np.zeros(3), np.eye(3), np.array([0.3, 0.2, 0.25])),
        OrientedBox(
            np.array([0.35, 0.0, 0.1]), np.eye(3)[:, [1, 2, 0]], np.array([0.05, 0.15, 0.1])
        ),
    ]
    m = PartModel.from_boxes(boxes, 25, sh_degree=1, generator=torch.Generator().manual_seed(0))
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():
        m.gaussians["sh0"].normal_(0, 1, generator=g)
        m.gaussians["shN"].normal_(0, 0.1, generator=g)
        m.gaussians["scales"].add_(torch.randn(50, 3, generator=g) * 0.3)
        m.gaussians["opacities"].normal_(0, 2, generator=g)
        m.structure["motion_quat"][:] = torch.tensor(
            matrix_to_quat(np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]))
        )
        m.structure["motion_trans"][:] = torch.tensor([0.3, -0.1, 0.0])
    return m


def test_save_load_round_trip(tmp_path, model):
    fit = model.to_fit_result(capture_path="/some/capture")
    save_fit(tmp_path, fit)
    back = load_fit(tmp_path)
    assert back.capture_path == "/some/capture"
    assert len(back.parts) == 2 and back.base.id == 0 and [p.id for p in back.movable] == [1]
    for a, b in zip(fit.parts, back.parts):
        assert a.name == b.name and a.is_base == b.is_base
        assert np.allclose(a.box.center, b.box.center, atol=1e-8)
        assert np.allclose(a.box.rotation, b.box.rotation, atol=1e-8)
        assert np.allclose(a.box.half_extents, b.box.half_extents, atol=1e-8)
        assert np.allclose(a.motion.R, b.motion.R, atol=1e-8) and np.allclose(
            a.motion.t, b.motion.t, atol=1e-8
        )
        ga, gb = a.gaussians, b.gaussians
        assert np.allclose(ga.means, gb.means, atol=1e-6)
        rel = np.abs(ga.covars - gb.covars).max() / np.abs(ga.covars).max()
        assert rel < 1e-4
        assert np.allclose(ga.opacities, gb.opacities, atol=1e-5)
        assert np.allclose(ga.sh, gb.sh, atol=1e-6)
    assert np.allclose(back.parts[1].motion.t, [0.3, -0.1, 0.0])


def test_ply_is_a_standard_3dgs_file_readable_by_trimesh(tmp_path, model):
    import trimesh

    save_fit(tmp_path, model.to_fit_result())
    ply = tmp_path / "gaussians" / "part_1.ply"
    header = ply.read_bytes().split(b"end_header")[0].decode()
    for name in [
        "x",
        "y",
        "z",
        "f_dc_0",
        "f_dc_2",
        "f_rest_8",
        "opacity",
        "scale_0",
        "scale_2",
        "rot_0",
        "rot_3",
    ]:
        assert f"property float {name}\n" in header
    assert "f_rest_9" not in header  # degree 1: 3 rest coefficients x 3 channels
    pc = trimesh.load(ply)
    g = model.to_fit_result().parts[1].gaussians
    assert np.allclose(np.asarray(pc.vertices), g.means, atol=1e-6)
    # the stored scale/rotation reproduce the world covariance
    back = read_gaussians_ply(ply)
    assert np.allclose(back.covars, g.covars, atol=1e-7)


def test_load_fit_errors_are_clear(tmp_path):
    from structuregs.errors import StructureGSError

    with pytest.raises(StructureGSError, match="parts file not found"):
        load_fit(tmp_path)
    (tmp_path / "parts.json").write_text('{"parts": [{"id": 0}]}')
    with pytest.raises(StructureGSError, match="malformed"):
        load_fit(tmp_path)
